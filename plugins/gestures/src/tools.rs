//! The tools: pick a point on a mesh or on the volume (first hit at the iso value, inside the crop
//! box), a ruler between two picks, an angle between three, grab-and-carry with one hand, scale
//! and turn with two, fly along the pointer and snap-turn with the thumbstick, teleport to a
//! picked point, and a turntable at a set speed per axis (r = rs * dt, frame-rate independent).
//! Tools act on the scene object's placement (moving the scene is moving the user, seen from the
//! user) and report events with results.

use crate::gesture::{HandGestures, Hysteresis, ToolInput};
use crate::input::{DeviceFrame, Placement, Pose, Ray};
use crate::panel::{Panel, PanelMount};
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
    /// Bring the picked point to just in front of the head.
    Teleport,
    /// A planned path: an entry and then a target.
    Path,
    /// Remove tissue where the burr goes while select is held.
    Burr,
    /// Cut where the blade passes while select is held.
    Blade,
}

impl Tool {
    /// Every tool: the measuring ones, then the rehearsal's.
    pub const ALL: [Tool; 8] = [
        Tool::Pick,
        Tool::Ruler,
        Tool::Angle,
        Tool::Annotate,
        Tool::Teleport,
        Tool::Path,
        Tool::Burr,
        Tool::Blade,
    ];

    /// The one after this, round the list (a controller button steps through them).
    pub fn next(self) -> Tool {
        let n = Self::ALL.iter().position(|&t| t == self).unwrap_or(0);
        Self::ALL[(n + 1) % Self::ALL.len()]
    }
}

/// What the pointer can hit, in patient LPS mm.
pub struct Targets<'a> {
    pub volume: Option<&'a Volume>,
    /// Volume picks stop at the first sample at or above this value (physical units).
    pub iso: f64,
    /// Volume picks only inside this LPS box (low, high corners).
    pub crop: Option<(DVec3, DVec3)>,
    /// Voxels cut away (the volume's linear order): volume picks pass through them.
    pub removed: Option<&'a [bool]>,
    pub meshes: Vec<&'a RayMesh>,
    /// Things a grab takes hold of instead of the scene when the hand is at one.
    pub handles: Vec<Handle>,
}

/// A point (LPS) of something a hand can grab: a slicing plane, a crop-box corner, a beam. The
/// id is the caller's.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Handle {
    pub id: usize,
    pub lps: DVec3,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Hand {
    Left,
    Right,
}

#[derive(Clone, Debug, PartialEq)]
pub enum ToolEvent {
    Selected {
        hand: Hand,
    },
    Picked {
        hand: Hand,
        lps: DVec3,
    },
    Missed {
        hand: Hand,
    },
    Distance {
        mm: f64,
        from: DVec3,
        to: DVec3,
    },
    Angle {
        degrees: f64,
        at: DVec3,
    },
    Annotated {
        label: String,
        at: DVec3,
    },
    Grabbed {
        hands: usize,
    },
    Released {
        placement: Placement,
    },
    Teleported {
        lps: DVec3,
    },
    /// The path tool's two points.
    PathPlanned {
        entry: DVec3,
        target: DVec3,
    },
    /// The burr's centre this frame, select held (LPS mm).
    Burred {
        hand: Hand,
        lps: DVec3,
    },
    /// Select let go: the burr's stroke ends.
    BurrLifted {
        hand: Hand,
    },
    /// The blade this frame, select held, in LPS: its tip, the direction it reaches in from
    /// there and the direction its edge runs (unit vectors, perpendicular).
    Bladed {
        hand: Hand,
        tip: DVec3,
        along: DVec3,
        across: DVec3,
    },
    /// Select let go: the blade's cut ends.
    BladeLifted {
        hand: Hand,
    },
    HandleGrabbed {
        id: usize,
    },
    /// A grabbed handle's point now (LPS), the hand's turn since it took hold, seen in LPS,
    /// and the carrying hand's (or the mouse's) pointer ray in LPS, when it has one.
    HandleMoved {
        id: usize,
        lps: DVec3,
        turn: DQuat,
        pointer: Option<Ray>,
    },
    HandleReleased {
        id: usize,
    },
    /// The hand's pointer is on the panel at `uv` (fractions from its top-left corner), its
    /// select held or not; a select there goes to the panel, not to the scene.
    Panel {
        hand: Hand,
        uv: [f64; 2],
        pressed: bool,
    },
    /// The hand's pointer left the panel.
    PanelLeft {
        hand: Hand,
    },
    /// A snap turn of the user, positive to the right (the scene turns the other way about the
    /// head).
    Turned {
        degrees: f64,
    },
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
            Self::Teleported { lps } => write!(f, "teleport to {} mm LPS", p(lps)),
            Self::PathPlanned { entry, target } => write!(
                f,
                "path from {} to {} mm LPS, {:.2} mm long",
                p(entry),
                p(target),
                entry.distance(*target)
            ),
            Self::Burred { hand, lps } => write!(f, "burr at {} mm LPS ({hand:?} hand)", p(lps)),
            Self::BurrLifted { hand } => write!(f, "burr lifted ({hand:?} hand)"),
            Self::Bladed {
                hand,
                tip,
                along,
                across,
            } => write!(
                f,
                "blade at {} mm LPS reaching {}, edge along {} ({hand:?} hand)",
                p(tip),
                p(along),
                p(across)
            ),
            Self::BladeLifted { hand } => write!(f, "blade lifted ({hand:?} hand)"),
            Self::HandleGrabbed { id } => write!(f, "grab handle {id}"),
            Self::HandleMoved { id, lps, turn, .. } => write!(
                f,
                "handle {id} at {} mm LPS, turned {:.1} deg",
                p(lps),
                turn.angle_between(DQuat::IDENTITY).to_degrees()
            ),
            Self::HandleReleased { id } => write!(f, "release handle {id}"),
            Self::Turned { degrees } => write!(f, "turn {degrees:+.0} deg"),
            Self::Panel { hand, uv, pressed } => write!(
                f,
                "panel at ({:.2}, {:.2}){} ({hand:?} hand)",
                uv[0],
                uv[1],
                if *pressed { " pressed" } else { "" }
            ),
            Self::PanelLeft { hand } => write!(f, "off the panel ({hand:?} hand)"),
        }
    }
}

