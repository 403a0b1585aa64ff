//! The actions medxr asks of XR controllers and the input paths that bind them on each supported
//! interaction profile (Oculus Touch, Valve Index, HTC Vive, KHR simple), as OpenXR's suggested
//! bindings take them. Plain data: the app turns it into an action set and suggestions.

/// One action of medxr's action set.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Action {
    /// Where the controller points from (the tools' ray).
    Aim,
    /// Where it is held (what a grab carries).
    Grip,
    /// Trigger: select, pick.
    Select,
    /// Squeeze: grab.
    Grab,
    /// Thumbstick or trackpad: fly and snap-turn.
    Thumbstick,
    /// Steps to the next tool (pick, ruler, angle, label, teleport).
    NextTool,
}

/// The OpenXR type of an action.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    Pose,
    /// 0..1; a boolean button bound to it reads 0 or 1 (OpenXR converts).
    Float,
    Vector2,
    Boolean,
}

impl Action {
    pub const ALL: [Action; 6] = [
        Action::Aim,
        Action::Grip,
        Action::Select,
        Action::Grab,
        Action::Thumbstick,
        Action::NextTool,
    ];

    /// The action's OpenXR name (lower case, as the spec requires).
    pub fn name(self) -> &'static str {
        match self {
            Action::Aim => "aim_pose",
            Action::Grip => "grip_pose",
            Action::Select => "select",
            Action::Grab => "grab",
            Action::Thumbstick => "thumbstick",
            Action::NextTool => "next_tool",
        }
    }

    /// What the runtime shows the user when it lists bindings.
    pub fn localized_name(self) -> &'static str {
        match self {
            Action::Aim => "Pointer",
            Action::Grip => "Hand pose",
            Action::Select => "Select / pick",
            Action::Grab => "Grab",
            Action::Thumbstick => "Fly and turn",
            Action::NextTool => "Next tool",
        }
    }

    pub fn kind(self) -> Kind {
        match self {
            Action::Aim | Action::Grip => Kind::Pose,
            Action::Select | Action::Grab => Kind::Float,
            Action::Thumbstick => Kind::Vector2,
            Action::NextTool => Kind::Boolean,
        }
    }
}

/// Which hands a binding applies to (some buttons exist on one controller only).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Hands {
    Both,
    Left,
    Right,
}

/// An interaction profile and the input, under `/user/hand/<side>/input/`, of each action.
#[derive(Debug)]
pub struct Profile {
    pub path: &'static str,
    pub device: &'static str,
    pub bindings: &'static [(Action, Hands, &'static str)],
}

pub const PROFILES: [Profile; 4] = [
    Profile {
        path: "/interaction_profiles/oculus/touch_controller",
        device: "Oculus/Meta Touch",
        bindings: &[
            (Action::Aim, Hands::Both, "aim/pose"),
            (Action::Grip, Hands::Both, "grip/pose"),
            (Action::Select, Hands::Both, "trigger/value"),
            (Action::Grab, Hands::Both, "squeeze/value"),
            (Action::Thumbstick, Hands::Both, "thumbstick"),
            (Action::NextTool, Hands::Left, "menu/click"),
        ],
    },
    Profile {
        path: "/interaction_profiles/valve/index_controller",
        device: "Valve Index",
        bindings: &[
            (Action::Aim, Hands::Both, "aim/pose"),
            (Action::Grip, Hands::Both, "grip/pose"),
            (Action::Select, Hands::Both, "trigger/value"),
            (Action::Grab, Hands::Both, "squeeze/value"),
            (Action::Thumbstick, Hands::Both, "thumbstick"),
            (Action::NextTool, Hands::Both, "b/click"),
        ],
    },
    Profile {
        path: "/interaction_profiles/htc/vive_controller",
        device: "HTC Vive",
        bindings: &[
            (Action::Aim, Hands::Both, "aim/pose"),
            (Action::Grip, Hands::Both, "grip/pose"),
            (Action::Select, Hands::Both, "trigger/value"),
            (Action::Grab, Hands::Both, "squeeze/click"),
            (Action::Thumbstick, Hands::Both, "trackpad"),
            (Action::NextTool, Hands::Both, "menu/click"),
        ],
    },
    Profile {
        path: "/interaction_profiles/khr/simple_controller",
        device: "any controller (KHR simple)",
        // Two buttons only: select picks, menu grabs (the tool is chosen on the desktop).
        bindings: &[
            (Action::Aim, Hands::Both, "aim/pose"),
            (Action::Grip, Hands::Both, "grip/pose"),
            (Action::Select, Hands::Both, "select/click"),
            (Action::Grab, Hands::Both, "menu/click"),
        ],
    },
];

/// The two hands' top-level paths, left first (the order of every per-hand list here).
pub const HAND_PATHS: [&str; 2] = ["/user/hand/left", "/user/hand/right"];

impl Profile {
    /// The full input paths that bind `action` on this profile.
    pub fn paths(&self, action: Action) -> Vec<String> {
        self.bindings
            .iter()
            .filter(|(a, ..)| *a == action)
            .flat_map(|(_, hands, input)| {
                let sides: &[usize] = match hands {
                    Hands::Both => &[0, 1],
                    Hands::Left => &[0],
                    Hands::Right => &[1],
                };
                sides
                    .iter()
                    .map(move |&side| format!("{}/input/{input}", HAND_PATHS[side]))
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The component an input path ends in, if it names one.
    fn component(path: &str) -> &str {
        path.rsplit('/').next().unwrap()
    }

    #[test]
    fn every_profile_binds_pointer_pose_select_and_grab_on_both_hands() {
        for profile in &PROFILES {
            for action in [Action::Aim, Action::Grip, Action::Select, Action::Grab] {
                let paths = profile.paths(action);
                assert_eq!(
                    paths.len(),
                    2,
                    "{} binds {action:?} as {paths:?}",
                    profile.path
                );
                assert!(paths[0].starts_with("/user/hand/left/input/"));
                assert!(paths[1].starts_with("/user/hand/right/input/"));
            }
        }
    }

    #[test]
    fn each_binding_ends_in_a_component_of_the_actions_type() {
        for profile in &PROFILES {
            for action in Action::ALL {
                for path in profile.paths(action) {
                    let ok = match action.kind() {
                        Kind::Pose => component(&path) == "pose",
                        // Analogue values, or a click OpenXR reads as 0 or 1.
                        Kind::Float => matches!(component(&path), "value" | "click"),
                        // A 2D input is named by its identifier (x and y together).
                        Kind::Vector2 => matches!(component(&path), "thumbstick" | "trackpad"),
                        Kind::Boolean => component(&path) == "click",
                    };
                    assert!(ok, "{}: {action:?} bound to {path}", profile.path);
                }
            }
        }
    }

    #[test]
    fn action_names_are_valid_openxr_names_and_unique() {
        let mut names: Vec<_> = Action::ALL.iter().map(|a| a.name()).collect();
        for name in &names {
            assert!(
                name.chars()
                    .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || "-_.".contains(c)),
                "{name}"
            );
        }
        names.sort();
        names.dedup();
        assert_eq!(names.len(), Action::ALL.len());
    }

    #[test]
    fn one_handed_buttons_bind_only_that_hand() {
        let touch = &PROFILES[0];
        assert_eq!(
            touch.paths(Action::NextTool),
            ["/user/hand/left/input/menu/click"]
        );
        // The simple profile has no thumbstick: flying needs one of the other three.
        assert!(PROFILES[3].paths(Action::Thumbstick).is_empty());
    }
}
