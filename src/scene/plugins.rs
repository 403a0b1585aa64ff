//! The plugin set every medxr app shows a volume with, in a window or headless: it sits above
//! the scene and the lesson annotations, which both build on the scene's types.

use bevy::prelude::*;

/// Everything a medxr app shows a volume with, in a window or headless: the volume, its slices,
/// ray marching, surfaces, the scene and camera, segmentation, lesson annotations and beams.
pub struct MedxrScenePlugins;

impl Plugin for MedxrScenePlugins {
    fn build(&self, app: &mut App) {
        app.add_plugins((
            medxr_volume::plugin::VolumePlugin,
            medxr_slicing::plugin::SlicingPlugin,
            medxr_rendering::plugin::VolumeRenderingPlugin,
            medxr_mesh::plugin::SurfacePlugin,
            crate::scene::ScenePlugin,
            crate::scene::lesson::LessonScenePlugin,
            medxr_segmentation::plugin::SegmentationPlugin,
            medxr_radiotherapy::plugin::RadiotherapyPlugin,
            crate::scene::rehearsal::RehearsalPlugin,
        ));
    }
}
