//! Procedure rehearsal in the viewer, for the mouse, the controllers and the hands alike: paths
//! planned with the path tool (their clearance from the segmentation's structures worked out in
//! the background), the burr cutting the shown volume (the box it changed written into the
//! volume texture in place, picks passing through the cut (the tools' [`Cut`]), undone stroke
//! by stroke), and an
//! implant that a grab carries and turns, its contacts worked out when it is let go.

use crate::scene::ShownVolume;
use crate::scene::tools::{Cut, ToolState};
use bevy::prelude::*;
use bevy::tasks::{AsyncComputeTaskPool, Task, futures::check_ready};
use glam::DVec3;
use medxr_gestures::tools::ToolEvent;
use medxr_rehearsal::implant::{Contact, Pose, contacts, model_centre, placed};
use medxr_rehearsal::resect::{Blade, BladePose, IndexBox, ResectError, Resection, StrokeReport};
use medxr_rehearsal::trajectory::{Clearance, TooClose, Trajectory};
use medxr_rendering::plugin::{TexelBox, TexelEdits, VolumeTextures};
use medxr_segmentation::LabelMap;
use medxr_segmentation::plugin::SegmentEditor;
use medxr_slicing::plugin::SliceView;
use medxr_volume::Volume;
use medxr_volume::plugin::{CutAway, PatientVolume};
use std::sync::Arc;

/// A planned path and, once worked out, its clearance from each structure.
pub struct PlannedPath {
    pub path: Trajectory,
    pub clearances: Option<Vec<(Clearance, Vec<TooClose>)>>,
    task: Option<Task<Vec<(Clearance, Vec<TooClose>)>>>,
}

/// The implant in the scene: its model (mm), its pose, the entity showing it, and while a hand
/// holds it, its pose and the hand's point when the hand took hold.
pub struct PlacedImplant {
    pub name: String,
    pub model: Arc<medxr_mesh::Mesh>,
    /// The model's box centre (model mm), where a hand takes hold of it.
    centre: DVec3,
    pub pose: Pose,
    pub held: Option<(Pose, DVec3)>,
    pub contacts: Option<Vec<Contact>>,
    entity: Option<Entity>,
    task: Option<Task<Vec<Contact>>>,
}

impl PlacedImplant {
    /// Where a hand takes hold of it: its model's box centre, placed.
    pub fn handle_lps(&self) -> DVec3 {
        self.pose.apply(self.centre)
    }
}

#[derive(Resource)]
pub struct Rehearsal {
    pub path_diameter_mm: f64,
    pub margin_mm: f64,
    pub burr_diameter_mm: f64,
    /// Structures of the segmentation the burr must not remove.
    pub protect: Vec<String>,
    pub paths: Vec<PlannedPath>,
    /// The volume the paths were planned on.
    planned_on: Option<Arc<Volume>>,
    /// The burr's last centre while select is held.
    pub burr_at: Option<DVec3>,
    /// The blade's size, and where it was last while select is held.
    pub blade: Blade,
    pub blade_at: Option<BladePose>,
    protected: Option<Vec<bool>>,
    pub implant: Option<PlacedImplant>,
    /// The model the Load button places (the desktop puts the shipped screw here).
    pub model_path: String,
    /// What happened last (a stroke's removed volume, a file written, an error).
    pub status: Vec<String>,
    /// The path the slice views follow, and the depth of the plane across it.
    pub follow: Option<FollowPath>,
    /// Where the implant's tip goes while a hand or the mouse carries it.
    pub snap_while_carried: CarriedSnap,
}

/// How a carried implant follows the anatomy: not at all, its tip kept on the first surface at
/// the pick level along its own axis, or its tip on the first surface under the carrying
/// pointer (its turn kept).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum CarriedSnap {
    #[default]
    Off,
    AlongAxis,
    UnderPointer,
}

/// The slice views turned to follow a path: one across it at `depth_mm` from the entry (the
/// probe's-eye view), the other two along it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FollowPath {
    pub path: usize,
    pub depth_mm: f64,
}

impl Rehearsal {
    /// A planned path, its clearance from each structure of `map` measured in the background.
    pub fn add_path(&mut self, path: Trajectory, map: Option<&medxr_segmentation::LabelMap>) {
        self.paths.push(PlannedPath {
            path,
            clearances: None,
            task: None,
        });
        self.measure_path(self.paths.len() - 1, map);
    }

