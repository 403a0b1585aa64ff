//! The windowed app: the shared scene plus mouse/keyboard navigation and the egui panel.

use crate::camera::{ProjectionKind, StandardView, keyboard_views, mouse_orbit};
use crate::scene::{ScenePlugin, SceneSetup};
use crate::ui::{FrameTime, measure_frame_time, side_panel};
use bevy::prelude::*;
use bevy::window::WindowResolution;
use bevy_egui::input::{egui_wants_any_keyboard_input, egui_wants_any_pointer_input};
use bevy_egui::{EguiPlugin, EguiPrimaryContextPass};
use medxr_slicing::plugin::SlicingPlugin;
use medxr_volume::Volume;
use medxr_volume::plugin::VolumePlugin;
use std::sync::Arc;

pub fn desktop_app(volume: Arc<Volume>, view: StandardView, projection: ProjectionKind) -> App {
    let title = format!("medxr — {}", volume.description);
    let mut app = App::new();
    app.add_plugins(
        DefaultPlugins
            .set(WindowPlugin {
                primary_window: Some(Window {
                    title,
                    resolution: WindowResolution::new(1600, 1000),
                    ..default()
                }),
                ..default()
            })
            .set(crate::gpu::render_plugin(false)),
    )
    .add_plugins(EguiPlugin::default())
    .insert_resource(SceneSetup { volume, view, projection, target: None })
    .add_plugins((VolumePlugin, SlicingPlugin, ScenePlugin))
    .init_resource::<FrameTime>()
    .add_systems(
        Update,
        (
            measure_frame_time,
            mouse_orbit.run_if(not(egui_wants_any_pointer_input)),
            keyboard_views.run_if(not(egui_wants_any_keyboard_input)),
        ),
    )
    .add_systems(EguiPrimaryContextPass, side_panel);
    app
}
