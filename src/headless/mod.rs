//! Rendering through the app's own Bevy render path with no window: to an image target, read back
//! with a screenshot.

pub mod drr;

use crate::scene::camera::{OrbitCamera, ProjectionKind, StandardView};
use crate::scene::plugins::MedxrScenePlugins;
use crate::scene::{BACKGROUND, SceneSetup, Shown, ShownVolume, VolumeStyle, scene_radius};
use bevy::app::PluginsState;
use bevy::camera::RenderTarget;
use bevy::log::LogPlugin;
use bevy::prelude::*;
use bevy::render::render_resource::{
    CachedPipelineState, PipelineCache, PipelineDescriptor, TextureFormat, TextureUsages,
};
use bevy::render::view::screenshot::{Screenshot, ScreenshotCaptured};
use bevy::render::{Render, RenderApp, RenderSystems};
use bevy::shader::ShaderCacheError;
use bevy::window::ExitCondition;
use bevy::winit::WinitPlugin;
use glam::DVec3;
use medxr_rendering::VolumeGrid;
use medxr_rendering::VolumeRendering;
use medxr_rendering::plugin::{MAX_VOLUME_TEXTURE_BYTES, OffscreenVolume, VolumeTextures};
use medxr_rendering::raycast::RayCamera;
use medxr_slicing::plugin::{SliceRender, SliceWindow};
use medxr_slicing::{WindowLevel, default_window};
use medxr_volume::{Volume, lps_to_bevy};
use std::path::Path;
use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::{Arc, Mutex};

#[derive(Clone, Debug)]
pub struct RenderOptions {
    pub width: u32,
    pub height: u32,
    pub view: StandardView,
    pub projection: ProjectionKind,
    /// Keep Bevy's log output (the CLI does; tests leave it off, one global logger per process).
    pub log: bool,
    /// Change the display window once the slices are on screen (exercises re-windowing).
    pub window: Option<WindowLevel>,
    pub style: VolumeStyle,
    /// Spheres (LPS centre, radius mm) placed in the scene in [`MARKER_COLOR`], as meshes the
    /// volume must composite with.
    pub spheres: Vec<(DVec3, f64)>,
    /// Their opacity: 1 draws them opaque (before the volume); below 1 they blend in the
    /// transparent pass (after it, against the depth it writes).
    pub sphere_opacity: f32,
    /// Frame this LPS sphere (centre, radius mm) instead of the whole volume.
    pub frame: Option<(DVec3, f64)>,
}

/// Colour of the marker spheres: unlit, so the pixel is exactly this.
pub const MARKER_COLOR: Color = Color::srgb(0.0, 1.0, 0.0);

impl RenderOptions {
    /// Images are 1..8192 pixels a side, on either backend.
    fn check_size(&self) -> Result<(), String> {
        if self.width == 0 || self.height == 0 || self.width > 8192 || self.height > 8192 {
            return Err(format!(
                "image size {}x{} must be 1..8192 pixels a side",
                self.width, self.height
            ));
        }
        Ok(())
    }

    /// A square image of the slice planes from a standard view.
    pub fn slices(size: u32, view: StandardView, projection: ProjectionKind) -> Self {
        Self {
            width: size,
            height: size,
            view,
            projection,
            log: false,
            window: None,
            style: VolumeStyle::slices(),
            spheres: Vec::new(),
            sphere_opacity: 1.0,
            frame: None,
        }
    }
}

/// A rendered image (RGBA8, sRGB, top row first) and the camera that made it.
pub struct RenderedFrame {
    pub width: u32,
    pub height: u32,
    pub rgba: Vec<u8>,
    clip_from_world: Mat4,
}

impl RenderedFrame {
    pub fn pixel(&self, x: u32, y: u32) -> [u8; 4] {
        let n = 4 * (y as usize * self.width as usize + x as usize);
        self.rgba[n..n + 4].try_into().expect("4 bytes")
    }

    /// Image position (pixels, x right, y down) where the camera sees an LPS point of the volume.
    pub fn project_lps(&self, lps: DVec3) -> Option<Vec2> {
        let clip = self.clip_from_world * lps_to_bevy(lps).extend(1.0);
        if clip.w.abs() < f32::EPSILON {
            return None;
        }
        let ndc = clip.truncate() / clip.w;
        Some(Vec2::new(
            (ndc.x + 1.0) * 0.5 * self.width as f32,
            (1.0 - ndc.y) * 0.5 * self.height as f32,
        ))
    }

