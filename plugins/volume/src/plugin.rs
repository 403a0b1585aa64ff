//! Bevy adapter: volumes as assets, and the component that places one in the scene.

use crate::Volume;
use bevy::prelude::*;
use std::sync::Arc;

/// A volume held by the asset system; shared, never copied, by every plugin that reads it.
#[derive(Asset, TypePath, Clone)]
pub struct VolumeAsset(pub Arc<Volume>);

/// An entity that shows a volume. Its local frame is patient space mapped by
/// [`crate::lps_to_bevy`]: children (slices, meshes, beams) placed in that frame follow the
/// volume when it is moved, rotated or scaled.
#[derive(Component, Clone)]
#[require(Transform, Visibility)]
pub struct PatientVolume(pub Handle<VolumeAsset>);

pub struct VolumePlugin;

impl Plugin for VolumePlugin {
    fn build(&self, app: &mut App) {
        app.init_asset::<VolumeAsset>();
    }
}
