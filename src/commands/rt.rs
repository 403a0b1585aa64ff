//! `medxr drr`, `medxr rt` and `medxr smooth-body`: the radiotherapy plugin's
//! algorithms on files.

use crate::cli::{BeamArgs, DrrArgs, RtArgs, SmoothBodyArgs};
use glam::{DVec2, DVec3};
use medxr_mesh::Mesh;
use medxr_radiotherapy::beam::{Aperture, BeamPose, PatientPosition};
use medxr_radiotherapy::body::{self, BodyOptions, SKIN_HU};
use medxr_radiotherapy::drr::{
    Attenuation, BeamHardening, Detector, Integrator, MuVolume, grey_rgba, optical_length,
};
use medxr_radiotherapy::plan::{PlannedBeam, planned_beams};
use medxr_radiotherapy::respiration::{self, SmoothOptions};
use medxr_radiotherapy::skin::{RayMesh, ssd};
use medxr_radiotherapy::structures::PlanarStructure;
use medxr_volume::rt::{StructureSet, read_plan, read_structure_set};
use medxr_volume::{Modality, Rescale, Volume, Voxels};
use serde_json::json;
use std::path::Path;
use std::time::Instant;

fn plan_beams(path: &Path, control_point: usize) -> Result<Vec<PlannedBeam>, String> {
    let plan = read_plan(path).map_err(String::from)?;
    planned_beams(&plan, control_point).map_err(|e| format!("{}: {e}", path.display()))
}

/// The beam the flags describe: a plan's beam, or one built from angles around the volume.
pub fn beam_from_args(args: &BeamArgs, volume: &Volume) -> Result<PlannedBeam, String> {
    if let Some(path) = &args.plan {
        let beams = plan_beams(path, args.control_point)?;
        return match args.beam {
            None => Ok(beams[0].clone()),
            Some(n) => beams
                .into_iter()
                .find(|b| b.number == n)
                .ok_or_else(|| format!("{}: the plan has no beam number {n}", path.display())),
        };
    }
    let isocenter = match &args.isocenter {
        Some(text) => DVec3::from(crate::cli::numbers::<3>(text, "--isocenter", ',')?),
        None => volume.geometry.center_lps(),
    };
    let aperture = match &args.jaws {
        Some(text) => {
            let [x1, x2, y1, y2] = crate::cli::numbers::<4>(text, "--jaws", ',')?;
            if x1 >= x2 || y1 >= y2 {
                return Err(format!(
                    "--jaws: X1 < X2 and Y1 < Y2 are needed, not {text}"
                ));
            }
            Aperture {
                rects: vec![[DVec2::new(x1, y1), DVec2::new(x2, y2)]],
            }
        }
        None => Aperture { rects: Vec::new() },
    };
    if !(args.sad > 0.0) {
        return Err(format!("--sad must be positive, not {}", args.sad));
    }
    Ok(PlannedBeam {
        number: 0,
        name: "free".into(),
        pose: BeamPose {
            gantry: args.gantry,
            collimator: args.collimator,
            couch: args.couch,
            isocenter,
            sad: args.sad,
            patient_position: PatientPosition::from_dicom(&args.position)?,
        },
        aperture,
        plan_ssd: None,
    })
}

fn size_pair(text: &str, what: &str) -> Result<[f64; 2], String> {
    crate::cli::numbers::<2>(text, what, 'x')
}

