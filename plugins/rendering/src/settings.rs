//! How a volume is rendered, as a user sets it, and its translation into ray parameters: shared
//! by the GPU plugin and the CPU renderer so both draw from the same numbers.

use crate::gradient::GradientOperator;
use crate::grid::{Bricks, VolumeGrid};
use crate::raycast::{
    Classification, CpuRenderer, DrrParams, MAX_CLIP_PLANES, Mode, RayCamera, RayParams,
    composite_srgb8,
};
use crate::transfer::{Preset, TransferFunction};
use glam::{DVec3, Vec2};

/// The settings of one volume's rendering; changing them at run time switches mode, transfer
/// function, gradients or quality.
#[cfg_attr(feature = "plugin", derive(bevy::prelude::Component))]
#[derive(Clone, Debug, PartialEq)]
pub struct VolumeRendering {
    pub mode: Mode,
    pub transfer: TransferFunction,
    pub iso_hu: f64,
    /// Grey window (low, high physical values) of the projection modes.
    pub window_hu: (f64, f64),
    pub gradient: GradientOperator,
    pub precomputed_gradients: bool,
    pub shading: bool,
    /// Ray step as a multiple of half the smallest voxel spacing (above 1 while moving).
    pub quality_scale: f32,
    /// Crop box as fractions of the volume's extent along its i, j, k axes (low and high corners).
    pub crop: [DVec3; 2],
    /// Planes that cut the volume away (at most [`MAX_CLIP_PLANES`]; more are ignored).
    pub clip_planes: Vec<ClipPlane>,
    /// Attenuation and display of the DRR mode.
    pub drr: DrrShading,
}

/// The DRR mode's output (see `raycast::DrrParams`); the volume it draws holds attenuation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DrrShading {
    pub gamma: f64,
    /// Write the optical length's f32 bits instead of a grey level (for exact readback).
    pub raw: bool,
}

impl Default for DrrShading {
    fn default() -> Self {
        Self {
            gamma: 1.0,
            raw: false,
        }
    }
}

/// A plane in patient space keeping the side its normal points to: LPS points x with
/// `dot(normal, x) >= offset_mm`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ClipPlane {
    pub normal: DVec3,
    pub offset_mm: f64,
}

impl VolumeRendering {
    /// A mode with a preset transfer function, the iso value at 300 (bone in HU), central
    /// differences computed on the fly, and full quality.
    pub fn new(mode: Mode, preset: Preset, window_hu: (f64, f64)) -> Self {
        Self {
            mode,
            transfer: preset.transfer_function(window_hu),
            iso_hu: 300.0,
            window_hu,
            gradient: GradientOperator::Central,
            precomputed_gradients: false,
            shading: true,
            quality_scale: 1.0,
            crop: [DVec3::ZERO, DVec3::ONE],
            clip_planes: Vec::new(),
            drr: DrrShading::default(),
        }
    }

    pub fn params(&self, grid: &VolumeGrid) -> RayParams {
        let mut params = RayParams::new(self.mode, grid, self.window_hu, self.quality_scale);
        params.iso = grid.normalised(self.iso_hu);
        params.gradient = self.gradient;
        params.shading = self.shading;
        params.precomputed = self.precomputed_gradients;
        params.crop = [self.crop[0].as_vec3(), self.crop[1].as_vec3()];
        // In texture coordinates t, with LPS = A t + b: dot(A^T n, t) >= offset - dot(n, b).
        let (a, b) = (grid.lps_from_tex.matrix3, grid.lps_from_tex.translation);
        for (slot, plane) in params.clip_planes.iter_mut().zip(&self.clip_planes) {
            *slot = (a.transpose() * plane.normal)
                .as_vec3()
                .extend((plane.offset_mm - plane.normal.dot(b)) as f32);
        }
        params.clip_count = self.clip_planes.len().min(MAX_CLIP_PLANES) as u32;
        params.drr = DrrParams {
            gamma: self.drr.gamma as f32,
            range: Vec2::new(grid.lo as f32, grid.hi as f32),
            raw: self.drr.raw,
        };
        params
    }

    pub fn classify(&self, grid: &VolumeGrid, bricks: &Bricks) -> Classification {
        Classification::new(grid, bricks, &self.transfer, &self.params(grid))
    }

    /// The image (RGBA8 sRGB, top row first) the CPU reference renders over `background`, or
    /// over opaque meshes given as per-pixel depth (reverse-Z, 0 where none) and colour.
    pub fn render_cpu(
        &self,
        grid: &VolumeGrid,
        camera: RayCamera,
        background: [u8; 3],
        meshes: Option<(&[f32], &[[u8; 3]])>,
    ) -> Vec<u8> {
        let bricks = grid.bricks();
        let classification = self.classify(grid, &bricks);
        let gradients = self
            .precomputed_gradients
            .then(|| grid.precomputed_gradients(self.gradient));
        let renderer = CpuRenderer::new(
            grid,
            &classification,
            gradients.as_deref(),
            self.params(grid),
            camera,
        );
        let fragments = renderer.render(meshes.map(|(depth, _)| depth));
        composite_srgb8(&fragments, |n| match meshes {
            Some((depth, colors)) if depth[n] > 0.0 => colors[n],
            _ => background,
        })
    }
}
