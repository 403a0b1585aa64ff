//! Slicing planes: reslicing volumes on planes in patient space and (feature `plugin`) showing
//! the planes as textured quads in the 3D scene.

pub mod reslice;

#[cfg(feature = "plugin")]
pub mod plugin;

pub use reslice::{Orientation, SliceImage, SlicePlane, WindowLevel, default_window, position_range, reslice, to_rgba8};
