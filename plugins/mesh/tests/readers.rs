//! The shipped mesh fixtures (also the mesh fuzz target's seeds) in every format and encoding the
//! readers take: each is the same tetrahedron with 10 mm legs at the origin, in LPS mm.

use medxr_mesh::measure::{enclosed_volume, topology};
use medxr_mesh::readers::{MeshReadError, read};
use std::path::Path;

const FIXTURES: [&str; 6] = [
    "tetrahedron.stl",
    "tetrahedron-ascii.stl",
    "tetrahedron.obj",
    "tetrahedron.ply",
    "tetrahedron-ascii.ply",
    "tetrahedron.glb",
];

fn fixture(name: &str) -> std::path::PathBuf {
    std::path::PathBuf::from(std::env::var_os("CARGO_MANIFEST_DIR").expect("run by cargo"))
        .join("tests/fixtures")
        .join(name)
}

#[test]
fn every_fixture_is_the_tetrahedron_facing_out() {
    for name in FIXTURES {
        let mesh = read(&fixture(name)).unwrap_or_else(|e| panic!("{name}: {e:?}"));
        let mut corners: Vec<[i32; 3]> = mesh
            .positions
            .iter()
            .map(|p| p.map(|c| (c * 1000.0).round() as i32))
            .collect();
        corners.sort();
        assert_eq!(
            corners,
            vec![[0, 0, 0], [0, 0, 10000], [0, 10000, 0], [10000, 0, 0]],
            "{name}: corners in mm"
        );
        assert_eq!(mesh.triangles.len(), 4, "{name}");
        assert!(topology(&mesh).is_closed_manifold(), "{name}");
        // Outward winding gives the positive volume of 1000/6 mm³.
        let volume = enclosed_volume(&mesh);
        assert!((volume - 1000.0 / 6.0).abs() < 1e-3, "{name}: {volume} mm³");
        assert_eq!(mesh.normals.len(), 4, "{name}");
        for n in &mesh.normals {
            let length = n.iter().map(|c| c * c).sum::<f32>().sqrt();
            assert!((length - 1.0).abs() < 1e-5, "{name}: normal {n:?}");
        }
    }
}

#[test]
fn errors_name_the_file_and_keep_the_cause() {
    let err = read(Path::new("/nonexistent/m.ply")).unwrap_err();
    assert!(matches!(err, MeshReadError::Io { .. }), "{err:?}");
    assert_eq!(
        medxr_volume::error::error_line(&err),
        "/nonexistent/m.ply: cannot read: No such file or directory (os error 2)"
    );
    let err = read(Path::new("/nonexistent/m.vtk")).unwrap_err();
    assert_eq!(
        err.to_string(),
        "/nonexistent/m.vtk: read .stl, .obj, .ply or .glb"
    );
    let dir = std::env::temp_dir().join(format!("medxr-readers-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("cut.glb");
    let whole = std::fs::read(fixture("tetrahedron.glb")).unwrap();
    std::fs::write(&path, &whole[..whole.len() - 8]).unwrap();
    let err = read(&path).unwrap_err();
    assert!(matches!(err, MeshReadError::Malformed { .. }), "{err:?}");
    assert!(
        medxr_volume::error::error_line(&err)
            .ends_with("cut.glb: a chunk of 72 bytes runs past the file"),
        "{err}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
