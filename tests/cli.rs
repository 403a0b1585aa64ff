//! The `medxr` binary as a user runs it: exit codes, one-line errors, and the PNG `render` writes.

use std::process::Command;

fn medxr(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_medxr"))
        .args(args)
        .output()
        .expect("run medxr")
}

/// Runs medxr and returns what it printed on stderr (its one-line errors).
fn stderr_of(args: &[&str]) -> String {
    String::from_utf8_lossy(&medxr(args).stderr).into_owned()
}

/// Runs medxr, which must succeed (else the test fails with its stderr); its stdout.
fn medxr_ok(args: &[&str]) -> String {
    let output = medxr(args);
    assert!(
        output.status.success(),
        "medxr {args:?}: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    String::from_utf8_lossy(&output.stdout).into_owned()
}

mod common;
use common::{decode_png, scratch_dir, shared_data};

#[test]
fn render_writes_a_1024_square_png_of_the_phantom_without_a_display() {
    let dir = std::env::temp_dir().join(format!("medxr-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join("phantom.png");
    let output = Command::new(env!("CARGO_BIN_EXE_medxr"))
        .args(["render", "--mode", "slices", "--out", out.to_str().unwrap()])
        .env_remove("DISPLAY")
        .env_remove("WAYLAND_DISPLAY")
        .output()
        .unwrap();
    assert!(
        output.status.success(),
        "stderr: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    let (w, h, rgba) = decode_png(&out);
    assert_eq!((w, h), (1024, 1024));
    let px = |x: u32, y: u32| &rgba[4 * (y * w + x) as usize..4 * (y * w + x) as usize + 3];
    let background = [18, 20, 26];
    for (x, y) in [(0, 0), (1023, 0), (0, 1023), (1023, 1023)] {
        assert_eq!(px(x, y), background, "corner ({x}, {y})");
    }
    // The torso fills the centre: no background there, and mostly soft tissue (+40 HU is grey 133
    // in the wide window; the rest is lung and the plane outlines).
    let centre: Vec<_> = (412..612)
        .flat_map(|y| (412..612).map(move |x| (x, y)))
        .collect();
    assert!(centre.iter().all(|&(x, y)| px(x, y) != background));
    let soft_tissue = centre
        .iter()
        .filter(|&&(x, y)| px(x, y).iter().all(|c| c.abs_diff(133) <= 2))
        .count();
    assert!(
        soft_tissue * 2 > centre.len(),
        "{soft_tissue} of {} centre pixels are soft tissue",
        centre.len()
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn errors_are_one_line_with_a_nonzero_exit() {
    let output = medxr(&["render", "--out", "/tmp/never.png", "--width", "0"]);
    assert!(!output.status.success());
    let stderr = String::from_utf8(output.stderr).unwrap();
    assert_eq!(stderr.trim_end().lines().count(), 1, "{stderr}");
    assert!(
        stderr.starts_with("medxr: image size 0x1024 must be 1..8192"),
        "{stderr}"
    );

    let output = medxr(&["render", "/no/such/scan.nii.gz", "--out", "/tmp/never.png"]);
    assert!(!output.status.success());
    let stderr = String::from_utf8(output.stderr).unwrap();
    assert_eq!(stderr.trim_end().lines().count(), 1, "{stderr}");
    assert!(stderr.contains("/no/such/scan.nii.gz"), "{stderr}");
}

#[test]
fn help_documents_the_subcommands_and_flags() {
    let output = medxr(&["--help"]);
    assert!(output.status.success());
    let help = String::from_utf8(output.stdout).unwrap();
    assert!(help.contains("render"), "{help}");
    let output = medxr(&["render", "--help"]);
    let help = String::from_utf8(output.stdout).unwrap();
    for flag in [
        "--out",
        "--width",
        "--height",
        "--view",
        "--projection",
        "anterior",
        "ortho",
        "--mode",
        "minip",
        "--preset",
        "ct-lung",
        "--iso",
        "--gradient",
        "zucker-hummel",
        "--precomputed-gradients",
        "--backend",
    ] {
        assert!(help.contains(flag), "render --help lacks {flag}: {help}");
    }
}

fn info_json(args: &[&str]) -> serde_json::Value {
    let output = medxr(args);
    assert!(
        output.status.success(),
        "stderr: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    serde_json::from_slice(&output.stdout).expect("one JSON object")
}

#[test]
fn info_json_reports_the_phantom_geometry_and_probes() {
    // Voxel (96, 128, 79) is LPS (-79.375, 0.625, 38.75): inside the tumour centred at (-80, 0, 40).
    let info = info_json(&["info", "--json", "--probe", "96,128,79", "--probe", "0,0,0"]);
    assert_eq!(info["size"], serde_json::json!([320, 256, 128]));
    assert_eq!(info["spacing"], serde_json::json!([1.25, 1.25, 2.5]));
    assert_eq!(
        info["origin"],
        serde_json::json!([-199.375, -159.375, -158.75])
    );
    assert_eq!(
        info["direction"],
        serde_json::json!([1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0])
    );
    assert_eq!(info["modality"], "CT");
    assert_eq!(
        (info["min"].as_f64(), info["max"].as_f64()),
        (Some(-1000.0), Some(1200.0))
    );
    assert_eq!(info["probes"][0]["value"], 60.0);
    assert_eq!(info["probes"][1]["value"], -1000.0);
    let output = medxr(&["info", "--probe", "320,0,0"]);
    assert!(!output.status.success());
    assert!(String::from_utf8_lossy(&output.stderr).contains("outside the 320x256x128 grid"));
}

#[test]
fn info_json_on_a_real_ct_matches_simpleitk() {
    let Some(path) = shared_data("ct-chest-nrrd/lung1_image.nrrd") else {
        return;
    };
    let path = path.to_str().unwrap();
    // SimpleITK 2.5 (../shared/data/expected/simpleitk.json) for this file.
    let info = info_json(&["info", path, "--json", "--probe", "256,256,24"]);
    assert_eq!(info["size"], serde_json::json!([512, 512, 48]));
    assert_eq!(
        info["spacing"],
        serde_json::json!([0.5703125, 0.5703125, 5.0])
    );
    let origin: Vec<f64> = info["origin"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    assert!((origin[2] - -777.4999999999998).abs() < 1e-3);
    assert_eq!(info["probes"][0]["value"], -843.0);
    assert!((info["mean"].as_f64().unwrap() - -577.9148241678873).abs() < 1e-3);
}

#[test]
fn convert_round_trips_geometry_and_values_through_nifti_and_nrrd() {
    let dir = std::env::temp_dir().join(format!("medxr-convert-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    // A small oblique int16 NRRD in RAS space with awkward decimals.
    let input = dir.join("in.nrrd");
    std::fs::write(
        &input,
        "NRRD0004\ntype: short\ndimension: 3\nspace: right-anterior-superior\nsizes: 3 2 2\n\
         space directions: (0,0.5703125,0) (0.7,0,0) (0,0,-2.5)\nendian: little\nencoding: ascii\n\
         space origin: (-146.25,325.5,-777.5)\n\n-1024 0 7 300 -5 12 1000 2 3 -4 5 3071\n",
    )
    .unwrap();
    let probes = ["--probe", "2,1,1", "--probe", "0,1,0"];
    let query = |path: &std::path::Path| {
        let mut args = vec!["info", path.to_str().unwrap(), "--json"];
        args.extend(probes);
        info_json(&args)
    };
    let original = query(&input);
    assert_eq!(original["probes"][0]["value"], 3071.0);
    let nifti = dir.join("out.nii.gz");
    let nrrd = dir.join("back.nrrd");
    for (from, to) in [(&input, &nifti), (&nifti, &nrrd)] {
        let output = medxr(&["convert", from.to_str().unwrap(), to.to_str().unwrap()]);
        assert!(
            output.status.success(),
            "{}",
            String::from_utf8_lossy(&output.stderr)
        );
        let back = query(to);
        for key in ["size", "min", "max", "mean", "probes"] {
            assert_eq!(back[key], original[key], "{}: {key}", to.display());
        }
        for key in ["spacing", "origin", "direction"] {
            let (a, b) = (
                back[key].as_array().unwrap(),
                original[key].as_array().unwrap(),
            );
            for (x, y) in a.iter().zip(b) {
                assert!(
                    (x.as_f64().unwrap() - y.as_f64().unwrap()).abs() < 1e-4,
                    "{}: {key} {x} vs {y}",
                    to.display()
                );
            }
        }
    }
    // Converting a file onto itself is refused; the input stays as it was.
    let before = std::fs::read(&input).unwrap();
    let output = medxr(&["convert", input.to_str().unwrap(), input.to_str().unwrap()]);
    assert!(!output.status.success());
    assert!(String::from_utf8_lossy(&output.stderr).contains("refusing to overwrite the input"));
    assert_eq!(std::fs::read(&input).unwrap(), before);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn without_any_graphics_adapter_render_says_so_and_fails() {
    // DX12 does not exist on Linux: no adapter can be found for it.
    let output = Command::new(env!("CARGO_BIN_EXE_medxr"))
        .args(["render", "--out", "/tmp/medxr-never-written.png"])
        .env("WGPU_BACKEND", "dx12")
        .output()
        .unwrap();
    assert!(!output.status.success());
    let stderr = String::from_utf8_lossy(&output.stderr);
    let last = stderr.trim_end().lines().last().unwrap_or_default();
    assert!(
        last.starts_with("medxr: no graphics adapter found for backends"),
        "{stderr}"
    );
    assert!(!std::path::Path::new("/tmp/medxr-never-written.png").exists());
}

#[test]
fn the_cpu_backend_renders_where_no_graphics_adapter_exists() {
    let dir = scratch_dir("cpu");
    let out = dir.join("mip.png");
    let output = Command::new(env!("CARGO_BIN_EXE_medxr"))
        .args([
            "render",
            "--backend",
            "cpu",
            "--mode",
            "mip",
            "--view",
            "anterior",
            "--projection",
            "ortho",
        ])
        .args([
            "--width",
            "96",
            "--height",
            "64",
            "--out",
            out.to_str().unwrap(),
        ])
        .env("WGPU_BACKEND", "dx12")
        .output()
        .unwrap();
    assert!(
        output.status.success(),
        "stderr: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    let (w, h, rgba) = decode_png(&out);
    assert_eq!((w, h), (96, 64));
    // The spine (1200 HU cortex) is white in the wide window at the image's centre column; the
    // corners are background.
    let px = |x: u32, y: u32| &rgba[4 * (y * w + x) as usize..4 * (y * w + x) as usize + 3];
    assert_eq!(px(0, 0), [18, 20, 26]);
    assert_eq!(px(48, 32), [255, 255, 255]);
    let output = medxr(&[
        "render",
        "--backend",
        "cpu",
        "--mode",
        "slices",
        "--out",
        "/tmp/medxr-never-written.png",
    ]);
    assert!(!output.status.success());
    assert!(String::from_utf8_lossy(&output.stderr).contains("slice planes need the GPU backend"));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn mesh_writes_the_phantom_bone_surface_as_binary_stl() {
    let dir = scratch_dir("mesh");
    let out = dir.join("bone.stl");
    let output = medxr(&["mesh", "--iso", "300", "--out", out.to_str().unwrap()]);
    assert!(
        output.status.success(),
        "stderr: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    let bytes = std::fs::read(&out).unwrap();
    let triangles = u32::from_le_bytes(bytes[80..84].try_into().unwrap()) as usize;
    assert_eq!(bytes.len(), 84 + 50 * triangles);
    let report = String::from_utf8_lossy(&output.stdout);
    assert!(
        report.contains(&format!("{triangles} triangles")),
        "{report}"
    );
    // The spine runs out of the grid at both ends: an STL (for printing) is capped there.
    assert!(
        report.contains("closed, capped at the volume's bounds"),
        "{report}"
    );
    // Every vertex of the bone surface lies in the phantom's bone: ribs and vertebrae (the caps
    // cut through their marrow).
    let vertex = |t: usize, v: usize| {
        let at = 84 + 50 * t + 12 + 12 * v;
        let f = |o: usize| f32::from_le_bytes(bytes[at + o..at + o + 4].try_into().unwrap()) as f64;
        glam::DVec3::new(f(0), f(4), f(8))
    };
    for t in (0..triangles).step_by(997) {
        let p = vertex(t, 0);
        let near_bone = [
            glam::DVec3::ZERO,
            glam::DVec3::X,
            -glam::DVec3::X,
            glam::DVec3::Y,
            -glam::DVec3::Y,
            glam::DVec3::Z,
            -glam::DVec3::Z,
        ]
        .iter()
        .any(|d| {
            matches!(
                medxr_volume::phantom::structure_at(p + *d * 2.5),
                medxr_volume::phantom::Structure::Rib
                    | medxr_volume::phantom::Structure::VertebralCortex
                    | medxr_volume::phantom::Structure::VertebralMarrow
            )
        });
        assert!(near_bone, "vertex {p} of triangle {t} is not at bone");
    }
    let open = medxr_ok(&[
        "mesh",
        "--iso",
        "300",
        "--no-cap",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(
        open.contains("open: ") && open.contains("not capped at the volume's bounds"),
        "{open}"
    );
    let output = medxr(&[
        "mesh",
        "--iso",
        "300",
        "--out",
        dir.join("bone.xyz").to_str().unwrap(),
    ]);
    assert!(!output.status.success());
    assert!(String::from_utf8_lossy(&output.stderr).contains("write .stl, .obj, .ply or .glb"));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn mesh_labels_writes_one_closed_surface_per_label() {
    use glam::DVec3;
    use medxr_volume::{Geometry, Modality, Rescale, Volume, Voxels};
    let dir = scratch_dir("labels");
    // Two boxes, the second touching the grid's border (it must close there too).
    let g = Geometry::axis_aligned([20, 16, 12], DVec3::ONE, DVec3::ZERO).unwrap();
    let mut v = Vec::new();
    for k in 0..12 {
        for j in 0..16 {
            for i in 0..20 {
                v.push(
                    if (3..9).contains(&i) && (4..12).contains(&j) && (2..10).contains(&k) {
                        1u8
                    } else if i >= 14 {
                        2
                    } else {
                        0
                    },
                );
            }
        }
    }
    let labels = Volume::new(
        g,
        Voxels::U8(v),
        Rescale::IDENTITY,
        Modality::Other,
        "labels",
    )
    .unwrap();
    let input = dir.join("labels.nrrd");
    medxr_volume::write::write_nrrd(&labels, &input, true).unwrap();
    let out = dir.join("organ.stl");
    let output = medxr(&[
        "mesh",
        input.to_str().unwrap(),
        "--labels",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(
        output.status.success(),
        "stderr: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    let report = String::from_utf8_lossy(&output.stdout);
    assert_eq!(
        report.lines().filter(|l| l.contains("closed")).count(),
        2,
        "{report}"
    );
    for label in [1, 2] {
        let bytes = std::fs::read(dir.join(format!("organ-{label}.stl"))).unwrap();
        assert!(u32::from_le_bytes(bytes[80..84].try_into().unwrap()) > 100);
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn segment_grows_the_phantom_tumour_appends_segments_and_prints_their_volume() {
    let dir = scratch_dir("segment");
    let out = dir.join("phantom.seg.nrrd");
    let out_arg = out.to_str().unwrap();
    // The tumour: centre (-80, 0, 40) mm, radius 10 mm, 60 HU, inside -800 HU lung.
    let output = medxr(&[
        "segment",
        "--grow=-80,0,40:-500:3071",
        "--name",
        "tumour",
        "--color",
        "1,0,0",
        "--out",
        out_arg,
    ]);
    assert!(
        output.status.success(),
        "stderr: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    let stdout = String::from_utf8(output.stdout).unwrap();
    let first = stdout.lines().next().unwrap();
    // The voxels whose centres lie in the 4.19 ml sphere, 3.906 mm³ each.
    assert_eq!(
        first, "segment \"tumour\" (label 1): 1104 voxels, 4.312 ml",
        "{stdout}"
    );
    assert!(
        stdout.contains("HU mean 60.0, min 60.0, max 60.0"),
        "{stdout}"
    );

    let output = medxr(&[
        "segment",
        "--threshold",
        "-900:-700",
        "--keep-largest",
        "--close",
        "3",
        "--fill-holes",
        "--name",
        "lung",
        "--out",
        out_arg,
    ]);
    assert!(
        output.status.success(),
        "stderr: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    let stdout = String::from_utf8(output.stdout).unwrap();
    assert!(
        stdout.contains("segment \"lung\" (label 2)")
            && stdout.contains("took 1104 voxels from other segments"),
        "{stdout}"
    );
    assert!(stdout.ends_with("(2 segments)\n"), "{stdout}");

    let map = medxr_segmentation::io::read_labels(&out, Some(&medxr_volume::phantom::geometry()))
        .unwrap();
    let names: Vec<(&str, [f32; 3])> = map
        .segments()
        .iter()
        .map(|s| (s.name.as_str(), s.color))
        .collect();
    assert_eq!(names[0], ("tumour", [1.0, 0.0, 0.0]));
    assert_eq!(names[1].0, "lung");

    for (args, message) in [
        (
            vec![
                "segment",
                "--grow=-80,0,40:-500:3071",
                "--name",
                "tumour",
                "--out",
                out_arg,
            ],
            "there is already a segment named \"tumour\"",
        ),
        (
            vec![
                "segment",
                "--grow=900,0,0:0:1",
                "--name",
                "x",
                "--out",
                out_arg,
            ],
            "--grow: the seed (900, 0, 0) mm is outside the volume",
        ),
        (
            vec![
                "segment",
                "--grow=-80,0,40:100:200",
                "--name",
                "x",
                "--out",
                out_arg,
            ],
            "outside the interval [100, 200]",
        ),
        (
            vec![
                "segment",
                "--threshold",
                "5:1",
                "--name",
                "x",
                "--out",
                out_arg,
            ],
            "--threshold: the interval 5:1 is empty",
        ),
        (
            vec![
                "segment",
                "--threshold",
                "0:1",
                "--name",
                "x",
                "--out",
                "/tmp/x.nrrd",
            ],
            "must be a Slicer segmentation (.seg.nrrd)",
        ),
    ] {
        let output = medxr(&args);
        assert!(!output.status.success());
        let stderr = String::from_utf8(output.stderr).unwrap();
        assert_eq!(stderr.trim_end().lines().count(), 1, "{stderr}");
        assert!(stderr.contains(message), "{args:?}: {stderr}");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn segment_grows_the_chest_ct_tumour_close_to_its_mask() {
    let Some(data) = shared_data("ct-chest-nrrd") else {
        return;
    };
    let dir = scratch_dir("segment-ct");
    let out = dir.join("tumour.seg.nrrd");
    let image = data.join("lung1_image.nrrd");
    let output = medxr(&[
        "segment",
        image.to_str().unwrap(),
        "--grow=-21.67,-120.26,-612.5:-300:200",
        "--name",
        "tumour",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(
        output.status.success(),
        "stderr: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    let stdout = String::from_utf8(output.stdout).unwrap();
    assert!(
        stdout.starts_with("segment \"tumour\" (label 1): 876 voxels, 1.425 ml"),
        "{stdout}"
    );
    let ct = medxr_volume::open(&image, &Default::default()).unwrap();
    let grown = medxr_segmentation::io::read_labels(&out, Some(&ct.geometry)).unwrap();
    let truth =
        medxr_segmentation::io::read_labels(&data.join("lung1_label.nrrd"), Some(&ct.geometry))
            .unwrap();
    let score = medxr_volume::masks::dice(&grown.mask(1), &truth.mask(1));
    println!("Dice {score:.3} against lung1_label.nrrd");
    assert!(score > 0.8, "Dice {score}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn plan_path_reports_a_biopsy_paths_clearance_from_the_phantoms_ribs_and_writes_a_slicer_line() {
    let dir = scratch_dir("plan-path");
    let markups = dir.join("biopsy.mrk.json");
    let report = medxr_ok(&[
        "plan-path",
        "--entry",
        "-80,-97,40",
        "--target",
        "-80,0,40",
        "--diameter",
        "2",
        "--name",
        "biopsy",
        "--json",
        "--out-markups",
        markups.to_str().unwrap(),
    ]);
    let report: serde_json::Value = serde_json::from_str(&report).unwrap();
    assert_eq!(report["length_mm"], 97.0);
    assert_eq!(report["angles_deg"]["P"], 0.0);
    let structure = |name: &str| {
        report["structures"]
            .as_array()
            .unwrap()
            .iter()
            .find(|s| s["structure"] == name)
            .unwrap_or_else(|| panic!("no {name} in {report}"))
            .clone()
    };
    // 10 mm above the rib's 5 mm tube where it passes over it, less the needle's 1 mm radius.
    let rib = structure("rib");
    let to_rib = rib["distance_mm"].as_f64().unwrap();
    assert!((to_rib - 4.0).abs() < 0.5, "{rib}");
    assert!(!rib["within_margin_mm"].as_array().unwrap().is_empty());
    assert_eq!(structure("tumour")["crosses"], true);
    let read = medxr_rehearsal::markups::from_markups_json(
        &std::fs::read_to_string(&markups).unwrap(),
        0.0,
    )
    .unwrap();
    assert_eq!(read.len(), 1);
    assert_eq!(read[0].name, "biopsy");
    assert_eq!(read[0].entry, glam::DVec3::new(-80.0, -97.0, 40.0));
    assert_eq!(read[0].diameter_mm, 2.0);
    assert_eq!(
        stderr_of(&["plan-path", "--entry", "1,2,3", "--target", "1,2,3"]),
        "medxr: plan-path: the entry and the target are the same point\n"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn resect_reports_the_volume_a_burr_removes_per_structure_and_saves_it_as_a_segment() {
    let dir = scratch_dir("resect");
    let out = dir.join("removed.seg.nrrd");
    // A 10 mm burr 50 mm through the phantom's right lung: the capsule's 4.451 ml, all lung.
    let report = medxr_ok(&[
        "resect",
        "--burr",
        "10",
        "--stroke",
        "-80,-30,0;-80,20,0",
        "--json",
        "--out",
        out.to_str().unwrap(),
    ]);
    let report: serde_json::Value = serde_json::from_str(&report).unwrap();
    let removed = report["removed_ml"].as_f64().unwrap();
    let capsule =
        (std::f64::consts::PI * 25.0 * 50.0 + 4.0 / 3.0 * std::f64::consts::PI * 125.0) / 1000.0;
    assert!((removed / capsule - 1.0).abs() < 0.02, "{report}");
    assert_eq!(
        report["per_structure_ml"][0]["structure"], "lung",
        "{report}"
    );
    let saved = medxr_segmentation::io::read_labels(&out, None).unwrap();
    let segment = saved.segment_named("removed").unwrap().value;
    let voxels = saved.labels().iter().filter(|&&l| l == segment).count();
    let voxel_ml = 1.25 * 1.25 * 2.5 / 1000.0;
    // The segment holds whole voxels (those more than half removed): on the phantom's 2.5 mm
    // slices, across a 10 mm burr, 1272 of them are 12 % more than the swept volume.
    let saved_ml = voxels as f64 * voxel_ml;
    assert!(
        (saved_ml / capsule - 1.0).abs() < 0.15,
        "{voxels} voxels, {saved_ml} ml"
    );
    // Through a rib, protected: it keeps every voxel and the stroke says it touched it.
    let text = medxr_ok(&[
        "resect",
        "--burr",
        "12",
        "--stroke",
        "-80,-92.8,30;-80,-62.8,30",
        "--protect",
        "rib",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(text.contains("touched protected structures"), "{text}");
    assert!(!text.contains("  rib:"), "{text}");
    assert!(
        stderr_of(&[
            "resect",
            "--burr",
            "4",
            "--stroke",
            "0,0,0",
            "--protect",
            "ribs",
            "--out",
            out.to_str().unwrap()
        ])
        .starts_with("medxr: --protect \"ribs\": no such structure (there are: couch,")
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn an_installed_binary_finds_the_sample_lessons_in_its_share_folder_by_name() {
    // The layout the .deb installs: usr/bin/medxr and usr/share/medxr/assets.
    let root = scratch_dir("installed");
    let lessons = root.join("usr/share/medxr/assets/lessons");
    std::fs::create_dir_all(&lessons).unwrap();
    std::fs::create_dir_all(root.join("usr/bin")).unwrap();
    let source =
        std::path::PathBuf::from(std::env::var_os("CARGO_MANIFEST_DIR").expect("run by cargo"));
    std::fs::copy(
        source.join("assets/lessons/phantom-thorax.toml"),
        lessons.join("phantom-thorax.toml"),
    )
    .unwrap();
    let binary = root.join("usr/bin/medxr");
    std::fs::hard_link(env!("CARGO_BIN_EXE_medxr"), &binary)
        .or_else(|_| std::fs::copy(env!("CARGO_BIN_EXE_medxr"), &binary).map(drop))
        .unwrap();
    let elsewhere = root.join("work");
    std::fs::create_dir_all(&elsewhere).unwrap();
    let run = |lesson: &str| {
        Command::new(&binary)
            .args(["lesson", "check", lesson])
            .current_dir(&elsewhere)
            .env_remove("MEDXR_DATA_DIR")
            .output()
            .unwrap()
    };
    let found = run("phantom-thorax");
    assert!(
        found.status.success(),
        "{}",
        String::from_utf8_lossy(&found.stderr)
    );
    let installed = lessons.canonicalize().unwrap().join("phantom-thorax.toml");
    assert_eq!(
        String::from_utf8_lossy(&found.stdout),
        format!("{}: ok, 7 steps, 4 questions\n", installed.display())
    );
    let missing = run("no-such-lesson");
    assert!(!missing.status.success());
    assert_eq!(
        String::from_utf8_lossy(&missing.stderr),
        "medxr: no-such-lesson: no such lesson file, nor a sample lesson of that name (samples: phantom-thorax)\n"
    );
    std::fs::remove_dir_all(&root).unwrap();
}

#[test]
fn lesson_check_accepts_the_samples_and_reports_broken_lessons_by_line_and_field() {
    let sample =
        std::path::PathBuf::from(std::env::var_os("CARGO_MANIFEST_DIR").expect("run by cargo"))
            .join("assets/lessons/phantom-thorax.toml");
    let output = medxr(&["lesson", "check", sample.to_str().unwrap()]);
    assert!(
        output.status.success(),
        "stderr: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    assert!(
        String::from_utf8(output.stdout)
            .unwrap()
            .ends_with("ok, 7 steps, 4 questions\n")
    );

    let dir = scratch_dir("lesson");
    let text = std::fs::read_to_string(&sample).unwrap();
    for (broken, expected) in [
        (
            text.replace(
                "preset = \"ct-bone\"\ncamera = { view = \"anterior\", zoom = 1.0 }",
                "preset = \"ct-bone\"\ncamera = { view = \"anterior\", zoom = \"far\" }",
            ),
            "line 14, field `camera`: invalid type",
        ),
        (
            text.replace("answer = 1", "answer = 5"),
            "line 28, field `step[1].question.answer`: answer 5 is not an option (0 to 1)",
        ),
        (
            text.replace("structure = \"tumour\"", "structure = \"liver\""),
            "line 59, field `step[4].question.structure`: no structure named \"liver\"",
        ),
        (
            text.replace("volume = \"phantom\"", "volume = \"missing/ct.nrrd\""),
            "line 7, field `dataset.volume`: the dataset",
        ),
    ] {
        let path = dir.join("broken.toml");
        std::fs::write(&path, broken).unwrap();
        let output = medxr(&["lesson", "check", path.to_str().unwrap()]);
        assert!(!output.status.success());
        let stderr = String::from_utf8(output.stderr).unwrap();
        assert!(
            stderr.contains(expected),
            "expected {expected:?} in {stderr}"
        );
        assert!(
            stderr
                .lines()
                .all(|l| l.starts_with("medxr: ") && l.contains("broken.toml")),
            "{stderr}"
        );
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn mesh_writes_a_segmentations_labels_into_one_glb_with_their_names_and_colours() {
    let dir = scratch_dir("glb");
    let seg = dir.join("tumour.seg.nrrd");
    medxr_ok(&[
        "segment",
        "--grow=-80,0,40:-500:3071",
        "--name",
        "tumour",
        "--color",
        "1,0.5,0",
        "--out",
        seg.to_str().unwrap(),
    ]);
    let glb = dir.join("tumour.glb");
    medxr_ok(&[
        "mesh",
        seg.to_str().unwrap(),
        "--labels",
        "--smooth",
        "bilateral",
        "--decimate",
        "0.5",
        "--out",
        glb.to_str().unwrap(),
    ]);
    let bytes = std::fs::read(&glb).unwrap();
    assert_eq!(&bytes[0..4], b"glTF");
    let json_len = u32::from_le_bytes(bytes[12..16].try_into().unwrap()) as usize;
    let doc: serde_json::Value = serde_json::from_slice(&bytes[20..20 + json_len]).unwrap();
    assert_eq!(doc["nodes"][0]["name"], "tumour");
    let red = doc["materials"][0]["pbrMetallicRoughness"]["baseColorFactor"][0]
        .as_f64()
        .unwrap();
    assert_eq!(red, 1.0, "sRGB 1 is linear 1");
    // The 10 mm sphere at (-80, 0, 40) LPS mm: x = L/1000, y = S/1000, z = -P/1000 (metres).
    let max: Vec<f64> = doc["accessors"][0]["max"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    assert!(
        (max[0] + 0.070).abs() < 0.001
            && (max[1] - 0.050).abs() < 0.002
            && (max[2] - 0.010).abs() < 0.001,
        "{max:?}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn mesh_multi_material_writes_every_interface_once_with_the_two_labels_it_separates() {
    let dir = scratch_dir("mm");
    let seg = dir.join("two.seg.nrrd");
    let seg_arg = seg.to_str().unwrap();
    // The right lung, holes filled (so it holds the tumour's place), then the tumour inside it.
    for args in [
        vec![
            "segment",
            "--grow=-80,-30,35:-900:-700",
            "--fill-holes",
            "--name",
            "lung",
            "--out",
            seg_arg,
        ],
        vec![
            "segment",
            "--grow=-80,0,40:-500:3071",
            "--name",
            "tumour",
            "--out",
            seg_arg,
        ],
    ] {
        let output = medxr(&args);
        assert!(
            output.status.success(),
            "{}",
            String::from_utf8_lossy(&output.stderr)
        );
    }
    let ply = dir.join("both.ply");
    medxr_ok(&[
        "mesh",
        seg_arg,
        "--labels",
        "--multi-material",
        "--out",
        ply.to_str().unwrap(),
    ]);
    let bytes = std::fs::read(&ply).unwrap();
    let end = bytes
        .windows(11)
        .position(|w| w == b"end_header\n")
        .unwrap()
        + 11;
    let header = std::str::from_utf8(&bytes[..end]).unwrap();
    assert!(
        header.contains("property int label_inside\nproperty int label_outside\n"),
        "{header}"
    );
    let count = |element: &str| -> usize {
        header
            .lines()
            .find_map(|l| l.strip_prefix(&format!("element {element} ")))
            .unwrap()
            .parse()
            .unwrap()
    };
    let (vertices, faces) = (count("vertex"), count("face"));
    let mut at = end + vertices * 24;
    let mut pairs = std::collections::BTreeMap::new();
    for _ in 0..faces {
        let label = |o: usize| i32::from_le_bytes(bytes[o..o + 4].try_into().unwrap());
        *pairs
            .entry((label(at + 13), label(at + 17)))
            .or_insert(0usize) += 1;
        at += 21;
    }
    assert_eq!(at, bytes.len());
    // Lung is label 1, the tumour 2: each face lies between lung and background or between
    // tumour and lung (either way round, as the face's normal points), and nowhere else.
    let unordered: std::collections::BTreeSet<(i32, i32)> =
        pairs.keys().map(|&(a, b)| (a.min(b), a.max(b))).collect();
    assert_eq!(
        unordered.into_iter().collect::<Vec<_>>(),
        vec![(0, 1), (1, 2)],
        "{pairs:?}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn compare_reports_dice_and_surface_distances_between_a_mesh_and_its_mask() {
    let dir = scratch_dir("compare");
    let seg = dir.join("t.seg.nrrd");
    medxr_ok(&[
        "segment",
        "--grow=-80,0,40:-500:3071",
        "--name",
        "tumour",
        "--out",
        seg.to_str().unwrap(),
    ]);
    medxr_ok(&[
        "mesh",
        seg.to_str().unwrap(),
        "--labels",
        "--out",
        dir.join("t.ply").to_str().unwrap(),
    ]);
    let output = medxr(&[
        "compare",
        dir.join("t-1.ply").to_str().unwrap(),
        seg.to_str().unwrap(),
        "--json",
    ]);
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let metrics: serde_json::Value = serde_json::from_slice(&output.stdout).unwrap();
    assert_eq!(metrics["dice"].as_f64(), Some(1.0), "{metrics}");
    assert_eq!(metrics["a_vox"].as_f64(), Some(1.0), "{metrics}");
    assert_eq!(metrics["a_total"].as_f64(), Some(1.0), "{metrics}");
    assert_eq!(
        metrics["hausdorff_mm"].as_f64(),
        Some(0.0),
        "the mask's surface is this mesh"
    );
    // The 10 mm tumour: 4.19 ml as a sphere; its voxel surface encloses a little less.
    assert!(
        (metrics["volume_a_ml"].as_f64().unwrap() - 4.19).abs() < 0.2,
        "{metrics}"
    );
    let output = medxr(&[
        "compare",
        dir.join("t-1.ply").to_str().unwrap(),
        dir.join("missing.stl").to_str().unwrap(),
    ]);
    assert!(!output.status.success());
    assert!(String::from_utf8_lossy(&output.stderr).contains("missing.stl: cannot read"));
    let stderr = stderr_of(&[
        "compare",
        dir.join("t-1.ply").to_str().unwrap(),
        seg.to_str().unwrap(),
        "--weights",
        "0,0",
    ]);
    assert!(
        stderr.starts_with("medxr: --weights takes two non-negative numbers"),
        "{stderr}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The two crashes once found on malformed meshes: each is now one error line and exit code 1.
#[test]
fn compare_answers_malformed_meshes_with_one_error_line() {
    let dir = scratch_dir("compare-malformed");
    let obj = dir.join("bad.obj");
    std::fs::write(&obj, "v 0 0 0\nv 1 2\nf 1 2 3\n").unwrap();
    let ply = dir.join("huge.ply");
    let header = "ply\nformat binary_little_endian 1.0\nelement vertex 4611686018427387904\n\
        property float x\nproperty float y\nproperty float z\nend_header\n";
    std::fs::write(&ply, [header.as_bytes(), &[0u8; 36]].concat()).unwrap();
    for (path, problem) in [
        (&obj, "bad.obj: line 2: 3 numbers expected, 2 found"),
        (
            &ply,
            "huge.ply: declares 4611686018427387904 vertex items but the data cannot hold them",
        ),
    ] {
        let output = medxr(&["compare", path.to_str().unwrap(), path.to_str().unwrap()]);
        assert_eq!(output.status.code(), Some(1), "{path:?}");
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert_eq!(stderr.lines().count(), 1, "{stderr}");
        assert!(
            stderr.starts_with("medxr: ") && stderr.trim_end().ends_with(problem),
            "{stderr}"
        );
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn batch_meshes_every_case_writes_metrics_and_resumes() {
    let dir = std::env::temp_dir().join(format!("medxr-cli-batch-{}", std::process::id()));
    let (cases, out) = (dir.join("kits"), dir.join("meshes"));
    // Three cases, each a ball of label 1 (kidney) with a smaller ball of label 2 (tumour); a
    // comma in a case's name is quoted in the CSV.
    for (name, radius) in [
        ("case_00000", 8.0),
        ("case_00001", 10.0),
        ("case_00002,b", 12.0),
    ] {
        common::write_ball_case(&cases.join(name), radius);
    }
    std::fs::create_dir_all(cases.join("case_00003")).unwrap(); // no label map
    let args = [
        "batch",
        cases.to_str().unwrap(),
        "--pipeline",
        "model3",
        "--out",
        out.to_str().unwrap(),
    ];
    let output = medxr(&args);
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let stdout = String::from_utf8(output.stdout).unwrap();
    assert!(
        stdout.starts_with("4 cases: 3 done now, 0 already done, 1 failed"),
        "{stdout}"
    );
    assert!(stdout.contains("case_00003: no label map"), "{stdout}");
    let csv = std::fs::read_to_string(out.join("metrics.csv")).unwrap();
    let mut table = csv::Reader::from_reader(csv.as_bytes());
    let header: Vec<String> = table.headers().unwrap().iter().map(String::from).collect();
    let rows: Vec<Vec<String>> = table
        .records()
        .map(|r| r.unwrap().iter().map(String::from).collect())
        .collect();
    assert_eq!(rows.len(), 6, "two labels in each of three cases:\n{csv}");
    assert!(csv.contains("\n\"case_00002,b\",1,"), "quoted:\n{csv}");
    assert_eq!(rows[4][0], "case_00002,b");
    let column = |name: &str| header.iter().position(|h| *h == name).unwrap();
    for row in &rows {
        let dice: f64 = row[column("dice")].parse().unwrap();
        assert!(dice > 0.95, "{row:?}");
        let a_vox: f64 = row[column("a_vox")].parse().unwrap();
        let a_total: f64 = row[column("a_total")].parse().unwrap();
        // Most of the box around the label agrees; the default weights average the two.
        assert!(a_vox > 0.95 && a_vox <= 1.0, "{row:?}");
        assert!((a_total - (dice + a_vox) / 2.0).abs() < 1e-4, "{row:?}");
        assert_eq!(row[column("closed")], "true", "closed: {row:?}");
    }
    assert!(out.join("case_00001/label-2.ply").exists());
    // A second run finds them all done.
    let stdout = String::from_utf8(medxr(&args).stdout).unwrap();
    assert!(
        stdout.starts_with("4 cases: 0 done now, 3 already done, 1 failed"),
        "{stdout}"
    );
    assert_eq!(
        std::fs::read_to_string(out.join("metrics.csv")).unwrap(),
        csv
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn mesh_builds_the_closed_surface_of_an_rtstruct_roi_from_its_contours() {
    let Some(rt) = shared_data("rt/rtstruct.dcm") else {
        return;
    };
    let out = std::env::temp_dir().join(format!("medxr-roi-{}.stl", std::process::id()));
    // "patient": three 400 x 300 mm rectangles at S = -200, -190 and -180 mm: three 10 mm
    // slabs, 3600 mL, the surface's corners rounded within a pixel.
    let output = medxr(&[
        "mesh",
        rt.to_str().unwrap(),
        "--roi",
        "patient",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let stdout = String::from_utf8(output.stdout).unwrap();
    assert!(
        stdout.contains("ROI \"patient\": 3 planes of contours")
            && stdout.contains("closed; enclosed volume 3600.0")
            && stdout.contains("contour stack 3600.000 mL"),
        "{stdout}"
    );
    let output = medxr(&[
        "mesh",
        rt.to_str().unwrap(),
        "--roi",
        "liver",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(
        String::from_utf8(output.stderr)
            .unwrap()
            .contains("no ROI \"liver\"; it has patient (1), Isocenter 1 (2), Isocenter 2 (3)")
    );
    std::fs::remove_file(&out).unwrap();
}

#[test]
fn drr_writes_the_optical_length_on_the_detector_and_names_bad_geometry() {
    let dir = scratch_dir("drr");
    let (png, raw) = (dir.join("drr.png"), dir.join("drr.nrrd"));
    let output = medxr(&[
        "drr",
        "--gantry",
        "90",
        "--isocenter",
        "0,0,0",
        "--pixels",
        "64x64",
        "--jaws=-50,50,-50,50",
        "--out",
        png.to_str().unwrap(),
        "--out-raw",
        raw.to_str().unwrap(),
    ]);
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(
        stdout.contains("DRR 64x64 px") && stdout.contains("gantry 90.0"),
        "{stdout}"
    );
    let image = medxr_volume::open(&raw, &Default::default()).unwrap();
    // The detector sits 500 mm beyond the isocentre, on the patient's right, facing the source.
    let g = &image.geometry;
    assert_eq!(g.size, [64, 64, 1]);
    let centre = g.index_to_lps(glam::DVec3::new(31.5, 31.5, 0.0));
    assert!(
        (centre - glam::DVec3::new(-500.0, 0.0, 0.0)).length() < 1e-6,
        "{centre}"
    );
    // A lateral ray through the middle crosses 340 mm of torso (fat, muscle, lung, heart...):
    // at least the 24 mm of fat at 0.018/mm, and never more than all of it as bone.
    let middle = image.value(32, 32, 0);
    assert!(middle > 2.0 && middle < 0.04 * 340.0, "{middle}");
    // The corners look past the phantom's ends at the detector's scale: nothing attenuates.
    assert_eq!(image.value(0, 0, 0), 0.0);
    let (w, h, _) = decode_png(&png);
    assert_eq!((w, h), (64, 64));
    let bad = stderr_of(&["drr", "--pixels", "0x64", "--out", png.to_str().unwrap()]);
    assert!(bad.contains("0x64 pixels"));
    let gpu_siddon = stderr_of(&[
        "drr",
        "--siddon",
        "--backend",
        "gpu",
        "--out",
        png.to_str().unwrap(),
    ]);
    assert!(gpu_siddon.contains("--siddon runs on the CPU"));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn rt_lists_beams_with_their_ssd_on_the_body_and_the_plans_own() {
    let Some(plan) = shared_data("rt/06MV_plan.dcm") else {
        return;
    };
    let dir = scratch_dir("rt");
    let ct = dir.join("phantom.nrrd");
    medxr_volume::write::write_nrrd(&medxr_volume::phantom::generate(), &ct, false).unwrap();
    let output = medxr(&[
        "rt",
        "--plan",
        plan.to_str().unwrap(),
        "--ct",
        ct.to_str().unwrap(),
        "--json",
    ]);
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let json: serde_json::Value = serde_json::from_slice(&output.stdout).unwrap();
    let beams = json["beams"].as_array().unwrap();
    assert_eq!(beams.len(), 10);
    // Every beam is anterior with its isocentre 200 mm in front of the phantom's centre: the
    // phantom's skin is 110 mm in front, so 1090 mm from the source (the plan's 900 mm is for
    // the water tank it was made on).
    for beam in beams {
        assert!(
            (beam["ssd_mm"].as_f64().unwrap() - 1090.0).abs() < 0.5,
            "{beam}"
        );
        assert_eq!(beam["plan_ssd_mm"].as_f64(), Some(900.0));
        assert_eq!(beam["source_mm"], serde_json::json!([0.0, -1200.0, 0.0]));
    }
    let areas: Vec<f64> = beams
        .iter()
        .map(|b| b["field_area_cm2"].as_f64().unwrap())
        .collect();
    assert_eq!(areas[..3], [4.0, 9.0, 16.0]);
    assert_eq!(json["skin"], "CT body at -500 HU");
    let text = medxr(&["rt", "--plan", plan.to_str().unwrap()]);
    assert!(String::from_utf8_lossy(&text.stdout).contains("beam 6 \"10x10\": gantry 0.0"));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn smooth_body_reports_displacements_and_volume_and_writes_the_surface() {
    let dir = scratch_dir("smooth");
    let out = dir.join("body.ply");
    let output = medxr(&[
        "smooth-body",
        "--angles",
        "72",
        "--slices",
        "10:100",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(
        stdout.contains("traced 128 slices at 72 angles"),
        "{stdout}"
    );
    // The phantom does not breathe: its elliptical cylinder barely moves.
    let line = stdout.lines().find(|l| l.starts_with("volume")).unwrap();
    let change: f64 = line
        .split('(')
        .nth(1)
        .unwrap()
        .trim_end_matches(" %)")
        .parse()
        .unwrap();
    assert!(change.abs() < 0.1, "{line}");
    let mesh = medxr_mesh::readers::read(&out).unwrap();
    assert!(medxr_mesh::measure::topology(&mesh).is_closed_manifold());
    let bad = stderr_of(&[
        "smooth-body",
        "--slices",
        "10:500",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(bad.contains("outside the 128 slices"));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn drr_blends_a_structure_surface_in_its_colour() {
    let Some(structures) = shared_data("rt/rtstruct.dcm") else {
        return;
    };
    let dir = scratch_dir("blend");
    let (plain, blended) = (dir.join("plain.png"), dir.join("blended.png"));
    // The ROI "patient" is a 400x300 mm box 20 mm thick at z -200..-180; the phantom ends at
    // z -160, so a beam from the feet (couch 90, gantry 90) looks at the box face on; a weak
    // attenuation keeps the DRR from saturating along the phantom's length.
    let common = [
        "drr",
        "--gantry",
        "90",
        "--couch",
        "90",
        "--isocenter",
        "0,0,-190",
        "--pixels",
        "64x64",
        "--mu-water",
        "0.001",
        "--structures",
        structures.to_str().unwrap(),
    ];
    let run = |extra: &[&str], out: &std::path::Path| {
        let mut args: Vec<&str> = common.to_vec();
        args.extend_from_slice(extra);
        args.extend_from_slice(&["--out", out.to_str().unwrap()]);
        let output = medxr(&args);
        assert!(
            output.status.success(),
            "{}",
            String::from_utf8_lossy(&output.stderr)
        );
        decode_png(out).2
    };
    let a = run(&[], &plain);
    let b = run(&["--blend-roi", "patient", "--blend-weight", "1"], &blended);
    // Where the box is seen the surface adds its colour; the pixel never darkens.
    let centre = 4 * (32 * 64 + 32);
    assert!(
        b[centre..centre + 3] != a[centre..centre + 3],
        "{:?} {:?}",
        &a[centre..centre + 4],
        &b[centre..centre + 4]
    );
    assert!((0..a.len()).all(|n| b[n] >= a[n]));
    let missing = stderr_of(&[
        "drr",
        "--structures",
        structures.to_str().unwrap(),
        "--blend-roi",
        "liver",
        "--out",
        plain.to_str().unwrap(),
    ]);
    assert!(missing.contains("no ROI \"liver\""));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn replaying_the_shipped_recording_measures_the_phantoms_tumour_diameter() {
    let recording =
        std::path::PathBuf::from(std::env::var_os("CARGO_MANIFEST_DIR").expect("run by cargo"))
            .join("assets/recordings/measure-tumour.json");
    let output = medxr(&["replay", recording.to_str().unwrap(), "--headless"]);
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let stdout = String::from_utf8_lossy(&output.stdout);
    // Two trigger presses, each wobbling across the press threshold, make exactly two picks.
    assert_eq!(stdout.matches("select (Right hand)").count(), 2, "{stdout}");
    let line = stdout.lines().find(|l| l.contains("distance")).unwrap();
    let mm: f64 = line
        .split("distance ")
        .nth(1)
        .unwrap()
        .split(' ')
        .next()
        .unwrap()
        .parse()
        .unwrap();
    let diameter = 2.0 * medxr_volume::phantom::anatomy::TUMOUR_RADIUS;
    assert!((mm - diameter).abs() < 0.5, "{line}");
    let missing = stderr_of(&["replay", "no-such-recording.json", "--headless"]);
    assert!(missing.contains("no-such-recording.json: cannot read"));
}

#[test]
fn replay_screenshots_show_the_picked_points_on_the_surface_they_measured() {
    let recording =
        std::path::PathBuf::from(std::env::var_os("CARGO_MANIFEST_DIR").expect("run by cargo"))
            .join("assets/recordings/measure-tumour.json");
    let dir = std::env::temp_dir().join(format!("medxr-shots-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let stdout = medxr_ok(&[
        "replay",
        recording.to_str().unwrap(),
        "--headless",
        "--screenshots",
        dir.to_str().unwrap(),
    ]);
    let mut names: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    // Event numbers: the first select is event 0, its pick 1; the second select 2, pick 3 and
    // the distance 4.
    assert_eq!(
        names,
        ["001-pick.png", "003-pick.png", "004-distance.png"],
        "{stdout}"
    );
    let decoder = png::Decoder::new(std::io::BufReader::new(
        std::fs::File::open(dir.join("004-distance.png")).unwrap(),
    ));
    let mut reader = decoder.read_info().unwrap();
    let mut rgba = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut rgba).unwrap();
    let (w, h) = (info.width as usize, info.height as usize);
    let pixel = |x: usize, y: usize| &rgba[(y * w + x) * 4..(y * w + x) * 4 + 3];
    // The two markers (unlit green) either side of the tumour, which fills the middle.
    let green: Vec<usize> = (0..h)
        .flat_map(|y| (0..w).map(move |x| (x, y)))
        .filter(|&(x, y)| pixel(x, y) == [0, 255, 0])
        .map(|(x, _)| x)
        .collect();
    assert!(
        green.iter().any(|&x| x < w / 2 - 40),
        "no marker on the left"
    );
    assert!(
        green.iter().any(|&x| x > w / 2 + 40),
        "no marker on the right"
    );
    let centre = pixel(w / 2, h / 2);
    assert!(
        centre.iter().all(|&c| c > 150),
        "the tumour's surface: {centre:?}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Runs `medxr --xr` for `seconds` on a private Xvfb with `XR_RUNTIME_JSON` set to `runtime`:
/// its stderr and whether it was still running, or None (and why, printed) without Xvfb.
fn xr_viewer_under_xvfb(runtime: &std::path::Path, seconds: u64) -> Option<(String, bool)> {
    use std::io::BufRead;
    // A private X server; -displayfd prints the display number it took.
    let Ok(mut xvfb) = Command::new("Xvfb")
        .args([
            "-displayfd",
            "1",
            "-screen",
            "0",
            "1280x800x24",
            "-nolisten",
            "tcp",
        ])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::null())
        .spawn()
    else {
        println!("skipped: Xvfb is not installed (Debian package xvfb)");
        return None;
    };
    let mut display = String::new();
    std::io::BufReader::new(xvfb.stdout.take().unwrap())
        .read_line(&mut display)
        .unwrap();
    let mut viewer = Command::new(env!("CARGO_BIN_EXE_medxr"))
        .arg("--xr")
        .env("DISPLAY", format!(":{}", display.trim()))
        .env("XR_RUNTIME_JSON", runtime)
        .stderr(std::process::Stdio::piped())
        .stdout(std::process::Stdio::null())
        .spawn()
        .expect("start medxr");
    // The viewer keeps running: give it time to open its window, then stop it and the server.
    std::thread::sleep(std::time::Duration::from_secs(seconds));
    let still_running = viewer.try_wait().unwrap().is_none();
    let _ = viewer.kill();
    let output = viewer.wait_with_output().unwrap();
    let _ = xvfb.kill();
    let _ = xvfb.wait();
    Some((
        String::from_utf8_lossy(&output.stderr).into_owned(),
        still_running,
    ))
}

/// The lines of medxr's own that mention OpenXR (Bevy's log lines start with a time stamp).
fn openxr_lines(stderr: &str) -> Vec<&str> {
    stderr
        .lines()
        .filter(|l| l.starts_with("medxr:") && l.contains("OpenXR"))
        .collect()
}

#[test]
fn xr_without_a_runtime_says_so_in_one_line_and_runs_on_the_desktop() {
    let Some((stderr, still_running)) =
        xr_viewer_under_xvfb(std::path::Path::new("/nonexistent/active_runtime.json"), 12)
    else {
        return;
    };
    let lines = openxr_lines(&stderr);
    assert_eq!(lines.len(), 1, "{stderr}");
    assert!(
        lines[0].starts_with("medxr: no OpenXR runtime")
            && lines[0].ends_with("continuing on the desktop"),
        "{}",
        lines[0]
    );
    assert!(
        still_running,
        "the desktop viewer should still be running: {stderr}"
    );
}

#[test]
fn xr_with_a_runtime_that_cannot_start_says_so_and_runs_on_the_desktop() {
    if !std::path::Path::new("/usr/lib/x86_64-linux-gnu/libopenxr_loader.so").exists() {
        println!("skipped: the OpenXR loader is not installed (Debian package libopenxr-dev)");
        return;
    }
    // An active-runtime manifest whose library is missing: the loader finds the runtime, the
    // session cannot start.
    let dir = std::env::temp_dir().join(format!("medxr-xr-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let manifest = dir.join("broken_runtime.json");
    std::fs::write(
        &manifest,
        r#"{"file_format_version": "1.0.0", "runtime": {"name": "missing", "library_path": "/nonexistent/libmissing_openxr.so"}}"#,
    )
    .unwrap();
    let Some((stderr, still_running)) = xr_viewer_under_xvfb(&manifest, 12) else {
        return;
    };
    let lines = openxr_lines(&stderr);
    assert_eq!(lines.len(), 1, "{stderr}");
    assert_eq!(
        lines[0],
        format!(
            "medxr: the OpenXR runtime {} could not start a session (see the error above); continuing on the desktop",
            manifest.display()
        ),
        "{stderr}"
    );
    assert!(
        still_running,
        "the desktop viewer should still be running: {stderr}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn xr_on_an_installed_runtime_reaches_a_focused_session_with_two_eyes() {
    // Needs a runtime: Monado's simulated headset with its null compositor
    // (XRT_COMPOSITOR_NULL=1) runs on lavapipe; so does any headset's runtime.
    let Some(manifest) = std::env::var_os("MEDXR_TEST_OPENXR_RUNTIME") else {
        println!(
            "skipped: set MEDXR_TEST_OPENXR_RUNTIME to an OpenXR runtime manifest to run a session"
        );
        return;
    };
    let manifest = std::path::PathBuf::from(manifest);
    let Some((stderr, still_running)) = xr_viewer_under_xvfb(&manifest, 30) else {
        return;
    };
    assert!(still_running, "{stderr}");
    assert!(
        stderr.contains(&format!(
            "medxr: OpenXR runtime {}: the session starts",
            manifest.display()
        )),
        "{stderr}"
    );
    assert!(stderr.contains("entered XR state FOCUSED"), "{stderr}");
    let report = stderr
        .lines()
        .find(|l| l.starts_with("medxr: XR frame time median"))
        .unwrap_or_else(|| panic!("no frame time line: {stderr}"));
    println!("{report}");
    assert!(report.contains("(2 eyes at "), "{report}");
}

#[test]
fn alpha_outlines_a_solid_point_cloud_as_a_closed_surface() {
    let dir = scratch_dir("alpha");
    // A ball of radius 10 mm sampled every 1 mm, as a binary PLY point cloud.
    let points: Vec<[f32; 3]> = (-10..=10)
        .flat_map(|k| {
            (-10..=10).flat_map(move |j| (-10..=10).map(move |i| [i as f32, j as f32, k as f32]))
        })
        .filter(|p| p.iter().map(|c| c * c).sum::<f32>() <= 100.0)
        .collect();
    let mut ply = format!(
        "ply\nformat binary_little_endian 1.0\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\nend_header\n",
        points.len()
    )
    .into_bytes();
    for p in &points {
        for c in p {
            ply.extend_from_slice(&c.to_le_bytes());
        }
    }
    let cloud = dir.join("ball.ply");
    std::fs::write(&cloud, ply).unwrap();
    let out = dir.join("ball.stl");
    let stdout = medxr_ok(&[
        "alpha",
        cloud.to_str().unwrap(),
        "--alpha",
        "1",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(stdout.contains(", closed;"), "{stdout}");
    // Inscribed in the 4.19 mL ball, within a grid step of its surface.
    let ml: f64 = stdout
        .split("enclosed volume ")
        .nth(1)
        .unwrap()
        .split(' ')
        .next()
        .unwrap()
        .parse()
        .unwrap();
    assert!(ml < 4.19 && ml > 0.7 * 4.19, "{stdout}");
    let stderr = stderr_of(&[
        "alpha",
        cloud.to_str().unwrap(),
        "--alpha",
        "0.1",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(stderr.contains("no tetrahedron of the"), "{stderr}");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The Khronos glTF validator's error count and first errors for a `.glb`, or `None` (saying
/// so) where the validator is not installed; scripts/test.sh installs it for CI, where it must be.
fn gltf_validator_errors(glb: &std::path::Path) -> Option<(u64, String)> {
    let validator = std::env::var_os("MEDXR_GLTF_VALIDATOR")
        .map(std::path::PathBuf::from)
        .filter(|v| v.join("package.json").exists());
    let Some(validator) = validator else {
        assert!(
            std::env::var_os("CI").is_none(),
            "CI is set but MEDXR_GLTF_VALIDATOR names no gltf-validator package"
        );
        println!("skipped: set MEDXR_GLTF_VALIDATOR to an npm gltf-validator package");
        return None;
    };
    let script = "const v = require(process.argv[1]);\
        v.validateBytes(new Uint8Array(require('fs').readFileSync(process.argv[2])))\
        .then(r => console.log(JSON.stringify({errors: r.issues.numErrors,\
        first: r.issues.messages.filter(m => m.severity == 0).slice(0, 3)})));";
    let output = Command::new("node")
        .args(["-e", script])
        .arg(&validator)
        .arg(glb)
        .output()
        .expect("run node");
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let report: serde_json::Value = serde_json::from_slice(&output.stdout).unwrap();
    Some((
        report["errors"].as_u64().unwrap(),
        report["first"].to_string(),
    ))
}

#[test]
fn glb_exports_pass_the_khronos_validator() {
    let dir = scratch_dir("glb-validator");
    let raw = dir.join("raw.glb");
    let mut runs = vec![(
        raw.clone(),
        vec!["mesh", "--iso", "300", "--out", raw.to_str().unwrap()],
    )];
    let chest = shared_data("ct-chest-nrrd/lung1_image.nrrd");
    let smoothed = dir.join("smoothed.glb");
    if let Some(chest) = &chest {
        runs.push((
            smoothed.clone(),
            vec![
                "mesh",
                chest.to_str().unwrap(),
                "--iso",
                "300",
                "--smooth",
                "taubin:20",
                "--decimate",
                "0.1",
                "--out",
                smoothed.to_str().unwrap(),
            ],
        ));
    }
    let classes = shared_data("nifti/KmeansTest_T1KmeansPrelimSegmentation.nii.gz");
    let labels = dir.join("labels.glb");
    if let Some(classes) = &classes {
        runs.push((
            labels.clone(),
            vec![
                "mesh",
                classes.to_str().unwrap(),
                "--labels",
                "--out",
                labels.to_str().unwrap(),
            ],
        ));
    }
    for (glb, args) in &runs {
        medxr_ok(args);
        let Some((errors, first)) = gltf_validator_errors(glb) else {
            break;
        };
        assert_eq!(errors, 0, "{}: {first}", glb.display());
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn rt_on_a_real_breast_set_gives_each_beams_ssd_on_the_body_roi_within_2_mm_of_the_plans() {
    let Some(set) = shared_data("rt-breast") else {
        return;
    };
    let path = |name: &str| set.join(name).to_str().unwrap().to_string();
    let output = medxr(&[
        "rt",
        "--plan",
        &path("rtplan.dcm"),
        "--structures",
        &path("rtss.dcm"),
        "--ct",
        &path("ct.0.dcm"),
        "--json",
    ]);
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let json: serde_json::Value = serde_json::from_slice(&output.stdout).unwrap();
    assert_eq!(json["skin"], "ROI BODY");
    let beams = json["beams"].as_array().unwrap();
    let plan: Vec<f64> = beams
        .iter()
        .map(|b| b["plan_ssd_mm"].as_f64().unwrap())
        .collect();
    assert_eq!(plan, [927.0, 944.0, 937.049293093977, 895.049384513678]);
    for beam in beams {
        let (ssd, planned) = (
            beam["ssd_mm"].as_f64().unwrap(),
            beam["plan_ssd_mm"].as_f64().unwrap(),
        );
        assert!((ssd - planned).abs() < 2.0, "{beam}");
    }
}

#[test]
fn every_roi_of_a_real_structure_set_becomes_a_closed_surface_with_its_contour_stack_volume() {
    let Some(rtss) = shared_data("rt-breast/rtss.dcm") else {
        return;
    };
    let dir = scratch_dir("rois");
    // The stack volumes (Σ even-odd area × 3 mm), checked against dicompyler-core's volumes:
    // BODY 14882.1, Breast 400.39, Heart 440.23, Lt Lung 2004.5 mL (it counts pixel centres on
    // the 2.5 mm dose grid, so it differs by up to 1 %).
    let expected = [
        ("BODY", 14880.49),
        ("Borders", 1.29),
        ("Breast", 400.05),
        ("Heart", 439.70),
        ("Lt Lung", 2005.11),
        ("Nodes", 0.67),
        ("Scar", 0.51),
        ("Tumor Bed", 13.16),
        ("Tumor Bed Block", 63.83),
    ];
    for (roi, stack_ml) in expected {
        let out = dir.join(format!("{}.stl", roi.replace(' ', "_")));
        let output = medxr(&[
            "mesh",
            rtss.to_str().unwrap(),
            "--roi",
            roi,
            "--out",
            out.to_str().unwrap(),
        ]);
        let text = String::from_utf8_lossy(&output.stdout);
        assert!(
            output.status.success(),
            "{roi}: {}",
            String::from_utf8_lossy(&output.stderr)
        );
        let mesh = medxr_mesh::readers::read(&out).unwrap();
        assert!(
            medxr_mesh::measure::topology(&mesh).is_closed_manifold(),
            "{roi}: {text}"
        );
        let enclosed = medxr_mesh::measure::enclosed_volume(&mesh) / 1000.0;
        let stack: f64 = text
            .split("contour stack ")
            .nth(1)
            .and_then(|t| t.split(' ').next())
            .and_then(|t| t.parse().ok())
            .unwrap_or_else(|| panic!("{roi}: {text}"));
        assert!((stack - stack_ml).abs() < 0.006, "{roi}: {text}");
        assert!(
            (enclosed / stack - 1.0).abs() < 0.02,
            "{roi}: {enclosed} vs {stack} mL"
        );
    }
    // An ROI without contours is refused by name.
    let areola = medxr(&[
        "mesh",
        rtss.to_str().unwrap(),
        "--roi",
        "Areola",
        "--out",
        dir.join("a.stl").to_str().unwrap(),
    ]);
    assert_eq!(
        String::from_utf8_lossy(&areola.stderr).trim(),
        format!("medxr: {}: ROI \"Areola\" has no contours", rtss.display())
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

/// dicompyler-core 0.5.6's `dvhcalc.get_dvh` on the breast set (bench/dvh_vs_dicompyler.sh runs
/// it): volume cm³, mean, max and D95 in Gy.
const DICOMPYLER_BREAST_SET: [(&str, [f64; 4]); 5] = [
    ("Breast", [400.3875, 5.58195, 14.69, 0.08]),
    ("Heart", [440.23125, 0.647533, 3.1, 0.04]),
    ("Lt Lung", [2004.525, 0.905831, 12.11, 0.05]),
    ("Tumor Bed", [13.06875, 14.291671, 14.57, 14.13]),
    ("Tumor Bed Block", [63.3375, 14.28127, 14.66, 13.85]),
];

#[test]
fn dvh_on_a_real_treatment_set_agrees_with_dicompyler_core() {
    let Some(set) = shared_data("rt-breast") else {
        return;
    };
    let (dose, rtss) = (set.join("rtdose.dcm"), set.join("rtss.dcm"));
    let (dose, rtss) = (dose.to_str().unwrap(), rtss.to_str().unwrap());
    let text = medxr_ok(&[
        "dvh",
        "--dose",
        dose,
        "--structures",
        rtss,
        "--json",
        "--volume-at",
        "10,14",
    ]);
    let json: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(json["dose_summation_type"], "PLAN");
    let rois = json["rois"].as_array().unwrap();
    let names: Vec<&str> = rois.iter().map(|r| r["name"].as_str().unwrap()).collect();
    assert_eq!(
        names,
        [
            "BODY",
            "Borders",
            "Breast",
            "Heart",
            "Lt Lung",
            "Nodes",
            "Scar",
            "Tumor Bed",
            "Tumor Bed Block"
        ],
        "every ROI with contours (Areola has none)"
    );
    for (name, [volume, mean, max, d95]) in DICOMPYLER_BREAST_SET {
        let roi = rois.iter().find(|r| r["name"] == name).unwrap();
        let get = |key: &str| roi[key].as_f64().unwrap();
        let stat = |key: &str| roi["statistics"][key].as_f64().unwrap();
        let close = |a: f64, b: f64, tolerance: f64| (a - b).abs() <= tolerance * b;
        assert!(close(get("volume_cm3"), volume, 0.03), "{name}: {roi}");
        assert!(close(get("mean_gy"), mean, 0.02), "{name}");
        assert!(close(get("max_gy"), max, 0.02), "{name}");
        let ours = stat("D95_gy");
        assert!(
            close(ours, d95, 0.02) || (ours - d95).abs() <= 0.1,
            "{name}: {ours}"
        );
        // The cumulative curve starts at the whole volume and falls to nothing past the maximum.
        let curve = roi["cumulative"]["volume_cm3"].as_array().unwrap();
        assert!((curve[0].as_f64().unwrap() - get("volume_cm3")).abs() < 1e-9);
        assert_eq!(curve.last().unwrap().as_f64().unwrap(), 0.0);
    }
    let tumour_bed = rois.iter().find(|r| r["name"] == "Tumor Bed").unwrap();
    // The whole tumour bed gets over 14 Gy except its coldest few pixels.
    let v14 = tumour_bed["statistics"]["V14Gy_cm3"].as_f64().unwrap();
    assert!(v14 > 0.9 * 13.16 && v14 < 13.16, "{v14}");
    let csv = medxr_ok(&[
        "dvh",
        "--dose",
        dose,
        "--structures",
        rtss,
        "--roi",
        "Heart",
        "--csv",
    ]);
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines[0], "dose_gy,Heart cm3");
    assert_eq!(lines[1], "0.00,439.6989");
    let table = medxr_ok(&["dvh", "--dose", dose, "--structures", rtss, "--roi", "9"]);
    assert!(table.contains("Tumor Bed "), "{table}");
}

#[test]
fn dvh_and_rt_refuse_a_structure_set_from_another_frame_of_reference() {
    let Some(set) = shared_data("rt-breast") else {
        return;
    };
    let dir = scratch_dir("frame");
    // The same set with its frame of reference UID's last digit changed.
    let uid = b"2.16.840.1.113662.2.12.0.3057.1241703565.36";
    let mut bytes = std::fs::read(set.join("rtss.dcm")).unwrap();
    let mut replaced = 0;
    for start in 0..bytes.len() - uid.len() {
        if &bytes[start..start + uid.len()] == uid {
            bytes[start + uid.len() - 1] = b'7';
            replaced += 1;
        }
    }
    assert!(replaced > 0);
    let moved = dir.join("rtss.dcm");
    std::fs::write(&moved, bytes).unwrap();
    let dose = set.join("rtdose.dcm");
    let output = medxr(&[
        "dvh",
        "--dose",
        dose.to_str().unwrap(),
        "--structures",
        moved.to_str().unwrap(),
    ]);
    assert_eq!(
        String::from_utf8_lossy(&output.stderr).trim(),
        format!(
            "medxr: {}: the structure set is in frame of reference 2.16.840.1.113662.2.12.0.3057.1241703565.37, the dose in 2.16.840.1.113662.2.12.0.3057.1241703565.36: their coordinates do not match (--ignore-frame-of-reference to go on anyway)",
            moved.display()
        )
    );
    let plan = set.join("rtplan.dcm");
    let rt = medxr(&[
        "rt",
        "--plan",
        plan.to_str().unwrap(),
        "--structures",
        moved.to_str().unwrap(),
    ]);
    assert!(!rt.status.success());
    assert!(String::from_utf8_lossy(&rt.stderr).contains("the plan in 2.16"));
    medxr_ok(&[
        "dvh",
        "--dose",
        dose.to_str().unwrap(),
        "--structures",
        moved.to_str().unwrap(),
        "--ignore-frame-of-reference",
    ]);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn rt_and_the_viewer_refuse_a_ct_from_another_frame_of_reference() {
    let (Some(set), Some(catphan)) = (shared_data("rt-breast"), shared_data("dicom-cbct-catphan"))
    else {
        return;
    };
    let plan = set.join("rtplan.dcm");
    let expected = format!(
        "medxr: {}: the CT is in frame of reference 1.2.246.352.63.3.5313384905400435381.16370633616182801067, the plan in 2.16.840.1.113662.2.12.0.3057.1241703565.36: their coordinates do not match (--ignore-frame-of-reference to go on anyway)",
        catphan.display()
    );
    let (plan, catphan) = (plan.to_str().unwrap(), catphan.to_str().unwrap());
    let rt = medxr(&["rt", "--plan", plan, "--ct", catphan]);
    assert_eq!(String::from_utf8_lossy(&rt.stderr).trim(), expected);
    // The viewer says so before it opens a window.
    let viewer = medxr(&[catphan, "--plan", plan]);
    assert!(!viewer.status.success());
    assert!(
        String::from_utf8_lossy(&viewer.stderr).contains(&expected),
        "{}",
        String::from_utf8_lossy(&viewer.stderr)
    );
    medxr_ok(&[
        "rt",
        "--plan",
        plan,
        "--ct",
        catphan,
        "--ignore-frame-of-reference",
    ]);
    // The plan's own CT slice shares its frame of reference.
    let own_ct = set.join("ct.0.dcm");
    medxr_ok(&["rt", "--plan", plan, "--ct", own_ct.to_str().unwrap()]);
}

#[test]
fn drr_blending_an_roi_warns_of_the_contours_it_skips() {
    let Some(set) = shared_data("rt-breast") else {
        return;
    };
    let dir = scratch_dir("blend-warning");
    // The first contour (of BODY) marked open: a same-length value, so nothing else moves.
    let bytes = std::fs::read(set.join("rtss.dcm")).unwrap();
    let at = bytes
        .windows(14)
        .position(|w| w == b"CLOSED_PLANAR ")
        .unwrap();
    let mut edited = bytes.clone();
    edited[at..at + 14].copy_from_slice(b"OPEN_NONPLANAR");
    let rtss = dir.join("rtss.dcm");
    std::fs::write(&rtss, edited).unwrap();
    let out = dir.join("drr.png");
    let output = medxr(&[
        "drr",
        "--gantry",
        "0",
        "--couch",
        "0",
        "--collimator",
        "0",
        "--isocenter",
        "0,0,0",
        "--jaws",
        "-50,50,-50,50",
        "--position",
        "HFS",
        "--pixels",
        "32x32",
        "--structures",
        rtss.to_str().unwrap(),
        "--blend-roi",
        "BODY",
        "--out",
        out.to_str().unwrap(),
    ]);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(output.status.success(), "{stderr}");
    assert!(
        stderr.contains(&format!(
            "medxr: warning: {}: ROI \"BODY\": contour 1: an open contour (not an outline): skipped",
            rtss.display()
        )),
        "{stderr}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn info_reports_an_rtdose_grid_as_rtdose_in_gy_with_its_summation_type() {
    let Some(dose) = shared_data("rt-breast/rtdose.dcm") else {
        return;
    };
    let text = medxr_ok(&["info", dose.to_str().unwrap()]);
    assert!(text.contains("modality      RTDOSE\n"), "{text}");
    assert!(text.contains("max 14.680764 mean 0.1520 Gy\n"), "{text}");
    assert!(
        text.contains("dose          units GY, summation PLAN"),
        "{text}"
    );
    let json: serde_json::Value =
        serde_json::from_str(&medxr_ok(&["info", dose.to_str().unwrap(), "--json"])).unwrap();
    assert_eq!(json["modality"], "RTDOSE");
    assert_eq!(json["dose"]["summation_type"], "PLAN");
    let plan = shared_data("rt-breast/rtplan.dcm").unwrap();
    let json: serde_json::Value =
        serde_json::from_str(&medxr_ok(&["info", plan.to_str().unwrap(), "--json"])).unwrap();
    assert_eq!(json["rt_plan"]["prescription_gy"], 14.0);
}

#[test]
fn the_breast_plans_95_percent_isodose_surface_is_closed_and_holds_the_dvhs_v13_3gy() {
    let Some(set) = shared_data("rt-breast") else {
        return;
    };
    let dir = scratch_dir("isodose");
    let dose = set.join("rtdose.dcm");
    let out = dir.join("iso95.stl");
    // 95 % of the plan's 14 Gy.
    medxr_ok(&[
        "mesh",
        dose.to_str().unwrap(),
        "--iso",
        "13.3",
        "--out",
        out.to_str().unwrap(),
    ]);
    let mesh = medxr_mesh::readers::read(&out).unwrap();
    assert!(medxr_mesh::measure::topology(&mesh).is_closed_manifold());
    let enclosed = medxr_mesh::measure::enclosed_volume(&mesh) / 1000.0;
    let dvh: serde_json::Value = serde_json::from_str(&medxr_ok(&[
        "dvh",
        "--dose",
        dose.to_str().unwrap(),
        "--structures",
        set.join("rtss.dcm").to_str().unwrap(),
        "--roi",
        "BODY",
        "--volume-at",
        "13.3",
        "--json",
    ]))
    .unwrap();
    let v = dvh["rois"][0]["statistics"]["V13_3Gy_cm3"]
        .as_f64()
        .unwrap();
    // Two samplings of one region: the isosurface between the 2.5 mm grid's samples, the DVH at
    // the contour planes' pixel centres.
    assert!((enclosed / v - 1.0).abs() < 0.05, "{enclosed} vs {v} cm³");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn slice_draws_isodose_lines_at_percentages_of_the_plans_prescription() {
    let Some(set) = shared_data("rt-breast") else {
        return;
    };
    let dir = scratch_dir("isolines");
    let dose = set.join("rtdose.dcm");
    let png = dir.join("iso.png");
    let args = |extra: &[&str]| {
        let mut a = vec![
            "slice",
            dose.to_str().unwrap(),
            "--plane",
            "axial",
            "--position",
            "-8.4407",
            "--overlay",
            dose.to_str().unwrap(),
            "--overlay-kind",
            "dose",
            "--overlay-opacity",
            "0",
            "--window",
            "1000",
            "--level",
            "10000",
            "--out",
            png.to_str().unwrap(),
        ];
        a.extend_from_slice(extra);
        a.iter().map(|s| s.to_string()).collect::<Vec<_>>()
    };
    let plan = set.join("rtplan.dcm");
    let run = |extra: &[&str]| {
        let a = args(extra);
        medxr(&a.iter().map(String::as_str).collect::<Vec<_>>())
    };
    let ok = run(&["--isodose", "95%", "--plan", plan.to_str().unwrap()]);
    assert!(
        ok.status.success(),
        "{}",
        String::from_utf8_lossy(&ok.stderr)
    );
    // A black image (window far above the dose) with only the 95 % line on it, in the wash's
    // colour at 13.3 Gy.
    let (_, _, rgba) = decode_png(&png);
    let color = medxr_slicing::isodose::line_color(
        &medxr_slicing::overlay::OverlayKind::Dose { max_gy: 14.680764 },
        13.3,
    );
    let drawn = rgba.chunks(4).filter(|p| p[..3] == color).count();
    let black = rgba.chunks(4).filter(|p| p[..3] == [0, 0, 0]).count();
    // About 170 mm of line at 2.5 mm pixels.
    assert!(drawn > 50, "{drawn} line pixels");
    assert_eq!(drawn + black, rgba.len() / 4, "only the line is drawn");
    let missing = run(&["--isodose", "95%"]);
    assert!(
        String::from_utf8_lossy(&missing.stderr).contains("isodose level 95% needs a prescription")
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The structure set's ROI `name` rasterised on `geometry` (even-odd, voxel centres), as masks.
fn roi_mask(rtss: &std::path::Path, name: &str, geometry: &medxr_volume::Geometry) -> Vec<bool> {
    let set = medxr_volume::rt::read_structure_set(rtss).unwrap();
    let roi = set.roi(name).unwrap();
    let planar = medxr_radiotherapy::structures::PlanarStructure::from_roi(roi).unwrap();
    planar.mask_on(geometry).iter().map(|&v| v != 0).collect()
}

#[test]
fn a_structure_set_written_from_the_chest_ct_lung_segment_fills_back_to_it() {
    let Some(data) = shared_data("ct-chest-nrrd") else {
        return;
    };
    let dir = scratch_dir("rtstruct-chest");
    let (ct, seg, rtss) = (
        data.join("lung1_image.nrrd"),
        dir.join("lung.seg.nrrd"),
        dir.join("rtss.dcm"),
    );
    let _ = std::fs::remove_file(&seg);
    let (ct_arg, seg_arg, rtss_arg) = (
        ct.to_str().unwrap(),
        seg.to_str().unwrap(),
        rtss.to_str().unwrap(),
    );
    medxr_ok(&[
        "segment",
        ct_arg,
        "--threshold=-950:-400",
        "--open",
        "1",
        "--keep-largest",
        "--name",
        "lung",
        "--out",
        seg_arg,
    ]);
    let report = medxr_ok(&[
        "export-structures",
        seg_arg,
        "--ct",
        ct_arg,
        "--out",
        rtss_arg,
    ]);
    assert!(report.contains("contours of 1 segments"), "{report}");
    let volume = medxr_volume::open(&ct, &Default::default()).unwrap();
    let labels = medxr_segmentation::io::read_labels(&seg, Some(&volume.geometry)).unwrap();
    let segment = labels.segment_named("lung").unwrap();
    let mask = labels.mask(segment.value);
    let set = medxr_volume::rt::read_structure_set(&rtss).unwrap();
    assert_eq!(set.label, "medxr");
    assert!(
        set.frame_of_reference
            .as_deref()
            .unwrap()
            .starts_with("2.25.")
    );
    let roi = set.roi("lung").unwrap();
    assert_eq!(
        roi.color,
        segment.color.map(|c| (c * 255.0).round() as u8),
        "the segment's colour"
    );
    // Islands and holes (vessels) are their own contours: many more than the 42 slices.
    assert!(roi.contours.len() > 100, "{} contours", roi.contours.len());
    let back = roi_mask(&rtss, "lung", &volume.geometry);
    let dice = medxr_volume::masks::dice(&mask, &back);
    println!("lung: {} contours, Dice {dice:.5}", roi.contours.len());
    assert!(dice >= 0.98, "Dice {dice}");
}

#[test]
fn a_structure_set_on_a_dicom_series_takes_its_frame_study_and_images_and_no_identity_unasked() {
    let Some(catphan) = shared_data("dicom-cbct-catphan") else {
        return;
    };
    let dir = scratch_dir("rtstruct-catphan");
    let (seg, rtss, named) = (
        dir.join("phantom.seg.nrrd"),
        dir.join("rtss.dcm"),
        dir.join("rtss-identified.dcm"),
    );
    let _ = std::fs::remove_file(&seg);
    let ct = catphan.to_str().unwrap();
    medxr_ok(&[
        "segment",
        ct,
        "--threshold=-300:3000",
        "--keep-largest",
        "--name",
        "phantom",
        "--out",
        seg.to_str().unwrap(),
    ]);
    let report = medxr_ok(&[
        "export-structures",
        seg.to_str().unwrap(),
        "--ct",
        ct,
        "--out",
        rtss.to_str().unwrap(),
    ]);
    assert!(report.contains("64 images referenced"), "{report}");
    let series = medxr_volume::dicom::scan(&catphan).unwrap().remove(0);
    let set = medxr_volume::rt::read_structure_set(&rtss).unwrap();
    assert_eq!(set.frame_of_reference, series.frame_of_reference);
    let obj = dicom_object::open_file(&rtss).unwrap();
    let text = |tag| {
        obj.element(tag)
            .unwrap()
            .to_str()
            .unwrap()
            .trim()
            .to_string()
    };
    assert_eq!(
        text(dicom_dictionary_std::tags::STUDY_INSTANCE_UID),
        series.study.id
    );
    assert_eq!(text(dicom_dictionary_std::tags::PATIENT_NAME), "");
    // Every contour names the CT image of its slice.
    let reference = medxr_volume::dicom::image_reference(&series).unwrap();
    let images: std::collections::HashSet<&str> = reference
        .slices
        .iter()
        .map(|(_, uid)| uid.as_str())
        .collect();
    assert_eq!(images.len(), 64);
    let rois = obj
        .element(dicom_dictionary_std::tags::ROI_CONTOUR_SEQUENCE)
        .unwrap()
        .items()
        .unwrap();
    let contours = rois[0]
        .element(dicom_dictionary_std::tags::CONTOUR_SEQUENCE)
        .unwrap()
        .items()
        .unwrap();
    for contour in contours {
        let image = &contour
            .element(dicom_dictionary_std::tags::CONTOUR_IMAGE_SEQUENCE)
            .unwrap()
            .items()
            .unwrap()[0];
        let uid = image
            .element(dicom_dictionary_std::tags::REFERENCED_SOP_INSTANCE_UID)
            .unwrap()
            .to_str()
            .unwrap();
        assert!(images.contains(uid.trim_end_matches('\0')), "{uid}");
    }
    medxr_ok(&[
        "export-structures",
        seg.to_str().unwrap(),
        "--ct",
        ct,
        "--out",
        named.to_str().unwrap(),
        "--with-patient-identity",
    ]);
    let obj = dicom_object::open_file(&named).unwrap();
    assert_eq!(
        obj.element(dicom_dictionary_std::tags::PATIENT_NAME)
            .unwrap()
            .to_str()
            .unwrap()
            .trim(),
        series.patient.name
    );
    let e = stderr_of(&[
        "export-structures",
        seg.to_str().unwrap(),
        "--ct",
        ct,
        "--out",
        rtss.to_str().unwrap(),
        "--segment",
        "bone",
    ]);
    assert!(e.contains("no segment \"bone\"; it has phantom"), "{e}");
}

#[test]
fn a_dicom_seg_written_from_segments_on_a_dicom_series_reads_back_with_their_voxels_names_and_colours()
 {
    let Some(catphan) = shared_data("dicom-cbct-catphan") else {
        return;
    };
    let dir = scratch_dir("dicom-seg");
    let (seg, dcm) = (dir.join("two.seg.nrrd"), dir.join("seg.dcm"));
    let _ = std::fs::remove_file(&seg);
    let (ct, seg_arg) = (catphan.to_str().unwrap(), seg.to_str().unwrap());
    for (name, threshold) in [
        ("phantom", "--threshold=-300:300"),
        ("dense", "--threshold=300:3000"),
    ] {
        medxr_ok(&["segment", ct, threshold, "--name", name, "--out", seg_arg]);
    }
    let report = medxr_ok(&[
        "export-structures",
        seg_arg,
        "--ct",
        ct,
        "--out",
        dcm.to_str().unwrap(),
        "--as",
        "seg",
    ]);
    assert!(report.contains("frames of 2 segments"), "{report}");
    let volume = medxr_volume::open(&catphan, &Default::default()).unwrap();
    let written = medxr_segmentation::io::read_labels(&seg, Some(&volume.geometry)).unwrap();
    // On the CT's grid, and on the grid its own frames span (the whole series here).
    for reference in [Some(&volume.geometry), None] {
        let back = medxr_segmentation::io::read_labels(&dcm, reference).unwrap();
        assert_eq!(back.geometry.size, volume.geometry.size);
        for (a, b) in written.segments().iter().zip(back.segments()) {
            assert_eq!(a.name, b.name);
            assert!(
                (0..3).all(|c| (a.color[c] - b.color[c]).abs() < 0.01),
                "{:?} vs {:?}",
                a.color,
                b.color
            );
            assert_eq!(written.mask(a.value), back.mask(b.value), "{}", a.name);
        }
        assert_eq!(back.segments().len(), 2);
    }
    let obj = dicom_object::open_file(&dcm).unwrap();
    let text = |tag| {
        obj.element(tag)
            .unwrap()
            .to_str()
            .unwrap()
            .trim()
            .to_string()
    };
    assert_eq!(text(dicom_dictionary_std::tags::MODALITY), "SEG");
    assert_eq!(
        Some(text(dicom_dictionary_std::tags::FRAME_OF_REFERENCE_UID)),
        volume_frame_of_reference(&catphan)
    );
    // A SEG derives from DICOM images: an NRRD CT has none to reference.
    if let Some(chest) = shared_data("ct-chest-nrrd/lung1_image.nrrd") {
        let e = stderr_of(&[
            "export-structures",
            seg_arg,
            "--ct",
            chest.to_str().unwrap(),
            "--out",
            dir.join("no.dcm").to_str().unwrap(),
            "--as",
            "seg",
        ]);
        assert!(e.contains("a segmentation derives from its images"), "{e}");
    }
}

fn volume_frame_of_reference(dicom: &std::path::Path) -> Option<String> {
    medxr_volume::load(dicom, &Default::default())
        .unwrap()
        .frame_of_reference
}

/// A shipped rehearsal recording replayed headless: its printed lines.
fn replay_rehearsal(name: &str) -> String {
    let recording =
        std::path::PathBuf::from(std::env::var_os("CARGO_MANIFEST_DIR").expect("run by cargo"))
            .join("assets/recordings")
            .join(name);
    medxr_ok(&["replay", recording.to_str().unwrap(), "--headless"])
}

/// The first number after `after` in `line`.
fn number_after(line: &str, after: &str) -> f64 {
    let rest = line
        .split(after)
        .nth(1)
        .unwrap_or_else(|| panic!("{after:?} in {line:?}"));
    rest.trim_start()
        .split(|c: char| !(c.is_ascii_digit() || c == '.' || c == '-'))
        .next()
        .unwrap()
        .parse()
        .unwrap_or_else(|_| panic!("a number after {after:?} in {line:?}"))
}

#[test]
fn the_shipped_biopsy_path_reaches_the_tumour_and_keeps_its_analytic_distance_from_the_ribs() {
    use medxr_volume::phantom::anatomy::{RIB_LEVELS, RIB_PATH_SEMI_AXES, RIB_RADIUS};
    let out = replay_rehearsal("biopsy-path.json");
    let line = |what: &str| {
        out.lines()
            .find(|l| l.trim_start_matches(['*', ' ']).starts_with(what))
            .unwrap_or_else(|| panic!("{what} in {out}"))
    };
    // The tip picks the entry on the skin and the tumour's centre.
    let planned = out.lines().find(|l| l.contains("  path from")).unwrap();
    assert!(
        planned.contains("from (-80.0, -97.0, 45.0) to (-80.0, 0.0, 40.0)"),
        "{planned}"
    );
    let (entry, target) = (
        glam::DVec3::new(-80.0, -97.0, 45.0),
        glam::DVec3::new(-80.0, 0.0, 40.0),
    );
    // The rib as the phantom defines it (5 mm tubes along an ellipse of 150 x 92 mm, the
    // in-plane distance along the ray from the axis), from the needle's 0.6 mm radius, walked
    // along the path in 0.05 mm steps.
    let (a, b) = RIB_PATH_SEMI_AXES;
    let analytic = (0..=2000)
        .map(|s| {
            let p = entry + (target - entry) * (s as f64 / 2000.0);
            let theta = (p.y / b).atan2(p.x / a);
            let in_plane = (p.x - a * theta.cos()).hypot(p.y - b * theta.sin());
            RIB_LEVELS
                .iter()
                .map(|level| in_plane.hypot(p.z - level) - RIB_RADIUS - 0.6)
                .fold(f64::INFINITY, f64::min)
        })
        .fold(f64::INFINITY, f64::min);
    let rib = line("rib ");
    let measured = number_after(rib, "rib");
    println!("rib clearance {measured:.2} mm, analytic {analytic:.2} mm");
    assert!(
        (measured - analytic).abs() < 0.5,
        "{rib}: analytic {analytic}"
    );
    // Kept 5 mm from the ribs (no stretch within the margin), into the tumour.
    assert!(
        measured >= 5.0 && !rib.contains("within the margin"),
        "{rib}"
    );
    let tumour = line("tumour");
    assert!(tumour.contains("crosses it"), "{tumour}");
    // The tumour's surface is its 10 mm radius short of the target.
    let depth = number_after(tumour, "crosses it at");
    assert!(
        (depth - (entry.distance(target) - 10.0)).abs() < 0.7,
        "{tumour}"
    );
}

#[test]
fn the_shipped_blade_cut_removes_its_slab_from_the_tumour_alone() {
    let out = replay_rehearsal("blade-tumour.json");
    let cuts: Vec<&str> = out.lines().filter(|l| l.contains("cut of")).collect();
    assert_eq!(cuts.len(), 1, "{out}");
    // 12.5 x 7.5 x 6.25 mm, its faces between the phantom's voxel samples: the slab exactly.
    let ml = number_after(cuts[0], "blade:");
    assert!((ml - 0.5859).abs() < 0.0006, "{}", cuts[0]);
    assert!(
        !cuts[0].contains("protected"),
        "the lung is never reached: {}",
        cuts[0]
    );
    let structures: Vec<&str> = out
        .lines()
        .filter(|l| l.trim_start().starts_with(|c: char| c.is_alphabetic()) && l.contains(" ml ("))
        .collect();
    assert_eq!(structures.len(), 1, "{out}");
    assert!(
        structures[0].trim_start().starts_with("tumour: 0.586 ml"),
        "{out}"
    );
}

#[test]
fn the_shipped_burr_resection_removes_each_passes_capsule_from_the_tumour_alone() {
    let out = replay_rehearsal("burr-tumour.json");
    let strokes: Vec<&str> = out.lines().filter(|l| l.contains("stroke of")).collect();
    assert_eq!(strokes.len(), 3, "{out}");
    // A 5 mm burr swept along 12, 8 and 8 mm: capsules that only touch, inside the tumour.
    let capsule = |length: f64| {
        let r: f64 = 2.5;
        (std::f64::consts::PI * r * r * length + 4.0 / 3.0 * std::f64::consts::PI * r.powi(3))
            / 1000.0
    };
    let mut total = 0.0;
    for (line, length) in strokes.iter().zip([12.0, 8.0, 8.0]) {
        let ml = number_after(line, "burr:");
        total += capsule(length);
        assert!(
            (ml - capsule(length)).abs() < 0.02 * capsule(length),
            "{line}: analytic {:.4} ml",
            capsule(length)
        );
        assert!(
            !line.contains("protected"),
            "the lung is never reached: {line}"
        );
    }
    // Every removed voxel was the tumour's.
    let removed: Vec<&str> = out
        .lines()
        .filter(|l| l.trim_start().starts_with(|c: char| c.is_alphabetic()) && l.contains(" ml ("))
        .collect();
    assert!(
        removed
            .iter()
            .all(|l| l.trim_start().starts_with("tumour:")),
        "{removed:?}"
    );
    let all = number_after(strokes[2], "removed,");
    assert!(
        (all - total).abs() < 0.02 * total,
        "{}: analytic {total:.4}",
        strokes[2]
    );
}

#[test]
fn the_shipped_screw_ends_at_the_recorded_pose_in_the_vertebral_body() {
    let out = replay_rehearsal("screw-vertebra.json");
    let at = out.find("placed: pose").expect("the screw is let go");
    let rows: Vec<[f64; 4]> = out[at..]
        .lines()
        .skip(1)
        .take(4)
        .map(|l| {
            let numbers: Vec<f64> = l
                .trim()
                .trim_matches(['[', ']'])
                .split_whitespace()
                .map(|n| n.parse().unwrap())
                .collect();
            numbers.try_into().unwrap()
        })
        .collect();
    let pose =
        medxr_rehearsal::implant::Pose::from_rows(rows.try_into().unwrap()).expect("a rigid pose");
    // Tip 1 mm behind the vertebral body's anterior surface, axis straight back (+y).
    let recorded = medxr_rehearsal::implant::Pose::aligned(
        glam::DVec3::new(0.0, 51.0, 17.5),
        glam::DVec3::new(0.0, 100.0, 17.5),
    )
    .unwrap();
    let (mm, degrees) = pose.difference(&recorded);
    println!("the screw ends {mm:.3} mm and {degrees:.3} deg from the recorded pose");
    assert!(mm < 0.5 && degrees < 0.5, "{mm} mm, {degrees} deg");
    let contact = |what: &str| {
        out[at..]
            .lines()
            .find(|l| l.trim_start_matches(['!', ' ']).starts_with(what))
            .unwrap_or_else(|| panic!("{what} in {out}"))
    };
    // In the marrow through the posterior cortex; clear of the discs by more than the 12 mm
    // half-height of the body less the screw's head (4 mm radius): the end plates hold.
    assert!(contact("vertebral marrow").contains("intersects"));
    assert!(contact("vertebral cortex").contains("intersects"));
    let disc = contact("intervertebral disc");
    assert!(
        !disc.contains("intersects") && number_after(disc, "disc") > 7.0,
        "{disc}"
    );
}

#[test]
fn implant_place_writes_a_pose_that_reads_back_as_json_and_as_an_itk_transform() {
    let dir = scratch_dir("implant");
    let model = dir.join("screw.stl");
    let made = medxr_ok(&["implant", "screw", "--out", model.to_str().unwrap()]);
    assert!(made.contains("a 4.5 x 40 mm screw"), "{made}");
    // The shipped model is this generated one, byte for byte.
    let shipped =
        std::path::PathBuf::from(std::env::var_os("CARGO_MANIFEST_DIR").expect("run by cargo"))
            .join("assets/models/screw-4.5x40.stl");
    assert!(std::fs::read(&model).unwrap() == std::fs::read(&shipped).unwrap());
    let (tfm, json) = (dir.join("pose.tfm"), dir.join("pose.json"));
    let placed = medxr_ok(&[
        "implant",
        "place",
        "--model",
        model.to_str().unwrap(),
        "--tip",
        "0,51,17.5",
        "--toward",
        "0,100,17.5",
        "--out-tfm",
        tfm.to_str().unwrap(),
        "--out-pose",
        json.to_str().unwrap(),
    ]);
    assert!(placed.contains("! vertebral marrow"), "{placed}");
    // ITK's fixed-to-moving transform, the pose's inverse: LPS y goes to model z less 51 mm.
    let text = std::fs::read_to_string(&tfm).unwrap();
    assert!(text.starts_with(
        "#Insight Transform File V1.0\n#Transform 0\nTransform: AffineTransform_double_3_3\n"
    ));
    for pose in [&tfm, &json] {
        let again = medxr_ok(&[
            "implant",
            "place",
            "--model",
            model.to_str().unwrap(),
            "--pose",
            pose.to_str().unwrap(),
        ]);
        assert_eq!(again, placed, "{}", pose.display());
    }
    std::fs::write(dir.join("bad.tfm"), text.replace("Affine", "BSpline")).unwrap();
    let bad = stderr_of(&[
        "implant",
        "place",
        "--model",
        model.to_str().unwrap(),
        "--pose",
        dir.join("bad.tfm").to_str().unwrap(),
    ]);
    assert!(
        bad.contains("bad.tfm: transform type \"BSplineTransform_double_3_3\""),
        "{bad}"
    );
    let wrote_over = stderr_of(&[
        "implant",
        "place",
        "--model",
        model.to_str().unwrap(),
        "--pose",
        tfm.to_str().unwrap(),
        "--out-tfm",
        tfm.to_str().unwrap(),
    ]);
    assert!(wrote_over.contains("pose.tfm: is an input"), "{wrote_over}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_headset_lesson_recording_replays_with_its_grades() {
    let recording =
        std::path::PathBuf::from(std::env::var_os("CARGO_MANIFEST_DIR").expect("run by cargo"))
            .join("assets/recordings/headset-lesson.json");
    let out = medxr_ok(&[
        "lesson",
        "run",
        "phantom-thorax",
        "--headless",
        "--recording",
        recording.to_str().unwrap(),
    ]);
    let lines: Vec<&str> = out
        .lines()
        .map(|l| l.split_once(" s  ").map_or(l, |(_, r)| r))
        .collect();
    // Next pressed on the panel four times, then each question answered as recorded.
    for step in 2..=7 {
        assert!(
            lines
                .iter()
                .any(|l| l.starts_with(&format!("step {step}/7"))),
            "{out}"
        );
    }
    assert!(
        lines.contains(&"step 2 answer: right Right: the left lung."),
        "{out}"
    );
    assert!(
        lines.contains(&"step 5 answer: right Right: that is the tumour."),
        "{out}"
    );
    let measured = lines
        .iter()
        .find(|l| l.starts_with("step 6 answer: right"))
        .expect(&out);
    // The ruler across the 20 mm tumour, from its surface at 0 HU on either side.
    assert!(
        (number_after(measured, "Right:") - 19.0).abs() <= 0.5,
        "{measured}"
    );
    assert!(
        lines.iter().any(|l| l.starts_with("step 7 answer: right")),
        "{out}"
    );
    assert_eq!(lines.last(), Some(&"score 4/4"));

    // A recording made without the headset's panel is refused by name.
    let desktop = recording.with_file_name("measure-tumour.json");
    let output = medxr(&[
        "lesson",
        "run",
        "phantom-thorax",
        "--headless",
        "--recording",
        desktop.to_str().unwrap(),
    ]);
    assert!(!output.status.success());
    assert!(
        String::from_utf8_lossy(&output.stderr)
            .contains("measure-tumour.json: not recorded in a headset"),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
}
