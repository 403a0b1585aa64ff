//! medxr: the app that assembles the plugins. `main.rs` is the command line on top of this library,
//! and the integration tests drive the same functions.

pub mod camera;
pub mod cli;
pub mod desktop;
pub mod gpu;
pub mod headless;
pub mod info;
pub mod scene;
pub mod ui;

use cli::SourceArgs;
use medxr_volume::{LoadOptions, Loaded, phantom};

/// Load what `source` names: the embedded phantom when no path is given.
pub fn load_source(source: &SourceArgs) -> Result<Loaded, String> {
    match &source.path {
        None => Ok(Loaded::generated(phantom::generate())),
        Some(path) => {
            let options = LoadOptions { frame: source.frame, series: source.series.clone() };
            medxr_volume::load(path, &options).map_err(|e| e.to_string())
        }
    }
}
