//! Devices to tool inputs: per hand a pointer ray, select and grab, from controllers (trigger,
//! squeeze), tracked hands (pinch, fist, index-finger ray) or the mouse, each switch with
//! hysteresis so a gesture held near its threshold does not flicker.

use crate::input::{Controller, HandJoints, HandSource, Mouse, Pose, Ray, joint};
use glam::DVec3;

/// A switch that turns on below `on` and off above `off` (or above/below, for `rising`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hysteresis {
    pub on: f64,
    pub off: f64,
    pub state: bool,
}

impl Hysteresis {
    /// On when the value falls to `on`, off when it rises past `off` (distances: `on < off`); on
    /// when it rises to `on`, off when it falls past `off` (pressures: `on > off`).
    pub fn new(on: f64, off: f64) -> Self {
        Self {
            on,
            off,
            state: false,
        }
    }

    pub fn update(&mut self, value: f64) -> bool {
        let falling = self.on < self.off;
        self.state = if falling {
            if self.state {
                value <= self.off
            } else {
                value <= self.on
            }
        } else if self.state {
            value >= self.off
        } else {
            value >= self.on
        };
        self.state
    }
}

/// Thumb-tip to index-tip distance (m) that starts a pinch, and the one that ends it.
pub const PINCH_ON_M: f64 = 0.015;
pub const PINCH_OFF_M: f64 = 0.035;
/// Mean fingertip-to-palm distance (m) that makes a fist, and the one that opens it.
pub const FIST_ON_M: f64 = 0.045;
pub const FIST_OFF_M: f64 = 0.07;
/// Trigger and squeeze pressures that press and release.
pub const PRESS_ON: f64 = 0.75;
pub const PRESS_OFF: f64 = 0.25;

/// One hand's input to the tools this frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ToolInput {
    pub pointer: Option<Ray>,
    pub select: bool,
    pub grab: bool,
    /// Where the hand holds things (None for the mouse, which grabs along its ray).
    pub grip: Option<Pose>,
    pub thumbstick: [f64; 2],
}

impl ToolInput {
    pub const NONE: Self = Self {
        pointer: None,
        select: false,
        grab: false,
        grip: None,
        thumbstick: [0.0; 2],
    };
}

/// Recognises one hand's gestures across frames.
#[derive(Clone, Debug)]
pub struct HandGestures {
    select: Hysteresis,
    grab: Hysteresis,
    /// The source kind the switches were tuned for; a change resets them.
    kind: u8,
}

impl Default for HandGestures {
    fn default() -> Self {
        Self::for_kind(0)
    }
}

impl HandGestures {
    fn for_kind(kind: u8) -> Self {
        let (select, grab) = match kind {
            1 => (
                Hysteresis::new(PRESS_ON, PRESS_OFF),
                Hysteresis::new(PRESS_ON, PRESS_OFF),
            ),
            _ => (
                Hysteresis::new(PINCH_ON_M, PINCH_OFF_M),
                Hysteresis::new(FIST_ON_M, FIST_OFF_M),
            ),
        };
        Self { select, grab, kind }
    }

    pub fn update(&mut self, source: &HandSource) -> ToolInput {
        let kind = match source {
            HandSource::Controller(_) => 1,
            HandSource::Hand(_) => 2,
            HandSource::Mouse(_) => 3,
            HandSource::Absent => 0,
        };
        if kind != self.kind {
            *self = Self::for_kind(kind);
        }
        match source {
            HandSource::Controller(c) => self.controller(c),
            HandSource::Hand(h) => self.hand(h),
            HandSource::Mouse(m) => mouse(m),
            HandSource::Absent => ToolInput::NONE,
        }
    }

    fn controller(&mut self, c: &Controller) -> ToolInput {
        ToolInput {
            pointer: Some(Ray::new(c.aim.position, c.aim.forward())),
            select: self.select.update(c.trigger),
            grab: self.grab.update(c.squeeze),
            grip: Some(c.grip),
            thumbstick: c.thumbstick,
        }
    }

    fn hand(&mut self, h: &HandJoints) -> ToolInput {
        if h.0.len() < joint::COUNT {
            return ToolInput::NONE;
        }
        let j = |n: usize| h.0[n];
        let pinch = j(joint::THUMB_TIP).distance(j(joint::INDEX_TIP));
        let tips = [
            joint::INDEX_TIP,
            joint::MIDDLE_TIP,
            joint::RING_TIP,
            joint::LITTLE_TIP,
        ];
        let curl = tips
            .iter()
            .map(|&t| j(t).distance(j(joint::PALM)))
            .sum::<f64>()
            / 4.0;
        let grab = self.grab.update(curl);
        // A fist is not a pinch: the thumb often touches the index finger as the hand closes.
        let select = self.select.update(pinch) && !grab;
        let along = j(joint::INDEX_TIP) - j(joint::INDEX_PROXIMAL);
        let pointer = (along.length() > 1e-6).then(|| Ray::new(j(joint::INDEX_TIP), along));
        ToolInput {
            pointer,
            select,
            grab,
            grip: Some(Pose {
                position: j(joint::PALM),
                rotation: palm_rotation(h),
            }),
            thumbstick: [0.0; 2],
        }
    }
}

