//! `medxr mesh`: surfaces of a volume or of each label of a label map, cleaned up, smoothed,
//! decimated or subdivided as asked, written with their measures.

use crate::cli::MeshArgs;
use medxr_mesh::Mesh;
use medxr_radiotherapy::structures::PlanarStructure;
use medxr_volume::Volume;
use std::path::PathBuf;

/// Apply `--smooth SPEC`.
pub fn smooth(mesh: &mut Mesh, spec: &str) -> Result<(), String> {
    let parts: Vec<&str> = spec.split(':').collect();
    let bad = || format!("--smooth {spec:?}: expected taubin:N, laplace:N:LAMBDA or bilateral[:N]");
    match parts.as_slice() {
        ["taubin", n] => medxr_mesh::smooth::taubin(mesh, n.parse().map_err(|_| bad())?),
        ["laplace", n, lambda] => {
            let lambda: f32 = lambda.parse().map_err(|_| bad())?;
            if !(0.0..=1.0).contains(&lambda) {
                return Err(format!("--smooth {spec:?}: LAMBDA must be in 0..1"));
            }
            medxr_mesh::smooth::laplacian(mesh, n.parse().map_err(|_| bad())?, lambda)
        }
        ["bilateral", rest @ ..] if rest.len() <= 1 => {
            let passes = rest
                .first()
                .map_or(Ok(1), |n| n.parse())
                .map_err(|_| bad())?;
            let sigma_d = 2.0 * medxr_mesh::smooth::median_edge_length(mesh);
            medxr_mesh::smooth::bilateral(mesh, sigma_d, 0.15, passes)
        }
        _ => return Err(bad()),
    }
    Ok(())
}

/// The triangle count `--decimate X` asks of a mesh of `triangles`.
fn decimation_target(x: f64, triangles: usize) -> Result<usize, String> {
    if !(x > 0.0) {
        return Err("--decimate: give a fraction in (0, 1) or a triangle count".into());
    }
    Ok(if x < 1.0 {
        (triangles as f64 * x).round() as usize
    } else {
        x as usize
    })
}

