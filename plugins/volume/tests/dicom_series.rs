//! DICOM series assembly: synthetic series written here (always run) and the shared real data
//! (skipped, saying why, when absent).

use dicom_core::value::PrimitiveValue;
use dicom_core::{DataElement, VR};
use dicom_dictionary_std::{tags, uids};
use dicom_object::InMemDicomObject;
use dicom_object::meta::FileMetaTableBuilder;
use glam::{DMat3, DVec3};
use medxr_volume::{LoadOptions, Voxels, load, open};
use std::path::{Path, PathBuf};

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("medxr-dicom-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// One CT slice: 3 columns x 2 rows, value = `base + i + 10 j` stored in 12 of 16 bits, with
/// junk in the top 4 bits (they may hold overlays) that a reader must ignore.
struct Slice {
    series: &'static str,
    position: DVec3,
    orientation: [f64; 6],
    instance: i32,
    base: i16,
}

fn ds(values: &[f64]) -> PrimitiveValue {
    PrimitiveValue::Strs(values.iter().map(|v| format!("{v}")).collect())
}

fn write_slice(path: &Path, s: &Slice) {
    let sop_uid = format!(
        "1.2.826.0.1.3680043.2.1125.{}.{}",
        s.instance,
        s.base as i32 + 2000
    );
    let mut obj = InMemDicomObject::new_empty();
    let mut put = |tag, vr, value: PrimitiveValue| {
        obj.put(DataElement::new(tag, vr, value));
    };
    put(
        tags::SOP_CLASS_UID,
        VR::UI,
        PrimitiveValue::from(uids::CT_IMAGE_STORAGE),
    );
    put(
        tags::SOP_INSTANCE_UID,
        VR::UI,
        PrimitiveValue::from(sop_uid.as_str()),
    );
    put(tags::MODALITY, VR::CS, PrimitiveValue::from("CT"));
    put(tags::PATIENT_NAME, VR::PN, PrimitiveValue::from("Doe^Jane"));
    put(
        tags::SERIES_INSTANCE_UID,
        VR::UI,
        PrimitiveValue::from(s.series),
    );
    put(
        tags::INSTANCE_NUMBER,
        VR::IS,
        PrimitiveValue::from(s.instance.to_string().as_str()),
    );
    put(
        tags::IMAGE_POSITION_PATIENT,
        VR::DS,
        ds(&s.position.to_array()),
    );
    put(tags::IMAGE_ORIENTATION_PATIENT, VR::DS, ds(&s.orientation));
    put(tags::PIXEL_SPACING, VR::DS, ds(&[0.7, 0.5])); // rows 0.7 mm apart, columns 0.5 mm apart
    put(tags::ROWS, VR::US, PrimitiveValue::from(2u16));
    put(tags::COLUMNS, VR::US, PrimitiveValue::from(3u16));
    put(tags::SAMPLES_PER_PIXEL, VR::US, PrimitiveValue::from(1u16));
    put(
        tags::PHOTOMETRIC_INTERPRETATION,
        VR::CS,
        PrimitiveValue::from("MONOCHROME2"),
    );
    put(tags::BITS_ALLOCATED, VR::US, PrimitiveValue::from(16u16));
    put(tags::BITS_STORED, VR::US, PrimitiveValue::from(12u16));
    put(tags::HIGH_BIT, VR::US, PrimitiveValue::from(11u16));
    put(
        tags::PIXEL_REPRESENTATION,
        VR::US,
        PrimitiveValue::from(1u16),
    );
    put(tags::RESCALE_INTERCEPT, VR::DS, ds(&[-1024.0]));
    put(tags::RESCALE_SLOPE, VR::DS, ds(&[1.0]));
    let pixels: Vec<u16> = (0..6)
        .map(|n| {
            let v = s.base + (n % 3) as i16 + 10 * (n / 3) as i16;
            ((v as u16) & 0x0fff) | 0xa000
        })
        .collect();
    put(tags::PIXEL_DATA, VR::OW, PrimitiveValue::U16(pixels.into()));
    let file = obj
        .with_meta(FileMetaTableBuilder::new().transfer_syntax(uids::EXPLICIT_VR_LITTLE_ENDIAN))
        .unwrap();
    file.write_to_file(path).unwrap();
}

const AXIAL: [f64; 6] = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0];

/// One axial slice at the origin, alone in its series.
fn write_single_slice(path: &Path) {
    write_slice(
        path,
        &Slice {
            series: "8.8",
            position: DVec3::ZERO,
            orientation: AXIAL,
            instance: 1,
            base: 0,
        },
    );
}

