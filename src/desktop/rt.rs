//! The viewer's Radiotherapy window: the plan's beams, the active beam's angles to drag, its
//! source-to-skin distance and the beam's-eye DRR with the field and the structures over it.

use crate::scene::ShownVolume;
use bevy::prelude::*;
use bevy_egui::{EguiContexts, EguiPrimaryContextPass, egui};

/// The Radiotherapy window (beam, BEV, SSD, light field) and the Dose & structures window; each
/// shows once the viewer was given a plan, a dose or a structure set.
pub struct RadiotherapyUiPlugin;

impl Plugin for RadiotherapyUiPlugin {
    fn build(&self, app: &mut App) {
        app.add_plugins(crate::desktop::dose::DoseUiPlugin)
            .add_systems(EguiPrimaryContextPass, rt_window);
    }
}
use bevy_egui::EguiTextureHandle;
use medxr_radiotherapy::plugin::{BevView, RtScene, RtVolume};
use medxr_radiotherapy::skin::ssd_through;
use medxr_slicing::plugin::SliceCursor;

fn rt_window(
    mut contexts: EguiContexts,
    mut scene: ResMut<RtScene>,
    cursor: Res<SliceCursor>,
    shown: Res<ShownVolume>,
    volume: Option<Res<RtVolume>>,
    bev: Option<Res<BevView>>,
    mut cameras: Query<&mut Camera>,
) {
    let bev_texture = bev
        .as_ref()
        .map(|bev| contexts.add_image(EguiTextureHandle::Weak(bev.image.id())));
    let Ok(ctx) = contexts.ctx_mut() else { return };
    let mut bev_shown = false;
    let skin = volume.as_ref().and_then(|v| v.skin.clone());
    crate::windows::column_window(ctx, "Radiotherapy", 0)
        .default_open(!scene.beams.is_empty())
        .show(ctx, |ui| {
            let centre = shown.0.as_ref().map(|s| s.volume.geometry.center_lps());
            if let Some(at) = cursor.0.or(centre)
                && ui
                    .button("New beam at the crosshair")
                    .on_hover_text(
                        "10x10 cm, gantry 0, isocentre at the crosshair (or the volume's centre)",
                    )
                    .clicked()
            {
                scene.add_beam(at);
            }
            if scene.beams.is_empty() {
                ui.small("no beams: open a plan with --plan, or make one here");
                return;
            }
            let mut active = scene.active;
            egui::ComboBox::from_label("beam")
                .selected_text(
                    scene
                        .active_beam()
                        .map(|b| format!("{} {}", b.number, b.name))
                        .unwrap_or_default(),
                )
                .show_ui(ui, |ui| {
                    for (n, beam) in scene.beams.iter().enumerate() {
                        ui.selectable_value(
                            &mut active,
                            n,
                            format!("{} {}", beam.number, beam.name),
                        );
                    }
                });
            if active != scene.active {
                scene.select(active);
            }
            let Some(mut pose) = scene.pose else { return };
            let angle = |ui: &mut egui::Ui, value: &mut f64, name: &str| {
                ui.add(
                    egui::DragValue::new(value)
                        .speed(0.5)
                        .range(0.0..=359.9)
                        .suffix(" deg")
                        .prefix(format!("{name} ")),
                );
            };
            ui.horizontal(|ui| {
                angle(ui, &mut pose.gantry, "gantry");
                angle(ui, &mut pose.collimator, "collimator");
                angle(ui, &mut pose.couch, "couch");
            });
            ui.add(egui::Slider::new(&mut pose.gantry, 0.0..=359.9).text("gantry (drag)"));
            if ui.button("As planned").clicked()
                && let Some(beam) = scene.active_beam()
            {
                pose = beam.pose;
            }
            scene.set_pose(pose);
            let iso = pose.isocenter;
            ui.label(format!(
                "isocentre ({:.1}, {:.1}, {:.1}) mm LPS, SAD {:.0} mm",
                iso.x, iso.y, iso.z, pose.sad
            ));
            let plan_ssd = scene.active_beam().and_then(|b| b.plan_ssd);
            ui.label(match (scene.ssd, plan_ssd) {
                (Some(s), Some(p)) => format!("SSD {s:.1} mm (plan {p:.1} mm, {:+.1})", s - p),
                (Some(s), None) => format!("SSD {s:.1} mm"),
                (None, _) if scene.skin_source.is_some() => {
                    "the central axis misses the skin".to_string()
                }
                (None, _) => "SSD: finding the skin...".to_string(),
            });
            ui.small(&scene.status);
            let (Some(bev), Some(texture)) = (&bev, bev_texture) else {
                ui.label("beam's-eye view: preparing the attenuation volume...");
                return;
            };
            ui.label("beam's-eye view (DRR; field in yellow, structures in their colours)");
            // Small enough on a laptop that the window ends above the 2D views.
            let side = (ui.ctx().viewport_rect().height() - 540.0).clamp(140.0, 320.0);
            let response = ui.add(
                egui::Image::new((texture, egui::vec2(side, side))).sense(egui::Sense::hover()),
            );
            bev_shown = true;
            let rect = response.rect;
            let painter = ui.painter_at(rect);
            let frame = pose.frame();
            let detector = &bev.detector;
            let to_screen = |p: [f64; 2]| {
                rect.min
                    + egui::vec2(
                        (p[0] / detector.pixels[0] as f64) as f32 * rect.width(),
                        (p[1] / detector.pixels[1] as f64) as f32 * rect.height(),
                    )
            };
            if let Some(beam) = scene.active_beam() {
                for outline in beam.aperture.outline(f64::INFINITY) {
                    let points: Vec<egui::Pos2> = outline
                        .iter()
                        .chain(outline.first())
                        .filter_map(|p| detector.project(&frame, frame.at_isocenter_plane(*p)))
                        .map(to_screen)
                        .collect();
                    painter.add(egui::Shape::line(
                        points,
                        egui::Stroke::new(1.5, egui::Color32::from_rgb(255, 220, 0)),
                    ));
                }
            }
            // The SSD along the ray under the pointer.
            if let (Some(pointer), Some(skin)) = (response.hover_pos(), skin.as_deref()) {
                let pixel = (pointer - rect.min) / rect.size();
                let u = (pixel.x as f64 - 0.5) * detector.size_mm[0];
                let v = (0.5 - pixel.y as f64) * detector.size_mm[1];
                let on_iso_plane = glam::DVec2::new(u, v) * (frame.sad / detector.sid);
                let text = match ssd_through(&frame, skin, on_iso_plane) {
                    Some((d, _)) => format!("SSD here {d:.1} mm"),
                    None => "this ray misses the skin".into(),
                };
                response.on_hover_text(text);
            }
            if let Some(shared) = &scene.structures {
                for roi in &shared.set.rois {
                    let colour = egui::Color32::from_rgb(roi.color[0], roi.color[1], roi.color[2]);
                    for contour in &roi.contours {
                        let points: Vec<egui::Pos2> = contour
                            .points
                            .iter()
                            .chain(contour.points.first())
                            .filter_map(|p| detector.project(&frame, *p))
                            .map(to_screen)
                            .collect();
                        painter.add(egui::Shape::line(points, egui::Stroke::new(1.0, colour)));
                    }
                }
            }
        });
    if let Some(bev) = &bev
        && let Ok(mut camera) = cameras.get_mut(bev.camera)
        && camera.is_active != bev_shown
    {
        camera.is_active = bev_shown;
    }
}