pub fn run(args: &MeshArgs, volume: &Volume) -> Result<(), String> {
    let format = medxr_mesh::export::Format::from_path(&args.out)
        .ok_or_else(|| format!("{}: write .stl, .obj, .ply or .glb", args.out.display()))?;
    let pipeline = args.pipeline;
    let per_label = args.labels || pipeline.is_some();
    let one_glb = per_label && format == medxr_mesh::export::Format::Glb;
    if one_glb && args.ras {
        return Err("--ras: glTF has its own frame (metres, Y up)".into());
    }
    // Names and colours of the labels, from a segmentation file when the source is one.
    let segments = match (&args.source.path, per_label) {
        (Some(path), true) => medxr_segmentation::io::read_labels(path, None)
            .map(|m| m.segments().to_vec())
            .unwrap_or_default(),
        _ => Vec::new(),
    };
    let mut parts: Vec<(String, [f32; 3], Mesh)> = Vec::new();
    let nets = args
        .multi_material
        .then(|| medxr_mesh::multilabel::surface_nets(volume, 16));
    if let (Some(nets), medxr_mesh::export::Format::Ply) = (&nets, format) {
        medxr_mesh::export::write_ply_with_sides(&nets.mesh, &nets.sides, &args.out, args.ras)?;
        println!(
            "wrote {} ({} triangles, {} interfaces between touching labels, each face with its two labels)",
            args.out.display(),
            nets.mesh.triangles.len(),
            nets.touching().len()
        );
        return Ok(());
    }
    // Printing needs closed surfaces: STL exports are capped unless told otherwise.
    let cap = args.cap || (format == medxr_mesh::export::Format::Stl && !args.no_cap);
    let bounds = match (args.iso, cap) {
        (None, _) => "",
        (Some(_), true) => ", capped at the volume's bounds",
        (Some(_), false) => ", not capped at the volume's bounds",
    };
    let surfaces: Vec<(PathBuf, i64, Mesh)> = match args.iso {
        Some(iso) => {
            let mesh = if cap {
                medxr_mesh::marching_cubes::capped_isosurface(volume, iso)
            } else {
                medxr_mesh::isosurface(volume, iso)
            };
            if mesh.triangles.is_empty() {
                return Err(format!(
                    "no surface at {iso} {}: the volume does not cross it",
                    volume.modality.unit()
                ));
            }
            vec![(args.out.clone(), 0, mesh)]
        }
        None => {
            let labels = medxr_mesh::labels::labels_present(volume);
            if labels.is_empty() {
                return Err("no labels: every voxel is 0".into());
            }
            let stem = args
                .out
                .file_stem()
                .map(|s| s.to_string_lossy().to_string())
                .unwrap_or_default();
            let extension = args
                .out
                .extension()
                .map(|e| e.to_string_lossy().to_string())
                .unwrap_or_default();
            let progress = crate::progress::bar(labels.len() as u64, "meshing", "labels");
            let surfaces = labels
                .into_iter()
                .map(|label| {
                    let mesh = match (pipeline, &nets) {
                        (Some(p), _) => medxr_mesh::pipelines::reconstruct(volume, label, p),
                        (None, Some(nets)) => nets.surface_of(label),
                        (None, None) => medxr_mesh::labels::label_surface(volume, label),
                    };
                    progress.inc(1);
                    let path = args
                        .out
                        .with_file_name(format!("{stem}-{label}.{extension}"));
                    (path, label, mesh)
                })
                .collect();
            progress.finish_and_clear();
            surfaces
        }
    };
    for (path, label, mut mesh) in surfaces {
        if args.keep_largest {
            mesh = medxr_mesh::measure::keep_components(&mesh, usize::MAX);
        } else if let Some(n) = args.min_triangles {
            mesh = medxr_mesh::measure::keep_components(&mesh, n);
        }
        if let Some(spec) = &args.smooth {
            smooth(&mut mesh, spec)?;
        }
        if let Some(x) = args.decimate {
            mesh =
                medxr_mesh::decimate::decimate(&mesh, decimation_target(x, mesh.triangles.len())?);
        }
        for _ in 0..args.subdivide {
            mesh = medxr_mesh::subdivide::loop_subdivide(&mesh);
        }
        if let Some(n) = args.points {
            if format != medxr_mesh::export::Format::Ply {
                return Err(format!(
                    "{}: a point cloud is written as .ply",
                    path.display()
                ));
            }
            let points = medxr_mesh::export::sample_points(&mesh, n);
            medxr_mesh::export::write_point_cloud(&points, &path, args.ras)?;
            println!(
                "wrote {} ({} points on a surface of {} triangles)",
                path.display(),
                points.len(),
                mesh.triangles.len()
            );
            continue;
        }
        if one_glb {
            let palette = medxr_volume::palette::LABEL_PALETTE;
            let (name, color) = match segments.iter().find(|s| s.value as i64 == label) {
                Some(s) => (s.name.clone(), s.color),
                None => (
                    format!("label {label}"),
                    palette[(label.unsigned_abs() as usize).saturating_sub(1) % palette.len()],
                ),
            };
            println!("label {label} ({name}): {} triangles", mesh.triangles.len());
            parts.push((name, color, mesh));
            continue;
        }
        medxr_mesh::export::write(&mesh, &path, format, args.ras)?;
        let topology = medxr_mesh::measure::topology(&mesh);
        let pieces = medxr_mesh::measure::components(&mesh).1.len();
        let shape = if topology.is_closed_manifold() {
            "closed".to_string()
        } else {
            format!(
                "open: {} holes, {} boundary edges",
                medxr_mesh::measure::holes(&mesh).len(),
                topology.boundary_edges
            )
        };
        println!(
            "wrote {} ({} vertices, {} triangles, {pieces} piece{}, area {:.1} mm², {shape}{bounds}; enclosed volume {:.1} mL)",
            path.display(),
            mesh.positions.len(),
            mesh.triangles.len(),
            if pieces == 1 { "" } else { "s" },
            medxr_mesh::measure::area(&mesh),
            medxr_mesh::measure::enclosed_volume(&mesh) / 1000.0
        );
    }
    if one_glb {
        let parts: Vec<medxr_mesh::gltf::Part> = parts
            .iter()
            .map(|(name, color, mesh)| medxr_mesh::gltf::Part {
                name: name.clone(),
                mesh,
                color: *color,
            })
            .collect();
        medxr_mesh::gltf::write_glb(&parts, &args.out)?;
        println!(
            "wrote {} ({} labels, one node and material each)",
            args.out.display(),
            parts.len()
        );
    }
    Ok(())
}

