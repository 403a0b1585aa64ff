//! Slicing planes: reslicing volumes on planes in patient space and (feature `plugin`) showing
//! the planes as textured quads in the 3D scene.

pub mod isodose;
pub mod overlay;
pub mod reslice;

#[cfg(feature = "plugin")]
pub mod plugin;

pub use reslice::{
    Orientation, SlabMode, SliceImage, SlicePlane, WindowLevel, cut_away, default_window,
    index_position, native_pixel_size, position_range, position_range_along, reslice, reslice_slab,
    spacing_along, to_rgba8,
};
