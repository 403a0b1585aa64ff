//! Every volume in `../shared/data/expected/simpleitk.json` must load with SimpleITK's geometry
//! and values: size exactly, spacing/origin/direction within 1e-3 mm, statistics and probe values
//! within 1e-3 relative. Skips, saying why, when the shared data is absent.

use glam::DVec3;
use medxr_volume::{LoadOptions, Volume, open};
use serde_json::Value;
use std::path::{Path, PathBuf};

/// The `shared` folder, when it holds the SimpleITK reference.
fn shared_dir() -> Option<PathBuf> {
    let reference = medxr_volume::shared_data("expected/simpleitk.json")?;
    Some(reference.ancestors().nth(3)?.to_path_buf())
}

fn numbers(v: &Value) -> Vec<f64> {
    v.as_array()
        .expect("array")
        .iter()
        .map(|x| x.as_f64().expect("number"))
        .collect()
}

fn close(a: f64, b: f64, tolerance: f64) -> bool {
    (a - b).abs() <= tolerance
}

fn relative_close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-3 * b.abs().max(1.0)
}

/// Check one reference entry; returns the problems found.
fn check(shared: &Path, key: &str, expected: &Value) -> Result<Vec<String>, String> {
    let (source, series) = match key.split_once('#') {
        Some((source, uid)) => (source, Some(uid.to_string())),
        None => (key, None),
    };
    let path = shared.join(source);
    let dims = expected["dimension"].as_u64().expect("dimension") as usize;
    let frames = if dims == 4 {
        expected["size"][3].as_u64().expect("size") as usize
    } else {
        1
    };
    let load = |frame| {
        open(
            &path,
            &LoadOptions {
                frame,
                series: series.clone(),
                ..Default::default()
            },
        )
        .map_err(|e| e.to_string())
    };
    let volume = load(0)?;
    let mut problems = Vec::new();
    let g = &volume.geometry;
    let size = numbers(&expected["size"]);
    let spatial = dims.min(3);
    for a in 0..3 {
        let want = if a < spatial { size[a] as usize } else { 1 };
        if g.size[a] != want {
            problems.push(format!("size[{a}] {} != {want}", g.size[a]));
        }
    }
    let spacing = numbers(&expected["spacing"]);
    let origin = numbers(&expected["origin"]);
    let direction = numbers(&expected["direction"]);
    for a in 0..spatial {
        if !close(g.spacing[a], spacing[a], 1e-3) {
            problems.push(format!("spacing[{a}] {} != {}", g.spacing[a], spacing[a]));
        }
        if !close(g.origin[a], origin[a], 1e-3) {
            problems.push(format!("origin[{a}] {} != {}", g.origin[a], origin[a]));
        }
        for c in 0..spatial {
            // Row-major, columns are the i/j/k axes.
            let want = direction[a * dims + c];
            let got = g.direction.col(c)[a];
            if !close(got, want, 1e-3) {
                problems.push(format!("direction[{a}][{c}] {got} != {want}"));
            }
        }
    }
    let volumes: Vec<Volume> = std::iter::once(Ok(volume))
        .chain((1..frames).map(load))
        .collect::<Result<_, _>>()?;
    let (mut min, mut max, mut sum, mut count) = (f64::INFINITY, f64::NEG_INFINITY, 0.0, 0usize);
    for v in &volumes {
        let s = v.stats();
        min = min.min(s.min);
        max = max.max(s.max);
        sum += s.mean * v.voxels.len() as f64;
        count += v.voxels.len();
    }
    let mean = sum / count as f64;
    for (name, got) in [("min", min), ("max", max), ("mean", mean)] {
        let want = expected[name].as_f64().expect("stat");
        if !relative_close(got, want) {
            problems.push(format!("{name} {got} != {want}"));
        }
    }
    for sample in expected["samples"].as_array().expect("samples") {
        let index: Vec<usize> = numbers(&sample["index"])
            .iter()
            .map(|&i| i as usize)
            .collect();
        let want = sample["value"].as_f64().expect("value");
        let frame = if dims == 4 { index[3] } else { 0 };
        let (i, j, k) = (index[0], index[1], if dims >= 3 { index[2] } else { 0 });
        let got = volumes[frame].value(i, j, k);
        if !relative_close(got, want) {
            problems.push(format!("value at {index:?} {got} != {want}"));
        }
    }
    // The probe positions agree in physical space too (trilinear sampling at a voxel centre).
    let centre = volumes[0].geometry.index_to_lps(DVec3::ZERO);
    if volumes[0]
        .sample_lps(centre)
        .map(|v| relative_close(v, volumes[0].value(0, 0, 0)))
        != Some(true)
    {
        problems.push("sampling at voxel (0,0,0) disagrees with its value".into());
    }
    Ok(problems)
}

