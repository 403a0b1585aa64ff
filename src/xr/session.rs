//! VR/AR through OpenXR (bevy_mod_openxr): the desktop app with Bevy's renderer handed to the XR
//! runtime, one camera per eye (the ray-march node runs per view, so per eye), passthrough where
//! the runtime blends with the world, and the controllers and tracked hands fed to the same tools
//! the mouse drives. The desktop window stays open as the spectator's view.
//!
//! The tools move the scene (their placement); the headset sees the same when the room, the
//! tracking root with the head and hands in it, moves by the inverse instead, which keeps every
//! plugin drawing at its own LPS-to-world position.

use crate::scene::lesson::Annotations;
use crate::scene::tools::ToolState;
use crate::scene::{ShownVolume, VolumeStyle};
use crate::xr::panel::{PANEL_POINTS, apply, canvas_point, panel_ui};
use bevy::app::PluginGroupBuilder;
use bevy::camera::RenderTarget;
use bevy::camera::visibility::RenderLayers;
use bevy::ecs::schedule::ScheduleLabel;
use bevy::prelude::*;
use bevy::render::pipelined_rendering::PipelinedRenderingPlugin;
use bevy::render::render_resource::{Extent3d, TextureUsages};
use bevy_egui::input::EguiInputEvent;
use bevy_egui::{EguiContext, EguiSchedule, egui};
use bevy_mod_openxr::action_binding::{OxrSendActionBindings, OxrSuggestActionBinding};
use bevy_mod_openxr::action_set_attaching::OxrAttachActionSet;
use bevy_mod_openxr::action_set_syncing::{OxrActionSetSyncSet, OxrSyncActionSet};
use bevy_mod_openxr::environment_blend_mode::OxrEnvironmentBlendModes;
use bevy_mod_openxr::exts::{OxrEnabledExtensions, OxrExtensions};
use bevy_mod_openxr::features::fb_passthrough::OxrFbPassthroughPlugin;
use bevy_mod_openxr::init::OxrInitPlugin;
use bevy_mod_openxr::resources::{OxrInstance, OxrSessionConfig};
use bevy_mod_openxr::session::OxrSession;
use bevy_mod_openxr::types::AppInfo;
use bevy_mod_openxr::{add_xr_plugins, openxr_session_running};
use bevy_mod_xr::camera::XrCamera;
use bevy_mod_xr::hands::{HandBone, LeftHand};
use bevy_mod_xr::session::{XrSessionCreated, XrState, XrTrackingRoot, session_available};
use bevy_mod_xr::spaces::XrSpaceLocationFlags;
use glam::DVec3;
use medxr_gestures::bindings::{Action, HAND_PATHS, PROFILES};
use medxr_gestures::input::{Controller, DeviceFrame, HandJoints, HandSource, Placement, Pose};
use medxr_gestures::panel::Panel;
use medxr_gestures::tools::{Hand, Tool, ToolEvent};
use medxr_rendering::plugin::AdaptiveQuality;
use openxr::EnvironmentBlendMode;

/// Where the volume's centre starts, in the room (m): at a standing user's chest, an arm's length
/// ahead (OpenXR's stage and local spaces look along -Z).
const START_IN_ROOM: DVec3 = DVec3::new(0.0, 1.1, -0.6);
/// A 90 Hz headset's frame.
const XR_FRAME_BUDGET_S: f32 = 1.0 / 90.0;

/// Bevy's plugins with the renderer handed to OpenXR. Without a usable runtime bevy_mod_openxr
/// logs why and renders as usual, so the app is then the plain desktop app.
pub fn xr_plugins(desktop: PluginGroupBuilder) -> PluginGroupBuilder {
    add_xr_plugins(desktop)
        // Input read right before rendering: lower latency for hands and controllers.
        .disable::<PipelinedRenderingPlugin>()
        .set(OxrInitPlugin {
            app_info: AppInfo {
                name: "medxr".into(),
                ..AppInfo::BEVY
            },
            // Requested where the runtime has them: tracked hands, and Meta's passthrough layer.
            exts: {
                let mut exts = OxrExtensions::default();
                exts.enable_hand_tracking().enable_fb_passthrough();
                exts
            },
            ..default()
        })
}

