//! The desktop side panel: what is loaded, the view, the slices, window/level and frame time.

use crate::desktop::loading::Loading;
use crate::desktop::segment::{BrushTool, Dab, SegmentTools, apply_dabs, segment_controls};
use crate::scene::camera::{OrbitCamera, ProjectionKind, StandardView};
use crate::scene::{ShownVolume, VolumeStyle};
use bevy::camera::Viewport;
use bevy::prelude::*;
use bevy::window::PrimaryWindow;
use bevy_egui::{EguiContexts, EguiTextureHandle, egui};
use glam::DVec3;
use medxr_mesh::plugin::{Surface, SurfaceRequest, SurfaceTask};
use medxr_rendering::plugin::VolumeTextures;
use medxr_rendering::{GradientOperator, Mode, Preset};
use medxr_segmentation::measure::SegmentStats;
use medxr_segmentation::plugin::SegmentEditor;
use medxr_slicing::plugin::{
    SliceCursor, SliceOverlay, SliceRender, SliceView, SliceWindow, outline_color,
};
use medxr_slicing::{
    Orientation, SlabMode, SlicePlane, WindowLevel, position_range_along, spacing_along,
};
use medxr_volume::plugin::PatientVolume;
use std::sync::Arc;

/// Smoothed frame time, so the number shown is readable.
#[derive(Resource, Default)]
pub struct FrameTime {
    smoothed_ms: f32,
}

pub fn measure_frame_time(time: Res<Time>, mut frame: ResMut<FrameTime>) {
    let ms = time.delta_secs() * 1000.0;
    frame.smoothed_ms = if frame.smoothed_ms == 0.0 {
        ms
    } else {
        frame.smoothed_ms * 0.95 + ms * 0.05
    };
}

#[allow(clippy::too_many_arguments)]
/// The surfaces the panel lists: request, surface once built, visibility, material.
type SurfaceRows<'w, 's> = Query<
    'w,
    's,
    (
        Entity,
        &'static SurfaceRequest,
        Option<&'static Surface>,
        Option<&'static SurfaceTask>,
        &'static mut Visibility,
        Option<&'static MeshMaterial3d<StandardMaterial>>,
    ),
    Without<SliceView>,
>;

