//! Burr strokes on the embedded phantom's grid, against the analytic volume they sweep.

use glam::DVec3;
use medxr_rehearsal::resect::Resection;
use medxr_volume::phantom::anatomy::{RIB_LEVELS, RIB_PATH_SEMI_AXES, RIB_RADIUS};
use std::f64::consts::PI;

#[test]
fn a_burr_stroke_in_the_lung_removes_the_swept_capsules_volume_and_only_lung() {
    let map = medxr_segmentation::phantom::labels();
    let mut cut = Resection::new(&map.geometry);
    // 5 mm burr, 50 mm along y through the right lung (centre (-80, -5, 35), semi-axes 55, 70,
    // 105 mm): every swept point is lung.
    let (r, length) = (5.0, 50.0);
    let stroke = [DVec3::new(-80.0, -30.0, 0.0), DVec3::new(-80.0, 20.0, 0.0)];
    let report = cut.stroke(&stroke, r, None).unwrap();
    let analytic_ml = (PI * r * r * length + 4.0 / 3.0 * PI * r.powi(3)) / 1000.0;
    println!(
        "removed {:.4} ml, analytic {analytic_ml:.4} ml",
        report.removed_ml
    );
    assert!(
        (report.removed_ml / analytic_ml - 1.0).abs() < 0.02,
        "{report:?} vs {analytic_ml} ml"
    );
    let lung = map.segment_named("lung").unwrap().value;
    let per_label = cut.removed_per_label(map.labels());
    assert_eq!(per_label.len(), 1, "{per_label:?}");
    assert_eq!(per_label[0].0, lung);
    assert!((per_label[0].1 - report.removed_ml).abs() < 1e-12);
}

#[test]
fn a_protected_rib_loses_no_voxel_to_a_burr_that_runs_through_it() {
    let map = medxr_segmentation::phantom::labels();
    let rib = map.segment_named("rib").unwrap().value;
    let protected: Vec<bool> = map.labels().iter().map(|&l| l == rib).collect();
    let mut cut = Resection::new(&map.geometry);
    // Across the rib at z = 30 mm where it crosses x = -80 mm, 6 mm burr (wider than the rib).
    let (a, b) = RIB_PATH_SEMI_AXES;
    let level = RIB_LEVELS[4];
    let y = -b * (1.0 - (80.0 / a).powi(2)).sqrt();
    let stroke = [
        DVec3::new(-80.0, y - 15.0, level),
        DVec3::new(-80.0, y + 15.0, level),
    ];
    let report = cut
        .stroke(&stroke, RIB_RADIUS + 1.0, Some(&protected))
        .unwrap();
    assert!(
        report.protected_contact > 0 && report.removed_voxels > 0,
        "{report:?}"
    );
    let lost = cut
        .removed()
        .iter()
        .zip(&protected)
        .filter(|(r, p)| **r && **p)
        .count();
    assert_eq!(lost, 0);
    let per_label = cut.removed_per_label(map.labels());
    assert!(per_label.iter().all(|(l, _)| *l != rib), "{per_label:?}");
}
