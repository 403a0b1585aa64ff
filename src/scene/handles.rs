//! What a hand (or Shift+right-drag on the desktop) can grab besides the scene: each slicing
//! plane at its centre (carried along and turned with the hand), the crop box's two corners, the
//! active beam's gantry and couch, the implant and both ends of every planned path. The tools
//! report grabs of these points; here they become plane tilts, crop fractions, beam angles, the
//! implant's pose and the paths' ends.

use crate::scene::rehearsal::{CarriedSnap, Rehearsal};
use crate::scene::tools::ToolState;
use crate::scene::{ShownVolume, VolumeStyle, crop_corner_lps, crop_fraction};
use bevy::prelude::*;
use glam::{DQuat, DVec3};
use medxr_gestures::tools::{Handle, Targets, ToolEvent, pick};
use medxr_radiotherapy::beam::BeamPose;
use medxr_radiotherapy::plugin::RtScene;
use medxr_rehearsal::implant::snap_tip;
use medxr_slicing::plugin::SliceView;
use medxr_volume::lps_to_bevy;

/// How far (mm) from the isocentre the beam's handles sit: on the source side of the central
/// axis (gantry) and along the gantry's rotation axis (couch).
const BEAM_HANDLE_MM: f64 = 300.0;

#[derive(Clone, Copy, Debug, PartialEq)]
pub enum HandleTarget {
    Slice(Entity),
    /// The crop box's corner at the low (0) or high (1) fractions.
    CropCorner(usize),
    Gantry,
    Couch,
    /// The rehearsal's implant, at its model's centre.
    Implant,
    /// A planned path's entry (`end` 0) or target (1).
    PathEnd {
        path: usize,
        end: usize,
    },
}

/// What a held handle's target was when the hand took hold.
#[derive(Clone, Copy, Debug)]
enum Start {
    Slice { normal: DVec3 },
    Crop,
    Beam(BeamPose),
    Implant,
    PathEnd,
}

/// This frame's handles (their index is the id the tools report) and the one held.
#[derive(Resource, Default)]
pub struct GrabHandles {
    pub list: Vec<(HandleTarget, DVec3)>,
    held: Option<(HandleTarget, Start)>,
}

/// Every handle where its target is now, handed to the tools.
pub fn collect_handles(
    shown: Res<ShownVolume>,
    style: Res<VolumeStyle>,
    slices: Query<(Entity, &SliceView)>,
    rt: Option<Res<RtScene>>,
    rehearsal: Res<Rehearsal>,
    mut handles: ResMut<GrabHandles>,
    mut desk: ResMut<ToolState>,
) {
    let mut list = Vec::new();
    if let Some(implant) = &rehearsal.implant {
        list.push((HandleTarget::Implant, implant.handle_lps()));
    }
    for (path, planned) in rehearsal.paths.iter().enumerate() {
        for (end, lps) in [planned.path.entry, planned.path.target]
            .into_iter()
            .enumerate()
        {
            list.push((HandleTarget::PathEnd { path, end }, lps));
        }
    }
    if let Some(shown) = shown.0.as_ref() {
        let g = &shown.volume.geometry;
        let centre = g.center_lps();
        // Only what is on show can be grabbed: the planes when the 3D view shows them, the crop
        // box when the volume is ray-marched.
        let planes_shown = style.slices_in_3d || style.mode.is_none();
        for (entity, view) in slices.iter().filter(|_| planes_shown) {
            // The plane's point nearest the volume's centre.
            let n = view.normal();
            list.push((
                HandleTarget::Slice(entity),
                centre + n * (view.position_mm - n.dot(centre)),
            ));
        }
        for (corner, fraction) in style
            .crop
            .iter()
            .enumerate()
            .filter(|_| style.mode.is_some())
        {
            list.push((
                HandleTarget::CropCorner(corner),
                crop_corner_lps(g, *fraction),
            ));
        }
    }
    if let Some(pose) = rt.as_ref().and_then(|rt| rt.pose) {
        let frame = pose.frame();
        list.push((
            HandleTarget::Gantry,
            pose.isocenter + frame.towards_source * BEAM_HANDLE_MM,
        ));
        list.push((
            HandleTarget::Couch,
            pose.isocenter + pose.gantry_axis() * BEAM_HANDLE_MM,
        ));
    }
    desk.handles = list
        .iter()
        .enumerate()
        .map(|(id, (_, lps))| Handle { id, lps: *lps })
        .collect();
    handles.list = list;
}

