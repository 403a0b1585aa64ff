//! The viewer's dose and structures: every ROI of a structure set as a surface in its colour, an
//! RTDOSE grid as a colour wash with isodose lines on the slices and translucent isodose surfaces
//! in 3D, a legend, and each ROI's cumulative DVH plotted in its colour. The work (surfaces,
//! DVHs) runs on a background task; the "Dose & structures" window toggles what is shown.

use bevy::prelude::*;
use bevy::tasks::{AsyncComputeTaskPool, Task, block_on, poll_once};
use bevy_egui::{EguiContexts, EguiPrimaryContextPass, egui};
use medxr_mesh::Mesh as SurfaceMesh;
use medxr_mesh::plugin::{Surface, bevy_mesh};
use medxr_radiotherapy::body::is_body_outline;
use medxr_radiotherapy::dvh::Dvh;
use medxr_radiotherapy::structures::{PlanarStructure, SharedStructures};
use medxr_slicing::isodose::{DEFAULT_PERCENTS, IsodoseLevel, line_color};
use medxr_slicing::overlay::{DOSE_FLOOR, OverlayKind, overlay_color};
use medxr_slicing::plugin::SliceOverlay;
use medxr_volume::Volume;
use medxr_volume::plugin::PatientVolume;
use std::sync::Arc;

/// One ROI as the viewer shows it.
pub struct RoiEntry {
    pub name: String,
    pub color: [u8; 3],
    pub shown: bool,
    /// Plotted in the DVH.
    pub plotted: bool,
    /// Enclosed volume of the surface and the contour stack's (cm³), once built.
    pub volumes: Option<(f64, f64)>,
    pub dvh: Option<Dvh>,
    /// Why the ROI has no surface or DVH, or which contours were skipped.
    pub notes: Vec<String>,
    entity: Option<Entity>,
}

/// One isodose level and where it is drawn.
pub struct IsodoseEntry {
    pub level: IsodoseLevel,
    pub lines: bool,
    pub surface: bool,
    entity: Option<Entity>,
    task: Option<Task<SurfaceMesh>>,
}

/// What the viewer shows of a dose grid and a structure set.
#[derive(Resource)]
pub struct DoseScene {
    pub dose: Option<Arc<Volume>>,
    pub max_gy: f64,
    /// DoseSummationType, for the window's title line.
    pub summation: String,
    pub prescription_gy: Option<f64>,
    pub structures: Option<SharedStructures>,
    pub rois: Vec<RoiEntry>,
    pub levels: Vec<IsodoseEntry>,
    pub wash_opacity: f32,
    pub surface_opacity: f32,
    pub status: String,
    /// The "add level" field and why its last entry was refused.
    pub new_level: String,
    pub level_error: String,
    task: Option<Task<Vec<RoiResult>>>,
    started: bool,
}

type RoiResult = Result<(Arc<PlanarStructure>, SurfaceMesh, Option<Dvh>), String>;

/// The most triangles one ROI's surface is shown with.
const SHOWN_TRIANGLES: usize = 150_000;

/// A surface this module spawned, at this fraction of the window's surface opacity (the body
/// outline and isodose surfaces fainter, so what they enclose shows).
#[derive(Component)]
pub struct DoseSceneSurface(f32);

impl DoseScene {
    /// `dose` (in Gy) and `structures`, with isodose levels at the usual percentages of the
    /// prescription (or of the maximum when there is none).
    pub fn new(
        dose: Option<(Volume, String)>,
        structures: Option<SharedStructures>,
        prescription_gy: Option<f64>,
    ) -> Self {
        let max_gy = dose.as_ref().map_or(0.0, |(d, _)| d.stats().max);
        let (dose, summation) = match dose {
            Some((d, s)) => (Some(Arc::new(d)), s),
            None => (None, String::new()),
        };
        let reference = prescription_gy.unwrap_or(max_gy);
        let levels = DEFAULT_PERCENTS
            .iter()
            .map(|&p| IsodoseEntry {
                level: if prescription_gy.is_some() {
                    IsodoseLevel::Percent(p)
                } else {
                    IsodoseLevel::Gy(p / 100.0 * reference)
                },
                lines: dose.is_some(),
                surface: false,
                entity: None,
                task: None,
            })
            .collect();
        let rois = structures
            .as_ref()
            .map(|shared| {
                shared
                    .set
                    .rois
                    .iter()
                    .map(|r| RoiEntry {
                        name: r.name.clone(),
                        color: r.color,
                        shown: !r.contours.is_empty(),
                        plotted: true,
                        volumes: None,
                        dvh: None,
                        notes: Vec::new(),
                        entity: None,
                    })
                    .collect()
            })
            .unwrap_or_default();
        Self {
            dose,
            max_gy,
            summation,
            prescription_gy,
            structures,
            rois,
            levels,
            wash_opacity: 0.4,
            surface_opacity: 0.6,
            status: String::new(),
            new_level: String::new(),
            level_error: String::new(),
            task: None,
            started: false,
        }
    }

