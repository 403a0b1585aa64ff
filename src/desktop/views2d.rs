//! The row of 2D views under the 3D view: one per slice plane, the crosshair, the wheel, window
//! and level by right drag, and the segmentation brush where one is active.

use crate::desktop::dose::DoseScene;
use crate::desktop::segment::{BrushTool, Dab, SegmentTools, apply_dabs};
use crate::scene::ShownVolume;
use bevy::prelude::*;
use bevy_egui::{EguiContexts, EguiTextureHandle, egui};
use glam::DVec3;
use medxr_rehearsal::trajectory::PathOnPlane;
use medxr_segmentation::plugin::SegmentEditor;
use medxr_slicing::plugin::{SliceCursor, SliceRender, SliceView, SliceWindow, outline_color};
use medxr_slicing::{Orientation, SlicePlane, WindowLevel, position_range_along, spacing_along};

/// How the window shares the 3D view and the 2D views, as Slicer's layouts do.
#[derive(Resource, Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum ViewLayout {
    /// The 3D view over a row of every 2D view.
    #[default]
    ThreeDAndRow,
    ThreeDOnly,
    /// One 2D view filling the window.
    OneSlice(Orientation),
    /// The 3D view and the axial view over the coronal and sagittal views.
    Grid,
}

impl ViewLayout {
    pub const ALL: [ViewLayout; 6] = [
        Self::ThreeDAndRow,
        Self::ThreeDOnly,
        Self::OneSlice(Orientation::Axial),
        Self::OneSlice(Orientation::Coronal),
        Self::OneSlice(Orientation::Sagittal),
        Self::Grid,
    ];

    /// The name in the View menu and in the settings.
    pub fn name(self) -> &'static str {
        match self {
            Self::ThreeDAndRow => "3D and three slices",
            Self::ThreeDOnly => "3D only",
            Self::OneSlice(Orientation::Axial) => "axial only",
            Self::OneSlice(Orientation::Coronal) => "coronal only",
            Self::OneSlice(Orientation::Sagittal) => "sagittal only",
            Self::Grid => "2x2",
        }
    }

    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|l| l.name() == name)
    }
}