/// Distance (m) at which the mouse holds what it grabbed along its ray.
const MOUSE_HOLD_M: f64 = 0.6;
/// Flying speed at full thumbstick deflection (m/s), and the deflection below which it rests.
pub const FLY_SPEED_M_S: f64 = 1.0;
const STICK_DEAD_ZONE: f64 = 0.2;
/// A snap turn's angle; the stick turns once when pushed sideways past 0.7 and re-arms below 0.3
/// (smooth turning makes many users sick).
pub const SNAP_TURN_DEG: f64 = 30.0;
/// A hand takes hold of a handle within this distance (m) of its grip; the mouse, of one within
/// this distance of its ray.
pub const HANDLE_REACH_M: f64 = 0.06;
pub const MOUSE_HANDLE_REACH_M: f64 = 0.012;
/// Teleporting brings the picked point this far in front of the head.
pub const TELEPORT_DISTANCE_M: f64 = 0.4;

/// A handle held by one hand.
#[derive(Clone, Copy, Debug, PartialEq)]
struct HandleGrab {
    hand: usize,
    id: usize,
    /// The hand when it took hold, and the handle's room position then.
    from: Pose,
    start: DVec3,
    /// For the mouse: how far along its ray the handle is held.
    along_ray: Option<f64>,
}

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
    /// Whether the tools may move the scene (grabs away from every handle, teleports, flying
    /// and snap turns): the desktop, whose view does not follow the placement, turns this off,
    /// so its picks stay where its view shows them.
    pub moves_scene: bool,
    /// Turntable speed about the world's X, Y and Z axes, degrees per second, and the LPS point
    /// it turns the scene about (the volume's centre, say).
    pub turntable: DVec3,
    pub pivot_lps: DVec3,
    pub picks: Vec<DVec3>,
    /// Labels placed so far by the annotate tool, and the text the next one gets (else it is
    /// numbered: P1, P2, ...).
    pub labels: usize,
    pub next_label: Option<String>,
    /// The panel in the headset, and where it was this frame (None: not shown or its hand
    /// untracked).
    pub panel: Option<Panel>,
    pub panel_pose: Option<Pose>,
    on_panel: [bool; 2],
    gestures: [HandGestures; 2],
    previous: [ToolInput; 2],
    /// Each hand's last blade tip while select is held: the mouse's blade edge runs the way it
    /// moves.
    blade_tips: [Option<DVec3>; 2],
    grab: Grab,
    handle: Option<HandleGrab>,
    snap: [Hysteresis; 2],
}

impl Tools {
    pub fn new(tool: Tool, placement: Placement) -> Self {
        Self {
            tool,
            placement,
            moves_scene: true,
            turntable: DVec3::ZERO,
            pivot_lps: DVec3::ZERO,
            picks: Vec::new(),
            labels: 0,
            next_label: None,
            panel: None,
            panel_pose: None,
            on_panel: [false; 2],
            gestures: Default::default(),
            previous: [ToolInput::NONE; 2],
            blade_tips: [None; 2],
            grab: Grab::None,
            handle: None,
            snap: [Hysteresis::new(0.7, 0.3); 2],
        }
    }

    /// One frame: gestures from the devices, then selects, grabs, flying and the turntable.
    pub fn step(&mut self, frame: &DeviceFrame, dt: f64, targets: &Targets) -> Vec<ToolEvent> {
        let inputs = [
            self.gestures[0].update(&frame.left),
            self.gestures[1].update(&frame.right),
        ];
        let mut events = Vec::new();
        self.panel_pose = self
            .panel
            .and_then(|panel| panel.pose(inputs[0].grip.as_ref()));
        for (n, input) in inputs.iter().enumerate() {
            let hand = if n == 0 { Hand::Left } else { Hand::Right };
            if self.point_at_panel(n, input, &mut events) {
                continue;
            }
            if input.select && !self.previous[n].select {
                events.push(ToolEvent::Selected { hand });
                if let Some(ray) = input.pointer {
                    events.extend(self.select(hand, input, &ray, &frame.head, targets));
                }
            }
            if self.tool == Tool::Burr {
                events.extend(self.burr(hand, input, &self.previous[n], targets));
            }
            if self.tool == Tool::Blade {
                events.extend(self.blade(n, input, targets));
            }
        }
        self.update_handle(&inputs, targets, &mut events);
        let mut scene_inputs = inputs;
        for (n, input) in scene_inputs.iter_mut().enumerate() {
            if !self.moves_scene || self.handle.is_some_and(|h| h.hand == n) {
                input.grab = false;
            }
        }
        self.update_grab(&scene_inputs, &mut events);
        if self.moves_scene && self.grab == Grab::None && self.handle.is_none() {
            for (n, input) in inputs.iter().enumerate() {
                events.extend(self.fly(n, input, &frame.head, dt));
            }
        }
        if self.turntable != DVec3::ZERO && self.grab == Grab::None {
            let r = self.turntable * dt;
            let turn = DQuat::from_euler(
                glam::EulerRot::XYZ,
                r.x.to_radians(),
                r.y.to_radians(),
                r.z.to_radians(),
            );
            let pivot = self.placement.world_of(self.pivot_lps);
            self.placement.position = pivot + turn * (self.placement.position - pivot);
            self.placement.rotation = (turn * self.placement.rotation).normalize();
        }
        self.previous = inputs;
        events
    }

    /// Panel events for a hand whose pointer is on the panel (not the hand that holds it);
    /// whether it is.
    fn point_at_panel(&mut self, n: usize, input: &ToolInput, events: &mut Vec<ToolEvent>) -> bool {
        let hand = if n == 0 { Hand::Left } else { Hand::Right };
        let holds_it = n == 0 && self.panel.is_some_and(|p| p.mount == PanelMount::LeftHand);
        let hit = match (self.panel, self.panel_pose, input.pointer) {
            (Some(panel), Some(pose), Some(ray)) if !holds_it => panel.hit(&pose, &ray),
            _ => None,
        };
        let was_on = std::mem::replace(&mut self.on_panel[n], hit.is_some());
        match hit {
            Some((_, uv)) => events.push(ToolEvent::Panel {
                hand,
                uv,
                pressed: input.select,
            }),
            None if was_on => events.push(ToolEvent::PanelLeft { hand }),
            None => {}
        }
        hit.is_some()
    }

