//! Load a volume and print its geometry as SimpleITK reports it (LPS mm), and its values.
//!
//! `cargo run -p medxr-volume --example geometry -- PATH` (a DICOM folder or file, NIfTI or
//! NRRD); without PATH, the embedded chest CT phantom.

use medxr_volume::{LoadOptions, Volume, open, phantom};

fn main() -> std::process::ExitCode {
    let volume: Volume = match std::env::args_os().nth(1) {
        Some(path) => match open(path.as_ref(), &LoadOptions::default()) {
            Ok(volume) => volume,
            Err(e) => {
                eprintln!("{}", medxr_volume::error::error_line(&e));
                return std::process::ExitCode::FAILURE;
            }
        },
        None => phantom::generate(),
    };
    let g = &volume.geometry;
    println!("{}", volume.description);
    println!(
        "size      {:?} voxels ({})",
        g.size,
        volume.voxels.type_name()
    );
    println!("spacing   {:?} mm", g.spacing.to_array());
    println!("origin    {:?} mm (LPS)", g.origin.to_array());
    println!("direction {:?}", g.direction.to_cols_array());
    let centre = g.center_lps();
    println!(
        "centre    {:?} mm, value there {:?} {}",
        centre.to_array(),
        volume.sample_lps(centre),
        volume.modality.unit()
    );
    let stats = volume.stats();
    println!(
        "values    {} to {} {}",
        stats.min,
        stats.max,
        volume.modality.unit()
    );
    std::process::ExitCode::SUCCESS
}
