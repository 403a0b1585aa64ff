//! The panel in the headset: a flat quad, on the left hand or floating in the room, that the
//! other hand's pointer operates like a mouse (hover, press, release).

use crate::input::{Pose, Ray};
use glam::{DQuat, DVec3};
use serde::{Deserialize, Serialize};

/// Where the panel is.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum PanelMount {
    /// Above the left hand's grip, tilted towards the face, following it.
    LeftHand,
    /// Fixed in the room.
    Floating(Pose),
}

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Panel {
    pub mount: PanelMount,
    /// Width and height (m).
    pub size_m: [f64; 2],
}

/// Where the panel sits relative to the left grip: 12 cm up and 4 cm forward, facing back
/// towards the user and tilted 30 degrees, like a tablet held in that hand.
fn on_left_hand(grip: &Pose) -> Pose {
    let offset = DVec3::new(0.0, 0.12, -0.04);
    let tilt = DQuat::from_rotation_x(-30f64.to_radians());
    Pose {
        position: grip.position + grip.rotation * offset,
        rotation: (grip.rotation * tilt).normalize(),
    }
}

impl Panel {
    /// A tablet-sized panel on the left hand.
    pub fn on_left_hand() -> Self {
        Self {
            mount: PanelMount::LeftHand,
            size_m: [0.32, 0.20],
        }
    }

    /// The quad's centre and orientation (its face looks along +Z, +X right, +Y up) given the
    /// left hand's grip; None while a hand-mounted panel's hand is not tracked.
    pub fn pose(&self, left_grip: Option<&Pose>) -> Option<Pose> {
        match self.mount {
            PanelMount::LeftHand => left_grip.map(on_left_hand),
            PanelMount::Floating(pose) => Some(pose),
        }
    }

    /// Where a ray meets the face of the panel at `pose`: the distance along the ray and the
    /// point as fractions of width and height from the top-left corner.
    pub fn hit(&self, pose: &Pose, ray: &Ray) -> Option<(f64, [f64; 2])> {
        let to_local = pose.rotation.inverse();
        let origin = to_local * (ray.origin - pose.position);
        let direction = to_local * ray.direction;
        // Only from the front: the back of the panel shows nothing to press.
        if direction.z >= -1e-9 || origin.z <= 0.0 {
            return None;
        }
        let t = -origin.z / direction.z;
        let p = origin + direction * t;
        let u = p.x / self.size_m[0] + 0.5;
        let v = 0.5 - p.y / self.size_m[1];
        ((0.0..=1.0).contains(&u) && (0.0..=1.0).contains(&v)).then_some((t, [u, v]))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_ray_at_the_panel_hits_where_it_points_from_the_front_only() {
        let panel = Panel {
            mount: PanelMount::Floating(Pose::at(DVec3::new(0.0, 1.2, -0.5))),
            size_m: [0.4, 0.2],
        };
        let pose = panel.pose(None).unwrap();
        // From 0.5 m in front, at 5 cm right of and 5 cm above the centre.
        let ray = Ray::new(DVec3::new(0.05, 1.25, 0.0), -DVec3::Z);
        let (t, uv) = panel.hit(&pose, &ray).unwrap();
        assert!((t - 0.5).abs() < 1e-12);
        assert!(
            (uv[0] - 0.625).abs() < 1e-12 && (uv[1] - 0.25).abs() < 1e-12,
            "{uv:?}"
        );
        // Beside it, and from behind.
        assert!(
            panel
                .hit(&pose, &Ray::new(DVec3::new(0.3, 1.2, 0.0), -DVec3::Z))
                .is_none()
        );
        assert!(
            panel
                .hit(&pose, &Ray::new(DVec3::new(0.0, 1.2, -1.0), DVec3::Z))
                .is_none()
        );
    }

    #[test]
    fn a_hand_mounted_panel_follows_the_left_grip() {
        let panel = Panel::on_left_hand();
        assert!(panel.pose(None).is_none());
        let grip = Pose {
            position: DVec3::new(-0.2, 1.1, -0.3),
            rotation: DQuat::from_rotation_y(0.4),
        };
        let pose = panel.pose(Some(&grip)).unwrap();
        // 12 cm above the grip and 4 cm ahead of it, wherever the hand turns.
        let local = grip.rotation.inverse() * (pose.position - grip.position);
        assert!((local - DVec3::new(0.0, 0.12, -0.04)).length() < 1e-12);
        // Its face tilts up, towards a head above and behind the hand.
        let normal = pose.rotation * DVec3::Z;
        assert!(normal.y > 0.0 && (grip.rotation.inverse() * normal).z > 0.0);
    }
}