    /// Measure path `index`'s clearance from each structure of `map` again, in the background
    /// (after its ends moved); what it had measured is dropped at once.
    pub fn measure_path(&mut self, index: usize, map: Option<&medxr_segmentation::LabelMap>) {
        let margin = self.margin_mm;
        let Some(planned) = self.paths.get_mut(index) else {
            return;
        };
        planned.clearances = None;
        planned.task = map.cloned().map(|map| {
            let path = planned.path.clone();
            AsyncComputeTaskPool::get()
                .spawn(async move { medxr_rehearsal::structures::clearances(&path, &map, margin) })
        });
    }

    /// Move path `index`'s entry (`end` 0) or target (1) to `lps`, unless that leaves no path;
    /// its clearances wait for [`Self::measure_path`].
    pub fn move_path_end(&mut self, index: usize, end: usize, lps: DVec3) {
        let Some(planned) = self.paths.get_mut(index) else {
            return;
        };
        let p = &planned.path;
        let (entry, target) = if end == 0 {
            (lps, p.target)
        } else {
            (p.entry, lps)
        };
        if let Ok(moved) = Trajectory::new(p.name.clone(), entry, target, p.diameter_mm) {
            planned.path = moved;
            planned.clearances = None;
            planned.task = None;
        }
    }
}

impl Default for Rehearsal {
    fn default() -> Self {
        Self {
            path_diameter_mm: 1.2,
            margin_mm: 5.0,
            burr_diameter_mm: 5.0,
            protect: Vec::new(),
            paths: Vec::new(),
            planned_on: None,
            burr_at: None,
            blade: Blade::DEFAULT,
            blade_at: None,
            protected: None,
            implant: None,
            model_path: String::new(),
            status: Vec::new(),
            follow: None,
            snap_while_carried: CarriedSnap::Off,
        }
    }
}

impl Rehearsal {
    /// Whether a burr or blade stroke is under way (select held).
    pub fn cutting(&self) -> bool {
        self.burr_at.is_some() || self.blade_at.is_some()
    }

    /// The protected structures' mask for a stroke that starts now.
    fn protect_for_stroke(&mut self, map: Option<&medxr_segmentation::LabelMap>) {
        let mask = map
            .filter(|_| !self.protect.is_empty())
            .map(|m| medxr_rehearsal::structures::protected_mask(m, &self.protect))
            .transpose();
        self.protected = mask.unwrap_or_else(|e| {
            self.say(format!("protect {e}"));
            None
        });
    }

    pub fn say(&mut self, line: String) {
        self.status.push(line);
        let excess = self.status.len().saturating_sub(6);
        self.status.drain(..excess);
    }

    /// A replay's set-up: its path, burr and protected structures, and its implant where the
    /// recording starts it.
    pub fn set_up(&mut self, setup: medxr_gestures::record::Rehearsal, map: Option<&LabelMap>) {
        if let Some(d) = setup.path_diameter_mm {
            self.path_diameter_mm = d;
        }
        if let Some(m) = setup.margin_mm {
            self.margin_mm = m;
        }
        if let Some(d) = setup.burr_diameter_mm {
            self.burr_diameter_mm = d;
        }
        if let Some([depth_mm, width_mm, thickness_mm]) = setup.blade_mm {
            self.blade = Blade {
                depth_mm,
                width_mm,
                thickness_mm,
            };
        }
        self.protect = setup.protect;
        if let Some(recorded) = setup.implant {
            let path = std::path::PathBuf::from(&recorded.model);
            match self.load_implant(&path, recorded.translation) {
                Ok(()) => {
                    if let Some(implant) = self.implant.as_mut() {
                        implant.pose = Pose {
                            rotation: recorded.rotation.normalize(),
                            translation: recorded.translation,
                        };
                        start_contacts(implant, map);
                    }
                }
                Err(e) => self.say(e),
            }
        }
    }