/// One side of `medxr compare`: a surface, or a mask on a grid with its surface.
enum Side {
    Surface(Mesh),
    Mask {
        grid: medxr_volume::Geometry,
        mask: Vec<bool>,
        surface: Mesh,
    },
}

fn side(path: &std::path::Path, label: Option<i64>) -> Result<Side, String> {
    if medxr_mesh::export::Format::from_path(path).is_some() {
        return medxr_mesh::readers::read(path)
            .map(Side::Surface)
            .map_err(|e| medxr_volume::error::error_line(&e));
    }
    let volume = medxr_volume::open(path, &Default::default()).map_err(String::from)?;
    let value = |n: usize| volume.rescale.apply(volume.voxels.stored(n)).round() as i64;
    let mask: Vec<bool> = (0..volume.voxels.len())
        .map(|n| label.map_or(value(n) != 0, |l| value(n) == l))
        .collect();
    if !mask.contains(&true) {
        return Err(format!("{}: the mask is empty", path.display()));
    }
    let binary = Volume::new(
        volume.geometry.clone(),
        medxr_volume::Voxels::U8(mask.iter().map(|&m| m as u8).collect()),
        medxr_volume::Rescale::IDENTITY,
        medxr_volume::Modality::Other,
        "mask",
    )
    .expect("sizes match");
    Ok(Side::Mask {
        grid: volume.geometry.clone(),
        surface: medxr_mesh::labels::label_surface(&binary, 1),
        mask,
    })
}

/// `medxr compare A B`: the metrics between two surfaces, two masks, or a surface and a mask.
/// `medxr alpha`: the cloud's alpha shape, written and described.
pub fn alpha(args: &crate::cli::AlphaArgs) -> Result<String, String> {
    let format = medxr_mesh::export::Format::from_path(&args.out)
        .ok_or_else(|| format!("{}: write .stl, .obj, .ply or .glb", args.out.display()))?;
    let cloud =
        medxr_mesh::readers::read(&args.points).map_err(|e| medxr_volume::error::error_line(&e))?;
    let points: Vec<glam::DVec3> = cloud
        .positions
        .iter()
        .map(|p| glam::DVec3::from_array(p.map(f64::from)))
        .collect();
    let mesh = medxr_mesh::delaunay3::alpha_shape(&points, args.alpha)
        .map_err(|e| format!("{}: {e}", args.points.display()))?;
    if mesh.triangles.is_empty() {
        return Err(format!(
            "{}: no tetrahedron of the {} points has a circumradius within {} mm; try a larger --alpha",
            args.points.display(),
            points.len(),
            args.alpha
        ));
    }
    medxr_mesh::export::write(&mesh, &args.out, format, false)?;
    let topology = medxr_mesh::measure::topology(&mesh);
    Ok(format!(
        "wrote {} (alpha {} mm over {} points: {} vertices, {} triangles, {}; area {:.1} mm², enclosed volume {:.2} mL)",
        args.out.display(),
        args.alpha,
        points.len(),
        mesh.positions.len(),
        mesh.triangles.len(),
        if topology.is_closed_manifold() {
            "closed"
        } else {
            "not a closed manifold"
        },
        medxr_mesh::measure::area(&mesh),
        medxr_mesh::measure::enclosed_volume(&mesh) / 1000.0
    ))
}

/// Dice and voxel accuracy of two masks on one grid.
fn overlap(a: &[bool], b: &[bool], size: [usize; 3]) -> (f64, f64) {
    (
        medxr_volume::masks::dice(a, b),
        medxr_volume::masks::voxel_accuracy(a, b, size),
    )
}

