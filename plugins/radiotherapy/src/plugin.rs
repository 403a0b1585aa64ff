//! The Bevy adapter: a plan's beams drawn with the volume (divergent field, central axis,
//! isocentre, the light field on the skin), the source-to-skin distance and the beam's-eye DRR,
//! all following the active beam's pose as the user turns the gantry, collimator or couch.

use crate::beam::BeamPose;
use crate::body::{self, BodyOptions, SKIN_HU};
use crate::drr::{Attenuation, Detector, Integrator, MuVolume, grey_rgba, optical_length};
use crate::plan::PlannedBeam;
use crate::skin::{RayMesh, light_field, ssd};
use crate::structures::SharedStructures;
use bevy::prelude::*;
use bevy::tasks::{AsyncComputeTaskPool, Task, block_on, poll_once};
use glam::{DVec2, DVec3};
use medxr_volume::plugin::{PatientVolume, VolumeAsset};
use medxr_volume::{Volume, lps_to_bevy};
use std::sync::Arc;

/// Pixels a side of the beam's-eye DRR shown in the app (the CPU twin renders it in a fraction
/// of a second, so it can follow the gantry).
pub const BEV_PIXELS: usize = 256;
/// Spacing (mm at the isocentre plane) of the rays tracing the light field's outline.
const LIGHT_FIELD_STEP_MM: f64 = 2.0;

/// The plan shown with the volume and the state derived from its active beam.
#[derive(Resource, Default)]
pub struct RtScene {
    /// The beams as planned.
    pub beams: Vec<PlannedBeam>,
    pub active: usize,
    /// The active beam's pose as the user has turned it (starts as planned).
    pub pose: Option<BeamPose>,
    /// A structure set: its body outline is the skin (as planning systems use) and its contours
    /// are projected in the beam's-eye view.
    pub structures: Option<SharedStructures>,
    /// Where the skin comes from, once known.
    pub skin_source: Option<String>,
    pub ssd: Option<f64>,
    /// The light field on the skin, LPS polylines.
    pub light_field: Vec<Vec<DVec3>>,
    pub drr: Option<BevImage>,
    pub status: String,
    /// Bumped whenever the pose changes, so derived state refreshes once.
    revision: u64,
    derived_for: Option<u64>,
    drr_for: Option<u64>,
}

/// The beam's-eye DRR: sRGB grey RGBA8, top row first, on `detector`, for `pose`.
#[derive(Clone)]
pub struct BevImage {
    pub rgba: Vec<u8>,
    pub detector: Detector,
    pub pose: BeamPose,
    /// The scene revision it was rendered for (tells one image from the next).
    pub revision: u64,
}

impl RtScene {
    pub fn new(beams: Vec<PlannedBeam>, structures: Option<SharedStructures>) -> Self {
        let pose = beams.first().map(|b| b.pose);
        Self {
            beams,
            pose,
            structures,
            status: "finding the skin".into(),
            ..default()
        }
    }

    pub fn active_beam(&self) -> Option<&PlannedBeam> {
        self.beams.get(self.active)
    }

    /// Turn or move the active beam; the light field, SSD and DRR follow.
    pub fn set_pose(&mut self, pose: BeamPose) {
        if self.pose != Some(pose) {
            self.pose = Some(pose);
            self.revision += 1;
        }
    }

    /// A beam made in the app: 10x10 cm jaws, gantry 0, isocentre at `isocenter`, head first supine.
    pub fn add_beam(&mut self, isocenter: DVec3) {
        let number = self.beams.iter().map(|b| b.number).max().unwrap_or(0) + 1;
        self.beams.push(PlannedBeam {
            number,
            name: format!("new {number}"),
            pose: BeamPose::head_first_supine(0.0, 0.0, 0.0, isocenter),
            aperture: crate::beam::Aperture {
                rects: vec![[DVec2::splat(-50.0), DVec2::splat(50.0)]],
            },
            plan_ssd: None,
        });
        self.select(self.beams.len() - 1);
    }

