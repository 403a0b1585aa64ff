//! The scene every mode shares: the volume entity and a camera framing it.

pub mod camera;
pub mod handles;
pub mod headset_lesson;
pub mod lesson;
pub mod plugins;
pub mod rehearsal;
pub mod tools;

use crate::scene::camera::{HomeFocus, OrbitCamera, ProjectionKind, StandardView, apply_orbit};
use bevy::camera::RenderTarget;
use bevy::core_pipeline::tonemapping::{DebandDither, Tonemapping};
use bevy::prelude::*;
use glam::DVec3;
use medxr_mesh::clip::HalfSpace;
use medxr_mesh::plugin::SurfaceClip;
use medxr_rendering::{
    ClipPlane, GradientOperator, Mode, Preset, TransferFunction, VolumeRendering,
};
use medxr_slicing::plugin::{SliceView, SliceWindow};
use medxr_slicing::{WindowLevel, default_window};
use medxr_volume::plugin::{PatientVolume, VolumeAsset};
use medxr_volume::{Geometry, Loaded, SeriesSummary, ValueStats, Volume, lps_to_bevy};
use std::sync::Arc;

/// Background of every view: a dark slate, distinct from the black of air in a CT window.
pub const BACKGROUND: Color = Color::srgb_u8(18, 20, 26);

/// How the scene's camera starts.
#[derive(Resource, Clone)]
pub struct SceneSetup {
    pub view: StandardView,
    pub projection: ProjectionKind,
    /// Render into this image instead of the primary window (headless).
    pub target: Option<Handle<Image>>,
}

/// The volume on show and what came with it; replacing it replaces the volume in the scene.
#[derive(Resource, Default)]
pub struct ShownVolume(pub Option<Shown>);

pub struct Shown {
    pub volume: Arc<Volume>,
    /// The volume's value statistics, computed once (presets and panels read them every frame).
    pub stats: ValueStats,
    pub series: Vec<SeriesSummary>,
    pub chosen_series: Option<String>,
    pub warnings: Vec<String>,
    /// Who the scan is of (DICOM only); shown only when the user asks.
    pub patient: Option<medxr_volume::dicom::PatientIdentity>,
}

impl Shown {
    pub fn from_loaded(loaded: Loaded) -> Self {
        Self {
            stats: loaded.volume.stats(),
            volume: Arc::new(loaded.volume),
            series: loaded.series,
            chosen_series: loaded.chosen_series,
            warnings: loaded.warnings,
            patient: loaded.patient,
        }
    }
}

/// How the shown volume is drawn in 3D: ray-marched in a mode, and/or as its slice planes.
#[derive(Resource, Clone, Debug, PartialEq)]
pub struct VolumeStyle {
    /// `None` shows the slice planes alone.
    pub mode: Option<Mode>,
    /// The transfer function preset; `None` picks the modality's default.
    pub preset: Option<Preset>,
    /// A transfer function edited by hand; it replaces the preset while set.
    pub transfer: Option<TransferFunction>,
    pub iso_hu: f64,
    pub gradient: GradientOperator,
    pub precomputed_gradients: bool,
    pub shading: bool,
    /// Show the slice planes in the 3D scene (the 2D views show them regardless).
    pub slices_in_3d: bool,
    /// Crop box, fractions of the volume's extent along i, j, k.
    pub crop: [DVec3; 2],
    pub clip_planes: Vec<ClipPlane>,
}

impl VolumeStyle {
    pub fn slices() -> Self {
        Self {
            mode: None,
            slices_in_3d: true,
            ..Self::rendered(Mode::Dvr)
        }
    }

    /// Ray-marched in `mode`, without slice planes in the scene.
    pub fn rendered(mode: Mode) -> Self {
        Self {
            mode: Some(mode),
            preset: None,
            transfer: None,
            iso_hu: 300.0,
            gradient: GradientOperator::Central,
            precomputed_gradients: false,
            shading: true,
            slices_in_3d: false,
            crop: [DVec3::ZERO, DVec3::ONE],
            clip_planes: Vec::new(),
        }
    }

