//! The desktop side panel: what is loaded, the view, the slices, window/level and frame time.

use crate::camera::{OrbitCamera, ProjectionKind, StandardView};
use crate::desktop::Loading;
use crate::scene::ShownVolume;
use bevy::camera::Viewport;
use bevy::prelude::*;
use bevy::window::PrimaryWindow;
use bevy_egui::{EguiContexts, egui};
use medxr_slicing::plugin::{SliceView, SliceWindow};
use medxr_slicing::{WindowLevel, position_range};

/// Smoothed frame time, so the number shown is readable.
#[derive(Resource, Default)]
pub struct FrameTime {
    smoothed_ms: f32,
}

pub fn measure_frame_time(time: Res<Time>, mut frame: ResMut<FrameTime>) {
    let ms = time.delta_secs() * 1000.0;
    frame.smoothed_ms = if frame.smoothed_ms == 0.0 { ms } else { frame.smoothed_ms * 0.95 + ms * 0.05 };
}

#[allow(clippy::too_many_arguments)]
pub fn side_panel(
    mut contexts: EguiContexts,
    shown: Res<ShownVolume>,
    mut loading: ResMut<Loading>,
    frame: Res<FrameTime>,
    mut window_level: ResMut<SliceWindow>,
    mut cameras: Query<(&mut OrbitCamera, &mut Camera)>,
    mut slices: Query<(&mut SliceView, &mut Visibility)>,
    window: Single<&Window, With<PrimaryWindow>>,
) -> Result {
    let ctx = contexts.ctx_mut()?;
    let mut root = egui::Ui::new(
        ctx.clone(),
        "medxr-root".into(),
        egui::UiBuilder::new().layer_id(egui::LayerId::background()).max_rect(ctx.viewport_rect()),
    );
    let panel_width = egui::Panel::left("medxr-panel")
        .resizable(true)
        .default_size(300.0)
        .show(&mut root, |ui| {
            egui::ScrollArea::vertical().show(ui, |ui| {
                ui.heading("medxr");
                if loading.is_running() {
                    let (done, total) = loading.progress.get();
                    ui.label(format!("Loading {} …", loading.label));
                    let fraction = if total > 0 { done as f32 / total as f32 } else { 0.0 };
                    ui.add(egui::ProgressBar::new(fraction).text(format!("{done}/{total} files")));
                }
                if let Some(error) = &loading.error {
                    ui.colored_label(egui::Color32::from_rgb(240, 110, 100), format!("Could not load: {error}"));
                }
                let Some(shown) = &shown.0 else {
                    return;
                };
                let volume = &shown.volume;
                let geometry = &volume.geometry;
                ui.label(&volume.description);
                let [nx, ny, nz] = geometry.size;
                ui.label(format!("{} · {nx} x {ny} x {nz} voxels ({})", volume.modality.dicom_code(), volume.voxels.type_name()));
                let s = geometry.spacing;
                ui.label(format!("spacing {:.3} x {:.3} x {:.3} mm", s.x, s.y, s.z));
                let o = geometry.origin;
                ui.label(format!("origin (LPS) {:.1}, {:.1}, {:.1} mm", o.x, o.y, o.z));
                for warning in &shown.warnings {
                    ui.colored_label(egui::Color32::from_rgb(230, 190, 90), warning);
                }
                if shown.series.len() > 1 {
                    ui.separator();
                    ui.strong(format!("{} series", shown.series.len()));
                    let mut choice = None;
                    for series in &shown.series {
                        let current = shown.chosen_series.as_deref() == Some(series.id.as_str());
                        let label = format!("{} · {} slices · {}", series.modality, series.slices, series.description);
                        if ui.selectable_label(current, label).on_hover_text(&series.id).clicked() && !current {
                            choice = Some(series.id.clone());
                        }
                    }
                    if let (Some(id), Some(source), false) = (choice, loading.source.clone(), loading.is_running()) {
                        loading.start(crate::cli::SourceArgs { series: Some(id), ..source });
                    }
                }
                ui.separator();
                ui.strong("View");
                for (mut orbit, _) in &mut cameras {
                    ui.horizontal_wrapped(|ui| {
                        for view in StandardView::ALL {
                            if ui.button(view.name()).on_hover_text(format!("key {:?}", view.key())).clicked() {
                                orbit.set_view(view);
                            }
                        }
                    });
                    ui.horizontal(|ui| {
                        let mut projection = orbit.projection;
                        ui.radio_value(&mut projection, ProjectionKind::Perspective, "perspective");
                        ui.radio_value(&mut projection, ProjectionKind::Ortho, "orthographic");
                        if projection != orbit.projection {
                            orbit.projection = projection;
                        }
                    });
                }
                ui.small("Left drag rotates, right drag pans, wheel zooms; F reframes, O switches projection.");

                ui.separator();
                ui.strong("Slices");
                for (mut slice, mut visibility) in &mut slices {
                    let (lo, hi) = position_range(geometry, slice.orientation);
                    ui.horizontal(|ui| {
                        let mut shown = *visibility != Visibility::Hidden;
                        if ui.checkbox(&mut shown, slice.orientation.name()).changed() {
                            *visibility = if shown { Visibility::Inherited } else { Visibility::Hidden };
                        }
                        let mut position = slice.position_mm;
                        let slider = egui::Slider::new(&mut position, lo..=hi).suffix(" mm").fixed_decimals(1);
                        if ui.add(slider).changed() {
                            slice.position_mm = position;
                        }
                    });
                }

                ui.separator();
                ui.strong(format!("Window / level ({})", volume.modality.unit()));
                let mut w = window_level.0;
                ui.horizontal_wrapped(|ui| {
                    for (name, preset) in WindowLevel::PRESETS {
                        if ui.selectable_label(w == preset, name).clicked() {
                            w = preset;
                        }
                    }
                });
                ui.add(egui::Slider::new(&mut w.width, 1.0..=4000.0).text("window"));
                ui.add(egui::Slider::new(&mut w.level, -1200.0..=3000.0).text("level"));
                if w != window_level.0 {
                    window_level.0 = w;
                }

                ui.separator();
                let ms = frame.smoothed_ms;
                ui.label(format!("frame {ms:.1} ms ({:.0} fps)", if ms > 0.0 { 1000.0 / ms } else { 0.0 }));
            });
        })
        .response
        .rect
        .width();

    // Give the 3D view the rest of the window, so framing centres the volume in what is visible.
    let scale = window.scale_factor();
    let left = (panel_width * scale) as u32;
    let size = UVec2::new(window.physical_width().saturating_sub(left).max(1), window.physical_height().max(1));
    for (_, mut camera) in &mut cameras {
        let viewport = Viewport { physical_position: UVec2::new(left, 0), physical_size: size, ..default() };
        if camera.viewport.as_ref().map(|v| (v.physical_position, v.physical_size)) != Some((viewport.physical_position, viewport.physical_size)) {
            camera.viewport = Some(viewport);
        }
    }
    Ok(())
}
