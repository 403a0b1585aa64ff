//! The Bevy adapter: a plan's beams drawn with the volume (divergent field, central axis,
//! isocentre, the light field on the skin), the source-to-skin distance and the beam's-eye DRR,
//! all following the active beam's pose as the user turns the gantry, collimator or couch.

use crate::beam::{BeamFrame, BeamPose};
use crate::body::{self, BodyOptions, SKIN_HU};
use crate::drr::{Attenuation, Detector, MuVolume};
use crate::plan::PlannedBeam;
use crate::skin::{RayMesh, light_field, ssd};
use crate::structures::SharedStructures;
use bevy::camera::visibility::RenderLayers;
use bevy::camera::{CameraProjection, RenderTarget};
use bevy::core_pipeline::tonemapping::{DebandDither, Tonemapping};
use bevy::prelude::*;
use bevy::render::render_resource::{TextureFormat, TextureUsages};
use bevy::tasks::{AsyncComputeTaskPool, Task, block_on, poll_once};
use glam::{DVec2, DVec3};
use medxr_rendering::plugin::{OffscreenVolume, VolumeTextures};
use medxr_rendering::{DrrShading, Mode as RayMode, Preset, VolumeRendering};
use medxr_volume::plugin::{PatientVolume, VolumeAsset};
use medxr_volume::{
    Geometry, Modality, Rescale, Volume, Voxels, lps_direction_to_bevy, lps_to_bevy,
};
use std::sync::Arc;

/// Pixels a side of the beam's-eye DRR shown in the app.
pub const BEV_PIXELS: usize = 256;
/// The status until the skin of the volume on show is found.
const FINDING_SKIN: &str = "finding the skin";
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
    pub status: String,
    /// Bumped whenever the pose changes, so derived state refreshes once.
    revision: u64,
    derived_for: Option<u64>,
    /// The revision the beam's-eye camera stands at, its volume ready to draw.
    drr_for: Option<u64>,
}