pub fn compare(args: &crate::cli::CompareArgs) -> Result<String, String> {
    let (a, b) = (side(&args.a, args.label)?, side(&args.b, args.label)?);
    let surface = |s: &Side| match s {
        Side::Surface(m) | Side::Mask { surface: m, .. } => m.clone(),
    };
    let distances = medxr_mesh::metrics::surface_distances(&surface(&a), &surface(&b));
    let dice = match (&a, &b) {
        (
            Side::Mask {
                grid: ga, mask: ma, ..
            },
            Side::Mask {
                grid: gb, mask: mb, ..
            },
        ) => {
            if ga.size != gb.size
                || (ga.origin - gb.origin).abs().max_element() > 1e-3
                || (ga.spacing - gb.spacing).abs().max_element() > 1e-6
            {
                return Err(
                    "the two masks are on different grids; compare a mesh with a mask instead"
                        .into(),
                );
            }
            Some(overlap(ma, mb, ga.size))
        }
        (Side::Mask { grid, mask, .. }, Side::Surface(m))
        | (Side::Surface(m), Side::Mask { grid, mask, .. }) => Some(overlap(
            mask,
            &medxr_mesh::metrics::voxelise(m, grid),
            grid.size,
        )),
        _ => None,
    };
    let weights = args.accuracy.get()?;
    let accuracy = dice.map(|(d, a_vox)| {
        (
            d,
            a_vox,
            medxr_volume::masks::combined_accuracy(d, a_vox, weights),
        )
    });
    let volume_ml = |s: &Side| medxr_mesh::measure::enclosed_volume(&surface(s)).abs() / 1000.0;
    let (va, vb) = (volume_ml(&a), volume_ml(&b));
    if args.json {
        return Ok(serde_json::json!({
            "a": args.a.display().to_string(), "b": args.b.display().to_string(),
            "dice": accuracy.map(|a| a.0), "a_vox": accuracy.map(|a| a.1), "a_total": accuracy.map(|a| a.2),
            "hausdorff_mm": distances.hausdorff, "hd95_mm": distances.hd95, "mean_mm": distances.mean,
            "volume_a_ml": va, "volume_b_ml": vb,
        })
        .to_string());
    }
    let mut out = String::new();
    if let Some((d, a_vox, a_total)) = accuracy {
        out += &format!(
            "Dice {d:.5}, voxel accuracy A_vox {a_vox:.5}, combined A_total {a_total:.5} (weights {}, {})\n",
            weights[0], weights[1]
        );
    }
    out += &format!(
        "Hausdorff {:.3} mm, HD95 {:.3} mm, mean surface distance {:.3} mm\n",
        distances.hausdorff, distances.hd95, distances.mean
    );
    out += &format!("enclosed volume: A {va:.3} ml, B {vb:.3} ml");
    Ok(out)
}

/// The label map of a case folder: `segmentation.nii.gz`, else the one volume whose name says
/// `seg` or `label`.
fn case_labels(case: &std::path::Path) -> Option<PathBuf> {
    let kits = case.join("segmentation.nii.gz");
    if kits.exists() {
        return Some(kits);
    }
    let mut found: Vec<PathBuf> = std::fs::read_dir(case)
        .ok()?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            let name = p
                .file_name()
                .map(|n| n.to_string_lossy().to_ascii_lowercase())
                .unwrap_or_default();
            (name.ends_with(".nii") || name.ends_with(".nii.gz") || name.ends_with(".nrrd"))
                && (name.contains("seg") || name.contains("label"))
        })
        .collect();
    found.sort();
    (found.len() == 1).then(|| found.remove(0))
}

