//! The three label-to-mesh pipelines of the NIfTI-to-mesh paper, as named presets:
//! - `model1`: the label's mask, Gaussian sigma 1 voxel, marching cubes at 0.5;
//! - `model2`: 1.5x cubic B-spline upsampling, Perona-Malik diffusion (15 iterations),
//!   multi-scale Gaussian (sigma 1, 2, 3 voxels), normalisation to [0, 1], marching cubes at 0.5;
//! - `model3`: model2's upsampling and diffusion, marching cubes at 0.5, then normal-weighted
//!   bilateral smoothing with sigma_d twice the median edge length and sigma_theta 0.15, each
//!   vertex kept within [`MAX_SHIFT`] of a voxel of where marching cubes put it (the paper's
//!   "controlled vertex displacement": on thick slices the filter would otherwise round a small
//!   structure off its voxels).
//!
//! The upsampled grid keeps the patient-space extent, so meshes come out in LPS mm directly
//! (the paper's "affine back"). Each works on the label's extent plus a margin, not the scan.

use crate::{Mesh, isosurface};
use glam::DVec3;
use medxr_volume::filters::{
    Field, bspline_upsample, gaussian_voxels, multiscale_gaussian, normalise, perona_malik,
};
use medxr_volume::{Geometry, Volume};

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Pipeline {
    Model1,
    Model2,
    Model3,
}

impl Pipeline {
    pub const ALL: [Pipeline; 3] = [Self::Model1, Self::Model2, Self::Model3];

    pub fn name(self) -> &'static str {
        match self {
            Self::Model1 => "model1",
            Self::Model2 => "model2",
            Self::Model3 => "model3",
        }
    }
}

/// Voxels of background kept around the label: room for the widest filter (3 sigma of 3 voxels
/// on the 1.5x grid is 6 of its voxels, 4 of the original's).
const MARGIN: usize = 6;

/// Perona-Malik conductance edge (per mm) for a 0-1 mask: steps of a whole label stay sharp.
const KAPPA: f32 = 0.1;

/// How far (in voxels of the label map, along each of its axes) smoothing may move a vertex.
pub const MAX_SHIFT: f64 = 0.25;

/// `label`'s mask over its extent plus [`MARGIN`] voxels (background beyond the grid).
pub fn label_field(volume: &Volume, label: i64) -> Option<Field> {
    let g = &volume.geometry;
    let [nx, ny, _] = g.size;
    let is_label = |n: usize| volume.rescale.apply(volume.voxels.stored(n)).round() as i64 == label;
    let (mut lo, mut hi) = ([usize::MAX; 3], [0usize; 3]);
    for n in 0..g.voxel_count() {
        if is_label(n) {
            let p = [n % nx, (n / nx) % ny, n / (nx * ny)];
            for a in 0..3 {
                lo[a] = lo[a].min(p[a]);
                hi[a] = hi[a].max(p[a]);
            }
        }
    }
    if lo[0] == usize::MAX {
        return None;
    }
    let start = lo.map(|v| v as i64 - MARGIN as i64);
    let size = [0, 1, 2].map(|a| hi[a] - lo[a] + 1 + 2 * MARGIN);
    let origin = g.index_to_lps(DVec3::new(
        start[0] as f64,
        start[1] as f64,
        start[2] as f64,
    ));
    let geometry = Geometry::new(size, g.spacing, origin, g.direction)
        .expect("a sub-grid of a valid grid is valid");
    let mut values = vec![0.0f32; geometry.voxel_count()];
    for k in 0..size[2] {
        for j in 0..size[1] {
            for i in 0..size[0] {
                let p = [
                    start[0] + i as i64,
                    start[1] + j as i64,
                    start[2] + k as i64,
                ];
                if (0..3).all(|a| p[a] >= 0 && (p[a] as usize) < g.size[a]) {
                    let n = g.linear_index(p[0] as usize, p[1] as usize, p[2] as usize);
                    values[i + size[0] * (j + size[1] * k)] = is_label(n) as u8 as f32;
                }
            }
        }
    }
    Some(Field { geometry, values })
}

/// The surface of `label` by `pipeline`, in LPS mm; empty when the label is absent.
pub fn reconstruct(volume: &Volume, label: i64, pipeline: Pipeline) -> Mesh {
    let Some(mask) = label_field(volume, label) else {
        return Mesh::default();
    };
    let diffused = |mask: &Field| {
        let fine = bspline_upsample(mask, 1.5);
        perona_malik(&fine, 15, KAPPA, 0.15)
    };
    match pipeline {
        Pipeline::Model1 => isosurface(&gaussian_voxels(&mask, [1.0; 3]).to_volume(), 0.5),
        Pipeline::Model2 => isosurface(
            &normalise(&multiscale_gaussian(&diffused(&mask), &[1.0, 2.0, 3.0])).to_volume(),
            0.5,
        ),
        Pipeline::Model3 => {
            let extracted = isosurface(&diffused(&mask).to_volume(), 0.5);
            let mut mesh = extracted.clone();
            let sigma_d = 2.0 * crate::smooth::median_edge_length(&mesh);
            crate::smooth::bilateral(&mut mesh, sigma_d, 0.15, 1);
            let g = &volume.geometry;
            let to_index = g.index_to_physical_matrix().inverse();
            for (p, q) in mesh.positions.iter_mut().zip(&extracted.positions) {
                let (p_lps, q_lps) = (
                    DVec3::from_array(p.map(f64::from)),
                    DVec3::from_array(q.map(f64::from)),
                );
                let shift = (to_index * (p_lps - q_lps))
                    .clamp(DVec3::splat(-MAX_SHIFT), DVec3::splat(MAX_SHIFT));
                *p = (q_lps + g.index_to_physical_matrix() * shift)
                    .as_vec3()
                    .to_array();
            }
            crate::smooth::recompute_normals(&mut mesh);
            mesh
        }
    }
}
