//! The Rehearse window: the path and burr tools (Shift+click and Shift+drag in the 3D view, as
//! the Measure window's tools) and the implant (Shift+right-drag its orange handle), with what
//! each measures, undo and redo of burr strokes, and the files Slicer reads.

use crate::scene::ShownVolume;
use crate::scene::rehearsal::{CarriedSnap, FollowPath, Rehearsal, start_contacts, undo_stroke};
use crate::scene::tools::ToolState;
use bevy::prelude::*;
use bevy_egui::{EguiContexts, EguiPrimaryContextPass, egui};
use medxr_gestures::tools::Tool;
use medxr_rendering::plugin::{TexelEdits, VolumeTextures};
use medxr_segmentation::plugin::SegmentEditor;
use medxr_volume::plugin::PatientVolume;

pub struct RehearseUiPlugin;

impl Plugin for RehearseUiPlugin {
    fn build(&self, app: &mut App) {
        // The model the Load button offers is wherever the app's assets are installed.
        app.world_mut().resource_mut::<Rehearsal>().model_path =
            crate::data::asset("models/screw-4.5x40.stl")
                .display()
                .to_string();
        app.init_resource::<Files>()
            .add_systems(Update, crate::scene::rehearsal::draw_rehearsal)
            .add_systems(EguiPrimaryContextPass, rehearse_window);
    }
}

/// Where the window writes (in the working folder unless changed).
#[derive(Resource)]
struct Files {
    markups: String,
    removed: String,
    pose: String,
}

impl Default for Files {
    fn default() -> Self {
        Self {
            markups: "paths.mrk.json".into(),
            removed: "removed.seg.nrrd".into(),
            pose: "implant.tfm".into(),
        }
    }
}

fn mm(ui: &mut egui::Ui, value: &mut f64, range: std::ops::RangeInclusive<f64>, label: &str) {
    ui.horizontal(|ui| {
        ui.label(label);
        ui.add(
            egui::DragValue::new(value)
                .range(range)
                .speed(0.1)
                .suffix(" mm"),
        );
    });
}

