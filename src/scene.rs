//! The scene every mode shares: the volume entity and a camera framing it.

use crate::camera::{HomeFocus, OrbitCamera, ProjectionKind, StandardView, apply_orbit};
use bevy::camera::RenderTarget;
use bevy::core_pipeline::tonemapping::{DebandDither, Tonemapping};
use bevy::prelude::*;
use medxr_slicing::default_window;
use medxr_slicing::plugin::SliceWindow;
use medxr_volume::plugin::{PatientVolume, VolumeAsset};
use medxr_volume::{Volume, lps_to_bevy};
use std::sync::Arc;

/// Background of every view: a dark slate, distinct from the black of air in a CT window.
pub const BACKGROUND: Color = Color::srgb_u8(18, 20, 26);

/// What the scene starts with.
#[derive(Resource, Clone)]
pub struct SceneSetup {
    pub volume: Arc<Volume>,
    pub view: StandardView,
    pub projection: ProjectionKind,
    /// Render into this image instead of the primary window (headless).
    pub target: Option<Handle<Image>>,
}

pub struct ScenePlugin;

impl Plugin for ScenePlugin {
    fn build(&self, app: &mut App) {
        app.insert_resource(ClearColor(BACKGROUND))
            .add_systems(Startup, setup_scene)
            .add_systems(PostUpdate, apply_orbit.before(TransformSystems::Propagate));
    }
}

/// Radius (m) of the sphere around the volume's voxel box.
pub fn scene_radius(volume: &Volume) -> f32 {
    let (min, max) = volume.geometry.bounds_lps();
    ((max - min).length() * 0.5 / 1000.0) as f32
}

fn setup_scene(mut commands: Commands, setup: Res<SceneSetup>, mut volumes: ResMut<Assets<VolumeAsset>>) {
    let focus = lps_to_bevy(setup.volume.geometry.center_lps());
    let handle = volumes.add(VolumeAsset(setup.volume.clone()));
    commands.spawn((PatientVolume(handle), Name::new("volume")));
    commands.insert_resource(HomeFocus(focus));
    commands.insert_resource(SliceWindow(default_window(&setup.volume)));

    let orbit = OrbitCamera::new(focus, scene_radius(&setup.volume), setup.view, setup.projection);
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