    /// The pixel showing an LPS point.
    pub fn pixel_at_lps(&self, lps: DVec3) -> Option<[u8; 4]> {
        let p = self.project_lps(lps)?;
        (p.x >= 0.0 && p.y >= 0.0 && p.x < self.width as f32 && p.y < self.height as f32)
            .then(|| self.pixel(p.x as u32, p.y as u32))
    }

    /// The camera's clip-from-world matrix (Bevy world metres to reverse-Z clip space).
    pub fn clip_from_world(&self) -> Mat4 {
        self.clip_from_world
    }

    pub fn write_png(&self, path: &Path) -> Result<(), String> {
        crate::write_rgba_png(path, self.width, self.height, &self.rgba)
    }
}

/// Frames after the scene is built before giving up on a picture.
pub(crate) const MAX_FRAMES: u32 = 600;
/// Consecutive frames with no pipeline still compiling before the picture is taken.
pub(crate) const SETTLE_FRAMES: u32 = 3;

/// Counts, in the render world, consecutive frames in which no pipeline was still compiling,
/// and keeps the first pipeline that failed to build (a picture without it would be wrong).
#[derive(Resource, Clone, Default)]
pub(crate) struct SettledFrames {
    pub(crate) count: Arc<AtomicU32>,
    failed: Arc<Mutex<Option<String>>>,
}

pub(crate) fn count_settled_frames(cache: Res<PipelineCache>, settled: Res<SettledFrames>) {
    if cache.waiting_pipelines().next().is_none() {
        settled.count.fetch_add(1, Ordering::Relaxed);
    } else {
        settled.count.store(0, Ordering::Relaxed);
    }
    let mut failed = settled.failed.lock().expect("pipeline failure lock");
    if failed.is_none() {
        *failed = cache.pipelines().find_map(|pipeline| {
            // Shaders still loading are retried; these two are final.
            let CachedPipelineState::Err(
                error @ (ShaderCacheError::ProcessShaderError(_)
                | ShaderCacheError::CreateShaderModule(_)),
            ) = &pipeline.state
            else {
                return None;
            };
            let label = match &pipeline.descriptor {
                PipelineDescriptor::RenderPipelineDescriptor(d) => d.label.clone(),
                PipelineDescriptor::ComputePipelineDescriptor(d) => d.label.clone(),
            };
            Some(format!(
                "the GPU pipeline {} failed to build: {error}",
                label.as_deref().unwrap_or("(unnamed)")
            ))
        });
    }
}

/// Bevy's default plugins for an app with no window that renders into images.
pub(crate) fn headless_plugins() -> bevy::app::PluginGroupBuilder {
    DefaultPlugins
        .set(WindowPlugin {
            primary_window: None,
            exit_condition: ExitCondition::DontExit,
            ..default()
        })
        .set(crate::gpu::render_plugin(true))
        .disable::<WinitPlugin>()
}

/// An image target of `width` x `height` that screenshots can read back.
pub(crate) fn image_target(
    app: &mut App,
    width: u32,
    height: u32,
    format: TextureFormat,
) -> Handle<Image> {
    let mut target = Image::new_target_texture(width, height, format, None);
    target.texture_descriptor.usage |= TextureUsages::COPY_SRC;
    app.world_mut().resource_mut::<Assets<Image>>().add(target)
}

/// Counts settled frames from now on, and finishes building the app.
pub(crate) fn finish_headless_app(app: &mut App) -> SettledFrames {
    let settled = SettledFrames::default();
    app.sub_app_mut(RenderApp)
        .insert_resource(settled.clone())
        .add_systems(Render, count_settled_frames.after(RenderSystems::Render));
    while app.plugins_state() == PluginsState::Adding {
        bevy::tasks::tick_global_task_pools_on_main_thread();
    }
    app.finish();
    app.cleanup();
    settled
}