fn axial_stack(dir: &Path, series: &'static str, zs: &[f64]) {
    std::fs::create_dir_all(dir).unwrap();
    for (n, &z) in zs.iter().enumerate() {
        let s = Slice {
            series,
            position: DVec3::new(-10.0, 20.0, z),
            orientation: AXIAL,
            instance: n as i32 + 1,
            base: -50 + 100 * n as i16,
        };
        write_slice(&dir.join(format!("slice{n}.dcm")), &s);
    }
}

#[test]
fn oblique_series_is_sorted_along_its_normal_not_by_file_name_or_instance() {
    let dir = temp_dir("oblique");
    // Rows run along (L+P)/sqrt2, columns along S: a sagittal-oblique stack whose normal is
    // (L+P)/sqrt2 x S = (P-L)/sqrt2... computed below; slices 2.5 mm apart along it.
    let h = std::f64::consts::FRAC_1_SQRT_2;
    let orientation = [h, h, 0.0, 0.0, 0.0, -1.0];
    let normal = DVec3::new(h, h, 0.0).cross(DVec3::new(0.0, 0.0, -1.0));
    let origin = DVec3::new(5.0, -7.0, 30.0);
    // Files named and numbered in reverse of their position.
    for k in 0..4 {
        let s = Slice {
            series: "1.2.3.4",
            position: origin + normal * (2.5 * k as f64),
            orientation,
            instance: 4 - k,
            base: 100 * k as i16 - 150,
        };
        write_slice(&dir.join(format!("{}.dcm", 9 - k)), &s);
    }
    std::fs::write(dir.join("notes.txt"), "not DICOM").unwrap();
    let loaded = load(&dir, &LoadOptions::default()).unwrap();
    let v = &loaded.volume;
    assert_eq!(v.geometry.size, [3, 2, 4]);
    assert!(
        (v.geometry.spacing - DVec3::new(0.5, 0.7, 2.5))
            .abs()
            .max_element()
            < 1e-9
    );
    assert!((v.geometry.origin - origin).abs().max_element() < 1e-9);
    let expected = DMat3::from_cols(DVec3::new(h, h, 0.0), DVec3::new(0.0, 0.0, -1.0), normal);
    assert!(
        (v.geometry.direction - expected)
            .to_cols_array()
            .iter()
            .all(|e| e.abs() < 1e-9)
    );
    // Value = base + i + 10 j, base -150 + 100 k in true slice order, then rescaled by -1024;
    // the junk above bit 11 is gone and negative stored values are sign-extended.
    for k in 0..4 {
        assert_eq!(
            v.value(2, 1, k),
            (100 * k as i32 - 150 + 2 + 10) as f64 - 1024.0,
            "slice {k}"
        );
    }
    assert!(matches!(v.voxels, Voxels::I16(_)));
    assert_eq!(loaded.series.len(), 1);
    assert!(
        !v.description.contains("Doe"),
        "patient name leaked into {:?}",
        v.description
    );
    assert_eq!(loaded.patient.unwrap().name, "Doe^Jane");
}