/// The tools' handle events applied to their targets.
pub fn apply_handles(
    shown: Res<ShownVolume>,
    mut style: ResMut<VolumeStyle>,
    mut slices: Query<&mut SliceView>,
    mut rt: Option<ResMut<RtScene>>,
    mut rehearsal: ResMut<Rehearsal>,
    editor: Res<medxr_segmentation::plugin::SegmentEditor>,
    mut handles: ResMut<GrabHandles>,
    mut desk: ResMut<ToolState>,
) {
    // An implant carried with snapping on keeps its tip on the first surface at the pick level,
    // along its axis or under the pointer.
    let snap = rehearsal.snap_while_carried;
    let snap_to = shown
        .0
        .as_ref()
        .filter(|_| snap != CarriedSnap::Off)
        .map(|s| (s.volume.clone(), desk.iso));
    for event in std::mem::take(&mut desk.handle_events) {
        match event {
            ToolEvent::HandleGrabbed { id } => {
                let Some(&(target, _)) = handles.list.get(id) else {
                    continue;
                };
                let start = match target {
                    HandleTarget::Slice(entity) => slices
                        .get(entity)
                        .ok()
                        .map(|v| Start::Slice { normal: v.normal() }),
                    HandleTarget::CropCorner(_) => Some(Start::Crop),
                    HandleTarget::Gantry | HandleTarget::Couch => {
                        rt.as_ref().and_then(|rt| rt.pose).map(Start::Beam)
                    }
                    HandleTarget::Implant => rehearsal.implant.as_mut().map(|implant| {
                        implant.held = Some((implant.pose, implant.handle_lps()));
                        Start::Implant
                    }),
                    HandleTarget::PathEnd { .. } => Some(Start::PathEnd),
                };
                handles.held = start.map(|s| (target, s));
            }
            ToolEvent::HandleMoved {
                lps, turn, pointer, ..
            } => {
                let Some((target, start)) = handles.held else {
                    continue;
                };
                if let (HandleTarget::Implant, Some(implant)) = (target, rehearsal.implant.as_mut())
                    && let Some((pose, held_at)) = implant.held
                {
                    let carried = pose.carried(held_at, lps, turn);
                    implant.pose = snap_to
                        .as_ref()
                        .and_then(|(volume, iso)| match snap {
                            CarriedSnap::UnderPointer => {
                                let targets = Targets {
                                    volume: Some(volume),
                                    iso: *iso,
                                    crop: None,
                                    removed: desk.cut.as_ref().and_then(|c| c.removed_from(volume)),
                                    meshes: Vec::new(),
                                    handles: Vec::new(),
                                };
                                let hit = pick(&pointer?, &targets)?;
                                Some(medxr_rehearsal::implant::Pose {
                                    translation: hit,
                                    ..carried
                                })
                            }
                            _ => snap_tip(&carried, volume, *iso),
                        })
                        .unwrap_or(carried);
                    continue;
                }
                if let HandleTarget::PathEnd { path, end } = target {
                    rehearsal.move_path_end(path, end, lps);
                    continue;
                }
                move_target(
                    target,
                    start,
                    lps,
                    turn,
                    &shown,
                    &mut style,
                    &mut slices,
                    &mut rt,
                );
            }
            ToolEvent::HandleReleased { .. } => {
                match handles.held {
                    Some((HandleTarget::Implant, _)) => {
                        if let Some(implant) = rehearsal.implant.as_mut() {
                            implant.held = None;
                            crate::scene::rehearsal::start_contacts(implant, editor.map.as_ref());
                        }
                    }
                    Some((HandleTarget::PathEnd { path, .. }, _)) => {
                        rehearsal.measure_path(path, editor.map.as_ref());
                    }
                    _ => {}
                }
                handles.held = None;
            }
            _ => {}
        }
    }
}

