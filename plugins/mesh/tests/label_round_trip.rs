//! Label maps from ../shared/data round-trip through their surfaces: mask -> marching cubes at
//! 0.5 -> voxelised mask, per label (skipped, saying why, when the data is absent).

use medxr_mesh::measure::topology;
use medxr_mesh::metrics::{dice, voxelise};
use medxr_mesh::isosurface;
use medxr_volume::{Geometry, LoadOptions, Modality, Rescale, Volume, Voxels, open};
use std::path::Path;

/// Dice of each label's mask against its surface voxelised back, with the label's voxel count.
fn round_trip(path: &str) -> Option<Vec<(i64, usize, f64)>> {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data").join(path);
    if !p.exists() {
        println!("skipped: {} not found", p.display());
        return None;
    }
    let labels = open(&p, &LoadOptions::default()).unwrap();
    let values: Vec<i64> = (0..labels.voxels.len()).map(|n| labels.rescale.apply(labels.voxels.stored(n)).round() as i64).collect();
    let mut present: Vec<i64> = values.iter().copied().filter(|&v| v != 0).collect();
    present.sort_unstable();
    present.dedup();
    let results = present
        .into_iter()
        .map(|label| {
            // One voxel of background around the grid, so masks reaching its border close there.
            let g = &labels.geometry;
            let [nx, ny, nz] = g.size;
            let size = [nx + 2, ny + 2, nz + 2];
            let origin = g.index_to_lps(glam::DVec3::splat(-1.0));
            let padded = Geometry::new(size, g.spacing, origin, g.direction).unwrap();
            let mut mask = vec![false; padded.voxel_count()];
            for k in 0..nz {
                for j in 0..ny {
                    for i in 0..nx {
                        mask[padded.linear_index(i + 1, j + 1, k + 1)] = values[g.linear_index(i, j, k)] == label;
                    }
                }
            }
            let voxels = Voxels::U8(mask.iter().map(|&m| m as u8).collect());
            let binary = Volume::new(padded.clone(), voxels, Rescale::IDENTITY, Modality::Other, "mask").unwrap();
            let mesh = isosurface(&binary, 0.5);
            assert!(topology(&mesh).is_closed_manifold(), "label {label}");
            let back = voxelise(&mesh, &padded);
            (label, mask.iter().filter(|&&m| m).count(), dice(&mask, &back))
        })
        .collect();
    Some(results)
}

#[test]
fn the_chest_ct_lung_label_survives_mask_to_mesh_to_mask() {
    let Some(results) = round_trip("ct-chest-nrrd/lung1_label.nrrd") else { return };
    assert!(!results.is_empty());
    for (label, voxels, d) in results {
        println!("label {label}: {voxels} voxels, Dice {d:.5}");
        assert!(d > 0.99, "label {label}: Dice {d}");
    }
}

#[test]
fn every_class_of_the_seven_class_segmentation_survives_the_round_trip() {
    let Some(results) = round_trip("nifti/KmeansTest_T1KmeansPrelimSegmentation.nii.gz") else { return };
    assert!(results.len() >= 3, "{results:?}");
    for (label, voxels, d) in results {
        println!("label {label}: {voxels} voxels, Dice {d:.5}");
        assert!(d > 0.99, "label {label}: Dice {d}");
    }
}
