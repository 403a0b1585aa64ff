//! RT objects: the first byte picks what the rest is. 0: a DICOM file read as a structure set,
//! plan and dose; 1: contour geometry itself, little-endian f32 x/y/z triples, a NaN x starting
//! the next contour. Every ROI then goes through the slab-stack surface, a mask and a DVH on a
//! small dose grid: an error or a result, never a panic or an unbounded allocation.
#![no_main]
use glam::DVec3;
use libfuzzer_sys::fuzz_target;
use medxr_radiotherapy::dvh::Dvh;
use medxr_radiotherapy::structures::PlanarStructure;
use medxr_volume::rt::{Contour, ContourKind, Roi};
use medxr_volume::{Geometry, Modality, Rescale, Volume, Voxels};
use std::sync::atomic::{AtomicUsize, Ordering};

static RUN: AtomicUsize = AtomicUsize::new(0);

fn dose() -> Volume {
    let g = Geometry::axis_aligned([16, 16, 8], DVec3::splat(5.0), DVec3::splat(-40.0)).unwrap();
    let values = (0..g.voxel_count()).map(|n| (n % 97) as f32 * 0.1).collect();
    Volume::new(g, Voxels::F32(values), Rescale::IDENTITY, Modality::Dose, "dose").unwrap()
}

fn exercise(roi: &Roi) {
    let Ok(structure) = PlanarStructure::from_roi(roi) else {
        return;
    };
    let _ = structure.stack_volume();
    let _ = structure.surface(structure.default_pixel_mm());
    let dose = dose();
    let _ = structure.mask_on(&dose.geometry);
    if let Ok(dvh) = Dvh::compute(&structure, &dose, 2) {
        let _ = (dvh.mean(), dvh.dose_to_percent(95.0), dvh.cumulative(0.5));
    }
}

fuzz_target!(|data: &[u8]| {
    let Some((&pick, bytes)) = data.split_first() else {
        return;
    };
    if pick % 2 == 0 {
        let path = std::env::temp_dir().join(format!(
            "medxr-fuzz-rt-{}-{}.dcm",
            std::process::id(),
            RUN.fetch_add(1, Ordering::Relaxed) % 4
        ));
        std::fs::write(&path, bytes).unwrap();
        if let Ok(set) = medxr_volume::rt::read_structure_set(&path) {
            set.rois.iter().for_each(exercise);
        }
        let _ = medxr_volume::rt::read_plan(&path);
        let _ = medxr_volume::rt::read_dose_info(&path);
        let _ = std::fs::remove_file(&path);
        return;
    }
    let mut contours = vec![Contour {
        kind: ContourKind::ClosedPlanar,
        points: Vec::new(),
    }];
    for triple in bytes.chunks_exact(12) {
        let f = |k: usize| f32::from_le_bytes(triple[4 * k..4 * k + 4].try_into().unwrap()) as f64;
        if f(0).is_nan() {
            contours.push(Contour {
                kind: ContourKind::ClosedPlanar,
                points: Vec::new(),
            });
        } else if let Some(c) = contours.last_mut() {
            c.points.push(DVec3::new(f(0), f(1), f(2)));
        }
    }
    exercise(&Roi {
        number: 1,
        name: "fuzz".into(),
        color: [255, 0, 0],
        contours,
    });
});