    /// Place the model at `path` at the volume's centre, its axis along the patient's left.
    pub fn load_implant(&mut self, path: &std::path::Path, centre: DVec3) -> Result<(), String> {
        let model = medxr_mesh::readers::read(path)?;
        if model.triangles.is_empty() {
            return Err(format!("{}: the model has no triangles", path.display()));
        }
        let pose = Pose::aligned(centre, centre + DVec3::X).expect("two distinct points");
        let name = path
            .file_name()
            .map_or(String::new(), |n| n.to_string_lossy().into_owned());
        let entity = self.implant.take().and_then(|old| old.entity);
        self.implant = Some(PlacedImplant {
            name,
            centre: model_centre(&model),
            model: Arc::new(model),
            pose,
            held: None,
            contacts: None,
            entity,
            task: None,
        });
        Ok(())
    }
}

/// The box of `cut` as texels of `textures`' grid with the removed voxels empty, queued for the
/// volume texture.
fn upload_box(cut: &Resection, within: &IndexBox, textures: &VolumeTextures, edits: &TexelEdits) {
    let origin = [0, 1, 2].map(|a| *within[a].start());
    let size = [0, 1, 2].map(|a| within[a].clone().count());
    let removed = cut.removed();
    if let Some(bytes) = textures.grid.texels_of_box(origin, size, |n| removed[n]) {
        edits.push(
            textures.volume.id(),
            TexelBox {
                origin,
                size,
                bytes,
            },
        );
    }
}

/// The rehearsal in every medxr app: its state, the tools' events applied, background results
/// taken in, the implant shown.
pub struct RehearsalPlugin;

impl Plugin for RehearsalPlugin {
    fn build(&self, app: &mut App) {
        app.init_resource::<Rehearsal>().add_systems(
            Update,
            (
                apply_rehearsal_events,
                share_cut,
                poll_rehearsal_tasks,
                show_implant,
                follow_path,
            )
                .chain(),
        );
    }
}

/// The tools' path and burr events applied to the rehearsal; the burr cuts the tools' [`Cut`].
pub fn apply_rehearsal_events(
    shown: Res<ShownVolume>,
    editor: Res<SegmentEditor>,
    textures: Query<&VolumeTextures, With<PatientVolume>>,
    edits: Res<TexelEdits>,
    desk: Option<ResMut<ToolState>>,
    mut rehearsal: ResMut<Rehearsal>,
) {
    let Some(mut desk) = desk else { return };
    let events = std::mem::take(&mut desk.rehearsal_events);
    let Some(volume) = shown.0.as_ref().map(|s| s.volume.clone()) else {
        return;
    };
    if let Some(setup) = desk.replayed_rehearsal.take() {
        rehearsal.set_up(setup, editor.map.as_ref());
    }
    if !rehearsal
        .planned_on
        .as_ref()
        .is_some_and(|v| Arc::ptr_eq(v, &volume))
    {
        // A new volume: its own cut, its own paths.
        desk.cut = None;
        rehearsal.planned_on = Some(volume.clone());
        rehearsal.paths.clear();
        rehearsal.burr_at = None;
        rehearsal.blade_at = None;
    }
    let map = editor
        .map
        .as_ref()
        .filter(|m| m.geometry == volume.geometry);
    for event in events {
        match event {
            ToolEvent::PathPlanned { entry, target } => {
                let name = format!("path {}", rehearsal.paths.len() + 1);
                match Trajectory::new(name, entry, target, rehearsal.path_diameter_mm) {
                    Ok(path) => rehearsal.add_path(path, map),
                    Err(e) => rehearsal.say(format!("no path: {e}")),
                }
            }
            ToolEvent::Burred { lps, .. } => {
                let radius = rehearsal.burr_diameter_mm / 2.0;
                let starting = rehearsal.burr_at.is_none();
                if starting {
                    rehearsal.protect_for_stroke(map);
                }
                let from = rehearsal.burr_at.unwrap_or(lps);
                // A burr sweeps from its last place to this one; one that jumps (the mouse's
                // first hit moving onto a deeper surface) is set down there instead, rather
                // than tunnelling through what lies between.
                let points = if from.distance(lps) <= 2.0 * radius {
                    vec![from, lps]
                } else {
                    vec![lps]
                };
                let protected = rehearsal.protected.as_deref();
                let report = cut_and_show(&mut desk, &volume, &textures, &edits, |cut| {
                    if starting {
                        cut.stroke(&points, radius, protected)
                    } else {
                        cut.extend(&points, radius, protected)
                    }
                });
                rehearsal.burr_at = Some(lps);
                if let Err(e) = report {
                    rehearsal.say(format!("burr: {e}"));
                }
            }
            ToolEvent::Bladed {
                tip, along, across, ..
            } => {
                let pose = BladePose { tip, along, across };
                let starting = rehearsal.blade_at.is_none();
                if starting {
                    rehearsal.protect_for_stroke(map);
                }
                // A blade whose tip jumps deeper or back by more than its reach (the mouse's hit
                // moving onto a surface behind) is set down there rather than dragged through
                // what lies between; moved across, however far in a frame, it cuts all the way.
                let from = rehearsal
                    .blade_at
                    .filter(|last| (tip - last.tip).dot(along).abs() <= rehearsal.blade.depth_mm)
                    .unwrap_or(pose);
                let (blade, protected) = (rehearsal.blade, rehearsal.protected.as_deref());
                let report = cut_and_show(&mut desk, &volume, &textures, &edits, |cut| {
                    cut.cut(&from, &pose, &blade, protected, !starting)
                });
                rehearsal.blade_at = Some(pose);
                if let Err(e) = report {
                    rehearsal.say(format!("blade: {e}"));
                }
            }
            ToolEvent::BurrLifted { .. } | ToolEvent::BladeLifted { .. } => {
                rehearsal.burr_at = None;
                rehearsal.blade_at = None;
                if let Some(cut) = &desk.cut {
                    rehearsal.say(format!(
                        "removed {:.3} ml in all",
                        cut.resection.removed_ml()
                    ));
                }
            }
            _ => {}
        }
    }
}