/// The 2D views in what the side panel left of `root`, as the layout places them: a row at the
/// bottom as tall as the window allows, one view over the whole area, or three quarters of a
/// 2x2 grid. Their edits move the planes, the crosshair and window/level, and paint.
#[allow(clippy::too_many_arguments)]
pub fn view_row(
    InMut(root): InMut<egui::Ui>,
    layout: Res<ViewLayout>,
    mut contexts: EguiContexts,
    shown: Res<ShownVolume>,
    mut window_level: ResMut<SliceWindow>,
    mut slices: Query<(Entity, &mut SliceView, Option<&SliceRender>)>,
    mut cursor: ResMut<SliceCursor>,
    editor: Option<ResMut<SegmentEditor>>,
    tools: Option<ResMut<SegmentTools>>,
    dose_scene: Option<Res<DoseScene>>,
    rehearsal: Option<Res<crate::scene::rehearsal::Rehearsal>>,
) {
    let Some(volume) = shown.0.as_ref().map(|s| s.volume.clone()) else {
        return;
    };
    if *layout == ViewLayout::ThreeDOnly {
        return;
    }
    // The 2D views show the same textures the 3D slices use.
    let views: Vec<SliceView2d> = slices
        .iter()
        .filter_map(|(entity, view, render)| {
            let render = render?;
            let plane = render.image.plane.clone();
            let implant = rehearsal
                .as_ref()
                .and_then(|r| r.implant.as_ref())
                .map(|i| {
                    medxr_rehearsal::implant::section(
                        &i.model,
                        &i.pose,
                        plane.corners()[0],
                        view.normal(),
                    )
                })
                .unwrap_or_default();
            let paths = rehearsal
                .iter()
                .flat_map(|r| &r.paths)
                .map(|planned| {
                    let path = &planned.path;
                    let seen = path.on_plane(plane.corners()[0], view.normal(), PATH_BAND_MM);
                    (seen, path.diameter_mm / 2.0)
                })
                .collect();
            Some(SliceView2d {
                entity,
                orientation: view.orientation,
                normal: view.normal(),
                title: followed_title(rehearsal.as_deref(), view.normal())
                    .unwrap_or_else(|| format!("{} {:.1} mm", slice_title(view), view.position_mm)),
                position_mm: view.position_mm,
                plane,
                texture: contexts.add_image(EguiTextureHandle::Weak(render.texture().id())),
                implant,
                paths,
            })
        })
        .collect();
    if views.is_empty() {
        return;
    }
    let mut segmentation = editor.zip(tools);
    let brush = segmentation.as_ref().and_then(|(editor, tools)| {
        (tools.brush != BrushTool::Off && editor.active.is_some()).then_some(tools.brush_radius_mm)
    });
    let mut edit = ViewEdit::default();
    let probe = |lps: DVec3| pointer_values(&volume, dose_scene.as_deref(), lps);
    let first = |o: Orientation| -> Vec<SliceView2d> {
        views
            .iter()
            .find(|v| v.orientation == o)
            .cloned()
            .into_iter()
            .collect()
    };
    let level = window_level.0;
    match *layout {
        ViewLayout::ThreeDOnly => {}
        ViewLayout::ThreeDAndRow => {
            let row = egui::Id::new(VIEW_ROW);
            let window_height = root.max_rect().height();
            reset_row_on_resize(root.ctx(), row, window_height);
            // 20 to 60 % of the window whatever the views' shape (the row's content sets its
            // height, so a whole-body coronal would otherwise push the 3D view out, and a row
            // sized while the window was still small would stay small).
            egui::Panel::bottom(VIEW_ROW)
                .resizable(true)
                .default_size(DEFAULT_ROW_HEIGHT)
                .size_range(row_heights(window_height))
                .show(root, |ui| {
                    slice_views(ui, &views, level, brush, &mut edit, &probe)
                });
        }
        ViewLayout::OneSlice(orientation) => {
            let area = root.available_rect_before_wrap();
            egui::Panel::bottom("medxr-one-view")
                .resizable(false)
                .exact_size(area.height())
                .show(root, |ui| {
                    slice_views(ui, &first(orientation), level, brush, &mut edit, &probe)
                });
        }
        ViewLayout::Grid => {
            let area = root.available_rect_before_wrap();
            let lower = [first(Orientation::Coronal), first(Orientation::Sagittal)].concat();
            egui::Panel::bottom("medxr-grid-lower")
                .resizable(false)
                .exact_size(area.height() / 2.0)
                .show(root, |ui| {
                    slice_views(ui, &lower, level, brush, &mut edit, &probe)
                });
            egui::Panel::right("medxr-grid-upper")
                .resizable(false)
                .exact_size(area.width() / 2.0)
                .show(root, |ui| {
                    let axial = first(Orientation::Axial);
                    slice_views(ui, &axial, level, brush, &mut edit, &probe)
                });
        }
    }
    if let Some(w) = edit.window {
        window_level.0 = w;
    }
    if let Some((editor, tools)) = segmentation.as_mut()
        && (!edit.dabs.is_empty() || edit.stroke_ended)
    {
        apply_dabs(editor, tools, &edit.dabs, edit.stroke_ended, false);
    }
    for (entity, mut slice, _) in &mut slices {
        if let Some(point) = edit.crosshair {
            cursor.0 = Some(point);
            // Kept to the voxel centres, as the slider and the wheel keep it: a click on an
            // image's edge lies up to half a voxel beyond them, where a plane shows nothing.
            let (lo, hi) = position_range_along(&volume.geometry, slice.normal());
            let position = point.dot(slice.normal()).clamp(lo, hi);
            if (position - slice.position_mm).abs() > 1e-9 {
                slice.position_mm = position;
            }
        }
        if let Some((scrolled, steps)) = edit.scroll
            && scrolled == entity
        {
            let g = &volume.geometry;
            let step = spacing_along(g, slice.normal());
            let (lo, hi) = position_range_along(g, slice.normal());
            slice.position_mm = (slice.position_mm + steps * step).clamp(lo, hi);
        }
    }
}

