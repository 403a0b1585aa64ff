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

use medxr_volume::{LoadOptions, Volume, phantom};
use std::path::Path;
use std::sync::Arc;

/// The volume to show: the embedded phantom when no path is given.
pub fn open_volume(path: Option<&Path>, frame: usize) -> Result<Arc<Volume>, String> {
    match path {
        None => Ok(Arc::new(phantom::generate())),
        Some(path) => medxr_volume::open(path, &LoadOptions { frame }).map(Arc::new).map_err(|e| e.to_string()),
    }
}