    /// Where a tool that works inside the volume acts: a tracked hand's or controller's
    /// pointer tip, or for the mouse the first hit under it.
    fn tip(&self, input: &ToolInput, ray: &Ray, targets: &Targets) -> Option<DVec3> {
        if input.grip.is_some() {
            Some(self.placement.lps_of(ray.origin))
        } else {
            pick(&self.placement.ray_in_lps(ray), targets)
        }
    }

    fn burr(
        &self,
        hand: Hand,
        input: &ToolInput,
        previous: &ToolInput,
        targets: &Targets,
    ) -> Option<ToolEvent> {
        match (input.select, previous.select) {
            // The mouse's burr stays where it is while the mouse does: each frame's first hit
            // would otherwise drill on through what the last frame cut.
            (true, true) if input.grip.is_none() && input.pointer == previous.pointer => None,
            (true, _) => {
                let lps = self.tip(input, &input.pointer?, targets)?;
                Some(ToolEvent::Burred { hand, lps })
            }
            (false, true) => Some(ToolEvent::BurrLifted { hand }),
            (false, false) => None,
        }
    }

    /// The blade held by a tracked hand or controller: its tip at the pointer's tip, reaching
    /// along the pointer, its edge along the hand's up. The mouse's: its tip at the first hit
    /// under the pointer, reaching in along the view ray, its edge along the way the pointer
    /// moves (so a drag cuts a slit along its path), and still while the mouse is.
    fn blade(&mut self, n: usize, input: &ToolInput, targets: &Targets) -> Option<ToolEvent> {
        let hand = if n == 0 { Hand::Left } else { Hand::Right };
        let previous = self.previous[n];
        if !input.select {
            let was_cutting = self.blade_tips[n].take().is_some();
            return (previous.select && was_cutting).then_some(ToolEvent::BladeLifted { hand });
        }
        if previous.select && input.grip.is_none() && input.pointer == previous.pointer {
            return None;
        }
        let ray = input.pointer?;
        // The mouse's blade rides on the surface as it was: through the slit it has just cut,
        // the first hit would fall to whatever lies behind, and the blade with it.
        let uncut = Targets {
            removed: None,
            meshes: targets.meshes.clone(),
            handles: Vec::new(),
            ..*targets
        };
        let tip = self.tip(input, &ray, &uncut)?;
        let along = self.placement.ray_in_lps(&ray).direction.normalize();
        let edge = match input.grip {
            Some(grip) => {
                let up = grip.position + grip.rotation * DVec3::Y;
                self.placement.lps_of(up) - self.placement.lps_of(grip.position)
            }
            None => self.blade_tips[n].map_or(DVec3::ZERO, |last| tip - last),
        };
        let across = edge - along * edge.dot(along);
        let across = if across.length() > 1e-6 {
            across.normalize()
        } else {
            along.any_orthonormal_vector()
        };
        self.blade_tips[n] = Some(tip);
        Some(ToolEvent::Bladed {
            hand,
            tip,
            along,
            across,
        })
    }

    fn select(
        &mut self,
        hand: Hand,
        input: &ToolInput,
        ray: &Ray,
        head: &Pose,
        targets: &Targets,
    ) -> Vec<ToolEvent> {
        let hit = match self.tool {
            // The burr and the blade report where they are every frame they are held, not once.
            Tool::Burr | Tool::Blade => return Vec::new(),
            // Path points go where the tip is: a target inside the volume.
            Tool::Path => self.tip(input, ray, targets),
            _ => pick(&self.placement.ray_in_lps(ray), targets),
        };
        let Some(lps) = hit else {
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
            (Tool::Path, [entry, target]) => {
                events.push(ToolEvent::PathPlanned {
                    entry: *entry,
                    target: *target,
                });
                self.picks.clear();
            }
            (Tool::Pick, _) => self.picks.clear(),
            (Tool::Annotate, _) => {
                self.labels += 1;
                let label = self
                    .next_label
                    .take()
                    .filter(|t| !t.trim().is_empty())
                    .unwrap_or_else(|| format!("P{}", self.labels));
                events.push(ToolEvent::Annotated { label, at: lps });
                self.picks.clear();
            }
            (Tool::Teleport, _) if self.moves_scene => {
                let hit = self.placement.world_of(lps);
                let toward = (hit - head.position).normalize_or(ray.direction);
                self.placement.position += head.position + toward * TELEPORT_DISTANCE_M - hit;
                events.push(ToolEvent::Teleported { lps });
                self.picks.clear();
            }
            _ => {}
        }
        events
    }

    /// The thumbstick: forward flies along the pointer (the scene comes towards the user),
    /// sideways snap-turns the user about the head's vertical.
    fn fly(&mut self, hand: usize, input: &ToolInput, head: &Pose, dt: f64) -> Option<ToolEvent> {
        let [x, y] = input.thumbstick;
        if let Some(ray) = input.pointer.filter(|_| y.abs() > STICK_DEAD_ZONE) {
            self.placement.position -= ray.direction * (y * FLY_SPEED_M_S * dt);
        }
        let was_turning = self.snap[hand].state;
        if !self.snap[hand].update(x.abs()) || was_turning {
            return None;
        }
        // Turning the user right (clockwise seen from above) turns the scene anticlockwise, a
        // positive turn about +Y, about the head.
        let degrees = SNAP_TURN_DEG * x.signum();
        let turn = DQuat::from_rotation_y(degrees.to_radians());
        self.placement.position = head.position + turn * (self.placement.position - head.position);
        self.placement.rotation = (turn * self.placement.rotation).normalize();
        Some(ToolEvent::Turned { degrees })
    }

