//! The gesture tools' state in the scene: the mouse is a hand (its ray the pointer, Shift+left
//! click a select), feeding the same tools an XR controller or a tracked hand does; recording,
//! replay, the turntable and the measurements drawn in 3D. The desktop's Measure window and the
//! headset panel edit this state.

use crate::scene::camera::OrbitCamera;
use crate::scene::lesson::Annotations;
use crate::scene::{ShownVolume, VolumeStyle, crop_corner_lps};
use bevy::prelude::*;
use glam::DVec3;
use medxr_gestures::input::{DeviceFrame, HandSource, Mouse, Placement, Pose, Ray};
use medxr_gestures::record::{FORMAT, Player, Recording};
use medxr_gestures::tools::{Handle, Targets, Tool, ToolEvent, Tools};
use medxr_lessons::format::Annotation;
use medxr_volume::lps_to_bevy;

/// Events kept in the window's list.
const SHOWN_EVENTS: usize = 8;

/// What the burr has cut from a volume: the rehearsal's, kept with the tools because picks pass
/// through it.
pub struct Cut {
    pub resection: medxr_rehearsal::resect::Resection,
    pub of: std::sync::Arc<medxr_volume::Volume>,
}

impl Cut {
    /// What was removed, when the cut is of `volume` (a mask of another grid would index out of
    /// it): what volume picks pass through.
    pub fn removed_from(&self, volume: &medxr_volume::Volume) -> Option<&[bool]> {
        std::ptr::eq(&*self.of, volume).then(|| self.resection.removed())
    }
}

/// The gesture tools and what the desktop adds around them (recording, replay, the turntable,
/// the Measure window's event list), shared by the mouse, the controllers and the hands.
#[derive(Resource)]
pub struct ToolState {
    pub tools: Tools,
    /// Volume picks stop at the first sample at or above this value.
    pub iso: f64,
    /// Turntable speed about the vertical, degrees per second.
    pub turntable: f32,
    pub events: Vec<String>,
    /// Points picked (LPS) and the segments measured between them.
    pub points: Vec<DVec3>,
    pub segments: Vec<(DVec3, DVec3)>,
    /// Frames recorded so far (the mouse as the right hand, or the XR devices), where the scene
    /// was when the recording began, and where they are saved.
    pub recording: Option<Vec<DeviceFrame>>,
    recording_from: Placement,
    pub record_path: String,
    /// A recording being replayed through the tools, and when it started (app seconds).
    pub player: Option<(Player, f64)>,
    pub replay_path: String,
    /// A recording to start replaying on the next frame (the window has no clock).
    pub pending_replay: Option<Recording>,
    /// The 3D labels the tools added (a lesson's own stay when these are cleared).
    pub labels: Vec<Annotation>,
    /// Pointer events on the headset panel, for it to take as egui input.
    pub panel_events: Vec<ToolEvent>,
    /// The headset panel shows the lesson page (not the tools'), and the events it takes: the
    /// panel's, picks, distances and paths.
    pub lesson_page: bool,
    pub lesson_events: Vec<ToolEvent>,
    /// What a grab can take hold of this frame, and what the tools did with it.
    pub handles: Vec<Handle>,
    pub handle_events: Vec<ToolEvent>,
    /// The path and burr tools' events, for the rehearsal.
    pub rehearsal_events: Vec<ToolEvent>,
    pub cut: Option<Cut>,
    /// A replay's rehearsal set-up (path, burr and implant), for the rehearsal to take.
    pub replayed_rehearsal: Option<medxr_gestures::record::Rehearsal>,
}

impl ToolState {
    pub fn start_recording(&mut self) {
        self.recording = Some(Vec::new());
        self.recording_from = self.tools.placement;
    }

    /// Ends the recording and writes it to `record_path` (what happened goes to the events).
    pub fn save_recording(&mut self) {
        let frames = self.recording.take().unwrap_or_default();
        let recording = Recording {
            format: FORMAT,
            description: format!("{} frames recorded in the viewer", frames.len()),
            tool: self.tools.tool,
            iso: self.iso,
            crop: None,
            // Replays start where the recording did.
            placement: self.recording_from,
            rehearsal: None,
            panel: self.tools.panel.is_some(),
            frames,
        };
        let path = std::path::PathBuf::from(&self.record_path);
        let message = match recording.write(&path) {
            Ok(()) => format!("saved {}", path.display()),
            Err(e) => String::from(e),
        };
        self.events.push(message);
    }

    /// Forget measurements, picks and the labels the tools added.
    pub fn clear(&mut self, annotations: &mut Annotations) {
        let ours = std::mem::take(&mut self.labels);
        annotations.0.retain(|a| !ours.contains(a));
        self.points.clear();
        self.segments.clear();
        self.events.clear();
        self.tools.picks.clear();
    }