fn hardening_mask(args: &DrrArgs, ct: &Volume) -> Result<Option<Vec<bool>>, String> {
    let Some(spec) = &args.mask else {
        return Ok(None);
    };
    let g = &ct.geometry;
    let mask = if spec == "lungs" {
        let body = body::body_mask(ct, &BodyOptions::default())?;
        (0..g.voxel_count())
            .map(|n| {
                let (i, j, k) = (
                    n % g.size[0],
                    (n / g.size[0]) % g.size[1],
                    n / (g.size[0] * g.size[1]),
                );
                body[n] && ct.value(i, j, k) <= -400.0
            })
            .collect()
    } else if let Some(point) = spec.strip_prefix("airway:") {
        let seed = DVec3::from(crate::cli::numbers::<3>(point, "--mask airway", ',')?);
        let [lo, hi] = crate::cli::numbers::<2>(&args.airway_hu, "--airway-hu", ':')?;
        body::airway_mask(ct, seed, (lo, hi), 2.0)?
    } else {
        let path = Path::new(spec);
        let labels = medxr_volume::open(path, &Default::default()).map_err(String::from)?;
        if labels.geometry.size != g.size {
            return Err(format!(
                "{}: the mask's grid {:?} is not the CT's {:?}",
                path.display(),
                labels.geometry.size,
                g.size
            ));
        }
        (0..g.voxel_count())
            .map(|n| labels.voxels.stored(n) != 0.0)
            .collect()
    };
    Ok(Some(mask))
}

/// One line from `a` to `b` (pixel coordinates) in `rgba`.
fn draw_line(rgba: &mut [u8], [w, h]: [usize; 2], a: [f64; 2], b: [f64; 2], colour: [u8; 3]) {
    let steps = (b[0] - a[0]).abs().max((b[1] - a[1]).abs()).ceil().max(1.0) as usize;
    for s in 0..=steps {
        let t = s as f64 / steps as f64;
        let (x, y) = (a[0] + (b[0] - a[0]) * t, a[1] + (b[1] - a[1]) * t);
        if x >= 0.0 && y >= 0.0 && (x as usize) < w && (y as usize) < h {
            let n = 4 * ((y as usize) * w + x as usize);
            rgba[n..n + 3].copy_from_slice(&colour);
        }
    }
}

pub fn run_drr(args: &DrrArgs, ct: &Volume) -> Result<String, String> {
    let beam = beam_from_args(&args.beam, ct)?;
    let [dw, dh] = size_pair(&args.detector, "--detector")?;
    let [pw, ph] = size_pair(&args.pixels, "--pixels")?;
    let detector = Detector {
        sid: args.sid,
        size_mm: [dw, dh],
        pixels: [pw as usize, ph as usize],
    };
    detector.validate()?;
    let weights = crate::cli::numbers::<4>(&args.weights, "--weights", ',')?;
    let attenuation = Attenuation {
        mu_water: args.mu_water,
        weights,
    };
    let hardening = hardening_mask(args, ct)?.map(|mask| BeamHardening {
        weight: args.hardening_weight,
        low_energy_share: args.low_energy_share,
        mask,
    });
    let frame = beam.pose.frame();
    let gpu = args.backend == crate::cli::Backend::Gpu;
    if gpu && args.siddon {
        return Err("--siddon runs on the CPU: leave out --backend gpu".into());
    }
    let mu = MuVolume::new(ct, &attenuation, hardening.as_ref())?;
    let start = Instant::now();
    let lengths = if gpu {
        let shading = medxr_rendering::DrrShading {
            gamma: args.gamma,
            raw: true,
        };
        let mut renderer = crate::headless::drr::GpuDrr::new(&mu, &detector, shading, true)?;
        renderer.set_beam(&frame, &detector);
        renderer.optical_length()?
    } else {
        let integrator = if args.siddon {
            Integrator::Siddon
        } else {
            Integrator::Sampled
        };
        optical_length(&mu, &frame, &detector, integrator)?
    };
    let seconds = start.elapsed().as_secs_f64();
    let mut rgba = grey_rgba(&lengths, args.gamma);
    let structures = match &args.structures {
        Some(path) => Some((
            path.as_path(),
            read_structure_set(path).map_err(String::from)?,
        )),
        None => None,
    };
    if let (Some(name), Some((path, set))) = (&args.blend_roi, &structures) {
        blend_roi(&mut rgba, path, set, name, &frame, &detector, args)?;
    }
    let size = detector.pixels;
    let at_iso = |p: DVec2| detector.project(&frame, frame.at_isocenter_plane(p));
    for outline in beam.aperture.outline(1.0) {
        for n in 0..outline.len() {
            if let (Some(a), Some(b)) =
                (at_iso(outline[n]), at_iso(outline[(n + 1) % outline.len()]))
            {
                draw_line(&mut rgba, size, a, b, [255, 220, 0]);
            }
        }
    }
    if let Some((_, set)) = &structures {
        for roi in &set.rois {
            for contour in &roi.contours {
                let pts: Vec<_> = contour
                    .points
                    .iter()
                    .filter_map(|p| detector.project(&frame, *p))
                    .collect();
                for n in 0..pts.len() {
                    draw_line(&mut rgba, size, pts[n], pts[(n + 1) % pts.len()], roi.color);
                }
            }
        }
    }
    crate::write_rgba_png(&args.out, size[0] as u32, size[1] as u32, &rgba)?;
    if let Some(path) = &args.out_raw {
        let raw = Volume::new(
            detector.geometry(&frame),
            Voxels::F32(lengths.clone()),
            Rescale::IDENTITY,
            Modality::Other,
            "DRR optical length sum(mu dx)",
        )
        .map_err(String::from)?;
        medxr_volume::write::write_nrrd(&raw, path, false)?;
    }
    let max = lengths.iter().cloned().fold(0.0f32, f32::max);
    Ok(format!(
        "DRR {}x{} px of beam {} ({}): gantry {:.1}, collimator {:.1}, couch {:.1} deg, SAD {:.1}, SID {:.1} mm; max optical length {max:.3}; {:.3} s ({})",
        size[0],
        size[1],
        beam.number,
        beam.name,
        beam.pose.gantry,
        beam.pose.collimator,
        beam.pose.couch,
        beam.pose.sad,
        detector.sid,
        seconds,
        match (gpu, args.siddon) {
            (true, _) => "GPU",
            (false, true) => "CPU, Siddon",
            (false, false) => "CPU",
        }
    ))
}