pub fn side_panel(
    mut contexts: EguiContexts,
    shown: Res<ShownVolume>,
    mut loading: ResMut<Loading>,
    frame: Res<FrameTime>,
    mut window_level: ResMut<SliceWindow>,
    mut cameras: Query<(&mut OrbitCamera, &mut Camera)>,
    mut slices: Query<
        (
            Entity,
            &mut SliceView,
            &mut Visibility,
            Option<&SliceRender>,
        ),
        Without<SurfaceRequest>,
    >,
    window: Single<&Window, With<PrimaryWindow>>,
    mut commands: Commands,
    patient_volumes: Query<Entity, With<PatientVolume>>,
    (mut overlay, mut cursor, dose_scene): (
        Option<ResMut<SliceOverlay>>,
        ResMut<SliceCursor>,
        Option<Res<crate::desktop::dose::DoseScene>>,
    ),
    (mut editor, mut tools, mut segment_stats): (
        ResMut<SegmentEditor>,
        ResMut<SegmentTools>,
        Local<Option<((u64, u8), SegmentStats)>>,
    ),
    (mut surfaces, mut surface_iso, mut materials): (
        SurfaceRows,
        Local<Option<f64>>,
        ResMut<Assets<StandardMaterial>>,
    ),
    mut style: ResMut<VolumeStyle>,
    textures: Query<&VolumeTextures>,
    mut summary: Local<Option<VolumeSummary>>,
) -> Result {
    // The 2D views show the same textures the 3D slices use.
    let views: Vec<SliceView2d> = slices
        .iter()
        .filter_map(|(entity, view, _, render)| {
            let render = render?;
            Some(SliceView2d {
                entity,
                orientation: view.orientation,
                normal: view.normal(),
                title: slice_title(view),
                position_mm: view.position_mm,
                plane: render.image.plane.clone(),
                texture: contexts.add_image(EguiTextureHandle::Weak(render.texture().id())),
            })
        })
        .collect();
    let ctx = contexts.ctx_mut()?.clone();
    let mut root = crate::windows::root_ui(&ctx, "medxr-root");
    let panel_width = egui::Panel::left("medxr-panel")
        .resizable(true)
        .default_size(300.0)
        .show(&mut root, |ui| {
            egui::ScrollArea::vertical().show(ui, |ui| {
                ui.heading("medxr");
                ui.small("Drop a scan's file or folder on the window to open it. F1 lists the controls; F12 saves a screenshot.");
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
                        loading.start(crate::Source { series: Some(id), ..source });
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
                ui.strong("Rendering");
                let mut edited = style.clone();
                if summary.as_ref().is_none_or(|s| !Arc::ptr_eq(&s.volume, volume)) {
                    *summary = Some(VolumeSummary::of(volume, shown.stats));
                }
                let summary = summary.as_ref().expect("summary just made");
                rendering_controls(ui, &mut edited, volume, textures.iter().next(), summary);
                if edited != *style {
                    *style = edited;
                }

                ui.separator();
                ui.strong("Surfaces");
                surface_controls(ui, &mut commands, volume, &summary.stats, &patient_volumes, &mut surfaces, &mut surface_iso, &mut materials);

                ui.separator();
                egui::CollapsingHeader::new(egui::RichText::new("Segmentation").strong()).default_open(true).show(ui, |ui| {
                    tools.grow_bounds = crate::desktop::segment::crop_bounds(geometry.size, style.crop);
                    segment_controls(ui, &mut editor, &mut tools, volume, cursor.0, &mut segment_stats);
                });

                ui.separator();
                ui.strong("Slices");
                for (entity, mut slice, mut visibility, _) in &mut slices {
                    let (lo, hi) = position_range_along(geometry, slice.normal());
                    ui.horizontal(|ui| {
                        let mut shown = *visibility != Visibility::Hidden;
                        if ui.checkbox(&mut shown, slice_title(&slice)).changed() {
                            *visibility = if shown { Visibility::Inherited } else { Visibility::Hidden };
                        }
                        let mut position = slice.position_mm;
                        let slider = egui::Slider::new(&mut position, lo..=hi).suffix(" mm").fixed_decimals(1);
                        if ui.add(slider).changed() {
                            slice.position_mm = position;
                        }
                    });
                    ui.horizontal(|ui| {
                        let (mut slab, mut mode, mut clip) = (slice.slab_mm, slice.slab_mode, slice.clip);
                        ui.add(egui::DragValue::new(&mut slab).range(0.0..=200.0).speed(0.5).suffix(" mm slab"));
                        let mode_name = |m: SlabMode| match m {
                            SlabMode::Mip => "MIP",
                            SlabMode::Minip => "MinIP",
                            SlabMode::Average => "average",
                        };
                        egui::ComboBox::from_id_salt((slice.orientation.name(), "slab")).selected_text(mode_name(mode)).show_ui(ui, |ui| {
                            for m in [SlabMode::Mip, SlabMode::Minip, SlabMode::Average] {
                                ui.selectable_value(&mut mode, m, mode_name(m));
                            }
                        });
                        // Cut the 3D rendering here, keeping one side (named by its patient direction).
                        let (ahead, behind) = match slice.orientation {
                            Orientation::Axial => ("S", "I"),
                            Orientation::Coronal => ("P", "A"),
                            Orientation::Sagittal => ("L", "R"),
                        };
                        ui.selectable_value(&mut clip, None, "no cut");
                        ui.selectable_value(&mut clip, Some(true), format!("keep {ahead}"));
                        ui.selectable_value(&mut clip, Some(false), format!("keep {behind}"));
                        if (slab, mode, clip) != (slice.slab_mm, slice.slab_mode, slice.clip) {
                            slice.slab_mm = slab;
                            slice.slab_mode = mode;
                            slice.clip = clip;
                        }
                    });
                    let mut aligned = slice.volume_axes.is_some();
                    if ui.checkbox(&mut aligned, "along the volume's axes").on_hover_text("on an oblique scan, the plane through its own voxel rows").changed() {
                        slice.volume_axes = aligned.then_some(geometry.direction);
                    }
                    if slice.tilt_deg != [0.0; 2] {
                        ui.horizontal(|ui| {
                            let mut tilt = slice.tilt_deg;
                            ui.add(egui::DragValue::new(&mut tilt[0]).range(-89.0..=89.0).speed(0.5).suffix("°"));
                            ui.add(egui::DragValue::new(&mut tilt[1]).range(-89.0..=89.0).speed(0.5).suffix("°"));
                            ui.label("tilt");
                            if tilt != slice.tilt_deg && tilt != [0.0; 2] {
                                slice.tilt_deg = tilt;
                            }
                            if ui.button("remove").clicked() {
                                commands.entity(entity).despawn();
                            }
                        });
                    }
                }
                if let Some(overlay) = overlay.as_mut() {
                    let mut opacity = overlay.opacity;
                    ui.add(egui::Slider::new(&mut opacity, 0.0..=1.0).text("overlay opacity"));
                    if opacity != overlay.opacity {
                        overlay.opacity = opacity;
                    }
                }
                if ui.button("add oblique plane").on_hover_text("an axial plane tilted 30° about the patient's left-right axis").clicked() {
                    for parent in &patient_volumes {
                        let centre = geometry.center_lps();
                        let mut view = SliceView::new(Orientation::Axial, 0.0);
                        view.tilt_deg = [30.0, 0.0];
                        view.position_mm = centre.dot(view.normal());
                        commands.spawn((view, Name::new("oblique slice"), ChildOf(parent)));
                    }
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

    let mut edit = ViewEdit::default();
    let brush =
        (tools.brush != BrushTool::Off && editor.active.is_some()).then_some(tools.brush_radius_mm);
    let row = egui::Id::new(VIEW_ROW);
    let window_height = root.max_rect().height();
    reset_row_on_resize(&ctx, row, window_height);
    let row_range = row_heights(window_height);
    let bottom_height = match &shown.0 {
        // 20 to 60 % of the window whatever the views' shape (the row's content sets its
        // height, so a whole-body coronal would otherwise push the 3D view out, and a row sized
        // while the window was still small would stay small).
        Some(_) if !views.is_empty() => egui::Panel::bottom(VIEW_ROW)
            .resizable(true)
            .default_size(DEFAULT_ROW_HEIGHT)
            .size_range(row_range)
            .show(&mut root, |ui| {
                let probe = |lps: DVec3| {
                    pointer_values(
                        shown.0.as_ref().map(|s| &*s.volume),
                        dose_scene.as_deref(),
                        lps,
                    )
                };
                slice_views(ui, &views, window_level.0, brush, &mut edit, &probe)
            })
            .response
            .rect
            .height(),
        _ => 0.0,
    };
    if let Some(w) = edit.window {
        window_level.0 = w;
    }
    if !edit.dabs.is_empty() || edit.stroke_ended {
        apply_dabs(
            &mut editor,
            &mut tools,
            &edit.dabs,
            edit.stroke_ended,
            false,
        );
    }
    for (entity, mut slice, _, _) in &mut slices {
        if let Some(point) = edit.crosshair {
            cursor.0 = Some(point);
            let position = point.dot(slice.normal());
            if (position - slice.position_mm).abs() > 1e-9 {
                slice.position_mm = position;
            }
        }
        if let (Some((scrolled, steps)), Some(shown)) = (edit.scroll, &shown.0)
            && scrolled == entity
        {
            let g = &shown.volume.geometry;
            let step = spacing_along(g, slice.normal());
            let (lo, hi) = position_range_along(g, slice.normal());
            slice.position_mm = (slice.position_mm + steps * step).clamp(lo, hi);
        }
    }

    // Give the 3D view the rest of the window, so framing centres the volume in what is visible.
    let scale = window.scale_factor();
    let left = (panel_width * scale) as u32;
    let bottom = (bottom_height * scale) as u32;
    let size = UVec2::new(
        window.physical_width().saturating_sub(left).max(1),
        window.physical_height().saturating_sub(bottom).max(1),
    );
    for (_, mut camera) in &mut cameras {
        let viewport = Viewport {
            physical_position: UVec2::new(left, 0),
            physical_size: size,
            ..default()
        };
        if camera
            .viewport
            .as_ref()
            .map(|v| (v.physical_position, v.physical_size))
            != Some((viewport.physical_position, viewport.physical_size))
        {
            camera.viewport = Some(viewport);
        }
    }
    Ok(())
}

/// A plane's name in the panel and over its 2D view.
fn slice_title(view: &SliceView) -> String {
    let frame = if view.volume_axes.is_some() {
        ", volume axes"
    } else {
        ""
    };
    if view.tilt_deg != [0.0; 2] {
        format!(
            "oblique ({} tilted {:.0}°, {:.0}°{frame})",
            view.orientation.name(),
            view.tilt_deg[0],
            view.tilt_deg[1]
        )
    } else if view.volume_axes.is_some() {
        format!("{} (volume axes)", view.orientation.name())
    } else {
        view.orientation.name().to_string()
    }
}

/// What a 2D view needs of its plane.
struct SliceView2d {
    entity: Entity,
    orientation: Orientation,
    normal: DVec3,
    title: String,
    position_mm: f64,
    plane: SlicePlane,
    texture: egui::TextureId,
}

/// Edits the 2D views ask for this frame.
#[derive(Default)]
struct ViewEdit {
    /// Move every plane through this LPS point (a click).
    crosshair: Option<DVec3>,
    /// Move one plane this many voxels along its normal (the wheel).
    scroll: Option<(Entity, f64)>,
    /// New window/level (right drag).
    window: Option<WindowLevel>,
    /// Brush dabs (left drag with a brush tool) and whether the stroke ended.
    dabs: Vec<Dab>,
    stroke_ended: bool,
}

fn egui_color(color: Color) -> egui::Color32 {
    let c = color.to_srgba();
    egui::Color32::from_rgb(
        (c.red * 255.0) as u8,
        (c.green * 255.0) as u8,
        (c.blue * 255.0) as u8,
    )
}

/// The patient direction a unit LPS vector points to most: L, R, P, A, S or I.
fn direction_letter(d: DVec3) -> &'static str {
    let a = d.abs();
    if a.x >= a.y && a.x >= a.z {
        if d.x > 0.0 { "L" } else { "R" }
    } else if a.y >= a.z {
        if d.y > 0.0 { "P" } else { "A" }
    } else if d.z > 0.0 {
        "S"
    } else {
        "I"
    }
}

/// The egui id of the row of 2D views, and its height before the user drags it.
const VIEW_ROW: &str = "medxr-2d-views";
const DEFAULT_ROW_HEIGHT: f32 = 300.0;

/// The heights the row of 2D views may take in a window `height` tall.
fn row_heights(height: f32) -> std::ops::RangeInclusive<f32> {
    height * 0.2..=height * 0.6
}

/// The row of 2D views is as tall as its content, which fills the row's last height: once the
/// window changes height (its first frames run before it is fitted to the monitor) the row
/// starts again from its default height, else a row sized in a tiny window would stay tiny.
fn reset_row_on_resize(ctx: &egui::Context, row: egui::Id, window_height: f32) {
    let key = row.with("window height");
    if ctx.data(|d| d.get_temp::<f32>(key)) != Some(window_height) {
        ctx.data_mut(|d| {
            d.insert_temp(key, window_height);
            d.remove::<egui::PanelState>(row);
        });
    }
}

/// One view per plane, side by side: the resliced image with orientation letters, a scale bar and
/// the other planes as a crosshair. Click moves all planes through the point, the wheel steps the
/// plane, right drag changes window (horizontal) and level (vertical). With a brush of
/// `brush` mm radius, left drag paints instead of moving the crosshair.
fn slice_views(
    ui: &mut egui::Ui,
    views: &[SliceView2d],
    window: WindowLevel,
    brush: Option<f64>,
    edit: &mut ViewEdit,
    probe: &dyn Fn(DVec3) -> String,
) {
    // Each view fits its cell, the label above it included; a tall plane (a whole-body coronal)
    // is narrow, never taller than the row. Measured before the horizontal layout, whose own
    // height is one line's.
    let cell = egui::vec2(
        (ui.available_width() / views.len() as f32 - 8.0).max(16.0),
        (ui.available_height() - 24.0).max(16.0),
    );
    ui.horizontal(|ui| {
        for view in views {
            // Each view centred in its own share of the row, as Slicer's panes are.
            let layout = egui::Layout::top_down(egui::Align::Center);
            ui.allocate_ui_with_layout(egui::vec2(cell.x, cell.y + 24.0), layout, |ui| {
                ui.label(format!("{} {:.1} mm", view.title, view.position_mm));
                let plane = &view.plane;
                let aspect = (plane.width_mm / plane.height_mm) as f32;
                let size = if cell.x / cell.y > aspect {
                    egui::vec2(cell.y * aspect, cell.y)
                } else {
                    egui::vec2(cell.x, cell.x / aspect)
                };
                let response = ui.add(
                    egui::Image::new((view.texture, size)).sense(egui::Sense::click_and_drag()),
                );
                let rect = response.rect;
                let painter = ui.painter_at(rect);
                let top_left = plane.corners()[0];
                let to_screen = |p: DVec3| {
                    let d = p - top_left;
                    egui::pos2(
                        rect.left() + (d.dot(plane.u) / plane.width_mm) as f32 * rect.width(),
                        rect.top() + (d.dot(plane.v) / plane.height_mm) as f32 * rect.height(),
                    )
                };
                // The other planes cross this one along a row or a column.
                for other in views.iter().filter(|o| o.entity != view.entity) {
                    let n = other.normal;
                    let on_plane = top_left + n * (other.position_mm - top_left.dot(n));
                    let stroke =
                        egui::Stroke::new(1.0, egui_color(outline_color(other.orientation)));
                    let at = to_screen(on_plane);
                    if plane.u.dot(n).abs() > 0.99 {
                        painter.line_segment(
                            [
                                egui::pos2(at.x, rect.top()),
                                egui::pos2(at.x, rect.bottom()),
                            ],
                            stroke,
                        );
                    } else if plane.v.dot(n).abs() > 0.99 {
                        painter.line_segment(
                            [
                                egui::pos2(rect.left(), at.y),
                                egui::pos2(rect.right(), at.y),
                            ],
                            stroke,
                        );
                    }
                }
                let letter_color = egui::Color32::from_rgb(230, 200, 80);
                let font = egui::FontId::proportional(13.0);
                for (anchor, align, d) in [
                    (
                        rect.left_center() + egui::vec2(4.0, 0.0),
                        egui::Align2::LEFT_CENTER,
                        -plane.u,
                    ),
                    (
                        rect.right_center() - egui::vec2(4.0, 0.0),
                        egui::Align2::RIGHT_CENTER,
                        plane.u,
                    ),
                    (
                        rect.center_top() + egui::vec2(0.0, 4.0),
                        egui::Align2::CENTER_TOP,
                        -plane.v,
                    ),
                    (
                        rect.center_bottom() - egui::vec2(0.0, 4.0),
                        egui::Align2::CENTER_BOTTOM,
                        plane.v,
                    ),
                ] {
                    painter.text(
                        anchor,
                        align,
                        direction_letter(d),
                        font.clone(),
                        letter_color,
                    );
                }
                // A scale bar of a round length, at most a third of the width.
                let px_per_mm = rect.width() as f64 / plane.width_mm;
                if let Some(mm) = [200.0, 100.0, 50.0, 20.0, 10.0, 5.0, 2.0, 1.0]
                    .into_iter()
                    .find(|mm| mm * px_per_mm <= rect.width() as f64 / 3.0)
                {
                    let start = rect.left_bottom() + egui::vec2(8.0, -22.0);
                    let end = start + egui::vec2((mm * px_per_mm) as f32, 0.0);
                    painter
                        .line_segment([start, end], egui::Stroke::new(2.0, egui::Color32::WHITE));
                    painter.text(
                        start + egui::vec2(0.0, 4.0),
                        egui::Align2::LEFT_TOP,
                        format!("{mm} mm"),
                        font.clone(),
                        egui::Color32::WHITE,
                    );
                }
                let to_patient = |pos: egui::Pos2| {
                    let (fx, fy) = (
                        (pos.x - rect.left()) / rect.width(),
                        (pos.y - rect.top()) / rect.height(),
                    );
                    top_left
                        + plane.u * (fx as f64 * plane.width_mm)
                        + plane.v * (fy as f64 * plane.height_mm)
                };
                match brush {
                    Some(radius_mm) => {
                        if let Some(pos) = response.hover_pos() {
                            let stroke =
                                egui::Stroke::new(1.0, egui::Color32::from_rgb(255, 230, 120));
                            painter.circle_stroke(pos, (radius_mm * px_per_mm) as f32, stroke);
                        }
                        let painting =
                            response.clicked() || response.dragged_by(egui::PointerButton::Primary);
                        if let Some(pos) = response.interact_pointer_pos().filter(|_| painting) {
                            edit.dabs.push(Dab {
                                center: to_patient(pos),
                                normal: view.normal,
                            });
                        }
                        edit.stroke_ended |= response.clicked()
                            || response.drag_stopped_by(egui::PointerButton::Primary);
                    }
                    None => {
                        if let Some(pos) = response
                            .interact_pointer_pos()
                            .filter(|_| response.clicked())
                        {
                            edit.crosshair = Some(to_patient(pos));
                        }
                    }
                }
                if let Some(pos) = response.hover_pos() {
                    painter.text(
                        rect.left_top() + egui::vec2(4.0, 4.0),
                        egui::Align2::LEFT_TOP,
                        probe(to_patient(pos)),
                        font.clone(),
                        egui::Color32::WHITE,
                    );
                }
                if response.hovered() {
                    // Whole wheel events, not the smoothed delta: one notch is one slice.
                    let wheel: f32 = ui.input(|i| {
                        i.raw
                            .events
                            .iter()
                            .map(|e| {
                                if let egui::Event::MouseWheel { delta, .. } = e {
                                    delta.y
                                } else {
                                    0.0
                                }
                            })
                            .sum()
                    });
                    if wheel != 0.0 {
                        edit.scroll = Some((view.entity, wheel.signum() as f64));
                    }
                }
                if response.dragged_by(egui::PointerButton::Secondary) {
                    let d = response.drag_delta();
                    let per_pixel = window.width / 200.0;
                    edit.window = Some(WindowLevel {
                        width: (window.width + d.x as f64 * per_pixel).max(1.0),
                        level: window.level - d.y as f64 * per_pixel,
                    });
                }
            });
        }
    });
}

/// What the 2D views show under the pointer: the LPS point, the volume's value there and the
/// dose, when one is shown.
fn pointer_values(
    volume: Option<&medxr_volume::Volume>,
    dose: Option<&crate::desktop::dose::DoseScene>,
    lps: DVec3,
) -> String {
    let mut text = format!("({:.1}, {:.1}, {:.1}) mm LPS", lps.x, lps.y, lps.z);
    if let Some(v) = volume.and_then(|v| v.sample_lps(lps).map(|x| (x, v.modality.unit()))) {
        text += &format!("  {:.1} {}", v.0, v.1);
    }
    if let Some(gy) = crate::desktop::dose::dose_at(dose, lps) {
        text += &format!("  dose {gy:.2} Gy");
    }
    text
}

/// Mode, transfer function, iso value, shading and gradients of the 3D rendering.
fn rendering_controls(
    ui: &mut egui::Ui,
    style: &mut VolumeStyle,
    volume: &medxr_volume::Volume,
    textures: Option<&VolumeTextures>,
    summary: &VolumeSummary,
) {
    let stats = &summary.stats;
    ui.horizontal_wrapped(|ui| {
        ui.selectable_value(&mut style.mode, None, "slices");
        for mode in Mode::ALL {
            ui.selectable_value(&mut style.mode, Some(mode), mode.name());
        }
    });
    ui.checkbox(&mut style.slices_in_3d, "slice planes in 3D");
    let Some(mode) = style.mode else { return };
    ui.collapsing("Crop box and clip planes", |ui| {
        for (axis, name) in ["i (columns)", "j (rows)", "k (slices)"].iter().enumerate() {
            ui.horizontal(|ui| {
                let (mut lo, mut hi) = (style.crop[0][axis], style.crop[1][axis]);
                ui.add(
                    egui::DragValue::new(&mut lo)
                        .range(0.0..=hi)
                        .speed(0.005)
                        .fixed_decimals(2),
                );
                ui.add(
                    egui::DragValue::new(&mut hi)
                        .range(lo..=1.0)
                        .speed(0.005)
                        .fixed_decimals(2),
                );
                ui.label(*name);
                style.crop[0][axis] = lo;
                style.crop[1][axis] = hi;
            });
        }
        // A plane through the volume's centre per patient axis, keeping the chosen side.
        let centre = volume.geometry.center_lps();
        for (normal, keep) in [
            (DVec3::X, "keep left of centre"),
            (-DVec3::X, "keep right of centre"),
            (DVec3::Y, "keep posterior of centre"),
            (DVec3::Z, "keep superior of centre"),
        ] {
            let plane = medxr_rendering::ClipPlane {
                normal,
                offset_mm: normal.dot(centre),
            };
            let mut on = style.clip_planes.contains(&plane);
            if ui.checkbox(&mut on, keep).changed() {
                style.clip_planes.retain(|p| *p != plane);
                if on {
                    style.clip_planes.push(plane);
                }
            }
        }
    });
    match mode {
        Mode::Dvr => {
            let current = style.preset_for(volume, stats);
            ui.horizontal_wrapped(|ui| {
                for preset in Preset::ALL {
                    if ui
                        .selectable_label(
                            style.transfer.is_none() && current == preset,
                            preset.name(),
                        )
                        .clicked()
                    {
                        style.preset = Some(preset);
                        style.transfer = None;
                    }
                }
            });
            let window = (stats.min, stats.max);
            let mut tf = style
                .transfer
                .clone()
                .unwrap_or_else(|| current.transfer_function(window));
            if transfer_function_editor(ui, &mut tf, &summary.bins, window) {
                style.transfer = Some(tf);
            }
        }
        Mode::Iso => {
            ui.add(
                egui::Slider::new(&mut style.iso_hu, stats.min..=stats.max)
                    .text(format!("iso ({})", volume.modality.unit())),
            );
        }
        Mode::Mip | Mode::MinIp | Mode::Average => {
            ui.small("Grey levels follow the window / level below.");
            return;
        }
        // DRRs are drawn from the beam's source (Radiotherapy section), not in the 3D view.
        Mode::Drr => return,
    }
    ui.checkbox(&mut style.shading, "Phong shading");
    if !style.shading {
        return;
    }
    ui.horizontal_wrapped(|ui| {
        for op in GradientOperator::ALL {
            ui.selectable_value(&mut style.gradient, op, op.name())
                .on_hover_text(format!("{} samples per shaded step", op.samples()));
        }
    });
    let (intensity, gradients) = textures.map_or((0, 0), VolumeTextures::memory);
    let mib = |bytes: usize| bytes as f64 / (1 << 20) as f64;
    ui.checkbox(&mut style.precomputed_gradients, "pre-computed gradients");
    ui.small(format!(
        "GPU memory: volume {:.0} MiB; gradients on the fly: no more ({} samples a step), pre-computed: {:.0} MiB more (1 sample).",
        mib(intensity),
        style.gradient.samples(),
        mib(gradients)
    ));
}

/// The shown volume's value statistics and histogram, computed once while it is shown.
pub struct VolumeSummary {
    volume: Arc<medxr_volume::Volume>,
    stats: medxr_volume::ValueStats,
    bins: Vec<u32>,
}

impl VolumeSummary {
    fn of(volume: &Arc<medxr_volume::Volume>, stats: medxr_volume::ValueStats) -> Self {
        Self {
            volume: volume.clone(),
            bins: value_histogram(volume, &stats),
            stats,
        }
    }
}

const HISTOGRAM_BINS: usize = 256;

/// Counts of physical values in equal bins over the volume's range (from about a million voxels).
fn value_histogram(volume: &medxr_volume::Volume, stats: &medxr_volume::ValueStats) -> Vec<u32> {
    let span = (stats.max - stats.min).max(f64::EPSILON);
    let n = volume.voxels.len();
    let mut bins = vec![0u32; HISTOGRAM_BINS];
    for i in (0..n).step_by((n / 1_000_000).max(1)) {
        let v = volume.rescale.apply(volume.voxels.stored(i));
        bins[(((v - stats.min) / span) * HISTOGRAM_BINS as f64).min(HISTOGRAM_BINS as f64 - 1.0)
            as usize] += 1;
    }
    bins
}

/// Control points over the histogram (log counts): drag a point to move it (value across,
/// opacity up), double-click to add one, right-click to remove one; the selected point's colour
/// is edited below. Returns whether anything changed.
fn transfer_function_editor(
    ui: &mut egui::Ui,
    tf: &mut medxr_rendering::TransferFunction,
    histogram: &[u32],
    range: (f64, f64),
) -> bool {
    use egui::{Color32, Pos2, Sense, Stroke, pos2, vec2};
    let selected_id = ui.id().with("tf-selected");
    let mut selected: Option<usize> = ui
        .data(|d| d.get_temp(selected_id))
        .filter(|&s: &usize| s < tf.points.len());
    let (response, painter) =
        ui.allocate_painter(vec2(ui.available_width(), 120.0), Sense::click_and_drag());
    let rect = response.rect;
    painter.rect_filled(rect, 2.0, Color32::from_gray(28));
    // Opacities are per millimetre; 0.5/mm already looks solid, so the axis tops out at 1.
    let span = (range.1 - range.0).max(f64::EPSILON);
    let to_screen = |value: f64, opacity: f32| {
        pos2(
            rect.left() + ((value - range.0) / span) as f32 * rect.width(),
            rect.bottom() - opacity.clamp(0.0, 1.0) * rect.height(),
        )
    };
    let from_screen = |p: Pos2| {
        (
            range.0 + ((p.x - rect.left()) / rect.width()).clamp(0.0, 1.0) as f64 * span,
            ((rect.bottom() - p.y) / rect.height()).clamp(0.0, 1.0),
        )
    };
    let peak = histogram
        .iter()
        .map(|&c| (c as f32 + 1.0).ln())
        .fold(0.0, f32::max)
        .max(1.0);
    let bar = rect.width() / histogram.len().max(1) as f32;
    for (n, &count) in histogram.iter().enumerate() {
        let h = (count as f32 + 1.0).ln() / peak * rect.height();
        let x = rect.left() + n as f32 * bar;
        painter.rect_filled(
            egui::Rect::from_min_max(pos2(x, rect.bottom() - h), pos2(x + bar, rect.bottom())),
            0.0,
            Color32::from_gray(70),
        );
    }
    let points: Vec<Pos2> = tf
        .points
        .iter()
        .map(|p| to_screen(p.value, p.opacity))
        .collect();
    painter.add(egui::Shape::line(
        points.clone(),
        Stroke::new(1.5, Color32::from_gray(220)),
    ));
    let color32 = |c: [f32; 3]| {
        Color32::from_rgb(
            (c[0] * 255.0) as u8,
            (c[1] * 255.0) as u8,
            (c[2] * 255.0) as u8,
        )
    };
    for (n, (p, point)) in points.iter().zip(&tf.points).enumerate() {
        let ring = if selected == Some(n) {
            Color32::YELLOW
        } else {
            Color32::WHITE
        };
        painter.circle(*p, 5.0, color32(point.color), Stroke::new(1.5, ring));
    }
    let nearest = |at: Pos2| {
        points
            .iter()
            .enumerate()
            .map(|(n, p)| (n, p.distance(at)))
            .filter(|&(_, d)| d < 10.0)
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(n, _)| n)
    };
    let mut changed = false;
    if let Some(at) = response.interact_pointer_pos() {
        if response.drag_started() || response.clicked() {
            selected = nearest(at);
        }
        if response.dragged()
            && let Some(n) = selected
        {
            let (value, opacity) = from_screen(at);
            tf.points[n].value = value;
            tf.points[n].opacity = opacity;
            changed = true;
        }
        if response.double_clicked() && nearest(at).is_none() {
            let (value, opacity) = from_screen(at);
            let color = tf.evaluate(value);
            let srgb = |c: f32| medxr_rendering::transfer::linear_to_srgb(c);
            tf.points.push(medxr_rendering::ControlPoint {
                value,
                color: [srgb(color[0]), srgb(color[1]), srgb(color[2])],
                opacity,
            });
            changed = true;
        }
        if response.secondary_clicked()
            && tf.points.len() > 1
            && let Some(n) = nearest(at)
        {
            tf.points.remove(n);
            selected = None;
            changed = true;
        }
    }
    if changed {
        // Keep the points ordered by value, and the selection on the point being dragged.
        let held = selected.map(|n| tf.points[n]);
        tf.points.sort_by(|a, b| a.value.total_cmp(&b.value));
        selected = held.and_then(|h| tf.points.iter().position(|p| *p == h));
    }
    if let Some(n) = selected {
        ui.horizontal(|ui| {
            let point = &mut tf.points[n];
            changed |= ui.color_edit_button_rgb(&mut point.color).changed();
            ui.label(format!(
                "{:.0} · opacity {:.3}/mm",
                point.value, point.opacity
            ));
        });
    }
    ui.data_mut(|d| match selected {
        Some(n) => {
            d.insert_temp(selected_id, n);
        }
        None => d.remove::<usize>(selected_id),
    });
    changed
}

/// Extract isosurfaces (on a background task), list them with their size, visibility and export.
#[allow(clippy::too_many_arguments)]
fn surface_controls(
    ui: &mut egui::Ui,
    commands: &mut Commands,
    volume: &Arc<medxr_volume::Volume>,
    stats: &medxr_volume::ValueStats,
    parents: &Query<Entity, With<PatientVolume>>,
    surfaces: &mut SurfaceRows,
    iso: &mut Option<f64>,
    materials: &mut Assets<StandardMaterial>,
) {
    // Bone for CT values, the middle of the range otherwise.
    let value = iso.get_or_insert(if crate::scene::is_ct(volume, stats) {
        300.0
    } else {
        (stats.min + stats.max) * 0.5
    });
    ui.horizontal(|ui| {
        ui.add(
            egui::DragValue::new(value)
                .range(stats.min..=stats.max)
                .speed(5.0)
                .suffix(format!(" {}", volume.modality.unit())),
        );
        if ui
            .button("extract surface")
            .on_hover_text("marching cubes, then 10 Taubin iterations")
            .clicked()
        {
            for parent in parents {
                let request = SurfaceRequest {
                    iso: *value,
                    taubin: 10,
                    color: Color::srgb(0.9, 0.85, 0.75),
                };
                commands.spawn((request, Name::new("surface"), ChildOf(parent)));
            }
        }
    });
    for (entity, request, surface, task, mut visibility, material) in surfaces.iter_mut() {
        ui.horizontal(|ui| {
            let mut shown = *visibility != Visibility::Hidden;
            let label = match surface {
                Some(s) => format!(
                    "{} {}: {} triangles",
                    request.iso,
                    volume.modality.unit(),
                    s.0.triangles.len()
                ),
                None => format!("{} {}: extracting", request.iso, volume.modality.unit()),
            };
            if ui.checkbox(&mut shown, label).changed() {
                *visibility = if shown {
                    Visibility::Inherited
                } else {
                    Visibility::Hidden
                };
            }
            if let Some(task) = task {
                let (done, total) = task.progress.get();
                let stage = if done == 0 {
                    "marching cubes".to_string()
                } else {
                    format!("smoothing {}/{}", done - 1, total - 1)
                };
                ui.add(
                    egui::ProgressBar::new(done as f32 / total.max(1) as f32)
                        .desired_width(120.0)
                        .text(stage),
                );
            }
            // Colour and opacity change the material, not the request (that would re-extract).
            if let Some(mut m) = material.and_then(|m| materials.get_mut(&m.0)) {
                let c = m.base_color.to_srgba();
                let (mut rgb, mut alpha) = ([c.red, c.green, c.blue], c.alpha);
                let recoloured = ui.color_edit_button_rgb(&mut rgb).changed();
                let faded = ui
                    .add(
                        egui::DragValue::new(&mut alpha)
                            .range(0.05..=1.0)
                            .speed(0.01)
                            .prefix("opacity "),
                    )
                    .changed();
                if recoloured || faded {
                    m.base_color = Color::srgba(rgb[0], rgb[1], rgb[2], alpha);
                    m.alpha_mode = if alpha < 1.0 {
                        AlphaMode::Blend
                    } else {
                        AlphaMode::Opaque
                    };
                }
            }
            if let Some(s) = surface
                && ui
                    .button("export STL")
                    .on_hover_text("to the working folder, LPS mm")
                    .clicked()
            {
                let path = std::path::PathBuf::from(format!("surface-{}.stl", request.iso));
                match medxr_mesh::export::write(&s.0, &path, medxr_mesh::export::Format::Stl, false)
                {
                    Ok(()) => info!("wrote {}", path.display()),
                    Err(e) => error!("{e}"),
                }
            }
            if ui.button("remove").clicked() {
                commands.entity(entity).despawn();
            }
        });
    }
}
