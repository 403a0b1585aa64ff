//! `medxr plan-path`: a straight path for a needle, drill or electrode, with its length, its
//! angles to the patient axes and its clearance from every structure of a label map.

use crate::cli::PlanPathArgs;
use glam::DVec3;
use medxr_rehearsal::markups::to_markups_json;
use medxr_rehearsal::structures::clearances;
use medxr_rehearsal::trajectory::{Clearance, TooClose, Trajectory};
use medxr_segmentation::LabelMap;
use medxr_segmentation::io::read_labels;
use serde_json::json;

fn point(text: &str, what: &str) -> Result<DVec3, String> {
    crate::cli::numbers::<3>(text, what, ',').map(DVec3::from)
}

/// The report (text or JSON); writes the markups file when asked.
pub fn run(args: &PlanPathArgs) -> Result<String, String> {
    let path = Trajectory::new(
        args.name.clone(),
        point(&args.entry, "--entry")?,
        point(&args.target, "--target")?,
        args.diameter,
    )
    .map_err(|e| format!("plan-path: {e}"))?;
    if !(args.margin.is_finite() && args.margin >= 0.0) {
        return Err(format!(
            "--margin {}: must be finite and not negative",
            args.margin
        ));
    }
    let structures = structures_for(&args.source, args.structures.as_deref(), || {
        crate::load_volume(&args.source).map(|v| v.geometry)
    })?;
    let found = structures
        .as_ref()
        .map_or_else(Vec::new, |map| clearances(&path, map, args.margin));
    if let Some(out) = &args.out_markups {
        let inputs = [args.source.path.as_ref(), args.structures.as_ref()];
        super::refuse_overwrite(out, &inputs, "the markups")?;
        std::fs::write(out, to_markups_json(std::slice::from_ref(&path)))
            .map_err(|e| format!("{}: cannot write: {e}", out.display()))?;
    }
    Ok(if args.json {
        json_report(&path, &found)
    } else {
        text_report(&path, &found, args.margin, structures.is_some())
    })
}

/// The label map clearances and removed volumes are measured against: `structures` (a label map
/// or segmentation) read on the grid `grid` gives (the source's, loaded only when needed), else
/// the phantom's own anatomy when the source is the phantom on its own grid, else none.
pub fn structures_for(
    source: &crate::cli::SourceArgs,
    structures: Option<&std::path::Path>,
    grid: impl FnOnce() -> Result<medxr_volume::Geometry, String>,
) -> Result<Option<LabelMap>, String> {
    match (structures, &source.path) {
        (Some(file), _) => read_labels(file, Some(&grid()?))
            .map(Some)
            .map_err(|e| format!("{}: {e}", file.display())),
        (None, None) if source.phantom_grid.is_none() => {
            Ok(Some(medxr_segmentation::phantom::labels()))
        }
        (None, _) => Ok(None),
    }
}

pub fn text_report(
    path: &Trajectory,
    found: &[(Clearance, Vec<TooClose>)],
    margin: f64,
    had_structures: bool,
) -> String {
    let p = |v: DVec3| format!("({:.1}, {:.1}, {:.1})", v.x, v.y, v.z);
    let [l, pa, s] = path.angles_to_axes_deg();
    let mut lines = vec![
        format!(
            "path {:?}: {:.1} mm long, {:.1} mm wide, from {} to {} (LPS mm)",
            path.name,
            path.length_mm(),
            path.diameter_mm,
            p(path.entry),
            p(path.target)
        ),
        format!("angles to the patient axes: L {l:.1} deg, P {pa:.1} deg, S {s:.1} deg"),
    ];
    if !had_structures {
        lines.push("no structures given (--structures): no clearances".into());
        return lines.join("\n");
    }
    lines.push(format!(
        "clearance of the path's surface from each structure (* within the {margin:.1} mm margin):"
    ));
    let width = found
        .iter()
        .map(|(c, _)| c.structure.len())
        .max()
        .unwrap_or(0);
    for (c, near) in found {
        let stretches: Vec<String> = near
            .iter()
            .map(|t| format!("{:.1}-{:.1} mm", t.from_mm, t.to_mm))
            .collect();
        let flag = if near.is_empty() { " " } else { "*" };
        let what = if c.crosses {
            format!("crosses it at {:.1} mm deep", c.depth_mm)
        } else {
            format!("{:.2} mm, closest {:.1} mm deep", c.distance_mm, c.depth_mm)
        };
        let within = if stretches.is_empty() {
            String::new()
        } else {
            format!(" (within the margin {})", stretches.join(", "))
        };
        lines.push(format!("{flag} {:width$}  {what}{within}", c.structure));
    }
    lines.join("\n")
}

fn json_report(path: &Trajectory, found: &[(Clearance, Vec<TooClose>)]) -> String {
    let [l, p, s] = path.angles_to_axes_deg();
    let v = |v: DVec3| [v.x, v.y, v.z];
    let structures: Vec<_> = found
        .iter()
        .map(|(c, near)| {
            json!({
                "structure": c.structure,
                "label": c.value,
                "distance_mm": c.distance_mm,
                "depth_mm": c.depth_mm,
                "crosses": c.crosses,
                "closest_on_structure": v(c.on_structure),
                "within_margin_mm": near.iter().map(|t| [t.from_mm, t.to_mm]).collect::<Vec<_>>(),
            })
        })
        .collect();
    json!({
        "name": path.name,
        "entry": v(path.entry),
        "target": v(path.target),
        "diameter_mm": path.diameter_mm,
        "length_mm": path.length_mm(),
        "angles_deg": { "L": l, "P": p, "S": s },
        "structures": structures,
    })
    .to_string()
}
