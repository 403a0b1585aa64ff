//! Loading a volume off the main thread for the viewer: progress for the panel, and what was
//! shown stays on show when a load fails.

use crate::Source;
use crate::scene::{Shown, ShownVolume};
use bevy::prelude::*;
use bevy::tasks::{AsyncComputeTaskPool, Task, futures::check_ready};
use bevy::window::FileDragAndDrop;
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
    pub source: Option<Source>,
    started: Option<std::time::Instant>,
}

impl Loading {
    pub fn is_running(&self) -> bool {
        self.task.is_some()
    }

    /// Start loading `source` in the background.
    pub fn start(&mut self, source: Source) {
        let progress = Arc::new(Progress::default());
        self.progress = progress.clone();
        self.label = source
            .path
            .as_ref()
            .map(|p| p.display().to_string())
            .unwrap_or_else(|| "phantom".into());
        self.error = None;
        self.source = Some(source.clone());
        self.started = Some(std::time::Instant::now());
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
            // No file name: it may name the patient. The rendering plugin reports the upload
            // and the first frame drawn with the volume.
            let [nx, ny, nz] = loaded.volume.geometry.size;
            info!(
                "volume loaded in {:.3} s ({nx}x{ny}x{nz} {}, {:.0} MB)",
                loading.started.map_or(0.0, |t| t.elapsed().as_secs_f64()),
                loaded.volume.voxels.type_name(),
                loaded.volume.voxels.as_bytes().len() as f64 / 1e6
            );
            shown.0 = Some(Shown::from_loaded(loaded));
        }
        Err(message) => {
            error!("{message}");
            loading.error = Some(message);
        }
    }
}

/// Files or folders dropped on the window open as the viewer's volume, in the background like
/// any load. Several files dropped together from one folder (a DICOM series picked file by
/// file) open as that folder.
pub fn open_dropped(mut drops: MessageReader<FileDragAndDrop>, mut loading: ResMut<Loading>) {
    let dropped: Vec<&std::path::Path> = drops
        .read()
        .filter_map(|drop| match drop {
            FileDragAndDrop::DroppedFile { path_buf, .. } => Some(path_buf.as_path()),
            _ => None,
        })
        .collect();
    let Some(first) = dropped.first() else {
        return;
    };
    let folder = first
        .parent()
        .filter(|parent| dropped.len() > 1 && dropped.iter().all(|p| p.parent() == Some(*parent)));
    let path = folder.unwrap_or(first).to_path_buf();
    loading.start(Source::path(path));
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::PathBuf;

    fn app() -> App {
        let mut app = App::new();
        app.add_plugins(MinimalPlugins)
            .add_message::<FileDragAndDrop>()
            .init_resource::<Loading>()
            .add_systems(Update, open_dropped);
        app
    }

    fn drop_files(app: &mut App, paths: &[&str]) -> Option<PathBuf> {
        for path in paths {
            app.world_mut().write_message(FileDragAndDrop::DroppedFile {
                window: Entity::PLACEHOLDER,
                path_buf: PathBuf::from(path),
            });
        }
        app.update();
        let loading = app.world().resource::<Loading>();
        loading.source.as_ref().and_then(|s| s.path.clone())
    }

    #[test]
    fn a_dropped_file_or_folder_starts_loading_it() {
        let mut app = app();
        assert_eq!(drop_files(&mut app, &[]), None);
        assert_eq!(
            drop_files(&mut app, &["/scans/chest.nii.gz"]),
            Some(PathBuf::from("/scans/chest.nii.gz"))
        );
        assert_eq!(
            app.world().resource::<Loading>().label,
            "/scans/chest.nii.gz"
        );
        // A series picked file by file opens as its folder; files from two folders, the first.
        assert_eq!(
            drop_files(&mut app, &["/scans/ct/1.dcm", "/scans/ct/2.dcm"]),
            Some(PathBuf::from("/scans/ct"))
        );
        assert_eq!(
            drop_files(&mut app, &["/a/1.dcm", "/b/2.dcm"]),
            Some(PathBuf::from("/a/1.dcm"))
        );
    }
}
