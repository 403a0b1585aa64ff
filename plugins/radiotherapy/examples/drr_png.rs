//! Render a digitally reconstructed radiograph of a CT to a PNG: an anterior beam (gantry 0)
//! aimed at the volume's centre, SAD 1000 mm, a 400 x 400 mm detector at 1500 mm.
//!
//! `cargo run -p medxr-radiotherapy --example drr_png -- OUT.png [CT]` (without CT, the
//! embedded chest phantom).

use medxr_radiotherapy::beam::BeamPose;
use medxr_radiotherapy::drr::{
    Attenuation, Detector, Integrator, MuVolume, grey_rgba, optical_length,
};
use std::path::PathBuf;

fn main() -> Result<(), String> {
    let mut args = std::env::args_os().skip(1).map(PathBuf::from);
    let out = args.next().ok_or("usage: drr_png OUT.png [CT]")?;
    let ct = match args.next() {
        Some(path) => medxr_volume::open(&path, &Default::default()).map_err(|e| e.to_string())?,
        None => medxr_volume::phantom::generate(),
    };
    let mu = MuVolume::new(&ct, &Attenuation::default(), None)?;
    let frame = BeamPose::head_first_supine(0.0, 0.0, 0.0, ct.geometry.center_lps()).frame();
    let detector = Detector {
        sid: 1500.0,
        size_mm: [400.0, 400.0],
        pixels: [512, 512],
    };
    let lengths = optical_length(&mu, &frame, &detector, Integrator::Siddon)?;
    let file = std::fs::File::create(&out).map_err(|e| format!("{}: {e}", out.display()))?;
    let mut encoder = png::Encoder::new(std::io::BufWriter::new(file), 512, 512);
    encoder.set_color(png::ColorType::Rgba);
    encoder.set_depth(png::BitDepth::Eight);
    encoder
        .write_header()
        .and_then(|mut w| w.write_image_data(&grey_rgba(&lengths, 1.0)))
        .map_err(|e| format!("{}: {e}", out.display()))?;
    println!("wrote {} (512x512, anterior beam)", out.display());
    Ok(())
}
