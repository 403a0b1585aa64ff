//! `medxr slice`: planes where they say they are, checked on the phantom (always) and on real data
//! against the voxels and against SimpleITK (skipped, saying why, when ../shared/data is absent).

use glam::DVec3;
use medxr_volume::phantom::anatomy::TUMOUR_CENTER;
use medxr_volume::{LoadOptions, Volume, open};
use std::path::PathBuf;
use std::process::Command;

mod common;
use common::decode_png;

fn temp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("medxr-slice-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

/// Run `medxr slice ARGS --out PNG --out-raw NRRD` and return the raw plane.
fn slice(args: &[&str], name: &str) -> Volume {
    let (png, raw) = (temp(&format!("{name}.png")), temp(&format!("{name}.nrrd")));
    let output = Command::new(env!("CARGO_BIN_EXE_medxr"))
        .arg("slice")
        .args(args)
        .args([
            "--out",
            png.to_str().unwrap(),
            "--out-raw",
            raw.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    open(&raw, &LoadOptions::default()).unwrap()
}

use common::shared_data as shared;

#[test]
fn axial_phantom_slice_is_seen_from_the_feet() {
    let plane = slice(
        &[
            "--plane",
            "axial",
            "--position",
            &TUMOUR_CENTER.z.to_string(),
        ],
        "phantom-axial",
    );
    let g = &plane.geometry;
    // Columns run to the patient's left (+x), rows to posterior (+y), the plane is at z = 40.
    assert_eq!(g.direction.col(0), DVec3::X);
    assert_eq!(g.direction.col(1), DVec3::Y);
    assert!((g.origin.z - TUMOUR_CENTER.z).abs() < 1e-9);
    let value_at = |p: DVec3| {
        let index = g.lps_to_index(p).round();
        (
            index.x as usize,
            plane.value(index.x as usize, index.y as usize, 0),
        )
    };
    // The tumour (right lung) is on the image's left half, its mirror image is lung.
    let (column, tumour) = value_at(TUMOUR_CENTER);
    assert!(column < g.size[0] / 2);
    assert_eq!(tumour, 60.0);
    assert_eq!(
        value_at(DVec3::new(
            -TUMOUR_CENTER.x,
            TUMOUR_CENTER.y,
            TUMOUR_CENTER.z
        ))
        .1,
        -800.0
    );
}

#[test]
fn slab_mip_through_the_phantom_shows_the_brightest_tissue() {
    // A 30 mm axial MIP around the tumour centre crosses a rib level (z = 30): ribs (+1000) show.
    let thin = slice(&["--plane", "axial", "--position", "40"], "thin");
    let slab = slice(
        &[
            "--plane",
            "axial",
            "--position",
            "40",
            "--slab",
            "30",
            "--slab-mode",
            "mip",
        ],
        "slab",
    );
    let rib = slab
        .geometry
        .lps_to_index(DVec3::new(150.0, 0.0, 40.0))
        .round();
    let (i, j) = (rib.x as usize, rib.y as usize);
    assert_eq!(slab.value(i, j, 0), 1000.0);
    assert_eq!(
        thin.value(i, j, 0),
        40.0,
        "no rib in the thin slice at z = 40"
    );
}

#[test]
fn bad_plane_arguments_are_refused_clearly() {
    let run = |args: &[&str]| {
        let out = Command::new(env!("CARGO_BIN_EXE_medxr"))
            .arg("slice")
            .args(args)
            .args(["--out", "/tmp/medxr-never.png"])
            .output()
            .unwrap();
        assert!(!out.status.success());
        String::from_utf8_lossy(&out.stderr).trim().to_string()
    };
    assert_eq!(
        run(&["--plane", "oblique"]),
        "medxr: an oblique plane needs --normal X,Y,Z"
    );
    assert_eq!(
        run(&["--plane", "axial", "--index", "128"]),
        "medxr: --index 128: no voxel plane of this volume has that index along the plane normal"
    );
    assert_eq!(
        run(&["--plane", "axial", "--index", "3", "--position", "2"]),
        "medxr: give --position or --index, not both"
    );
    assert_eq!(
        run(&["--plane", "oblique", "--normal", "0,0,1", "--up", "0,0,2"]),
        "medxr: --up must not be parallel to --normal"
    );
}

#[test]
fn index_slices_of_a_real_ct_equal_its_voxel_planes() {
    let Some(path) = shared("ct-chest-nrrd/lung1_image.nrrd") else {
        return;
    };
    let ct = open(&path, &LoadOptions::default()).unwrap();
    let [nx, ny, nz] = ct.geometry.size;
    let p = path.to_str().unwrap();
    let axial = slice(&[p, "--plane", "axial", "--index", "24"], "ct-axial");
    assert_eq!(axial.geometry.size, [nx, ny, 1]);
    for (j, i) in (0..ny).flat_map(|j| (0..nx).map(move |i| (j, i))) {
        assert_eq!(
            axial.value(i, j, 0),
            ct.value(i, j, 24),
            "axial pixel ({i}, {j})"
        );
    }
    // Coronal: columns along x, rows from superior down (k reversed).
    let coronal = slice(&[p, "--plane", "coronal", "--index", "256"], "ct-coronal");
    assert_eq!(coronal.geometry.size, [nx, nz, 1]);
    for (r, i) in (0..nz).flat_map(|r| (0..nx).map(move |i| (r, i))) {
        assert_eq!(
            coronal.value(i, r, 0),
            ct.value(i, 256, nz - 1 - r),
            "coronal pixel ({i}, {r})"
        );
    }
    // Sagittal, seen from the patient's left: columns along y (anterior on the left).
    let sagittal = slice(&[p, "--plane", "sagittal", "--index", "100"], "ct-sagittal");
    assert_eq!(sagittal.geometry.size, [ny, nz, 1]);
    for (r, j) in (0..nz).flat_map(|r| (0..ny).map(move |j| (r, j))) {
        assert_eq!(
            sagittal.value(j, r, 0),
            ct.value(100, j, nz - 1 - r),
            "sagittal pixel ({j}, {r})"
        );
    }
}

#[test]
fn oblique_slice_of_an_oblique_mr_matches_simpleitk() {
    let Some(mr) = shared("dicom-mr-brain") else {
        return;
    };
    // tests/fixtures/make_oblique_reference.py: SimpleITK's linear ResampleImageFilter on this plane.
    let reference = open(
        &std::path::PathBuf::from(std::env::var_os("CARGO_MANIFEST_DIR").expect("run by cargo"))
            .join("tests/fixtures/mr_brain_oblique_simpleitk.nrrd"),
        &LoadOptions::default(),
    )
    .unwrap();
    let plane = slice(
        &[
            mr.to_str().unwrap(),
            "--plane",
            "oblique",
            "--normal",
            "1,0.3,1",
            "--up",
            "0,0,1",
            "--pixel-size",
            "2",
        ],
        "mr-oblique",
    );
    assert_eq!(plane.geometry.size, reference.geometry.size);
    assert!(
        (plane.geometry.origin - reference.geometry.origin)
            .abs()
            .max_element()
            < 1e-3
    );
    // The plane is what was asked for: its normal along (1, 0.3, 1), superior up (rows run down).
    let normal = DVec3::new(1.0, 0.3, 1.0).normalize();
    assert!(
        plane.geometry.direction.col(0).dot(normal).abs() < 1e-9
            && plane.geometry.direction.col(1).dot(normal).abs() < 1e-9
    );
    assert!(plane.geometry.direction.col(1).z < 0.0);
    let volume = open(&mr, &LoadOptions::default()).unwrap();
    let range = volume.stats().max - volume.stats().min;
    let (mut compared, mut close) = (0usize, 0usize);
    for n in 0..plane.voxels.len() {
        let (ours, theirs) = (plane.voxels.stored(n), reference.voxels.stored(n));
        if ours.is_nan() || theirs.is_nan() {
            continue;
        }
        compared += 1;
        if (ours - theirs).abs() <= 0.005 * range {
            close += 1;
        }
    }
    assert!(compared > 5000, "only {compared} pixels inside the volume");
    assert!(
        close as f64 >= 0.99 * compared as f64,
        "{close} of {compared} pixels within 0.5% of the range"
    );
}

/// `medxr slice ARGS --out PNG`: the image's size and pixels.
fn slice_png(args: &[&str], name: &str) -> (u32, u32, Vec<u8>) {
    let png = temp(&format!("{name}.png"));
    let output = Command::new(env!("CARGO_BIN_EXE_medxr"))
        .arg("slice")
        .args(args)
        .args(["--out", png.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    decode_png(&png)
}

#[test]
fn a_label_map_overlays_the_phantom_in_its_colour_where_its_labels_are() {
    use medxr_volume::palette::LABEL_PALETTE;
    use medxr_volume::phantom::{self, Structure};
    // Label 1 marks the tumour on the phantom's own grid.
    let ct = phantom::generate();
    let g = ct.geometry.clone();
    let mut labels = Vec::with_capacity(g.voxel_count());
    for k in 0..g.size[2] {
        for j in 0..g.size[1] {
            for i in 0..g.size[0] {
                let p = g.index_to_lps(DVec3::new(i as f64, j as f64, k as f64));
                labels.push((phantom::structure_at(p) == Structure::Tumour) as u8);
            }
        }
    }
    let label_volume = Volume::new(
        g,
        medxr_volume::Voxels::U8(labels),
        medxr_volume::Rescale::IDENTITY,
        medxr_volume::Modality::Other,
        "tumour",
    )
    .unwrap();
    let path = temp("tumour-labels.nrrd");
    medxr_volume::write::write_nrrd(&label_volume, &path, true).unwrap();
    let args = [
        "--plane",
        "coronal",
        "--position",
        "0",
        "--window",
        "2000",
        "--level",
        "0",
    ];
    let (w, h, plain) = slice_png(&args, "coronal-plain");
    let with_overlay = [
        &args[..],
        &[
            "--overlay",
            path.to_str().unwrap(),
            "--overlay-opacity",
            "0.5",
        ],
    ]
    .concat();
    let (w2, h2, tinted) = slice_png(&with_overlay, "coronal-labels");
    assert_eq!((w, h), (w2, h2));
    // The coronal image runs from the patient's right (column 0) to the left and from superior
    // down, in 1.25 mm pixels spanning the voxels.
    let (lo, hi) = ct.geometry.bounds_lps();
    let pixel_of = |p: DVec3| {
        (
            ((p.x - (lo.x - 0.625)) / 1.25) as u32,
            (((hi.z + 1.25) - p.z) / 1.25) as u32,
        )
    };
    let (x, y) = pixel_of(TUMOUR_CENTER);
    let n = 4 * (y * w + x) as usize;
    let expected: Vec<u8> = (0..3)
        .map(|c| (0.5 * plain[n + c] as f32 + 0.5 * LABEL_PALETTE[0][c] * 255.0).round() as u8)
        .collect();
    assert_eq!(
        tinted[n..n + 3],
        expected[..],
        "tumour centre at pixel ({x}, {y})"
    );
    // Only the tumour's pixels (a 2 cm disc: about 200 of them) change.
    let changed: Vec<usize> = (0..(w * h) as usize)
        .filter(|&p| plain[4 * p..4 * p + 3] != tinted[4 * p..4 * p + 3])
        .collect();
    assert!(
        (150..400).contains(&changed.len()),
        "{} pixels changed",
        changed.len()
    );
    for p in changed {
        let (px, py) = ((p as u32 % w) as f64, (p as u32 / w) as f64);
        let lps = DVec3::new(
            lo.x - 0.625 + (px + 0.5) * 1.25,
            0.0,
            hi.z + 1.25 - (py + 0.5) * 1.25,
        );
        assert!(
            (lps - TUMOUR_CENTER).length() < 10.0 + 2.0,
            "pixel ({px}, {py}) at {lps} is outside the tumour"
        );
    }
}

#[test]
fn the_lung_label_map_tints_exactly_its_voxels_on_an_axial_slice() {
    let (Some(ct), Some(labels)) = (
        shared("ct-chest-nrrd/lung1_image.nrrd"),
        shared("ct-chest-nrrd/lung1_label.nrrd"),
    ) else {
        return;
    };
    let label_volume = open(&labels, &LoadOptions::default()).unwrap();
    // The slice with the most labelled voxels.
    let g = &label_volume.geometry;
    let count = |k: usize| {
        (0..g.size[1])
            .flat_map(|j| (0..g.size[0]).map(move |i| (i, j)))
            .filter(|&(i, j)| label_volume.value(i, j, k) != 0.0)
            .count()
    };
    let k = (0..g.size[2]).max_by_key(|&k| count(k)).unwrap();
    assert!(count(k) > 100);
    let index = k.to_string();
    let args = [
        "--plane",
        "axial",
        "--index",
        index.as_str(),
        ct.to_str().unwrap(),
    ];
    let (w, h, plain) = slice_png(&args, "lung-plain");
    let with_overlay = [&args[..], &["--overlay", labels.to_str().unwrap()]].concat();
    let (_, _, tinted) = slice_png(&with_overlay, "lung-labels");
    assert_eq!((w as usize, h as usize), (g.size[0], g.size[1]));
    // Axial images show voxel (i, j) at column i, row j: a pixel changes exactly where its voxel is labelled.
    for j in 0..g.size[1] {
        for i in 0..g.size[0] {
            let n = 4 * (j * g.size[0] + i);
            let labelled = label_volume.value(i, j, k) != 0.0;
            assert_eq!(
                plain[n..n + 3] != tinted[n..n + 3],
                labelled,
                "voxel ({i}, {j}, {k})"
            );
        }
    }
}
