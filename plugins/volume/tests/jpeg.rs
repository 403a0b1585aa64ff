//! Lossy JPEG DICOM images (`fixtures/jpeg`, written by its `make.py`) load with the values
//! SimpleITK reads from them (GDCM's libjpeg; libjpeg-turbo 3's djpeg agrees on the 12-bit crops,
//! pydicom on the 8-bit colour files) and SimpleITK's geometry: 12-bit JPEG Extended, and 8-bit
//! colour with and without chroma subsampling and colour transform.

use flate2::read::GzDecoder;
use medxr_volume::{LoadOptions, load};
use serde_json::Value;
use std::io::Read;
use std::path::{Path, PathBuf};

fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/jpeg")
}

/// SimpleITK's samples: `NAME.u16` (16-bit, little-endian) or `NAME.u2.gz` / `NAME.u1.gz`.
fn reference_values(name: &str) -> Vec<f64> {
    let raw = fixtures().join(format!("{name}.u16"));
    let (bytes, width) = if raw.exists() {
        (std::fs::read(raw).expect("reference"), 2)
    } else {
        let (path, width) = [("u2", 2), ("u1", 1)]
            .into_iter()
            .map(|(suffix, width)| (fixtures().join(format!("{name}.{suffix}.gz")), width))
            .find(|(path, _)| path.exists())
            .expect("a reference");
        let mut bytes = Vec::new();
        GzDecoder::new(std::fs::File::open(path).expect("reference"))
            .read_to_end(&mut bytes)
            .expect("gzip");
        (bytes, width)
    };
    bytes
        .chunks_exact(width)
        .map(|c| {
            if width == 2 {
                u16::from_le_bytes([c[0], c[1]]) as f64
            } else {
                c[0] as f64
            }
        })
        .collect()
}

fn check(name: &str, intercept: f64) {
    let reference: Value =
        serde_json::from_str(&std::fs::read_to_string(fixtures().join("reference.json")).unwrap())
            .unwrap();
    let expected = &reference[name];
    let loaded = load(
        &fixtures().join(format!("{name}.dcm")),
        &LoadOptions::default(),
    )
    .unwrap_or_else(|e| panic!("{name}: {e}"));
    let volume = &loaded.volume;
    let g = &volume.geometry;
    let number = |v: &Value, i: usize| v[i].as_f64().unwrap();
    for i in 0..3 {
        assert_eq!(
            g.size[i] as f64,
            number(&expected["size"], i),
            "{name} size"
        );
        assert!(
            (g.spacing[i] - number(&expected["spacing"], i)).abs() < 1e-6,
            "{name} spacing"
        );
        assert!(
            (g.origin[i] - number(&expected["origin"], i)).abs() < 1e-4,
            "{name} origin"
        );
    }
    let values = reference_values(name);
    let samples = match &volume.colour {
        Some(colour) => {
            assert_eq!(
                Some(colour.channels as u64),
                expected["components"].as_u64()
            );
            &colour.samples
        }
        None => &volume.voxels,
    };
    assert_eq!(samples.len(), values.len());
    let differing: Vec<usize> = (0..values.len())
        .filter(|&i| samples.stored(i) != values[i])
        .collect();
    assert!(
        differing.is_empty(),
        "{name}: {} of {} samples differ from SimpleITK's, the first at {} ({} against {})",
        differing.len(),
        values.len(),
        differing[0],
        samples.stored(differing[0]),
        values[differing[0]]
    );
    assert_eq!(volume.rescale.apply(values[0]), values[0] + intercept);
}

#[test]
fn a_ct_with_restart_markers_and_partial_blocks_reads_as_simpleitk_reads_it() {
    check("ct-restarts", -1024.0);
}

#[test]
fn a_coarsely_quantised_ct_with_16_bit_tables_reads_as_simpleitk_reads_it() {
    check("ct-coarse", -1024.0);
}

#[test]
fn pydicoms_jpeg_lossy_file_reads_as_simpleitk_reads_it() {
    check("pydicom-JPEG-lossy", 0.0);
}

#[test]
fn rgb_compressed_without_a_colour_transform_or_a_marker_reads_as_rgb() {
    // Its components are numbered 0, 1, 2 with no JFIF or Adobe marker: libjpeg would take them
    // for YCbCr (137 levels off); the header's RGB decides, as GDCM lets it.
    check("pydicom-SC_jpeg_no_color_transform", 0.0);
}

#[test]
fn ycbcr_with_4_2_0_chroma_reads_as_simpleitk_reads_it() {
    check("pydicom-SC_rgb_dcmtk_+eb+cy+np", 0.0);
}

#[test]
fn ycbcr_with_4_2_2_chroma_reads_as_simpleitk_reads_it() {
    check("pydicom-SC_rgb_dcmtk_+eb+cy+s2", 0.0);
}

#[test]
fn a_ct_in_colour_with_4_2_2_chroma_and_partial_blocks_reads_as_simpleitk_reads_it() {
    check("ct-colour-422", 0.0);
}

#[test]
fn a_ct_in_colour_with_4_2_0_chroma_and_partial_blocks_reads_as_simpleitk_reads_it() {
    check("ct-colour-420", 0.0);
}

#[test]
fn an_implicit_vr_data_set_under_a_meta_group_that_says_explicit_reads_as_simpleitk_reads_it() {
    // pydicom's SC_rgb_jpeg.dcm: read explicit, its first element would declare 1.2 GB.
    check("pydicom-SC_rgb_jpeg", 0.0);
}

#[test]
fn a_12_bit_jpeg_cut_short_is_refused_in_one_line_naming_the_file() {
    use dicom_core::value::{PixelFragmentSequence, Value};
    use dicom_core::{DataElement, VR};
    use dicom_dictionary_std::tags;
    let mut file = dicom_object::open_file(fixtures().join("ct-restarts.dcm")).unwrap();
    let stream = file
        .element(tags::PIXEL_DATA)
        .unwrap()
        .value()
        .fragments()
        .unwrap()
        .concat();
    let half = stream[..stream.len() / 2].to_vec();
    file.put(DataElement::new(
        tags::PIXEL_DATA,
        VR::OB,
        Value::PixelSequence(PixelFragmentSequence::new(vec![], vec![half])),
    ));
    let path = std::env::temp_dir().join(format!("medxr-jpeg12-cut-{}.dcm", std::process::id()));
    file.write_to_file(&path).unwrap();
    let Err(error) = load(&path, &LoadOptions::default()) else {
        panic!("a cut stream must not load");
    };
    std::fs::remove_file(&path).unwrap();
    let line = medxr_volume::error::error_line(&error);
    assert!(line.contains(&*path.to_string_lossy()), "{line}");
    assert!(
        line.contains("frame 0: the JPEG stream ends early: the data stops in block"),
        "{line}"
    );
    assert!(!line.contains('\n'), "{line}");
}
