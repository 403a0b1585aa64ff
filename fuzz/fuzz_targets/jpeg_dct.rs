//! Any bytes as a sequential DCT JPEG frame of the size the first two bytes give (1 to 256
//! samples each way), the third's low bit saying what unmarked colour is: an error or an image of
//! that size, never a panic or an allocation the size does not ask.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    use medxr_volume::jpeg_dct::{Unmarked, decode, sequential_precision};
    let [w, h, colour, stream @ ..] = data else { return };
    let (width, height) = (*w as usize + 1, *h as usize + 1);
    let unmarked = if colour & 1 == 0 { Unmarked::YCbCr } else { Unmarked::Rgb };
    let precision = sequential_precision(stream);
    if let Ok(mut image) = decode(stream, width, height, unmarked) {
        image.ycbcr_to_rgb();
        assert_eq!(image.samples.len(), width * height * image.components);
        let max = if precision == Some(8) { 255 } else { 4095 };
        assert!(image.samples.iter().all(|&s| s <= max));
    }
});
