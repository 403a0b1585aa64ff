//! `medxr info`: what a file holds and where it sits in the patient, as text or JSON.

use crate::cli::InfoArgs;
use medxr_volume::{Loaded, Modality, Volume};
use serde_json::{Value, json};

/// `medxr info`: a volume's description, or an RT plan's or structure set's when the file is not
/// an image.
pub fn run(args: InfoArgs) -> Result<(), String> {
    let probes = args
        .probe
        .iter()
        .map(|p| parse_probe(p))
        .collect::<Result<Vec<_>, _>>()?;
    let loaded = match crate::load_source_reporting(&args.source) {
        Ok(loaded) => loaded,
        Err(e) => {
            // Not an image: it may be an RT plan or structure set.
            let rt = args
                .source
                .path
                .as_deref()
                .filter(|p| p.is_file())
                .and_then(rt_json);
            let Some(rt) = rt else { return Err(e) };
            println!(
                "{}",
                if args.json {
                    rt.to_string()
                } else {
                    serde_json::to_string_pretty(&rt).unwrap_or_default()
                }
            );
            return Ok(());
        }
    };
    // An RTDOSE grid's units and summation type, beside the grid.
    let dose = args
        .source
        .path
        .as_deref()
        .filter(|p| loaded.volume.modality == Modality::Dose && p.is_file())
        .and_then(|p| medxr_volume::rt::read_dose_info(p).ok());
    if args.json {
        let mut value = to_json(&loaded, &probes, args.show_phi)?;
        if let Some(d) = &dose {
            value["dose"] = json!({ "units": d.units, "summation_type": d.summation_type,
                                    "frame_of_reference": d.frame_of_reference });
        }
        println!("{value}");
    } else {
        print!("{}", to_text(&loaded, &probes, args.show_phi)?);
        if let Some(d) = &dose {
            println!(
                "dose          units {}, summation {}",
                d.units, d.summation_type
            );
        }
    }
    Ok(())
}

/// Voxel indices to report values at, parsed from "i,j,k".
pub fn parse_probe(text: &str) -> Result<[usize; 3], String> {
    let parts: Vec<_> = text.split(',').map(|p| p.trim().parse::<usize>()).collect();
    match parts.as_slice() {
        [Ok(i), Ok(j), Ok(k)] => Ok([*i, *j, *k]),
        _ => Err(format!("--probe {text:?} is not three voxel indices i,j,k")),
    }
}

fn probe_values(volume: &Volume, probes: &[[usize; 3]]) -> Result<Vec<Value>, String> {
    let size = volume.geometry.size;
    probes
        .iter()
        .map(|&[i, j, k]| {
            if i >= size[0] || j >= size[1] || k >= size[2] {
                return Err(format!(
                    "--probe {i},{j},{k} is outside the {}x{}x{} grid",
                    size[0], size[1], size[2]
                ));
            }
            Ok(json!({ "index": [i, j, k], "value": volume.value(i, j, k) }))
        })
        .collect()
}

/// The geometry and statistics of `volume` as one JSON object (direction row-major, columns
/// the i/j/k axes, as SimpleITK's GetDirection).
pub fn to_json(loaded: &Loaded, probes: &[[usize; 3]], show_phi: bool) -> Result<Value, String> {
    let volume = &loaded.volume;
    let g = &volume.geometry;
    let d = g.direction;
    let direction: Vec<f64> = (0..3)
        .flat_map(|r| (0..3).map(move |c| d.col(c)[r]))
        .collect();
    let stats = volume.stats();
    Ok(json!({
        "description": volume.description,
        "modality": volume.modality.dicom_code(),
        "size": g.size,
        "spacing": g.spacing.to_array(),
        "origin": g.origin.to_array(),
        "direction": direction,
        "voxel_type": volume.voxels.type_name(),
        "rescale": { "slope": volume.rescale.slope, "intercept": volume.rescale.intercept },
        "unit": volume.modality.unit(),
        "min": stats.min,
        "max": stats.max,
        "mean": stats.mean,
        "probes": probe_values(volume, probes)?,
        "colour": volume.colour.as_ref().map(|c| json!({
            "channels": c.channels,
            "sample_type": c.samples.type_name(),
            "full_scale": c.full_scale,
            "scalar": c.scalar.name(),
        })),
        "series": loaded.series.iter().map(|s| json!({
            "id": s.id, "description": s.description, "modality": s.modality, "slices": s.slices,
        })).collect::<Vec<_>>(),
        "chosen_series": loaded.chosen_series,
        "warnings": loaded.warnings,
        "patient": patient_json(loaded, show_phi),
    }))
}

