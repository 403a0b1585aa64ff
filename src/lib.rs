//! medxr: the app that assembles the plugins. `main.rs` is the command line on top of this library,
//! and the integration tests drive the same functions.

pub mod cli;
pub mod commands;
pub mod data;
pub mod desktop;
pub mod gpu;
pub mod headless;
pub mod progress;
pub mod scene;
pub mod windows;
pub mod xr;

use medxr_volume::load::Progress;
use medxr_volume::{LoadOptions, Loaded, phantom};
use std::path::PathBuf;
use std::sync::Arc;

/// What to open: a scan's path, or the embedded phantom (on its own grid or resampled).
#[derive(Debug, Clone, Default)]
pub struct Source {
    pub path: Option<PathBuf>,
    /// Frame of a 4D NIfTI (0-based).
    pub frame: usize,
    /// The DICOM series to open (default: the one with most slices).
    pub series: Option<String>,
    /// Without a path: the phantom's anatomy on a grid of this many voxels.
    pub phantom_grid: Option<[usize; 3]>,
    /// For colour volumes: what the scalar values hold (luminance, or one channel).
    pub scalar: medxr_volume::ScalarOf,
}

impl Source {
    /// A scan's file or folder, its first frame and default series.
    pub fn path(path: PathBuf) -> Self {
        Source {
            path: Some(path),
            ..Source::default()
        }
    }
}

/// Load what `source` names: the embedded phantom when no path is given. `progress`, when
/// given, counts the files read.
pub fn load_source(source: &Source, progress: Option<Arc<Progress>>) -> Result<Loaded, String> {
    match &source.path {
        None => Ok(Loaded::generated(match source.phantom_grid {
            Some(size) => phantom::resampled(size),
            None => phantom::generate(),
        })),
        Some(path) => {
            let options = LoadOptions {
                frame: source.frame,
                series: source.series.clone(),
                progress,
                scalar: source.scalar,
            };
            medxr_volume::load(path, &options).map_err(String::from)
        }
    }
}

/// The volume of `source`, loaded as [`load_source_reporting`] does.
pub fn load_volume(source: impl Into<Source>) -> Result<medxr_volume::Volume, String> {
    load_source_reporting(source).map(|loaded| loaded.volume)
}

/// Load with a progress bar on stderr when it is a terminal, and the load's warnings printed
/// there.
pub fn load_source_reporting(source: impl Into<Source>) -> Result<Loaded, String> {
    let loaded = load_with_progress_bar(&source.into())?;
    for warning in &loaded.warnings {
        eprintln!("medxr: warning: {warning}");
    }
    Ok(loaded)
}

fn load_with_progress_bar(source: &Source) -> Result<Loaded, String> {
    use std::io::IsTerminal;
    if !std::io::stderr().is_terminal() || source.path.is_none() {
        return load_source(source, None);
    }
    let progress = Arc::new(Progress::default());
    let finished = Arc::new(std::sync::atomic::AtomicBool::new(false));
    // The loader counts files; the bar follows the count (a single file shows none).
    let reporter = {
        let (progress, finished) = (progress.clone(), finished.clone());
        std::thread::spawn(move || {
            let mut bar = None;
            while !finished.load(std::sync::atomic::Ordering::Relaxed) {
                let (done, total) = progress.get();
                if total > 1 {
                    let bar =
                        bar.get_or_insert_with(|| progress::bar(total as u64, "loading", "files"));
                    bar.set_length(total as u64);
                    bar.set_position(done as u64);
                }
                std::thread::sleep(std::time::Duration::from_millis(100));
            }
            if let Some(bar) = bar {
                bar.finish_and_clear();
            }
        })
    };
    let result = load_source(source, Some(progress.clone()));
    finished.store(true, std::sync::atomic::Ordering::Relaxed);
    let _ = reporter.join();
    result
}

/// Write 8-bit sRGB RGBA pixels (top row first) as a PNG.
pub fn write_rgba_png(
    path: &std::path::Path,
    width: u32,
    height: u32,
    rgba: &[u8],
) -> Result<(), String> {
    let fail = |e: &dyn std::fmt::Display| format!("cannot write {}: {e}", path.display());
    let file = std::fs::File::create(path).map_err(|e| fail(&e))?;
    let mut encoder = png::Encoder::new(std::io::BufWriter::new(file), width, height);
    encoder.set_color(png::ColorType::Rgba);
    encoder.set_depth(png::BitDepth::Eight);
    encoder.set_source_srgb(png::SrgbRenderingIntent::Perceptual);
    let mut writer = encoder.write_header().map_err(|e| fail(&e))?;
    writer.write_image_data(rgba).map_err(|e| fail(&e))?;
    writer.finish().map_err(|e| fail(&e))
}