/// One frame of a burr's or a blade's stroke made in the tools' cut of `volume` (begun on the
/// first stroke), and the box it changed written into the volume texture.
fn cut_and_show(
    desk: &mut ToolState,
    volume: &Arc<Volume>,
    textures: &Query<&VolumeTextures, With<PatientVolume>>,
    edits: &TexelEdits,
    stroke: impl FnOnce(&mut Resection) -> Result<StrokeReport, ResectError>,
) -> Result<(), ResectError> {
    let cut = &mut desk
        .cut
        .get_or_insert_with(|| Cut {
            resection: Resection::new(&volume.geometry),
            of: volume.clone(),
        })
        .resection;
    let report = stroke(cut)?;
    if let (Some(within), Ok(t)) = (&report.changed, textures.single()) {
        upload_box(cut, within, t, edits);
    }
    Ok(())
}

/// Once a burr stroke is done, undone or redone, the slices, the isosurfaces and the segments'
/// surfaces are made again without what it removed (once per stroke, not per frame of it);
/// with no cut (a new volume) they are whole again.
fn share_cut(
    desk: Option<Res<ToolState>>,
    rehearsal: Res<Rehearsal>,
    cut_away: Option<ResMut<CutAway>>,
    mut shared_revision: Local<Option<u64>>,
) {
    let Some(mut cut_away) = cut_away else { return };
    if rehearsal.cutting() {
        return;
    }
    let cut = desk
        .as_ref()
        .and_then(|d| d.cut.as_ref())
        .map(|c| &c.resection);
    let revision = cut.map(|c| c.revision());
    if *shared_revision == revision {
        return;
    }
    *shared_revision = revision;
    let removed: Option<Arc<[bool]>> = cut
        .filter(|c| c.removed().contains(&true))
        .map(|c| c.removed().into());
    // Nothing removed before or now: the surfaces need not be made again.
    if removed.is_some() || cut_away.0.is_some() {
        cut_away.0 = removed;
    }
}

/// Undo (or redo) the last burr stroke, the texture updated where it changed; what happened
/// when there was nothing to do.
pub fn undo_stroke(
    cut: Option<&mut Cut>,
    redo: bool,
    textures: Option<&VolumeTextures>,
    edits: &TexelEdits,
) -> Option<String> {
    let nothing = format!("nothing to {}", if redo { "redo" } else { "undo" });
    let Some(cut) = cut else {
        return Some(nothing);
    };
    let cut = &mut cut.resection;
    let changed = if redo { cut.redo() } else { cut.undo() };
    match (changed, textures) {
        (Some(Some(within)), Some(t)) => upload_box(cut, &within, t, edits),
        (None, _) => return Some(nothing),
        _ => {}
    }
    None
}

