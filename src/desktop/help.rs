//! The viewer's help overlay (F1 or ?) listing every mouse and keyboard control, and the
//! screenshot action (F12) that saves the window as a PNG named by the time, never by the
//! patient.

use bevy::prelude::*;
use bevy::render::view::screenshot::{Screenshot, save_to_disk};
use bevy_egui::input::egui_wants_any_keyboard_input;
use bevy_egui::{EguiContexts, EguiPrimaryContextPass, egui};

/// F1/? lists the controls, F12 saves a screenshot, Ctrl+Q quits.
pub struct HelpPlugin;

impl Plugin for HelpPlugin {
    fn build(&self, app: &mut App) {
        app.init_resource::<HelpOverlay>()
            .add_systems(Update, help_keys.run_if(not(egui_wants_any_keyboard_input)))
            .add_systems(EguiPrimaryContextPass, help_window);
    }
}

/// Whether the help overlay is open, and what the last screenshot became.
#[derive(Resource, Default)]
pub struct HelpOverlay {
    pub open: bool,
    /// The last screenshot's file name and when (seconds of `Time`) it was asked for.
    pub last_screenshot: Option<(String, f64)>,
}

/// Every control of the viewer, as (input, what it does), in the order the overlay lists them.
pub const CONTROLS: [(&str, &str); 18] = [
    ("Left drag (3D view)", "rotate about the focus"),
    ("Right or middle drag (3D view)", "pan"),
    ("Wheel (3D view)", "zoom"),
    (
        "A  P  L  R  S  I",
        "anterior, posterior, left, right, superior, inferior view",
    ),
    ("F", "frame the volume again"),
    ("O", "perspective or orthographic projection"),
    (
        "Shift+click (3D view)",
        "pick where the ray reaches the iso value (Measure tools)",
    ),
    (
        "Shift+right drag (3D view)",
        "carry a handle: slicing plane, crop-box corner, beam",
    ),
    ("Click (2D view)", "move every plane through the point"),
    ("Wheel (2D view)", "step the plane one voxel"),
    (
        "Right drag (2D view)",
        "window (horizontally) and level (vertically)",
    ),
    ("Drop a file or folder", "open it"),
    ("Ctrl+O", "open a scan (File > Open…)"),
    ("F11", "full screen, and back"),
    ("F12", "save a screenshot of the window"),
    ("F1 or ?", "this help"),
    ("Esc", "close this help"),
    ("Ctrl+Q", "quit"),
];

/// F1 or ? toggles the overlay, Esc closes it, F12 saves a screenshot, Ctrl+Q quits.
fn help_keys(
    keys: Res<ButtonInput<KeyCode>>,
    time: Res<Time>,
    mut help: ResMut<HelpOverlay>,
    mut commands: Commands,
    mut exit: MessageWriter<AppExit>,
) {
    let shift = keys.any_pressed([KeyCode::ShiftLeft, KeyCode::ShiftRight]);
    let ctrl = crate::scene::camera::ctrl_held(&keys);
    if keys.just_pressed(KeyCode::F1) || (shift && keys.just_pressed(KeyCode::Slash)) {
        help.open = !help.open;
    }
    if keys.just_pressed(KeyCode::Escape) {
        help.open = false;
    }
    if keys.just_pressed(KeyCode::F12) {
        help.last_screenshot = Some((save_screenshot(&mut commands), time.elapsed_secs_f64()));
    }
    if ctrl && keys.just_pressed(KeyCode::KeyQ) {
        exit.write(AppExit::Success);
    }
}

/// Queue a screenshot of the window into the working folder; the file's name.
pub fn save_screenshot(commands: &mut Commands) -> String {
    let seconds = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    let name = screenshot_name(seconds);
    commands
        .spawn(Screenshot::primary_window())
        .observe(save_to_disk(name.clone()));
    name
}

/// `medxr-YYYYMMDD-HHMMSS.png` (UTC) for a time in seconds since 1970: the time, nothing about
/// the patient.
pub fn screenshot_name(unix_seconds: u64) -> String {
    let time = i64::try_from(unix_seconds)
        .ok()
        .and_then(|s| chrono::DateTime::from_timestamp(s, 0))
        .unwrap_or_default();
    time.format("medxr-%Y%m%d-%H%M%S.png").to_string()
}

/// The overlay, centred over the window while open, and for three seconds after a screenshot
/// the name it was saved under.
fn help_window(mut contexts: EguiContexts, mut help: ResMut<HelpOverlay>, time: Res<Time>) {
    let Ok(ctx) = contexts.ctx_mut() else { return };
    if let Some((name, at)) = &help.last_screenshot
        && time.elapsed_secs_f64() - at < 3.0
    {
        egui::Area::new("screenshot-saved".into())
            .anchor(egui::Align2::CENTER_TOP, [0.0, 12.0])
            .show(ctx, |ui| {
                egui::Frame::popup(ui.style()).show(ui, |ui| ui.label(format!("Saved {name}")));
            });
    }
    let mut open = help.open;
    egui::Window::new("Controls")
        .open(&mut open)
        .collapsible(false)
        .resizable(false)
        .anchor(egui::Align2::CENTER_CENTER, [0.0, 0.0])
        .show(ctx, |ui| {
            egui::Grid::new("controls").striped(true).show(ui, |ui| {
                for (input, action) in CONTROLS {
                    ui.strong(input);
                    ui.label(action);
                    ui.end_row();
                }
            });
        });
    help.open = open;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn screenshot_names_are_the_utc_time() {
        assert_eq!(screenshot_name(0), "medxr-19700101-000000.png");
        // 2026-12-18 00:38:28 UTC.
        assert_eq!(screenshot_name(1_797_554_308), "medxr-20261218-003828.png");
        // A leap day.
        assert_eq!(screenshot_name(951_782_400), "medxr-20000229-000000.png");
    }

    #[test]
    fn every_key_the_viewer_handles_is_listed() {
        let inputs: Vec<&str> = CONTROLS.iter().map(|(input, _)| *input).collect();
        for key in ["F1 or ?", "F11", "F12", "A  P  L  R  S  I", "F", "O", "Esc"] {
            assert!(inputs.contains(&key), "{key}");
        }
    }
}