    fn level_gy(&self, level: IsodoseLevel) -> Option<f64> {
        level.gy(self.prescription_gy).ok()
    }

    fn kind(&self) -> OverlayKind {
        OverlayKind::Dose {
            max_gy: self.max_gy,
        }
    }
}

pub struct DoseUiPlugin;

impl Plugin for DoseUiPlugin {
    fn build(&self, app: &mut App) {
        app.add_systems(
            Update,
            (
                start_roi_task,
                finish_roi_task,
                isodose_surfaces,
                sync_visibility,
                sync_slice_overlay,
            )
                .chain()
                .run_if(resource_exists::<DoseScene>),
        )
        .add_systems(EguiPrimaryContextPass, dose_window);
    }
}

fn start_roi_task(mut scene: ResMut<DoseScene>) {
    if scene.started {
        return;
    }
    scene.started = true;
    let Some(shared) = scene.structures.clone() else {
        return;
    };
    let dose = scene.dose.clone();
    scene.status = format!("building {} structures…", shared.set.rois.len());
    scene.task = Some(AsyncComputeTaskPool::get().spawn(async move {
        (0..shared.set.rois.len())
            .map(|index| {
                let (structure, full) = shared.roi(index).map_err(String::from)?;
                // Sub-pixel rasters make dense surfaces (a body outline: over 600k triangles);
                // shown, each is decimated to a headset's budget, keeping its volume.
                let mesh = if full.triangles.len() > SHOWN_TRIANGLES {
                    medxr_mesh::decimate::decimate(&full, SHOWN_TRIANGLES)
                } else {
                    (*full).clone()
                };
                let dvh = match &dose {
                    Some(d) => Some(Dvh::compute(&structure, d, 1).map_err(String::from)?),
                    None => None,
                };
                Ok((structure, mesh, dvh))
            })
            .collect()
    }));
}

fn surface_material(color: Color, opacity: f32) -> StandardMaterial {
    StandardMaterial {
        base_color: color.with_alpha(opacity),
        alpha_mode: if opacity < 1.0 {
            AlphaMode::Blend
        } else {
            AlphaMode::Opaque
        },
        perceptual_roughness: 0.6,
        double_sided: true,
        cull_mode: None,
        ..default()
    }
}

fn spawn_surface(
    commands: &mut Commands,
    meshes: &mut Assets<Mesh>,
    materials: &mut Assets<StandardMaterial>,
    parent: Entity,
    surface: SurfaceMesh,
    color: Color,
    (opacity, factor): (f32, f32),
    name: String,
) -> Entity {
    let mesh = meshes.add(bevy_mesh(&surface));
    commands
        .spawn((
            Surface(Arc::new(surface)),
            Mesh3d(mesh),
            MeshMaterial3d(materials.add(surface_material(color, opacity * factor))),
            Transform::default(),
            Visibility::Inherited,
            DoseSceneSurface(factor),
            Name::new(name),
            ChildOf(parent),
        ))
        .id()
}

