//! `medxr implant`: a model (a screw, a plate, an instrument) placed in the patient by its tip
//! and axis or a saved pose, with its pose and its contacts with every structure; and the
//! generated bone screw written as a model file.

use crate::cli::{ImplantPlaceArgs, ScrewArgs};
use glam::DVec3;
use medxr_rehearsal::implant::{
    Contact, Pose, contacts, from_itk_tfm, from_pose_json, placed, screw as screw_model,
    to_itk_tfm, to_pose_json,
};
use serde_json::json;
use std::path::Path;

fn point(text: &str, what: &str) -> Result<DVec3, String> {
    crate::cli::numbers::<3>(text, what, ',').map(DVec3::from)
}

pub fn screw(args: &ScrewArgs) -> Result<String, String> {
    for (value, what) in [(args.diameter, "--diameter"), (args.length, "--length")] {
        if !(value.is_finite() && value > 0.0 && value <= 500.0) {
            return Err(format!("{what} {value}: must be a size in mm, 0 to 500"));
        }
    }
    let format = medxr_mesh::export::Format::from_path(&args.out)
        .ok_or_else(|| format!("{}: write .stl, .obj, .ply or .glb", args.out.display()))?;
    let model = screw_model(args.diameter, args.length);
    medxr_mesh::export::write(&model, &args.out, format, false)?;
    Ok(format!(
        "{}: a {} x {} mm screw, {} triangles",
        args.out.display(),
        args.diameter,
        args.length,
        model.triangles.len()
    ))
}

/// A pose file: JSON as `--out-pose` writes it, or an ITK transform.
pub fn read_pose(path: &Path) -> Result<Pose, String> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| format!("{}: cannot read: {e}", path.display()))?;
    let is_tfm = path
        .extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("tfm") || e.eq_ignore_ascii_case("txt"));
    let pose = if is_tfm {
        from_itk_tfm(&text)
    } else {
        from_pose_json(&text)
    };
    pose.map_err(|e| format!("{}: {e}", path.display()))
}

pub fn place(args: &ImplantPlaceArgs) -> Result<String, String> {
    let model = medxr_mesh::readers::read(&args.model)?;
    if model.triangles.is_empty() {
        return Err(format!(
            "{}: the model has no triangles",
            args.model.display()
        ));
    }
    let pose = match (&args.tip, &args.toward, &args.pose) {
        (Some(tip), Some(toward), _) => {
            let (tip, toward) = (point(tip, "--tip")?, point(toward, "--toward")?);
            Pose::aligned(tip, toward)
                .ok_or("--tip and --toward are the same point: no axis".to_string())?
        }
        (_, _, Some(file)) => read_pose(file)?,
        _ => return Err("give --tip and --toward, or --pose".into()),
    };
    let outputs = [&args.out_pose, &args.out_tfm];
    let inputs = [
        args.source.path.as_ref(),
        args.structures.as_ref(),
        Some(&args.model),
        args.pose.as_ref(),
    ];
    for out in outputs.into_iter().flatten() {
        super::refuse_overwrite(out, &inputs, "the pose")?;
    }
    let structures =
        super::plan_path::structures_for(&args.source, args.structures.as_deref(), || {
            crate::load_volume(&args.source).map(|v| v.geometry)
        })?;
    let implant = placed(&model, &pose);
    let found = match &structures {
        Some(map) => contacts(
            &implant,
            &medxr_rehearsal::structures::surfaces(map),
            map.labels(),
            &map.geometry,
        ),
        None => Vec::new(),
    };
    let model_name = args
        .model
        .file_name()
        .map_or(String::new(), |n| n.to_string_lossy().into_owned());
    if let Some(out) = &args.out_pose {
        std::fs::write(out, to_pose_json(&args.name, &model_name, &pose))
            .map_err(|e| format!("{}: cannot write: {e}", out.display()))?;
    }
    if let Some(out) = &args.out_tfm {
        std::fs::write(out, to_itk_tfm(&pose))
            .map_err(|e| format!("{}: cannot write: {e}", out.display()))?;
    }
    Ok(if args.json {
        json_report(&args.name, &pose, &found)
    } else {
        text_report(&args.name, &pose, &found, structures.is_some())
    })
}

/// The pose's matrix, one row a line, as the report and the replay print it (rotations to
/// 4 decimals, translations to 3).
pub fn matrix_lines(pose: &Pose) -> Vec<String> {
    pose.rows_rounded(4, 3)
        .iter()
        .map(|r| format!("  [{:9.4} {:9.4} {:9.4} {:9.3}]", r[0], r[1], r[2], r[3]))
        .collect()
}

/// One line per structure: intersects (with the volume inside) or the distance.
pub fn contact_lines(found: &[Contact]) -> Vec<String> {
    let width = found.iter().map(|c| c.structure.len()).max().unwrap_or(0);
    found
        .iter()
        .map(|c| {
            if c.intersects() {
                format!(
                    "! {:width$}  intersects it ({:.2} ml inside the implant)",
                    c.structure, c.inside_ml
                )
            } else {
                format!("  {:width$}  {:.2} mm", c.structure, c.distance_mm)
            }
        })
        .collect()
}

fn text_report(name: &str, pose: &Pose, found: &[Contact], had_structures: bool) -> String {
    let mut lines = vec![format!("implant {name:?}: pose (model mm to LPS mm)")];
    lines.extend(matrix_lines(pose));
    if !had_structures {
        lines.push("no structures given (--structures): no contacts".into());
        return lines.join("\n");
    }
    lines.push("distance from the implant's surface to each structure (! intersects):".into());
    lines.extend(contact_lines(found));
    lines.join("\n")
}

fn json_report(name: &str, pose: &Pose, found: &[Contact]) -> String {
    let structures: Vec<_> = found
        .iter()
        .map(|c| {
            json!({
                "structure": c.structure,
                "label": c.value,
                "distance_mm": c.distance_mm,
                "intersects": c.intersects(),
                "inside_ml": c.inside_ml,
                "closest_on_implant": c.closest.map(|a| a.on_a.to_array()),
                "closest_on_structure": c.closest.map(|a| a.on_b.to_array()),
            })
        })
        .collect();
    json!({
        "name": name,
        "matrix_lps_mm": pose.rows(),
        "structures": structures,
    })
    .to_string()
}
