//! Every input the fuzzers (`fuzz/run.sh`) found a crash with, rebuilt here (or read from
//! ../shared/data, which stays out of the repository) so it stays fixed: each must give an error
//! naming the file or decode correctly, never panic.

use medxr_volume::{LoadOptions, open};
use std::path::Path;

#[test]
fn nifti_with_a_vox_offset_near_u64_max_is_refused() {
    // Found by the nifti target: a 4x5x7 uint8 NIfTI-1 whose vox_offset is 2.8e31, so the start of
    // the data plus the frame size overflowed u64.
    let mut header = vec![0u8; 352];
    header[0..4].copy_from_slice(&348i32.to_le_bytes());
    for (n, d) in [3i16, 4, 5, 7, 1, 1, 1, 1].iter().enumerate() {
        header[40 + 2 * n..42 + 2 * n].copy_from_slice(&d.to_le_bytes());
    }
    header[70..72].copy_from_slice(&2i16.to_le_bytes());
    header[72..74].copy_from_slice(&8i16.to_le_bytes());
    for (n, p) in [1f32, 1.0, 3.0, 2.0].iter().enumerate() {
        header[76 + 4 * n..80 + 4 * n].copy_from_slice(&p.to_le_bytes());
    }
    header[108..112].copy_from_slice(&2.79e31f32.to_le_bytes());
    header[344..348].copy_from_slice(b"n+1\0");
    header.extend([0u8; 140]);
    let path = std::env::temp_dir().join(format!("medxr-fuzz-regression-{}.nii", std::process::id()));
    std::fs::write(&path, &header).unwrap();
    let e = open(&path, &LoadOptions::default()).expect_err("must not load");
    assert_eq!(e.path, path);
    assert!(e.problem.ends_with("puts the data past any file"), "{}", e.problem);
    std::fs::remove_file(&path).unwrap();
}

#[test]
fn jpeg2000_that_the_openjp2_port_mishandled_decodes_with_openjpeg() {
    // Found by the dicom_series target on its very first input, pydicom's MR_small_jp2klossless:
    // the pure-Rust openjp2 port hit undefined behaviour (a null pointer freed) dropping its
    // decoder. medxr now decodes JPEG 2000 with OpenJPEG; the image is the 64x64 MR.
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/dicom-syntaxes/MR_small_jp2klossless.dcm");
    if !path.exists() {
        println!("skipped: {} not found", path.display());
        return;
    }
    let v = open(&path, &LoadOptions::default()).unwrap();
    assert_eq!(v.geometry.size, [64, 64, 1]);
    let s = v.stats();
    assert_eq!((s.min, s.max), (127.0, 2145.0));
}