fn finish_roi_task(
    mut commands: Commands,
    mut scene: ResMut<DoseScene>,
    volume: Query<Entity, With<PatientVolume>>,
    mut meshes: ResMut<Assets<Mesh>>,
    mut materials: ResMut<Assets<StandardMaterial>>,
) {
    // Wait for the volume the surfaces belong to (they move with it).
    let Some(parent) = volume.iter().next() else {
        return;
    };
    let Some(task) = scene.task.as_mut() else {
        return;
    };
    let Some(results) = block_on(poll_once(task)) else {
        return;
    };
    scene.task = None;
    let opacity = scene.surface_opacity;
    let mut built = 0;
    for (entry, result) in scene.rois.iter_mut().zip(results) {
        match result {
            Ok((structure, mesh, dvh)) => {
                entry.notes = structure.issues.iter().map(ToString::to_string).collect();
                entry.volumes = Some((
                    medxr_mesh::measure::enclosed_volume(&mesh) / 1000.0,
                    structure.stack_volume() / 1000.0,
                ));
                entry.dvh = dvh;
                let [r, g, b] = entry.color;
                entry.entity = Some(spawn_surface(
                    &mut commands,
                    &mut meshes,
                    &mut materials,
                    parent,
                    mesh,
                    Color::srgb_u8(r, g, b),
                    (
                        opacity,
                        if is_body_outline(&entry.name) {
                            0.3
                        } else {
                            1.0
                        },
                    ),
                    format!("ROI {}", entry.name),
                ));
                built += 1;
            }
            Err(e) => {
                entry.shown = false;
                entry.notes = vec![e];
            }
        }
    }
    scene.status = format!("{built} of {} structures built", scene.rois.len());
}

fn isodose_surfaces(
    mut commands: Commands,
    mut scene: ResMut<DoseScene>,
    volume: Query<Entity, With<PatientVolume>>,
    mut meshes: ResMut<Assets<Mesh>>,
    mut materials: ResMut<Assets<StandardMaterial>>,
) {
    let Some(dose) = scene.dose.clone() else {
        return;
    };
    let Some(parent) = volume.iter().next() else {
        return;
    };
    let (prescription, kind, opacity) =
        (scene.prescription_gy, scene.kind(), scene.surface_opacity);
    for entry in scene.levels.iter_mut() {
        let Ok(gy) = entry.level.gy(prescription) else {
            continue;
        };
        if entry.surface && entry.entity.is_none() && entry.task.is_none() {
            let dose = dose.clone();
            entry.task =
                Some(AsyncComputeTaskPool::get().spawn(async move {
                    medxr_mesh::marching_cubes::capped_isosurface(&dose, gy)
                }));
        }
        if let Some(task) = entry.task.as_mut()
            && let Some(mesh) = block_on(poll_once(task))
        {
            entry.task = None;
            let [r, g, b] = line_color(&kind, gy);
            entry.entity = Some(spawn_surface(
                &mut commands,
                &mut meshes,
                &mut materials,
                parent,
                mesh,
                Color::srgb_u8(r, g, b),
                (opacity, 0.5),
                format!("isodose {gy:.2} Gy"),
            ));
        }
    }
}

fn sync_visibility(
    scene: Res<DoseScene>,
    mut shown: Query<(
        &mut Visibility,
        &DoseSceneSurface,
        &MeshMaterial3d<StandardMaterial>,
    )>,
    mut materials: ResMut<Assets<StandardMaterial>>,
) {
    if !scene.is_changed() {
        return;
    }
    let wanted = scene
        .rois
        .iter()
        .map(|r| (r.entity, r.shown))
        .chain(scene.levels.iter().map(|l| (l.entity, l.surface)));
    for (entity, on) in wanted {
        let Some((mut visibility, factor, material)) = entity.and_then(|e| shown.get_mut(e).ok())
        else {
            continue;
        };
        visibility.set_if_neq(if on {
            Visibility::Inherited
        } else {
            Visibility::Hidden
        });
        let alpha = scene.surface_opacity * factor.0;
        if let Some(mut m) = materials.get_mut(&material.0)
            && m.base_color.alpha() != alpha
        {
            *m = surface_material(m.base_color, alpha);
        }
    }
}

/// The slices' dose overlay follows the window's wash opacity and line levels.
fn sync_slice_overlay(
    mut commands: Commands,
    scene: Res<DoseScene>,
    overlay: Option<ResMut<SliceOverlay>>,
) {
    let Some(dose) = scene.dose.clone() else {
        return;
    };
    let lines: Vec<f64> = scene
        .levels
        .iter()
        .filter(|l| l.lines)
        .filter_map(|l| scene.level_gy(l.level))
        .collect();
    match overlay {
        Some(mut o) if Arc::ptr_eq(&o.volume, &dose) => {
            if o.opacity != scene.wash_opacity || o.isodose_gy != lines {
                o.opacity = scene.wash_opacity;
                o.isodose_gy = lines;
            }
        }
        // Another overlay (a segmentation being edited) takes the slices; the dose waits.
        Some(_) => {}
        None => commands.insert_resource(SliceOverlay {
            volume: dose,
            kind: scene.kind(),
            opacity: scene.wash_opacity,
            isodose_gy: lines,
        }),
    }
}