#[test]
fn every_reference_volume_matches_simpleitk() {
    let Some(shared) = shared_dir() else {
        return;
    };
    let text = std::fs::read_to_string(shared.join("data/expected/simpleitk.json")).unwrap();
    let reference: serde_json::Map<String, Value> = serde_json::from_str(&text).unwrap();
    let mut checked = 0;
    let mut failures = Vec::new();
    for (key, expected) in &reference {
        match check(&shared, key, expected) {
            Ok(problems) if problems.is_empty() => checked += 1,
            Ok(problems) => failures.push(format!("{key}: {}", problems.join("; "))),
            Err(e) => failures.push(format!("{key}: load failed: {e}")),
        }
    }
    assert!(
        failures.is_empty(),
        "{} of {} volumes disagree with SimpleITK:\n{}",
        failures.len(),
        checked + failures.len(),
        failures.join("\n")
    );
    println!("{checked} volumes agree with SimpleITK");
    assert!(checked >= 12, "only {checked} reference volumes checked");
}

/// Every NIfTI file in the shared data is read: those in the reference file above are checked
/// there, NIfTI-2 below against nibabel, and the one the reference file leaves out against
/// SimpleITK 2.5.8's geometry recorded here (sum of values as numpy computes it on its array).
#[test]
fn every_nifti_file_in_the_shared_data_is_checked() {
    let Some(shared) = shared_dir() else {
        return;
    };
    let text = std::fs::read_to_string(shared.join("data/expected/simpleitk.json")).unwrap();
    let reference: serde_json::Map<String, Value> = serde_json::from_str(&text).unwrap();
    let recorded = ["KmeansTest_T1RawSkullStrip.nii.gz", "example_nifti2.nii.gz"];
    for entry in std::fs::read_dir(shared.join("data/nifti")).unwrap() {
        let name = entry.unwrap().file_name().to_string_lossy().into_owned();
        let key = format!("data/nifti/{name}");
        assert!(
            reference.contains_key(&key) || recorded.contains(&name.as_str()),
            "{name} is in no reference"
        );
    }
    let v = open(
        &shared.join("data/nifti/KmeansTest_T1RawSkullStrip.nii.gz"),
        &LoadOptions::default(),
    )
    .unwrap();
    let g = &v.geometry;
    assert_eq!(g.size, [128, 128, 62]);
    assert_eq!(g.spacing, DVec3::new(2.0, 2.0, 3.0));
    assert_eq!(g.origin, DVec3::new(0.0, 254.0, 0.0));
    assert_eq!(
        g.direction.to_cols_array(),
        [1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, -1.0, 0.0]
    );
    assert_eq!(v.voxels.type_name(), "uint8");
    let sum: f64 = (0..v.voxels.len()).map(|n| v.voxels.stored(n)).sum();
    assert_eq!(sum, 754913.0);
}

/// SimpleITK cannot read NIfTI-2, so this file's reference is nibabel 5.5 (affine flipped to LPS,
/// values read with `dataobj`), recorded here.
#[test]
fn nifti2_matches_nibabel() {
    let Some(shared) = shared_dir() else {
        return;
    };
    let path = shared.join("data/nifti/example_nifti2.nii.gz");
    let v = open(
        &path,
        &LoadOptions {
            frame: 0,
            ..Default::default()
        },
    )
    .unwrap();
    let g = &v.geometry;
    assert_eq!(g.size, [32, 20, 12]);
    assert!(
        (g.spacing - DVec3::new(2.0, 2.0, 2.2)).abs().max_element() < 1e-3,
        "{}",
        g.spacing
    );
    assert!(
        (g.origin - DVec3::new(-117.85510254, 35.72294235, -7.24879837))
            .abs()
            .max_element()
            < 1e-3,
        "{}",
        g.origin
    );
    let rows = [
        [1.0, 0.0, 0.0],
        [0.0, -0.986855719, 0.161603803],
        [0.0, 0.161603804, 0.986855719],
    ];
    for (r, row) in rows.iter().enumerate() {
        for (c, want) in row.iter().enumerate() {
            assert!(
                (g.direction.col(c)[r] - want).abs() < 1e-6,
                "direction[{r}][{c}]"
            );
        }
    }
    let s = v.stats();
    assert_eq!((s.min, s.max), (49.0, 742.0));
    assert!((s.mean - 450.7484375).abs() < 1e-9);
    assert_eq!((v.value(1, 2, 3), v.value(31, 19, 11)), (367.0, 484.0));
    assert!(v.description.starts_with("NIfTI-2"));
    assert!(
        open(
            &path,
            &LoadOptions {
                frame: 1,
                ..Default::default()
            }
        )
        .is_ok()
    );
    let e = open(
        &path,
        &LoadOptions {
            frame: 2,
            ..Default::default()
        },
    )
    .unwrap_err();
    assert!(
        e.to_string()
            .ends_with("frame 2 requested but the file has 2"),
        "{e}"
    );
}
