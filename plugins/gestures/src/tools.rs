//! The tools: pick a point on a mesh or on the volume (first hit at the iso value, inside the crop
//! box), a ruler between two picks, an angle between three, grab-and-carry with one hand, scale
//! and turn with two, and a turntable at a set speed per axis (r = rs * dt, frame-rate
//! independent). Tools act on the scene object's placement and report events with results.

use crate::gesture::{HandGestures, ToolInput};
use crate::input::{DeviceFrame, Placement, Pose, Ray};
use glam::{DQuat, DVec3};
use medxr_mesh::raycast::RayMesh;
use medxr_volume::Volume;
use serde::{Deserialize, Serialize};

/// What a select does.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Tool {
    /// Report the point.
    Pick,
    /// Distance between two points.
    Ruler,
    /// Angle at the second of three points.
    Angle,
    /// A numbered label at each point.
    Annotate,
}

/// What the pointer can hit, in patient LPS mm.
pub struct Targets<'a> {
    pub volume: Option<&'a Volume>,
    /// Volume picks stop at the first sample at or above this value (physical units).
    pub iso: f64,
    /// Volume picks only inside this LPS box (low, high corners).
    pub crop: Option<(DVec3, DVec3)>,
    pub meshes: Vec<&'a RayMesh>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Hand {
    Left,
    Right,
}

#[derive(Clone, Debug, PartialEq)]
pub enum ToolEvent {
    Selected { hand: Hand },
    Picked { hand: Hand, lps: DVec3 },
    Missed { hand: Hand },
    Distance { mm: f64, from: DVec3, to: DVec3 },
    Angle { degrees: f64, at: DVec3 },
    Annotated { label: String, at: DVec3 },
    Grabbed { hands: usize },
    Released { placement: Placement },
}

impl std::fmt::Display for ToolEvent {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let p = |v: &DVec3| format!("({:.1}, {:.1}, {:.1})", v.x, v.y, v.z);
        match self {
            Self::Selected { hand } => write!(f, "select ({hand:?} hand)"),
            Self::Picked { hand, lps } => write!(f, "pick {} mm LPS ({hand:?} hand)", p(lps)),
            Self::Missed { hand } => write!(f, "pick missed ({hand:?} hand)"),
            Self::Distance { mm, from, to } => {
                write!(f, "distance {mm:.2} mm from {} to {}", p(from), p(to))
            }
            Self::Angle { degrees, at } => write!(f, "angle {degrees:.1} deg at {}", p(at)),
            Self::Annotated { label, at } => write!(f, "label {label:?} at {} mm LPS", p(at)),
            Self::Grabbed { hands } => write!(f, "grab with {hands} hand(s)"),
            Self::Released { placement } => write!(
                f,
                "release: object at ({:.3}, {:.3}, {:.3}) m, scale {:.3}",
                placement.position.x, placement.position.y, placement.position.z, placement.scale
            ),
        }
    }
}

/// Distance (m) at which the mouse holds what it grabbed along its ray.
const MOUSE_HOLD_M: f64 = 0.6;

#[derive(Clone, Debug, PartialEq)]
enum Grab {
    None,
    One {
        hand: usize,
        from: Pose,
        start: Placement,
    },
    Two {
        from: [DVec3; 2],
        start: Placement,
    },
}

/// The tools' state across frames.
#[derive(Clone, Debug)]
pub struct Tools {
    pub tool: Tool,
    pub placement: Placement,
    /// Turntable speed about the world's X, Y and Z axes, degrees per second.
    pub turntable: DVec3,
    pub picks: Vec<DVec3>,
    /// Labels placed so far by the annotate tool.
    pub labels: usize,
    gestures: [HandGestures; 2],
    previous: [ToolInput; 2],
    grab: Grab,
}

impl Tools {
    pub fn new(tool: Tool, placement: Placement) -> Self {
        Self {
            tool,
            placement,
            turntable: DVec3::ZERO,
            picks: Vec::new(),
            labels: 0,
            gestures: Default::default(),
            previous: [ToolInput::NONE; 2],
            grab: Grab::None,
        }
    }