#[allow(clippy::too_many_arguments)]
fn move_target(
    target: HandleTarget,
    start: Start,
    lps: DVec3,
    turn: DQuat,
    shown: &ShownVolume,
    style: &mut VolumeStyle,
    slices: &mut Query<&mut SliceView>,
    rt: &mut Option<ResMut<RtScene>>,
) {
    match (target, start) {
        (HandleTarget::Slice(entity), Start::Slice { normal }) => {
            if let Ok(mut view) = slices.get_mut(entity) {
                view.orient_through(turn * normal, lps);
            }
        }
        (HandleTarget::CropCorner(corner), Start::Crop) => {
            if let Some(shown) = shown.0.as_ref() {
                let fraction = crop_fraction(&shown.volume.geometry, lps);
                // A corner stops short of the other one: the box never turns inside out.
                let gap = DVec3::splat(0.01);
                style.crop[corner] = if corner == 0 {
                    fraction.min(style.crop[1] - gap)
                } else {
                    fraction.max(style.crop[0] + gap)
                };
            }
        }
        (HandleTarget::Gantry, Start::Beam(pose)) => {
            if let Some(rt) = rt.as_mut() {
                let gantry = pose.gantry_towards(lps - pose.isocenter);
                rt.set_pose(BeamPose { gantry, ..pose });
            }
        }
        (HandleTarget::Couch, Start::Beam(pose)) => {
            if let Some(rt) = rt.as_mut() {
                let couch = pose.couch_towards(lps - pose.isocenter);
                rt.set_pose(BeamPose { couch, ..pose });
            }
        }
        _ => {}
    }
}