/// A plane's name in the panel and over its 2D view.
pub fn slice_title(view: &SliceView) -> String {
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

/// A view following a path says so: across it at its depth, or along it (instead of its
/// orientation and position).
fn followed_title(
    rehearsal: Option<&crate::scene::rehearsal::Rehearsal>,
    normal: DVec3,
) -> Option<String> {
    let rehearsal = rehearsal?;
    let follow = rehearsal.follow?;
    let path = &rehearsal.paths.get(follow.path)?.path;
    let cos = normal.dot(path.direction()).abs();
    if cos > 0.999 {
        let depth = follow.depth_mm.clamp(0.0, path.length_mm());
        Some(format!("across {}, {depth:.1} mm deep", path.name))
    } else if cos < 0.001 {
        Some(format!("along {}", path.name))
    } else {
        None
    }
}

/// What a 2D view needs of its plane.
#[derive(Clone)]
struct SliceView2d {
    entity: Entity,
    orientation: Orientation,
    normal: DVec3,
    /// What the label above the view says.
    title: String,
    position_mm: f64,
    plane: SlicePlane,
    texture: egui::TextureId,
    /// Where the rehearsal's implant crosses the plane (LPS segments), for its outline.
    implant: Vec<[DVec3; 2]>,
    /// Each planned path as the plane shows it, with its radius (mm).
    paths: Vec<(PathOnPlane, f64)>,
}

/// A path shows in a 2D view where it runs within this distance of the plane.
const PATH_BAND_MM: f64 = 5.0;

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
    if views.is_empty() {
        return;
    }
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
                ui.label(&view.title);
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
                // The other planes cross this one along a line (a row or a column unless one
                // of them is oblique); the painter clips it to the image.
                let (m, own) = (view.normal, view.normal.dot(top_left));
                for other in views.iter().filter(|o| o.entity != view.entity) {
                    let (n, theirs) = (other.normal, other.position_mm);
                    let d = m.cross(n);
                    if d.length_squared() < 1e-6 {
                        continue;
                    }
                    let through = (own * n.cross(d) + theirs * d.cross(m)) / d.length_squared();
                    let reach = d.normalize() * (plane.width_mm + plane.height_mm);
                    painter.line_segment(
                        [to_screen(through - reach), to_screen(through + reach)],
                        egui::Stroke::new(1.0, egui_color(outline_color(other.orientation))),
                    );
                }
                // The implant's outline, in the orange of its handle.
                let implant_stroke = egui::Stroke::new(1.5, egui::Color32::from_rgb(255, 140, 30));
                for [p, q] in &view.implant {
                    painter.line_segment([to_screen(*p), to_screen(*q)], implant_stroke);
                }
                // Planned paths in the green of their 3D lines: the stretch near the plane, and
                // where one crosses it a circle of its diameter (at least a few pixels).
                let path_colour = egui::Color32::from_rgb(77, 230, 102);
                for (seen, radius) in &view.paths {
                    if let Some([p, q]) = seen.near {
                        painter.line_segment(
                            [to_screen(p), to_screen(q)],
                            egui::Stroke::new(1.5, path_colour),
                        );
                    }
                    if let Some(at) = seen.crossing {
                        let pixels = (radius / plane.width_mm) as f32 * rect.width();
                        painter.circle_stroke(
                            to_screen(at),
                            pixels.max(4.0),
                            egui::Stroke::new(1.5, path_colour),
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
fn pointer_values(volume: &medxr_volume::Volume, dose: Option<&DoseScene>, lps: DVec3) -> String {
    let mut text = format!("({:.1}, {:.1}, {:.1}) mm LPS", lps.x, lps.y, lps.z);
    if let Some(value) = volume.sample_lps(lps) {
        text += &format!("  {value:.1} {}", volume.modality.unit());
    }
    if let Some(gy) = crate::desktop::dose::dose_at(dose, lps) {
        text += &format!("  dose {gy:.2} Gy");
    }
    text
}