/// One case: every label's surface written to `out/CASE/label-N.ply`, and its CSV rows.
fn batch_case(
    labels_path: &std::path::Path,
    case_out: &std::path::Path,
    pipeline: Option<medxr_mesh::pipelines::Pipeline>,
    weights: [f64; 2],
) -> Result<(), String> {
    let volume = medxr_volume::open(labels_path, &Default::default()).map_err(String::from)?;
    std::fs::create_dir_all(case_out).map_err(|e| format!("{}: {e}", case_out.display()))?;
    let case = case_out
        .file_name()
        .map(|n| n.to_string_lossy().to_string())
        .unwrap_or_default();
    let voxel_ml =
        volume.geometry.spacing.x * volume.geometry.spacing.y * volume.geometry.spacing.z / 1000.0;
    let mut rows = Vec::new();
    for label in medxr_mesh::labels::labels_present(&volume) {
        let start = std::time::Instant::now();
        let mesh = match pipeline {
            Some(p) => medxr_mesh::pipelines::reconstruct(&volume, label, p),
            None => medxr_mesh::labels::label_surface(&volume, label),
        };
        let seconds = start.elapsed().as_secs_f64();
        medxr_mesh::export::write(
            &mesh,
            &case_out.join(format!("label-{label}.ply")),
            medxr_mesh::export::Format::Ply,
            false,
        )?;
        let mask: Vec<bool> = (0..volume.voxels.len())
            .map(|n| volume.rescale.apply(volume.voxels.stored(n)).round() as i64 == label)
            .collect();
        let back = medxr_mesh::metrics::voxelise(&mesh, &volume.geometry);
        let dice = medxr_volume::masks::dice(&mask, &back);
        let a_vox = medxr_volume::masks::voxel_accuracy(&mask, &back, volume.geometry.size);
        let a_total = medxr_volume::masks::combined_accuracy(dice, a_vox, weights);
        let d = medxr_mesh::metrics::surface_distances(
            &mesh,
            &medxr_mesh::labels::label_surface(&volume, label),
        );
        let voxels = mask.iter().filter(|&&m| m).count();
        rows.push(vec![
            case.clone(),
            label.to_string(),
            voxels.to_string(),
            format!("{:.4}", voxels as f64 * voxel_ml),
            format!(
                "{:.4}",
                medxr_mesh::measure::enclosed_volume(&mesh) / 1000.0
            ),
            mesh.triangles.len().to_string(),
            format!("{dice:.5}"),
            format!("{a_vox:.5}"),
            format!("{a_total:.5}"),
            format!("{:.4}", d.hausdorff),
            format!("{:.4}", d.hd95),
            format!("{:.4}", d.mean),
            medxr_mesh::measure::topology(&mesh)
                .is_closed_manifold()
                .to_string(),
            format!("{seconds:.3}"),
        ]);
    }
    // Written last: a case with this file is done and is skipped when the batch runs again.
    write_rows(&case_out.join("metrics.csv"), None, &rows)
}

/// The columns of the cohort CSV `medxr batch` and `medxr batch-collect` write.
const BATCH_HEADER: [&str; 14] = [
    "case",
    "label",
    "voxels",
    "mask_ml",
    "mesh_ml",
    "triangles",
    "dice",
    "a_vox",
    "a_total",
    "hausdorff_mm",
    "hd95_mm",
    "mean_mm",
    "closed",
    "seconds",
];

/// `rows` as CSV (quoted where a field needs it), after `header` when given.
fn write_rows(
    path: &std::path::Path,
    header: Option<&[&str]>,
    rows: &[Vec<String>],
) -> Result<(), String> {
    let fail = |e: &dyn std::fmt::Display| format!("{}: cannot write: {e}", path.display());
    let mut table = csv::Writer::from_path(path).map_err(|e| fail(&e))?;
    if let Some(header) = header {
        table.write_record(header).map_err(|e| fail(&e))?;
    }
    for row in rows {
        table.write_record(row).map_err(|e| fail(&e))?;
    }
    table.flush().map_err(|e| fail(&e))
}

/// Why a case folder cannot be meshed, before anything is read.
const NO_LABEL_MAP: &str = "no label map (segmentation.nii.gz, or one file named *seg* or *label*)";

/// One case of a cohort into `out/CASE`: its label map found (or given) and meshed, every label's
/// row in `out/CASE/metrics.csv`.
fn mesh_case(
    labels: Option<&std::path::Path>,
    case_out: &std::path::Path,
    pipeline: Option<medxr_mesh::pipelines::Pipeline>,
    weights: [f64; 2],
) -> Result<(), String> {
    let labels = labels.ok_or(NO_LABEL_MAP)?;
    batch_case(labels, case_out, pipeline, weights)
}