    pub fn select(&mut self, index: usize) {
        if let Some(beam) = self.beams.get(index) {
            self.active = index;
            let pose = beam.pose;
            self.set_pose(pose);
            self.revision += 1;
        }
    }

    /// Whether the light field, SSD and DRR describe the current pose.
    pub fn settled(&self) -> bool {
        self.derived_for == Some(self.revision) && self.drr_for == Some(self.revision)
    }
}

/// The skin as a ray-cast surface, and the attenuation volume of the DRR.
#[derive(Resource)]
pub struct RtVolume {
    pub skin: Option<Arc<RayMesh>>,
    pub mu: Arc<MuVolume>,
}

#[derive(Resource)]
struct RtVolumeTask(Task<Result<(String, Option<RayMesh>, MuVolume), String>>);

#[derive(Resource)]
struct DrrTask(Task<Result<BevImage, String>>, u64);

pub struct RadiotherapyPlugin;

impl Plugin for RadiotherapyPlugin {
    fn build(&self, app: &mut App) {
        app.init_resource::<RtScene>()
            .add_systems(
                Update,
                (
                    start_volume_task,
                    finish_volume_task,
                    derive_beam_state,
                    start_drr,
                    finish_drr,
                )
                    .chain(),
            )
            .add_systems(Update, draw_beams);
    }
}

fn start_volume_task(
    mut commands: Commands,
    scene: Res<RtScene>,
    volumes: Query<&PatientVolume>,
    assets: Res<Assets<VolumeAsset>>,
    existing: (Option<Res<RtVolume>>, Option<Res<RtVolumeTask>>),
) {
    if scene.beams.is_empty() || existing.0.is_some() || existing.1.is_some() {
        return;
    }
    let Some(asset) = volumes.iter().next().and_then(|v| assets.get(&v.0)) else {
        return;
    };
    let ct: Arc<Volume> = asset.0.clone();
    let structures = scene.structures.clone();
    let task = AsyncComputeTaskPool::get().spawn(async move {
        let mu = MuVolume::new(&ct, &Attenuation::default(), None)?;
        // The outline's surface is the one the structure display shows (built once for both).
        let from_roi = structures.as_ref().and_then(|shared| {
            let index = body::body_roi(&shared.set).ok()?;
            shared.roi(index).ok()
        });
        let (source, mesh) = match from_roi {
            Some((body, mesh)) => (format!("ROI {}", body.name), mesh),
            None => {
                let mask = body::body_mask(&ct, &BodyOptions::default())?;
                (
                    format!("CT body at {SKIN_HU} HU"),
                    Arc::new(body::body_surface(&ct, &mask, SKIN_HU)),
                )
            }
        };
        let skin = (!mesh.triangles.is_empty()).then(|| RayMesh::new(&mesh));
        Ok((source, skin, mu))
    });
    commands.insert_resource(RtVolumeTask(task));
}

fn finish_volume_task(
    mut commands: Commands,
    task: Option<ResMut<RtVolumeTask>>,
    mut scene: ResMut<RtScene>,
) {
    let Some(mut task) = task else { return };
    let Some(result) = block_on(poll_once(&mut task.0)) else {
        return;
    };
    commands.remove_resource::<RtVolumeTask>();
    match result {
        Ok((source, skin, mu)) => {
            scene.status = match &skin {
                Some(_) => format!("skin: {source}"),
                None => format!("no skin found ({source})"),
            };
            scene.skin_source = Some(source);
            scene.derived_for = None;
            scene.drr_for = None;
            commands.insert_resource(RtVolume {
                skin: skin.map(Arc::new),
                mu: Arc::new(mu),
            });
        }
        Err(message) => {
            error!("radiotherapy: {message}");
            scene.status = message;
        }
    }
}