    /// Takes hold of the handle nearest a hand that starts a grab (when one is within reach),
    /// moves it with the hand, lets go when the grab ends.
    fn update_handle(
        &mut self,
        inputs: &[ToolInput; 2],
        targets: &Targets,
        events: &mut Vec<ToolEvent>,
    ) {
        if let Some(held) = self.handle {
            let input = &inputs[held.hand];
            let pose = match (held.along_ray, input.pointer) {
                (Some(t), Some(ray)) => Some(Pose::at(ray.at(t))),
                (Some(_), None) => None,
                (None, _) => input.grip,
            };
            match pose.filter(|_| input.grab) {
                Some(pose) => {
                    let room = held.start + (pose.position - held.from.position);
                    events.push(ToolEvent::HandleMoved {
                        id: held.id,
                        lps: self.placement.lps_of(room),
                        turn: self
                            .placement
                            .turn_in_lps(pose.rotation * held.from.rotation.inverse()),
                        pointer: input.pointer.map(|ray| self.placement.ray_in_lps(&ray)),
                    });
                }
                None => {
                    events.push(ToolEvent::HandleReleased { id: held.id });
                    self.handle = None;
                }
            }
            return;
        }
        for (n, input) in inputs.iter().enumerate() {
            if !input.grab || self.previous[n].grab {
                continue;
            }
            let nearest = targets
                .handles
                .iter()
                .filter_map(|h| {
                    let at = self.placement.world_of(h.lps);
                    match (input.grip, input.pointer) {
                        (Some(grip), _) => {
                            let d = grip.position.distance(at);
                            (d <= HANDLE_REACH_M).then_some((d, h, grip, None))
                        }
                        (None, Some(ray)) => {
                            let t = (at - ray.origin).dot(ray.direction);
                            let d = ray.at(t).distance(at);
                            (t > 0.0 && d <= MOUSE_HANDLE_REACH_M).then_some((
                                d,
                                h,
                                Pose::at(ray.at(t)),
                                Some(t),
                            ))
                        }
                        (None, None) => None,
                    }
                })
                .min_by(|a, b| a.0.total_cmp(&b.0));
            if let Some((_, h, from, along_ray)) = nearest {
                self.handle = Some(HandleGrab {
                    hand: n,
                    id: h.id,
                    from,
                    start: self.placement.world_of(h.lps),
                    along_ray,
                });
                events.push(ToolEvent::HandleGrabbed { id: h.id });
                return;
            }
        }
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
    let volume = targets.volume.and_then(|v| volume_hit(v, ray, targets));
    match (mesh, volume) {
        (Some(m), Some(v)) => Some(ray.at(m.min(v))),
        (Some(t), None) | (None, Some(t)) => Some(ray.at(t)),
        (None, None) => None,
    }
}

/// Where the ray first reaches the iso value inside the volume (and the crop box, outside what
/// was cut away), refined by bisection.
fn volume_hit(volume: &Volume, ray: &Ray, targets: &Targets) -> Option<f64> {
    let iso = targets.iso;
    let g = &volume.geometry;
    let (mut lo, mut hi) = g.bounds_lps();
    if let Some((a, b)) = targets.crop {
        lo = lo.max(a.min(b));
        hi = hi.min(a.max(b));
    }
    let (t0, t1) =
        medxr_volume::geometry::ray_box(ray.origin, ray.direction, lo, hi, f64::INFINITY)?;
    let step = 0.25 * volume.geometry.spacing.min_element();
    let cut = |p: DVec3| {
        targets.removed.is_some_and(|removed| {
            g.nearest_voxel(p)
                .is_some_and(|[i, j, k]| removed[g.linear_index(i, j, k)])
        })
    };
    let value = |t: f64| {
        let p = ray.at(t);
        if cut(p) { None } else { volume.sample_lps(p) }
    };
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
    use crate::input::{Controller, HandSource, Mouse};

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

    /// The volume to pick on at iso 0, nothing else.
    fn on_volume(v: &Volume) -> Targets<'_> {
        Targets {
            volume: Some(v),
            iso: 0.0,
            crop: None,
            removed: None,
            meshes: Vec::new(),
            handles: Vec::new(),
        }
    }

    /// A trigger press and release of the right controller at `from`, aimed at `at`, starting
    /// at `time`: the two frames' events.
    fn click(
        tools: &mut Tools,
        time: f64,
        from: DVec3,
        at: DVec3,
        targets: &Targets,
    ) -> Vec<ToolEvent> {
        [1.0, 0.0]
            .into_iter()
            .enumerate()
            .flat_map(|(n, trigger)| {
                let right = controller(from, at, trigger, 0.0);
                tools.step(
                    &frame(time + n as f64 * 0.011, HandSource::Absent, right),
                    0.011,
                    targets,
                )
            })
            .collect()
    }

    fn no_targets() -> Targets<'static> {
        Targets {
            volume: None,
            iso: 0.0,
            crop: None,
            removed: None,
            meshes: Vec::new(),
            handles: Vec::new(),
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
        let pivot = DVec3::new(10.0, -150.0, 40.0);
        let run = |hz: f64| {
            let mut tools = Tools::new(Tool::Pick, Placement::default());
            tools.turntable = DVec3::new(0.0, 30.0, 0.0);
            tools.pivot_lps = pivot;
            let t = no_targets();
            for n in 0..(2.0 * hz) as usize {
                tools.step(
                    &frame(n as f64 / hz, HandSource::Absent, HandSource::Absent),
                    1.0 / hz,
                    &t,
                );
            }
            tools.placement
        };
        let (fast, slow) = (run(90.0), run(30.0));
        assert!(fast.rotation.angle_between(slow.rotation) < 1e-9);
        assert!((fast.rotation.angle_between(DQuat::IDENTITY).to_degrees() - 60.0).abs() < 1e-9);
        // It turns about the pivot, which stays put.
        let still = Placement::default().world_of(pivot);
        assert!((fast.world_of(pivot) - still).length() < 1e-12);
        assert!((fast.position - slow.position).length() < 1e-12);
    }

    /// A 40 mm cube of "bone" (1000) in air (-1000), centred on the LPS origin.
    fn cube() -> Volume {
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
        Volume::new(
            g,
            medxr_volume::Voxels::I16(voxels),
            medxr_volume::Rescale::IDENTITY,
            medxr_volume::Modality::Ct,
            "cube",
        )
        .unwrap()
    }

