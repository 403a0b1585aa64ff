//! Surfaces of a label map: one closed surface per label, each from the label's mask padded by a
//! voxel of background so that labels reaching the grid's border close there too.

use crate::{Mesh, isosurface};
use medxr_volume::{Modality, Rescale, Volume, Voxels};
use rayon::prelude::*;
use std::collections::BTreeSet;

/// The labels (non-zero integer values) present in `volume`, ascending.
pub fn labels_present(volume: &Volume) -> Vec<i64> {
    // Distinct values per chunk, merged: memory follows the labels, not the voxels.
    let labels: BTreeSet<i64> = (0..volume.voxels.len())
        .into_par_iter()
        .map(|n| volume.rescale.apply(volume.voxels.stored(n)).round() as i64)
        .filter(|&v| v != 0)
        .fold(BTreeSet::new, |mut set, v| {
            set.insert(v);
            set
        })
        .reduce(BTreeSet::new, |mut a, b| {
            a.extend(b);
            a
        });
    labels.into_iter().collect()
}

/// `label`'s mask on the grid grown by one voxel each side (background there), and that grid.
pub fn padded_mask(volume: &Volume, label: i64) -> (Volume, Vec<bool>) {
    let g = &volume.geometry;
    let [nx, ny, nz] = g.size;
    let grown = g.grown_by_one();
    let mut mask = vec![false; grown.voxel_count()];
    mask.par_chunks_mut((nx + 2) * (ny + 2))
        .enumerate()
        .for_each(|(k, plane)| {
            if k == 0 || k > nz {
                return;
            }
            for j in 0..ny {
                for i in 0..nx {
                    let value = volume
                        .rescale
                        .apply(volume.voxels.stored(g.linear_index(i, j, k - 1)))
                        .round() as i64;
                    plane[(i + 1) + (nx + 2) * (j + 1)] = value == label;
                }
            }
        });
    let voxels = Voxels::U8(mask.iter().map(|&m| m as u8).collect());
    let volume = Volume::new(
        grown,
        voxels,
        Rescale::IDENTITY,
        Modality::Other,
        format!("label {label}"),
    )
    .expect("sizes match");
    (volume, mask)
}

/// The closed surface of `label` in LPS mm (halfway between its voxels and the others').
pub fn label_surface(volume: &Volume, label: i64) -> Mesh {
    isosurface(&padded_mask(volume, label).0, 0.5)
}
