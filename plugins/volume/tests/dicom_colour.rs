//! Colour and binary DICOM images, written here: RGB in both planar configurations, YCbCr
//! (full and 4:2:2), palette colour (plain and segmented tables), 1-bit segmentation frames, and
//! functional groups that outnumber the frames.

use dicom_core::value::PrimitiveValue;
use dicom_core::{DataElement, VR};
use dicom_dictionary_std::{tags, uids};
use dicom_object::InMemDicomObject;
use dicom_object::meta::FileMetaTableBuilder;
use medxr_volume::{LoadOptions, Volume, Voxels, open};
use std::path::{Path, PathBuf};

fn temp_file(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("medxr-dicom-colour-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

/// A secondary-capture image of `columns` x `rows` with the given image elements and pixels.
fn write_image(
    path: &Path,
    (columns, rows): (u16, u16),
    elements: Vec<(dicom_object::Tag, VR, PrimitiveValue)>,
    pixels: PrimitiveValue,
) {
    let mut obj = InMemDicomObject::new_empty();
    let mut put = |tag, vr, value: PrimitiveValue| {
        obj.put(DataElement::new(tag, vr, value));
    };
    put(
        tags::SOP_CLASS_UID,
        VR::UI,
        PrimitiveValue::from(uids::SECONDARY_CAPTURE_IMAGE_STORAGE),
    );
    put(
        tags::SOP_INSTANCE_UID,
        VR::UI,
        PrimitiveValue::from("1.2.826.0.1.3680043.2.1125.77.1"),
    );
    put(
        tags::SERIES_INSTANCE_UID,
        VR::UI,
        PrimitiveValue::from("1.2.826.0.1.3680043.2.1125.77"),
    );
    put(tags::MODALITY, VR::CS, PrimitiveValue::from("OT"));
    put(tags::ROWS, VR::US, PrimitiveValue::from(rows));
    put(tags::COLUMNS, VR::US, PrimitiveValue::from(columns));
    put(
        tags::PIXEL_REPRESENTATION,
        VR::US,
        PrimitiveValue::from(0u16),
    );
    for (tag, vr, value) in elements {
        put(tag, vr, value);
    }
    let vr = if matches!(pixels, PrimitiveValue::U16(_)) {
        VR::OW
    } else {
        VR::OB
    };
    put(tags::PIXEL_DATA, vr, pixels);
    obj.with_meta(FileMetaTableBuilder::new().transfer_syntax(uids::EXPLICIT_VR_LITTLE_ENDIAN))
        .unwrap()
        .write_to_file(path)
        .unwrap();
}

fn us(v: u16) -> PrimitiveValue {
    PrimitiveValue::from(v)
}

fn cs(v: &str) -> PrimitiveValue {
    PrimitiveValue::from(v)
}

/// The elements of an 8-bit, three-sample image.
fn colour_elements(photometric: &str, planar: u16) -> Vec<(dicom_object::Tag, VR, PrimitiveValue)> {
    vec![
        (tags::SAMPLES_PER_PIXEL, VR::US, us(3)),
        (tags::PHOTOMETRIC_INTERPRETATION, VR::CS, cs(photometric)),
        (tags::PLANAR_CONFIGURATION, VR::US, us(planar)),
        (tags::BITS_ALLOCATED, VR::US, us(8)),
        (tags::BITS_STORED, VR::US, us(8)),
        (tags::HIGH_BIT, VR::US, us(7)),
    ]
}

fn read(path: &Path) -> Volume {
    open(path, &LoadOptions::default()).unwrap()
}

/// The RGB of every voxel.
fn rgb(volume: &Volume) -> Vec<[u8; 3]> {
    let colour = volume.colour.as_ref().expect("a colour volume");
    (0..colour.voxel_count())
        .map(|v| {
            let [r, g, b, _] = colour.rgba8_at(v);
            [r, g, b]
        })
        .collect()
}

/// Red, green, blue and a grey, left to right then top to bottom.
const PIXELS: [[u8; 3]; 4] = [[255, 0, 0], [0, 255, 0], [0, 0, 255], [100, 100, 100]];

#[test]
fn rgb_reads_the_same_interleaved_or_one_plane_per_channel_with_its_luminance_as_scalar() {
    let interleaved = temp_file("rgb-interleaved.dcm");
    write_image(
        &interleaved,
        (2, 2),
        colour_elements("RGB", 0),
        PrimitiveValue::U8(PIXELS.concat().into()),
    );
    let planar = temp_file("rgb-planar.dcm");
    let planes: Vec<u8> = (0..3).flat_map(|c| PIXELS.map(|p| p[c])).collect();
    write_image(
        &planar,
        (2, 2),
        colour_elements("RGB", 1),
        PrimitiveValue::U8(planes.into()),
    );
    for path in [&interleaved, &planar] {
        let volume = read(path);
        assert_eq!(rgb(&volume), PIXELS, "{}", path.display());
        // BT.601 luma, rounded: 0.299 * 255, 0.587 * 255, 0.114 * 255, 100.
        assert_eq!(volume.voxels, Voxels::U8(vec![76, 150, 29, 100]));
        assert_eq!(volume.geometry.size, [2, 2, 1]);
        assert!(
            volume.description.ends_with("colour"),
            "{}",
            volume.description
        );
    }
}

/// Full-range BT.601 YCbCr of an RGB pixel, rounded (the inverse of what a reader applies).
fn ycbcr([r, g, b]: [u8; 3]) -> [u8; 3] {
    let (r, g, b) = (r as f64, g as f64, b as f64);
    let y = 0.299 * r + 0.587 * g + 0.114 * b;
    let cb = 128.0 + (b - y) / 1.772;
    let cr = 128.0 + (r - y) / 1.402;
    [y, cb, cr].map(|v| v.round().clamp(0.0, 255.0) as u8)
}

fn close(a: &[[u8; 3]], b: &[[u8; 3]], within: i16) -> bool {
    a.iter()
        .flatten()
        .zip(b.iter().flatten())
        .all(|(x, y)| (*x as i16 - *y as i16).abs() <= within)
}

#[test]
fn uncompressed_ycbcr_full_and_422_are_converted_to_rgb() {
    let full = temp_file("ybr-full.dcm");
    let samples: Vec<u8> = PIXELS.iter().flat_map(|&p| ycbcr(p)).collect();
    write_image(
        &full,
        (2, 2),
        colour_elements("YBR_FULL", 0),
        PrimitiveValue::U8(samples.into()),
    );
    let got = rgb(&read(&full));
    assert!(close(&got, &PIXELS, 2), "{got:?}");

    // 4:2:2 shares one chroma pair between the two pixels of a row: rows of one colour each.
    let rows = [[200, 30, 30], [20, 60, 220]];
    let subsampled = temp_file("ybr-422.dcm");
    let samples: Vec<u8> = rows
        .iter()
        .flat_map(|&p| {
            let [y, cb, cr] = ycbcr(p);
            [y, y, cb, cr]
        })
        .collect();
    write_image(
        &subsampled,
        (2, 2),
        colour_elements("YBR_FULL_422", 0),
        PrimitiveValue::U8(samples.into()),
    );
    let got = rgb(&read(&subsampled));
    let expected = [rows[0], rows[0], rows[1], rows[1]];
    assert!(close(&got, &expected, 2), "{got:?}");
}

/// Elements of an 8-bit palette image whose tables are `red`, `green`, `blue` (16-bit entries,
/// the first mapped to stored value `first`), each given plainly or (tag, data) segmented.
fn palette_elements(
    entries: u16,
    first: u16,
    tables: [(dicom_object::Tag, Vec<u16>); 3],
) -> Vec<(dicom_object::Tag, VR, PrimitiveValue)> {
    let mut elements = vec![
        (tags::SAMPLES_PER_PIXEL, VR::US, us(1)),
        (
            tags::PHOTOMETRIC_INTERPRETATION,
            VR::CS,
            cs("PALETTE COLOR"),
        ),
        (tags::BITS_ALLOCATED, VR::US, us(8)),
        (tags::BITS_STORED, VR::US, us(8)),
        (tags::HIGH_BIT, VR::US, us(7)),
    ];
    let descriptors = [
        tags::RED_PALETTE_COLOR_LOOKUP_TABLE_DESCRIPTOR,
        tags::GREEN_PALETTE_COLOR_LOOKUP_TABLE_DESCRIPTOR,
        tags::BLUE_PALETTE_COLOR_LOOKUP_TABLE_DESCRIPTOR,
    ];
    for (descriptor, (tag, data)) in descriptors.into_iter().zip(tables) {
        elements.push((
            descriptor,
            VR::US,
            PrimitiveValue::U16(vec![entries, first, 16].into()),
        ));
        elements.push((tag, VR::OW, PrimitiveValue::U16(data.into())));
    }
    elements
}

#[test]
fn palette_colour_maps_through_its_tables_as_gdcm_does() {
    // Four entries from stored value 10; values below take the first, above the last. 8-bit
    // pixels keep the high byte of 16-bit entries, as GDCM (SimpleITK) gives them.
    let path = temp_file("palette.dcm");
    let red = vec![0x0000, 0xff00, 0x8000, 0x1000];
    let green = vec![0x0100, 0x0200, 0x0300, 0x0400];
    let blue = vec![0xffff, 0x0000, 0xffff, 0x0000];
    write_image(
        &path,
        (2, 2),
        palette_elements(
            4,
            10,
            [
                (tags::RED_PALETTE_COLOR_LOOKUP_TABLE_DATA, red),
                (tags::GREEN_PALETTE_COLOR_LOOKUP_TABLE_DATA, green),
                (tags::BLUE_PALETTE_COLOR_LOOKUP_TABLE_DATA, blue),
            ],
        ),
        PrimitiveValue::U8(vec![3, 11, 12, 200].into()),
    );
    let volume = read(&path);
    let colour = volume.colour.as_ref().unwrap();
    assert_eq!(
        colour.samples,
        Voxels::U8(vec![0, 1, 255, 255, 2, 0, 128, 3, 255, 16, 4, 0])
    );
}

#[test]
fn segmented_palette_tables_expand_their_discrete_linear_and_indirect_segments() {
    // Red: discrete [0, 0x1000], then linear to 0x4000 over 3 entries. Green: the same first
    // segment, then an indirect one that runs the linear segment it holds at word 8. Blue: one
    // discrete run.
    let path = temp_file("segmented.dcm");
    let red = vec![0, 2, 0, 0x1000, 1, 3, 0x4000];
    let green = vec![0, 2, 0, 0x1000, 2, 1, 8, 0, 1, 3, 0x4000];
    let blue = vec![0, 5, 0x5000, 0x6000, 0x7000, 0x8000, 0x9000];
    write_image(
        &path,
        (5, 1),
        palette_elements(
            5,
            0,
            [
                (tags::SEGMENTED_RED_PALETTE_COLOR_LOOKUP_TABLE_DATA, red),
                (tags::SEGMENTED_GREEN_PALETTE_COLOR_LOOKUP_TABLE_DATA, green),
                (tags::SEGMENTED_BLUE_PALETTE_COLOR_LOOKUP_TABLE_DATA, blue),
            ],
        ),
        PrimitiveValue::U8(vec![0, 1, 2, 3, 4].into()),
    );
    let volume = read(&path);
    let samples = &volume.colour.as_ref().unwrap().samples;
    // 8-bit pixels: the entries' high bytes.
    let expected: Vec<u8> = (0..5u8)
        .flat_map(|n| [0x10 * n, 0x10 * n, 0x50 + 0x10 * n])
        .collect();
    assert_eq!(samples, &Voxels::U8(expected));
}

#[test]
fn one_bit_frames_are_unpacked_without_padding_between_frames() {
    // Two 3x3 frames: 18 bits, the second frame starting inside the second byte.
    let path = temp_file("binary.dcm");
    let bits: Vec<u8> = vec![1, 0, 0, 0, 1, 0, 0, 0, 1, 0, 1, 1, 1, 0, 0, 0, 0, 1];
    let mut packed = vec![0u8; 3];
    for (n, &b) in bits.iter().enumerate() {
        packed[n / 8] |= b << (n % 8);
    }
    packed.push(0);
    write_image(
        &path,
        (3, 3),
        vec![
            (tags::SAMPLES_PER_PIXEL, VR::US, us(1)),
            (tags::PHOTOMETRIC_INTERPRETATION, VR::CS, cs("MONOCHROME2")),
            (tags::BITS_ALLOCATED, VR::US, us(1)),
            (tags::BITS_STORED, VR::US, us(1)),
            (tags::HIGH_BIT, VR::US, us(0)),
            (tags::NUMBER_OF_FRAMES, VR::IS, cs("2")),
        ],
        PrimitiveValue::U8(packed.into()),
    );
    let volume = read(&path);
    assert_eq!(volume.geometry.size, [3, 3, 2]);
    assert_eq!(volume.voxels, Voxels::U8(bits));
}

#[test]
fn functional_groups_beyond_the_frames_are_read_with_a_warning() {
    // One frame, three per-frame groups (as pydicom's liver_1frame.dcm has): the first places it.
    let path = temp_file("extra-groups.dcm");
    let group = |z: f64| {
        let position = InMemDicomObject::from_element_iter([DataElement::new(
            tags::IMAGE_POSITION_PATIENT,
            VR::DS,
            PrimitiveValue::Strs(vec!["1".to_string(), "2".to_string(), z.to_string()].into()),
        )]);
        InMemDicomObject::from_element_iter([DataElement::new(
            tags::PLANE_POSITION_SEQUENCE,
            VR::SQ,
            dicom_core::value::DataSetSequence::from(vec![position]),
        )])
    };
    write_image(
        &path,
        (2, 1),
        vec![
            (tags::SAMPLES_PER_PIXEL, VR::US, us(1)),
            (tags::PHOTOMETRIC_INTERPRETATION, VR::CS, cs("MONOCHROME2")),
            (tags::BITS_ALLOCATED, VR::US, us(8)),
            (tags::BITS_STORED, VR::US, us(8)),
            (tags::HIGH_BIT, VR::US, us(7)),
            (tags::NUMBER_OF_FRAMES, VR::IS, cs("1")),
        ],
        PrimitiveValue::U8(vec![7, 9].into()),
    );
    // The sequence is added after writing the plain elements, through the object API.
    let mut obj = dicom_object::open_file(&path).unwrap();
    obj.put(DataElement::new(
        tags::PER_FRAME_FUNCTIONAL_GROUPS_SEQUENCE,
        VR::SQ,
        dicom_core::value::DataSetSequence::from(vec![group(-5.0), group(-4.0), group(-3.0)]),
    ));
    obj.write_to_file(&path).unwrap();
    let loaded = medxr_volume::load(&path, &LoadOptions::default()).unwrap();
    assert_eq!(loaded.volume.voxels, Voxels::U8(vec![7, 9]));
    assert_eq!(loaded.volume.geometry.origin.z, -5.0);
    assert!(
        loaded
            .warnings
            .iter()
            .any(|w| w
                == "3 per-frame functional groups for 1 frames: the first describe the frames"),
        "{:?}",
        loaded.warnings
    );
}
