//! The panel's Rendering and Surfaces sections: mode, crop box and clip planes, transfer
//! function (with its editor over the histogram), shading and gradients; isosurfaces extracted
//! in the background, listed with colour, opacity and export.

use crate::desktop::sections::{AddPanelSection, place};
use crate::scene::{ShownVolume, VolumeStyle};
use bevy::prelude::*;
use bevy_egui::egui;
use glam::DVec3;
use medxr_mesh::plugin::{Surface, SurfaceRequest, SurfaceTask};
use medxr_rendering::plugin::VolumeTextures;
use medxr_rendering::{GradientOperator, Mode, Preset};
use medxr_slicing::plugin::SliceView;
use medxr_volume::plugin::PatientVolume;
use std::sync::Arc;

/// The Rendering and Surfaces sections of the side panel.
pub struct RenderingUiPlugin;

impl Plugin for RenderingUiPlugin {
    fn build(&self, app: &mut App) {
        app.add_panel_section(place::RENDERING, rendering_section)
            .add_panel_section(place::SURFACES, surfaces_section);
    }
}

fn rendering_section(
    InMut(ui): InMut<egui::Ui>,
    shown: Res<ShownVolume>,
    mut style: ResMut<VolumeStyle>,
    textures: Query<&VolumeTextures>,
    mut summary: Local<Option<VolumeSummary>>,
    mut loading: ResMut<crate::desktop::loading::Loading>,
) {
    let Some(shown) = &shown.0 else { return };
    ui.separator();
    ui.strong("Rendering");
    let volume = &shown.volume;
    if let Some(colour) = &volume.colour {
        colour_scalar_row(ui, colour, &mut loading);
    }
    if summary
        .as_ref()
        .is_none_or(|s| !Arc::ptr_eq(&s.volume, volume))
    {
        *summary = Some(VolumeSummary::of(volume, shown.stats));
    }
    let summary = summary.as_ref().expect("summary just made");
    let mut edited = style.clone();
    rendering_controls(ui, &mut edited, volume, textures.iter().next(), summary);
    if edited != *style {
        *style = edited;
    }
}

/// For a colour volume: what its scalar (opacity, thresholds, surfaces) is taken from. A change
/// reloads the volume with that channel, so every view and tool reads the same values.
fn colour_scalar_row(
    ui: &mut egui::Ui,
    colour: &medxr_volume::Colour,
    loading: &mut crate::desktop::loading::Loading,
) {
    use medxr_volume::ScalarOf;
    let mut chosen = colour.scalar;
    ui.horizontal_wrapped(|ui| {
        ui.label("colour; opacity from")
            .on_hover_text("The voxels keep their colour; this channel is the value the transfer function, thresholds and surfaces read");
        let channels = (0..colour.channels).map(ScalarOf::Channel);
        for of in std::iter::once(ScalarOf::Luminance).chain(channels) {
            ui.selectable_value(&mut chosen, of, of.name());
        }
    });
    if chosen != colour.scalar
        && !loading.is_running()
        && let Some(source) = loading.source.clone()
    {
        loading.start(crate::Source {
            scalar: chosen,
            ..source
        });
    }
}

fn surfaces_section(
    InMut(ui): InMut<egui::Ui>,
    shown: Res<ShownVolume>,
    mut commands: Commands,
    parents: Query<Entity, With<PatientVolume>>,
    mut surfaces: SurfaceRows,
    mut iso: Local<Option<f64>>,
    mut materials: ResMut<Assets<StandardMaterial>>,
) {
    let Some(shown) = &shown.0 else { return };
    ui.separator();
    ui.strong("Surfaces");
    surface_controls(
        ui,
        &mut commands,
        &shown.volume,
        &shown.stats,
        &parents,
        &mut surfaces,
        &mut iso,
        &mut materials,
    );
}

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
        // Wrapped, so a long row (a progress bar while it is extracted again) never widens the
        // panel and moves the 3D view.
        ui.horizontal_wrapped(|ui| {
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
