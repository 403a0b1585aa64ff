//! Isodose lines of a real plan's dose grid on an axial slice through its isocentre.

use glam::DVec2;
use medxr_slicing::isodose::{isolines, to_lps};
use medxr_slicing::{Orientation, SlicePlane, reslice};
use medxr_volume::rt::{ContourKind, read_plan, read_structure_set};
use medxr_volume::shared_data;

#[test]
fn the_breast_plans_isodose_lines_lie_on_their_dose_and_the_95_percent_line_holds_the_tumour_bed() {
    let Some(set) = shared_data("rt-breast") else {
        return;
    };
    let dose = medxr_volume::open(&set.join("rtdose.dcm"), &Default::default()).unwrap();
    let plan = read_plan(&set.join("rtplan.dcm")).unwrap();
    let rx = plan.prescription_gy.unwrap();
    assert_eq!(rx, 14.0);
    // The dose slice nearest the plan's isocentre (z -9.31 mm; slices at -122.44 + 3k mm).
    let plane = SlicePlane::standard(&dose.geometry, Orientation::Axial, -8.4407);
    let image = reslice(&dose, &plane, (1.0, 1.0));
    let levels = [0.5 * rx, 0.95 * rx];
    let lines = isolines(&image, &levels);
    for isoline in &lines {
        assert!(!isoline.lines.is_empty(), "{} Gy", isoline.level_gy);
        for line in &isoline.lines {
            for &p in line {
                let lps = to_lps(&image, p);
                assert!((lps.z + 8.4407).abs() < 1e-6);
                // Linear along the grid lines of a 1 mm resample of a 2.5 mm grid: within 0.3 Gy.
                let d = dose.sample_lps(lps).unwrap();
                assert!((d - isoline.level_gy).abs() < 0.3, "{d} at {lps}");
            }
        }
    }
    // The tumour bed's contour on this slice lies inside the 95 % line (even-odd over its rings).
    let rtss = read_structure_set(&set.join("rtss.dcm")).unwrap();
    let bed = rtss.roi("Tumor Bed").unwrap();
    let contour = bed
        .contours
        .iter()
        .find(|c| c.kind == ContourKind::ClosedPlanar && (c.points[0].z + 8.4407).abs() < 0.1)
        .expect("a tumour bed contour on the slice");
    let inside_95 = |p: glam::DVec3| {
        let q = DVec2::new(
            (p - image.pixel_center(0, 0)).dot(plane.u) / image.pixel_mm.0 + 0.5,
            (p - image.pixel_center(0, 0)).dot(plane.v) / image.pixel_mm.1 + 0.5,
        );
        lines[1]
            .lines
            .iter()
            .filter(|ring| {
                let mut inside = false;
                for k in 0..ring.len() {
                    let (a, b) = (ring[k], ring[(k + 1) % ring.len()]);
                    if (a.y > q.y) != (b.y > q.y)
                        && q.x < a.x + (q.y - a.y) / (b.y - a.y) * (b.x - a.x)
                    {
                        inside = !inside;
                    }
                }
                inside
            })
            .count()
            % 2
            == 1
    };
    assert!(contour.points.iter().all(|&p| inside_95(p)));
}
