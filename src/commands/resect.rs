//! `medxr resect`: burr strokes on a volume, the volume they remove in ml per structure, and the
//! removed region saved as a segment of a Slicer segmentation.

use crate::cli::ResectArgs;
use glam::DVec3;
use medxr_rehearsal::resect::Resection;
use medxr_rehearsal::structures::{protected_mask, removed_per_structure, removed_segmentation};
use medxr_segmentation::io::write_seg_nrrd;
use serde_json::json;

/// A stroke's points: `X,Y,Z;X,Y,Z;...` (LPS mm).
fn stroke_points(text: &str) -> Result<Vec<DVec3>, String> {
    text.split(';')
        .map(|point| crate::cli::numbers::<3>(point.trim(), "--stroke", ',').map(DVec3::from))
        .collect()
}

pub fn run(args: &ResectArgs) -> Result<String, String> {
    let volume = crate::load_volume(&args.source)?;
    let structures =
        super::plan_path::structures_for(&args.source, args.structures.as_deref(), || {
            Ok(volume.geometry.clone())
        })?;
    let protected = match (&structures, args.protect.is_empty()) {
        (_, true) => None,
        (None, false) => return Err("--protect needs structures (--structures LABELS)".into()),
        (Some(map), false) => {
            Some(protected_mask(map, &args.protect).map_err(|e| format!("--protect {e}"))?)
        }
    };
    let out = &args.out;
    let inputs = [args.source.path.as_ref(), args.structures.as_ref()];
    super::refuse_overwrite(out, &inputs, "the removed region")?;
    let mut cut = Resection::new(&volume.geometry);
    let mut strokes = Vec::new();
    for (n, text) in args.stroke.iter().enumerate() {
        let points = stroke_points(text)?;
        let report = cut
            .stroke(&points, args.burr / 2.0, protected.as_deref())
            .map_err(|e| format!("--stroke {}: {e}", n + 1))?;
        strokes.push(report);
    }
    let per_structure = structures
        .as_ref()
        .map_or_else(Vec::new, |map| removed_per_structure(&cut, map));
    let removed = removed_segmentation(&cut).map_err(|e| e.to_string())?;
    write_seg_nrrd(&removed, out).map_err(|e| format!("{}: {e}", out.display()))?;
    Ok(if args.json {
        json!({
            "burr_mm": args.burr,
            "strokes": strokes.iter().map(|s| json!({
                "removed_ml": s.removed_ml,
                "protected_contact_voxels": s.protected_contact,
            })).collect::<Vec<_>>(),
            "removed_ml": cut.removed_ml(),
            "per_structure_ml": per_structure.iter().map(|(name, ml)| json!({"structure": name, "ml": ml})).collect::<Vec<_>>(),
            "out": out.display().to_string(),
        })
        .to_string()
    } else {
        let mut lines: Vec<String> = strokes
            .iter()
            .enumerate()
            .map(|(n, s)| {
                let contact = if s.protected_contact > 0 {
                    format!(
                        "; touched protected structures at {} voxels, which stay",
                        s.protected_contact
                    )
                } else {
                    String::new()
                };
                format!("stroke {}: {:.3} ml removed{contact}", n + 1, s.removed_ml)
            })
            .collect();
        lines.push(format!(
            "removed {:.3} ml with a {:.1} mm burr",
            cut.removed_ml(),
            args.burr
        ));
        for (name, ml) in &per_structure {
            lines.push(format!("  {name}: {ml:.3} ml"));
        }
        lines.push(format!("wrote {} (segment \"removed\")", out.display()));
        lines.join("\n")
    })
}