fn color32([r, g, b]: [u8; 3]) -> egui::Color32 {
    egui::Color32::from_rgb(r, g, b)
}

/// Which page of the window is shown.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum DosePage {
    #[default]
    Dose,
    Structures,
    Dvh,
}

/// The "Dose & structures" window, one page at a time so it fits above the 2D views.
fn dose_window(
    mut contexts: EguiContexts,
    scene: Option<ResMut<DoseScene>>,
    mut page: Local<Option<DosePage>>,
) {
    let Some(mut scene) = scene else { return };
    let Ok(ctx) = contexts.ctx_mut() else { return };
    let scene = &mut *scene;
    let pages: Vec<(DosePage, &str)> = [
        (scene.dose.is_some(), DosePage::Dose, "Dose"),
        (!scene.rois.is_empty(), DosePage::Structures, "Structures"),
        (
            scene.dose.is_some() && !scene.rois.is_empty(),
            DosePage::Dvh,
            "DVH",
        ),
    ]
    .into_iter()
    .filter(|(on, _, _)| *on)
    .map(|(_, p, name)| (p, name))
    .collect();
    let Some(&(first, _)) = pages.first() else {
        return;
    };
    let current = page.get_or_insert(first);
    crate::windows::column_window(ctx, "Dose & structures", 1)
        .default_open(true)
        .show(ctx, |ui| {
            ui.horizontal(|ui| {
                for (p, name) in &pages {
                    ui.selectable_value(current, *p, *name);
                }
            });
            ui.separator();
            egui::ScrollArea::vertical().show(ui, |ui| match current {
                DosePage::Dose => dose_controls(ui, scene),
                DosePage::Structures => structure_list(ui, scene),
                DosePage::Dvh => dvh_plot(ui, scene),
            });
            if !scene.status.is_empty() {
                ui.small(&scene.status);
            }
        });
}

fn dose_controls(ui: &mut egui::Ui, scene: &mut DoseScene) {
    ui.label(format!(
        "dose: max {:.2} Gy ({}){}",
        scene.max_gy,
        scene.summation,
        scene
            .prescription_gy
            .map(|p| format!(", prescription {p:.2} Gy"))
            .unwrap_or_default()
    ));
    ui.add(egui::Slider::new(&mut scene.wash_opacity, 0.0..=1.0).text("colour wash"));
    ui.add(egui::Slider::new(&mut scene.surface_opacity, 0.1..=1.0).text("surface opacity"));
    let kind = scene.kind();
    let prescription = scene.prescription_gy;
    egui::Grid::new("isodose levels")
        .striped(true)
        .show(ui, |ui| {
            ui.strong("isodose");
            ui.strong("Gy");
            ui.strong("lines");
            ui.strong("3D");
            ui.end_row();
            for entry in &mut scene.levels {
                let Ok(gy) = entry.level.gy(prescription) else {
                    continue;
                };
                let name = match entry.level {
                    IsodoseLevel::Percent(p) => format!("{p}%"),
                    IsodoseLevel::Gy(g) => format!("{g:.2} Gy"),
                };
                ui.colored_label(color32(line_color(&kind, gy)), format!("■ {name}"));
                ui.label(format!("{gy:.2}"));
                ui.checkbox(&mut entry.lines, "");
                let pending = entry.task.is_some();
                ui.add_enabled(!pending, egui::Checkbox::without_text(&mut entry.surface));
                ui.end_row();
            }
        });
    // Another level, in Gy or (with a prescription) in %.
    ui.horizontal(|ui| {
        let field = ui.add(
            egui::TextEdit::singleline(&mut scene.new_level)
                .desired_width(70.0)
                .hint_text(if prescription.is_some() {
                    "80% or 12.5"
                } else {
                    "12.5"
                }),
        );
        let entered = (field.has_focus() || field.lost_focus())
            && ui.input(|i| i.key_pressed(egui::Key::Enter));
        if (ui.button("add level").clicked() || entered) && !scene.new_level.trim().is_empty() {
            match IsodoseLevel::parse(&scene.new_level).and_then(|l| l.gy(prescription).map(|_| l))
            {
                Ok(level) => {
                    scene.levels.push(IsodoseEntry {
                        level,
                        lines: true,
                        surface: false,
                        entity: None,
                        task: None,
                    });
                    scene.new_level.clear();
                    scene.level_error.clear();
                }
                Err(e) => scene.level_error = String::from(e),
            }
        }
    });
    if !scene.level_error.is_empty() {
        ui.colored_label(egui::Color32::from_rgb(240, 110, 100), &scene.level_error);
    }
    legend(ui, scene.max_gy, prescription);
}