#[test]
fn several_series_are_listed_and_chosen_by_uid() {
    let dir = temp_dir("two");
    axial_stack(&dir.join("a"), "1.1", &[0.0, 2.0, 4.0]);
    axial_stack(&dir.join("b"), "2.2", &[10.0, 13.0]);
    let loaded = load(&dir, &LoadOptions::default()).unwrap();
    let ids: Vec<_> = loaded
        .series
        .iter()
        .map(|s| (s.id.as_str(), s.slices))
        .collect();
    assert_eq!(ids, [("1.1", 3), ("2.2", 2)]);
    assert_eq!(
        loaded.chosen_series.as_deref(),
        Some("1.1"),
        "the largest series by default"
    );
    let b = open(
        &dir,
        &LoadOptions {
            series: Some("2.2".into()),
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(b.geometry.size[2], 2);
    assert!((b.geometry.spacing.z - 3.0).abs() < 1e-9);
    let e = open(
        &dir,
        &LoadOptions {
            series: Some("9.9".into()),
            ..Default::default()
        },
    )
    .unwrap_err();
    assert!(
        e.to_string()
            .contains("no series \"9.9\" here; found 1.1, 2.2"),
        "{e}"
    );
}

fn dir_with(name: &str, positions: &[DVec3]) -> PathBuf {
    let dir = temp_dir(name);
    for (n, &position) in positions.iter().enumerate() {
        let s = Slice {
            series: "5.5",
            position,
            orientation: AXIAL,
            instance: n as i32,
            base: n as i16,
        };
        write_slice(&dir.join(format!("{n}.dcm")), &s);
    }
    dir
}

#[test]
fn inconsistent_stacks_are_refused_with_the_reason() {
    let z = |z: f64| DVec3::new(0.0, 0.0, z);
    let e = open(
        &dir_with("dup", &[z(0.0), z(1.0), z(1.0)]),
        &LoadOptions::default(),
    )
    .unwrap_err();
    assert!(
        e.to_string()
            .contains("two slices share the position [0.0, 0.0, 1.0]"),
        "{e}"
    );
    let e = open(
        &dir_with("gap", &[z(0.0), z(2.0), z(5.0), z(7.0)]),
        &LoadOptions::default(),
    )
    .unwrap_err();
    assert!(
        e.to_string().contains(
            "a gap of 3.000 mm after slice 1 where the typical spacing is 2.000 mm (too irregular"
        ),
        "{e}"
    );
    // A scout filed 200 mm away from a 2 mm stack is not 99 missing slices.
    let e = open(
        &dir_with("scout", &[z(-200.0), z(0.0), z(2.0), z(4.0)]),
        &LoadOptions::default(),
    )
    .unwrap_err();
    assert!(
        e.to_string().contains("a gap of 200.000 mm after slice 0"),
        "{e}"
    );
    // Jitter well under a pixel is what SimpleITK tolerates: stacked, with a warning.
    let jitter = [z(0.0), z(2.01), z(3.99), z(6.0)];
    let loaded = load(&dir_with("jitter", &jitter), &LoadOptions::default()).unwrap();
    assert!((loaded.volume.geometry.spacing.z - 2.0).abs() < 1e-9);
    assert!(
        loaded.warnings[0].starts_with("slice spacing varies by up to 0.020 mm around 2.0000 mm"),
        "{:?}",
        loaded.warnings
    );
}

/// An axial CT plane of `columns` x `rows` 1 mm pixels at `position`, int16 values `pixels`.
fn write_plane(
    path: &Path,
    position: DVec3,
    (columns, rows): (u16, u16),
    pixels: Vec<i16>,
    instance: usize,
) {
    let mut obj = InMemDicomObject::new_empty();
    let mut put = |tag, vr, value: PrimitiveValue| {
        obj.put(DataElement::new(tag, vr, value));
    };
    let text = |v: &str| PrimitiveValue::from(v);
    put(tags::SOP_CLASS_UID, VR::UI, text(uids::CT_IMAGE_STORAGE));
    let uid = format!("1.2.826.0.1.3680043.2.1125.66.{instance}");
    put(tags::SOP_INSTANCE_UID, VR::UI, text(&uid));
    put(
        tags::SERIES_INSTANCE_UID,
        VR::UI,
        text("1.2.826.0.1.3680043.2.1125.66"),
    );
    put(tags::MODALITY, VR::CS, text("CT"));
    put(tags::INSTANCE_NUMBER, VR::IS, text(&instance.to_string()));
    put(
        tags::IMAGE_POSITION_PATIENT,
        VR::DS,
        ds(&position.to_array()),
    );
    put(tags::IMAGE_ORIENTATION_PATIENT, VR::DS, ds(&AXIAL));
    put(tags::PIXEL_SPACING, VR::DS, ds(&[1.0, 1.0]));
    put(tags::ROWS, VR::US, PrimitiveValue::from(rows));
    put(tags::COLUMNS, VR::US, PrimitiveValue::from(columns));
    put(tags::SAMPLES_PER_PIXEL, VR::US, PrimitiveValue::from(1u16));
    put(
        tags::PHOTOMETRIC_INTERPRETATION,
        VR::CS,
        text("MONOCHROME2"),
    );
    put(tags::BITS_ALLOCATED, VR::US, PrimitiveValue::from(16u16));
    put(tags::BITS_STORED, VR::US, PrimitiveValue::from(16u16));
    put(tags::HIGH_BIT, VR::US, PrimitiveValue::from(15u16));
    put(
        tags::PIXEL_REPRESENTATION,
        VR::US,
        PrimitiveValue::from(1u16),
    );
    let words: Vec<u16> = pixels.iter().map(|&v| v as u16).collect();
    put(tags::PIXEL_DATA, VR::OW, PrimitiveValue::U16(words.into()));
    obj.with_meta(FileMetaTableBuilder::new().transfer_syntax(uids::EXPLICIT_VR_LITTLE_ENDIAN))
        .unwrap()
        .write_to_file(path)
        .unwrap();
}

#[test]
fn a_gantry_tilted_stack_is_regularised_onto_the_volume_it_was_sampled_from() {
    // A known volume, f = 2x + 3y + 5z (LPS mm), sampled by a stack tilted 14 degrees: each
    // 2 mm slice 0.5 mm further posterior. Linear in every direction, so the bilinear
    // regularisation gives it back to the stored integers' rounding.
    let f = |p: DVec3| 2.0 * p.x + 3.0 * p.y + 5.0 * p.z;
    let (columns, rows, slices) = (20usize, 16usize, 6usize);
    let dir = temp_dir("tilt");
    let position = |k: usize| DVec3::new(-10.0, -8.0 + 0.5 * k as f64, 2.0 * k as f64);
    for k in 0..slices {
        let pixels = (0..rows * columns)
            .map(|n| {
                let p = position(k) + DVec3::new((n % columns) as f64, (n / columns) as f64, 0.0);
                f(p).round() as i16
            })
            .collect();
        write_plane(
            &dir.join(format!("{k}.dcm")),
            position(k),
            (columns as u16, rows as u16),
            pixels,
            k + 1,
        );
    }
    let loaded = load(&dir, &LoadOptions::default()).unwrap();
    assert!(
        loaded.warnings.iter().any(|w| w.starts_with(
            "gantry tilt of 14.04 degrees (2.50 mm drift across the stack): resampled onto a regular 20x19 grid"
        )),
        "{:?}",
        loaded.warnings
    );
    let volume = &loaded.volume;
    let g = &volume.geometry;
    assert_eq!(g.size, [20, 19, 6]);
    assert_eq!(g.spacing, DVec3::new(1.0, 1.0, 2.0));
    assert_eq!(g.origin, position(0));
    assert_eq!(g.direction, DMat3::IDENTITY);
    let (mut inside, mut fill) = (0, 0);
    for k in 0..slices {
        for j in 0..19 {
            for i in 0..20 {
                let p = g.index_to_lps(DVec3::new(i as f64, j as f64, k as f64));
                let covered = p.y >= position(k).y - 1e-9 && p.y <= position(k).y + 15.0 + 1e-9;
                let value = volume.value(i, j, k);
                if covered {
                    inside += 1;
                    assert!(
                        (value - f(p)).abs() <= 1.0,
                        "({i}, {j}, {k}) at {p}: {value} vs {}",
                        f(p)
                    );
                } else {
                    fill += 1;
                    // Outside a slice: the volume's lowest value.
                    assert_eq!(value, f(position(0)).round(), "({i}, {j}, {k})");
                }
            }
        }
    }
    // Whole-millimetre rows of the grid inside each slice: 16 for the even slices, 15 for the
    // odd ones (shifted half a row).
    assert_eq!(inside, 20 * (3 * 16 + 3 * 15));
    assert_eq!(fill, 20 * 19 * 6 - inside);
}

#[test]
fn missing_slices_are_resampled_with_a_warning() {
    // Slices at 0, 2, 6, 8 mm: the one at 4 mm is missing. Slice n holds base n (value n + i + 10 j).
    let z = |z: f64| DVec3::new(0.0, 0.0, z);
    let loaded = load(
        &dir_with("missing", &[z(0.0), z(2.0), z(6.0), z(8.0)]),
        &LoadOptions::default(),
    )
    .unwrap();
    let v = &loaded.volume;
    assert_eq!(v.geometry.size, [3, 2, 5]);
    assert!((v.geometry.spacing.z - 2.0).abs() < 1e-12);
    assert_eq!(
        loaded.warnings,
        [
            "slices missing (1 after slice 1): resampled to 5 slices 2.0000 mm apart by linear interpolation between neighbours"
        ]
    );
    // Stored bases 0, 1, (1+2)/2 rounded, 2, 3 at (i, j) = (0, 0); HU = stored - 1024.
    let column: Vec<f64> = (0..5).map(|k| v.value(0, 0, k) + 1024.0).collect();
    assert_eq!(column, [0.0, 1.0, 2.0, 2.0, 3.0]);
}

#[test]
fn a_single_image_is_a_one_slice_volume_and_junk_is_refused_by_name() {
    let dir = temp_dir("single");
    let path = dir.join("one.dcm");
    write_slice(
        &path,
        &Slice {
            series: "7.7",
            position: DVec3::ZERO,
            orientation: AXIAL,
            instance: 1,
            base: 0,
        },
    );
    let v = open(&path, &LoadOptions::default()).unwrap();
    assert_eq!(v.geometry.size, [3, 2, 1]);
    let junk = dir.join("junk.dcm");
    let mut bytes = std::fs::read(&path).unwrap();
    bytes.truncate(bytes.len() - 5);
    std::fs::write(&junk, &bytes).unwrap();
    let e = open(&junk, &LoadOptions::default()).unwrap_err();
    assert_eq!(e.path, junk);
    assert!(
        e.to_string()
            .contains("junk.dcm: element (7FE0,0010) declares 12 bytes but only 7 remain"),
        "{e}"
    );
}

use medxr_volume::shared_data as shared;

#[test]
fn a_single_slice_is_as_deep_as_its_spacing_between_slices_else_1_mm_as_in_simpleitk() {
    let Some(dir) = shared("dicom-syntaxes") else {
        return;
    };
    // MR_small has SliceThickness 0.8 and no SpacingBetweenSlices: SimpleITK 2.5 gives 1 mm.
    let vol = open(&dir.join("MR_small.dcm"), &LoadOptions::default()).unwrap();
    assert_eq!(vol.geometry.size, [64, 64, 1]);
    assert_eq!(vol.geometry.spacing, DVec3::new(0.3125, 0.3125, 1.0));
}

#[test]
fn every_transfer_syntax_decodes_to_the_uncompressed_pixels() {
    let Some(dir) = shared("dicom-syntaxes") else {
        return;
    };
    let reference = open(&dir.join("MR_small.dcm"), &LoadOptions::default()).unwrap();
    for name in [
        "MR_small_RLE",
        "MR_small_bigendian",
        "MR_small_expb",
        "MR_small_implicit",
        "MR_small_jp2klossless",
        "MR_small_jpeg_ls_lossless",
    ] {
        let v = open(&dir.join(format!("{name}.dcm")), &LoadOptions::default()).unwrap();
        assert_eq!(v.voxels, reference.voxels, "{name}");
        assert_eq!(v.geometry, reference.geometry, "{name}");
    }
    // Deflate, JPEG 2000 and JPEG-LS near-lossless images have no uncompressed twin here: they
    // must decode to plausible images of their declared size.
    for (name, size) in [
        ("image_dfl", [512, 512, 1]),
        ("JPEG2000", [256, 1024, 1]),
        ("JPEGLSNearLossless_16", [10, 50, 1]),
    ] {
        let v = open(&dir.join(format!("{name}.dcm")), &LoadOptions::default()).unwrap();
        assert_eq!(v.geometry.size, size, "{name}");
        let s = v.stats();
        assert!(s.max > s.min, "{name} decoded to a constant image");
    }
    // A colour JPEG 2000 (YBR_RCT) decodes to the RGB samples SimpleITK 2.5 reads: their sums per
    // channel over the 640x480 image.
    let colour = open(&dir.join("examples_jpeg2k.dcm"), &LoadOptions::default()).unwrap();
    assert_eq!(colour.geometry.size, [640, 480, 1]);
    let samples = &colour.colour.as_ref().expect("colour").samples;
    let sums: Vec<f64> = (0..3)
        .map(|c| {
            (c..samples.len())
                .step_by(3)
                .map(|n| samples.stored(n))
                .sum()
        })
        .collect();
    assert_eq!(sums, [12402304.0, 10599055.0, 8820377.0]);
}

#[test]
fn every_multiframe_encoding_decodes_to_the_same_frames() {
    let Some(dir) = shared("dicom-multiframe") else {
        return;
    };
    let reference = open(&dir.join("emri_small.dcm"), &LoadOptions::default()).unwrap();
    assert_eq!(reference.geometry.size, [64, 64, 10]);
    for name in [
        "emri_small_RLE",
        "emri_small_big_endian",
        "emri_small_jpeg_2k_lossless",
        "emri_small_jpeg_ls_lossless",
    ] {
        let v = open(&dir.join(format!("{name}.dcm")), &LoadOptions::default()).unwrap();
        assert_eq!(v.voxels, reference.voxels, "{name}");
    }
    // Enhanced CT: positions from the per-frame functional groups.
    let ct = open(&dir.join("eCT_Supplemental.dcm"), &LoadOptions::default()).unwrap();
    assert_eq!(ct.geometry.size, [512, 512, 2]);
    assert!(
        (ct.geometry.spacing.z - 10.0).abs() < 1e-6,
        "{}",
        ct.geometry.spacing
    );
}

#[test]
fn every_malformed_file_gives_a_clear_error_naming_it() {
    let Some(dir) = shared("malformed") else {
        return;
    };
    let expectations = [
        (
            "MR_truncated.dcm",
            "element (7FE0,0010) declares 8192 bytes but only",
        ),
        ("badVR.dcm", "NumberOfFrames"),
        (
            "emri_small_jpeg_2k_lossless_too_short.dcm",
            "file is truncated: the compressed pixel data has no sequence delimiter",
        ),
        (
            "meta_missing_tsyntax.dcm",
            "Missing data element `TransferSyntax`",
        ),
        ("no_meta.dcm", "not a volume medxr reads"),
        ("rtplan_truncated.dcm", "the file is truncated or corrupt"),
    ];
    for (name, problem) in expectations {
        // As the command line prints it: the error and its causes on one line.
        let e = String::from(open(&dir.join(name), &LoadOptions::default()).unwrap_err());
        assert!(e.contains(name) && e.contains(problem), "{name}: {e}");
        assert_eq!(e.lines().count(), 1, "{e}");
    }
    // The decoder's own error is kept as the cause, not flattened into the message.
    let e = open(&dir.join("badVR.dcm"), &LoadOptions::default()).unwrap_err();
    assert!(e.to_string().ends_with("cannot decode pixel data"), "{e}");
    let cause = std::error::Error::source(&e).expect("the decoder's error");
    assert!(cause.to_string().contains("NumberOfFrames"), "{cause}");
}

#[test]
fn dicomdir_variants_list_the_same_studies() {
    let Some(dir) = shared("dicom-small-series/dicomdirtests") else {
        return;
    };
    let reference = load(&dir.join("DICOMDIR"), &LoadOptions::default()).unwrap();
    assert_eq!(reference.series.len(), 24);
    for name in [
        "DICOMDIR-bigEnd",
        "DICOMDIR-implicit",
        "DICOMDIR-nopatient",
        "DICOMDIR-reordered",
    ] {
        let l = load(&dir.join(name), &LoadOptions::default()).unwrap();
        assert_eq!(l.series, reference.series, "{name}");
        assert_eq!(l.volume.voxels, reference.volume.voxels, "{name}");
    }
    let e = open(&dir.join("DICOMDIR-empty.dcm"), &LoadOptions::default()).unwrap_err();
    assert!(e.to_string().contains("no DICOM images found"), "{e}");
}

#[test]
fn rt_dose_grid_is_placed_by_its_frame_offsets_in_gray() {
    let Some(path) = shared("rt/rtdose.dcm") else {
        return;
    };
    // pydicom: IPP (189.43125, 199.43125, -761.87), 10 mm pixels, GridFrameOffsetVector 0..70 by 5,
    // DoseGridScaling 1e-6, maximum 1.254 Gy, frame 3 row 4 column 5 = 1.026 Gy.
    let v = open(&path, &LoadOptions::default()).unwrap();
    assert_eq!(v.geometry.size, [10, 10, 15]);
    assert!(
        (v.geometry.spacing - DVec3::new(10.0, 10.0, 5.0))
            .abs()
            .max_element()
            < 1e-9
    );
    assert!(
        (v.geometry.origin - DVec3::new(189.43125, 199.43125, -761.87))
            .abs()
            .max_element()
            < 1e-9
    );
    assert!((v.stats().max - 1.254).abs() < 1e-9);
    assert!((v.value(5, 4, 3) - 1.026).abs() < 1e-9);
}

#[test]
fn absurd_declared_sizes_are_refused_before_allocating() {
    let dir = temp_dir("absurd");
    let path = dir.join("huge.dcm");
    write_single_slice(&path);
    let mut bytes = std::fs::read(&path).unwrap();
    // Rows 2 -> 60000 and Columns 3 -> 60000: 7.2 GB declared, 12 bytes present.
    for (element, old) in [(0x10u8, 2u16), (0x11, 3)] {
        let pattern = [0x28, 0x00, element, 0x00, b'U', b'S', 2, 0, old as u8, 0];
        let at = bytes
            .windows(pattern.len())
            .position(|w| w == pattern)
            .unwrap();
        bytes[at + 8..at + 10].copy_from_slice(&60000u16.to_le_bytes());
    }
    std::fs::write(&path, &bytes).unwrap();
    let e = open(&path, &LoadOptions::default()).unwrap_err();
    assert!(
        e.to_string()
            .contains("the header declares 7200000000 bytes of pixel data but the file has"),
        "{e}"
    );
}

#[test]
fn rt_structure_set_rois_contours_and_rasterised_masks() {
    use medxr_volume::rt::{ContourKind, read_structure_set};
    let Some(path) = shared("rt/rtstruct.dcm") else {
        return;
    };
    // pydicom: ROIs 1 patient [220,160,120], 2 and 3 isocentre points [255,64,255]; the first
    // patient contour is CLOSED_PLANAR with 5 points starting at (-200, 150, -200).
    let set = read_structure_set(&path).unwrap();
    let names: Vec<_> = set
        .rois
        .iter()
        .map(|r| (r.number, r.name.as_str(), r.color))
        .collect();
    assert_eq!(
        names,
        [
            (1, "patient", [220, 160, 120]),
            (2, "Isocenter 1", [255, 64, 255]),
            (3, "Isocenter 2", [255, 64, 255])
        ]
    );
    let patient = &set.rois[0];
    assert_eq!(patient.contours[0].kind, ContourKind::ClosedPlanar);
    assert_eq!(patient.contours[0].points.len(), 5);
    assert_eq!(
        patient.contours[0].points[0],
        DVec3::new(-200.0, 150.0, -200.0)
    );
    assert_eq!(set.rois[1].contours[0].kind, ContourKind::Point);
    // The catphan series' structure set holds three isocentre points.
    let Some(catphan) = shared(
        "dicom-cbct-catphan/RS.1.2.246.352.61.4.4629243971856054928.10351809266615445418.dcm",
    ) else {
        return;
    };
    let set = read_structure_set(&catphan).unwrap();
    assert_eq!(
        set.rois.iter().map(|r| r.name.as_str()).collect::<Vec<_>>(),
        ["AcqIsocenter", "InitLaserIso", "InitMatchIso"]
    );
    assert_eq!(
        set.rois[0].contours[0].points[0],
        DVec3::new(-124.99174157614, -125.0, -1.9044783442367)
    );
}

#[test]
fn rt_plans_give_beams_with_control_points_carried_forward() {
    use medxr_volume::rt::read_plan;
    let Some(path) = shared("rt/rtplan.dcm") else {
        return;
    };
    // pydicom: one PHOTON beam "Field 1", SAD 1000; control point 0 at gantry/collimator/couch 0,
    // isocentre (235.711172833292, 244.135437110782, -724.97815409918), SSD 898.429664831309,
    // jaws X and Y at -100/100; control point 1 sets nothing new.
    let plan = read_plan(&path).unwrap();
    assert_eq!(plan.beams.len(), 1);
    let beam = &plan.beams[0];
    assert_eq!(
        (
            beam.number,
            beam.name.as_str(),
            beam.radiation_type.as_str()
        ),
        (1, "Field 1", "PHOTON")
    );
    assert_eq!(beam.source_axis_distance, Some(1000.0));
    let (cp0, cp1) = (&beam.control_points[0], &beam.control_points[1]);
    assert_eq!(
        cp0.isocenter,
        Some(DVec3::new(
            235.711172833292,
            244.135437110782,
            -724.97815409918
        ))
    );
    assert_eq!(cp0.source_to_surface_distance, Some(898.429664831309));
    assert_eq!(
        (cp0.jaws_x, cp0.jaws_y),
        (Some([-100.0, 100.0]), Some([-100.0, 100.0]))
    );
    assert_eq!(
        (cp1.isocenter, cp1.jaws_x, cp1.gantry_angle),
        (cp0.isocenter, cp0.jaws_x, 0.0)
    );
    // A plan stored as a bare data set (no preamble, no meta): ten MLC fields 2x2 to 40x40 cm.
    let Some(path) = shared("rt/06MV_plan.dcm") else {
        return;
    };
    let plan = read_plan(&path).unwrap();
    let names: Vec<_> = plan.beams.iter().map(|b| b.name.as_str()).collect();
    assert_eq!(
        names,
        [
            "02x02", "03x03", "04x04", "05x05", "07x07", "10x10", "15x15", "20x20", "30x30",
            "40x40"
        ]
    );
    let cp = &plan.beams[5].control_points[0];
    assert_eq!(cp.mlc.as_ref().map(Vec::len), Some(160));
    // 80 leaf pairs need 81 boundaries; the patient lies head first supine.
    assert_eq!(plan.beams[5].leaf_boundaries.len(), 81);
    assert_eq!(plan.patient_position.as_deref(), Some("HFS"));
    assert_eq!(
        (cp.isocenter, cp.source_to_surface_distance),
        (Some(DVec3::new(0.0, -200.0, 0.0)), Some(900.0))
    );
    let Some(truncated) = shared("malformed/rtplan_truncated.dcm") else {
        return;
    };
    let e = read_plan(&truncated).unwrap_err();
    assert!(e.to_string().contains("rtplan_truncated.dcm"), "{e}");
}

#[test]
fn monochrome1_images_keep_their_values_and_flip_the_display() {
    let dir = temp_dir("mono1");
    let path = dir.join("cr.dcm");
    write_slice(
        &path,
        &Slice {
            series: "9.1",
            position: DVec3::ZERO,
            orientation: AXIAL,
            instance: 1,
            base: 5,
        },
    );
    let plain = open(&path, &LoadOptions::default()).unwrap();
    assert!(!plain.inverted_display);
    let bytes = std::fs::read(&path).unwrap();
    let at = bytes.windows(11).position(|w| w == b"MONOCHROME2").unwrap();
    let mut flipped = bytes.clone();
    flipped[at + 10] = b'1';
    std::fs::write(&path, &flipped).unwrap();
    let mono1 = open(&path, &LoadOptions::default()).unwrap();
    assert!(mono1.inverted_display);
    assert_eq!(mono1.voxels, plain.voxels);
}

#[test]
fn junk_after_the_pixel_data_is_ignored_whatever_length_it_declares() {
    // Found by fuzzing: an element after the pixel data with a lower tag and a 4 GB length made the
    // parser reserve 4 GB. Everything after the pixel data is now cut before parsing.
    let dir = temp_dir("junk-after");
    let path = dir.join("slice.dcm");
    write_slice(
        &path,
        &Slice {
            series: "9.2",
            position: DVec3::ZERO,
            orientation: AXIAL,
            instance: 1,
            base: 3,
        },
    );
    let clean = open(&path, &LoadOptions::default()).unwrap();
    let mut bytes = std::fs::read(&path).unwrap();
    bytes.extend([
        0xa9, 0x05, 0x59, 0x05, b'U', b'N', 0, 0, 0xfc, 0xff, 0xfc, 0xff, 1, 2, 3,
    ]);
    std::fs::write(&path, &bytes).unwrap();
    let with_junk = open(&path, &LoadOptions::default()).unwrap();
    assert_eq!(with_junk.voxels, clean.voxels);
}

/// `path` rewritten with its PixelSpacing replaced by `element` (or removed).
fn respace(path: &Path, element: Option<(dicom_object::Tag, &[f64])>) {
    let mut obj = dicom_object::open_file(path).unwrap();
    obj.remove_element(tags::PIXEL_SPACING);
    if let Some((tag, values)) = element {
        obj.put(DataElement::new(tag, VR::DS, ds(values)));
    }
    obj.write_to_file(path).unwrap();
}

#[test]
fn spacing_falls_back_to_imager_then_scanned_pixel_spacing_then_1_mm_as_simpleitk_does() {
    let dir = temp_dir("spacing-fallback");
    let one = |name: &str| {
        let path = dir.join(name);
        write_single_slice(&path);
        path
    };
    let cases: [(&str, Option<(dicom_object::Tag, &[f64])>, [f64; 2], &str); 3] = [
        (
            "radiograph.dcm",
            Some((tags::IMAGER_PIXEL_SPACING, &[0.143, 0.139])),
            [0.139, 0.143],
            "no PixelSpacing: ImagerPixelSpacing used for the pixel spacing, as SimpleITK does",
        ),
        (
            "film.dcm",
            Some((tags::NOMINAL_SCANNED_PIXEL_SPACING, &[0.2, 0.25])),
            [0.25, 0.2],
            "no PixelSpacing: NominalScannedPixelSpacing used for the pixel spacing, as SimpleITK does",
        ),
        (
            "bare.dcm",
            None,
            [1.0, 1.0],
            "no PixelSpacing, ImagerPixelSpacing or NominalScannedPixelSpacing: 1 mm pixels assumed, as SimpleITK does",
        ),
    ];
    for (name, element, spacing, warning) in cases {
        let path = one(name);
        respace(&path, element);
        let loaded = medxr_volume::load(&path, &LoadOptions::default()).unwrap();
        let g = &loaded.volume.geometry;
        assert_eq!([g.spacing.x, g.spacing.y], spacing, "{name}");
        assert!(
            loaded.warnings.iter().any(|w| w == warning),
            "{name}: {:?}",
            loaded.warnings
        );
    }
    // A PixelSpacing of zeros is no spacing: the imager's is used.
    let zeros = one("zeros.dcm");
    respace(&zeros, Some((tags::PIXEL_SPACING, &[0.0, 0.0])));
    let mut obj = dicom_object::open_file(&zeros).unwrap();
    obj.put(DataElement::new(
        tags::IMAGER_PIXEL_SPACING,
        VR::DS,
        ds(&[0.3, 0.3]),
    ));
    obj.write_to_file(&zeros).unwrap();
    let g = open(&zeros, &LoadOptions::default()).unwrap().geometry;
    assert_eq!([g.spacing.x, g.spacing.y], [0.3, 0.3]);
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A GDCM-rewritten RT dose: elements and a sequence stored as UN (their contents in implicit VR,
/// as the standard says), pixels as 32-bit RLE. The same grid as the uncompressed file.
#[test]
fn a_32_bit_rle_dose_with_un_elements_reads_as_its_uncompressed_twin() {
    let fixtures =
        std::path::PathBuf::from(std::env::var_os("CARGO_MANIFEST_DIR").expect("run by cargo"))
            .join("tests/fixtures");
    let plain = open(&fixtures.join("rtdose.dcm"), &LoadOptions::default()).unwrap();
    let rle = open(&fixtures.join("rtdose_rle.dcm"), &LoadOptions::default()).unwrap();
    assert_eq!(plain.geometry.size, [10, 10, 15]);
    assert_eq!(rle.geometry, plain.geometry);
    assert_eq!(rle.rescale, plain.rescale);
    assert!(matches!(rle.voxels, Voxels::U32(_)));
    assert_eq!(rle.voxels, plain.voxels);
    // Cut short inside its pixel data, it is an error naming the problem, not a panic.
    let dir = temp_dir("rle-cut");
    let bytes = std::fs::read(fixtures.join("rtdose_rle.dcm")).unwrap();
    let cut = dir.join("cut.dcm");
    std::fs::write(&cut, &bytes[..bytes.len() - 200]).unwrap();
    let e = open(&cut, &LoadOptions::default()).unwrap_err();
    assert!(
        e.to_string().starts_with(&format!("{}: ", cut.display())),
        "{e}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
