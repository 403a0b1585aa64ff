//! The scene every mode shares: the volume entity and a camera framing it.

use crate::camera::{HomeFocus, OrbitCamera, ProjectionKind, StandardView, apply_orbit};
use bevy::camera::RenderTarget;
use bevy::core_pipeline::tonemapping::{DebandDither, Tonemapping};
use bevy::prelude::*;
use medxr_slicing::default_window;
use medxr_slicing::plugin::SliceWindow;
use medxr_volume::plugin::{PatientVolume, VolumeAsset};
use medxr_volume::{Loaded, SeriesSummary, Volume, lps_to_bevy};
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
    pub series: Vec<SeriesSummary>,
    pub chosen_series: Option<String>,
    pub warnings: Vec<String>,
}

impl Shown {
    pub fn from_loaded(loaded: Loaded) -> Self {
        Self {
            volume: Arc::new(loaded.volume),
            series: loaded.series,
            chosen_series: loaded.chosen_series,
            warnings: loaded.warnings,
        }
    }
}

pub struct ScenePlugin;

impl Plugin for ScenePlugin {
    fn build(&self, app: &mut App) {
        app.insert_resource(ClearColor(BACKGROUND))
            .init_resource::<ShownVolume>()
            .insert_resource(HomeFocus(Vec3::ZERO))
            .add_systems(Startup, setup_camera)
            .add_systems(Update, show_volume)
            .add_systems(PostUpdate, apply_orbit.before(TransformSystems::Propagate));
    }
}

/// Radius (m) of the sphere around the volume's voxel box.
pub fn scene_radius(volume: &Volume) -> f32 {
    let (min, max) = volume.geometry.bounds_lps();
    ((max - min).length() * 0.5 / 1000.0) as f32
}

/// Radius the camera frames before any volume is shown: a torso.
const DEFAULT_SCENE_RADIUS: f32 = 0.3;

fn setup_camera(mut commands: Commands, setup: Res<SceneSetup>) {
    let orbit = OrbitCamera::new(Vec3::ZERO, DEFAULT_SCENE_RADIUS, setup.view, setup.projection);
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