pub struct MedxrXrPlugin;

impl Plugin for MedxrXrPlugin {
    fn build(&self, app: &mut App) {
        // Quest-style passthrough (XR_FB_passthrough) under the scene, where the runtime has it.
        app.add_plugins(OxrFbPassthroughPlugin)
            .init_resource::<ToolState>()
            .init_resource::<crate::scene::handles::GrabHandles>();
        app.insert_resource(OxrSessionConfig {
            // Passthrough AR where the runtime offers it, else additive (see-through displays),
            // else VR.
            blend_mode_preference: vec![
                EnvironmentBlendMode::ALPHA_BLEND,
                EnvironmentBlendMode::ADDITIVE,
                EnvironmentBlendMode::OPAQUE,
            ],
            ..default()
        })
        .add_systems(Startup, create_actions.run_if(session_available))
        .add_systems(OxrSendActionBindings, suggest_bindings)
        .init_resource::<XrHome>()
        .init_resource::<crate::xr::lesson::HeadsetLesson>()
        .add_systems(
            XrSessionCreated,
            (
                attach_actions,
                spawn_controller_spaces,
                spawn_panel,
                start_headset,
            ),
        )
        .add_systems(HeadsetPanelPass, headset_panel)
        .add_systems(
            PreUpdate,
            sync_actions
                .before(OxrActionSetSyncSet)
                .run_if(openxr_session_running),
        )
        .add_systems(
            Update,
            (
                place_new_volume,
                (
                    devices_to_tools,
                    crate::xr::lesson::headset_lesson_input,
                    scene_follows_the_step,
                    place_room,
                    place_panel,
                    panel_pointer,
                )
                    .chain()
                    .after(crate::scene::handles::collect_handles)
                    .before(crate::scene::handles::apply_handles),
                see_through_where_blended,
                report_frame_time,
            )
                .run_if(openxr_session_running),
        );
    }
}

/// Whether an XR session is running (false in apps without the XR plugins).
pub fn session_running(state: Option<Res<XrState>>) -> bool {
    matches!(state.as_deref(), Some(XrState::Running))
}

#[derive(Resource)]
struct XrActions {
    set: openxr::ActionSet,
    aim: openxr::Action<openxr::Posef>,
    grip: openxr::Action<openxr::Posef>,
    select: openxr::Action<f32>,
    grab: openxr::Action<f32>,
    thumbstick: openxr::Action<openxr::Vector2f>,
    next_tool: openxr::Action<bool>,
    hands: [openxr::Path; 2],
}

impl XrActions {
    fn raw(&self, action: Action) -> openxr::sys::Action {
        match action {
            Action::Aim => self.aim.as_raw(),
            Action::Grip => self.grip.as_raw(),
            Action::Select => self.select.as_raw(),
            Action::Grab => self.grab.as_raw(),
            Action::Thumbstick => self.thumbstick.as_raw(),
            Action::NextTool => self.next_tool.as_raw(),
        }
    }
}

/// One of the tools' actions in `set`, for both hands (its value type from where it goes).
fn create_action<T: openxr::ActionTy>(
    set: &openxr::ActionSet,
    action: Action,
    hands: &[openxr::Path],
) -> openxr::Result<openxr::Action<T>> {
    set.create_action(action.name(), action.localized_name(), hands)
}

fn create_actions(instance: Res<OxrInstance>, mut commands: Commands) {
    let made = (|| -> openxr::Result<XrActions> {
        let hands = [
            instance.string_to_path(HAND_PATHS[0])?,
            instance.string_to_path(HAND_PATHS[1])?,
        ];
        let set = instance.create_action_set("medxr", "medxr tools", 0)?;
        Ok(XrActions {
            aim: create_action(&set, Action::Aim, &hands)?,
            grip: create_action(&set, Action::Grip, &hands)?,
            select: create_action(&set, Action::Select, &hands)?,
            grab: create_action(&set, Action::Grab, &hands)?,
            thumbstick: create_action(&set, Action::Thumbstick, &hands)?,
            next_tool: create_action(&set, Action::NextTool, &hands)?,
            set,
            hands,
        })
    })();
    match made {
        Ok(actions) => commands.insert_resource(actions),
        Err(e) => error!("OpenXR actions could not be created ({e}): controllers are ignored"),
    }
}