/// Eq 5.13-5.15: the ROI's surface as seen from the source, blended over the DRR in its colour.
fn blend_roi(
    rgba: &mut [u8],
    structures: &Path,
    set: &StructureSet,
    name: &str,
    frame: &medxr_radiotherapy::beam::BeamFrame,
    detector: &Detector,
    args: &DrrArgs,
) -> Result<(), String> {
    let roi = set
        .roi(name)
        .map_err(|e| format!("{}: {e}", structures.display()))?;
    let structure =
        PlanarStructure::from_roi(roi).map_err(|e| format!("{}: {e}", structures.display()))?;
    warn_contour_issues(structures, &structure);
    let mesh = structure.surface(structure.default_pixel_mm());
    let view = medxr_radiotherapy::drr::surface_rendering(frame, detector, &RayMesh::new(&mesh));
    let depths = view.iter().flatten().map(|(t, _)| *t);
    let (near, far) = depths.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), t| {
        (a.min(t), b.max(t))
    });
    for (pixel, hit) in rgba.chunks_exact_mut(4).zip(&view) {
        let Some((t, shade)) = hit else { continue };
        let depth =
            (args.depth_weight > 0.0 && far > near).then_some((*t, near, far, args.depth_weight));
        for c in 0..3 {
            let drr = pixel[c] as f64 / 255.0;
            let surface = shade * roi.color[c] as f64 / 255.0;
            let mixed = medxr_radiotherapy::drr::blend(drr, surface, args.blend_weight, depth);
            pixel[c] = (mixed * 255.0).round() as u8;
        }
    }
    Ok(())
}

/// The contours a structure skipped or repaired, one warning line each, naming the file.
pub fn warn_contour_issues(path: &Path, structure: &PlanarStructure) {
    for issue in &structure.issues {
        eprintln!(
            "medxr: warning: {}: ROI {:?}: {issue}",
            path.display(),
            structure.name
        );
    }
}

