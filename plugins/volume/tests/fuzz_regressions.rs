//! Every input the fuzzers (`fuzz/run.sh`) found a crash with, rebuilt here (or read from
//! ../shared/data, which stays out of the repository) so it stays fixed: each must give an error
//! naming the file or decode correctly, never panic.

use medxr_volume::{LoadOptions, open};

#[test]
fn nifti_with_a_vox_offset_near_u64_max_is_refused() {
    // Found by the nifti target: a 4x5x7 uint8 NIfTI-1 whose vox_offset is 2.8e31, so the start of
    // the data plus the frame size overflowed u64.
    let mut header = vec![0u8; 352];
    header[0..4].copy_from_slice(&348i32.to_le_bytes());
    for (n, d) in [3i16, 4, 5, 7, 1, 1, 1, 1].iter().enumerate() {
        header[40 + 2 * n..42 + 2 * n].copy_from_slice(&d.to_le_bytes());
    }
    header[70..72].copy_from_slice(&2i16.to_le_bytes());
    header[72..74].copy_from_slice(&8i16.to_le_bytes());
    for (n, p) in [1f32, 1.0, 3.0, 2.0].iter().enumerate() {
        header[76 + 4 * n..80 + 4 * n].copy_from_slice(&p.to_le_bytes());
    }
    header[108..112].copy_from_slice(&2.79e31f32.to_le_bytes());
    header[344..348].copy_from_slice(b"n+1\0");
    header.extend([0u8; 140]);
    let path =
        std::env::temp_dir().join(format!("medxr-fuzz-regression-{}.nii", std::process::id()));
    std::fs::write(&path, &header).unwrap();
    let e = open(&path, &LoadOptions::default()).expect_err("must not load");
    assert_eq!(e.path, path);
    assert!(
        e.problem.ends_with("puts the data past any file"),
        "{}",
        e.problem
    );
    std::fs::remove_file(&path).unwrap();
}

#[test]
fn jpeg2000_that_the_openjp2_port_mishandled_decodes_with_openjpeg() {
    // Found by the dicom_series target on its very first input, pydicom's MR_small_jp2klossless:
    // the pure-Rust openjp2 port hit undefined behaviour (a null pointer freed) dropping its
    // decoder. medxr now decodes JPEG 2000 with OpenJPEG; the image is the 64x64 MR.
    let Some(path) = medxr_volume::shared_data("dicom-syntaxes/MR_small_jp2klossless.dcm") else {
        return;
    };
    let v = open(&path, &LoadOptions::default()).unwrap();
    assert_eq!(v.geometry.size, [64, 64, 1]);
    let s = v.stats();
    assert_eq!((s.min, s.max), (127.0, 2145.0));
}

#[test]
fn malformed_rle_whose_segments_are_short_is_an_error_not_a_panic() {
    // Found by the dicom_series target: dicom-rs' RLE decoder indexes past a segment that decodes
    // to fewer bytes than the frame needs. Rebuilt here: a 3x2 16-bit image whose two RLE
    // segments hold one byte each.
    use dicom_core::value::{PixelFragmentSequence, PrimitiveValue, Value};
    use dicom_core::{DataElement, VR};
    use dicom_dictionary_std::{tags, uids};
    use dicom_object::InMemDicomObject;
    use dicom_object::meta::FileMetaTableBuilder;
    let mut frame = vec![0u8; 64];
    frame[0..4].copy_from_slice(&2u32.to_le_bytes());
    frame[4..8].copy_from_slice(&64u32.to_le_bytes());
    frame[8..12].copy_from_slice(&66u32.to_le_bytes());
    frame.extend([0x00, 0x07, 0x00, 0x05]); // two literal runs of one byte each
    let mut obj = InMemDicomObject::new_empty();
    let mut put = |tag, vr, value: PrimitiveValue| {
        obj.put(DataElement::new(tag, vr, value));
    };
    put(
        tags::SOP_CLASS_UID,
        VR::UI,
        PrimitiveValue::from(uids::MR_IMAGE_STORAGE),
    );
    put(
        tags::SOP_INSTANCE_UID,
        VR::UI,
        PrimitiveValue::from("1.2.826.0.1.3680043.2.1125.77"),
    );
    put(
        tags::SERIES_INSTANCE_UID,
        VR::UI,
        PrimitiveValue::from("1.2.826.0.1.3680043.2.1125.78"),
    );
    put(tags::MODALITY, VR::CS, PrimitiveValue::from("MR"));
    put(tags::ROWS, VR::US, PrimitiveValue::from(2u16));
    put(tags::COLUMNS, VR::US, PrimitiveValue::from(3u16));
    put(tags::SAMPLES_PER_PIXEL, VR::US, PrimitiveValue::from(1u16));
    put(
        tags::PHOTOMETRIC_INTERPRETATION,
        VR::CS,
        PrimitiveValue::from("MONOCHROME2"),
    );
    put(tags::BITS_ALLOCATED, VR::US, PrimitiveValue::from(16u16));
    put(tags::BITS_STORED, VR::US, PrimitiveValue::from(16u16));
    put(tags::HIGH_BIT, VR::US, PrimitiveValue::from(15u16));
    put(
        tags::PIXEL_REPRESENTATION,
        VR::US,
        PrimitiveValue::from(0u16),
    );
    obj.put(DataElement::new(
        tags::PIXEL_DATA,
        VR::OB,
        Value::PixelSequence(PixelFragmentSequence::new(vec![], vec![frame])),
    ));
    let file = obj
        .with_meta(FileMetaTableBuilder::new().transfer_syntax(uids::RLE_LOSSLESS))
        .unwrap();
    let path = std::env::temp_dir().join(format!("medxr-fuzz-rle-{}.dcm", std::process::id()));
    file.write_to_file(&path).unwrap();
    let e = open(&path, &LoadOptions::default()).expect_err("must not load");
    assert_eq!(e.path, path);
    assert!(e.problem.ends_with("the decoder for transfer syntax 1.2.840.10008.1.2.5 failed: the compressed pixel data is malformed"), "{}", e.problem);
    std::fs::remove_file(&path).unwrap();
}

