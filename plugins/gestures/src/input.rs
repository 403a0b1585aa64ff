//! What the devices report each frame, in world metres (Bevy's frame: Y up), and the placement
//! that puts the patient's LPS millimetres into that world.

use glam::{DQuat, DVec3};
use medxr_volume::coords::{lps_axes_in_world, lps_to_world, world_to_lps};
use serde::{Deserialize, Serialize};

/// A position (m) and orientation in the world.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    pub position: DVec3,
    pub rotation: DQuat,
}

impl Pose {
    pub const IDENTITY: Self = Self {
        position: DVec3::ZERO,
        rotation: DQuat::IDENTITY,
    };

    pub fn at(position: DVec3) -> Self {
        Self {
            position,
            ..Self::IDENTITY
        }
    }

    /// Forward, as OpenXR's aim pose points: along its -Z.
    pub fn forward(&self) -> DVec3 {
        self.rotation * -DVec3::Z
    }
}

/// A ray from `origin` along the unit `direction`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Ray {
    pub origin: DVec3,
    pub direction: DVec3,
}

impl Ray {
    pub fn new(origin: DVec3, direction: DVec3) -> Self {
        Self {
            origin,
            direction: direction.normalize(),
        }
    }

    pub fn at(&self, t: f64) -> DVec3 {
        self.origin + self.direction * t
    }
}

/// An XR controller's state (Oculus Touch, Valve Index, HTC Vive and KHR simple all reduce to it).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Controller {
    /// Where it points from (OpenXR's aim pose).
    pub aim: Pose,
    /// Where it is held (OpenXR's grip pose).
    pub grip: Pose,
    /// Trigger and grip squeeze, 0 to 1.
    pub trigger: f64,
    pub squeeze: f64,
    pub thumbstick: [f64; 2],
}

/// The 26 joints of a tracked hand, in OpenXR's order (XR_EXT_hand_tracking).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct HandJoints(pub Vec<DVec3>);

/// Joint indices used by the gestures (OpenXR's XrHandJointEXT).
pub mod joint {
    pub const PALM: usize = 0;
    pub const WRIST: usize = 1;
    pub const THUMB_TIP: usize = 5;
    pub const INDEX_PROXIMAL: usize = 7;
    pub const INDEX_TIP: usize = 10;
    pub const MIDDLE_TIP: usize = 15;
    pub const RING_TIP: usize = 20;
    pub const LITTLE_TIP: usize = 25;
    pub const COUNT: usize = 26;
}

/// The desktop's equivalent of a hand: the ray under the mouse cursor and its buttons.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Mouse {
    pub ray: Ray,
    /// Left button: select. Right button: grab.
    pub left: bool,
    pub right: bool,
}

/// What one hand's device says this frame.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum HandSource {
    Controller(Controller),
    Hand(HandJoints),
    Mouse(Mouse),
    /// Not tracked this frame.
    Absent,
}

/// One frame of every device: what a recording stores and replays.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DeviceFrame {
    /// Seconds since the recording began.
    pub time: f64,
    pub head: Pose,
    pub left: HandSource,
    pub right: HandSource,
}

/// Where the scene object (the volume with its meshes) sits in the world: LPS millimetres to
/// world metres by `position + rotation * (scale * lps_to_bevy(p))`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Placement {
    pub position: DVec3,
    pub rotation: DQuat,
    pub scale: f64,
}

impl Default for Placement {
    fn default() -> Self {
        Self {
            position: DVec3::ZERO,
            rotation: DQuat::IDENTITY,
            scale: 1.0,
        }
    }
}

impl Placement {
    pub fn world_of(&self, lps: DVec3) -> DVec3 {
        self.position + self.rotation * (lps_to_world(lps) * self.scale)
    }

    pub fn lps_of(&self, world: DVec3) -> DVec3 {
        world_to_lps(self.rotation.inverse() * (world - self.position) / self.scale)
    }

    /// A turn of the room (a hand's, say) as the same turn seen in LPS.
    pub fn turn_in_lps(&self, turn: DQuat) -> DQuat {
        let to_lps = (self.rotation * lps_axes_in_world()).inverse();
        (to_lps * turn * to_lps.inverse()).normalize()
    }

    /// A world ray in LPS mm (its direction a unit vector there).
    pub fn ray_in_lps(&self, ray: &Ray) -> Ray {
        let origin = self.lps_of(ray.origin);
        Ray::new(origin, self.lps_of(ray.origin + ray.direction) - origin)
    }

    /// The inverse placement as (translation, rotation, scale), applied scale first: where a
    /// room point goes when the scene stays put and the room (the XR tracking space, with the
    /// head and hands in it) moves instead. Seen from the headset the two are the same.
    pub fn room_in_scene(&self) -> (DVec3, DQuat, f64) {
        let rotation = self.rotation.inverse();
        let scale = 1.0 / self.scale;
        (-(rotation * self.position) * scale, rotation, scale)
    }

