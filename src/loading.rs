//! Loading a volume off the main thread for the viewer: progress for the panel, and what was
//! shown stays on show when a load fails.

use crate::cli::SourceArgs;
use crate::scene::{Shown, ShownVolume};
use bevy::prelude::*;
use bevy::tasks::{AsyncComputeTaskPool, Task, futures::check_ready};
use medxr_volume::Loaded;
use medxr_volume::load::Progress;
use std::sync::Arc;

/// A load running off the main thread, and how the last one ended.
#[derive(Resource, Default)]
pub struct Loading {
    task: Option<Task<Result<Loaded, String>>>,
    pub progress: Arc<Progress>,
    /// What is being loaded, for the panel.
    pub label: String,
    /// Why the last load failed; the app keeps showing what it had.
    pub error: Option<String>,
    /// The source of the volume on show (a series choice reloads it).
    pub source: Option<SourceArgs>,
}

impl Loading {
    pub fn is_running(&self) -> bool {
        self.task.is_some()
    }

    /// Start loading `source` in the background.
    pub fn start(&mut self, source: SourceArgs) {
        let progress = Arc::new(Progress::default());
        self.progress = progress.clone();
        self.label = source
            .path
            .as_ref()
            .map(|p| p.display().to_string())
            .unwrap_or_else(|| "phantom".into());
        self.error = None;
        self.source = Some(source.clone());
        self.task = Some(
            AsyncComputeTaskPool::get()
                .spawn(async move { crate::load_source(&source, Some(progress)) }),
        );
    }
}

pub fn finish_loading(mut loading: ResMut<Loading>, mut shown: ResMut<ShownVolume>) {
    let Some(task) = loading.task.as_mut() else {
        return;
    };
    let Some(result) = check_ready(task) else {
        return;
    };
    loading.task = None;
    match result {
        Ok(loaded) => {
            for warning in &loaded.warnings {
                warn!("{warning}");
            }
            shown.0 = Some(Shown::from_loaded(loaded));
        }
        Err(message) => {
            error!("{message}");
            loading.error = Some(message);
        }
    }
}