#[test]
fn rle_frame_declaring_billions_of_segments_is_refused_before_decoding() {
    // Found by the dicom_series target: dicom-rs' RLE reader allocates one u32 per declared
    // segment, so a corrupt count of 4294967295 asked for 16 GiB.
    use dicom_core::value::{PixelFragmentSequence, PrimitiveValue, Value};
    use dicom_core::{DataElement, VR};
    use dicom_dictionary_std::{tags, uids};
    use dicom_object::InMemDicomObject;
    use dicom_object::meta::FileMetaTableBuilder;
    let mut frame = vec![0u8; 70];
    frame[0..4].copy_from_slice(&u32::MAX.to_le_bytes());
    let mut obj = InMemDicomObject::new_empty();
    let mut put = |tag, vr, value: PrimitiveValue| {
        obj.put(DataElement::new(tag, vr, value));
    };
    put(
        tags::SOP_CLASS_UID,
        VR::UI,
        PrimitiveValue::from(uids::MR_IMAGE_STORAGE),
    );
    put(
        tags::SOP_INSTANCE_UID,
        VR::UI,
        PrimitiveValue::from("1.2.826.0.1.3680043.2.1125.79"),
    );
    put(tags::ROWS, VR::US, PrimitiveValue::from(2u16));
    put(tags::COLUMNS, VR::US, PrimitiveValue::from(3u16));
    put(tags::SAMPLES_PER_PIXEL, VR::US, PrimitiveValue::from(1u16));
    put(
        tags::PHOTOMETRIC_INTERPRETATION,
        VR::CS,
        PrimitiveValue::from("MONOCHROME2"),
    );
    put(tags::BITS_ALLOCATED, VR::US, PrimitiveValue::from(8u16));
    put(tags::BITS_STORED, VR::US, PrimitiveValue::from(8u16));
    put(
        tags::PIXEL_REPRESENTATION,
        VR::US,
        PrimitiveValue::from(0u16),
    );
    obj.put(DataElement::new(
        tags::PIXEL_DATA,
        VR::OB,
        Value::PixelSequence(PixelFragmentSequence::new(vec![], vec![frame])),
    ));
    let file = obj
        .with_meta(FileMetaTableBuilder::new().transfer_syntax(uids::RLE_LOSSLESS))
        .unwrap();
    let path =
        std::env::temp_dir().join(format!("medxr-fuzz-rle-count-{}.dcm", std::process::id()));
    file.write_to_file(&path).unwrap();
    let e = open(&path, &LoadOptions::default()).expect_err("must not load");
    assert!(
        e.problem
            .ends_with("RLE frame 0 declares 4294967295 segments (at most 15 exist)"),
        "{}",
        e.problem
    );
    std::fs::remove_file(&path).unwrap();
}

/// Preamble, "DICM" and a file meta group (explicit little endian) naming `transfer_syntax`.
fn file_meta(transfer_syntax: &str) -> Vec<u8> {
    let mut uid = transfer_syntax.as_bytes().to_vec();
    if uid.len() % 2 == 1 {
        uid.push(0);
    }
    let mut ts = vec![0x02, 0x00, 0x10, 0x00, b'U', b'I'];
    ts.extend((uid.len() as u16).to_le_bytes());
    ts.extend(uid);
    let mut bytes = vec![0u8; 128];
    bytes.extend(b"DICM");
    bytes.extend([0x02, 0x00, 0x00, 0x00, b'U', b'L', 4, 0]);
    bytes.extend((ts.len() as u32).to_le_bytes());
    bytes.extend(ts);
    bytes
}

