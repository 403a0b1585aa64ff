//! The windowed app: the shared scene plus mouse/keyboard navigation, the egui panel, and volumes
//! loaded in the background while the app keeps running.

pub mod browser;
pub mod classroom;
pub mod dose;
pub mod files;
pub mod help;
pub mod lesson;
pub mod loading;
pub mod measure;
pub mod panel;
pub mod rehearse;
pub mod rendering;
pub mod rt;
pub mod sections;
pub mod segment;
pub mod settings;
pub mod views2d;

use crate::scene::camera::{ProjectionKind, StandardView, keyboard_views, mouse_orbit};
use crate::scene::plugins::MedxrScenePlugins;
use crate::scene::{SceneSetup, Shown, ShownVolume, VolumeStyle};
use bevy::app::PluginGroupBuilder;
use bevy::prelude::*;
use bevy::window::{
    Monitor, MonitorSelection, PrimaryMonitor, PrimaryWindow, WindowMode, WindowPosition,
    WindowResolution,
};
use bevy_egui::input::{egui_wants_any_keyboard_input, egui_wants_any_pointer_input};
use bevy_egui::{EguiGlobalSettings, EguiPlugin, PrimaryEguiContext};
use medxr_rendering::Mode;
use medxr_rendering::plugin::AdaptiveQuality;
use medxr_volume::{Loaded, phantom};

/// The viewer; with `xr` it also starts an OpenXR session (the window is then the spectator's
/// view, and the app is the plain desktop one where no session can start).
pub fn desktop_app(
    source: crate::Source,
    view: StandardView,
    projection: ProjectionKind,
    xr: bool,
) -> App {
    let mut app = App::new();
    let plugins = DefaultPlugins
        .set(WindowPlugin {
            primary_window: Some(Window {
                title: "medxr".into(),
                resolution: WindowResolution::new(1600, 1000),
                ..default()
            }),
            ..default()
        })
        .set(crate::gpu::render_plugin(false));
    if xr {
        app.add_plugins(crate::xr::session::xr_plugins(plugins))
            .add_plugins(crate::xr::session::MedxrXrPlugin);
    } else {
        app.add_plugins(plugins);
    }
    app.add_plugins(EguiPlugin::default())
        .insert_resource(EguiGlobalSettings {
            auto_create_primary_context: false,
            ..default()
        })
        .add_systems(Startup, spawn_ui_camera)
        .add_systems(Update, (fit_window_to_monitor, toggle_fullscreen))
        .insert_resource(SceneSetup {
            view,
            projection,
            target: None,
        })
        .insert_resource(VolumeStyle::rendered(Mode::Dvr))
        .insert_resource(AdaptiveQuality::default())
        .add_plugins(MedxrScenePlugins)
        .init_resource::<loading::Loading>()
        .add_systems(
            Update,
            (
                loading::finish_loading,
                loading::open_dropped,
                mouse_orbit.run_if(not(egui_wants_any_pointer_input)),
                keyboard_views.run_if(not(egui_wants_any_keyboard_input)),
            ),
        )
        .add_plugins(DesktopUiPlugins {
            dataset: source.path.clone(),
        });
    if source.path.is_none() {
        // The phantom takes a fraction of a second: show it from the first frame.
        app.insert_resource(ShownVolume(Some(Shown::from_loaded(Loaded::generated(
            phantom::generate(),
        )))));
    } else {
        app.world_mut()
            .resource_mut::<loading::Loading>()
            .start(source);
    }
    app
}

/// The desktop's features, each a plugin that can be left out on its own (the side panel and
/// the 2D views are the base the others add sections and windows to).
pub struct DesktopUiPlugins {
    /// What the lesson being authored is about (the phantom when `None`).
    pub dataset: Option<std::path::PathBuf>,
}

impl PluginGroup for DesktopUiPlugins {
    fn build(self) -> PluginGroupBuilder {
        PluginGroupBuilder::start::<Self>()
            .add(panel::PanelPlugin)
            .add(files::FilesPlugin)
            .add(browser::BrowserPlugin)
            .add(rendering::RenderingUiPlugin)
            .add(segment::SegmentationUiPlugin)
            .add(measure::ToolsUiPlugin)
            .add(rehearse::RehearseUiPlugin)
            .add(lesson::LessonUiPlugin {
                dataset: self.dataset,
            })
            .add(rt::RadiotherapyUiPlugin)
            .add(help::HelpPlugin)
            .add(classroom::ClassroomUiPlugin)
    }
}

/// The window's first size: where it was left last time (see `settings.rs`), else 1600x1000,
/// each side at most 90 % of the monitor's (1600x972 on 1920x1080, 1229x691 on a 1366x768
/// laptop), centred on it. Waits for the monitor to be known.
fn fit_window_to_monitor(
    mut done: Local<bool>,
    monitors: Query<&Monitor, With<PrimaryMonitor>>,
    mut window: Single<&mut Window, With<PrimaryWindow>>,
    settings: Option<Res<settings::Settings>>,
) {
    if *done {
        return;
    }
    let Some(monitor) = monitors.iter().next() else {
        return;
    };
    *done = true;
    let monitor_size = Vec2::new(
        monitor.physical_width as f32,
        monitor.physical_height as f32,
    ) / monitor.scale_factor as f32;
    // Where the user left it last time, as far as it fits this monitor.
    let at = monitor.physical_position;
    let remembered = settings.and_then(|s| {
        s.window_on(
            monitor_size.to_array(),
            [at.x, at.y],
            monitor.scale_factor as f32,
        )
    });
    if let Some(place) = remembered {
        window.resolution.set(place.width, place.height);
        window.position = WindowPosition::At(IVec2::new(place.x, place.y));
        return;
    }
    let size = Vec2::new(1600.0, 1000.0).min(monitor_size * 0.9).floor();
    if size != window.size() {
        window.resolution.set(size.x, size.y);
        window.position = WindowPosition::Centered(MonitorSelection::Primary);
    }
}

/// F11 switches between the window and full screen (borderless, on the window's monitor).
fn toggle_fullscreen(
    keys: Res<ButtonInput<KeyCode>>,
    mut window: Single<&mut Window, With<PrimaryWindow>>,
) {
    if keys.just_pressed(KeyCode::F11) {
        window.mode = match window.mode {
            WindowMode::Windowed => WindowMode::BorderlessFullscreen(MonitorSelection::Current),
            _ => WindowMode::Windowed,
        };
    }
}

/// egui draws over the whole window through a camera of its own, after the 3D view: the 3D
/// camera's viewport is only the area the panels leave, and egui drawn through it would be
/// squeezed and shifted into that area.
fn spawn_ui_camera(mut commands: Commands) {
    commands.spawn((
        Camera2d,
        Camera {
            order: 100,
            clear_color: ClearColorConfig::None,
            ..default()
        },
        PrimaryEguiContext,
        Name::new("ui camera"),
    ));
}
