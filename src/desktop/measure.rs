//! The Measure window: picks the tool and the iso value picks stop at, lists results, records
//! and replays the mouse as a hand, and sets the turntable.

use crate::scene::handles::{GrabHandles, apply_handles, collect_handles, draw_handles};
use crate::scene::lesson::Annotations;
use crate::scene::tools::{ToolState, draw_measurements, mouse_as_hand, replay_tick, turntable};
use bevy::prelude::*;
use bevy_egui::input::egui_wants_any_pointer_input;
use bevy_egui::{EguiContexts, EguiPrimaryContextPass, egui};
use medxr_gestures::record::Recording;
use medxr_gestures::tools::Tool;

/// The gesture tools on the desktop: the mouse as a hand (while no headset session runs), the
/// grab handles, replays, the turntable, measurements drawn in 3D and the Measure window.
pub struct ToolsUiPlugin;

impl Plugin for ToolsUiPlugin {
    fn build(&self, app: &mut App) {
        let mouse_is_the_hand =
            not(egui_wants_any_pointer_input).and_then(not(crate::xr::session::session_running));
        // The sample recording to replay is wherever the app's assets are installed.
        let mut tools = ToolState::default();
        tools.replay_path = crate::data::asset("recordings/measure-tumour.json")
            .display()
            .to_string();
        app.insert_resource(tools)
            .init_resource::<GrabHandles>()
            .add_systems(
                Update,
                (
                    (
                        collect_handles,
                        (mouse_as_hand.run_if(mouse_is_the_hand), replay_tick),
                        apply_handles,
                    )
                        .chain(),
                    draw_handles,
                    turntable,
                    draw_measurements,
                ),
            )
            .add_systems(EguiPrimaryContextPass, measure_window);
    }
}

fn measure_window(
    mut contexts: EguiContexts,
    mut desk: ResMut<ToolState>,
    mut annotations: ResMut<Annotations>,
) {
    let Ok(ctx) = contexts.ctx_mut() else { return };
    crate::windows::floating_window(ctx, "Measure", 0)
        .default_open(false)
        .show(ctx, |ui| {
            ui.small("Shift+click in the 3D view picks where the ray first reaches the iso value (inside the crop box)");
            let mut tool = desk.tools.tool;
            ui.horizontal(|ui| {
                ui.selectable_value(&mut tool, Tool::Pick, "point");
                ui.selectable_value(&mut tool, Tool::Ruler, "ruler");
                ui.selectable_value(&mut tool, Tool::Angle, "angle");
                ui.selectable_value(&mut tool, Tool::Annotate, "label");
                // Teleporting moves the scene: a tool for the headset.
                if desk.tools.moves_scene {
                    ui.selectable_value(&mut tool, Tool::Teleport, "teleport");
                }
            });
            if tool != desk.tools.tool {
                desk.tools.tool = tool;
                desk.tools.picks.clear();
            }
            ui.add(egui::DragValue::new(&mut desk.iso).speed(5.0).prefix("pick at ").suffix(" (HU)"));
            if desk.tools.tool == Tool::Annotate {
                ui.horizontal(|ui| {
                    ui.label("next label");
                    let mut text = desk.tools.next_label.clone().unwrap_or_default();
                    if ui.text_edit_singleline(&mut text).on_hover_text("empty: numbered P1, P2, ...").changed() {
                        desk.tools.next_label = Some(text);
                    }
                });
            }
            ui.add(egui::Slider::new(&mut desk.turntable, -90.0..=90.0).text("turntable deg/s"));
            ui.horizontal(|ui| {
                if desk.recording.is_none() {
                    if ui.button("Record").on_hover_text("record the mouse as a hand, frame by frame").clicked() {
                        desk.start_recording();
                    }
                } else if ui.button("Stop and save").clicked() {
                    desk.save_recording();
                }
                ui.text_edit_singleline(&mut desk.record_path);
            });
            ui.horizontal(|ui| {
                if ui.button("Replay").clicked() {
                    let path = std::path::PathBuf::from(&desk.replay_path);
                    match Recording::read(&path) {
                        Ok(recording) => {
                            let folder = path.parent().unwrap_or(std::path::Path::new("."));
                            desk.pending_replay = Some(recording.with_files_from(folder));
                        }
                        Err(e) => desk.events.push(String::from(e)),
                    }
                }
                ui.text_edit_singleline(&mut desk.replay_path);
            });
            if ui.button("Clear").clicked() {
                desk.clear(&mut annotations);
            }
            for line in desk.events.iter().rev() {
                ui.monospace(line);
            }
        });
}
