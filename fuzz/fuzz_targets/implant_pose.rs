//! Any bytes as an implant's pose, an ITK text transform or medxr's pose JSON: an error or a
//! rigid pose, never a panic; a pose written back reads back the same.
#![no_main]
use libfuzzer_sys::fuzz_target;
use medxr_rehearsal::implant::{from_itk_tfm, from_pose_json, to_itk_tfm, to_pose_json};

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    for pose in [from_itk_tfm(text), from_pose_json(text)].into_iter().flatten() {
        for again in [
            from_itk_tfm(&to_itk_tfm(&pose)),
            from_pose_json(&to_pose_json("fuzz", "model.stl", &pose)),
        ] {
            let again = again.expect("a written pose reads back");
            let (mm, degrees) = again.difference(&pose);
            // Rigid within the reader's 1e-5 tolerance: far translations lose relative digits.
            assert!(
                mm <= 1e-6 * (1.0 + pose.translation.length()) && degrees < 1e-3,
                "{mm} mm {degrees} deg"
            );
        }
    }
});
