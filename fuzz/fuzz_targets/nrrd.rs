//! Any bytes as a NRRD file: an error or a volume, never a panic or an unbounded allocation.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = medxr_volume::nrrd::decode(data, std::path::Path::new("/nonexistent/fuzz.nrrd"));
});