/// Runs `app` frame by frame until `ready` holds on a settled frame, then screenshots `target`:
/// the image and the frames it took, or `None` within [`MAX_FRAMES`]; an error if a pipeline
/// failed to build.
pub(crate) fn capture_when_ready(
    app: &mut App,
    target: &Handle<Image>,
    settled: &SettledFrames,
    mut ready: impl FnMut(&mut App) -> bool,
) -> Result<Option<(Image, u32)>, String> {
    let mut captured: Option<Arc<Mutex<Option<Image>>>> = None;
    for frame in 1..=MAX_FRAMES {
        app.update();
        if let Some(error) = settled
            .failed
            .lock()
            .expect("pipeline failure lock")
            .clone()
        {
            return Err(error);
        }
        if let Some(image) = captured
            .as_ref()
            .and_then(|c| c.lock().expect("capture lock").take())
        {
            return Ok(Some((image, frame)));
        }
        if ready(app)
            && captured.is_none()
            && settled.count.load(Ordering::Relaxed) >= SETTLE_FRAMES
        {
            captured = Some(request_screenshot(app.world_mut(), target));
        }
    }
    Ok(None)
}

/// Asks for a screenshot of `target`; the slot holds the image once it is taken.
pub(crate) fn request_screenshot(
    world: &mut World,
    target: &Handle<Image>,
) -> Arc<Mutex<Option<Image>>> {
    let slot: Arc<Mutex<Option<Image>>> = Arc::default();
    let filled = slot.clone();
    world.spawn(Screenshot::image(target.clone())).observe(
        move |capture: On<ScreenshotCaptured>| {
            *filled.lock().expect("capture lock") = Some(capture.image.clone());
        },
    );
    slot
}

/// Render `volume` once with the app's plugins and return the image.
pub fn render_frame(volume: Arc<Volume>, options: &RenderOptions) -> Result<RenderedFrame, String> {
    let mut renderer = HeadlessRenderer::new(volume, options)?;
    renderer.capture(options.window)
}

/// Both eyes of a stereo pair in one app: the left eye is the scene's camera, the right eye a
/// second camera `ipd_m` to its right (as a headset's per-eye views); each rendered into its own
/// image by the same frames, so the ray-march node runs once per eye.
pub fn render_stereo(
    volume: Arc<Volume>,
    options: &RenderOptions,
    ipd_m: f32,
) -> Result<[RenderedFrame; 2], String> {
    let mut renderer = HeadlessRenderer::new(volume, options)?;
    let RightEye {
        left,
        right,
        target: right_target,
    } = renderer.add_right_eye(ipd_m)?;
    // Settle again with the second eye (its own pipelines), then take both images from one frame.
    renderer.capture(None)?;
    let app = &mut renderer.app;
    let slots = [
        request_screenshot(app.world_mut(), &renderer.target),
        request_screenshot(app.world_mut(), &right_target),
    ];
    let mut images: [Option<Image>; 2] = [None, None];
    for _ in 0..MAX_FRAMES {
        app.update();
        for (slot, image) in slots.iter().zip(images.iter_mut()) {
            if image.is_none() {
                *image = slot.lock().expect("capture lock").take();
            }
        }
        if images.iter().all(Option::is_some) {
            break;
        }
    }
    let [Some(left_image), Some(right_image)] = images else {
        return Err(format!(
            "the eyes produced no images within {MAX_FRAMES} frames"
        ));
    };
    let world = app.world_mut();
    let clip_of = |world: &mut World, eye: Entity| -> Result<Mat4, String> {
        let mut query = world.query::<(&Camera, &GlobalTransform)>();
        let (camera, transform) = query
            .get(world, eye)
            .map_err(|e| format!("eye camera: {e}"))?;
        Ok(camera.clip_from_view() * transform.to_matrix().inverse())
    };
    let eyes = [
        (left_image, clip_of(world, left)?),
        (right_image, clip_of(world, right)?),
    ];
    let [l, r] = eyes.map(|(image, clip_from_world)| frame_of(image, clip_from_world));
    Ok([l?, r?])
}

/// The eyes of a stereo pair once [`HeadlessRenderer::add_right_eye`] has added the second.
pub struct RightEye {
    pub left: Entity,
    pub right: Entity,
    pub target: Handle<Image>,
}

/// The app rendering into an image target, kept between captures so a benchmark can time frames
/// and switch styles without starting over.
pub struct HeadlessRenderer {
    app: App,
    target: Handle<Image>,
    settled: SettledFrames,
    /// Frames the last capture ran.
    capture_frames: u32,
}

