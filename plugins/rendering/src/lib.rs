//! Rendering modes: volume ray marching (DVR, MIP, MinIP, average, isosurface) with Phong shading
//! from five gradient operators. `raycast` is the CPU reference renderer; with the `plugin`
//! feature, `plugin` adds the GPU render node running `shaders/raymarch.wgsl`, which mirrors it.

pub mod gradient;
pub mod grid;
pub mod raycast;
pub mod settings;
pub mod transfer;

#[cfg(feature = "plugin")]
pub mod plugin;

pub use gradient::GradientOperator;
pub use grid::{Bricks, VolumeGrid};
pub use raycast::{
    Classification, CpuRenderer, Fragment, Mode, Phong, RayCamera, RayParams, composite_srgb8,
};
pub use settings::{ClipPlane, DrrShading, VolumeRendering};
pub use transfer::{ControlPoint, Preset, TransferFunction};
