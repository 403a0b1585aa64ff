//! Segmentation: label volumes on a reference grid with a segment table and undo, the tools of
//! 3D Slicer's Segment Editor as plain algorithms over masks, measurements per segment, and
//! Slicer-compatible `.seg.nrrd` (plus NIfTI) files. With the `plugin` feature, the Bevy adapter
//! that shows edits on the slices and as surfaces.

pub mod brush;
pub mod components;
pub mod grid;
pub mod grow;
pub mod interpolate;
pub mod io;
pub mod labelmap;
pub mod measure;
pub mod morphology;
pub mod phantom;
pub mod surface;
pub mod threshold;

#[cfg(feature = "plugin")]
pub mod plugin;

pub use grid::{Connectivity, IndexBox};
pub use labelmap::{EditSummary, LabelMap, Overwrite, SegmentInfo};