/// The handles as small spheres, the held one larger.
pub fn draw_handles(mut gizmos: Gizmos, handles: Res<GrabHandles>) {
    let colour = Color::srgb(1.0, 0.6, 0.1);
    for (target, lps) in &handles.list {
        let held = handles.held.is_some_and(|(t, _)| t == *target);
        let radius = if held { 0.008 } else { 0.005 };
        gizmos.sphere(
            Isometry3d::from_translation(lps_to_bevy(*lps)),
            radius,
            colour,
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::Shown;
    use crate::scene::lesson::Annotations;
    use medxr_gestures::input::{Controller, DeviceFrame, HandSource, Placement, Pose};
    use medxr_rendering::Mode;
    use medxr_slicing::Orientation;
    use medxr_volume::{Loaded, phantom};

    /// The handle systems in an app of their own, with the phantom, one axial plane through
    /// the volume's centre and a beam at gantry 0.
    fn app() -> (App, Entity) {
        let mut app = App::new();
        let shown = Shown::from_loaded(Loaded::generated(phantom::generate()));
        let centre = shown.volume.geometry.center_lps();
        let mut rt = RtScene::new(Vec::new(), None);
        rt.add_beam(centre);
        app.insert_resource(ShownVolume(Some(shown)))
            .insert_resource(VolumeStyle {
                slices_in_3d: true,
                ..VolumeStyle::rendered(Mode::Dvr)
            })
            .insert_resource(rt)
            .init_resource::<ToolState>()
            .init_resource::<Rehearsal>()
            .init_resource::<medxr_segmentation::plugin::SegmentEditor>()
            .init_resource::<GrabHandles>()
            .add_systems(Update, (collect_handles, apply_handles).chain());
        let plane = app
            .world_mut()
            .spawn(SliceView::new(Orientation::Axial, centre.z))
            .id();
        app.update();
        (app, plane)
    }

    /// A squeezing controller at `at` (room m) turned by `rotation`.
    fn hand(at: DVec3, rotation: DQuat, squeeze: f64) -> HandSource {
        let pose = Pose {
            position: at,
            rotation,
        };
        HandSource::Controller(Controller {
            aim: pose,
            grip: pose,
            trigger: 0.0,
            squeeze,
            thumbstick: [0.0; 2],
        })
    }

    /// The frames through the tools as the app feeds them, then one update to apply them.
    fn feed(app: &mut App, frames: &[HandSource]) {
        let world = app.world_mut();
        let volume = world
            .resource::<ShownVolume>()
            .0
            .as_ref()
            .map(|s| s.volume.clone());
        world.resource_scope(|world, mut desk: Mut<ToolState>| {
            let mut labels = world.resource_mut::<Annotations>();
            for (n, right) in frames.iter().enumerate() {
                let frame = DeviceFrame {
                    time: n as f64 * 0.011,
                    head: Pose::at(DVec3::new(0.0, 0.0, 0.6)),
                    left: HandSource::Absent,
                    right: right.clone(),
                };
                crate::scene::tools::feed(
                    &mut desk,
                    &mut labels,
                    &[frame],
                    volume.as_deref(),
                    None,
                    0.011,
                );
            }
        });
        app.update();
    }

    fn handle_of(app: &App, target: HandleTarget) -> DVec3 {
        let handles = app.world().resource::<GrabHandles>();
        handles.list.iter().find(|(t, _)| *t == target).unwrap().1
    }

    #[test]
    fn a_hand_drags_a_paths_target_and_leaves_its_entry() {
        let (mut app, _) = app();
        app.init_resource::<Annotations>();
        let (entry, target) = (
            DVec3::new(-100.0, -150.0, 40.0),
            DVec3::new(-80.0, -50.0, 40.0),
        );
        let path = medxr_rehearsal::trajectory::Trajectory::new("p", entry, target, 2.0).unwrap();
        app.world_mut()
            .resource_mut::<Rehearsal>()
            .add_path(path, None);
        app.update();
        let placement = Placement::default();
        let held = handle_of(&app, HandleTarget::PathEnd { path: 0, end: 1 });
        assert_eq!(held, target);
        let at = placement.world_of(held);
        feed(
            &mut app,
            &[
                hand(at, DQuat::IDENTITY, 1.0),
                hand(at + DVec3::X * 0.02, DQuat::IDENTITY, 1.0),
                hand(at + DVec3::X * 0.02, DQuat::IDENTITY, 0.0),
            ],
        );
        let path = &app.world().resource::<Rehearsal>().paths[0].path;
        assert_eq!(path.entry, entry);
        assert!(
            (path.target - (target + DVec3::new(20.0, 0.0, 0.0))).length() < 1e-6,
            "{}",
            path.target
        );
        let moved = path.target;
        // The next frame's handle stands where the target went.
        app.update();
        assert_eq!(
            handle_of(&app, HandleTarget::PathEnd { path: 0, end: 1 }),
            moved
        );
    }

    /// The shipped screw at `pose`, carried by a controller pointing posteriorly 5 mm to the
    /// patient's left with `snap`, picks at -300 HU: its pose after.
    fn carried_screw(
        pose: medxr_rehearsal::implant::Pose,
        snap: CarriedSnap,
    ) -> medxr_rehearsal::implant::Pose {
        let (mut app, _) = app();
        app.init_resource::<Annotations>();
        let screw =
            std::path::PathBuf::from(std::env::var_os("CARGO_MANIFEST_DIR").expect("run by cargo"))
                .join("assets/models/screw-4.5x40.stl");
        {
            let mut rehearsal = app.world_mut().resource_mut::<Rehearsal>();
            rehearsal.load_implant(&screw, DVec3::ZERO).unwrap();
            rehearsal.implant.as_mut().unwrap().pose = pose;
            rehearsal.snap_while_carried = snap;
        }
        app.world_mut().resource_mut::<ToolState>().iso = -300.0;
        app.update();
        let at = Placement::default().world_of(handle_of(&app, HandleTarget::Implant));
        feed(
            &mut app,
            &[
                hand(at, DQuat::IDENTITY, 1.0),
                hand(at + DVec3::X * 0.005, DQuat::IDENTITY, 1.0),
                hand(at + DVec3::X * 0.005, DQuat::IDENTITY, 0.0),
            ],
        );
        app.world()
            .resource::<Rehearsal>()
            .implant
            .as_ref()
            .unwrap()
            .pose
    }

    #[test]
    fn an_implant_carried_with_snapping_keeps_its_tip_on_the_surface() {
        // In the right lung, 30 mm in front of the tumour (centre (-80, 0, 40), radius 10 mm),
        // driven posteriorly (model -z to +y) at it; carried 5 mm to the patient's left, the
        // tip slides onto the tumour's surface there.
        let rotation = DQuat::from_rotation_x(90f64.to_radians());
        let pose = medxr_rehearsal::implant::Pose {
            rotation,
            translation: DVec3::new(-80.0, -40.0, 40.0),
        };
        let carried = carried_screw(pose, CarriedSnap::AlongAxis);
        let tip = carried.translation;
        let surface_y = -(10f64.powi(2) - 5f64.powi(2)).sqrt();
        assert!(
            (tip.x + 75.0).abs() < 1e-6 && (tip.z - 40.0).abs() < 1e-6,
            "{tip}"
        );
        // Within a voxel (1.25 mm) of the sphere the voxels approximate.
        assert!(
            (tip.y - surface_y).abs() < 1.25,
            "{tip} vs y = {surface_y:.2}"
        );
        assert_eq!(carried.rotation, rotation);
    }

    #[test]
    fn an_implant_carried_with_snapping_under_the_pointer_puts_its_tip_where_the_pointer_hits() {
        // Held 50 mm in front of the chest at x = -80 mm, its axis (model -z) along the
        // patient's left, where no surface lies ahead of it; carried 5 mm to the patient's left,
        // the tip lands on the skin the controller's posterior ray meets there, the torso's
        // 170 x 110 mm ellipse at x = -75 mm.
        let rotation = DQuat::from_rotation_y(-90f64.to_radians());
        let centre = medxr_rehearsal::implant::model_centre(
            &medxr_mesh::readers::read(
                &std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
                    .join("assets/models/screw-4.5x40.stl"),
            )
            .unwrap(),
        );
        let pose = medxr_rehearsal::implant::Pose {
            rotation,
            translation: DVec3::new(-80.0, -150.0, 40.0) - rotation * centre,
        };
        let carried = carried_screw(pose, CarriedSnap::UnderPointer);
        let tip = carried.translation;
        let skin_y = -110.0 * (1.0 - (75.0f64 / 170.0).powi(2)).sqrt();
        assert!(
            (tip.x + 75.0).abs() < 1e-6 && (tip.z - 40.0).abs() < 1e-6,
            "{tip}"
        );
        // Within a voxel (1.25 mm) of the ellipse the voxels approximate.
        assert!((tip.y - skin_y).abs() < 1.25, "{tip} vs y = {skin_y:.2}");
        assert!(carried.rotation.angle_between(rotation) < 1e-9);
    }

    #[test]
    fn a_hand_carries_and_turns_the_implant_held_at_its_centre() {
        let (mut app, _) = app();
        app.init_resource::<Annotations>();
        let screw =
            std::path::PathBuf::from(std::env::var_os("CARGO_MANIFEST_DIR").expect("run by cargo"))
                .join("assets/models/screw-4.5x40.stl");
        app.world_mut()
            .resource_mut::<Rehearsal>()
            .load_implant(&screw, DVec3::ZERO)
            .unwrap();
        app.update();
        let placement = Placement::default();
        let held = handle_of(&app, HandleTarget::Implant);
        let at = placement.world_of(held);
        // Carried 30 mm to the patient's left (room +X) turning 90 degrees about the room's
        // vertical: the screw's axis, along the patient's left, turns to point anteriorly.
        let turn = DQuat::from_rotation_y(90f64.to_radians());
        feed(
            &mut app,
            &[
                hand(at, DQuat::IDENTITY, 1.0),
                hand(at + DVec3::X * 0.03, turn, 1.0),
                hand(at + DVec3::X * 0.03, turn, 0.0),
            ],
        );
        let rehearsal = app.world().resource::<Rehearsal>();
        let implant = rehearsal.implant.as_ref().unwrap();
        assert!(implant.held.is_none(), "let go");
        let moved = implant.handle_lps();
        assert!(
            (moved - (held + DVec3::new(30.0, 0.0, 0.0))).length() < 1e-6,
            "{moved}"
        );
        let axis = implant.pose.rotation * DVec3::Z;
        assert!(
            (axis - placement.turn_in_lps(turn) * DVec3::X).length() < 1e-9,
            "{axis}"
        );
        assert!(
            axis.y.abs() > 0.999,
            "points along anterior-posterior: {axis}"
        );
    }

    #[test]
    fn a_hand_carries_and_turns_a_slicing_plane_held_at_its_handle() {
        let (mut app, plane) = app();
        app.init_resource::<Annotations>();
        let placement = Placement::default();
        let at = placement.world_of(handle_of(&app, HandleTarget::Slice(plane)));
        // Take hold, move 20 mm superior (room +Y) and tilt 30 degrees about the room's X
        // (the patient's left-right axis).
        let tilt = DQuat::from_rotation_x(30f64.to_radians());
        feed(
            &mut app,
            &[
                hand(at, DQuat::IDENTITY, 1.0),
                hand(at + DVec3::Y * 0.02, tilt, 1.0),
            ],
        );
        let view = app.world().get::<SliceView>(plane).unwrap().clone();
        let expected_normal = placement.turn_in_lps(tilt) * DVec3::Z;
        assert!(
            (view.normal() - expected_normal).length() < 1e-9,
            "{}",
            view.normal()
        );
        // The plane passes through where the hand put its handle.
        let centre = app
            .world()
            .resource::<ShownVolume>()
            .0
            .as_ref()
            .unwrap()
            .volume
            .geometry
            .center_lps();
        let moved_to = centre + DVec3::Z * 20.0;
        assert!((view.normal().dot(moved_to) - view.position_mm).abs() < 1e-6);
        feed(&mut app, &[hand(at, tilt, 0.0)]);
        assert!(app.world().resource::<GrabHandles>().held.is_none());
    }

    #[test]
    fn a_hand_drags_a_crop_corner_and_swings_the_gantry() {
        let (mut app, _) = app();
        app.init_resource::<Annotations>();
        let placement = Placement::default();
        let corner = placement.world_of(handle_of(&app, HandleTarget::CropCorner(1)));
        // The high corner 30 mm towards the patient's right (room -X): the box narrows.
        feed(
            &mut app,
            &[
                hand(corner, DQuat::IDENTITY, 1.0),
                hand(corner - DVec3::X * 0.03, DQuat::IDENTITY, 1.0),
                hand(corner - DVec3::X * 0.03, DQuat::IDENTITY, 0.0),
            ],
        );
        let style = app.world().resource::<VolumeStyle>();
        let g = &app
            .world()
            .resource::<ShownVolume>()
            .0
            .as_ref()
            .unwrap()
            .volume
            .geometry;
        let width_mm = (style.crop[1].x - style.crop[0].x) * g.max_index().x * g.spacing.x;
        let full_mm = g.max_index().x * g.spacing.x;
        assert!(
            (full_mm - width_mm - 30.0).abs() < 1e-6,
            "{width_mm} of {full_mm}"
        );
        assert_eq!(style.crop[1].y, 1.0);
        // The gantry handle, above the patient at gantry 0, carried round to the patient's left:
        // gantry 90.
        let gantry = handle_of(&app, HandleTarget::Gantry);
        let pose = app.world().resource::<RtScene>().pose.unwrap();
        let left = pose.isocenter + DVec3::X * BEAM_HANDLE_MM;
        let (from, to) = (placement.world_of(gantry), placement.world_of(left));
        feed(
            &mut app,
            &[
                hand(from, DQuat::IDENTITY, 1.0),
                hand(to, DQuat::IDENTITY, 1.0),
            ],
        );
        let turned = app.world().resource::<RtScene>().pose.unwrap();
        assert!((turned.gantry - 90.0).abs() < 0.011, "{}", turned.gantry);
        assert_eq!(turned.couch, pose.couch);
    }
}
