//! Any bytes as a rehearsal recording: an error or a recording, never a panic; replayed through
//! the tools (no volume) without a panic.
#![no_main]
use libfuzzer_sys::fuzz_target;
use medxr_gestures::record::Recording;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if let Ok(recording) = Recording::from_json(text) {
        recording.replay(None);
    }
});
