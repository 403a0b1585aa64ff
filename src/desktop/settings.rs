//! What the viewer remembers between runs: the window's size and place, the view layout, the
//! last folder a file was opened from, the recently opened scans and whether patient
//! identifiers are shown. Kept
//! as JSON in the platform's configuration folder (`$XDG_CONFIG_HOME/medxr/settings.json` on
//! Linux); an unreadable file is set aside and the defaults used.

use bevy::prelude::Resource;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// How many recently opened scans the File menu lists.
pub const RECENT: usize = 10;

/// The window's last size (logical pixels) and position (physical, on the desktop).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct WindowPlace {
    pub width: f32,
    pub height: f32,
    pub x: i32,
    pub y: i32,
}

#[derive(Resource, Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Settings {
    pub window: Option<WindowPlace>,
    pub last_folder: Option<PathBuf>,
    /// Most recent first.
    pub recent: Vec<PathBuf>,
    /// Show the patient's name and ID of what is loaded (off unless the user turns it on).
    pub show_phi: bool,
    /// The view layout's name, as the View menu lists it.
    pub layout: Option<String>,
}

impl Settings {
    /// The settings file under `config_dir`.
    pub fn file_in(config_dir: &Path) -> PathBuf {
        config_dir.join("settings.json")
    }

    /// The platform's configuration folder for medxr, where one is known.
    pub fn config_dir() -> Option<PathBuf> {
        directories::ProjectDirs::from("", "", "medxr").map(|d| d.config_dir().to_path_buf())
    }

    /// The settings in `path`; the defaults (and why) when it is missing or unreadable.
    pub fn read(path: &Path) -> (Self, Option<String>) {
        match std::fs::read_to_string(path) {
            Ok(text) => match serde_json::from_str(&text) {
                Ok(settings) => (settings, None),
                Err(e) => (
                    Self::default(),
                    Some(format!(
                        "{}: not medxr settings ({e}); using the defaults",
                        path.display()
                    )),
                ),
            },
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => (Self::default(), None),
            Err(e) => (
                Self::default(),
                Some(format!("{}: cannot read: {e}", path.display())),
            ),
        }
    }

    /// Write the settings to `path`, through a temporary file so a crash leaves the old ones.
    pub fn write(&self, path: &Path) -> Result<(), String> {
        let fail = |e: std::io::Error| format!("{}: cannot write: {e}", path.display());
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir).map_err(fail)?;
        }
        let text = serde_json::to_string_pretty(self).expect("plain data");
        let partial = path.with_extension("json.partial");
        std::fs::write(&partial, text).map_err(fail)?;
        std::fs::rename(&partial, path).map_err(fail)
    }

    /// `path` was opened: first in the recent list (once), its folder the next dialog's start.
    pub fn opened(&mut self, path: &Path) {
        let path = std::path::absolute(path).unwrap_or_else(|_| path.to_path_buf());
        self.recent.retain(|p| *p != path);
        self.recent.insert(0, path.clone());
        self.recent.truncate(RECENT);
        let folder = if path.is_dir() {
            Some(path.clone())
        } else {
            path.parent().map(Path::to_path_buf)
        };
        self.last_folder = folder.or(self.last_folder.take());
    }

    /// Where the window goes on `monitor` (logical size): the remembered size, shrunk to fit,
    /// at the remembered position when the window would still be on the monitor.
    pub fn window_on(
        &self,
        monitor: [f32; 2],
        monitor_at: [i32; 2],
        scale: f32,
    ) -> Option<WindowPlace> {
        let w = self.window?;
        let (width, height) = (w.width.min(monitor[0]), w.height.min(monitor[1]));
        if !(width >= 320.0 && height >= 240.0) {
            return None;
        }
        let physical = |logical: f32| (logical * scale) as i32;
        let inside = w.x >= monitor_at[0]
            && w.y >= monitor_at[1]
            && w.x + physical(width) <= monitor_at[0] + physical(monitor[0])
            && w.y + physical(height) <= monitor_at[1] + physical(monitor[1]);
        let (x, y) = if inside {
            (w.x, w.y)
        } else {
            (monitor_at[0], monitor_at[1])
        };
        Some(WindowPlace {
            width,
            height,
            x,
            y,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let dir =
            std::env::temp_dir().join(format!("medxr-settings-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        dir
    }

    #[test]
    fn settings_survive_a_round_trip_and_a_broken_file_gives_the_defaults() {
        let dir = scratch("round-trip");
        let path = Settings::file_in(&dir);
        assert_eq!(Settings::read(&path), (Settings::default(), None));
        let mut settings = Settings {
            window: Some(WindowPlace {
                width: 1200.0,
                height: 800.0,
                x: 40,
                y: 30,
            }),
            show_phi: true,
            ..Settings::default()
        };
        settings.opened(&dir.join("ct.nrrd"));
        settings.write(&path).unwrap();
        assert_eq!(Settings::read(&path), (settings, None));
        std::fs::write(&path, "{ not json").unwrap();
        let (read, problem) = Settings::read(&path);
        assert_eq!(read, Settings::default());
        assert!(problem.unwrap().contains("not medxr settings"));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn the_recent_list_is_newest_first_once_each_and_at_most_ten() {
        let dir = scratch("recent");
        std::fs::create_dir_all(dir.join("series")).unwrap();
        let mut settings = Settings::default();
        for n in 0..12 {
            settings.opened(&dir.join(format!("scan-{n}.nii.gz")));
        }
        settings.opened(&dir.join("scan-5.nii.gz"));
        assert_eq!(settings.recent.len(), RECENT);
        assert_eq!(settings.recent[0], dir.join("scan-5.nii.gz"));
        assert_eq!(settings.recent[1], dir.join("scan-11.nii.gz"));
        assert_eq!(
            settings
                .recent
                .iter()
                .filter(|p| p.ends_with("scan-5.nii.gz"))
                .count(),
            1
        );
        assert_eq!(settings.last_folder.as_deref(), Some(dir.as_path()));
        // A folder opened (a DICOM series) is the next start itself.
        settings.opened(&dir.join("series"));
        assert_eq!(settings.last_folder, Some(dir.join("series")));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_remembered_window_fits_the_monitor_it_opens_on() {
        let settings = Settings {
            window: Some(WindowPlace {
                width: 1800.0,
                height: 1000.0,
                x: 100,
                y: 50,
            }),
            ..Settings::default()
        };
        // On a 1366x768 laptop: shrunk to the screen, moved to its corner to stay on it.
        let laptop = settings.window_on([1366.0, 768.0], [0, 0], 1.0).unwrap();
        assert_eq!(
            (laptop.width, laptop.height, laptop.x, laptop.y),
            (1366.0, 768.0, 0, 0)
        );
        // On the 2560x1440 monitor it was on: as it was.
        let desk = settings.window_on([2560.0, 1440.0], [0, 0], 1.0).unwrap();
        assert_eq!(
            (desk.width, desk.height, desk.x, desk.y),
            (1800.0, 1000.0, 100, 50)
        );
        assert_eq!(
            Settings::default().window_on([1920.0, 1080.0], [0, 0], 1.0),
            None
        );
    }
}
