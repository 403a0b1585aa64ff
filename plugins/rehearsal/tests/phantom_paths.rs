//! Planned paths on the embedded phantom, against its analytic anatomy.

use glam::DVec3;
use medxr_mesh::Mesh;
use medxr_rehearsal::trajectory::{Trajectory, clearance, too_close};
use medxr_segmentation::LabelMap;
use medxr_segmentation::surface::segment_surface;
use medxr_volume::phantom::anatomy::{HEART_CENTER, HEART_SEMI_AXES, TUMOUR_CENTER};

fn surface(map: &LabelMap, name: &str) -> (u8, Mesh) {
    let value = map.segment_named(name).expect("a phantom structure").value;
    (value, segment_surface(map, value))
}

#[test]
fn a_biopsy_path_from_the_anterior_chest_wall_keeps_its_analytic_distance_from_the_ribs() {
    let map = medxr_segmentation::phantom::labels();
    // Straight back to the tumour's centre at z = 40 mm, 10 mm above the rib at z = 30 mm (a
    // tube of 5 mm radius) where the path passes over the rib's centre line (y = -77.8 mm): the
    // rib's surface is 5 mm from the path's axis there, 4 mm from a 2 mm needle.
    let entry = DVec3::new(-80.0, -97.0, 40.0);
    let path = Trajectory::new("biopsy", entry, TUMOUR_CENTER, 2.0).unwrap();
    let (rib_value, rib) = surface(&map, "rib");
    let to_rib = clearance(&path, "rib", rib_value, &rib).unwrap();
    let over_rib = -92.0 * (1.0 - (80.0f64 / 150.0).powi(2)).sqrt();
    println!(
        "closest to the rib: {:.3} mm (analytic 4)",
        to_rib.distance_mm
    );
    assert!((to_rib.distance_mm - 4.0).abs() < 0.5, "{to_rib:?}");
    assert!(!to_rib.crosses);
    // Over the rib the distance changes by 0.5 mm in 3 mm of depth, so where along that flat
    // approach the voxel surface is nearest is loosely defined: within the 5 mm stretch.
    assert!(
        (to_rib.depth_mm - (over_rib - entry.y)).abs() < 5.0,
        "closest at {} mm deep, over the rib at {}",
        to_rib.depth_mm,
        over_rib - entry.y
    );
    // The path ends in the tumour: it crosses the tumour's surface 10 mm before its end.
    let (tumour_value, tumour) = surface(&map, "tumour");
    let into = clearance(&path, "tumour", tumour_value, &tumour).unwrap();
    assert!(into.crosses && into.distance_mm == 0.0, "{into:?}");
    assert!(
        (into.depth_mm - (path.length_mm() - 10.0)).abs() < 0.7,
        "{into:?}"
    );
    // Within 5 mm of the rib only where it passes over it, and at each end of that stretch the
    // needle's distance from the rib as the phantom defines it (a 5 mm tube around an ellipse of
    // 150 x 92 mm at z = 30 mm, the in-plane distance taken along the ray from the axis) is the
    // margin, within half the phantom's 2.5 mm slice spacing (the voxel surface's resolution on
    // the tube's flanks; measured 0.68 mm).
    let close = too_close(&path, "rib", &rib, 5.0, 0.25);
    assert_eq!(close.len(), 1, "{close:?}");
    let analytic = |depth: f64| {
        let p = path.point_at(depth);
        let theta = (p.y / 92.0).atan2(p.x / 150.0);
        let in_plane = (p.x - 150.0 * theta.cos()).hypot(p.y - 92.0 * theta.sin());
        in_plane.hypot(p.z - 30.0) - 5.0 - 1.0
    };
    for end in [close[0].from_mm, close[0].to_mm] {
        let d = analytic(end);
        assert!(
            (d - 5.0).abs() < 1.25,
            "{close:?}: {d} mm from the rib at {end} mm deep"
        );
    }
}

#[test]
fn a_path_beside_the_heart_keeps_its_analytic_distance_from_it() {
    let map = medxr_segmentation::phantom::labels();
    // A vertical path 10 mm to the left of the heart's widest point (x = 25 + 60 mm, in the
    // plane of its centre): the ellipsoid is nearest there, 10 mm from the axis.
    let x = HEART_CENTER.x + HEART_SEMI_AXES.x + 10.0;
    let path = Trajectory::new(
        "beside the heart",
        DVec3::new(x, HEART_CENTER.y, HEART_CENTER.z - 45.0),
        DVec3::new(x, HEART_CENTER.y, HEART_CENTER.z + 45.0),
        0.0,
    )
    .unwrap();
    let (value, heart) = surface(&map, "myocardium");
    let to_heart = clearance(&path, "myocardium", value, &heart).unwrap();
    println!(
        "closest to the heart: {:.3} mm (analytic 10)",
        to_heart.distance_mm
    );
    assert!((to_heart.distance_mm - 10.0).abs() < 0.5, "{to_heart:?}");
    assert!((to_heart.depth_mm - 45.0).abs() < 8.0, "{to_heart:?}");
    assert!((to_heart.on_structure.x - (HEART_CENTER.x + HEART_SEMI_AXES.x)).abs() < 0.5);
}