    /// One frame: gestures from the devices, then selects, grabs and the turntable.
    pub fn step(&mut self, frame: &DeviceFrame, dt: f64, targets: &Targets) -> Vec<ToolEvent> {
        let inputs = [
            self.gestures[0].update(&frame.left),
            self.gestures[1].update(&frame.right),
        ];
        let mut events = Vec::new();
        for (n, input) in inputs.iter().enumerate() {
            let hand = if n == 0 { Hand::Left } else { Hand::Right };
            if input.select && !self.previous[n].select {
                events.push(ToolEvent::Selected { hand });
                if let Some(ray) = input.pointer {
                    events.extend(self.select(hand, &ray, targets));
                }
            }
        }
        self.update_grab(&inputs, &mut events);
        if self.turntable != DVec3::ZERO && self.grab == Grab::None {
            let r = self.turntable * dt;
            let turn = DQuat::from_euler(
                glam::EulerRot::XYZ,
                r.x.to_radians(),
                r.y.to_radians(),
                r.z.to_radians(),
            );
            self.placement.rotation = (turn * self.placement.rotation).normalize();
        }
        self.previous = inputs;
        events
    }

    fn select(&mut self, hand: Hand, ray: &Ray, targets: &Targets) -> Vec<ToolEvent> {
        let Some(lps) = pick(&self.placement.ray_in_lps(ray), targets) else {
            return vec![ToolEvent::Missed { hand }];
        };
        let mut events = vec![ToolEvent::Picked { hand, lps }];
        self.picks.push(lps);
        match (self.tool, self.picks.as_slice()) {
            (Tool::Ruler, [a, b]) => {
                events.push(ToolEvent::Distance {
                    mm: a.distance(*b),
                    from: *a,
                    to: *b,
                });
                self.picks.clear();
            }
            (Tool::Angle, [a, b, c]) => {
                let degrees = (*a - *b).angle_between(*c - *b).to_degrees();
                events.push(ToolEvent::Angle { degrees, at: *b });
                self.picks.clear();
            }
            (Tool::Pick, _) => self.picks.clear(),
            (Tool::Annotate, _) => {
                self.labels += 1;
                events.push(ToolEvent::Annotated {
                    label: format!("P{}", self.labels),
                    at: lps,
                });
                self.picks.clear();
            }
            _ => {}
        }
        events
    }

    /// Where a hand holds: its grip, or for the mouse a point along its ray.
    fn holding(input: &ToolInput) -> Option<Pose> {
        input
            .grip
            .or_else(|| input.pointer.map(|r| Pose::at(r.at(MOUSE_HOLD_M))))
    }

    fn update_grab(&mut self, inputs: &[ToolInput; 2], events: &mut Vec<ToolEvent>) {
        let held: Vec<usize> = (0..2)
            .filter(|&n| inputs[n].grab && Self::holding(&inputs[n]).is_some())
            .collect();
        let poses: Vec<Pose> = held
            .iter()
            .map(|&n| Self::holding(&inputs[n]).unwrap())
            .collect();
        let wanted = held.len();
        let current = match self.grab {
            Grab::None => 0,
            Grab::One { .. } => 1,
            Grab::Two { .. } => 2,
        };
        if wanted != current {
            // The grip changed: start again from where the object is now.
            if wanted == 0 {
                events.push(ToolEvent::Released {
                    placement: self.placement,
                });
            } else {
                events.push(ToolEvent::Grabbed { hands: wanted });
            }
            self.grab = match wanted {
                1 => Grab::One {
                    hand: held[0],
                    from: poses[0],
                    start: self.placement,
                },
                2 => Grab::Two {
                    from: [poses[0].position, poses[1].position],
                    start: self.placement,
                },
                _ => Grab::None,
            };
            return;
        }
        match &self.grab {
            Grab::One { from, start, .. } => self.placement = start.carried(from, &poses[0]),
            Grab::Two { from, start } => {
                let (a0, b0) = (from[0], from[1]);
                let (a, b) = (poses[0].position, poses[1].position);
                let (span0, span) = (b0 - a0, b - a);
                if span0.length() < 1e-6 || span.length() < 1e-6 {
                    return;
                }
                let ratio = span.length() / span0.length();
                let turn = DQuat::from_rotation_arc(span0.normalize(), span.normalize());
                let (mid0, mid) = ((a0 + b0) * 0.5, (a + b) * 0.5);
                self.placement = Placement {
                    position: mid + turn * (start.position - mid0) * ratio,
                    rotation: (turn * start.rotation).normalize(),
                    scale: start.scale * ratio,
                };
            }
            Grab::None => {}
        }
    }
}

