//! Series assembly: the input, split on a marker into up to four files, is written to a folder
//! that is then scanned, grouped, sorted and stacked.
#![no_main]
use libfuzzer_sys::fuzz_target;
use std::sync::atomic::{AtomicUsize, Ordering};

static RUN: AtomicUsize = AtomicUsize::new(0);

fuzz_target!(
    init: {
        // Panics inside third-party codecs are caught and reported by medxr as errors; any other
        // panic is a finding.
        std::panic::set_hook(Box::new(|info| {
            if !medxr_volume::dicom::inside_codec() {
                eprintln!("{info}");
                std::process::abort();
            }
        }));
    },
    |data: &[u8]| {
    let dir = std::env::temp_dir().join(format!("medxr-fuzz-{}-{}", std::process::id(), RUN.fetch_add(1, Ordering::Relaxed) % 4));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let marker = b"--medxr-file--";
    let mut parts = Vec::new();
    let mut rest = data;
    while parts.len() < 3 {
        match rest.windows(marker.len()).position(|w| w == marker) {
            Some(at) => {
                parts.push(&rest[..at]);
                rest = &rest[at + marker.len()..];
            }
            None => break,
        }
    }
    parts.push(rest);
    for (n, part) in parts.iter().enumerate() {
        std::fs::write(dir.join(format!("{n}.dcm")), part).unwrap();
    }
    let _ = medxr_volume::load(&dir, &medxr_volume::LoadOptions::default());
    let _ = std::fs::remove_dir_all(&dir);
    }
);
