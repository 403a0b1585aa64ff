//! Every input the fuzzers (`fuzz/run.sh`) found a crash with, kept so it stays fixed: each must
//! give an error naming the file, not a panic.

use medxr_volume::{LoadOptions, open};
use std::path::Path;

fn regression(name: &str) -> String {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fuzz_regressions").join(name);
    let e = open(&path, &LoadOptions::default()).expect_err("a malformed input must not load");
    assert_eq!(e.path, path);
    e.problem
}

#[test]
fn nifti_with_a_vox_offset_near_u64_max_is_refused() {
    // Found by the nifti target: vox_offset + frame size overflowed u64.
    let problem = regression("nifti-huge-vox-offset.nii.gz");
    assert!(problem.ends_with("puts the data past any file"), "{problem}");
}