impl RtScene {
    pub fn new(beams: Vec<PlannedBeam>, structures: Option<SharedStructures>) -> Self {
        let pose = beams.first().map(|b| b.pose);
        Self {
            beams,
            pose,
            structures,
            status: FINDING_SKIN.into(),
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

/// The skin as a ray-cast surface, and the patient volume it was made from (another one shown
/// makes it again).
#[derive(Resource)]
pub struct RtVolume {
    pub skin: Option<Arc<RayMesh>>,
    of: AssetId<VolumeAsset>,
}

/// The skin's source and surface, and the DRR's attenuation volume, for a patient volume.
#[derive(Resource)]
struct RtVolumeTask(
    Task<Result<(String, Option<RayMesh>, Volume), String>>,
    AssetId<VolumeAsset>,
);

/// The beam's-eye view, drawn on the GPU by the ray-march node's DRR mode: a camera at the active
/// beam's source sees the attenuation volume, and only it, on [`BEV_LAYER`].
#[derive(Resource, Clone)]
pub struct BevView {
    /// sRGB grey, [`BEV_PIXELS`] a side, drawn every frame the camera is active.
    pub image: Handle<Image>,
    pub detector: Detector,
    /// The camera: a window that hides the view turns it off, so it costs nothing unseen.
    pub camera: Entity,
    /// The attenuation volume it sees.
    volume: Entity,
}

/// The render layer the beam's-eye camera and its attenuation volume share, apart from the scene.
pub const BEV_LAYER: usize = 7;

/// Marks the beam's-eye camera.
#[derive(Component)]
struct BevCamera;

/// The detector of the beam's-eye view: 400 mm square at 1500 mm from the source.
pub fn bev_detector() -> Detector {
    Detector {
        sid: 1500.0,
        size_mm: [400.0, 400.0],
        pixels: [BEV_PIXELS, BEV_PIXELS],
    }
}

/// Attenuation (1/mm) on `geometry` as a volume the ray marcher draws.
pub fn attenuation_volume(geometry: Geometry, mu: Vec<f32>) -> Result<Volume, String> {
    Volume::new(
        geometry,
        Voxels::F32(mu),
        Rescale::IDENTITY,
        Modality::Other,
        "attenuation (1/mm)",
    )
    .map_err(|e| e.to_string())
}

/// The ray marcher's DRR mode for an attenuation volume, with `shading`.
pub fn drr_rendering(shading: DrrShading) -> VolumeRendering {
    let mut rendering = VolumeRendering::new(RayMode::Drr, Preset::CtBone, (-1000.0, 1000.0));
    rendering.drr = shading;
    rendering
}

/// A camera's perspective through a detector's edges. Bevy gives a perspective projection its
/// target's aspect (pixels); a detector's pixels need not be square, so this frustum keeps the
/// detector's own aspect (millimetres) whatever the target's size.
#[derive(Clone, Debug)]
pub struct DetectorProjection(PerspectiveProjection);

impl CameraProjection for DetectorProjection {
    fn get_clip_from_view(&self) -> Mat4 {
        self.0.get_clip_from_view()
    }

    fn get_clip_from_view_for_sub(&self, sub_view: &bevy::camera::SubCameraView) -> Mat4 {
        self.0.get_clip_from_view_for_sub(sub_view)
    }

    fn update(&mut self, _width: f32, _height: f32) {}

    fn far(&self) -> f32 {
        self.0.far
    }

    fn get_frustum_corners(&self, z_near: f32, z_far: f32) -> [bevy::math::Vec3A; 8] {
        self.0.get_frustum_corners(z_near, z_far)
    }
}

/// Where a camera stands to see what `detector` sees from the beam's source: looking along the
/// central axis, image right = the beam's X, up = its Y, its frustum through the detector's edges.
pub fn source_camera(frame: &BeamFrame, detector: &Detector) -> (Transform, Projection) {
    let transform = Transform::from_translation(lps_to_bevy(frame.source)).looking_to(
        lps_direction_to_bevy(-frame.towards_source),
        lps_direction_to_bevy(frame.y),
    );
    let projection = Projection::custom(DetectorProjection(PerspectiveProjection {
        fov: 2.0 * ((0.5 * detector.size_mm[1]) / detector.sid).atan() as f32,
        aspect_ratio: (detector.size_mm[0] / detector.size_mm[1]) as f32,
        near: 0.01,
        far: 10.0,
        ..default()
    }));
    (transform, projection)
}

pub struct RadiotherapyPlugin;

impl Plugin for RadiotherapyPlugin {
    fn build(&self, app: &mut App) {
        app.init_resource::<RtScene>()
            .add_systems(
                Update,
                (
                    forget_replaced_volume,
                    start_volume_task,
                    finish_volume_task,
                    derive_beam_state,
                    aim_bev,
                )
                    .chain(),
            )
            .add_systems(Update, draw_beams);
    }
}

/// Another volume on show (a scan opened from the File menu) or none: the skin, SSD, light field
/// and beam's-eye view made for the last one go, to be made again for this one.
fn forget_replaced_volume(
    mut commands: Commands,
    mut scene: ResMut<RtScene>,
    volumes: Query<&PatientVolume>,
    made: (Option<Res<RtVolume>>, Option<Res<RtVolumeTask>>),
    bev: Option<Res<BevView>>,
) {
    let Some(made_for) = made.0.map(|v| v.of).or(made.1.map(|t| t.1)) else {
        return;
    };
    if volumes.iter().next().map(|v| v.0.id()) == Some(made_for) {
        return;
    }
    commands.remove_resource::<RtVolume>();
    commands.remove_resource::<RtVolumeTask>();
    if let Some(bev) = bev {
        commands.entity(bev.camera).despawn();
        commands.entity(bev.volume).despawn();
        commands.remove_resource::<BevView>();
    }
    scene.ssd = None;
    scene.light_field.clear();
    scene.skin_source = None;
    scene.status = FINDING_SKIN.into();
    scene.derived_for = None;
    scene.drr_for = None;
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
    let Some((of, asset)) = volumes
        .iter()
        .next()
        .and_then(|v| Some((v.0.id(), assets.get(&v.0)?)))
    else {
        return;
    };
    let ct: Arc<Volume> = asset.0.clone();
    let structures = scene.structures.clone();
    let task = AsyncComputeTaskPool::get().spawn(async move {
        let mu = MuVolume::new(&ct, &Attenuation::default(), None)?;
        let mu = attenuation_volume(mu.geometry, mu.mu)?;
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
    commands.insert_resource(RtVolumeTask(task, of));
}

fn finish_volume_task(
    mut commands: Commands,
    task: Option<ResMut<RtVolumeTask>>,
    mut scene: ResMut<RtScene>,
    mut volumes: ResMut<Assets<VolumeAsset>>,
    mut images: ResMut<Assets<Image>>,
) {
    let Some(mut task) = task else { return };
    let Some(result) = block_on(poll_once(&mut task.0)) else {
        return;
    };
    let of = task.1;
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
                of,
            });
            let bev = spawn_bev(
                &mut commands,
                &mut images,
                volumes.add(VolumeAsset(Arc::new(mu))),
            );
            commands.insert_resource(bev);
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

/// The attenuation volume on the beam's-eye layer and the camera that sees it, drawing into an
/// image egui shows (and a screenshot can read back). Misses stay black, as the CPU twin's.
fn spawn_bev(
    commands: &mut Commands,
    images: &mut Assets<Image>,
    attenuation: Handle<VolumeAsset>,
) -> BevView {
    let detector = bev_detector();
    let [w, h] = detector.pixels;
    let mut target =
        Image::new_target_texture(w as u32, h as u32, TextureFormat::Rgba8UnormSrgb, None);
    target.texture_descriptor.usage |= TextureUsages::COPY_SRC;
    let image = images.add(target);
    let layer = RenderLayers::layer(BEV_LAYER);
    let volume = commands
        .spawn((
            OffscreenVolume(attenuation),
            drr_rendering(DrrShading::default()),
            layer.clone(),
        ))
        .id();
    let camera = commands
        .spawn((
            Camera3d::default(),
            Camera {
                // Before the scene's cameras, which show the image.
                order: -1,
                clear_color: ClearColorConfig::Custom(Color::BLACK),
                ..default()
            },
            RenderTarget::Image(image.clone().into()),
            Msaa::Off,
            Tonemapping::None,
            DebandDither::Disabled,
            layer,
            BevCamera,
        ))
        .id();
    BevView {
        image,
        detector,
        camera,
        volume,
    }
}

/// Keep the beam's-eye camera at the active beam's source; the view is current once the camera
/// stands at this pose with its volume's textures built.
fn aim_bev(
    mut scene: ResMut<RtScene>,
    bev: Option<Res<BevView>>,
    mut cameras: Query<(&mut Transform, &mut Projection), With<BevCamera>>,
    volumes: Query<(&VolumeRendering, Option<&VolumeTextures>), With<OffscreenVolume>>,
) {
    let (Some(bev), Some(pose)) = (bev, scene.pose) else {
        return;
    };
    let Ok((mut transform, mut projection)) = cameras.single_mut() else {
        return;
    };
    let (aimed, frustum) = source_camera(&pose.frame(), &bev.detector);
    if *transform != aimed {
        *transform = aimed;
        *projection = frustum;
    }
    let ready = volumes
        .iter()
        .any(|(r, t)| t.is_some_and(|t| t.built_for() == r));
    let revision = scene.revision;
    if ready && scene.drr_for != Some(revision) {
        scene.drr_for = Some(revision);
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