/// The colour bar of the wash from its floor to the maximum, with ticks in Gy.
fn legend(ui: &mut egui::Ui, max_gy: f64, prescription: Option<f64>) {
    let kind = OverlayKind::Dose { max_gy };
    let (response, painter) = ui.allocate_painter(
        egui::vec2(ui.available_width().min(320.0), 34.0),
        egui::Sense::hover(),
    );
    let bar = egui::Rect::from_min_size(response.rect.min, egui::vec2(response.rect.width(), 14.0));
    let steps = 64;
    for s in 0..steps {
        let f = s as f64 / (steps - 1) as f64;
        let gy = max_gy * (DOSE_FLOOR + (1.0 - DOSE_FLOOR) * f);
        let c = overlay_color(&kind, gy as f32).unwrap_or([0.0; 3]);
        let x0 = bar.left() + bar.width() * s as f32 / steps as f32;
        let x1 = bar.left() + bar.width() * (s + 1) as f32 / steps as f32;
        painter.rect_filled(
            egui::Rect::from_min_max(egui::pos2(x0, bar.top()), egui::pos2(x1, bar.bottom())),
            0.0,
            egui::Color32::from_rgb(
                (c[0] * 255.0) as u8,
                (c[1] * 255.0) as u8,
                (c[2] * 255.0) as u8,
            ),
        );
    }
    let font = egui::FontId::proportional(11.0);
    for f in [0.0, 0.5, 1.0] {
        let gy = max_gy * (DOSE_FLOOR + (1.0 - DOSE_FLOOR) * f);
        let x = bar.left() + bar.width() * f as f32;
        let align = match f {
            0.0 => egui::Align2::LEFT_TOP,
            1.0 => egui::Align2::RIGHT_TOP,
            _ => egui::Align2::CENTER_TOP,
        };
        let text = match prescription {
            Some(rx) => format!("{gy:.1} Gy ({:.0}%)", 100.0 * gy / rx),
            None => format!("{gy:.1} Gy"),
        };
        painter.text(
            egui::pos2(x, bar.bottom() + 2.0),
            align,
            text,
            font.clone(),
            ui.visuals().text_color(),
        );
    }
}

fn structure_list(ui: &mut egui::Ui, scene: &mut DoseScene) {
    ui.strong("structures");
    egui::Grid::new("structures").striped(true).show(ui, |ui| {
        for roi in &mut scene.rois {
            ui.checkbox(&mut roi.shown, "")
                .on_hover_text("show the surface");
            let label = ui.colored_label(color32(roi.color), format!("■ {}", roi.name));
            if !roi.notes.is_empty() {
                label.on_hover_text(roi.notes.join("\n"));
            }
            match roi.volumes {
                Some((enclosed, stack)) => {
                    ui.label(format!("{enclosed:.1} cm³"))
                        .on_hover_text(format!(
                            "surface {enclosed:.3} cm³, contour stack {stack:.3} cm³"
                        ))
                }
                None if roi.notes.is_empty() => ui.label("…"),
                None => ui.weak("no surface").on_hover_text(roi.notes.join("\n")),
            };
            ui.end_row();
        }
    });
}

