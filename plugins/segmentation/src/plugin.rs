//! The Bevy adapter: one [`SegmentEditor`] holds the label map of the shown volume. After each
//! edit the labels are drawn over every slice at once, and each touched segment's surface is
//! re-extracted on a background task and shown as a child of the volume.

use crate::labelmap::{EditSummary, LabelMap};
use bevy::asset::RenderAssetUsages;
use bevy::mesh::PrimitiveTopology;
use bevy::prelude::*;
use bevy::tasks::{AsyncComputeTaskPool, Task, block_on, poll_once};
use medxr_mesh::plugin::Surface;
use medxr_slicing::overlay::OverlayKind;
use medxr_slicing::plugin::SliceOverlay;
use medxr_volume::plugin::{CutAway, PatientVolume, VolumeAsset};
use medxr_volume::{Volume, Voxels};
use std::path::PathBuf;
use std::sync::Arc;

/// The label map being edited, on the grid of the volume it was made for.
#[derive(Resource, Default)]
pub struct SegmentEditor {
    /// The volume the labels belong to (tools read its values).
    pub reference: Option<Arc<Volume>>,
    pub map: Option<LabelMap>,
    /// The segment the tools edit.
    pub active: Option<u8>,
    /// Segments drawn neither on the slices nor in 3D.
    pub hidden: Vec<u8>,
    /// Show segments as surfaces in the 3D view.
    pub surfaces: bool,
    /// A label file to open on the next volume's grid instead of an empty map
    /// (`--segmentation`).
    pub pending: Option<PathBuf>,
    /// A label map to put on the next volume (e.g. the phantom's anatomy for a lesson).
    pub pending_map: Option<LabelMap>,
    /// Opacity on the slices per segment (1 for those not listed), on top of the overlay's.
    pub opacity: Vec<(u8, f32)>,
    /// When not empty, only these segments get surfaces (a lesson's highlighted structures).
    pub highlighted: Vec<u8>,
    /// The file the map was opened from: never written over.
    pub source: Option<PathBuf>,
    /// What the last operation did, or why it failed, for the panel.
    pub status: String,
    /// Bumped by every change the slices and surfaces must follow.
    revision: u64,
    shown_revision: u64,
    /// The slice overlay shows this map (once it has had a segment; until then another overlay,
    /// such as a dose, stays).
    owns_overlay: bool,
    /// Segments whose surfaces are out of date.
    dirty: Vec<u8>,
}

impl SegmentEditor {
    /// Record what an edit (or undo/redo) changed, so slices and surfaces follow.
    pub fn changed(&mut self, summary: &EditSummary) {
        self.revision += 1;
        for &v in &summary.touched {
            if !self.dirty.contains(&v) {
                self.dirty.push(v);
            }
        }
    }

    /// Counts changes; equal revisions mean equal labels and segments.
    pub fn revision(&self) -> u64 {
        self.revision
    }

    /// Every segment's surface and the overlay are out of date (a new map, a style change).
    pub fn changed_all(&mut self) {
        self.revision += 1;
        self.surfaces_out_of_date();
    }

    fn surfaces_out_of_date(&mut self) {
        self.dirty = self
            .map
            .iter()
            .flat_map(|m| m.segments().iter().map(|s| s.value))
            .collect();
    }
}

/// A segment's surface, a child of the volume entity.
#[derive(Component, Clone, Copy, Debug, PartialEq, Eq)]
#[require(Transform, Visibility)]
pub struct SegmentSurface(pub u8);

/// A segment surface being extracted.
#[derive(Component)]
pub struct SegmentSurfaceTask(Task<medxr_mesh::Mesh>);

pub struct SegmentationPlugin;

impl Plugin for SegmentationPlugin {
    fn build(&self, app: &mut App) {
        app.init_resource::<SegmentEditor>()
            .init_resource::<CutAway>()
            .add_systems(
                Update,
                (
                    attach_to_volume,
                    show_on_slices,
                    start_surfaces,
                    finish_surfaces,
                )
                    .chain(),
            );
    }
}

/// A new volume gets a label map on its grid: the pending one if it fits, else an empty one.
fn attach_to_volume(
    mut editor: ResMut<SegmentEditor>,
    volumes: Query<&PatientVolume>,
    assets: Res<Assets<VolumeAsset>>,
) {
    let Some(VolumeAsset(volume)) = volumes.iter().next().and_then(|v| assets.get(&v.0)) else {
        return;
    };
    if editor
        .reference
        .as_ref()
        .is_some_and(|r| Arc::ptr_eq(r, volume))
    {
        return;
    }
    let pending = editor.pending.take();
    let pending_map = editor
        .pending_map
        .take()
        .filter(|m| m.geometry == volume.geometry);
    let map = match pending
        .as_deref()
        .map(|path| (path, crate::io::read_labels(path, Some(&volume.geometry))))
    {
        Some((path, Ok(map))) => {
            editor.status = format!(
                "opened {} ({} segments)",
                path.display(),
                map.segments().len()
            );
            editor.source = Some(path.to_path_buf());
            map
        }
        Some((_, Err(e))) => {
            warn!("{e}");
            editor.status = format!("{e}; starting an empty segmentation");
            LabelMap::new(&volume.geometry)
        }
        None => pending_map.unwrap_or_else(|| LabelMap::new(&volume.geometry)),
    };
    editor.active = map.segments().first().map(|s| s.value);
    editor.reference = Some(volume.clone());
    editor.map = Some(map);
    editor.hidden.clear();
    editor.changed_all();
}