fn suggest_bindings(
    actions: Option<Res<XrActions>>,
    mut bindings: MessageWriter<OxrSuggestActionBinding>,
) {
    let Some(actions) = actions else { return };
    for profile in &PROFILES {
        for action in Action::ALL {
            let paths = profile.paths(action);
            if !paths.is_empty() {
                bindings.write(OxrSuggestActionBinding {
                    action: actions.raw(action),
                    interaction_profile: profile.path.into(),
                    bindings: paths.into_iter().map(Into::into).collect(),
                });
            }
        }
    }
}

fn attach_actions(actions: Option<Res<XrActions>>, mut attach: MessageWriter<OxrAttachActionSet>) {
    if let Some(actions) = actions {
        attach.write(OxrAttachActionSet(actions.set.clone()));
    }
}

fn sync_actions(actions: Option<Res<XrActions>>, mut sync: MessageWriter<OxrSyncActionSet>) {
    if let Some(actions) = actions {
        sync.write(OxrSyncActionSet(actions.set.clone()));
    }
}

/// A controller pose the runtime keeps located (as a child of the tracking root, so its
/// transform is in room coordinates).
#[derive(Component, Clone, Copy)]
struct ControllerSpace {
    hand: usize,
    aim: bool,
}

fn spawn_controller_spaces(
    actions: Option<Res<XrActions>>,
    session: Res<OxrSession>,
    mut commands: Commands,
) {
    let Some(actions) = actions else { return };
    for hand in 0..2 {
        for aim in [true, false] {
            let action = if aim { &actions.aim } else { &actions.grip };
            match session.create_action_space(action, actions.hands[hand], Isometry3d::IDENTITY) {
                Ok(space) => {
                    commands.spawn((space, ControllerSpace { hand, aim }));
                }
                Err(e) => error!("OpenXR pose space for hand {hand} failed: {e}"),
            }
        }
    }
}

fn pose_of(transform: &Transform) -> Pose {
    Pose {
        position: transform.translation.as_dvec3(),
        rotation: transform.rotation.as_dquat(),
    }
}

/// The joints of one hand when the runtime tracks all of them this frame, in OpenXR's order.
fn tracked_hand<'a>(
    bones: impl Iterator<Item = (&'a HandBone, &'a Transform, &'a XrSpaceLocationFlags)>,
) -> Option<HandJoints> {
    let mut joints = vec![DVec3::ZERO; HandBone::get_all_bones().len()];
    let mut seen = 0;
    for (bone, transform, flags) in bones {
        if !flags.position_tracked {
            return None;
        }
        joints[*bone as usize] = transform.translation.as_dvec3();
        seen += 1;
    }
    (seen == joints.len()).then_some(HandJoints(joints))
}

