//! Any bytes as a NIfTI-1/2 file (gzip or not), first and second frame.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let path = std::path::Path::new("/nonexistent/fuzz.nii");
    let _ = medxr_volume::nifti::decode(data.to_vec(), path, 0);
    let _ = medxr_volume::nifti::decode(data.to_vec(), path, 1);
});
