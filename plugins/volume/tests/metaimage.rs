//! MetaImage files as SimpleITK writes them read with SimpleITK's geometry and values
//! (fixtures/metaimage/README.md), and medxr's own MetaImage read back by the same reader.

use glam::{DMat3, DVec3};

fn fixture(name: &str) -> std::path::PathBuf {
    std::path::PathBuf::from(std::env::var_os("CARGO_MANIFEST_DIR").expect("run by cargo"))
        .join("tests/fixtures/metaimage")
        .join(name)
}

#[test]
fn simpleitks_mha_zlib_mha_and_mhd_read_with_its_geometry_and_values() {
    // SimpleITK's direction, row-major (columns are the i, j, k axes).
    let d = [
        0.9210609940028851,
        -0.3773122691048194,
        0.09634363969349324,
        0.3894183423086505,
        0.892427438242549,
        -0.2278741366312202,
        0.0,
        0.24740395925452294,
        0.9689124217106447,
    ];
    let direction = DMat3::from_cols_array(&d).transpose();
    for name in ["oblique.mha", "oblique_zlib.mha", "oblique.mhd"] {
        let loaded = medxr_volume::load(&fixture(name), &Default::default()).unwrap();
        assert_eq!(loaded.format, Some(medxr_volume::Format::MetaImage));
        let v = loaded.volume;
        let g = &v.geometry;
        assert_eq!(g.size, [6, 5, 4], "{name}");
        assert!(
            (g.spacing - DVec3::new(0.8, 1.25, 3.0)).length() < 1e-12,
            "{name}"
        );
        assert_eq!(g.origin, DVec3::new(-101.5, 42.25, 17.0), "{name}");
        assert!(
            (g.direction - direction)
                .to_cols_array()
                .iter()
                .all(|e| e.abs() < 1e-12),
            "{name}: {:?}",
            g.direction
        );
        assert_eq!(v.value(3, 2, 1), -65.0, "{name}");
        let sum: f64 = (0..v.voxels.len()).map(|n| v.voxels.stored(n)).sum();
        assert_eq!(sum, -2580.0, "{name}");
        let p = g.index_to_lps(DVec3::new(3.0, 2.0, 1.0));
        let expected = DVec3::new(-99.94370336807465, 44.73205020725348, 20.52524716326824);
        assert!((p - expected).length() < 1e-9, "{name}: {p}");
    }
}

#[test]
fn convert_writes_metaimage_that_reads_back_the_same() {
    let dir = std::env::temp_dir().join(format!("medxr-mha-it-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let v = medxr_volume::metaimage::read(&fixture("oblique_zlib.mha")).unwrap();
    for name in ["copy.mha", "copy.mhd"] {
        let out = dir.join(name);
        medxr_volume::metaimage::write(&v, &out).unwrap();
        let back = medxr_volume::metaimage::read(&out).unwrap();
        assert_eq!(back.geometry, v.geometry);
        assert_eq!(back.voxels, v.voxels);
    }
    std::fs::remove_dir_all(&dir).unwrap();
}
