//! Mesh a label map: one closed surface per label, written as `OUT_DIR/label-N.stl` with its
//! area and enclosed volume.
//!
//! `cargo run -p medxr-mesh --example label_surfaces -- LABELS OUT_DIR` (a NIfTI or NRRD label
//! map, e.g. `../shared/data/ct-chest-nrrd/lung1_label.nrrd`).

use medxr_mesh::export::{Format, write};
use medxr_mesh::labels::{label_surface, labels_present};
use medxr_mesh::measure::{area, enclosed_volume, topology};
use std::path::PathBuf;

fn main() -> Result<(), String> {
    let mut args = std::env::args_os().skip(1).map(PathBuf::from);
    let (Some(labels), Some(out)) = (args.next(), args.next()) else {
        return Err("usage: label_surfaces LABELS OUT_DIR".into());
    };
    let volume = medxr_volume::open(&labels, &Default::default()).map_err(|e| e.to_string())?;
    std::fs::create_dir_all(&out).map_err(|e| format!("{}: {e}", out.display()))?;
    for label in labels_present(&volume) {
        let mesh = label_surface(&volume, label);
        let path = out.join(format!("label-{label}.stl"));
        write(&mesh, &path, Format::Stl, false)?;
        println!(
            "label {label}: {} triangles, {:.1} mm², {:.2} ml, {} -> {}",
            mesh.triangles.len(),
            area(&mesh),
            enclosed_volume(&mesh) / 1000.0,
            if topology(&mesh).is_closed_manifold() {
                "closed"
            } else {
                "open"
            },
            path.display()
        );
    }
    Ok(())
}
