//! DICOM Segmentation objects: the input is written as one file and read as a label volume
//! (segments on the grid their frames span) and as segments on a fixed 16x16x5 grid; an error or
//! a result, never a panic or an unbounded allocation.
#![no_main]
use glam::DVec3;
use libfuzzer_sys::fuzz_target;
use medxr_volume::Geometry;
use std::sync::atomic::{AtomicUsize, Ordering};

static RUN: AtomicUsize = AtomicUsize::new(0);

fuzz_target!(|data: &[u8]| {
    let path = std::env::temp_dir().join(format!(
        "medxr-fuzz-seg-{}-{}.dcm",
        std::process::id(),
        RUN.fetch_add(1, Ordering::Relaxed) % 4
    ));
    std::fs::write(&path, data).unwrap();
    let _ = medxr_volume::load(&path, &medxr_volume::LoadOptions::default());
    if let Ok(seg) = medxr_volume::dicom_seg::read(&path) {
        let grid = Geometry::axis_aligned([16, 16, 5], DVec3::ONE, DVec3::ZERO).unwrap();
        let _ = seg.labels_on(&grid);
    }
    let _ = std::fs::remove_file(&path);
});
