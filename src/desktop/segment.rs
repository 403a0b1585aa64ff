//! The Segmentation section of the panel (3D Slicer's Segment Editor, in short): the segment
//! table, the tools acting on the selected segment, undo/redo, measurements and saving. Brushes
//! paint in the 2D views (see `views2d::view_row`) and, as a sphere, in the 3D view.

use crate::desktop::sections::{AddPanelSection, place};
use crate::scene::{ShownVolume, VolumeStyle};
use bevy::prelude::*;
use bevy_egui::egui;
use bevy_egui::input::egui_wants_any_pointer_input;
use glam::DVec3;
use medxr_segmentation::grow::{Accept, region_grow};
use medxr_segmentation::measure::{SegmentStats, segment_stats};
use medxr_segmentation::plugin::SegmentEditor;
use medxr_segmentation::{
    Connectivity, EditSummary, IndexBox, Overwrite, brush, components, interpolate, io, morphology,
    threshold,
};
use medxr_slicing::plugin::SliceCursor;
use medxr_volume::Volume;

/// The Segmentation section, its tools' settings and the sphere brush in the 3D view.
pub struct SegmentationUiPlugin;

impl Plugin for SegmentationUiPlugin {
    fn build(&self, app: &mut App) {
        app.init_resource::<SegmentTools>()
            .add_systems(
                Update,
                paint_in_3d.run_if(not(egui_wants_any_pointer_input)),
            )
            .add_panel_section(place::SEGMENTATION, segmentation_section);
    }
}

fn segmentation_section(
    InMut(ui): InMut<egui::Ui>,
    shown: Res<ShownVolume>,
    style: Res<VolumeStyle>,
    mut editor: ResMut<SegmentEditor>,
    mut tools: ResMut<SegmentTools>,
    cursor: Res<SliceCursor>,
    mut stats: Local<Option<((u64, u8), SegmentStats)>>,
) {
    let Some(shown) = &shown.0 else { return };
    let volume = &shown.volume;
    ui.separator();
    egui::CollapsingHeader::new(egui::RichText::new("Segmentation").strong())
        .default_open(true)
        .show(ui, |ui| {
            tools.grow_bounds = crop_bounds(volume.geometry.size, style.crop);
            segment_controls(ui, &mut editor, &mut tools, volume, cursor.0, &mut stats);
        });
}

/// What the brush does in the 2D views.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum BrushTool {
    /// Clicks move the crosshair (no painting).
    #[default]
    Off,
    /// A disc on the view's plane.
    Paint,
    Erase,
    /// A ball centred where the pointer is (Slicer's sphere brush).
    Sphere,
}

/// Settings of the segmentation tools, kept between frames.
#[derive(Resource, Clone, Debug)]
pub struct SegmentTools {
    pub brush: BrushTool,
    pub brush_radius_mm: f64,
    pub threshold: (f64, f64),
    /// Grow within `threshold` when `None`, else within this tolerance of the seed's value.
    pub tolerance: Option<f64>,
    pub connectivity: Connectivity,
    pub radius_mm: f64,
    pub min_island_voxels: usize,
    pub overwrite: Overwrite,
    /// Axis (0 = i, 1 = j, 2 = k) to fill between painted slices along.
    pub interpolation_axis: usize,
    pub save_path: String,
    /// Growing stays inside this box (the rendering's crop box, when it crops).
    pub grow_bounds: Option<IndexBox>,
    /// Where the open stroke's last dab was, so a fast drag paints a continuous line.
    pub last_dab: Option<DVec3>,
}

impl Default for SegmentTools {
    fn default() -> Self {
        Self {
            brush: BrushTool::Off,
            brush_radius_mm: 5.0,
            threshold: (-100.0, 3071.0),
            tolerance: None,
            connectivity: Connectivity::Six,
            radius_mm: 2.0,
            min_island_voxels: 100,
            overwrite: Overwrite::Others,
            interpolation_axis: 2,
            save_path: "segmentation.seg.nrrd".into(),
            grow_bounds: None,
            last_dab: None,
        }
    }
}

