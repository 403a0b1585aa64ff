//! The desktop's side panel and the window's layout: the panel on the left with its sections
//! (what is loaded, the view, the slices and window/level here; the other features add theirs),
//! the row of 2D views at the bottom, and the 3D view's viewport in what they leave.

use crate::desktop::loading::Loading;
use crate::desktop::sections::{AddPanelSection, MenuBar, PanelSections, SectionSystem, place};
use crate::desktop::views2d::{ViewLayout, slice_title, view_row};
use crate::scene::ShownVolume;
use crate::scene::camera::{OrbitCamera, ProjectionKind, StandardView};
use bevy::camera::Viewport;
use bevy::ecs::system::SystemId;
use bevy::prelude::*;
use bevy::window::PrimaryWindow;
use bevy_egui::{EguiContext, EguiPrimaryContextPass, PrimaryEguiContext, egui};
use medxr_slicing::plugin::{SliceOverlay, SliceView, SliceWindow};
use medxr_slicing::{Orientation, SlabMode, WindowLevel, position_range_along};
use medxr_volume::plugin::PatientVolume;

/// The side panel with the core sections, the 2D row and the 3D viewport.
pub struct PanelPlugin;

impl Plugin for PanelPlugin {
    fn build(&self, app: &mut App) {
        let row = app.world_mut().register_system(view_row);
        app.init_resource::<FrameTime>()
            .init_resource::<PanelSections>()
            .init_resource::<MenuBar>()
            .init_resource::<ViewLayout>()
            .insert_resource(ViewRow(row))
            .add_systems(Update, measure_frame_time)
            .add_systems(EguiPrimaryContextPass, lay_out_window)
            .add_panel_section(place::LOADED, loaded_section)
            .add_panel_section(place::VIEW, view_section)
            .add_panel_section(place::SLICES, slices_section)
            .add_panel_section(place::WINDOW_LEVEL, window_level_section)
            .add_panel_section(place::FRAME_TIME, frame_time_section)
            .add_menu(10, view_menu);
    }
}