/// This frame's head, hands and controllers as a device frame for the tools (tracked hands win
/// over controllers), and the next-tool button.
#[allow(clippy::too_many_arguments)]
fn devices_to_tools(
    time: Res<Time>,
    actions: Option<Res<XrActions>>,
    session: Res<OxrSession>,
    eyes: Query<&Transform, With<XrCamera>>,
    spaces: Query<(&ControllerSpace, &Transform, &XrSpaceLocationFlags)>,
    bones: Query<(&HandBone, &Transform, &XrSpaceLocationFlags, Has<LeftHand>)>,
    shown: Res<ShownVolume>,
    style: Res<crate::scene::VolumeStyle>,
    mut desk: ResMut<ToolState>,
    mut labels: ResMut<crate::scene::lesson::Annotations>,
    mut was_pressed: Local<[bool; 2]>,
) {
    let eye_poses: Vec<Pose> = eyes.iter().map(pose_of).collect();
    let head = match eye_poses.as_slice() {
        [] => Pose::IDENTITY,
        [one] => *one,
        [a, b, ..] => Pose {
            position: (a.position + b.position) * 0.5,
            rotation: a.rotation.slerp(b.rotation, 0.5),
        },
    };
    let hand = |n: usize| -> HandSource {
        let left = n == 0;
        if let Some(joints) = tracked_hand(
            bones
                .iter()
                .filter(|(.., is_left)| *is_left == left)
                .map(|(b, t, f, _)| (b, t, f)),
        ) {
            return HandSource::Hand(joints);
        }
        let Some(actions) = actions.as_ref() else {
            return HandSource::Absent;
        };
        let path = actions.hands[n];
        let located = |aim: bool| {
            spaces
                .iter()
                .find(|(s, _, f)| s.hand == n && s.aim == aim && f.position_tracked)
                .map(|(_, t, _)| pose_of(t))
        };
        let (Some(aim), Some(grip)) = (located(true), located(false)) else {
            return HandSource::Absent;
        };
        let value = |a: &openxr::Action<f32>| {
            a.state(&session, path)
                .map(|s| s.current_state as f64)
                .unwrap_or(0.0)
        };
        let stick = actions
            .thumbstick
            .state(&session, path)
            .map(|s| [s.current_state.x as f64, s.current_state.y as f64])
            .unwrap_or([0.0; 2]);
        HandSource::Controller(Controller {
            aim,
            grip,
            trigger: value(&actions.select),
            squeeze: value(&actions.grab),
            thumbstick: stick,
        })
    };
    let frame = DeviceFrame {
        time: time.elapsed_secs_f64(),
        head,
        left: hand(0),
        right: hand(1),
    };
    if let Some(actions) = actions.as_ref() {
        for n in 0..2 {
            let pressed = actions
                .next_tool
                .state(&session, actions.hands[n])
                .is_ok_and(|s| s.current_state);
            if pressed && !was_pressed[n] {
                let tool: Tool = desk.tools.tool.next();
                desk.tools.tool = tool;
                desk.tools.picks.clear();
                desk.events.push(format!("tool: {tool:?}"));
            }
            was_pressed[n] = pressed;
        }
    }
    crate::scene::tools::record_and_feed(
        &mut desk,
        &mut labels,
        frame,
        &shown,
        &style,
        time.delta_secs_f64(),
    );
}

/// Where the scene starts (the panel's reset puts it back there).
#[derive(Resource, Default)]
struct XrHome(Placement);

/// While a lesson step's camera move runs, the scene follows it around the user (never the
/// user's head): see `lesson::scene_for_step`.
fn scene_follows_the_step(
    goal: Option<Res<crate::scene::lesson::CameraGoal>>,
    orbits: Query<&crate::scene::camera::OrbitCamera>,
    mut desk: ResMut<ToolState>,
    home: Res<XrHome>,
    shown: Res<ShownVolume>,
) {
    let (Some(_), Ok(orbit), Some(shown)) = (goal, orbits.single(), shown.0.as_ref()) else {
        return;
    };
    let anchor = home.0.world_of(shown.volume.geometry.center_lps());
    let scale = desk.tools.placement.scale;
    desk.tools.placement = crate::xr::lesson::scene_for_step(orbit, scale, anchor);
}

/// A newly shown volume starts life-size, centred in front of the user.
fn place_new_volume(
    shown: Res<ShownVolume>,
    mut desk: ResMut<ToolState>,
    mut home: ResMut<XrHome>,
) {
    if !shown.is_changed() {
        return;
    }
    let Some(shown) = shown.0.as_ref() else {
        return;
    };
    let centre_lps = shown.volume.geometry.center_lps();
    home.0 = Placement {
        position: START_IN_ROOM - Placement::default().world_of(centre_lps),
        ..default()
    };
    desk.tools.placement = home.0;
    desk.tools.pivot_lps = centre_lps;
}

