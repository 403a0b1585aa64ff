//! Structure sets from planning systems as masks: the shared RT structure set's "patient" ROI on a
//! grid whose slices fall on its contour planes.

use glam::DVec3;
use medxr_radiotherapy::structures::PlanarStructure;
use medxr_volume::rt::read_structure_set;
use medxr_volume::{Geometry, shared_data};

#[test]
fn a_real_rois_mask_has_its_contours_area_on_every_plane() {
    let Some(path) = shared_data("rt/rtstruct.dcm") else {
        return;
    };
    let set = read_structure_set(&path).unwrap();
    let patient = set.roi("patient").unwrap();
    let structure = PlanarStructure::from_roi(patient).unwrap();
    // Three 400 x 300 mm rectangles, 10 mm apart, at S = -200, -190, -180.
    assert_eq!(structure.planes.len(), 3);
    assert_eq!(structure.thickness, 10.0);
    let area = structure.planes[0].area();
    assert!((area - 400.0 * 300.0).abs() < 1e-6, "{area}");
    // A 2 mm grid, one slice per plane: 2 mm pixel centres inside each rectangle.
    let grid = Geometry::axis_aligned(
        [221, 221, 3],
        DVec3::new(2.0, 2.0, 10.0),
        DVec3::new(-220.0, -220.0, -200.0),
    )
    .unwrap();
    let mask = structure.mask_on(&grid);
    for k in 0..3 {
        let counted: f64 = mask[k * 221 * 221..(k + 1) * 221 * 221]
            .iter()
            .map(|&v| v as f64 * 4.0)
            .sum();
        assert!(
            (counted - area).abs() / area < 0.02,
            "slice {k}: mask {counted} mm² vs contours {area} mm²"
        );
    }
    // Half a slab past the end planes is outside.
    assert!(structure.plane_at(-206.0).is_none() && structure.plane_at(-174.0).is_none());
    assert_eq!(structure.stack_volume(), 400.0 * 300.0 * 30.0);
}