    /// Replay `recording` from now on, with its own tool, iso value, crop box and placement.
    pub fn replay(&mut self, recording: Recording, now: f64) {
        let moves_scene = self.tools.moves_scene;
        self.tools = Tools::new(recording.tool, recording.placement);
        self.tools.moves_scene = moves_scene;
        self.iso = recording.iso;
        self.events
            .push(format!("replaying: {}", recording.description));
        self.replayed_rehearsal = recording.rehearsal.clone();
        self.player = Some((Player::new(recording), now));
    }
}

impl Default for ToolState {
    fn default() -> Self {
        // The desktop's view does not follow the scene's placement: grabs take handles only,
        // and nothing else moves the scene either.
        let mut tools = Tools::new(Tool::Ruler, Placement::default());
        tools.moves_scene = false;
        Self {
            tools,
            iso: 300.0,
            turntable: 0.0,
            events: Vec::new(),
            points: Vec::new(),
            segments: Vec::new(),
            recording: None,
            recording_from: Placement::default(),
            record_path: "rehearsal.json".into(),
            player: None,
            replay_path: "assets/recordings/measure-tumour.json".into(),
            pending_replay: None,
            labels: Vec::new(),
            panel_events: Vec::new(),
            lesson_page: false,
            lesson_events: Vec::new(),
            handles: Vec::new(),
            handle_events: Vec::new(),
            rehearsal_events: Vec::new(),
            cut: None,
            replayed_rehearsal: None,
        }
    }
}

/// Feeds the mouse to the tools every frame (a select while Shift and the left button are down
/// over the 3D view) and keeps what they report.
pub fn mouse_as_hand(
    time: Res<Time>,
    buttons: Res<ButtonInput<MouseButton>>,
    keys: Res<ButtonInput<KeyCode>>,
    window: Single<&Window, With<bevy::window::PrimaryWindow>>,
    cameras: Query<(&Camera, &GlobalTransform), With<OrbitCamera>>,
    shown: Res<ShownVolume>,
    style: Res<VolumeStyle>,
    mut desk: ResMut<ToolState>,
    mut labels: ResMut<Annotations>,
) {
    let shift = keys.any_pressed([KeyCode::ShiftLeft, KeyCode::ShiftRight]);
    let ray = window.cursor_position().and_then(|pointer| {
        let (camera, transform) = cameras.single().ok()?;
        if !camera.logical_viewport_rect()?.contains(pointer) {
            return None;
        }
        let ray = camera.viewport_to_world(transform, pointer).ok()?;
        Some(Ray::new(ray.origin.as_dvec3(), ray.direction.as_dvec3()))
    });
    let hand = match ray {
        Some(ray) => HandSource::Mouse(Mouse {
            ray,
            // A quick click can press and release within one frame.
            left: shift
                && (buttons.pressed(MouseButton::Left) || buttons.just_pressed(MouseButton::Left)),
            // Shift+right-drag carries a handle (a slicing plane, a crop corner, a beam).
            right: shift && buttons.pressed(MouseButton::Right),
        }),
        None => HandSource::Absent,
    };
    if desk.player.is_some() {
        return;
    }
    let frame = DeviceFrame {
        time: time.elapsed_secs_f64(),
        head: Pose::IDENTITY,
        left: HandSource::Absent,
        right: hand,
    };
    record_and_feed(
        &mut desk,
        &mut labels,
        frame,
        &shown,
        &style,
        time.delta_secs_f64(),
    );
}

/// A live frame (the mouse's, or the XR devices'): recorded when a recording runs, then through
/// the tools on the volume on show, inside the Rendering section's crop box and outside what
/// the burr cut away.
pub(crate) fn record_and_feed(
    desk: &mut ToolState,
    labels: &mut Annotations,
    frame: DeviceFrame,
    shown: &ShownVolume,
    style: &VolumeStyle,
    dt: f64,
) {
    if let Some(recorded) = &mut desk.recording {
        recorded.push(frame.clone());
    }
    let volume = shown.0.as_ref().map(|s| s.volume.clone());
    let crop = volume.as_deref().map(|v| crop_box(v, style));
    feed(desk, labels, &[frame], volume.as_deref(), crop, dt);
}

/// The Rendering section's crop box, as an LPS box (low, high corners).
pub(crate) fn crop_box(volume: &medxr_volume::Volume, style: &VolumeStyle) -> (DVec3, DVec3) {
    let g = &volume.geometry;
    let (a, b) = (
        crop_corner_lps(g, style.crop[0]),
        crop_corner_lps(g, style.crop[1]),
    );
    (a.min(b), a.max(b))
}

