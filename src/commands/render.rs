//! `medxr render`: one headless image of the volume, on the GPU (lavapipe where there is none)
//! or the CPU reference renderer.

use crate::cli::RenderArgs;
use crate::headless::{RenderOptions, render_frame};
use std::sync::Arc;

pub fn run(args: RenderArgs) -> Result<(), String> {
    let mut volume = crate::load_volume(&args.source)?;
    if let Some(depth) = args.strip_skin {
        volume = medxr_radiotherapy::body::strip_skin(&volume, depth)?;
    }
    let volume = Arc::new(volume);
    let options = RenderOptions {
        height: args.height,
        log: true,
        style: args.style(),
        ..RenderOptions::slices(args.width, args.view, args.projection)
    };
    let frame = match args.backend {
        crate::cli::Backend::Cpu => crate::headless::render_frame_cpu(volume, &options)?,
        crate::cli::Backend::Gpu => render_frame(volume, &options)?,
    };
    frame.write_png(&args.out)?;
    println!(
        "wrote {} ({}x{})",
        args.out.display(),
        frame.width,
        frame.height
    );
    Ok(())
}