/// The palm's orientation: -Z from the wrist towards the middle finger, Y across the knuckles'
/// normal, so a grabbed object turns with the hand.
fn palm_rotation(h: &HandJoints) -> glam::DQuat {
    let forward = (h.0[joint::MIDDLE_TIP] - h.0[joint::WRIST]).normalize_or_zero();
    let across = (h.0[joint::INDEX_PROXIMAL] - h.0[joint::WRIST]).normalize_or_zero();
    let up = forward.cross(across).normalize_or_zero();
    if forward == DVec3::ZERO || up == DVec3::ZERO {
        return glam::DQuat::IDENTITY;
    }
    let right = up.cross(-forward);
    glam::DQuat::from_mat3(&glam::DMat3::from_cols(right, up, -forward)).normalize()
}

fn mouse(m: &Mouse) -> ToolInput {
    ToolInput {
        pointer: Some(m.ray),
        select: m.left,
        grab: m.right,
        grip: None,
        thumbstick: [0.0; 2],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An open right hand with its thumb tip `pinch` metres from its index tip and its fingertips
    /// `curl` metres from the palm, pointing along -Z from near (0, 1.2, -0.3).
    pub fn hand(pinch: f64, curl: f64) -> HandJoints {
        let palm = DVec3::new(0.0, 1.2, -0.3);
        let mut joints = vec![palm; joint::COUNT];
        joints[joint::WRIST] = palm + DVec3::new(0.0, 0.0, 0.08);
        joints[joint::INDEX_PROXIMAL] = palm + DVec3::new(0.02, 0.0, -0.04);
        for tip in [
            joint::INDEX_TIP,
            joint::MIDDLE_TIP,
            joint::RING_TIP,
            joint::LITTLE_TIP,
        ] {
            joints[tip] = palm + DVec3::new(0.0, 0.0, -curl);
        }
        joints[joint::INDEX_TIP].x = 0.02;
        joints[joint::THUMB_TIP] = joints[joint::INDEX_TIP] + DVec3::new(pinch, 0.0, 0.0);
        HandJoints(joints)
    }

    #[test]
    fn a_jittery_pinch_and_release_selects_exactly_once() {
        let mut g = HandGestures::default();
        let mut selects = 0;
        let mut was = false;
        // Open, closing with jitter across the 15 mm threshold, held, opening with jitter across
        // 35 mm, open.
        let distances = [
            0.08, 0.05, 0.02, 0.016, 0.014, 0.017, 0.013, 0.016, 0.012, 0.02, 0.03, 0.034, 0.033,
            0.036, 0.034, 0.037, 0.05, 0.08,
        ];
        for d in distances {
            let input = g.update(&HandSource::Hand(hand(d, 0.09)));
            if input.select && !was {
                selects += 1;
            }
            was = input.select;
        }
        assert_eq!(selects, 1);
        assert!(!was, "released at the end");
    }

    #[test]
    fn a_fist_grabs_without_selecting_and_the_index_finger_points() {
        let mut g = HandGestures::default();
        let open = g.update(&HandSource::Hand(hand(0.06, 0.09)));
        assert!(!open.grab && !open.select);
        let ray = open.pointer.unwrap();
        assert!((ray.direction - DVec3::new(0.0, 0.0, -1.0)).length() < 1e-9);
        let fist = g.update(&HandSource::Hand(hand(0.005, 0.03)));
        assert!(fist.grab && !fist.select);
    }

    #[test]
    fn controllers_press_and_release_with_hysteresis() {
        let mut g = HandGestures::default();
        let pad = |trigger: f64| {
            HandSource::Controller(Controller {
                aim: Pose::IDENTITY,
                grip: Pose::IDENTITY,
                trigger,
                squeeze: 0.0,
                thumbstick: [0.0; 2],
            })
        };
        let states: Vec<bool> = [0.0, 0.5, 0.8, 0.5, 0.3, 0.2, 0.5]
            .iter()
            .map(|&t| g.update(&pad(t)).select)
            .collect();
        assert_eq!(states, [false, false, true, true, true, false, false]);
    }
}
