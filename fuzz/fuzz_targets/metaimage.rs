//! Any bytes as a MetaImage header and its data (attached, or a file named beside it): an error
//! or a volume, never a panic or an unbounded allocation.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let path = std::env::temp_dir().join("medxr-fuzz-metaimage/in.mha");
    let _ = medxr_volume::metaimage::decode(data, &path);
});