/// The skin to measure SSD on: a structure set's body outline (as planning systems use), else the
/// CT's body surface.
fn skin_surface(
    structures: Option<(&Path, &StructureSet)>,
    ct: Option<&Volume>,
) -> Result<(String, Mesh), String> {
    if let Some((path, set)) = structures {
        let (body, mesh) =
            body::body_from_structures(set).map_err(|e| format!("{}: {e}", path.display()))?;
        warn_contour_issues(path, &body);
        return Ok((format!("ROI {}", body.name), mesh));
    }
    let ct = ct.ok_or("SSD needs the body: give --structures (EXTERNAL/BODY ROI) or --ct")?;
    let mask = body::body_mask(ct, &BodyOptions::default())?;
    Ok((
        format!("CT body at {SKIN_HU} HU"),
        body::body_surface(ct, &mask, SKIN_HU),
    ))
}

/// The FrameOfReferenceUID of the DICOM series `path` holds (`series`, else the largest), read
/// from the headers alone; `None` for other formats, which carry none.
pub fn frame_of_reference_of(path: &Path, series: Option<&str>) -> Result<Option<String>, String> {
    use medxr_volume::{Format, load};
    if load::detect_format(path).map_err(String::from)? != Format::Dicom {
        return Ok(None);
    }
    let all = medxr_volume::dicom::scan(path).map_err(String::from)?;
    let chosen = load::choose_series(&all, series, path).map_err(String::from)?;
    Ok(chosen.frame_of_reference.clone())
}

pub fn run_rt(args: &RtArgs) -> Result<String, String> {
    let plan = read_plan(&args.plan).map_err(String::from)?;
    let beams = planned_beams(&plan, args.control_point)
        .map_err(|e| format!("{}: {e}", args.plan.display()))?;
    let set = match &args.structures {
        Some(path) => Some((
            path.as_path(),
            read_structure_set(path).map_err(String::from)?,
        )),
        None => None,
    };
    if let (Some((path, set)), false) = (&set, args.ignore_frame_of_reference) {
        medxr_volume::rt::check_frame_of_reference(
            "structure set",
            set.frame_of_reference.as_deref(),
            "plan",
            plan.frame_of_reference.as_deref(),
        )
        .map_err(|e| format!("{}: {e}", path.display()))?;
    }
    let ct = match &args.ct {
        Some(path) => {
            let loaded = medxr_volume::load(path, &Default::default()).map_err(String::from)?;
            if !args.ignore_frame_of_reference {
                medxr_volume::rt::check_frame_of_reference(
                    "CT",
                    loaded.frame_of_reference.as_deref(),
                    "plan",
                    plan.frame_of_reference.as_deref(),
                )
                .map_err(|e| format!("{}: {e}", path.display()))?;
            }
            Some(loaded.volume)
        }
        None => None,
    };
    let skin = if set.is_some() || ct.is_some() {
        let (source, mesh) = skin_surface(set.as_ref().map(|(p, s)| (*p, s)), ct.as_ref())?;
        Some((source, RayMesh::new(&mesh)))
    } else {
        None
    };
    let rows: Vec<_> = beams
        .iter()
        .map(|b| {
            let frame = b.pose.frame();
            let computed = skin.as_ref().and_then(|(_, s)| ssd(&frame, s));
            (b, frame, computed)
        })
        .collect();
    if args.json {
        let list: Vec<_> = rows
            .iter()
            .map(|(b, f, computed)| {
                json!({
                    "number": b.number,
                    "name": b.name,
                    "gantry_deg": b.pose.gantry,
                    "collimator_deg": b.pose.collimator,
                    "couch_deg": b.pose.couch,
                    "isocenter_mm": b.pose.isocenter.to_array(),
                    "source_mm": f.source.to_array(),
                    "sad_mm": b.pose.sad,
                    "field_area_cm2": b.aperture.area_mm2() / 100.0,
                    "ssd_mm": computed,
                    "plan_ssd_mm": b.plan_ssd,
                })
            })
            .collect();
        let value = json!({
            "skin": skin.as_ref().map(|(s, _)| s.clone()),
            "beams": list,
        });
        return Ok(serde_json::to_string_pretty(&value).expect("plain JSON"));
    }
    let mut out = String::new();
    if let Some((source, _)) = &skin {
        out += &format!("skin: {source}\n");
    }
    for (b, _, computed) in &rows {
        let iso = b.pose.isocenter;
        out += &format!(
            "beam {} {:?}: gantry {:.1}, collimator {:.1}, couch {:.1} deg; isocentre ({:.1}, {:.1}, {:.1}) mm; SAD {:.1} mm; field {:.1} cm2",
            b.number,
            b.name,
            b.pose.gantry,
            b.pose.collimator,
            b.pose.couch,
            iso.x,
            iso.y,
            iso.z,
            b.pose.sad,
            b.aperture.area_mm2() / 100.0
        );
        match computed {
            Some(s) => out += &format!("; SSD {s:.1} mm"),
            None if skin.is_some() => out += "; the central axis misses the skin",
            None => {}
        }
        if let Some(p) = b.plan_ssd {
            out += &format!(" (plan: {p:.1} mm");
            if let Some(s) = computed {
                out += &format!(", difference {:+.1} mm", s - p);
            }
            out += ")";
        }
        out += "\n";
    }
    Ok(out.trim_end().to_string())
}

