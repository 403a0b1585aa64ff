//! Any bytes as a Slicer markups file: an error or paths, never a panic; paths written back read
//! back the same.
#![no_main]
use libfuzzer_sys::fuzz_target;
use medxr_rehearsal::markups::{from_markups_json, to_markups_json};

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if let Ok(paths) = from_markups_json(text, 2.0) {
        let again = from_markups_json(&to_markups_json(&paths), 2.0).expect("written markups read");
        assert_eq!(again, paths);
    }
});