    #[test]
    fn a_path_takes_a_controllers_tip_inside_the_volume_and_the_mouses_first_hit() {
        let v = cube();
        let targets = on_volume(&v);
        let placement = Placement::default();
        let mut tools = Tools::new(Tool::Path, placement);
        // The controller's tip at two points inside the cube (its ray would hit the surface).
        let (entry, target) = (DVec3::new(5.0, -10.0, 0.0), DVec3::new(-3.0, 4.0, 2.0));
        let aim = |p: DVec3| placement.world_of(p + DVec3::new(0.0, 100.0, 0.0));
        let mut events = click(
            &mut tools,
            0.0,
            placement.world_of(entry),
            aim(entry),
            &targets,
        );
        events.extend(click(
            &mut tools,
            0.1,
            placement.world_of(target),
            aim(target),
            &targets,
        ));
        let planned: Vec<_> = events
            .iter()
            .filter_map(|e| match e {
                ToolEvent::PathPlanned { entry, target } => Some((*entry, *target)),
                _ => None,
            })
            .collect();
        assert_eq!(planned.len(), 1, "{events:?}");
        assert!((planned[0].0 - entry).length() < 1e-9 && (planned[0].1 - target).length() < 1e-9);
        // The mouse picks where its ray first reaches the iso value: the cube's faces.
        let mut tools = Tools::new(Tool::Path, placement);
        let eye = placement.world_of(DVec3::new(-100.0, 0.0, 0.0));
        let mouse = |toward: DVec3, left: bool| {
            HandSource::Mouse(Mouse {
                ray: Ray::new(eye, placement.world_of(toward) - eye),
                left,
                right: false,
            })
        };
        let mut events = Vec::new();
        for (n, (toward, left)) in [
            (DVec3::ZERO, true),
            (DVec3::ZERO, false),
            (DVec3::new(0.0, 5.0, 5.0), true),
        ]
        .into_iter()
        .enumerate()
        {
            let f = frame(n as f64 * 0.02, HandSource::Absent, mouse(toward, left));
            events.extend(tools.step(&f, 0.02, &targets));
        }
        let Some(ToolEvent::PathPlanned { entry, target }) = events.last() else {
            panic!("{events:?}");
        };
        assert!(
            (entry.x + 20.0).abs() < 0.6 && entry.y.abs() < 1e-6,
            "{entry}"
        );
        assert!((target.x + 20.0).abs() < 0.6 && target.y > 0.0, "{target}");
    }

    #[test]
    fn the_burr_reports_its_tip_every_frame_it_is_held_and_when_it_is_lifted() {
        let v = cube();
        let targets = on_volume(&v);
        let placement = Placement::default();
        let mut tools = Tools::new(Tool::Burr, placement);
        let mut events = Vec::new();
        for (n, (x, trigger)) in [(0.0, 0.0), (0.0, 1.0), (4.0, 1.0), (8.0, 1.0), (8.0, 0.0)]
            .into_iter()
            .enumerate()
        {
            let tip = placement.world_of(DVec3::new(x, 0.0, 0.0));
            let right = controller(tip, tip - DVec3::Z, trigger, 0.0);
            events.extend(tools.step(
                &frame(n as f64 * 0.011, HandSource::Absent, right),
                0.011,
                &targets,
            ));
        }
        let dabs: Vec<f64> = events
            .iter()
            .filter_map(|e| match e {
                ToolEvent::Burred { lps, .. } => Some(lps.x),
                _ => None,
            })
            .collect();
        assert_eq!(dabs.len(), 3, "{events:?}");
        assert!(
            dabs.iter()
                .zip([0.0, 4.0, 8.0])
                .all(|(d, x)| (d - x).abs() < 1e-9)
        );
        assert!(matches!(
            events.last(),
            Some(ToolEvent::BurrLifted { hand: Hand::Right })
        ));
        assert!(!events.iter().any(|e| matches!(e, ToolEvent::Picked { .. })));
    }

    #[test]
    fn the_blade_follows_the_controller_and_the_mouse_drags_its_edge_along_its_path() {
        let v = cube();
        let targets = on_volume(&v);
        let placement = Placement::default();
        let mut tools = Tools::new(Tool::Blade, placement);
        let mut events = Vec::new();
        for (n, (x, trigger)) in [(0.0, 1.0), (4.0, 1.0), (4.0, 0.0)].into_iter().enumerate() {
            let tip = placement.world_of(DVec3::new(x, 0.0, 0.0));
            let right = controller(tip, tip - DVec3::Z, trigger, 0.0);
            events.extend(tools.step(
                &frame(n as f64 * 0.011, HandSource::Absent, right),
                0.011,
                &targets,
            ));
        }
        let blades: Vec<(DVec3, DVec3, DVec3)> = events
            .iter()
            .filter_map(|e| match e {
                ToolEvent::Bladed {
                    tip, along, across, ..
                } => Some((*tip, *along, *across)),
                _ => None,
            })
            .collect();
        assert_eq!(blades.len(), 2, "{events:?}");
        let world_to_lps =
            |d: DVec3| (placement.lps_of(d) - placement.lps_of(DVec3::ZERO)).normalize();
        for ((tip, along, across), x) in blades.iter().zip([0.0, 4.0]) {
            assert!(tip.distance(DVec3::new(x, 0.0, 0.0)) < 1e-9, "{tip}");
            assert!(along.distance(world_to_lps(-DVec3::Z)) < 1e-9, "{along}");
            assert!(across.distance(world_to_lps(DVec3::Y)) < 1e-9, "{across}");
        }
        assert!(matches!(
            events.last(),
            Some(ToolEvent::BladeLifted { hand: Hand::Right })
        ));
        assert!(!events.iter().any(|e| matches!(e, ToolEvent::Picked { .. })));

        // The mouse: pressed at the cube's face, dragged along it; the edge runs the way it went.
        // The blade rides on the face as it was, though the cube is cut away wherever it looks.
        let everything_cut = vec![true; v.geometry.voxel_count()];
        let targets = Targets {
            removed: Some(&everything_cut),
            ..on_volume(&v)
        };
        let mut tools = Tools::new(Tool::Blade, placement);
        let mouse = |toward: DVec3, left: bool| {
            HandSource::Mouse(Mouse {
                ray: Ray::new(
                    DVec3::new(0.0, 0.0, 1.0),
                    toward - DVec3::new(0.0, 0.0, 1.0),
                ),
                left,
                right: false,
            })
        };
        let mut events = Vec::new();
        for (n, (toward, left)) in [
            (DVec3::ZERO, true),
            (DVec3::ZERO, true),
            (DVec3::new(0.005, 0.0, 0.0), true),
            (DVec3::new(0.005, 0.0, 0.0), false),
        ]
        .into_iter()
        .enumerate()
        {
            let f = frame(n as f64 * 0.02, HandSource::Absent, mouse(toward, left));
            events.extend(tools.step(&f, 0.02, &targets));
        }
        let blades: Vec<(DVec3, DVec3)> = events
            .iter()
            .filter_map(|e| match e {
                ToolEvent::Bladed { tip, across, .. } => Some((*tip, *across)),
                _ => None,
            })
            .collect();
        // Still for a frame: one event for the first two; then the drag.
        assert_eq!(blades.len(), 2, "{events:?}");
        let moved = (blades[1].0 - blades[0].0).normalize();
        assert!(blades[1].1.dot(moved).abs() > 0.99, "{blades:?}");
        assert!(matches!(events.last(), Some(ToolEvent::BladeLifted { .. })));
    }

