//! The Bevy adapter: a [`SurfaceRequest`] on a child of a volume entity is extracted on a
//! background task and becomes a lit mesh in the volume's frame, which the ray-marched volume
//! composites with by depth.

use crate::Mesh as SurfaceMesh;
use crate::clip::HalfSpace;
use bevy::asset::RenderAssetUsages;
use bevy::mesh::{Indices, PrimitiveTopology};
use bevy::prelude::*;
use bevy::tasks::{AsyncComputeTaskPool, Task, block_on, poll_once};
use medxr_volume::load::Progress;
use medxr_volume::lps_to_bevy;
use medxr_volume::plugin::{CutAway, PatientVolume, VolumeAsset};
use std::sync::Arc;
use std::sync::atomic::Ordering;

/// Ask for the isosurface of the parent volume at `iso` (physical units), smoothed by `taubin`
/// non-shrinking iterations, shown in `color`.
#[derive(Component, Clone, Debug, PartialEq)]
#[require(Transform, Visibility)]
pub struct SurfaceRequest {
    pub iso: f64,
    pub taubin: usize,
    pub color: Color,
}

/// The extracted surface (LPS mm), kept for export and measures.
#[derive(Component, Clone)]
pub struct Surface(pub Arc<SurfaceMesh>);

/// Half-spaces (LPS) every surface is cut to, as the slice planes and clip planes cut the volume.
#[derive(Resource, Clone, Debug, Default, PartialEq)]
pub struct SurfaceClip(pub Vec<HalfSpace>);

/// A surface still being extracted, and how far it has got: steps done of 1 (marching cubes)
/// plus one per smoothing iteration.
#[derive(Component)]
pub struct SurfaceTask {
    task: Task<SurfaceMesh>,
    pub progress: Arc<Progress>,
}

pub struct SurfacePlugin;

impl Plugin for SurfacePlugin {
    fn build(&self, app: &mut App) {
        app.init_resource::<SurfaceClip>()
            .init_resource::<CutAway>()
            .add_systems(
                Update,
                (start_surfaces, finish_surfaces, apply_clip).chain(),
            );
    }
}

fn start_surfaces(
    mut commands: Commands,
    requests: Query<(Entity, Ref<SurfaceRequest>, &ChildOf)>,
    volumes: Query<&PatientVolume>,
    assets: Res<Assets<VolumeAsset>>,
    cut: Res<CutAway>,
) {
    let recut = cut.is_changed() && !cut.is_added();
    for (entity, request, parent) in &requests {
        if !(request.is_changed() || recut) {
            continue;
        }
        let Ok(handle) = volumes.get(parent.parent()) else {
            continue;
        };
        let Some(VolumeAsset(volume)) = assets.get(&handle.0) else {
            continue;
        };
        let (volume, iso, taubin) = (volume.clone(), request.iso, request.taubin);
        let removed = cut.0.clone();
        let progress = Arc::new(Progress::default());
        progress.total.store(1 + taubin, Ordering::Relaxed);
        let report = progress.clone();
        let task = AsyncComputeTaskPool::get().spawn(async move {
            let mut mesh = match &removed {
                Some(removed) => crate::marching_cubes::isosurface_without(&volume, iso, removed),
                None => crate::isosurface(&volume, iso),
            };
            report.done.store(1, Ordering::Relaxed);
            if taubin > 0 {
                crate::smooth::taubin_reporting(&mut mesh, taubin, |k| {
                    report.done.store(1 + k, Ordering::Relaxed)
                });
            }
            mesh
        });
        commands
            .entity(entity)
            .insert(SurfaceTask { task, progress });
    }
}

fn finish_surfaces(
    mut commands: Commands,
    mut tasks: Query<(Entity, &mut SurfaceTask, &SurfaceRequest)>,
    mut meshes: ResMut<Assets<Mesh>>,
    mut materials: ResMut<Assets<StandardMaterial>>,
) {
    for (entity, mut task, request) in &mut tasks {
        let Some(surface) = block_on(poll_once(&mut task.task)) else {
            continue;
        };
        let mesh = meshes.add(Mesh::new(
            PrimitiveTopology::TriangleList,
            RenderAssetUsages::default(),
        ));
        let material = materials.add(StandardMaterial {
            base_color: request.color,
            perceptual_roughness: 0.6,
            ..default()
        });
        commands.entity(entity).remove::<SurfaceTask>().insert((
            Surface(Arc::new(surface)),
            Mesh3d(mesh),
            MeshMaterial3d(material),
        ));
    }
}

/// The surface in the volume's Bevy frame (metres, through `lps_to_bevy`).
pub fn bevy_mesh(surface: &SurfaceMesh) -> Mesh {
    let positions: Vec<[f32; 3]> = surface
        .positions
        .iter()
        .map(|p| lps_to_bevy(glam::DVec3::from_array(p.map(f64::from))).to_array())
        .collect();
    let normals: Vec<[f32; 3]> = surface
        .normals
        .iter()
        .map(|n| {
            lps_to_bevy(glam::DVec3::from_array(n.map(f64::from)))
                .normalize_or_zero()
                .to_array()
        })
        .collect();
    Mesh::new(
        PrimitiveTopology::TriangleList,
        RenderAssetUsages::default(),
    )
    .with_inserted_attribute(Mesh::ATTRIBUTE_POSITION, positions)
    .with_inserted_attribute(Mesh::ATTRIBUTE_NORMAL, normals)
    .with_inserted_indices(Indices::U32(
        surface.triangles.iter().flatten().copied().collect(),
    ))
}

/// Show each surface cut to the clip half-spaces, when they or the surface change.
fn apply_clip(
    clip: Res<SurfaceClip>,
    surfaces: Query<(Ref<Surface>, &Mesh3d)>,
    mut meshes: ResMut<Assets<Mesh>>,
) {
    for (surface, shown) in &surfaces {
        if !clip.is_changed() && !surface.is_changed() {
            continue;
        }
        let cut = if clip.0.is_empty() {
            (*surface.0).clone()
        } else {
            crate::clip::clip(&surface.0, &clip.0)
        };
        if let Some(mut mesh) = meshes.get_mut(&shown.0) {
            *mesh = bevy_mesh(&cut);
        }
    }
}
