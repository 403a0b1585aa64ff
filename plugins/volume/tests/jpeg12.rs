//! 12-bit JPEG Extended DICOM images (`fixtures/jpeg12`, written by its `make.py`) load with the
//! values SimpleITK reads from them (GDCM's 12-bit libjpeg; libjpeg-turbo 3's djpeg agrees) and
//! SimpleITK's geometry.

use flate2::read::GzDecoder;
use medxr_volume::{LoadOptions, load};
use serde_json::Value;
use std::io::Read;
use std::path::{Path, PathBuf};

fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/jpeg12")
}

fn reference_values(name: &str) -> Vec<u16> {
    let raw = fixtures().join(format!("{name}.u16"));
    let bytes = if raw.exists() {
        std::fs::read(raw).expect("reference")
    } else {
        let mut bytes = Vec::new();
        GzDecoder::new(
            std::fs::File::open(fixtures().join(format!("{name}.u16.gz"))).expect("reference"),
        )
        .read_to_end(&mut bytes)
        .expect("gzip");
        bytes
    };
    bytes
        .chunks_exact(2)
        .map(|c| u16::from_le_bytes([c[0], c[1]]))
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
    assert_eq!(volume.voxels.len(), values.len());
    let differing: Vec<usize> = (0..values.len())
        .filter(|&i| volume.voxels.stored(i) != values[i] as f64)
        .collect();
    assert!(
        differing.is_empty(),
        "{name}: {} of {} samples differ from SimpleITK's, the first at {} ({} against {})",
        differing.len(),
        values.len(),
        differing[0],
        volume.voxels.stored(differing[0]),
        values[differing[0]]
    );
    assert_eq!(
        volume.rescale.apply(values[0] as f64),
        values[0] as f64 + intercept
    );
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