/// The visible segments over every slice, in their colours, whenever the labels change.
fn show_on_slices(
    mut commands: Commands,
    mut editor: ResMut<SegmentEditor>,
    overlay: Option<Res<SliceOverlay>>,
) {
    if editor.revision == editor.shown_revision {
        return;
    }
    editor.shown_revision = editor.revision;
    let Some(map) = &editor.map else { return };
    if map.segments().is_empty() && !editor.owns_overlay {
        return;
    }
    let colors = map
        .segments()
        .iter()
        .filter(|s| !editor.hidden.contains(&s.value))
        .map(|s| (s.value as i64, s.color))
        .collect();
    let opacity = overlay.as_deref().map_or(0.5, |o| o.opacity);
    // Hidden segments are background here (the overlay would give unknown labels a colour).
    let mut shown = map.to_volume();
    if let (false, Voxels::U8(values)) = (editor.hidden.is_empty(), &mut shown.voxels) {
        let mut hidden = [false; 256];
        editor
            .hidden
            .iter()
            .for_each(|&v| hidden[v as usize] = true);
        values
            .iter_mut()
            .filter(|v| hidden[**v as usize])
            .for_each(|v| *v = 0);
    }
    commands.insert_resource(SliceOverlay {
        volume: Arc::new(shown),
        kind: OverlayKind::Labels {
            colors,
            opacity: editor.opacity.iter().map(|&(v, o)| (v as i64, o)).collect(),
        },
        opacity,
        isodose_gy: Vec::new(),
    });
    editor.owns_overlay = true;
}

/// Re-extract the surfaces of the segments an edit touched (all of them when the cut changes,
/// leaving what it removed out), each on its own task; a newer task replaces (and so cancels)
/// an older one of the same segment.
fn start_surfaces(
    mut commands: Commands,
    mut editor: ResMut<SegmentEditor>,
    volumes: Query<Entity, With<PatientVolume>>,
    mut surfaces: Query<(Entity, &SegmentSurface, &mut Visibility)>,
    cut: Res<CutAway>,
) {
    let Some(volume) = volumes.iter().next() else {
        return;
    };
    if cut.is_changed() && !cut.is_added() {
        editor.surfaces_out_of_date();
    }
    let Some(map) = editor.map.as_ref() else {
        return;
    };
    for (entity, surface, mut visibility) in &mut surfaces {
        let shown = editor.surfaces
            && map.segment(surface.0).is_some()
            && !editor.hidden.contains(&surface.0)
            && (editor.highlighted.is_empty() || editor.highlighted.contains(&surface.0));
        let wanted = if shown {
            Visibility::Inherited
        } else {
            Visibility::Hidden
        };
        if *visibility != wanted {
            *visibility = wanted;
        }
        if map.segment(surface.0).is_none() {
            commands.entity(entity).despawn();
        }
    }
    if !editor.surfaces || editor.dirty.is_empty() {
        return;
    }
    let dirty = std::mem::take(&mut editor.dirty);
    let map = editor.map.as_ref().expect("checked above");
    // One copy of the labels shared by this frame's tasks, without what was cut away.
    let labels: Arc<[u8]> = match cut.0.as_deref() {
        Some(removed) if removed.len() == map.labels().len() => map
            .labels()
            .iter()
            .zip(removed)
            .map(|(&label, &gone)| if gone { 0 } else { label })
            .collect(),
        _ => map.labels().into(),
    };
    for value in dirty {
        if map.segment(value).is_none()
            || !(editor.highlighted.is_empty() || editor.highlighted.contains(&value))
        {
            continue;
        }
        let (geometry, labels) = (map.geometry.clone(), labels.clone());
        let task = AsyncComputeTaskPool::get()
            .spawn(async move { crate::surface::surface_of(&geometry, &labels, value) });
        match surfaces.iter().find(|(_, s, _)| s.0 == value) {
            Some((entity, _, _)) => {
                commands.entity(entity).insert(SegmentSurfaceTask(task));
            }
            None => {
                commands.spawn((
                    SegmentSurface(value),
                    SegmentSurfaceTask(task),
                    Name::new(format!("segment {value}")),
                    ChildOf(volume),
                ));
            }
        }
    }
}

fn finish_surfaces(
    mut commands: Commands,
    editor: Res<SegmentEditor>,
    mut tasks: Query<(
        Entity,
        &SegmentSurface,
        &mut SegmentSurfaceTask,
        Option<&Mesh3d>,
    )>,
    mut meshes: ResMut<Assets<Mesh>>,
    mut materials: ResMut<Assets<StandardMaterial>>,
) {
    for (entity, segment, mut task, shown) in &mut tasks {
        let Some(surface) = block_on(poll_once(&mut task.0)) else {
            continue;
        };
        let Some(info) = editor.map.as_ref().and_then(|m| m.segment(segment.0)) else {
            continue;
        };
        let [r, g, b] = info.color;
        let material = materials.add(StandardMaterial {
            base_color: Color::srgb(r, g, b),
            perceptual_roughness: 0.6,
            ..default()
        });
        // The surface plugin fills the mesh, cut to the clip planes, when `Surface` changes.
        let mesh = shown.map_or_else(
            || {
                meshes.add(Mesh::new(
                    PrimitiveTopology::TriangleList,
                    RenderAssetUsages::default(),
                ))
            },
            |m| m.0.clone(),
        );
        commands
            .entity(entity)
            .remove::<SegmentSurfaceTask>()
            .insert((
                Surface(Arc::new(surface)),
                Mesh3d(mesh),
                MeshMaterial3d(material),
            ));
    }
}