    /// The scene placed so that a viewer at the room's orientation sees it as a camera turned by
    /// `camera_rotation` (in the scene's world frame) sees it: the scene turned the other way,
    /// `focus` (LPS) at `anchor` in the room, at `scale`. A lesson step's camera becomes a move
    /// of the scene around the user, never of the user's head.
    pub fn viewed_as(camera_rotation: DQuat, focus: DVec3, scale: f64, anchor: DVec3) -> Self {
        let rotation = camera_rotation.inverse().normalize();
        Self {
            position: anchor - rotation * (lps_to_world(focus) * scale),
            rotation,
            scale,
        }
    }

    /// This placement moved rigidly with a hand going from `from` to `to`.
    pub fn carried(&self, from: &Pose, to: &Pose) -> Self {
        let turn = to.rotation * from.rotation.inverse();
        Self {
            position: to.position + turn * (self.position - from.position),
            rotation: (turn * self.rotation).normalize(),
            scale: self.scale,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_view_becomes_the_scene_turned_the_other_way_with_its_focus_in_front() {
        let anchor = DVec3::new(0.0, 1.1, -0.6);
        let focus = DVec3::new(-80.0, 0.0, 40.0);
        // A camera on the patient's left, looking along LPS -x (world -X): turned +90 degrees
        // about the vertical from looking along world -Z.
        let camera = DQuat::from_rotation_y(std::f64::consts::FRAC_PI_2);
        let placed = Placement::viewed_as(camera, focus, 1.0, anchor);
        assert!((placed.world_of(focus) - anchor).length() < 1e-12);
        // What the camera looked along now runs from the user straight ahead (-Z).
        let along = placed.world_of(focus + DVec3::new(-10.0, 0.0, 0.0)) - placed.world_of(focus);
        assert!(
            (along.normalize() - DVec3::NEG_Z).length() < 1e-12,
            "{along}"
        );
        // Looking along -Z already (an anterior view): no turn.
        let front = Placement::viewed_as(DQuat::IDENTITY, focus, 2.0, anchor);
        assert!(front.rotation.angle_between(DQuat::IDENTITY) < 1e-12);
        assert!((front.world_of(focus) - anchor).length() < 1e-12);
    }

    #[test]
    fn placements_round_trip_lps_and_carry_objects_rigidly() {
        let p = Placement {
            position: DVec3::new(0.1, 1.2, -0.5),
            rotation: DQuat::from_rotation_y(0.7),
            scale: 2.0,
        };
        let lps = DVec3::new(-80.0, 0.0, 40.0);
        assert!((p.lps_of(p.world_of(lps)) - lps).length() < 1e-9);
        let from = Pose::at(DVec3::new(0.0, 1.0, -0.3));
        let to = Pose {
            position: DVec3::new(0.2, 1.1, -0.3),
            rotation: DQuat::from_rotation_z(0.5),
        };
        let moved = p.carried(&from, &to);
        // A point of the object keeps its place relative to the hand.
        let relative = |placement: &Placement, hand: &Pose| {
            hand.rotation.inverse() * (placement.world_of(lps) - hand.position)
        };
        assert!((relative(&moved, &to) - relative(&p, &from)).length() < 1e-9);
        assert_eq!(moved.scale, 2.0);
    }

    #[test]
    fn a_turn_in_the_room_turns_lps_directions_the_same_way() {
        let p = Placement {
            position: DVec3::new(0.1, 1.2, -0.5),
            rotation: DQuat::from_rotation_y(0.7) * DQuat::from_rotation_x(0.2),
            scale: 2.5,
        };
        let turn = DQuat::from_rotation_z(0.4) * DQuat::from_rotation_y(-1.1);
        let lps_turn = p.turn_in_lps(turn);
        let direction = DVec3::new(0.3, -0.8, 0.52).normalize();
        // The direction seen in the room, turned there, read back in LPS.
        let room = p.world_of(direction) - p.world_of(DVec3::ZERO);
        let back = p.lps_of(p.world_of(DVec3::ZERO) + turn * room);
        assert!((back - lps_turn * direction).length() < 1e-9, "{back}");
        assert!((lps_axes_in_world() * DVec3::Y - DVec3::new(0.0, 0.0, -1.0)).length() < 1e-12);
    }

    #[test]
    fn moving_the_room_by_the_inverse_placement_puts_the_scene_where_the_placement_says() {
        let p = Placement {
            position: DVec3::new(0.1, 1.2, -0.5),
            rotation: DQuat::from_rotation_y(0.7) * DQuat::from_rotation_x(0.2),
            scale: 2.5,
        };
        let (translation, rotation, scale) = p.room_in_scene();
        let lps = DVec3::new(-80.0, 30.0, 40.0);
        // The head sees the LPS point at world_of(lps) in the room; in the unmoved scene it sits
        // at its plain LPS-to-world position.
        let room = p.world_of(lps);
        let scene = translation + rotation * (room * scale);
        assert!((scene - lps_to_world(lps)).length() < 1e-12, "{scene}");
    }
}