/// At session start: the tools may move the scene (the headset sees it where the placement
/// puts it), and the ray marcher keeps to a 90 Hz frame.
fn start_headset(
    mut desk: ResMut<ToolState>,
    mut quality: ResMut<AdaptiveQuality>,
    lesson: Option<Res<crate::scene::lesson::LessonSession>>,
) {
    desk.tools.moves_scene = true;
    // A lesson starts on its page.
    desk.lesson_page = lesson.is_some_and(|s| !s.player.lesson.steps.is_empty());
    quality.frame_budget = XR_FRAME_BUDGET_S;
}

/// Moves the room by the inverse of the tools' placement (see the module comment).
fn place_room(desk: Res<ToolState>, mut root: Query<&mut Transform, With<XrTrackingRoot>>) {
    let (translation, rotation, scale) = desk.tools.placement.room_in_scene();
    let wanted = Transform {
        translation: translation.as_vec3(),
        rotation: rotation.as_quat(),
        scale: Vec3::splat(scale as f32),
    };
    for mut transform in &mut root {
        if *transform != wanted {
            *transform = wanted;
        }
    }
}

/// Where the runtime blends with the real world (passthrough, its own or Meta's layer, or
/// see-through optics), the eyes
/// clear to transparent so only the anatomy is drawn over the room.
fn see_through_where_blended(
    modes: Option<Res<OxrEnvironmentBlendModes>>,
    extensions: Option<Res<OxrEnabledExtensions>>,
    mut eyes: Query<&mut Camera, With<XrCamera>>,
) {
    let blended = modes.is_some_and(|m| m.blend_mode() != EnvironmentBlendMode::OPAQUE)
        || extensions.is_some_and(|e| e.fb_passthrough);
    if !blended {
        return;
    }
    for mut camera in &mut eyes {
        if !matches!(camera.clear_color, ClearColorConfig::Custom(c) if c == Color::NONE) {
            camera.clear_color = ClearColorConfig::Custom(Color::NONE);
        }
    }
}

/// The egui pass that draws the headset panel.
#[derive(ScheduleLabel, Clone, Debug, PartialEq, Eq, Hash)]
struct HeadsetPanelPass;

/// The camera whose egui context draws the panel into its image.
#[derive(Component)]
struct HeadsetPanelContext;

/// The quad in the room that shows the panel.
#[derive(Component)]
struct HeadsetPanelQuad;

/// At session start: the panel on the left hand.
fn spawn_panel(
    mut commands: Commands,
    mut images: ResMut<Assets<Image>>,
    mut meshes: ResMut<Assets<Mesh>>,
    mut materials: ResMut<Assets<StandardMaterial>>,
    root: Query<Entity, With<XrTrackingRoot>>,
    mut desk: ResMut<ToolState>,
) {
    let panel = Panel::on_left_hand();
    desk.tools.panel = Some(panel);
    let size = Extent3d {
        width: PANEL_POINTS[0] as u32,
        height: PANEL_POINTS[1] as u32,
        depth_or_array_layers: 1,
    };
    let mut image = Image {
        // Transparent until egui draws.
        data: Some(vec![0; (size.width * size.height * 4) as usize]),
        ..default()
    };
    image.texture_descriptor.usage |= TextureUsages::RENDER_ATTACHMENT;
    image.texture_descriptor.size = size;
    let image = images.add(image);
    commands.spawn((
        Camera3d::default(),
        RenderLayers::none(),
        RenderTarget::Image(image.clone().into()),
        EguiSchedule::new(HeadsetPanelPass),
        HeadsetPanelContext,
    ));
    let quad = commands
        .spawn((
            Mesh3d(meshes.add(Rectangle::new(
                panel.size_m[0] as f32,
                panel.size_m[1] as f32,
            ))),
            MeshMaterial3d(materials.add(StandardMaterial {
                base_color_texture: Some(image),
                alpha_mode: AlphaMode::Blend,
                unlit: true,
                double_sided: true,
                cull_mode: None,
                ..default()
            })),
            Transform::default(),
            Visibility::Hidden,
            HeadsetPanelQuad,
        ))
        .id();
    // In room coordinates, like the hand that holds it.
    if let Ok(root) = root.single() {
        commands.entity(quad).insert(ChildOf(root));
    }
}