/// An explicit VR element (tag, VR, 4-byte length) declaring 0x7ffffff0 bytes of OB.
fn huge_ob_header(big_endian: bool) -> Vec<u8> {
    let word = |v: u16| {
        if big_endian {
            v.to_be_bytes()
        } else {
            v.to_le_bytes()
        }
    };
    let mut bytes = [word(0x0009), word(0x1010)].concat();
    bytes.extend([b'O', b'B', 0, 0]);
    bytes.extend(if big_endian {
        0x7fff_fff0u32.to_be_bytes()
    } else {
        0x7fff_fff0u32.to_le_bytes()
    });
    bytes
}

#[test]
fn group_two_element_in_a_big_endian_data_set_is_walked_as_the_parser_reads_it() {
    // Found by the dicom_series target: a big endian data set holding a copy of a group 0002
    // element. The length walker read it as little endian (as the meta group is), skipped 1 byte
    // where the parser skips 256, and missed the 2 GiB element the parser then zero-filled.
    let mut bytes = file_meta("1.2.840.10008.1.2.2");
    bytes.extend([0x00, 0x08, 0x00, 0x60, b'C', b'S', 0, 2, b'M', b'R']); // the data set starts
    bytes.extend([0x02, 0x00, 0x03, 0x00, b'U', b'I', 0x01, 0x00]); // big endian: 256 bytes of UI
    bytes.extend([b'1'; 256]);
    bytes.extend(huge_ob_header(true));
    bytes.extend([0u8; 64]);
    assert_refused(
        "be-group2.dcm",
        &bytes,
        "element (0009,1010) declares 2147483632 bytes but only 64 remain: the file is truncated or corrupt",
    );
}

#[test]
fn deflated_data_set_declaring_more_than_it_inflates_to_is_refused() {
    // The deflated transfer syntax hides the data set's lengths from a walk over the file: they
    // are checked against what the stream inflates to.
    use std::io::Write;
    let mut data_set = vec![0x08, 0x00, 0x60, 0x00, b'C', b'S', 2, 0, b'C', b'T'];
    data_set.extend(huge_ob_header(false));
    data_set.extend([0u8; 32]);
    let mut deflate =
        flate2::write::DeflateEncoder::new(Vec::new(), flate2::Compression::default());
    deflate.write_all(&data_set).unwrap();
    let mut bytes = file_meta("1.2.840.10008.1.2.1.99");
    bytes.extend(deflate.finish().unwrap());
    assert_refused(
        "deflated.dcm",
        &bytes,
        "element (0009,1010) declares 2147483632 bytes but only 32 remain: the file is truncated or corrupt",
    );
}

#[test]
fn file_meta_group_length_reaching_into_the_data_set_is_walked_as_the_parser_reads_it() {
    // Found by the dicom_series target: (0002,0000) declared more bytes than the meta elements
    // hold, so the parser went on reading data set elements as little endian meta elements while
    // the length walker had switched to the big endian data set, and the two parted ways.
    let mut bytes = file_meta("1.2.840.10008.1.2.2");
    let group_length = u32::from_le_bytes(bytes[140..144].try_into().unwrap()) + 10;
    bytes[140..144].copy_from_slice(&group_length.to_le_bytes());
    // Big endian (0008,0060) CS "MR"; read as little endian: (0800,6000) CS of 512 bytes.
    bytes.extend([0x00, 0x08, 0x00, 0x60, b'C', b'S', 0, 2, b'M', b'R']);
    bytes.extend([0u8; 64]);
    assert_refused(
        "meta-length.dcm",
        &bytes,
        "file meta element (0800,6000) declares 512 bytes but only 66 remain: the file is truncated or corrupt",
    );
}

/// `bytes` written to a file must be refused with one line naming the file and ending `ending`.
fn assert_refused(file_name: &str, bytes: &[u8], ending: &str) {
    let path = std::env::temp_dir().join(format!("medxr-fuzz-{}-{file_name}", std::process::id()));
    std::fs::write(&path, bytes).unwrap();
    let e = open(&path, &LoadOptions::default()).expect_err("must not load");
    assert_eq!(e.path, path);
    assert!(e.problem.ends_with(ending), "{}", e.problem);
    std::fs::remove_file(&path).unwrap();
}