/// Background results in: paths' clearances, the implant's contacts.
pub fn poll_rehearsal_tasks(mut rehearsal: ResMut<Rehearsal>) {
    for planned in &mut rehearsal.paths {
        if let Some(task) = &mut planned.task
            && let Some(found) = check_ready(task)
        {
            planned.clearances = Some(found);
            planned.task = None;
        }
    }
    if let Some(implant) = &mut rehearsal.implant
        && let Some(task) = &mut implant.task
        && let Some(found) = check_ready(task)
    {
        implant.contacts = Some(found);
        implant.task = None;
    }
}

/// Work out the implant's contacts with the segmentation's structures in the background.
pub fn start_contacts(implant: &mut PlacedImplant, map: Option<&LabelMap>) {
    implant.contacts = None;
    let Some(map) = map.cloned() else {
        implant.task = None;
        return;
    };
    let (model, pose) = (implant.model.clone(), implant.pose);
    implant.task = Some(AsyncComputeTaskPool::get().spawn(async move {
        let surfaces = medxr_rehearsal::structures::surfaces(&map);
        contacts(
            &placed(&model, &pose),
            &surfaces,
            map.labels(),
            &map.geometry,
        )
    }));
}

/// The implant's entity: spawned with its mesh when placed, moved with its pose.
pub fn show_implant(
    mut commands: Commands,
    mut meshes: ResMut<Assets<Mesh>>,
    mut materials: ResMut<Assets<StandardMaterial>>,
    mut rehearsal: ResMut<Rehearsal>,
    mut transforms: Query<&mut Transform>,
) {
    let Some(implant) = rehearsal.implant.as_mut() else {
        return;
    };
    let axes = medxr_volume::coords::lps_axes_in_world();
    let rotation = (axes * implant.pose.rotation * axes.inverse()).as_quat();
    let transform = Transform {
        translation: medxr_volume::lps_to_bevy(implant.pose.translation),
        rotation,
        ..default()
    };
    match implant.entity.and_then(|e| transforms.get_mut(e).ok()) {
        Some(mut shown) => {
            if *shown != transform {
                *shown = transform;
            }
        }
        None => {
            let mesh = meshes.add(medxr_mesh::plugin::bevy_mesh(&implant.model));
            let material = materials.add(StandardMaterial {
                base_color: Color::srgb(0.75, 0.78, 0.82),
                metallic: 0.6,
                perceptual_roughness: 0.35,
                ..default()
            });
            implant.entity = Some(
                commands
                    .spawn((
                        Mesh3d(mesh),
                        MeshMaterial3d(material),
                        transform,
                        Name::new("implant"),
                    ))
                    .id(),
            );
        }
    }
}

/// The slice views follow the chosen path: each takes the plane (across the path at the depth,
/// or along it) whose normal lies closest to its own, so none turns further than it must. When
/// following stops, the views go back to their standard planes through the last depth's point.
fn follow_path(
    rehearsal: Res<Rehearsal>,
    mut views: Query<&mut SliceView>,
    mut last_point: Local<Option<DVec3>>,
) {
    let followed = rehearsal
        .follow
        .and_then(|f| Some((rehearsal.paths.get(f.path)?, f.depth_mm)));
    let Some((planned, depth_mm)) = followed else {
        if let Some(point) = last_point.take() {
            for mut view in &mut views {
                view.tilt_deg = [0.0; 2];
                view.position_mm = view.normal().dot(point);
            }
        }
        return;
    };
    let planes = planned.path.probe_planes(depth_mm);
    *last_point = Some(planes.across.1);
    let mut views: Vec<_> = views.iter_mut().collect();
    views.sort_by_key(|v| v.orientation as usize);
    let Ok(three) = <&mut [Mut<SliceView>; 3]>::try_from(views.as_mut_slice()) else {
        return;
    };
    let standard = three.each_ref().map(|v| v.orientation.normal());
    for (view, (normal, point)) in three.iter_mut().zip(planes.for_views(standard)) {
        let mut turned = view.clone();
        turned.orient_through(normal, point);
        if **view != turned {
            **view = turned;
        }
    }
}