impl HeadlessRenderer {
    pub fn new(volume: Arc<Volume>, options: &RenderOptions) -> Result<Self, String> {
        options.check_size()?;
        crate::gpu::probe_adapter()?;

        let mut app = App::new();
        let plugins = headless_plugins();
        if options.log {
            app.add_plugins(plugins);
        } else {
            app.add_plugins(plugins.disable::<LogPlugin>());
        }

        let target = image_target(
            &mut app,
            options.width,
            options.height,
            TextureFormat::Rgba8UnormSrgb,
        );
        let volume_for_framing = volume.clone();
        app.insert_resource(SceneSetup {
            view: options.view,
            projection: options.projection,
            target: Some(target.clone()),
        })
        .insert_resource(options.style.clone())
        .add_plugins(MedxrScenePlugins)
        .insert_resource(ShownVolume(Some(Shown {
            stats: volume.stats(),
            volume,
            series: Vec::new(),
            chosen_series: None,
            warnings: Vec::new(),
            patient: None,
        })));
        let markers: Vec<_> = options
            .spheres
            .iter()
            .map(|&(centre, radius)| {
                let world = app.world_mut();
                let mesh = world.resource_mut::<Assets<Mesh>>().add(
                    Sphere::new(radius as f32 / 1000.0)
                        .mesh()
                        .ico(5)
                        .expect("ico sphere"),
                );
                let alpha_mode = if options.sphere_opacity < 1.0 {
                    AlphaMode::Blend
                } else {
                    AlphaMode::Opaque
                };
                let base_color = MARKER_COLOR.with_alpha(options.sphere_opacity);
                let material =
                    world
                        .resource_mut::<Assets<StandardMaterial>>()
                        .add(StandardMaterial {
                            base_color,
                            unlit: true,
                            alpha_mode,
                            ..default()
                        });
                (
                    Mesh3d(mesh),
                    MeshMaterial3d(material),
                    Transform::from_translation(lps_to_bevy(centre)),
                )
            })
            .collect();
        app.world_mut().spawn_batch(markers);
        if options.frame.is_some() {
            let (centre, radius) = framing(&volume_for_framing, options);
            app.insert_resource(FramedRegion(centre, radius))
                .add_systems(
                    PostUpdate,
                    frame_region.before(crate::scene::camera::apply_orbit),
                );
        }
        let settled = finish_headless_app(&mut app);
        Ok(Self {
            app,
            target,
            settled,
            capture_frames: 0,
        })
    }

    /// A second eye `ipd_m` to the right of the scene's camera (as a headset's per-eye views),
    /// rendering the same frames into its own image of the same size: from here on each frame
    /// runs the ray-march node once per eye.
    pub fn add_right_eye(&mut self, ipd_m: f32) -> Result<RightEye, String> {
        // The scene's camera exists once the app has run.
        self.capture(None)?;
        let size = self
            .app
            .world()
            .resource::<Assets<Image>>()
            .get(&self.target)
            .map(|image| image.size())
            .ok_or("the render target is gone")?;
        let target = image_target(&mut self.app, size.x, size.y, TextureFormat::Rgba8UnormSrgb);
        let world = self.app.world_mut();
        let (left, projection) = world
            .query_filtered::<(Entity, &Projection), With<OrbitCamera>>()
            .single(world)
            .map(|(e, p)| (e, p.clone()))
            .map_err(|e| format!("render camera: {e}"))?;
        let right = world
            .spawn((
                Camera3d::default(),
                Camera {
                    order: 1,
                    ..default()
                },
                RenderTarget::Image(target.clone().into()),
                projection,
                Msaa::Off,
                bevy::core_pipeline::tonemapping::Tonemapping::None,
                bevy::core_pipeline::tonemapping::DebandDither::Disabled,
                Transform::from_xyz(ipd_m, 0.0, 0.0),
                ChildOf(left),
            ))
            .id();
        self.settled.count.store(0, Ordering::Relaxed);
        Ok(RightEye {
            left,
            right,
            target,
        })
    }

    /// The app's world, to place or change entities between captures.
    pub fn world_mut(&mut self) -> &mut World {
        self.settled.count.store(0, Ordering::Relaxed);
        self.app.world_mut()
    }

    /// Switch how the volume is drawn; the next capture waits for the new textures and pipelines.
    pub fn set_style(&mut self, style: VolumeStyle) {
        *self.app.world_mut().resource_mut::<VolumeStyle>() = style;
        self.settled.count.store(0, Ordering::Relaxed);
    }