    /// The preset used for a volume: the chosen one, or bone for CT (including NRRD and NIfTI
    /// files, which name no modality, whose values span air to bone in HU) and the MR ramp
    /// otherwise.
    pub fn preset_for(&self, volume: &Volume, stats: &ValueStats) -> Preset {
        self.preset.unwrap_or(if is_ct(volume, stats) {
            Preset::CtBone
        } else {
            Preset::MrDefault
        })
    }

    /// The rendering component for `volume` (whose value statistics are `stats`) under the
    /// display window `window`.
    pub fn rendering(
        &self,
        volume: &Volume,
        stats: &ValueStats,
        window: WindowLevel,
    ) -> Option<VolumeRendering> {
        let mode = self.mode?;
        let window_hu = (
            window.level - window.width * 0.5,
            window.level + window.width * 0.5,
        );
        let mut rendering = VolumeRendering::new(mode, self.preset_for(volume, stats), window_hu);
        if let Some(tf) = &self.transfer {
            rendering.transfer = tf.clone();
        }
        rendering.iso_hu = self.iso_hu;
        rendering.gradient = self.gradient;
        rendering.precomputed_gradients = self.precomputed_gradients;
        rendering.shading = self.shading;
        rendering.crop = self.crop;
        rendering.clip_planes = self.clip_planes.clone();
        Some(rendering)
    }
}

/// Whether a volume holds CT values: a CT, or a file that names no modality (NRRD, NIfTI) whose
/// values span air to bone in HU.
pub fn is_ct(volume: &Volume, stats: &ValueStats) -> bool {
    match volume.modality {
        medxr_volume::Modality::Ct => true,
        medxr_volume::Modality::Other => stats.min <= -900.0 && stats.max >= 300.0,
        medxr_volume::Modality::Mr | medxr_volume::Modality::Dose => false,
    }
}

pub struct ScenePlugin;

impl Plugin for ScenePlugin {
    fn build(&self, app: &mut App) {
        if !app.world().contains_resource::<VolumeStyle>() {
            app.insert_resource(VolumeStyle::rendered(Mode::Dvr));
        }
        app.insert_resource(ClearColor(BACKGROUND))
            .init_resource::<ShownVolume>()
            .insert_resource(HomeFocus(Vec3::ZERO))
            .add_systems(Startup, setup_camera)
            .add_systems(Update, (show_volume, apply_style).chain())
            .add_systems(PostUpdate, apply_orbit.before(TransformSystems::Propagate));
    }
}

/// A crop-box corner given as fractions of the volume's extent along i, j, k, in LPS mm.
pub fn crop_corner_lps(geometry: &Geometry, fraction: DVec3) -> DVec3 {
    geometry.index_to_lps(fraction * geometry.max_index())
}

/// The crop-box fractions of an LPS point, clamped to the volume.
pub fn crop_fraction(geometry: &Geometry, lps: DVec3) -> DVec3 {
    (geometry.lps_to_index(lps) / geometry.max_index().max(DVec3::ONE))
        .clamp(DVec3::ZERO, DVec3::ONE)
}

/// Radius (m) of the sphere around the volume's voxel box.
pub fn scene_radius(volume: &Volume) -> f32 {
    let (min, max) = volume.geometry.bounds_lps();
    ((max - min).length() * 0.5 / 1000.0) as f32
}

/// Radius the camera frames before any volume is shown: a torso.
const DEFAULT_SCENE_RADIUS: f32 = 0.3;

