//! Opening scans from inside the viewer: the File menu (Open file or folder, the recent list,
//! showing patient identifiers, resetting the settings, quitting), the Open window that browses
//! folders, and the settings kept between runs (`settings.rs`).

use crate::Source;
use crate::desktop::browser::DicomBrowser;
use crate::desktop::loading::Loading;
use crate::desktop::sections::AddPanelSection;
use crate::desktop::settings::{Settings, WindowPlace};
use crate::desktop::views2d::ViewLayout;
use crate::scene::ShownVolume;
use bevy::prelude::*;
use bevy::window::{PrimaryWindow, WindowPosition};
use bevy_egui::{EguiContexts, EguiPrimaryContextPass, egui};
use std::path::{Path, PathBuf};

/// The File menu, the Open window and the remembered settings.
pub struct FilesPlugin;

impl Plugin for FilesPlugin {
    fn build(&self, app: &mut App) {
        let file = SettingsFile::find();
        let settings = match &file.0 {
            Some(path) => {
                let (settings, problem) = Settings::read(path);
                if let Some(problem) = problem {
                    warn!("{problem}");
                }
                settings
            }
            None => Settings::default(),
        };
        app.insert_resource(settings)
            .insert_resource(file)
            .init_resource::<OpenWindow>()
            .add_systems(Startup, restore_layout)
            .add_systems(
                Update,
                (
                    remember_opened,
                    remember_window,
                    remember_layout,
                    save_settings,
                )
                    .chain(),
            )
            .add_systems(
                Update,
                open_on_ctrl_o.run_if(not(bevy_egui::input::egui_wants_any_keyboard_input)),
            )
            .add_systems(EguiPrimaryContextPass, open_window)
            .add_menu(0, file_menu);
    }
}

/// Where the settings are written; `None` where the platform names no configuration folder.
#[derive(Resource)]
pub struct SettingsFile(pub Option<PathBuf>);

impl SettingsFile {
    fn find() -> Self {
        Self(Settings::config_dir().map(|dir| Settings::file_in(&dir)))
    }
}

/// The Open window: the folder shown, the path typed, what the folder holds.
#[derive(Resource, Default)]
pub struct OpenWindow {
    pub shown: bool,
    pub folder: PathBuf,
    typed: String,
    entries: Vec<Entry>,
    problem: Option<String>,
}

/// One line of the Open window.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Entry {
    pub name: String,
    pub path: PathBuf,
    pub is_folder: bool,
}

/// Files medxr opens by their name; DICOM files often have no extension at all.
fn opens(name: &str) -> bool {
    let lower = name.to_lowercase();
    [
        ".nii", ".nii.gz", ".hdr", ".nrrd", ".nhdr", ".mha", ".mhd", ".dcm", ".ima",
    ]
    .iter()
    .any(|e| lower.ends_with(e))
        || lower == "dicomdir"
        || !lower.contains('.')
}

/// The folders and openable files in `folder`, folders first, each group by name (ignoring
/// case); hidden ones left out.
pub fn list_folder(folder: &Path) -> Result<Vec<Entry>, String> {
    let read =
        std::fs::read_dir(folder).map_err(|e| format!("{}: cannot list: {e}", folder.display()))?;
    let mut entries: Vec<Entry> = read
        .filter_map(|e| e.ok())
        .filter_map(|e| {
            let name = e.file_name().to_string_lossy().into_owned();
            let is_folder = e.path().is_dir();
            (!name.starts_with('.') && (is_folder || opens(&name))).then(|| Entry {
                name,
                path: e.path(),
                is_folder,
            })
        })
        .collect();
    entries.sort_by_key(|e| (!e.is_folder, e.name.to_lowercase()));
    Ok(entries)
}

impl OpenWindow {
    /// Show the window on `folder` (the last folder, else the working folder).
    pub fn show_at(&mut self, folder: PathBuf) {
        self.shown = true;
        self.go_to(folder);
    }

    fn go_to(&mut self, folder: PathBuf) {
        match list_folder(&folder) {
            Ok(entries) => {
                self.entries = entries;
                self.problem = None;
                self.typed = folder.display().to_string();
                self.folder = folder;
            }
            Err(problem) => self.problem = Some(problem),
        }
    }
}

