//! Bevy adapter: volumes as assets (with a loader for NRRD and NIfTI files), and the component
//! that places one in the scene.

use crate::Volume;
use crate::error::LoadError;
use bevy::asset::io::Reader;
use bevy::asset::{AssetLoader, LoadContext};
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

/// Which frame of a 4D NIfTI to load.
#[derive(Clone, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct VolumeLoaderSettings {
    pub frame: usize,
}

/// Loads single-file volumes (NRRD with attached data, NIfTI `.nii`/`.nii.gz`, a DICOM file with
/// one or many frames) off the main thread. DICOM series spread over folders of files are loaded
/// with `medxr_volume::load` on a background task instead.
#[derive(Default, TypePath)]
pub struct VolumeLoader;

impl AssetLoader for VolumeLoader {
    type Asset = VolumeAsset;
    type Settings = VolumeLoaderSettings;
    type Error = LoadError;

    async fn load(
        &self,
        reader: &mut dyn Reader,
        settings: &VolumeLoaderSettings,
        load_context: &mut LoadContext<'_>,
    ) -> Result<VolumeAsset, LoadError> {
        let path = load_context.path().path().to_path_buf();
        let mut bytes = Vec::new();
        reader
            .read_to_end(&mut bytes)
            .await
            .map_err(|e| LoadError::new(&path, format!("cannot read: {e}")))?;
        let dicom = bytes.get(128..132) == Some(b"DICM")
            || path
                .extension()
                .is_some_and(|e| e.eq_ignore_ascii_case("dcm"));
        let volume = if bytes.starts_with(b"NRRD") {
            crate::nrrd::decode(&bytes, &path)?
        } else if dicom {
            let stacked = crate::dicom::read_bytes(&bytes, &path)?;
            for warning in &stacked.warnings {
                warn!("{}: {warning}", path.display());
            }
            stacked.volume
        } else {
            crate::nifti::decode(bytes, &path, settings.frame)?
        };
        Ok(VolumeAsset(Arc::new(volume)))
    }

    fn extensions(&self) -> &[&str] {
        &["nrrd", "nii", "nii.gz", "dcm"]
    }
}

pub struct VolumePlugin;

/// Voxels cut away from the shown volume (a resection, its grid's linear order): the slices, the
/// isosurfaces and the segments' surfaces leave them out, made again whenever this changes.
#[derive(Resource, Clone, Debug, Default)]
pub struct CutAway(pub Option<Arc<[bool]>>);

impl Plugin for VolumePlugin {
    fn build(&self, app: &mut App) {
        app.init_asset::<VolumeAsset>()
            .init_resource::<CutAway>()
            .init_asset_loader::<VolumeLoader>();
    }
}