    /// Whether the slices and the volume's textures match the current style.
    fn scene_ready(world: &mut World) -> bool {
        let wants_volume = world.resource::<VolumeStyle>().mode.is_some();
        let slices = world.query::<&SliceRender>().iter(world).count() > 0;
        let mut volumes = world.query_filtered::<
            (Option<&VolumeRendering>, Option<&VolumeTextures>),
            Without<OffscreenVolume>,
        >();
        let volume = volumes
            .iter(world)
            .any(|(r, t)| matches!((r, t), (Some(r), Some(t)) if t.built_for() == r));
        let surfaces_pending = world
            .query::<&medxr_mesh::plugin::SurfaceTask>()
            .iter(world)
            .count()
            > 0
            || world
                .query::<&medxr_segmentation::plugin::SegmentSurfaceTask>()
                .iter(world)
                .count()
                > 0;
        slices && (!wants_volume || volume) && !surfaces_pending
    }

    /// Run frames until everything is drawn (first changing the display window to `window`, if
    /// given) and return the image.
    pub fn capture(&mut self, window: Option<WindowLevel>) -> Result<RenderedFrame, String> {
        let mut window_change = window;
        let settled = self.settled.clone();
        // Once the scene is drawn, the window changes first (and the frames settle again).
        let ready = |app: &mut App| {
            let world = app.world_mut();
            let ready = Self::scene_ready(world);
            match window_change.take_if(|_| ready) {
                Some(window) => {
                    world.resource_mut::<SliceWindow>().0 = window;
                    settled.count.store(0, Ordering::Relaxed);
                    false
                }
                None => ready,
            }
        };
        let (image, frames) =
            capture_when_ready(&mut self.app, &self.target, &self.settled, ready)?.ok_or(
                format!("the renderer produced no image within {MAX_FRAMES} frames"),
            )?;
        self.capture_frames = frames;
        finish(&mut self.app, image)
    }

    /// Run frames until everything is drawn, then read back `target`: the image another camera
    /// of the app draws into (the beam's-eye view's, say).
    pub fn capture_image(&mut self, target: &Handle<Image>) -> Result<Image, String> {
        let (image, frames) = capture_when_ready(&mut self.app, target, &self.settled, |app| {
            Self::scene_ready(app.world_mut())
        })?
        .ok_or(format!(
            "the renderer produced no image within {MAX_FRAMES} frames"
        ))?;
        self.capture_frames = frames;
        Ok(image)
    }

    /// Seconds per frame over `frames` frames of the current (settled) scene, ending with a
    /// capture so all the GPU work queued is included.
    pub fn time_frames(&mut self, frames: u32) -> Result<f64, String> {
        self.capture(None)?;
        let start = std::time::Instant::now();
        for _ in 0..frames {
            self.app.update();
        }
        self.capture(None)?;
        Ok(start.elapsed().as_secs_f64() / (frames + self.capture_frames) as f64)
    }
}

fn finish(app: &mut App, image: Image) -> Result<RenderedFrame, String> {
    let world = app.world_mut();
    let (camera, transform) = world
        .query_filtered::<(&Camera, &GlobalTransform), With<OrbitCamera>>()
        .single(world)
        .map_err(|e| format!("render camera: {e}"))?;
    let clip_from_world = camera.clip_from_view() * transform.to_matrix().inverse();
    frame_of(image, clip_from_world)
}

/// A screenshot as a frame seen through `clip_from_world`.
fn frame_of(image: Image, clip_from_world: Mat4) -> Result<RenderedFrame, String> {
    let size = image.size();
    let rgba = image.data.ok_or("the screenshot has no pixel data")?;
    if rgba.len() != 4 * size.x as usize * size.y as usize {
        return Err(format!(
            "screenshot of {}x{} has {} bytes, expected RGBA8",
            size.x,
            size.y,
            rgba.len()
        ));
    }
    Ok(RenderedFrame {
        width: size.x,
        height: size.y,
        rgba,
        clip_from_world,
    })
}

