//! Any bytes as what a classroom peer sends: a frame header, a student's message, a host's
//! message (the lesson text in a welcome parsed as the student does); never a panic, and a
//! welcome's data files always land inside the student's folder.
#![no_main]
use libfuzzer_sys::fuzz_target;
use medxr_classroom::protocol::{self, MAX_HOST_FRAME, MAX_STUDENT_FRAME, ToHost, ToStudent};

fuzz_target!(|data: &[u8]| {
    if let Some(header) = data.first_chunk::<4>() {
        let _ = protocol::frame_length(*header, MAX_STUDENT_FRAME);
        let _ = protocol::frame_length(*header, MAX_HOST_FRAME);
    }
    if let Ok(ToHost::Hello { name, .. }) = protocol::decode::<ToHost>(data) {
        let _ = protocol::valid_name(&name);
    }
    if let Ok(ToStudent::Welcome(welcome)) = protocol::decode::<ToStudent>(data) {
        let _ = medxr_lessons::parse(&welcome.lesson);
        let folder = std::path::Path::new("/fuzz-folder");
        for file in &welcome.dataset {
            if let Ok(path) = protocol::data_file_path(folder, file) {
                assert!(path.starts_with(folder));
                assert_eq!(path.components().count(), folder.components().count() + 2);
            }
        }
    }
});