fn derive_beam_state(mut scene: ResMut<RtScene>, volume: Option<Res<RtVolume>>) {
    let (Some(volume), Some(pose)) = (volume, scene.pose) else {
        return;
    };
    if scene.derived_for == Some(scene.revision) {
        return;
    }
    let frame = pose.frame();
    let aperture = scene.active_beam().map(|b| b.aperture.clone());
    let (ssd_mm, field) = match (&volume.skin, aperture) {
        (Some(skin), Some(aperture)) => (
            ssd(&frame, skin),
            light_field(&frame, &aperture, skin, LIGHT_FIELD_STEP_MM),
        ),
        _ => (None, Vec::new()),
    };
    scene.ssd = ssd_mm;
    scene.light_field = field;
    scene.derived_for = Some(scene.revision);
}

fn start_drr(
    mut commands: Commands,
    scene: Res<RtScene>,
    volume: Option<Res<RtVolume>>,
    running: Option<Res<DrrTask>>,
) {
    let (Some(volume), Some(pose)) = (volume, scene.pose) else {
        return;
    };
    if running.is_some() || scene.drr_for == Some(scene.revision) {
        return;
    }
    let mu = volume.mu.clone();
    let detector = Detector {
        sid: 1500.0,
        size_mm: [400.0, 400.0],
        pixels: [BEV_PIXELS, BEV_PIXELS],
    };
    let revision = scene.revision;
    let task = AsyncComputeTaskPool::get().spawn(async move {
        let lengths = optical_length(&mu, &pose.frame(), &detector, Integrator::Sampled)?;
        let rgba = grey_rgba(&lengths, 1.0);
        Ok(BevImage {
            rgba,
            detector,
            pose,
            revision,
        })
    });
    commands.insert_resource(DrrTask(task, revision));
}

fn finish_drr(mut commands: Commands, task: Option<ResMut<DrrTask>>, mut scene: ResMut<RtScene>) {
    let Some(mut task) = task else { return };
    let Some(result) = block_on(poll_once(&mut task.0)) else {
        return;
    };
    let revision = task.1;
    commands.remove_resource::<DrrTask>();
    match result {
        Ok(image) => {
            scene.drr = Some(image);
            scene.drr_for = Some(revision);
        }
        Err(message) => scene.status = format!("DRR: {message}"),
    }
}

const FIELD_COLOR: Color = Color::srgb(1.0, 0.85, 0.1);
const AXIS_COLOR: Color = Color::srgb(0.2, 0.9, 1.0);

/// The beam in 3D: the field's divergent edges from the source to 20 % past the isocentre plane,
/// its outline there, the central axis, the isocentre and the light field on the skin.
fn draw_beams(mut gizmos: Gizmos, scene: Res<RtScene>) {
    let (Some(pose), Some(beam)) = (scene.pose, scene.active_beam()) else {
        return;
    };
    let frame = pose.frame();
    let source = lps_to_bevy(frame.source);
    let beyond =
        |p: DVec2| lps_to_bevy(frame.source + (frame.at_isocenter_plane(p) - frame.source) * 1.2);
    for outline in beam.aperture.outline(f64::INFINITY) {
        for n in 0..outline.len() {
            let (a, b) = (outline[n], outline[(n + 1) % outline.len()]);
            gizmos.line(source, beyond(a), FIELD_COLOR.with_alpha(0.5));
            gizmos.line(
                lps_to_bevy(frame.at_isocenter_plane(a)),
                lps_to_bevy(frame.at_isocenter_plane(b)),
                FIELD_COLOR.with_alpha(0.6),
            );
        }
    }
    gizmos.line(source, beyond(DVec2::ZERO), AXIS_COLOR);
    gizmos.sphere(
        Isometry3d::from_translation(lps_to_bevy(frame.isocenter)),
        0.004,
        AXIS_COLOR,
    );
    for line in &scene.light_field {
        // Lifted 1 mm off the skin towards the source, so the surface does not hide it.
        let lifted: Vec<Vec3> = line
            .iter()
            .map(|p| lps_to_bevy(*p + (frame.source - *p).normalize() * 1.0))
            .collect();
        gizmos.linestrip(lifted, FIELD_COLOR);
    }
}