/// The nearest hit of an LPS ray: on a mesh, or on the volume at the iso value inside the crop.
pub fn pick(ray: &Ray, targets: &Targets) -> Option<DVec3> {
    let mesh = targets
        .meshes
        .iter()
        .filter_map(|m| m.first_hit(ray.origin, ray.direction))
        .fold(None, |best: Option<f64>, t| {
            Some(best.map_or(t, |b| b.min(t)))
        });
    let volume = targets
        .volume
        .and_then(|v| volume_hit(v, ray, targets.iso, targets.crop));
    match (mesh, volume) {
        (Some(m), Some(v)) => Some(ray.at(m.min(v))),
        (Some(t), None) | (None, Some(t)) => Some(ray.at(t)),
        (None, None) => None,
    }
}

/// Where the ray first reaches `iso` inside the volume (and the crop box), refined by bisection.
fn volume_hit(volume: &Volume, ray: &Ray, iso: f64, crop: Option<(DVec3, DVec3)>) -> Option<f64> {
    let (mut lo, mut hi) = volume.geometry.bounds_lps();
    if let Some((a, b)) = crop {
        lo = lo.max(a.min(b));
        hi = hi.min(a.max(b));
    }
    let (t0, t1) =
        medxr_volume::geometry::ray_box(ray.origin, ray.direction, lo, hi, f64::INFINITY)?;
    let step = 0.25 * volume.geometry.spacing.min_element();
    let value = |t: f64| volume.sample_lps(ray.at(t));
    let mut previous = t0;
    let mut t = t0;
    while t <= t1 {
        if value(t).is_some_and(|v| v >= iso) {
            if t == t0 {
                return Some(t0);
            }
            let (mut a, mut b) = (previous, t);
            for _ in 0..40 {
                let mid = 0.5 * (a + b);
                if value(mid).is_some_and(|v| v >= iso) {
                    b = mid;
                } else {
                    a = mid;
                }
            }
            return Some(b);
        }
        previous = t;
        t += step;
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::input::{Controller, HandSource};

    fn controller(position: DVec3, toward: DVec3, trigger: f64, squeeze: f64) -> HandSource {
        let rotation = DQuat::from_rotation_arc(-DVec3::Z, (toward - position).normalize());
        let pose = Pose { position, rotation };
        HandSource::Controller(Controller {
            aim: pose,
            grip: pose,
            trigger,
            squeeze,
            thumbstick: [0.0; 2],
        })
    }

    fn frame(time: f64, left: HandSource, right: HandSource) -> DeviceFrame {
        DeviceFrame {
            time,
            head: Pose::at(DVec3::new(0.0, 1.6, 0.5)),
            left,
            right,
        }
    }

    fn no_targets() -> Targets<'static> {
        Targets {
            volume: None,
            iso: 0.0,
            crop: None,
            meshes: Vec::new(),
        }
    }

    #[test]
    fn a_two_hand_spread_doubles_the_scale_and_keeps_the_object_between_the_hands() {
        let mut tools = Tools::new(
            Tool::Pick,
            Placement {
                position: DVec3::new(0.0, 1.2, -0.4),
                ..Default::default()
            },
        );
        let at = |x: f64, squeeze: f64| {
            controller(
                DVec3::new(x, 1.2, -0.4),
                DVec3::new(x, 1.2, -1.4),
                0.0,
                squeeze,
            )
        };
        let t = no_targets();
        tools.step(&frame(0.0, at(-0.1, 1.0), at(0.1, 1.0)), 0.011, &t);
        for n in 1..=10 {
            let x = 0.1 + 0.01 * n as f64;
            tools.step(&frame(n as f64 * 0.011, at(-x, 1.0), at(x, 1.0)), 0.011, &t);
        }
        assert!(
            (tools.placement.scale - 2.0).abs() < 1e-9,
            "{}",
            tools.placement.scale
        );
        assert!((tools.placement.position - DVec3::new(0.0, 1.2, -0.4)).length() < 1e-9);
        let events = tools.step(&frame(0.2, at(-0.2, 0.0), at(0.2, 0.0)), 0.011, &t);
        assert!(matches!(events[..], [ToolEvent::Released { .. }]));
    }

    #[test]
    fn a_grabbed_object_follows_the_hand_and_stays_when_released() {
        let start = Placement {
            position: DVec3::new(0.0, 1.0, -0.5),
            ..Default::default()
        };
        let mut tools = Tools::new(Tool::Pick, start);
        let t = no_targets();
        let hand = |p: DVec3, aim: DVec3, squeeze: f64| controller(p, aim, 0.0, squeeze);
        let p0 = DVec3::new(0.2, 1.1, -0.3);
        let events = tools.step(
            &frame(0.0, HandSource::Absent, hand(p0, p0 - DVec3::Z, 1.0)),
            0.011,
            &t,
        );
        assert_eq!(events, [ToolEvent::Grabbed { hands: 1 }]);
        // The hand moves 10 cm to the right and turns 90 degrees about Y: so does the object,
        // about the hand.
        let p1 = p0 + DVec3::X * 0.1;
        tools.step(
            &frame(0.1, HandSource::Absent, hand(p1, p1 - DVec3::X, 1.0)),
            0.011,
            &t,
        );
        let turn = DQuat::from_rotation_y(std::f64::consts::FRAC_PI_2);
        let expected = p1 + turn * (start.position - p0);
        assert!(
            (tools.placement.position - expected).length() < 1e-9,
            "{}",
            tools.placement.position
        );
        assert!(tools.placement.rotation.angle_between(turn) < 1e-9);
        tools.step(
            &frame(0.2, HandSource::Absent, hand(p1, p1 - DVec3::X, 0.0)),
            0.011,
            &t,
        );
        let kept = tools.placement;
        tools.step(
            &frame(0.3, HandSource::Absent, hand(p0, p0 - DVec3::Z, 0.0)),
            0.011,
            &t,
        );
        assert_eq!(tools.placement, kept);
    }

    #[test]
    fn the_turntable_turns_by_speed_times_time_whatever_the_frame_rate() {
        let run = |hz: f64| {
            let mut tools = Tools::new(Tool::Pick, Placement::default());
            tools.turntable = DVec3::new(0.0, 30.0, 0.0);
            let t = no_targets();
            for n in 0..(2.0 * hz) as usize {
                tools.step(
                    &frame(n as f64 / hz, HandSource::Absent, HandSource::Absent),
                    1.0 / hz,
                    &t,
                );
            }
            tools.placement.rotation
        };
        let (fast, slow) = (run(90.0), run(30.0));
        assert!(fast.angle_between(slow) < 1e-9);
        assert!((fast.angle_between(DQuat::IDENTITY).to_degrees() - 60.0).abs() < 1e-9);
    }

    #[test]
    fn the_ruler_measures_between_two_picks_and_the_angle_between_three() {
        // A 40 mm cube of "bone" in air, picked from three sides.
        let g = medxr_volume::Geometry::axis_aligned([60, 60, 60], DVec3::ONE, DVec3::splat(-29.5))
            .unwrap();
        let voxels = (0..g.voxel_count())
            .map(|n| {
                let p = [n % 60, (n / 60) % 60, n / 3600];
                if p.iter().all(|&c| (10..50).contains(&c)) {
                    1000i16
                } else {
                    -1000
                }
            })
            .collect();
        let v = Volume::new(
            g,
            medxr_volume::Voxels::I16(voxels),
            medxr_volume::Rescale::IDENTITY,
            medxr_volume::Modality::Ct,
            "cube",
        )
        .unwrap();
        let targets = Targets {
            volume: Some(&v),
            iso: 0.0,
            crop: None,
            meshes: Vec::new(),
        };
        let mut tools = Tools::new(Tool::Ruler, Placement::default());
        let placement = tools.placement;
        // Rays in LPS along +x and -x through the centre, given as world rays.
        let world_ray = |from: DVec3, to: DVec3| (placement.world_of(from), placement.world_of(to));
        let mut time = 0.0;
        let mut press = |tools: &mut Tools, (origin, target): (DVec3, DVec3)| {
            let mut events = Vec::new();
            for trigger in [1.0, 0.0] {
                time += 0.011;
                events.extend(tools.step(
                    &frame(
                        time,
                        HandSource::Absent,
                        controller(origin, target, trigger, 0.0),
                    ),
                    0.011,
                    &targets,
                ));
            }
            events
        };
        press(
            &mut tools,
            world_ray(DVec3::new(-100.0, 0.0, 0.0), DVec3::ZERO),
        );
        let events = press(
            &mut tools,
            world_ray(DVec3::new(100.0, 0.0, 0.0), DVec3::ZERO),
        );
        let Some(ToolEvent::Distance { mm, .. }) = events
            .iter()
            .find(|e| matches!(e, ToolEvent::Distance { .. }))
        else {
            panic!("{events:?}");
        };
        // Faces at +-20 mm: the iso 0 crossing is half-way between the -1000 and 1000 samples.
        assert!((mm - 40.0).abs() < 1e-6, "{mm}");
        tools.tool = Tool::Angle;
        press(
            &mut tools,
            world_ray(DVec3::new(-100.0, 0.0, 0.0), DVec3::ZERO),
        );
        press(
            &mut tools,
            world_ray(DVec3::new(0.0, -100.0, 0.0), DVec3::ZERO),
        );
        let events = press(
            &mut tools,
            world_ray(DVec3::new(0.0, 0.0, 100.0), DVec3::ZERO),
        );
        let Some(ToolEvent::Angle { degrees, .. }) =
            events.iter().find(|e| matches!(e, ToolEvent::Angle { .. }))
        else {
            panic!("{events:?}");
        };
        // (-20,0,0), (0,-20,0), (0,0,20): 60 degrees at the middle point.
        assert!((degrees - 60.0).abs() < 1e-6, "{degrees}");
        tools.tool = Tool::Annotate;
        let first = press(
            &mut tools,
            world_ray(DVec3::new(-100.0, 0.0, 0.0), DVec3::ZERO),
        );
        let second = press(
            &mut tools,
            world_ray(DVec3::new(100.0, 0.0, 0.0), DVec3::ZERO),
        );
        assert!(
            first
                .iter()
                .any(|e| matches!(e, ToolEvent::Annotated { label, at }
                if label == "P1" && at.distance(DVec3::new(-20.0, 0.0, 0.0)) < 1e-6)),
            "{first:?}"
        );
        assert!(
            second
                .iter()
                .any(|e| matches!(e, ToolEvent::Annotated { label, .. } if label == "P2"))
        );
        let miss = press(
            &mut tools,
            world_ray(DVec3::new(0.0, 500.0, 500.0), DVec3::new(0.0, 600.0, 500.0)),
        );
        assert!(miss.contains(&ToolEvent::Missed { hand: Hand::Right }));
    }
}