/// Patient identifiers only when asked for.
fn patient_json(loaded: &Loaded, show_phi: bool) -> Value {
    match (&loaded.patient, show_phi) {
        (Some(p), true) => json!({ "name": p.name, "id": p.id, "birth_date": p.birth_date }),
        _ => Value::Null,
    }
}

pub fn to_text(loaded: &Loaded, probes: &[[usize; 3]], show_phi: bool) -> Result<String, String> {
    let volume = &loaded.volume;
    let g = &volume.geometry;
    let stats = volume.stats();
    let unit = volume.modality.unit();
    let mut out = String::new();
    let mut line = |s: String| {
        out.push_str(&s);
        out.push('\n');
    };
    if !loaded.series.is_empty() {
        line(format!("{} series:", loaded.series.len()));
        for s in &loaded.series {
            let mark = if loaded.chosen_series.as_deref() == Some(s.id.as_str()) {
                "*"
            } else {
                " "
            };
            line(format!(
                "{mark} {}  {}  {} slices  {}",
                s.id, s.modality, s.slices, s.description
            ));
        }
    }
    if let (Some(p), true) = (&loaded.patient, show_phi) {
        line(format!(
            "patient       {} (ID {}, born {})",
            p.name, p.id, p.birth_date
        ));
    }
    line(volume.description.clone());
    line(format!("modality      {}", volume.modality.dicom_code()));
    line(format!(
        "size          {} x {} x {} voxels ({})",
        g.size[0],
        g.size[1],
        g.size[2],
        volume.voxels.type_name()
    ));
    line(format!(
        "spacing       {:.6} x {:.6} x {:.6} mm",
        g.spacing.x, g.spacing.y, g.spacing.z
    ));
    line(format!(
        "origin (LPS)  {:.6}, {:.6}, {:.6} mm",
        g.origin.x, g.origin.y, g.origin.z
    ));
    for (axis, name) in ["i", "j", "k"].iter().enumerate() {
        let c = g.direction.col(axis);
        line(format!(
            "{name} axis (LPS) {:+.6}, {:+.6}, {:+.6}",
            c.x, c.y, c.z
        ));
    }
    if let Some(c) = &volume.colour {
        line(format!(
            "colour        {} ({} samples, full scale {}); values are the {}",
            if c.channels == 4 { "RGBA" } else { "RGB" },
            c.samples.type_name(),
            c.full_scale,
            c.scalar.name()
        ));
    }
    line(format!(
        "rescale       {} x stored + {}",
        volume.rescale.slope, volume.rescale.intercept
    ));
    line(format!(
        "values        min {} max {} mean {:.4} {unit}",
        stats.min, stats.max, stats.mean
    ));
    for probe in probe_values(volume, probes)? {
        line(format!("probe {} = {}", probe["index"], probe["value"]));
    }
    Ok(out)
}

/// A DICOM-RT plan or structure set described as JSON, or `None` when `path` is neither.
pub fn rt_json(path: &std::path::Path) -> Option<Value> {
    use medxr_volume::rt::{read_plan, read_structure_set};
    if let Ok(plan) = read_plan(path) {
        let beams: Vec<Value> = plan
            .beams
            .iter()
            .map(|b| {
                let cps: Vec<Value> = b
                    .control_points
                    .iter()
                    .map(|cp| {
                        json!({
                            "index": cp.index, "gantry_angle": cp.gantry_angle, "collimator_angle": cp.collimator_angle,
                            "couch_angle": cp.couch_angle, "isocenter": cp.isocenter.map(|v| v.to_array()),
                            "jaws_x": cp.jaws_x, "jaws_y": cp.jaws_y, "mlc_leaf_positions": cp.mlc.as_ref().map(Vec::len),
                            "source_to_surface_distance": cp.source_to_surface_distance,
                        })
                    })
                    .collect();
                json!({ "number": b.number, "name": b.name, "radiation_type": b.radiation_type,
                        "source_axis_distance": b.source_axis_distance, "control_points": cps })
            })
            .collect();
        return Some(
            json!({ "rt_plan": { "label": plan.label, "frame_of_reference": plan.frame_of_reference,
                                         "prescription_gy": plan.prescription_gy, "beams": beams } }),
        );
    }
    let set = read_structure_set(path).ok()?;
    let rois: Vec<Value> = set
        .rois
        .iter()
        .map(|r| json!({ "number": r.number, "name": r.name, "color": r.color, "contours": r.contours.len(),
                         "points": r.contours.iter().map(|c| c.points.len()).sum::<usize>() }))
        .collect();
    Some(
        json!({ "rt_structure_set": { "label": set.label, "frame_of_reference": set.frame_of_reference,
                                        "rois": rois } }),
    )
}