/// The camera matrix the headless app's camera gets for `volume` at `options`' size and view.
pub fn camera_clip_from_world(volume: &Volume, options: &RenderOptions) -> Mat4 {
    let (center, radius) = framing(volume, options);
    let orbit = OrbitCamera::new(center, radius, options.view, options.projection);
    let mut projection = orbit.projection_component();
    projection.update(options.width as f32, options.height as f32);
    let aspect = options.width as f32 / options.height as f32;
    projection.get_clip_from_view() * orbit.transform(aspect).to_matrix().inverse()
}

/// The sphere the camera frames (Bevy world, m): the options' region, or the whole volume.
fn framing(volume: &Volume, options: &RenderOptions) -> (Vec3, f32) {
    match options.frame {
        Some((centre, radius_mm)) => (lps_to_bevy(centre), (radius_mm / 1000.0) as f32),
        None => (
            lps_to_bevy(volume.geometry.center_lps()),
            scene_radius(volume),
        ),
    }
}

/// The region a headless camera frames, kept after the scene frames the whole volume.
#[derive(Resource, Clone, Copy)]
struct FramedRegion(Vec3, f32);

fn frame_region(region: Res<FramedRegion>, mut orbits: Query<&mut OrbitCamera>) {
    for mut orbit in &mut orbits {
        orbit.focus = region.0;
        orbit.scene_radius = region.1;
        orbit.zoom = 1.0;
    }
}

/// Render with the CPU reference ray marcher (no GPU): the same camera, grid and ray parameters
/// as the GPU path.
pub fn render_frame_cpu(
    volume: Arc<Volume>,
    options: &RenderOptions,
) -> Result<RenderedFrame, String> {
    let clip_from_world = camera_clip_from_world(&volume, options);
    render_cpu_from(volume, options, clip_from_world)
}

/// The CPU reference through any camera (Bevy world metres to reverse-Z clip space).
pub fn render_cpu_from(
    volume: Arc<Volume>,
    options: &RenderOptions,
    clip_from_world: Mat4,
) -> Result<RenderedFrame, String> {
    options.check_size()?;
    let rendering = options
        .style
        .rendering(
            &volume,
            &volume.stats(),
            options.window.unwrap_or_else(|| default_window(&volume)),
        )
        .ok_or("the CPU backend ray-marches volumes; slice planes need the GPU backend")?;
    // The GPU's own limit applies there; 2048 a side is WebGPU's guaranteed minimum. The texels
    // are the GPU's on a device with 16-bit normalised textures.
    let grid = VolumeGrid::from_volume(&volume, 2048, MAX_VOLUME_TEXTURE_BYTES, true);
    let camera = RayCamera {
        world_from_clip: clip_from_world.inverse(),
        clip_from_world,
        width: options.width,
        height: options.height,
    };
    let bg = BACKGROUND.to_srgba();
    let background = [bg.red, bg.green, bg.blue].map(|c| (c * 255.0).round() as u8);
    let rgba = rendering.render_cpu(&grid, camera, background, None);
    Ok(RenderedFrame {
        width: options.width,
        height: options.height,
        rgba,
        clip_from_world,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use bevy::render::RenderStartup;
    use bevy::render::render_resource::{RenderPipelineDescriptor, VertexState};

    #[test]
    fn a_pipeline_that_fails_to_build_is_an_error_not_a_picture() {
        if let Err(reason) = crate::gpu::probe_adapter() {
            eprintln!("skipped: {reason}");
            return;
        }
        let mut app = App::new();
        app.add_plugins(headless_plugins());
        let target = image_target(&mut app, 16, 16, TextureFormat::Rgba8UnormSrgb);
        let broken = app
            .world_mut()
            .resource_mut::<Assets<Shader>>()
            .add(Shader::from_wgsl("@vertex fn vertex( -> {", "broken.wgsl"));
        app.sub_app_mut(RenderApp)
            .add_systems(RenderStartup, move |cache: Res<PipelineCache>| {
                cache.queue_render_pipeline(RenderPipelineDescriptor {
                    label: Some("deliberately_broken".into()),
                    vertex: VertexState {
                        shader: broken.clone(),
                        ..default()
                    },
                    ..default()
                });
            });
        let settled = finish_headless_app(&mut app);
        let error = capture_when_ready(&mut app, &target, &settled, |_| true)
            .expect_err("a picture was taken without the broken pipeline");
        assert!(
            error.starts_with("the GPU pipeline deliberately_broken failed to build:"),
            "{error}"
        );
    }
}