    #[test]
    fn the_ruler_measures_between_two_picks_and_the_angle_between_three() {
        // Picked from three sides.
        let v = cube();
        let targets = on_volume(&v);
        let mut tools = Tools::new(Tool::Ruler, Placement::default());
        let placement = tools.placement;
        // Rays in LPS along +x and -x through the centre, given as world rays.
        let world_ray = |from: DVec3, to: DVec3| (placement.world_of(from), placement.world_of(to));
        let mut time = 0.0;
        let mut press = |tools: &mut Tools, (origin, target): (DVec3, DVec3)| {
            time += 0.022;
            click(tools, time, origin, target, &targets)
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
        // A label with a text of its own, once; the next is numbered again.
        tools.next_label = Some("nodule".into());
        let named = press(
            &mut tools,
            world_ray(DVec3::new(-100.0, 0.0, 0.0), DVec3::ZERO),
        );
        let numbered = press(
            &mut tools,
            world_ray(DVec3::new(-100.0, 0.0, 0.0), DVec3::ZERO),
        );
        let text = |events: &[ToolEvent]| {
            events.iter().find_map(|e| match e {
                ToolEvent::Annotated { label, .. } => Some(label.clone()),
                _ => None,
            })
        };
        assert_eq!(text(&named).as_deref(), Some("nodule"));
        assert_eq!(text(&numbered).as_deref(), Some("P4"));
        let miss = press(
            &mut tools,
            world_ray(DVec3::new(0.0, 500.0, 500.0), DVec3::new(0.0, 600.0, 500.0)),
        );
        assert!(miss.contains(&ToolEvent::Missed { hand: Hand::Right }));
    }

    fn stick(position: DVec3, toward: DVec3, thumbstick: [f64; 2]) -> HandSource {
        let HandSource::Controller(c) = controller(position, toward, 0.0, 0.0) else {
            unreachable!()
        };
        HandSource::Controller(Controller { thumbstick, ..c })
    }

    #[test]
    fn the_thumbstick_flies_along_the_pointer_at_its_speed_whatever_the_frame_rate() {
        let start = Placement {
            position: DVec3::new(0.0, 1.2, -2.0),
            ..Default::default()
        };
        let run = |hz: f64| {
            let mut tools = Tools::new(Tool::Pick, start);
            let t = no_targets();
            let hand = DVec3::new(0.2, 1.2, -0.3);
            // Pointing along -Z at three quarters deflection, for 2 s.
            let right = stick(hand, hand - DVec3::Z, [0.0, 0.75]);
            for n in 0..(2.0 * hz) as usize {
                tools.step(
                    &frame(n as f64 / hz, HandSource::Absent, right.clone()),
                    1.0 / hz,
                    &t,
                );
            }
            tools.placement.position
        };
        let (fast, slow) = (run(90.0), run(30.0));
        assert!((fast - slow).length() < 1e-9);
        // Flying 1.5 m forwards brings the scene 1.5 m closer.
        let expected = start.position + DVec3::Z * (0.75 * FLY_SPEED_M_S * 2.0);
        assert!((fast - expected).length() < 1e-9, "{fast}");
    }

    #[test]
    fn a_sideways_stick_snap_turns_once_about_the_head_until_it_recentres() {
        let start = Placement {
            position: DVec3::new(0.0, 1.6, -1.0),
            ..Default::default()
        };
        let mut tools = Tools::new(Tool::Pick, start);
        let t = no_targets();
        let hand = DVec3::new(0.2, 1.2, -0.3);
        let mut events = Vec::new();
        // Pushed right and held, wobbling around the threshold, then released and pushed again.
        for (n, x) in [0.8, 0.9, 0.65, 0.8, 0.1, 0.0, 0.75].iter().enumerate() {
            let right = stick(hand, hand - DVec3::Z, [*x, 0.0]);
            events.extend(tools.step(
                &frame(n as f64 * 0.011, HandSource::Absent, right),
                0.011,
                &t,
            ));
        }
        assert_eq!(
            events,
            [
                ToolEvent::Turned {
                    degrees: SNAP_TURN_DEG
                },
                ToolEvent::Turned {
                    degrees: SNAP_TURN_DEG
                }
            ]
        );
        // The user turned right 60 degrees: the scene, 1 m ahead of the head, is now 60 degrees
        // to the user's left of where it was, still 1 m away.
        let head = DVec3::new(0.0, 1.6, 0.5);
        let offset = tools.placement.position - head;
        let expected = DQuat::from_rotation_y(60f64.to_radians()) * (start.position - head);
        assert!((offset - expected).length() < 1e-9, "{offset}");
        assert!(offset.x < 0.0);
    }

    #[test]
    fn teleport_brings_the_picked_point_in_front_of_the_head() {
        let v = cube();
        let targets = on_volume(&v);
        let start = Placement {
            position: DVec3::new(0.0, 1.2, -3.0),
            ..Default::default()
        };
        let mut tools = Tools::new(Tool::Teleport, start);
        // From the left of the head, point at the cube's anterior face (LPS y = -20 mm).
        let hand = DVec3::new(-0.3, 1.2, 0.3);
        let face = start.world_of(DVec3::new(0.0, -20.0, 0.0));
        let events = click(&mut tools, 0.0, hand, face, &targets);
        let Some(ToolEvent::Teleported { lps }) = events
            .iter()
            .find(|e| matches!(e, ToolEvent::Teleported { .. }))
        else {
            panic!("{events:?}");
        };
        assert!(lps.distance(DVec3::new(0.0, -20.0, 0.0)) < 0.1, "{lps}");
        let head = DVec3::new(0.0, 1.6, 0.5);
        let now = tools.placement.world_of(*lps);
        assert!((now.distance(head) - TELEPORT_DISTANCE_M).abs() < 1e-9);
        // Straight ahead of where it was, seen from the head; the scene is not turned or scaled.
        assert!((now - head).normalize().dot((face - head).normalize()) > 1.0 - 1e-4);
        assert_eq!(tools.placement.rotation, start.rotation);
        // Where the view does not follow the placement (the desktop), a teleport only picks and
        // the thumbstick flies nowhere: picks stay where the view shows them.
        let mut fixed = Tools::new(Tool::Teleport, start);
        fixed.moves_scene = false;
        let events = click(&mut fixed, 0.0, hand, face, &targets);
        fixed.step(
            &frame(0.1, HandSource::Absent, stick(hand, face, [0.9, 1.0])),
            0.5,
            &targets,
        );
        assert!(events.iter().any(|e| matches!(e, ToolEvent::Picked { .. })));
        assert!(
            !events
                .iter()
                .any(|e| matches!(e, ToolEvent::Teleported { .. }))
        );
        assert_eq!(fixed.placement, start);
    }

    #[test]
    fn a_select_on_the_hand_panel_presses_the_panel_and_picks_nothing_behind_it() {
        let v = cube();
        let targets = on_volume(&v);
        // The cube 0.5 m ahead; the panel held up in the left hand between it and the right.
        let start = Placement {
            position: DVec3::new(0.0, 1.2, -0.8),
            ..Default::default()
        };
        let mut tools = Tools::new(Tool::Pick, start);
        tools.panel = Some(Panel::on_left_hand());
        let grip = DVec3::new(0.0, 1.08, -0.26);
        let left = controller(grip, grip - DVec3::Z, 0.0, 0.0);
        let mut t = 0.0;
        let mut step = |tools: &mut Tools, from: DVec3, aim_at: DVec3, trigger: f64| {
            t += 0.011;
            let right = controller(from, aim_at, trigger, 0.0);
            tools.step(&frame(t, left.clone(), right), 0.011, &targets)
        };
        let (ahead, beside) = (DVec3::new(0.0, 1.2, 0.0), DVec3::new(0.3, 1.2, 0.0));
        let panel_centre = DVec3::new(0.0, 1.2, -0.3);
        let mut events = step(&mut tools, ahead, panel_centre, 0.0);
        events.extend(step(&mut tools, ahead, panel_centre, 1.0));
        events.extend(step(&mut tools, ahead, panel_centre, 0.0));
        let presses: Vec<bool> = events
            .iter()
            .map(|e| match e {
                ToolEvent::Panel {
                    hand: Hand::Right,
                    uv,
                    pressed,
                } => {
                    // Aimed at the panel's centre: the middle of its face.
                    assert!(
                        (uv[0] - 0.5).abs() < 0.01 && (uv[1] - 0.5).abs() < 0.1,
                        "{uv:?}"
                    );
                    *pressed
                }
                other => panic!("only panel events expected: {other:?}"),
            })
            .collect();
        assert_eq!(presses, [false, true, false]);
        // From beside the panel, at the cube: off the panel, and the select picks.
        let cube = start.world_of(DVec3::ZERO);
        let off = step(&mut tools, beside, cube, 0.0);
        assert_eq!(off, [ToolEvent::PanelLeft { hand: Hand::Right }]);
        let pick = step(&mut tools, beside, cube, 1.0);
        assert!(
            pick.iter().any(|e| matches!(e, ToolEvent::Picked { .. })),
            "{pick:?}"
        );
    }

    #[test]
    fn a_grab_at_a_handle_moves_and_turns_the_handle_and_leaves_the_scene_where_it_is() {
        let start = Placement {
            position: DVec3::new(0.0, 1.2, -0.5),
            ..Default::default()
        };
        let mut tools = Tools::new(Tool::Pick, start);
        let plane_centre = DVec3::new(0.0, 0.0, 30.0);
        let targets = Targets {
            volume: None,
            iso: 0.0,
            crop: None,
            removed: None,
            meshes: Vec::new(),
            handles: vec![
                Handle {
                    id: 7,
                    lps: plane_centre,
                },
                Handle {
                    id: 8,
                    lps: DVec3::new(0.0, 0.0, -200.0),
                },
            ],
        };
        // The hand 2 cm from the plane's handle (in the room), squeezing.
        let at = start.world_of(plane_centre) + DVec3::new(0.02, 0.0, 0.0);
        let hand =
            |p: DVec3, forward: DVec3, squeeze: f64| controller(p, p + forward, 0.0, squeeze);
        let events = tools.step(
            &frame(0.0, HandSource::Absent, hand(at, -DVec3::Z, 1.0)),
            0.011,
            &targets,
        );
        assert_eq!(events, [ToolEvent::HandleGrabbed { id: 7 }]);
        // 5 cm to the patient's left (room +X) and a quarter turn about the room's vertical.
        let moved = at + DVec3::new(0.05, 0.0, 0.0);
        let events = tools.step(
            &frame(0.1, HandSource::Absent, hand(moved, -DVec3::X, 1.0)),
            0.011,
            &targets,
        );
        let [
            ToolEvent::HandleMoved {
                id: 7, lps, turn, ..
            },
        ] = events[..]
        else {
            panic!("{events:?}");
        };
        assert!(
            (lps - (plane_centre + DVec3::new(50.0, 0.0, 0.0))).length() < 1e-9,
            "{lps}"
        );
        // The room's vertical is the patient's superior axis: a quarter turn about S.
        let expected = DQuat::from_rotation_z(std::f64::consts::FRAC_PI_2);
        assert!(turn.angle_between(expected) < 1e-9, "{turn:?}");
        assert_eq!(tools.placement, start);
        let events = tools.step(
            &frame(0.2, HandSource::Absent, hand(moved, -DVec3::X, 0.0)),
            0.011,
            &targets,
        );
        assert_eq!(events, [ToolEvent::HandleReleased { id: 7 }]);
        // Away from every handle a grab takes the scene, unless scene grabs are off.
        let away = DVec3::new(0.5, 0.5, 0.5);
        let events = tools.step(
            &frame(0.3, HandSource::Absent, hand(away, -DVec3::Z, 1.0)),
            0.011,
            &targets,
        );
        assert_eq!(events, [ToolEvent::Grabbed { hands: 1 }]);
        tools.step(
            &frame(0.4, HandSource::Absent, hand(away, -DVec3::Z, 0.0)),
            0.011,
            &targets,
        );
        tools.moves_scene = false;
        let events = tools.step(
            &frame(0.5, HandSource::Absent, hand(away, -DVec3::Z, 1.0)),
            0.011,
            &targets,
        );
        assert!(events.is_empty(), "{events:?}");
    }

    #[test]
    fn the_mouse_drags_a_handle_it_points_at_along_its_ray() {
        let mut tools = Tools::new(Tool::Pick, Placement::default());
        tools.moves_scene = false;
        let corner = DVec3::new(100.0, -50.0, 0.0);
        let targets = Targets {
            volume: None,
            iso: 0.0,
            crop: None,
            removed: None,
            meshes: Vec::new(),
            handles: vec![Handle { id: 1, lps: corner }],
        };
        let eye = DVec3::new(0.0, 0.0, 0.6);
        let mouse = |toward: DVec3, right: bool| {
            HandSource::Mouse(Mouse {
                ray: Ray::new(eye, toward - eye),
                left: false,
                right,
            })
        };
        let at = Placement::default().world_of(corner);
        let events = tools.step(
            &frame(0.0, HandSource::Absent, mouse(at, true)),
            0.011,
            &targets,
        );
        assert_eq!(events, [ToolEvent::HandleGrabbed { id: 1 }]);
        // The cursor moves so the ray passes 2 cm higher at the handle's distance.
        let events = tools.step(
            &frame(0.1, HandSource::Absent, mouse(at + DVec3::Y * 0.02, true)),
            0.011,
            &targets,
        );
        let [ToolEvent::HandleMoved { lps, .. }] = events[..] else {
            panic!("{events:?}");
        };
        // Held at the same distance along the ray: about 20 mm superior.
        assert!(
            (lps.z - 20.0).abs() < 0.5 && (lps.x - 100.0).abs() < 1.0,
            "{lps}"
        );
    }

    /// An open tracked hand whose index finger points from `tip - toward` to `tip` (unit
    /// `toward`), its thumb tip `pinch` metres from the index tip.
    fn tracked_hand(tip: DVec3, toward: DVec3, pinch: f64) -> HandSource {
        use crate::input::{HandJoints, joint};
        let palm = tip - toward * 0.09;
        let side = toward.cross(DVec3::Y).normalize();
        let mut joints = vec![palm; joint::COUNT];
        joints[joint::WRIST] = palm - toward * 0.08;
        joints[joint::INDEX_PROXIMAL] = tip - toward * 0.07;
        joints[joint::INDEX_TIP] = tip;
        joints[joint::THUMB_TIP] = tip + side * pinch;
        // The other fingers out straight: no fist.
        for t in [joint::MIDDLE_TIP, joint::RING_TIP, joint::LITTLE_TIP] {
            joints[t] = palm + toward * 0.09 - side * 0.02;
        }
        HandSource::Hand(HandJoints(joints))
    }

    #[test]
    fn two_pinches_of_tracked_hands_measure_the_phantoms_tumour() {
        use medxr_volume::phantom::{anatomy, generate};
        let phantom = generate();
        let c = anatomy::TUMOUR_CENTER;
        let r = anatomy::TUMOUR_RADIUS;
        // As the shipped recording: a crop box around the tumour, picks half-way between lung
        // and tumour.
        let targets = Targets {
            volume: Some(&phantom),
            iso: -370.0,
            crop: Some((c - DVec3::splat(15.0), c + DVec3::splat(15.0))),
            removed: None,
            meshes: Vec::new(),
            handles: Vec::new(),
        };
        let mut tools = Tools::new(Tool::Ruler, Placement::default());
        let centre = tools.placement.world_of(c);
        let mut events = Vec::new();
        let mut time = 0.0;
        // The left hand points from the patient's right (LPS -x), the right hand from the left
        // (+x), each pinching with a jittery thumb, then opening.
        for (n, side) in [-1.0, 1.0].into_iter().enumerate() {
            let toward = DVec3::new(-side, 0.0, 0.0);
            let tip = centre - toward * 0.15;
            for pinch in [0.05, 0.02, 0.012, 0.016, 0.011, 0.03, 0.05] {
                time += 0.011;
                let hand = tracked_hand(tip, toward, pinch);
                let (left, right) = if n == 0 {
                    (hand, HandSource::Absent)
                } else {
                    (HandSource::Absent, hand)
                };
                events.extend(tools.step(&frame(time, left, right), 0.011, &targets));
            }
        }
        let selects = events
            .iter()
            .filter(|e| matches!(e, ToolEvent::Selected { .. }))
            .count();
        assert_eq!(selects, 2, "{events:?}");
        let Some(ToolEvent::Distance { mm, .. }) = events
            .iter()
            .find(|e| matches!(e, ToolEvent::Distance { .. }))
        else {
            panic!("{events:?}");
        };
        assert!((mm - 2.0 * r).abs() < 0.5, "{mm} mm");
    }
}