#[test]
fn a_binary_number_shorter_than_its_vr_is_refused_before_the_parser_steps_past_it() {
    // Found by the dicom_seg target: a segment's (0062,0004) turned from US into UL with its
    // 2-byte length kept. The parser reads a UL's 4 bytes whatever the length says, so it went
    // on 2 bytes out of step and reserved 1.8 GB for the "element" it then found.
    let mut bytes = file_meta("1.2.840.10008.1.2.1");
    bytes.extend([0x08, 0x00, 0x60, 0x00, b'C', b'S', 2, 0, b'M', b'R']);
    bytes.extend([0x62, 0x00, 0x04, 0x00, b'U', b'L', 2, 0, 1, 0]);
    bytes.extend(huge_ob_header(false));
    bytes.extend([0u8; 64]);
    assert_refused(
        "short-ul.dcm",
        &bytes,
        "element (0062,0004) holds 2 bytes of 4-byte numbers: the file is corrupt",
    );
}

#[test]
fn an_undefined_length_item_left_open_in_a_defined_length_sequence_is_refused() {
    // The parser looks for the item's delimiter past the end of the sequence holding it and
    // reads what follows as the item's elements: the walk cannot follow that, so such a file
    // (never a valid one) is refused.
    let mut bytes = file_meta("1.2.840.10008.1.2.1");
    bytes.extend([0x08, 0x00, 0x60, 0x00, b'C', b'S', 2, 0, b'M', b'R']);
    // (0008,1115) SQ of 18 bytes: an item of undefined length holding one 2-byte CS, no delimiter.
    bytes.extend([0x08, 0x00, 0x15, 0x11, b'S', b'Q', 0, 0, 18, 0, 0, 0]);
    bytes.extend([0xfe, 0xff, 0x00, 0xe0, 0xff, 0xff, 0xff, 0xff]);
    bytes.extend([0x08, 0x00, 0x60, 0x00, b'C', b'S', 2, 0, b'C', b'T']);
    bytes.extend(huge_ob_header(false));
    bytes.extend([0u8; 64]);
    assert_refused(
        "open-item.dcm",
        &bytes,
        "a sequence or item of undefined length is not closed inside the value that holds it: the file is corrupt",
    );
}

#[test]
fn a_delimiter_declaring_a_length_is_refused() {
    // Found by the dicom_seg target: a sequence delimiter whose length field held 4 GB. The walk
    // took it as the end of its item; the parser read the length as a value to come and reserved
    // 4 GB for it.
    let mut bytes = file_meta("1.2.840.10008.1.2.1");
    bytes.extend([0x08, 0x00, 0x60, 0x00, b'C', b'S', 2, 0, b'M', b'R']);
    bytes.extend([
        0x08, 0x00, 0x15, 0x11, b'S', b'Q', 0, 0, 0xff, 0xff, 0xff, 0xff,
    ]);
    bytes.extend([0xfe, 0xff, 0x00, 0xe0, 0xff, 0xff, 0xff, 0xff]);
    bytes.extend([0xfe, 0xff, 0xdd, 0xe0, 0x00, 0x00, 0x00, 0xfb]);
    bytes.extend([0u8; 64]);
    assert_refused(
        "long-delimiter.dcm",
        &bytes,
        "a delimiter declares 4211081216 bytes (delimiters have none): the file is corrupt",
    );
}

#[test]
fn an_implicit_data_set_under_an_explicit_meta_with_a_huge_pixel_length_is_refused_unread() {
    // Found by the dicom_series target: the header scan of such a file parsed its whole data set,
    // pixel data and all, and reserved the 3.7 GB its pixel data declared. Rebuilt from pydicom's
    // SC_rgb_jpeg.dcm (implicit VRs under explicit VR JPEG baseline) cut at its pixel data.
    let fixture = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/jpeg/pydicom-SC_rgb_jpeg.dcm");
    let bytes = std::fs::read(fixture).unwrap();
    let pixel_data = bytes
        .windows(4)
        .rposition(|w| w == [0xE0, 0x7F, 0x10, 0x00])
        .expect("pixel data");
    let mut file = bytes[..pixel_data + 4].to_vec();
    file.extend(0xE000_0000u32.to_le_bytes());
    file.extend(vec![0u8; 20_000]);
    let path = std::env::temp_dir().join(format!("medxr-fuzz-huge-{}.dcm", std::process::id()));
    std::fs::write(&path, &file).unwrap();
    // The header scan reads up to the pixel data, as for every other file: the series is listed.
    let series = medxr_volume::dicom::scan(&path).expect("the header scan");
    assert_eq!(
        (series.len(), series[0].rows, series[0].columns),
        (1, 256, 256)
    );
    let e = open(&path, &LoadOptions::default()).expect_err("must not load");
    std::fs::remove_file(&path).unwrap();
    assert!(
        e.problem.contains("(7FE0,0010) declares 3758096384 bytes"),
        "{}",
        e.problem
    );
}