#[allow(clippy::too_many_arguments)]
fn rehearse_window(
    mut contexts: EguiContexts,
    shown: Res<ShownVolume>,
    mut editor: ResMut<SegmentEditor>,
    textures: Query<&VolumeTextures, With<PatientVolume>>,
    edits: Res<TexelEdits>,
    mut desk: ResMut<ToolState>,
    mut rehearsal: ResMut<Rehearsal>,
    mut files: ResMut<Files>,
) {
    let Ok(ctx) = contexts.ctx_mut() else { return };
    let Some(volume) = shown.0.as_ref().map(|s| s.volume.clone()) else {
        return;
    };
    let editor = &mut *editor;
    let mut use_phantom = false;
    let map = editor
        .map
        .as_ref()
        .filter(|m| m.geometry == volume.geometry && !m.segments().is_empty());
    crate::windows::floating_window(ctx, "Rehearse", 2)
        .default_open(false)
        .default_width(330.0)
        // Fitted to what it shows each frame (up to the scroll area's height), not to the
        // first frame it was opened on.
        .resizable(false)
        .show(ctx, |ui| {
            // Taller than the view leaves: scrolled, never cut off.
            let room = ui.ctx().content_rect().height() - 140.0;
            egui::ScrollArea::vertical().max_height(room.max(200.0)).show(ui, |ui| {
            let mut tool = desk.tools.tool;
            ui.horizontal(|ui| {
                ui.selectable_value(&mut tool, Tool::Path, "path");
                ui.selectable_value(&mut tool, Tool::Burr, "burr");
                ui.selectable_value(&mut tool, Tool::Blade, "blade");
            });
            if tool != desk.tools.tool {
                desk.tools.tool = tool;
                desk.tools.picks.clear();
            }
            if map.is_none() {
                ui.small("no segments: clearances, contacts and protection need structures (Segment Editor)");
                if volume.geometry == medxr_volume::phantom::geometry()
                    && ui.button("Use the phantom's anatomy").clicked()
                {
                    use_phantom = true;
                }
            }
            ui.separator();
            ui.strong("Planned paths");
            ui.small("path tool: Shift+click the entry, then the target (the first hit at the Measure window's iso value); Shift+right-drag an end's orange handle to move it");
            mm(ui, &mut rehearsal.path_diameter_mm, 0.0..=20.0, "needle");
            mm(ui, &mut rehearsal.margin_mm, 0.0..=50.0, "margin");
            let margin = rehearsal.margin_mm;
            let mut follow = rehearsal.follow;
            for (index, planned) in rehearsal.paths.iter_mut().enumerate() {
                let p = &mut planned.path;
                let [l, pa, s] = p.angles_to_axes_deg();
                ui.horizontal(|ui| {
                    ui.add(egui::TextEdit::singleline(&mut p.name).desired_width(90.0))
                        .on_hover_text("the path's name, as the markups file keeps it");
                    ui.label(format!("{:.1} mm, L {l:.0} P {pa:.0} S {s:.0} deg", p.length_mm()));
                    let following = follow.is_some_and(|f| f.path == index);
                    if ui
                        .selectable_label(following, "follow")
                        .on_hover_text("turn the slice views to this path: one across it at a depth (the probe's eye), two along it")
                        .clicked()
                    {
                        follow = (!following).then_some(FollowPath {
                            path: index,
                            depth_mm: p.length_mm(),
                        });
                    }
                });
                if let Some(f) = follow.as_mut().filter(|f| f.path == index) {
                    ui.add(
                        egui::Slider::new(&mut f.depth_mm, 0.0..=p.length_mm())
                            .fixed_decimals(1)
                            .suffix(" mm")
                            .text("depth across"),
                    )
                    .on_hover_text("where along the path, from the entry, the view across it lies");
                }
                match &planned.clearances {
                    Some(found) => {
                        for (c, near) in found.iter().take(4) {
                            let text = if c.crosses {
                                format!("  {} crossed at {:.1} mm", c.structure, c.depth_mm)
                            } else {
                                format!("  {} {:.2} mm", c.structure, c.distance_mm)
                            };
                            let colour = if near.is_empty() {
                                egui::Color32::from_rgb(120, 210, 120)
                            } else {
                                egui::Color32::from_rgb(240, 130, 110)
                            };
                            ui.colored_label(colour, text).on_hover_text(format!(
                                "red: within the {margin:.1} mm margin"
                            ));
                        }
                    }
                    None if map.is_some() => {
                        ui.weak("  measuring clearances...");
                    }
                    None => {}
                }
            }
            ui.horizontal(|ui| {
                let paths: Vec<_> = rehearsal.paths.iter().map(|p| p.path.clone()).collect();
                if ui
                    .add_enabled(!paths.is_empty(), egui::Button::new("Save markups"))
                    .on_hover_text("the paths as a 3D Slicer markups file (lines, LPS)")
                    .clicked()
                {
                    let text = medxr_rehearsal::markups::to_markups_json(&paths);
                    let line = match std::fs::write(&files.markups, text) {
                        Ok(()) => format!("wrote {}", files.markups),
                        Err(e) => format!("{}: cannot write: {e}", files.markups),
                    };
                    rehearsal.say(line);
                }
                if ui
                    .button("Load")
                    .on_hover_text("add the lines of a markups file (Slicer's, LPS or RAS) as paths")
                    .clicked()
                {
                    let read = std::fs::read_to_string(&files.markups)
                        .map_err(|e| format!("cannot read: {e}"))
                        .and_then(|text| {
                            medxr_rehearsal::markups::from_markups_json(&text, rehearsal.path_diameter_mm)
                                .map_err(|e| e.to_string())
                        });
                    match read {
                        Ok(lines) => {
                            let n = lines.len();
                            for path in lines {
                                rehearsal.add_path(path, map);
                            }
                            rehearsal.say(format!(
                                "read {n} path{} from {}",
                                if n == 1 { "" } else { "s" },
                                files.markups
                            ));
                        }
                        Err(e) => rehearsal.say(format!("{}: {e}", files.markups)),
                    }
                }
                ui.text_edit_singleline(&mut files.markups);
            });
            if rehearsal.follow != follow {
                rehearsal.follow = follow;
            }
            if ui.button("Clear paths").clicked() {
                rehearsal.paths.clear();
                rehearsal.follow = None;
            }
            ui.separator();
            ui.strong("Burr and blade");
            ui.small("burr tool: Shift+drag over the volume; blade tool: Shift+drag cuts a slit along the drag, into the volume along the view; each drag is one stroke");
            mm(ui, &mut rehearsal.burr_diameter_mm, 0.5..=50.0, "burr diameter");
            ui.horizontal_wrapped(|ui| {
                let blade = &mut rehearsal.blade;
                mm(ui, &mut blade.depth_mm, 1.0..=100.0, "blade depth");
                mm(ui, &mut blade.width_mm, 0.5..=100.0, "width");
                mm(ui, &mut blade.thickness_mm, 0.2..=10.0, "thickness");
            });
            if let Some(map) = map {
                ui.horizontal_wrapped(|ui| {
                    ui.label("protect:");
                    for segment in map.segments() {
                        let mut kept = rehearsal.protect.contains(&segment.name);
                        if ui.checkbox(&mut kept, &segment.name).changed() {
                            rehearsal.protect.retain(|n| *n != segment.name);
                            if kept {
                                rehearsal.protect.push(segment.name.clone());
                            }
                        }
                    }
                });
            }
            let cut = desk.cut.as_ref().filter(|c| std::sync::Arc::ptr_eq(&c.of, &volume));
            let removed = cut.map_or(0.0, |c| c.resection.removed_ml());
            ui.label(format!("removed {removed:.3} ml"));
            if let (Some(cut), Some(map)) = (cut.map(|c| &c.resection), map) {
                for (name, ml) in medxr_rehearsal::structures::removed_per_structure(cut, map) {
                    ui.small(format!("  {name}: {ml:.3} ml"));
                }
            }
            ui.horizontal(|ui| {
                let texture = textures.single().ok();
                for (label, redo) in [("Undo stroke", false), ("Redo", true)] {
                    if ui.button(label).clicked()
                        && let Some(line) = undo_stroke(desk.cut.as_mut(), redo, texture, &edits)
                    {
                        rehearsal.say(line);
                    }
                }
            });
            ui.horizontal(|ui| {
                if ui
                    .add_enabled(removed > 0.0, egui::Button::new("Save removed"))
                    .on_hover_text("the removed region as the segment \"removed\" of a Slicer .seg.nrrd")
                    .clicked()
                    && let Some(cut) = &desk.cut
                {
                    let line = save_removed(&cut.resection, &files.removed);
                    rehearsal.say(line);
                }
                ui.text_edit_singleline(&mut files.removed);
            });
            ui.separator();
            ui.strong("Implant");
            ui.horizontal(|ui| {
                if ui.button("Load").on_hover_text("an STL, OBJ, PLY or GLB model in mm, placed at the volume's centre").clicked() {
                    let path = std::path::PathBuf::from(&rehearsal.model_path);
                    let centre = volume.geometry.center_lps();
                    if let Err(e) = rehearsal.load_implant(&path, centre) {
                        rehearsal.say(e);
                    } else if let Some(implant) = rehearsal.implant.as_mut() {
                        start_contacts(implant, map);
                    }
                }
                ui.text_edit_singleline(&mut rehearsal.model_path);
            });
            let mut line = None;
            let iso = desk.iso;
            if let Some(implant) = rehearsal.implant.as_mut()
                && ui
                    .button("Snap tip to surface")
                    .on_hover_text(format!(
                        "along its axis to the first surface at {iso:.0} (the Measure window's pick level) ahead of its tip, or back to where it came in"
                    ))
                    .clicked()
            {
                line = Some(match medxr_rehearsal::implant::snap_tip(&implant.pose, &volume, iso) {
                    Some(pose) => {
                        let moved = pose.translation.distance(implant.pose.translation);
                        implant.pose = pose;
                        start_contacts(implant, map);
                        format!("tip moved {moved:.1} mm onto the surface at {iso:.0}")
                    }
                    None => format!("no surface at {iso:.0} within 200 mm along the axis"),
                });
            }
            if rehearsal.implant.is_some() {
                ui.horizontal_wrapped(|ui| {
                    ui.label("while carried, its tip:");
                    let snap = &mut rehearsal.snap_while_carried;
                    ui.selectable_value(snap, CarriedSnap::Off, "free");
                    ui.selectable_value(snap, CarriedSnap::AlongAxis, "on the surface along its axis")
                        .on_hover_text(format!("the first surface at {iso:.0} ahead of its tip along its axis"));
                    ui.selectable_value(snap, CarriedSnap::UnderPointer, "on the surface under the pointer")
                        .on_hover_text(format!("the first surface at {iso:.0} under the pointer; its turn kept"));
                });
            }
            if let Some(implant) = &rehearsal.implant {
                ui.small("Shift+right-drag its orange handle to move and turn it");
                ui.label(format!("{}: pose (model mm to LPS mm)", implant.name));
                // Rotation to 3 decimals and translation to 0.1 mm fit the window's width.
                for r in implant.pose.rows_rounded(3, 1).iter().take(3) {
                    ui.monospace(format!(
                        "{:6.3} {:6.3} {:6.3} {:7.1}",
                        r[0], r[1], r[2], r[3]
                    ));
                }
                match &implant.contacts {
                    Some(found) => {
                        for c in found.iter().take(5) {
                            if c.intersects() {
                                ui.colored_label(
                                    egui::Color32::from_rgb(240, 130, 110),
                                    format!("  intersects {} ({:.2} ml)", c.structure, c.inside_ml),
                                );
                            } else {
                                ui.label(format!("  {} {:.2} mm", c.structure, c.distance_mm));
                            }
                        }
                    }
                    None if map.is_some() && implant.held.is_none() => {
                        ui.weak("  measuring contacts...");
                    }
                    None => {}
                }
                ui.horizontal(|ui| {
                    if ui
                        .button("Save pose")
                        .on_hover_text(".tfm: an ITK transform (Slicer, SimpleITK); .json: the 4x4 matrix in LPS mm")
                        .clicked()
                    {
                        let text = if files.pose.to_ascii_lowercase().ends_with(".json") {
                            medxr_rehearsal::implant::to_pose_json("implant", &implant.name, &implant.pose)
                        } else {
                            medxr_rehearsal::implant::to_itk_tfm(&implant.pose)
                        };
                        line = Some(match std::fs::write(&files.pose, text) {
                            Ok(()) => format!("wrote {}", files.pose),
                            Err(e) => format!("{}: cannot write: {e}", files.pose),
                        });
                    }
                    ui.text_edit_singleline(&mut files.pose);
                });
            }
            if let Some(line) = line {
                rehearsal.say(line);
            }
            for line in &rehearsal.status {
                ui.small(line);
            }
            });
        });
    if use_phantom {
        editor.map = Some(medxr_segmentation::phantom::labels());
        editor.active = editor
            .map
            .as_ref()
            .and_then(|m| m.segments().first().map(|s| s.value));
        editor.changed_all();
    }
}

/// The removed region as the segment "removed" of a Slicer segmentation; what happened.
fn save_removed(cut: &medxr_rehearsal::resect::Resection, path: &str) -> String {
    let map = match medxr_rehearsal::structures::removed_segmentation(cut) {
        Ok(map) => map,
        Err(e) => return e.to_string(),
    };
    match medxr_segmentation::io::write_seg_nrrd(&map, std::path::Path::new(path)) {
        Ok(()) => format!("wrote {path}"),
        Err(e) => format!("{path}: {e}"),
    }
}