fn start_folder(settings: &Settings) -> PathBuf {
    settings
        .last_folder
        .clone()
        .filter(|f| f.is_dir())
        .or_else(|| std::env::current_dir().ok())
        .unwrap_or_else(|| PathBuf::from("/"))
}

/// Ctrl+O shows the Open window, as File > Open… does.
fn open_on_ctrl_o(
    keys: Res<ButtonInput<KeyCode>>,
    settings: Res<Settings>,
    mut open: ResMut<OpenWindow>,
) {
    if crate::scene::camera::ctrl_held(&keys) && keys.just_pressed(KeyCode::KeyO) {
        open.show_at(start_folder(&settings));
    }
}

fn file_menu(
    InMut(ui): InMut<egui::Ui>,
    mut settings: ResMut<Settings>,
    mut open: ResMut<OpenWindow>,
    mut loading: ResMut<Loading>,
    mut exit: MessageWriter<AppExit>,
) {
    ui.menu_button("File", |ui| {
        if ui
            .button("Open…")
            .on_hover_text("a file, or a folder of DICOM images (Ctrl+O)")
            .clicked()
        {
            open.show_at(start_folder(&settings));
            ui.close();
        }
        ui.menu_button("Open recent", |ui| {
            if settings.recent.is_empty() {
                ui.label("nothing opened yet");
            }
            let mut chosen = None;
            for path in &settings.recent {
                if ui.button(path.display().to_string()).clicked() {
                    chosen = Some(path.clone());
                }
            }
            if let Some(path) = chosen {
                loading.start(Source::path(path));
                ui.close();
            }
        });
        ui.separator();
        // Through a copy: a checkbox on the resource itself would mark the settings changed (and
        // rewrite their file) every frame the menu is open.
        let mut show_phi = settings.show_phi;
        if ui
            .checkbox(&mut show_phi, "Show patient name and ID")
            .on_hover_text("kept out of the window, screenshots and file names otherwise")
            .changed()
        {
            settings.show_phi = show_phi;
        }
        if ui
            .button("Reset settings")
            .on_hover_text("forget the window's place, the last folder and the recent list")
            .clicked()
        {
            *settings = Settings::default();
            ui.close();
        }
        ui.separator();
        if ui.button("Quit").on_hover_text("Ctrl+Q").clicked() {
            exit.write(AppExit::Success);
        }
    });
}

fn open_window(
    mut contexts: EguiContexts,
    mut open: ResMut<OpenWindow>,
    mut loading: ResMut<Loading>,
    mut browser: ResMut<DicomBrowser>,
) {
    if !open.shown {
        return;
    }
    let Ok(ctx) = contexts.ctx_mut() else { return };
    let mut shown = true;
    let mut go_to = None;
    let mut chosen = None;
    let mut picked = None;
    let mut browse = None;
    egui::Window::new("Open")
        .open(&mut shown)
        .collapsible(false)
        .default_width(520.0)
        .anchor(egui::Align2::CENTER_CENTER, egui::Vec2::ZERO)
        .show(ctx, |ui| {
            ui.horizontal(|ui| {
                if ui.button("Up").clicked()
                    && let Some(parent) = open.folder.parent()
                {
                    go_to = Some(parent.to_path_buf());
                }
                let typed = ui
                    .add(egui::TextEdit::singleline(&mut open.typed).desired_width(f32::INFINITY));
                if typed.lost_focus() && ui.input(|i| i.key_pressed(egui::Key::Enter)) {
                    let path = PathBuf::from(open.typed.trim());
                    if path.is_dir() {
                        go_to = Some(path);
                    } else {
                        chosen = Some(path);
                    }
                }
            });
            if let Some(problem) = &open.problem {
                ui.colored_label(egui::Color32::from_rgb(240, 110, 100), problem);
            }
            egui::ScrollArea::vertical()
                .max_height(360.0)
                .show(ui, |ui| {
                    if open.entries.is_empty() {
                        ui.label("no folders and no files medxr opens here");
                    }
                    for entry in &open.entries {
                        let label = if entry.is_folder {
                            format!("{}/", entry.name)
                        } else {
                            entry.name.clone()
                        };
                        let row = ui.selectable_label(false, label);
                        if entry.is_folder && row.double_clicked() {
                            go_to = Some(entry.path.clone());
                        } else if entry.is_folder && row.clicked() {
                            picked = Some(entry.path.display().to_string());
                        } else if row.clicked() {
                            chosen = Some(entry.path.clone());
                        }
                    }
                });
            ui.small("Click a file to open it; double-click a folder to go in.");
            ui.horizontal(|ui| {
                let folder = PathBuf::from(open.typed.trim());
                if ui
                    .button("Open folder")
                    .on_hover_text(
                        "the folder in the path field, as it is (its largest DICOM series)",
                    )
                    .clicked()
                {
                    chosen = Some(folder.clone());
                }
                if ui
                    .button("DICOM browser")
                    .on_hover_text(
                        "the patients, studies and series in the folder in the path field",
                    )
                    .clicked()
                {
                    browse = Some(folder);
                }
            });
        });
    if let Some(folder) = picked {
        open.typed = folder;
    }
    if let Some(folder) = go_to {
        open.go_to(folder);
    }
    if let Some(path) = chosen {
        loading.start(Source::path(path));
        shown = false;
    }
    if let Some(folder) = browse {
        browser.scan(folder);
        shown = false;
    }
    open.shown = shown;
}