fn setup_camera(mut commands: Commands, setup: Res<SceneSetup>) {
    let orbit = OrbitCamera::new(
        Vec3::ZERO,
        DEFAULT_SCENE_RADIUS,
        setup.view,
        setup.projection,
    );
    let mut camera = commands.spawn((
        Camera3d::default(),
        orbit.projection_component(),
        orbit.transform(1.0),
        orbit,
        // Medical greys are shown as windowed, not tone-mapped or dithered.
        Tonemapping::None,
        DebandDither::Disabled,
    ));
    if let Some(target) = &setup.target {
        camera.insert((RenderTarget::Image(target.clone().into()), Msaa::Off));
    }
    // A headlight for the surfaces (the volume shades itself, the slices are unlit).
    camera.with_child(DirectionalLight {
        illuminance: 2_500.0,
        ..default()
    });
}

/// Put the shown volume in the scene (replacing the previous one) and frame it.
fn show_volume(
    mut commands: Commands,
    shown: Res<ShownVolume>,
    existing: Query<Entity, With<PatientVolume>>,
    mut cameras: Query<&mut OrbitCamera>,
    mut volumes: ResMut<Assets<VolumeAsset>>,
    mut home: ResMut<HomeFocus>,
) {
    if !shown.is_changed() {
        return;
    }
    for entity in &existing {
        commands.entity(entity).despawn();
    }
    let Some(shown) = &shown.0 else { return };
    let volume = &shown.volume;
    let focus = lps_to_bevy(volume.geometry.center_lps());
    let handle = volumes.add(VolumeAsset(volume.clone()));
    commands.spawn((PatientVolume(handle), Name::new("volume")));
    home.0 = focus;
    commands.insert_resource(SliceWindow(default_window(volume)));
    for mut orbit in &mut cameras {
        orbit.focus = focus;
        orbit.scene_radius = scene_radius(volume);
        orbit.zoom = 1.0;
    }
}

/// Keep the volume's rendering component and its slice planes' visibility in step with the style,
/// the display window (the projection modes use the slices' window) and the slices that cut the
/// rendering.
#[allow(clippy::too_many_arguments)]
fn apply_style(
    mut commands: Commands,
    style: Res<VolumeStyle>,
    window: Res<SliceWindow>,
    shown: Res<ShownVolume>,
    volumes: Query<(Entity, Option<&VolumeRendering>), With<PatientVolume>>,
    mut slices: Query<(&SliceView, &mut Visibility)>,
    new_slices: Query<(), Added<SliceView>>,
    moved_slices: Query<(), Changed<SliceView>>,
    mut surface_clip: ResMut<SurfaceClip>,
) {
    let Some(shown) = &shown.0 else { return };
    let restyled = style.is_changed() || window.is_changed() || !moved_slices.is_empty();
    // The style's clip planes and the slices that cut: the volume and the surfaces share them
    // (the crop box is the volume's own).
    let cuts: Vec<ClipPlane> = style
        .clip_planes
        .iter()
        .copied()
        .chain(
            slices
                .iter()
                .filter_map(|(s, _)| s.clip_half_space())
                .map(|(normal, offset_mm)| ClipPlane { normal, offset_mm }),
        )
        .collect();
    if restyled {
        let halves = cuts
            .iter()
            .map(|p| HalfSpace {
                normal: p.normal.as_vec3(),
                offset: p.offset_mm as f32,
            })
            .collect();
        surface_clip.set_if_neq(SurfaceClip(halves));
    }
    for (entity, current) in &volumes {
        if !restyled && current.is_some() {
            continue;
        }
        let mut wanted = style.rendering(&shown.volume, &shown.stats, window.0);
        if let Some(rendering) = &mut wanted {
            rendering.clip_planes = cuts.clone();
        }
        if current != wanted.as_ref() {
            match wanted {
                Some(rendering) => commands.entity(entity).insert(rendering),
                None => commands.entity(entity).remove::<VolumeRendering>(),
            };
        }
    }
    if style.is_changed() || !new_slices.is_empty() {
        let visibility = if style.slices_in_3d {
            Visibility::Inherited
        } else {
            Visibility::Hidden
        };
        for (_, mut v) in &mut slices {
            v.set_if_neq(visibility);
        }
    }
}