/// Plays a recording through the tools in real time (whatever the pointer is over).
pub fn replay_tick(
    time: Res<Time>,
    shown: Res<ShownVolume>,
    mut desk: ResMut<ToolState>,
    mut labels: ResMut<Annotations>,
) {
    // Wait for the volume, so the recording's picks have something to hit.
    if shown.0.is_none() {
        return;
    }
    if let Some(recording) = desk.pending_replay.take() {
        desk.replay(recording, time.elapsed_secs_f64());
    }
    let Some((player, start)) = &mut desk.player else {
        return;
    };
    let frames = player.due(time.elapsed_secs_f64() - *start).to_vec();
    let crop = player.recording.crop.map(|[a, b]| (a, b));
    let finished = player.finished();
    let volume = shown.0.as_ref().map(|s| s.volume.clone());
    feed(
        &mut desk,
        &mut labels,
        &frames,
        volume.as_deref(),
        crop,
        time.delta_secs_f64(),
    );
    if finished {
        desk.player = None;
        desk.events.push("replay finished".into());
    }
}

/// Device frames through the tools (volume picks passing through what the burr cut from it);
/// what they report goes to the window and the 3D view, and results and labels become 3D
/// annotations (text on a leader line, as lessons show theirs).
pub(crate) fn feed(
    desk: &mut ToolState,
    labels: &mut Annotations,
    frames: &[DeviceFrame],
    volume: Option<&medxr_volume::Volume>,
    crop: Option<(DVec3, DVec3)>,
    dt: f64,
) {
    let removed = desk
        .cut
        .as_ref()
        .zip(volume)
        .and_then(|(cut, v)| cut.removed_from(v));
    let targets = Targets {
        volume,
        iso: desk.iso,
        crop,
        removed,
        meshes: Vec::new(),
        handles: desk.handles.clone(),
    };
    for frame in frames {
        for event in desk.tools.step(frame, dt, &targets) {
            if desk.lesson_page
                && matches!(
                    event,
                    ToolEvent::Panel { .. }
                        | ToolEvent::PanelLeft { .. }
                        | ToolEvent::Picked { .. }
                        | ToolEvent::Distance { .. }
                        | ToolEvent::PathPlanned { .. }
                )
            {
                desk.lesson_events.push(event.clone());
            }
            let mut label = |text: String, at: DVec3| {
                let annotation = Annotation {
                    text,
                    at_mm: at.to_array(),
                    offset_mm: [0.0, 0.0, 15.0],
                };
                desk.labels.push(annotation.clone());
                labels.0.push(annotation);
            };
            match &event {
                ToolEvent::Picked { lps, .. } => desk.points.push(*lps),
                ToolEvent::Distance { mm, from, to } => {
                    desk.segments.push((*from, *to));
                    label(format!("{mm:.1} mm"), (*from + *to) * 0.5);
                }
                ToolEvent::Angle { degrees, at } => label(format!("{degrees:.1} deg"), *at),
                ToolEvent::Annotated { label: text, at } => label(text.clone(), *at),
                ToolEvent::Selected { .. } => continue,
                ToolEvent::Panel { .. } | ToolEvent::PanelLeft { .. } => {
                    desk.panel_events.push(event);
                    continue;
                }
                ToolEvent::HandleMoved { .. } => {
                    desk.handle_events.push(event);
                    continue;
                }
                ToolEvent::HandleGrabbed { .. } | ToolEvent::HandleReleased { .. } => {
                    desk.handle_events.push(event.clone());
                }
                ToolEvent::Burred { .. } | ToolEvent::Bladed { .. } => {
                    desk.rehearsal_events.push(event);
                    continue;
                }
                ToolEvent::PathPlanned { .. }
                | ToolEvent::BurrLifted { .. }
                | ToolEvent::BladeLifted { .. } => {
                    desk.rehearsal_events.push(event.clone());
                }
                _ => {}
            }
            desk.events.push(event.to_string());
        }
    }
    let excess = desk.events.len().saturating_sub(SHOWN_EVENTS);
    desk.events.drain(..excess);
}

/// The turntable turns the view about the vertical at its speed, whatever the frame rate.
pub fn turntable(time: Res<Time>, desk: Res<ToolState>, mut orbits: Query<&mut OrbitCamera>) {
    if desk.turntable == 0.0 {
        return;
    }
    let turn = Quat::from_rotation_y((desk.turntable * time.delta_secs()).to_radians());
    for mut orbit in &mut orbits {
        orbit.rotation = (turn * orbit.rotation).normalize();
    }
}

pub fn draw_measurements(mut gizmos: Gizmos, desk: Res<ToolState>) {
    let colour = Color::srgb(0.3, 1.0, 0.4);
    for p in &desk.points {
        gizmos.sphere(Isometry3d::from_translation(lps_to_bevy(*p)), 0.002, colour);
    }
    for (a, b) in &desk.segments {
        gizmos.line(lps_to_bevy(*a), lps_to_bevy(*b), colour);
    }
}