/// Cumulative DVHs in the ROIs' colours: relative volume against dose, each curve toggled in the
/// key, and the pointer reads off each curve's volume at its dose.
fn dvh_plot(ui: &mut egui::Ui, scene: &mut DoseScene) {
    if !scene.rois.iter().any(|r| r.dvh.is_some()) {
        ui.label(if scene.task.is_some() {
            "computing the histograms…"
        } else {
            "no structure has a histogram on this dose grid"
        });
        return;
    }
    ui.strong("cumulative dose-volume histograms");
    ui.horizontal_wrapped(|ui| {
        for roi in scene.rois.iter_mut().filter(|r| r.dvh.is_some()) {
            let text = egui::RichText::new(&roi.name).color(color32(roi.color));
            ui.checkbox(&mut roi.plotted, text);
        }
    });
    let size = egui::vec2(ui.available_width().clamp(240.0, 420.0), 200.0);
    let (response, painter) = ui.allocate_painter(size, egui::Sense::hover());
    let frame = response
        .rect
        .shrink2(egui::vec2(30.0, 14.0))
        .translate(egui::vec2(12.0, -4.0));
    let max_gy = (scene.max_gy * 1.05).max(1e-6);
    let to_screen = |gy: f64, percent: f64| {
        egui::pos2(
            frame.left() + (gy / max_gy) as f32 * frame.width(),
            frame.bottom() - (percent / 100.0) as f32 * frame.height(),
        )
    };
    let grid = egui::Stroke::new(0.5, ui.visuals().weak_text_color());
    let font = egui::FontId::proportional(10.0);
    let text_color = ui.visuals().text_color();
    for percent in [0.0, 50.0, 100.0] {
        painter.line_segment([to_screen(0.0, percent), to_screen(max_gy, percent)], grid);
        painter.text(
            to_screen(0.0, percent) - egui::vec2(4.0, 0.0),
            egui::Align2::RIGHT_CENTER,
            format!("{percent:.0}%"),
            font.clone(),
            text_color,
        );
    }
    let tick = [1.0, 2.0, 5.0, 10.0, 20.0, 50.0]
        .into_iter()
        .find(|t| max_gy / t <= 8.0)
        .unwrap_or(100.0);
    let mut gy = 0.0;
    while gy <= max_gy {
        painter.line_segment([to_screen(gy, 0.0), to_screen(gy, 100.0)], grid);
        painter.text(
            to_screen(gy, 0.0) + egui::vec2(0.0, 2.0),
            egui::Align2::CENTER_TOP,
            format!("{gy:.0}"),
            font.clone(),
            text_color,
        );
        gy += tick;
    }
    painter.text(
        frame.right_bottom() + egui::vec2(0.0, 2.0),
        egui::Align2::RIGHT_TOP,
        "Gy",
        font.clone(),
        text_color,
    );
    let step = max_gy / 200.0;
    for roi in scene.rois.iter().filter(|r| r.plotted) {
        let Some(dvh) = &roi.dvh else { continue };
        let points: Vec<egui::Pos2> = dvh
            .cumulative(step)
            .iter()
            .map(|&(gy, mm3)| to_screen(gy, 100.0 * mm3 / dvh.volume_mm3))
            .collect();
        painter.add(egui::Shape::line(
            points,
            egui::Stroke::new(1.5, color32(roi.color)),
        ));
    }
    if let Some(pos) = response.hover_pos().filter(|p| frame.contains(*p)) {
        let gy = ((pos.x - frame.left()) / frame.width()) as f64 * max_gy;
        painter.line_segment(
            [
                egui::pos2(pos.x, frame.top()),
                egui::pos2(pos.x, frame.bottom()),
            ],
            egui::Stroke::new(1.0, text_color),
        );
        let lines: Vec<String> = scene
            .rois
            .iter()
            .filter(|r| r.plotted)
            .filter_map(|r| {
                let d = r.dvh.as_ref()?;
                let v = d.volume_at_least(gy);
                Some(format!(
                    "{}: {:.1}% ({:.2} cm³)",
                    r.name,
                    100.0 * v / d.volume_mm3,
                    v / 1000.0
                ))
            })
            .collect();
        response.on_hover_text(format!("V({gy:.2} Gy)\n{}", lines.join("\n")));
    }
}

/// The dose (Gy) at an LPS point, for the value under the pointer.
pub fn dose_at(scene: Option<&DoseScene>, lps: glam::DVec3) -> Option<f64> {
    scene?.dose.as_ref()?.sample_lps(lps)
}