fn headset_panel(
    mut context: Single<&mut EguiContext, With<HeadsetPanelContext>>,
    mut style: ResMut<VolumeStyle>,
    mut desk: ResMut<ToolState>,
    mut annotations: ResMut<Annotations>,
    home: Res<XrHome>,
    lesson: Option<Res<crate::scene::lesson::LessonSession>>,
    headset: Res<crate::xr::lesson::HeadsetLesson>,
) {
    let lesson = lesson
        .as_deref()
        .filter(|s| !s.player.lesson.steps.is_empty())
        .map(|s| (s, headset.feedback.as_str()));
    if let Some(button) = panel_ui(context.get_mut(), &style, &desk, lesson) {
        apply(button, &mut style, &mut desk, &mut annotations, home.0);
    }
}

fn place_panel(
    desk: Res<ToolState>,
    mut quad: Query<(&mut Transform, &mut Visibility), With<HeadsetPanelQuad>>,
) {
    for (mut transform, mut visibility) in &mut quad {
        match desk.tools.panel_pose {
            Some(pose) => {
                *transform = Transform {
                    translation: pose.position.as_vec3(),
                    rotation: pose.rotation.as_quat(),
                    ..default()
                };
                visibility.set_if_neq(Visibility::Inherited);
            }
            None => {
                visibility.set_if_neq(Visibility::Hidden);
            }
        }
    }
}

/// The tools' panel events as egui pointer input: moves, and a press or release when the
/// select changes.
fn panel_pointer(
    mut desk: ResMut<ToolState>,
    context: Query<Entity, With<HeadsetPanelContext>>,
    mut input: MessageWriter<EguiInputEvent>,
    mut held: Local<[bool; 2]>,
) {
    let Ok(context) = context.single() else {
        desk.panel_events.clear();
        return;
    };
    let side = |hand: &Hand| usize::from(*hand == Hand::Right);
    for event in std::mem::take(&mut desk.panel_events) {
        let mut send = |event| input.write(EguiInputEvent { context, event });
        match event {
            ToolEvent::Panel { hand, uv, pressed } => {
                let pos = canvas_point(uv);
                send(egui::Event::PointerMoved(pos));
                if pressed != held[side(&hand)] {
                    held[side(&hand)] = pressed;
                    send(egui::Event::PointerButton {
                        pos,
                        button: egui::PointerButton::Primary,
                        pressed,
                        modifiers: egui::Modifiers::NONE,
                    });
                }
            }
            ToolEvent::PanelLeft { hand } => {
                held[side(&hand)] = false;
                send(egui::Event::PointerGone);
            }
            _ => {}
        }
    }
}

/// Seconds between the frame-time lines `medxr --xr` prints.
const FRAME_REPORT_S: f64 = 10.0;

/// Every ten seconds of session, one line with the median and 95th-percentile frame time and the
/// eyes' resolution, so a user (or a test on a simulated headset) sees whether the 90 Hz budget
/// holds.
fn report_frame_time(
    time: Res<Time<Real>>,
    eyes: Query<&Camera, With<XrCamera>>,
    mut frames: Local<Vec<f64>>,
    mut since: Local<f64>,
) {
    frames.push(time.delta_secs_f64());
    *since += time.delta_secs_f64();
    if *since < FRAME_REPORT_S {
        return;
    }
    let mut sorted = std::mem::take(&mut *frames);
    sorted.sort_by(f64::total_cmp);
    let at = |q: f64| sorted[((sorted.len() - 1) as f64 * q).round() as usize] * 1000.0;
    let sizes: Vec<String> = eyes
        .iter()
        .filter_map(|c| c.physical_target_size())
        .map(|s| format!("{}x{}", s.x, s.y))
        .collect();
    eprintln!(
        "medxr: XR frame time median {:.1} ms, 95th percentile {:.1} ms over {} frames ({} eyes at {}; budget {:.1} ms)",
        at(0.5),
        at(0.95),
        sorted.len(),
        sizes.len(),
        sizes.join(", "),
        XR_FRAME_BUDGET_S * 1000.0
    );
    *since = 0.0;
}
