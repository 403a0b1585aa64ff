#![allow(dead_code)] // Each test binary uses some of these helpers.

//! Helpers shared by the mesh crate's integration tests.

use glam::{DMat3, DVec3};
use medxr_volume::{Geometry, Modality, Rescale, Volume, Voxels};

/// A float volume of `size` 1 mm voxels at `origin` whose value is `f(LPS point)`.
pub fn field(size: [usize; 3], origin: DVec3, f: impl Fn(DVec3) -> f64) -> Volume {
    let g = Geometry::new(size, DVec3::ONE, origin, DMat3::IDENTITY).unwrap();
    let mut v = Vec::with_capacity(g.voxel_count());
    for k in 0..size[2] {
        for j in 0..size[1] {
            for i in 0..size[0] {
                v.push(f(g.index_to_lps(DVec3::new(i as f64, j as f64, k as f64))) as f32);
            }
        }
    }
    Volume::new(
        g,
        Voxels::F32(v),
        Rescale::IDENTITY,
        Modality::Other,
        "field",
    )
    .unwrap()
}