/// The system drawing the row of 2D views into what the side panel leaves.
#[derive(Resource)]
struct ViewRow(SystemId<InMut<'static, egui::Ui>>);

/// Smoothed frame time, so the number shown is readable.
#[derive(Resource, Default)]
pub struct FrameTime {
    smoothed_ms: f32,
}

fn measure_frame_time(time: Res<Time>, mut frame: ResMut<FrameTime>) {
    let ms = time.delta_secs() * 1000.0;
    frame.smoothed_ms = if frame.smoothed_ms == 0.0 {
        ms
    } else {
        frame.smoothed_ms * 0.95 + ms * 0.05
    };
}

/// The menu bar, the panel with every section, then the 2D row, then the 3D view in the rest of
/// the window (so framing centres the volume in what is visible).
fn lay_out_window(world: &mut World) {
    let Ok(mut context) = world
        .query_filtered::<&mut EguiContext, With<PrimaryEguiContext>>()
        .single_mut(world)
    else {
        return;
    };
    let ctx = context.get_mut().clone();
    let sections: Vec<SectionSystem> = world.resource::<PanelSections>().in_order();
    let menus: Vec<SectionSystem> = world.resource::<MenuBar>().in_order();
    let row = world.resource::<ViewRow>().0;
    let mut root = crate::windows::root_ui(&ctx, "medxr-root");
    if !menus.is_empty() {
        egui::Panel::top("medxr-menu-bar").show(&mut root, |ui| {
            egui::MenuBar::new().ui(ui, |ui| {
                for menu in menus {
                    if let Err(e) = world.run_system_with(menu, ui) {
                        error!("a menu failed: {e}");
                    }
                }
            });
        });
    }
    let below_menu = root.available_rect_before_wrap();
    egui::Panel::left("medxr-panel")
        .resizable(true)
        .default_size(300.0)
        .show(&mut root, |ui| {
            egui::ScrollArea::vertical().show(ui, |ui| {
                for section in sections {
                    if let Err(e) = world.run_system_with(section, ui) {
                        error!("a panel section failed: {e}");
                    }
                }
            });
        });
    if let Err(e) = world.run_system_with(row, &mut root) {
        error!("the 2D views failed: {e}");
    }
    let view = root.available_rect_before_wrap();
    let Ok(window) = world
        .query_filtered::<&Window, With<PrimaryWindow>>()
        .single(world)
    else {
        return;
    };
    let scale = window.scale_factor();
    let (width, height) = (window.physical_width(), window.physical_height());
    let corner = UVec2::new(
        ((view.left() * scale) as u32).min(width.saturating_sub(1)),
        ((view.top() * scale) as u32).min(height.saturating_sub(1)),
    );
    let size = UVec2::new(
        ((view.right() * scale) as u32)
            .min(width)
            .saturating_sub(corner.x)
            .max(1),
        ((view.bottom() * scale) as u32)
            .min(height)
            .saturating_sub(corner.y)
            .max(1),
    );
    // A layout of 2D views alone leaves the 3D view no room: it is not drawn then, and the
    // floating windows dock over the views instead.
    let shown_3d = view.width() >= 1.0 && view.height() >= 1.0;
    let dock = if shown_3d {
        view
    } else {
        egui::Rect::from_min_max(egui::pos2(view.left(), below_menu.top()), below_menu.max)
    };
    crate::windows::set_area(&ctx, dock);
    let mut cameras = world.query_filtered::<&mut Camera, With<OrbitCamera>>();
    for mut camera in cameras.iter_mut(world) {
        if camera.is_active != shown_3d {
            camera.is_active = shown_3d;
        }
        let placed = camera
            .viewport
            .as_ref()
            .map(|v| (v.physical_position, v.physical_size));
        if placed != Some((corner, size)) {
            camera.viewport = Some(Viewport {
                physical_position: corner,
                physical_size: size,
                ..default()
            });
        }
    }
}

/// The View menu: the layout of the 3D and 2D views.
fn view_menu(InMut(ui): InMut<egui::Ui>, mut layout: ResMut<ViewLayout>) {
    ui.menu_button("View", |ui| {
        ui.label("Layout");
        for choice in ViewLayout::ALL {
            if ui.radio(*layout == choice, choice.name()).clicked() {
                *layout = choice;
                ui.close();
            }
        }
    });
}

/// The heading, loading progress or error, what is shown (modality, size, spacing, origin,
/// warnings) and the folder's other series.
fn loaded_section(
    InMut(ui): InMut<egui::Ui>,
    shown: Res<ShownVolume>,
    mut loading: ResMut<Loading>,
    settings: Option<Res<crate::desktop::settings::Settings>>,
) {
    ui.heading("medxr");
    ui.small("File > Open, or drop a scan's file or folder on the window. F1 lists the controls; F12 saves a screenshot.");
    if loading.is_running() {
        let (done, total) = loading.progress.get();
        ui.label(format!("Loading {} …", loading.label));
        let fraction = if total > 0 {
            done as f32 / total as f32
        } else {
            0.0
        };
        ui.add(egui::ProgressBar::new(fraction).text(format!("{done}/{total} files")));
    }
    if let Some(error) = &loading.error {
        ui.colored_label(
            egui::Color32::from_rgb(240, 110, 100),
            format!("Could not load: {error}"),
        );
    }
    let Some(shown) = &shown.0 else {
        return;
    };
    let volume = &shown.volume;
    let geometry = &volume.geometry;
    ui.label(&volume.description);
    if let (Some(patient), true) = (&shown.patient, settings.is_some_and(|s| s.show_phi)) {
        ui.label(format!("patient {} ({})", patient.name, patient.id));
    }
    let [nx, ny, nz] = geometry.size;
    ui.label(format!(
        "{} · {nx} x {ny} x {nz} voxels ({})",
        volume.modality.dicom_code(),
        volume.voxels.type_name()
    ));
    let s = geometry.spacing;
    ui.label(format!("spacing {:.3} x {:.3} x {:.3} mm", s.x, s.y, s.z));
    let o = geometry.origin;
    ui.label(format!(
        "origin (LPS) {:.1}, {:.1}, {:.1} mm",
        o.x, o.y, o.z
    ));
    for warning in &shown.warnings {
        ui.colored_label(egui::Color32::from_rgb(230, 190, 90), warning);
    }
    if shown.series.len() > 1 {
        ui.separator();
        ui.strong(format!("{} series", shown.series.len()));
        let mut choice = None;
        for series in &shown.series {
            let current = shown.chosen_series.as_deref() == Some(series.id.as_str());
            let label = format!(
                "{} · {} slices · {}",
                series.modality, series.slices, series.description
            );
            if ui
                .selectable_label(current, label)
                .on_hover_text(&series.id)
                .clicked()
                && !current
            {
                choice = Some(series.id.clone());
            }
        }
        if let (Some(id), Some(source), false) =
            (choice, loading.source.clone(), loading.is_running())
        {
            loading.start(crate::Source {
                series: Some(id),
                ..source
            });
        }
    }
}

/// The standard views and the projection.
fn view_section(
    InMut(ui): InMut<egui::Ui>,
    shown: Res<ShownVolume>,
    mut cameras: Query<&mut OrbitCamera>,
) {
    if shown.0.is_none() {
        return;
    }
    ui.separator();
    ui.strong("View");
    for mut orbit in &mut cameras {
        ui.horizontal_wrapped(|ui| {
            for view in StandardView::ALL {
                if ui
                    .button(view.name())
                    .on_hover_text(format!("key {:?}", view.key()))
                    .clicked()
                {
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
}

/// Each plane: shown, position, slab, cut, along the volume's axes, tilt; the overlay's
/// opacity; adding an oblique plane.
fn slices_section(
    InMut(ui): InMut<egui::Ui>,
    shown: Res<ShownVolume>,
    mut slices: Query<(Entity, &mut SliceView, &mut Visibility)>,
    mut overlay: Option<ResMut<SliceOverlay>>,
    patient_volumes: Query<Entity, With<PatientVolume>>,
    mut commands: Commands,
) {
    let Some(shown) = &shown.0 else { return };
    let geometry = &shown.volume.geometry;
    ui.separator();
    ui.strong("Slices");
    for (entity, mut slice, mut visibility) in &mut slices {
        let (lo, hi) = position_range_along(geometry, slice.normal());
        ui.horizontal(|ui| {
            let mut shown = *visibility != Visibility::Hidden;
            if ui.checkbox(&mut shown, slice_title(&slice)).changed() {
                *visibility = if shown {
                    Visibility::Inherited
                } else {
                    Visibility::Hidden
                };
            }
            let mut position = slice.position_mm;
            let slider = egui::Slider::new(&mut position, lo..=hi)
                .suffix(" mm")
                .fixed_decimals(1);
            if ui.add(slider).changed() {
                slice.position_mm = position;
            }
        });
        ui.horizontal(|ui| {
            let (mut slab, mut mode, mut clip) = (slice.slab_mm, slice.slab_mode, slice.clip);
            ui.add(
                egui::DragValue::new(&mut slab)
                    .range(0.0..=200.0)
                    .speed(0.5)
                    .suffix(" mm slab"),
            );
            let mode_name = |m: SlabMode| match m {
                SlabMode::Mip => "MIP",
                SlabMode::Minip => "MinIP",
                SlabMode::Average => "average",
            };
            egui::ComboBox::from_id_salt((slice.orientation.name(), "slab"))
                .selected_text(mode_name(mode))
                .show_ui(ui, |ui| {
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
        if ui
            .checkbox(&mut aligned, "along the volume's axes")
            .on_hover_text("on an oblique scan, the plane through its own voxel rows")
            .changed()
        {
            slice.volume_axes = aligned.then_some(geometry.direction);
        }
        if slice.tilt_deg != [0.0; 2] {
            ui.horizontal(|ui| {
                let mut tilt = slice.tilt_deg;
                ui.add(
                    egui::DragValue::new(&mut tilt[0])
                        .range(-89.0..=89.0)
                        .speed(0.5)
                        .suffix("°"),
                );
                ui.add(
                    egui::DragValue::new(&mut tilt[1])
                        .range(-89.0..=89.0)
                        .speed(0.5)
                        .suffix("°"),
                );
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
    if ui
        .button("add oblique plane")
        .on_hover_text("an axial plane tilted 30° about the patient's left-right axis")
        .clicked()
    {
        for parent in &patient_volumes {
            let centre = geometry.center_lps();
            let mut view = SliceView::new(Orientation::Axial, 0.0);
            view.tilt_deg = [30.0, 0.0];
            view.position_mm = centre.dot(view.normal());
            commands.spawn((view, Name::new("oblique slice"), ChildOf(parent)));
        }
    }
}

/// Presets and sliders of the 2D views' window and level.
fn window_level_section(
    InMut(ui): InMut<egui::Ui>,
    shown: Res<ShownVolume>,
    mut window_level: ResMut<SliceWindow>,
) {
    let Some(shown) = &shown.0 else { return };
    ui.separator();
    ui.strong(format!("Window / level ({})", shown.volume.modality.unit()));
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
}

fn frame_time_section(InMut(ui): InMut<egui::Ui>, shown: Res<ShownVolume>, frame: Res<FrameTime>) {
    if shown.0.is_none() {
        return;
    }
    ui.separator();
    let ms = frame.smoothed_ms;
    ui.label(format!(
        "frame {ms:.1} ms ({:.0} fps)",
        if ms > 0.0 { 1000.0 / ms } else { 0.0 }
    ));
}