fn range(text: &str, what: &str) -> Result<(f64, f64), String> {
    let [a, b] = crate::cli::numbers::<2>(text, what, ':')?;
    Ok((a, b))
}

pub fn run_smooth_body(args: &SmoothBodyArgs, ct: &Volume) -> Result<String, String> {
    let mask = body::body_mask(ct, &BodyOptions::default())?;
    let traced = respiration::trace(ct, &mask, SKIN_HU, args.angles)?;
    let slices = match &args.slices {
        Some(text) => {
            let (a, b) = range(text, "--slices")?;
            if a < 0.0 || b < 0.0 || a.fract() != 0.0 || b.fract() != 0.0 {
                return Err(format!("--slices: {text:?} is not two slice numbers"));
            }
            Some((a as usize, b as usize))
        }
        None => None,
    };
    let options = SmoothOptions {
        kernel: args.kernel,
        slices,
        angle_range: args
            .angle_range
            .as_deref()
            .map(|t| range(t, "--angle-range"))
            .transpose()?,
        ..SmoothOptions::default()
    };
    let (smoothed, report) = respiration::smooth(&traced, &options)?;
    let before = traced.surface()?;
    let after = smoothed.surface()?;
    let (v0, v1) = (
        medxr_mesh::measure::enclosed_volume(&before),
        medxr_mesh::measure::enclosed_volume(&after),
    );
    let format = medxr_mesh::export::Format::from_path(&args.out)
        .ok_or_else(|| format!("{}: write .ply, .stl, .obj or .glb", args.out.display()))?;
    medxr_mesh::export::write(&after, &args.out, format, false)?;
    let mut out = format!(
        "traced {} slices at {} angles; {} moving-average passes (kernel {}), T_SDE {:.1} %\n",
        traced.radii.len(),
        traced.angles(),
        report.passes,
        args.kernel,
        report.t_sde.last().copied().unwrap_or(0.0)
    );
    out += "slice  max_mm  mean_mm\n";
    for k in 0..report.max_displacement.len() {
        out += &format!(
            "{k:5}  {:6.2}  {:7.2}\n",
            report.max_displacement[k], report.mean_displacement[k]
        );
    }
    out += &format!(
        "volume {:.1} -> {:.1} ml ({:+.2} %)\n",
        v0 / 1000.0,
        v1 / 1000.0,
        100.0 * (v1 - v0) / v0
    );
    if let Some(path) = &args.plan {
        let (rb, ra) = (RayMesh::new(&before), RayMesh::new(&after));
        for b in plan_beams(path, 0)? {
            let f = b.pose.frame();
            let show = |s: Option<f64>| s.map_or("misses".to_string(), |s| format!("{s:.1} mm"));
            out += &format!(
                "beam {} {:?}: SSD {} before, {} after\n",
                b.number,
                b.name,
                show(ssd(&f, &rb)),
                show(ssd(&f, &ra))
            );
        }
    }
    out += &format!("wrote {}", args.out.display());
    Ok(out)
}