/// A scan that loaded goes first in the recent list.
fn remember_opened(shown: Res<ShownVolume>, loading: Res<Loading>, mut settings: ResMut<Settings>) {
    if !shown.is_changed() || shown.0.is_none() || loading.is_running() {
        return;
    }
    if let Some(path) = loading.source.as_ref().and_then(|s| s.path.as_ref()) {
        settings.opened(path);
    }
}

fn restore_layout(settings: Res<Settings>, mut layout: ResMut<ViewLayout>) {
    if let Some(saved) = settings.layout.as_deref().and_then(ViewLayout::from_name) {
        *layout = saved;
    }
}

fn remember_layout(layout: Res<ViewLayout>, mut settings: ResMut<Settings>) {
    let name = Some(layout.name().to_string());
    if layout.is_changed() && !layout.is_added() && settings.layout != name {
        settings.layout = name;
    }
}

/// The window's size and place as the user leaves them (not while full screen).
fn remember_window(
    window: Single<&Window, (With<PrimaryWindow>, Changed<Window>)>,
    mut settings: ResMut<Settings>,
) {
    if window.mode != bevy::window::WindowMode::Windowed {
        return;
    }
    let WindowPosition::At(at) = window.position else {
        return;
    };
    let place = WindowPlace {
        width: window.width(),
        height: window.height(),
        x: at.x,
        y: at.y,
    };
    if settings.window != Some(place) {
        settings.window = Some(place);
    }
}

/// Changed settings are written at most once a second.
fn save_settings(
    settings: Res<Settings>,
    file: Res<SettingsFile>,
    time: Res<Time>,
    mut pending_since: Local<Option<f64>>,
) {
    let Some(path) = &file.0 else { return };
    if settings.is_changed() && !settings.is_added() && pending_since.is_none() {
        *pending_since = Some(time.elapsed_secs_f64());
    }
    if let Some(since) = *pending_since
        && time.elapsed_secs_f64() - since >= 1.0
    {
        *pending_since = None;
        if let Err(e) = settings.write(path) {
            warn!("{e}");
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_open_window_lists_folders_first_then_the_files_medxr_opens() {
        let dir = std::env::temp_dir().join(format!("medxr-open-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        for folder in ["series-b", "Series-a", ".hidden"] {
            std::fs::create_dir_all(dir.join(folder)).unwrap();
        }
        for file in [
            "ct.nii.gz",
            "notes.txt",
            "IM0001",
            "labels.seg.nrrd",
            "a.mha",
            ".x.nrrd",
        ] {
            std::fs::write(dir.join(file), b"").unwrap();
        }
        let names: Vec<String> = list_folder(&dir)
            .unwrap()
            .into_iter()
            .map(|e| e.name + if e.is_folder { "/" } else { "" })
            .collect();
        assert_eq!(
            names,
            [
                "Series-a/",
                "series-b/",
                "a.mha",
                "ct.nii.gz",
                "IM0001",
                "labels.seg.nrrd"
            ]
        );
        let e = list_folder(&dir.join("missing")).unwrap_err();
        assert!(e.contains("missing: cannot list"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