/// A brush dab asked for by a 2D view: where, on which plane, and whether the stroke ends.
#[derive(Clone, Copy, Debug)]
pub struct Dab {
    pub center: DVec3,
    pub normal: DVec3,
}

/// What the panel asked for this frame.
enum Op {
    Add,
    Remove(u8),
    Threshold,
    Otsu,
    Grow(DVec3),
    KeepLargest,
    KeepAt(DVec3),
    RemoveSmall,
    Morphology(&'static str),
    FillHoles,
    Boolean(&'static str, u8),
    Interpolate,
    Undo,
    Redo,
    SaveSeg,
    SaveNifti,
}

/// Paint the dabs of this frame with the selected segment, filling in dabs a quarter of the
/// radius apart along the way from the previous one; `stroke_ended` closes the stroke. `ball`
/// paints balls whatever the tool (the 3D pointer's brush).
pub fn apply_dabs(
    editor: &mut SegmentEditor,
    tools: &mut SegmentTools,
    dabs: &[Dab],
    stroke_ended: bool,
    ball: bool,
) {
    let (Some(value), Some(map)) = (editor.active, editor.map.as_mut()) else {
        return;
    };
    let mut summary = EditSummary::default();
    let step = (tools.brush_radius_mm * 0.25).max(0.1);
    let mut along = Vec::new();
    for dab in dabs {
        let from = tools.last_dab.unwrap_or(dab.center);
        let n = ((dab.center - from).length() / step).ceil().max(1.0) as usize;
        along.extend((1..=n).map(|s| Dab {
            center: from.lerp(dab.center, s as f64 / n as f64),
            normal: dab.normal,
        }));
        tools.last_dab = Some(dab.center);
    }
    if stroke_ended {
        tools.last_dab = None;
    }
    for dab in &along {
        map.begin_stroke();
        let cells = if ball || tools.brush == BrushTool::Sphere {
            brush::sphere(&map.geometry, dab.center, tools.brush_radius_mm)
        } else {
            brush::disc(&map.geometry, dab.center, dab.normal, tools.brush_radius_mm)
        };
        let s = match tools.brush {
            BrushTool::Erase => map.erase(value, &cells, "erase"),
            _ => map.paint(value, &cells, tools.overwrite, "paint"),
        };
        summary.touched.extend(s.touched);
    }
    if stroke_ended {
        let what = if tools.brush == BrushTool::Erase {
            "erase"
        } else {
            "paint"
        };
        let s = map.end_stroke(what);
        summary.touched.extend(s.touched);
    }
    summary.touched.sort_unstable();
    summary.touched.dedup();
    if !summary.touched.is_empty() || !along.is_empty() {
        editor.changed(&summary);
    }
}

/// Ctrl + left drag in the 3D view: the pointer's ray lands on the first tissue in the
/// intensity range; the sphere brush (or the eraser) paints there. With the brush off, a Ctrl +
/// click there moves the crosshair and every slice through that point, e.g. to seed growing.
#[allow(clippy::too_many_arguments)]
pub fn paint_in_3d(
    buttons: Res<ButtonInput<MouseButton>>,
    keys: Res<ButtonInput<KeyCode>>,
    window: Single<&Window, With<bevy::window::PrimaryWindow>>,
    cameras: Query<(&Camera, &GlobalTransform)>,
    volumes: Query<&GlobalTransform, With<medxr_volume::plugin::PatientVolume>>,
    mut editor: ResMut<SegmentEditor>,
    mut tools: ResMut<SegmentTools>,
    mut cursor: ResMut<medxr_slicing::plugin::SliceCursor>,
    mut slices: Query<&mut medxr_slicing::plugin::SliceView>,
) {
    let ctrl = keys.any_pressed([KeyCode::ControlLeft, KeyCode::ControlRight]);
    if buttons.just_released(MouseButton::Left) && tools.last_dab.is_some() {
        apply_dabs(&mut editor, &mut tools, &[], true, true);
    }
    // A quick click can press and release within one frame.
    let left = buttons.pressed(MouseButton::Left) || buttons.just_pressed(MouseButton::Left);
    let (Some(pointer), true, true) = (window.cursor_position(), ctrl, left) else {
        return;
    };
    let Some(reference) = editor.reference.clone() else {
        return;
    };
    let Ok(volume) = volumes.single() else { return };
    for (camera, camera_transform) in &cameras {
        let Some((origin, direction)) =
            crate::scene::camera::pointer_ray_lps(camera, camera_transform, volume, pointer)
        else {
            continue;
        };
        let (lo, hi) = tools.threshold;
        let Some(hit) =
            medxr_segmentation::brush::pick_in_range(&reference, origin, direction, lo, hi)
        else {
            continue;
        };
        if tools.brush == BrushTool::Off {
            if buttons.just_pressed(MouseButton::Left) {
                cursor.0 = Some(hit);
                for mut slice in &mut slices {
                    slice.position_mm = hit.dot(slice.normal());
                }
            }
        } else {
            apply_dabs(
                &mut editor,
                &mut tools,
                &[Dab {
                    center: hit,
                    normal: direction.normalize(),
                }],
                false,
                true,
            );
        }
    }
}

/// The voxel box a crop box (fractions of the extent along i, j, k) keeps; `None` for the
/// whole grid.
pub fn crop_bounds(size: [usize; 3], crop: [DVec3; 2]) -> Option<IndexBox> {
    if crop == [DVec3::ZERO, DVec3::ONE] {
        return None;
    }
    let at = |f: f64, a: usize| ((f.clamp(0.0, 1.0) * (size[a] - 1) as f64).round()) as usize;
    Some(IndexBox {
        min: [0, 1, 2].map(|a| at(crop[0][a], a)),
        max: [0, 1, 2].map(|a| at(crop[1][a], a)),
    })
}

/// The Segmentation section. `cursor` is the crosshair point (the seed for growing).
fn segment_controls(
    ui: &mut egui::Ui,
    editor: &mut SegmentEditor,
    tools: &mut SegmentTools,
    volume: &Volume,
    cursor: Option<DVec3>,
    stats_cache: &mut Option<((u64, u8), SegmentStats)>,
) {
    let Some(map) = editor.map.as_ref() else {
        return;
    };
    let mut op = None;
    let mut restyle = None;
    let mut active = editor.active;
    for s in map.segments() {
        ui.horizontal(|ui| {
            ui.radio_value(&mut active, Some(s.value), "");
            let mut color = s.color;
            let mut name = s.name.clone();
            let color_changed = ui.color_edit_button_rgb(&mut color).changed();
            let name_changed = ui
                .add(egui::TextEdit::singleline(&mut name).desired_width(110.0))
                .lost_focus()
                && name != s.name;
            if color_changed || name_changed {
                restyle = Some((s.value, name, color));
            }
            let mut visible = !editor.hidden.contains(&s.value);
            if ui
                .checkbox(&mut visible, "")
                .on_hover_text("show on slices and in 3D")
                .changed()
            {
                restyle = restyle.take().or(Some((s.value, s.name.clone(), s.color)));
                if visible {
                    editor.hidden.retain(|v| *v != s.value);
                } else {
                    editor.hidden.push(s.value);
                }
            }
            if ui
                .small_button("x")
                .on_hover_text("remove the segment")
                .clicked()
            {
                op = Some(Op::Remove(s.value));
            }
        });
    }
    editor.active = active;
    ui.horizontal(|ui| {
        if ui.button("add segment").clicked() {
            op = Some(Op::Add);
        }
        let undo = map.undo_name().map(|n| format!("undo {n}"));
        if ui
            .add_enabled(undo.is_some(), egui::Button::new("undo"))
            .on_hover_text(undo.unwrap_or_default())
            .clicked()
        {
            op = Some(Op::Undo);
        }
        let redo = map.redo_name().map(|n| format!("redo {n}"));
        if ui
            .add_enabled(redo.is_some(), egui::Button::new("redo"))
            .on_hover_text(redo.unwrap_or_default())
            .clicked()
        {
            op = Some(Op::Redo);
        }
    });
    if ui.input(|i| i.modifiers.command && i.key_pressed(egui::Key::Z)) {
        op = Some(if ui.input(|i| i.modifiers.shift) {
            Op::Redo
        } else {
            Op::Undo
        });
    }
    let mut surfaces = editor.surfaces;
    let surfaces_toggled = ui
        .checkbox(&mut surfaces, "surfaces in 3D")
        .on_hover_text("each segment's surface, refreshed after every edit")
        .changed();

    if let Some(value) = editor.active {
        let key = (editor.revision(), value);
        if stats_cache.as_ref().is_none_or(|(k, _)| *k != key) {
            *stats_cache = Some((key, segment_stats(map.labels(), value, volume)));
        }
        let (_, s) = stats_cache.as_ref().expect("just filled");
        let unit = volume.modality.unit();
        ui.label(format!("{} voxels, {:.2} ml", s.voxels, s.volume_ml));
        if s.voxels > 0 {
            ui.label(format!(
                "{unit} mean {:.1}, min {:.1}, max {:.1}",
                s.mean, s.min, s.max
            ));
            if let Some((lo, hi)) = s.bounds_lps {
                ui.small(format!(
                    "LPS ({:.1}, {:.1}, {:.1}) to ({:.1}, {:.1}, {:.1}) mm",
                    lo.x, lo.y, lo.z, hi.x, hi.y, hi.z
                ));
            }
        }

        ui.label("Brush (left drag in a 2D view)");
        ui.horizontal(|ui| {
            for (tool, name) in [
                (BrushTool::Off, "off"),
                (BrushTool::Paint, "paint"),
                (BrushTool::Erase, "erase"),
                (BrushTool::Sphere, "sphere"),
            ] {
                ui.selectable_value(&mut tools.brush, tool, name);
            }
        });
        ui.add(
            egui::Slider::new(&mut tools.brush_radius_mm, 0.5..=50.0)
                .logarithmic(true)
                .text("radius mm"),
        );
        ui.horizontal(|ui| {
            ui.label("edits take voxels from");
            ui.selectable_value(&mut tools.overwrite, Overwrite::Others, "other segments");
            ui.selectable_value(
                &mut tools.overwrite,
                Overwrite::BackgroundOnly,
                "background only",
            );
        });

        ui.label(format!("Intensity range ({unit})"));
        ui.horizontal(|ui| {
            ui.add(egui::DragValue::new(&mut tools.threshold.0).speed(5.0));
            ui.add(egui::DragValue::new(&mut tools.threshold.1).speed(5.0));
            if ui
                .button("Otsu")
                .on_hover_text("Otsu's threshold to the maximum")
                .clicked()
            {
                op = Some(Op::Otsu);
            }
            if ui
                .button("threshold")
                .on_hover_text("the segment becomes the voxels in the range")
                .clicked()
            {
                op = Some(Op::Threshold);
            }
        });
        ui.horizontal(|ui| {
            let mut wand = tools.tolerance.is_some();
            if ui
                .checkbox(&mut wand, "magic wand ±")
                .on_hover_text("grow within a tolerance of the seed's value, not the range")
                .changed()
            {
                tools.tolerance = wand.then_some(100.0);
            }
            if let Some(t) = tools.tolerance.as_mut() {
                ui.add(egui::DragValue::new(t).range(0.0..=5000.0).speed(2.0));
            }
            ui.selectable_value(&mut tools.connectivity, Connectivity::Six, "6");
            ui.selectable_value(&mut tools.connectivity, Connectivity::TwentySix, "26");
        });
        ui.add_enabled_ui(cursor.is_some(), |ui| {
            ui.horizontal(|ui| {
                if ui
                    .button("grow from crosshair")
                    .on_hover_text("click a 2D view, or Ctrl+click the 3D view, to place the seed; stays in the crop box")
                    .clicked()
                {
                    op = cursor.map(Op::Grow);
                }
                if ui.button("keep island at crosshair").clicked() {
                    op = cursor.map(Op::KeepAt);
                }
            });
        });
        ui.horizontal(|ui| {
            if ui.button("keep largest island").clicked() {
                op = Some(Op::KeepLargest);
            }
            if ui.button("drop islands <").clicked() {
                op = Some(Op::RemoveSmall);
            }
            ui.add(
                egui::DragValue::new(&mut tools.min_island_voxels)
                    .range(1..=1_000_000)
                    .suffix(" voxels"),
            );
        });
        ui.horizontal(|ui| {
            ui.add(
                egui::DragValue::new(&mut tools.radius_mm)
                    .range(0.1..=50.0)
                    .speed(0.1)
                    .suffix(" mm"),
            );
            for name in ["erode", "dilate", "open", "close"] {
                if ui.button(name).clicked() {
                    op = Some(Op::Morphology(name));
                }
            }
            if ui.button("fill holes").clicked() {
                op = Some(Op::FillHoles);
            }
        });
        let others: Vec<(u8, String)> = map
            .segments()
            .iter()
            .filter(|s| s.value != value)
            .map(|s| (s.value, s.name.clone()))
            .collect();
        if !others.is_empty() {
            ui.horizontal(|ui| {
                for name in ["union", "intersect", "subtract"] {
                    ui.menu_button(format!("{name} …"), |ui| {
                        for (other, other_name) in &others {
                            if ui.button(format!("{name} {other_name}")).clicked() {
                                op = Some(Op::Boolean(name, *other));
                            }
                        }
                    });
                }
            });
        }
        ui.horizontal(|ui| {
            if ui
                .button("fill between slices")
                .on_hover_text("interpolate the slices between painted ones")
                .clicked()
            {
                op = Some(Op::Interpolate);
            }
            for (axis, name) in [(0, "i"), (1, "j"), (2, "k")] {
                ui.selectable_value(&mut tools.interpolation_axis, axis, name);
            }
        });
    }
    ui.horizontal(|ui| {
        ui.add(egui::TextEdit::singleline(&mut tools.save_path).desired_width(150.0));
        if ui
            .button("save")
            .on_hover_text(".seg.nrrd keeps names and colours")
            .clicked()
        {
            op = Some(
                if tools.save_path.ends_with(".nii") || tools.save_path.ends_with(".nii.gz") {
                    Op::SaveNifti
                } else {
                    Op::SaveSeg
                },
            );
        }
    });
    if !editor.status.is_empty() {
        ui.small(&editor.status);
    }

    if surfaces_toggled {
        editor.surfaces = surfaces;
        editor.changed_all();
    }
    if let Some((value, name, color)) = restyle {
        let map = editor.map.as_mut().expect("map shown");
        map.set_segment_style(value, &name, color);
        editor.changed_all();
    }
    if let Some(op) = op {
        editor.status = match run(op, editor, tools, volume) {
            Ok(message) => message,
            Err(message) => message,
        };
    }
}

/// Carry out one operation on the selected segment.
fn run(
    op: Op,
    editor: &mut SegmentEditor,
    tools: &mut SegmentTools,
    volume: &Volume,
) -> Result<String, String> {
    let source = editor.source.clone();
    let map = editor.map.as_mut().ok_or("no segmentation")?;
    let g = map.geometry.clone();
    let seed_of = |p: DVec3| -> Result<[usize; 3], String> {
        g.nearest_voxel(p)
            .ok_or_else(|| "the crosshair is outside the volume".into())
    };
    let (active, overwrite) = (editor.active, tools.overwrite);
    let with_mask = |name: &str,
                     map: &mut medxr_segmentation::LabelMap,
                     f: &dyn Fn(&[bool]) -> Result<Vec<bool>, String>|
     -> Result<EditSummary, String> {
        let value = active.ok_or("select a segment first")?;
        let mask = f(&map.mask(value))?;
        Ok(map.set_mask(value, &mask, overwrite, name))
    };
    let summary = match op {
        Op::Add => {
            let n = map.segments().len() + 1;
            let name = (n..)
                .map(|n| format!("Segment_{n}"))
                .find(|name| map.segment_named(name).is_none())
                .expect("unbounded");
            let value = map.add_segment(&name, None)?;
            editor.active = Some(value);
            editor.changed_all();
            return Ok(format!("added {name}"));
        }
        Op::Remove(value) => {
            let summary = map.remove_segment(value);
            if editor.active == Some(value) {
                editor.active = map.segments().first().map(|s| s.value);
            }
            summary
        }
        Op::Otsu => {
            let t = threshold::otsu(volume).ok_or("the volume has a single value")?;
            tools.threshold = (t, volume.stats().max);
            return Ok(format!("Otsu's threshold: {t:.1}"));
        }
        Op::Threshold => {
            let (lo, hi) = tools.threshold;
            with_mask("threshold", map, &|_| {
                Ok(threshold::threshold(volume, lo, hi))
            })?
        }
        Op::Grow(at) => {
            let seed = seed_of(at)?;
            let accept = match tools.tolerance {
                Some(t) => Accept::Tolerance(t),
                None => Accept::Interval {
                    lo: tools.threshold.0,
                    hi: tools.threshold.1,
                },
            };
            let region = region_grow(
                volume,
                &[seed],
                accept,
                tools.connectivity,
                tools.grow_bounds,
            )?;
            with_mask("grow", map, &|m| {
                Ok(m.iter().zip(&region).map(|(a, b)| *a || *b).collect())
            })?
        }
        Op::KeepLargest => with_mask("keep largest island", map, &|m| {
            Ok(components::keep_largest(m, g.size, tools.connectivity))
        })?,
        Op::KeepAt(at) => {
            let [i, j, k] = seed_of(at)?;
            let n = g.linear_index(i, j, k);
            with_mask("keep island", map, &|m| {
                if m[n] {
                    Ok(components::keep_at(m, g.size, tools.connectivity, n))
                } else {
                    Err("the crosshair is not on the segment".into())
                }
            })?
        }
        Op::RemoveSmall => with_mask("drop small islands", map, &|m| {
            Ok(components::remove_small(
                m,
                g.size,
                tools.connectivity,
                tools.min_island_voxels,
            ))
        })?,
        Op::Morphology(name) => {
            let r = tools.radius_mm;
            with_mask(name, map, &|m| {
                Ok(match name {
                    "erode" => morphology::erode(m, g.size, g.spacing, r),
                    "dilate" => morphology::dilate(m, g.size, g.spacing, r),
                    "open" => morphology::open(m, g.size, g.spacing, r),
                    _ => morphology::close(m, g.size, g.spacing, r),
                })
            })?
        }
        Op::FillHoles => with_mask("fill holes", map, &|m| {
            Ok(morphology::fill_holes(m, g.size))
        })?,
        Op::Boolean(name, other) => {
            let b = map.mask(other);
            with_mask(name, map, &|a| {
                Ok(a.iter()
                    .zip(&b)
                    .map(|(&x, &y)| match name {
                        "union" => x || y,
                        "intersect" => x && y,
                        _ => x && !y,
                    })
                    .collect())
            })?
        }
        Op::Interpolate => {
            let axis = tools.interpolation_axis;
            with_mask("fill between slices", map, &|m| {
                Ok(interpolate::fill_between_slices(m, g.size, g.spacing, axis))
            })?
        }
        Op::Undo => map.undo().ok_or("nothing to undo")?,
        Op::Redo => map.redo().ok_or("nothing to redo")?,
        Op::SaveSeg | Op::SaveNifti => {
            let path = std::path::PathBuf::from(&tools.save_path);
            if let (Some(source), Ok(target)) = (&source, path.canonicalize())
                && source.canonicalize().is_ok_and(|s| s == target)
            {
                return Err(format!(
                    "{}: that is the file the segmentation came from; save under another name",
                    path.display()
                ));
            }
            match op {
                Op::SaveNifti => io::write_nifti(map, &path)?,
                _ => io::write_seg_nrrd(map, &path)?,
            }
            return Ok(format!("wrote {}", path.display()));
        }
    };
    let changed = summary.changed_voxels;
    editor.changed(&summary);
    Ok(format!("{changed} voxels changed"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_crop_box_bounds_growing_in_voxels() {
        assert_eq!(crop_bounds([11, 21, 5], [DVec3::ZERO, DVec3::ONE]), None);
        let b = crop_bounds(
            [11, 21, 5],
            [DVec3::new(0.2, 0.0, 0.5), DVec3::new(0.8, 0.5, 1.0)],
        )
        .unwrap();
        assert_eq!(
            b,
            IndexBox {
                min: [2, 0, 2],
                max: [8, 10, 4]
            }
        );
    }
}
