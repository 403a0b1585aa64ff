//! Label maps from ../shared/data round-trip through their surfaces: mask -> marching cubes at
//! 0.5 -> voxelised mask, per label (skipped, saying why, when the data is absent).

use medxr_mesh::labels::{label_surface, labels_present, padded_mask};
use medxr_mesh::measure::topology;
use medxr_mesh::metrics::voxelise;
use medxr_volume::masks::dice;
use medxr_volume::{LoadOptions, open};

/// Dice of each label's mask against its surface voxelised back, with the label's voxel count.
fn round_trip(path: &str) -> Option<Vec<(i64, usize, f64)>> {
    let p = medxr_volume::shared_data(path)?;
    let labels = open(&p, &LoadOptions::default()).unwrap();
    let results = labels_present(&labels)
        .into_iter()
        .map(|label| {
            let (padded, mask) = padded_mask(&labels, label);
            let mesh = label_surface(&labels, label);
            assert!(topology(&mesh).is_closed_manifold(), "label {label}");
            let back = voxelise(&mesh, &padded.geometry);
            (
                label,
                mask.iter().filter(|&&m| m).count(),
                dice(&mask, &back),
            )
        })
        .collect();
    Some(results)
}

#[test]
fn the_chest_ct_lung_label_survives_mask_to_mesh_to_mask() {
    let Some(results) = round_trip("ct-chest-nrrd/lung1_label.nrrd") else {
        return;
    };
    assert!(!results.is_empty());
    for (label, voxels, d) in results {
        println!("label {label}: {voxels} voxels, Dice {d:.5}");
        assert!(d > 0.99, "label {label}: Dice {d}");
    }
}

#[test]
fn every_class_of_the_seven_class_segmentation_survives_the_round_trip() {
    let Some(results) = round_trip("nifti/KmeansTest_T1KmeansPrelimSegmentation.nii.gz") else {
        return;
    };
    assert!(results.len() >= 3, "{results:?}");
    for (label, voxels, d) in results {
        println!("label {label}: {voxels} voxels, Dice {d:.5}");
        assert!(d > 0.99, "label {label}: Dice {d}");
    }
}

#[test]
fn the_papers_pipelines_on_real_label_maps() {
    use medxr_mesh::metrics::surface_distances;
    use medxr_mesh::pipelines::{Pipeline, reconstruct};
    for path in [
        "ct-chest-nrrd/lung1_label.nrrd",
        "nifti/KmeansTest_T1KmeansPrelimSegmentation.nii.gz",
    ] {
        let Some(p) = medxr_volume::shared_data(path) else {
            continue;
        };
        let labels = open(&p, &LoadOptions::default()).unwrap();
        let voxel = labels.geometry.spacing.min_element();
        // The smallest label: the hardest case.
        let label = labels_present(&labels)
            .into_iter()
            .min_by_key(|&l| padded_mask(&labels, l).1.iter().filter(|&&m| m).count())
            .unwrap();
        let mask: Vec<bool> = (0..labels.voxels.len())
            .map(|n| labels.rescale.apply(labels.voxels.stored(n)).round() as i64 == label)
            .collect();
        let reference = label_surface(&labels, label);
        for pipeline in Pipeline::ALL {
            let mesh = reconstruct(&labels, label, pipeline);
            let dice_score = dice(&mask, &voxelise(&mesh, &labels.geometry));
            let d = surface_distances(&mesh, &reference);
            println!(
                "{path} label {label} {}: Dice {dice_score:.4}, HD95 {:.3} mm ({:.2} voxels), Hausdorff {:.3} mm",
                pipeline.name(),
                d.hd95,
                d.hd95 / voxel,
                d.hausdorff
            );
            if pipeline == Pipeline::Model3 {
                assert!(topology(&mesh).is_closed_manifold());
                assert!(d.hd95 < voxel, "model3 on {path}: HD95 {} mm", d.hd95);
                // The tumour is a compact structure; the smallest K-means class is a speckle of
                // one-voxel-thin pieces, where smoothing moves the surface across voxel centres
                // (measured Dice 0.94, reported in the README).
                if path.starts_with("ct-chest") {
                    assert!(dice_score > 0.99, "model3 on {path}: Dice {dice_score}");
                }
            }
        }
    }
}

#[test]
fn multi_material_surfaces_of_the_7_class_segmentation_share_interfaces_exactly() {
    use medxr_mesh::measure::enclosed_volume;
    use medxr_mesh::multilabel::surface_nets;
    let Some(p) = medxr_volume::shared_data("nifti/KmeansTest_T1KmeansPrelimSegmentation.nii.gz")
    else {
        return;
    };
    let labels = open(&p, &LoadOptions::default()).unwrap();
    let start = std::time::Instant::now();
    let nets = surface_nets(&labels, 16);
    let seconds = start.elapsed().as_secs_f64();
    let voxel = labels.geometry.spacing.x * labels.geometry.spacing.y * labels.geometry.spacing.z;
    let mut total = 0.0;
    for label in labels_present(&labels) {
        let surface = nets.surface_of(label);
        let t = topology(&surface);
        assert_eq!(
            (t.boundary_edges, t.inconsistent_edges),
            (0, 0),
            "label {label}"
        );
        let count = padded_mask(&labels, label).1.iter().filter(|&&m| m).count() as f64;
        let v = enclosed_volume(&surface);
        println!(
            "label {label}: {} triangles, {} non-manifold edges, {v:.0} mm³ for {:.0} mm³ of voxels",
            surface.triangles.len(),
            t.non_manifold_edges,
            count * voxel
        );
        total += v;
    }
    let outside: f64 = nets
        .touching()
        .iter()
        .filter(|(a, _)| *a == 0)
        .map(|&(_, b)| enclosed_volume(&nets.interface(b, 0)))
        .sum();
    println!(
        "{} interfaces in {seconds:.2} s; labels {total:.0} mm³, inside the background {outside:.0} mm³",
        nets.touching().len()
    );
    assert!(
        (total - outside).abs() < 1e-6 * total,
        "no gaps or overlaps"
    );
}
