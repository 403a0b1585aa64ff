//! Volumes in patient space: the data model every medxr plugin shares, the embedded phantom, and
//! (feature `plugin`) the Bevy adapter.

pub mod dicom;
pub mod error;
pub mod geometry;
pub mod load;
pub mod nifti;
pub mod nrrd;
pub mod phantom;
pub mod rt;
pub mod scalar;
pub mod volume;
pub mod write;

#[cfg(feature = "plugin")]
pub mod plugin;

pub use error::LoadError;
pub use geometry::{Geometry, GeometryError, bevy_to_lps, lps_direction_to_bevy, lps_to_bevy};
pub use load::{Format, LoadOptions, Loaded, SeriesSummary, load, open};
pub use volume::{Modality, Rescale, ValueStats, Volume, VolumeError, Voxels};
