//! Volumes in patient space: the data model every medxr plugin shares, the embedded phantom, and
//! (feature `plugin`) the Bevy adapter.

pub mod colour;
pub mod coords;
mod data;
pub mod dicom;
pub mod dicom_out;
pub mod dicom_seg;
pub mod error;
pub mod filters;
pub mod geometry;
pub mod jpeg_dct;
pub mod load;
pub mod masks;
pub mod metaimage;
pub mod nifti;
pub mod nrrd;
pub mod palette;
pub mod phantom;
pub mod rt;
pub mod rt_write;
pub mod scalar;
pub mod shared_data;
pub mod volume;
pub mod write;

#[cfg(feature = "plugin")]
pub mod plugin;

pub use colour::{Colour, ScalarOf};
pub use coords::{bevy_to_lps, lps_direction_to_bevy, lps_to_bevy};
pub use error::LoadError;
pub use geometry::{Geometry, GeometryError};
pub use load::{Format, LoadOptions, Loaded, SeriesSummary, load, open};
pub use shared_data::shared_data;
pub use volume::{Modality, Rescale, ValueStats, Volume, VolumeError, Voxels};
