//! Any bytes as a 12-bit JPEG frame of the size the first two bytes give (1 to 256 samples each
//! way): an error or an image of that size, never a panic or an allocation the size does not ask.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let [w, h, stream @ ..] = data else { return };
    let (width, height) = (*w as usize + 1, *h as usize + 1);
    let _ = medxr_volume::jpeg12::sequential_precision(stream);
    if let Ok(image) = medxr_volume::jpeg12::decode(stream, width, height) {
        assert_eq!(image.samples.len(), width * height);
        assert!(image.samples.iter().all(|&s| s < 4096));
    }
});