/// Every finished case's rows, in case order, and the failures' lines (a case whose rows cannot
/// be read is one).
fn collect_rows(
    out: &std::path::Path,
    cases: &[(String, Result<(), String>)],
) -> (Vec<Vec<String>>, Vec<String>) {
    let mut rows = Vec::new();
    let mut failures = Vec::new();
    for (case, result) in cases {
        let read = result.clone().and_then(|()| {
            let path = out.join(case).join("metrics.csv");
            csv::ReaderBuilder::new()
                .has_headers(false)
                .from_path(&path)
                .and_then(|table| {
                    table
                        .into_records()
                        .map(|r| r.map(|r| r.iter().map(String::from).collect::<Vec<_>>()))
                        .collect::<Result<Vec<_>, _>>()
                })
                .map_err(|e| format!("{}: cannot read its rows: {e}", path.display()))
        });
        match read {
            Ok(case_rows) => rows.extend(case_rows),
            Err(e) => failures.push(format!("{case}: {e}")),
        }
    }
    (rows, failures)
}

/// `medxr batch`: cases in parallel, finished ones skipped, one CSV of every case's rows.
pub fn batch(args: &crate::cli::BatchArgs) -> Result<String, String> {
    use rayon::prelude::*;
    let pipeline = args.pipeline.get();
    let weights = args.accuracy.get()?;
    let mut cases: Vec<PathBuf> = std::fs::read_dir(&args.dir)
        .map_err(|e| format!("{}: cannot read: {e}", args.dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_dir())
        .collect();
    cases.sort();
    if cases.is_empty() {
        return Err(format!("{}: no case folders", args.dir.display()));
    }
    let skipped = std::sync::atomic::AtomicUsize::new(0);
    let total = cases.len();
    let progress = crate::progress::bar(total as u64, "meshing", "cases");
    let results: Vec<(String, Result<(), String>)> = cases
        .par_iter()
        .map(|case| {
            let name = case
                .file_name()
                .expect("a folder has a name")
                .to_string_lossy()
                .to_string();
            let case_out = args.out.join(&name);
            let result = if case_out.join("metrics.csv").exists() {
                skipped.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                Ok(())
            } else {
                mesh_case(case_labels(case).as_deref(), &case_out, pipeline, weights)
            };
            progress.inc(1);
            (name, result)
        })
        .collect();
    progress.finish_and_clear();
    let (rows, failures) = collect_rows(&args.out, &results);
    let table = args.out.join("metrics.csv");
    write_rows(&table, Some(&BATCH_HEADER), &rows)?;
    let skipped = skipped.into_inner();
    let mut report = format!(
        "{} cases: {} done now, {skipped} already done, {} failed; wrote {}",
        total,
        total - skipped - failures.len(),
        failures.len(),
        table.display()
    );
    for f in failures {
        report += &format!("\n  {f}");
    }
    Ok(report)
}

/// What `medxr batch-case` leaves in `OUT/CASE/status.txt`: "ok", or "failed: " and the error.
const STATUS_FILE: &str = "status.txt";

/// `medxr batch-case`: one case as a workflow job runs it. A case that fails (bad or missing
/// labels) is recorded in its status file and is not an error of the job, so the workflow goes on
/// and reports it; only failing to write the record is.
pub fn batch_case_command(args: &crate::cli::BatchCaseArgs) -> Result<String, String> {
    let pipeline = args.pipeline.get();
    let weights = args.accuracy.get()?;
    let (name, labels) = match (&args.case, &args.labels, &args.name) {
        (Some(dir), None, name) => (
            name.clone().unwrap_or_else(|| {
                dir.file_name()
                    .map(|n| n.to_string_lossy().to_string())
                    .unwrap_or_default()
            }),
            case_labels(dir),
        ),
        (None, labels, Some(name)) => (name.clone(), labels.clone()),
        _ => return Err("give a CASE folder, or --name CASE (with --labels FILE)".into()),
    };
    if name.is_empty() || name.contains(['/', '\\']) || name.starts_with('.') {
        return Err(format!("{name:?} cannot name a case folder"));
    }
    let case_out = args.out.join(&name);
    std::fs::create_dir_all(&case_out).map_err(|e| format!("{}: {e}", case_out.display()))?;
    // A stale row file from an earlier failed try must not be collected.
    let _ = std::fs::remove_file(case_out.join("metrics.csv"));
    let result = mesh_case(labels.as_deref(), &case_out, pipeline, weights);
    let status = match &result {
        Ok(()) => "ok\n".to_string(),
        Err(e) => format!("failed: {e}\n"),
    };
    let path = case_out.join(STATUS_FILE);
    std::fs::write(&path, &status).map_err(|e| format!("{}: cannot write: {e}", path.display()))?;
    Ok(format!("{name}: {}", status.trim_end()))
}

/// `medxr batch-collect OUT`: the cohort CSV of every case folder `batch-case` recorded in OUT,
/// exactly as `medxr batch` assembles it, and the failures.
pub fn batch_collect(args: &crate::cli::BatchCollectArgs) -> Result<String, String> {
    let mut names: Vec<String> = std::fs::read_dir(&args.out)
        .map_err(|e| format!("{}: cannot read: {e}", args.out.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.join(STATUS_FILE).is_file())
        .filter_map(|p| p.file_name().map(|n| n.to_string_lossy().to_string()))
        .collect();
    names.sort();
    let cases: Vec<(String, Result<(), String>)> = names
        .into_iter()
        .map(|name| {
            let status =
                std::fs::read_to_string(args.out.join(&name).join(STATUS_FILE)).unwrap_or_default();
            let result = match status.trim_end().strip_prefix("failed: ") {
                Some(error) => Err(error.to_string()),
                None if status.trim_end() == "ok" => Ok(()),
                None => Err(format!("unreadable status {:?}", status.trim_end())),
            };
            (name, result)
        })
        .collect();
    let (rows, failures) = collect_rows(&args.out, &cases);
    let table = args
        .table
        .clone()
        .unwrap_or_else(|| args.out.join("metrics.csv"));
    write_rows(&table, Some(&BATCH_HEADER), &rows)?;
    let failed = args.out.join("failures.txt");
    std::fs::write(
        &failed,
        failures
            .iter()
            .map(|f| format!("{f}\n"))
            .collect::<String>(),
    )
    .map_err(|e| format!("{}: cannot write: {e}", failed.display()))?;
    let mut report = format!(
        "{} cases, {} failed; wrote {} and {}",
        cases.len(),
        failures.len(),
        table.display(),
        failed.display()
    );
    for f in failures {
        report += &format!("\n  {f}");
    }
    Ok(report)
}

/// `medxr mesh RTSTRUCT --roi NAME`: the surface through the ROI's closed planar contours.
pub fn run_roi(args: &MeshArgs) -> Result<(), String> {
    let path = args
        .source
        .path
        .as_ref()
        .ok_or("--roi needs the RTSTRUCT file as PATH")?;
    let wanted = args.roi.as_deref().expect("checked by the caller");
    let set = medxr_volume::rt::read_structure_set(path).map_err(String::from)?;
    let roi = set
        .roi(wanted)
        .map_err(|e| format!("{}: {e}", path.display()))?;
    let structure =
        PlanarStructure::from_roi(roi).map_err(|e| format!("{}: {e}", path.display()))?;
    super::rt::warn_contour_issues(path, &structure);
    let mut mesh = structure.surface(structure.default_pixel_mm());
    let format = medxr_mesh::export::Format::from_path(&args.out)
        .ok_or_else(|| format!("{}: write .stl, .obj, .ply or .glb", args.out.display()))?;
    if let Some(spec) = &args.smooth {
        smooth(&mut mesh, spec)?;
    }
    if let Some(x) = args.decimate {
        mesh = medxr_mesh::decimate::decimate(&mesh, decimation_target(x, mesh.triangles.len())?);
    }
    for _ in 0..args.subdivide {
        mesh = medxr_mesh::subdivide::loop_subdivide(&mesh);
    }
    medxr_mesh::export::write(&mesh, &args.out, format, args.ras)?;
    let (enclosed, stack) = (
        medxr_mesh::measure::enclosed_volume(&mesh),
        structure.stack_volume(),
    );
    println!(
        "wrote {} (ROI {:?}: {} planes of contours, {} triangles, {}; enclosed volume {:.3} mL, contour stack {:.3} mL, {:+.2} %)",
        args.out.display(),
        roi.name,
        structure.planes.len(),
        mesh.triangles.len(),
        if medxr_mesh::measure::topology(&mesh).is_closed_manifold() {
            "closed"
        } else {
            "open"
        },
        enclosed / 1000.0,
        stack / 1000.0,
        100.0 * (enclosed / stack - 1.0)
    );
    Ok(())
}