/// Paths as lines (red where within the margin of a structure), their ends as dots, and the
/// burr's sphere or the blade's outline while it cuts.
pub fn draw_rehearsal(mut gizmos: Gizmos, rehearsal: Res<Rehearsal>) {
    let bevy = medxr_volume::lps_to_bevy;
    let (clear, near) = (Color::srgb(0.3, 0.9, 0.4), Color::srgb(1.0, 0.25, 0.2));
    for planned in &rehearsal.paths {
        let p = &planned.path;
        gizmos.line(bevy(p.entry), bevy(p.target), clear);
        for stretch in planned.clearances.iter().flatten().flat_map(|(_, s)| s) {
            gizmos.line(
                bevy(p.point_at(stretch.from_mm)),
                bevy(p.point_at(stretch.to_mm)),
                near,
            );
        }
        for end in [p.entry, p.target] {
            gizmos.sphere(Isometry3d::from_translation(bevy(end)), 0.002, clear);
        }
    }
    let tool = Color::srgb(1.0, 0.6, 0.1);
    if let Some(at) = rehearsal.burr_at {
        gizmos.sphere(
            Isometry3d::from_translation(bevy(at)),
            (rehearsal.burr_diameter_mm / 2000.0) as f32,
            tool,
        );
    }
    if let Some(pose) = rehearsal.blade_at {
        let half_edge = pose.across * rehearsal.blade.width_mm / 2.0;
        let reach = pose.along * rehearsal.blade.depth_mm;
        let corners = [
            pose.tip - half_edge,
            pose.tip + half_edge,
            pose.tip + half_edge + reach,
            pose.tip - half_edge + reach,
        ];
        for (a, b) in corners.iter().zip(corners.iter().cycle().skip(1)) {
            gizmos.line(bevy(*a), bevy(*b), tool);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use medxr_slicing::Orientation;

    #[test]
    fn following_a_path_turns_one_view_across_it_at_the_depth_and_two_along_it() {
        let mut app = App::new();
        app.init_resource::<Rehearsal>()
            .add_systems(Update, follow_path);
        for orientation in Orientation::ALL {
            app.world_mut().spawn(SliceView::new(orientation, 0.0));
        }
        // A needle from the front and the right towards the tumour, as a biopsy goes.
        let path = Trajectory::new(
            "biopsy",
            DVec3::new(-110.0, -150.0, 70.0),
            DVec3::new(-80.0, 0.0, 40.0),
            2.0,
        )
        .unwrap();
        {
            let mut rehearsal = app.world_mut().resource_mut::<Rehearsal>();
            rehearsal.add_path(path.clone(), None);
            rehearsal.follow = Some(FollowPath {
                path: 0,
                depth_mm: 60.0,
            });
        }
        app.update();
        let views: Vec<SliceView> = app
            .world_mut()
            .query::<&SliceView>()
            .iter(app.world())
            .cloned()
            .collect();
        let at_depth = path.point_at(60.0);
        let across: Vec<_> = views
            .iter()
            .filter(|v| v.normal().dot(path.direction()).abs() > 1.0 - 1e-9)
            .collect();
        assert_eq!(across.len(), 1, "one view across the path");
        // The path runs mostly from front to back: the coronal view turns across it.
        assert_eq!(across[0].orientation, Orientation::Coronal);
        assert!((across[0].normal().dot(at_depth) - across[0].position_mm).abs() < 1e-9);
        for view in views
            .iter()
            .filter(|v| v.orientation != Orientation::Coronal)
        {
            for end in [path.entry, path.target] {
                let off = view.normal().dot(end) - view.position_mm;
                assert!(
                    off.abs() < 1e-9,
                    "{:?} is {off} mm off the path",
                    view.orientation
                );
            }
        }
        // Stopping turns the views back to their standard planes through the last depth.
        app.world_mut().resource_mut::<Rehearsal>().follow = None;
        app.update();
        for view in app.world_mut().query::<&SliceView>().iter(app.world()) {
            assert_eq!(view.tilt_deg, [0.0; 2]);
            let expected = view.orientation.normal().dot(at_depth);
            assert!((view.position_mm - expected).abs() < 1e-9);
        }
    }
}
