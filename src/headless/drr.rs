//! The GPU DRR: the ray-march node's DRR mode rendered headless from a beam's source onto its
//! detector, read back as optical lengths (f32 bits packed in a linear RGBA8 target) or as the
//! grey image.

use crate::headless::{
    MAX_FRAMES, SettledFrames, capture_when_ready, finish_headless_app, headless_plugins,
    image_target,
};
use bevy::camera::RenderTarget;
use bevy::core_pipeline::tonemapping::{DebandDither, Tonemapping};
use bevy::log::LogPlugin;
use bevy::prelude::*;
use bevy::render::render_resource::TextureFormat;
use medxr_radiotherapy::beam::BeamFrame;
use medxr_radiotherapy::drr::{Detector, MuVolume};
use medxr_radiotherapy::plugin::{attenuation_volume, drr_rendering, source_camera};
use medxr_rendering::DrrShading;
use medxr_rendering::VolumeRendering;
use medxr_rendering::plugin::VolumeTextures;
use medxr_volume::plugin::{PatientVolume, VolumeAsset};
use std::sync::Arc;
use std::sync::atomic::Ordering;

/// Marks the camera standing at the beam's source.
#[derive(Component)]
struct SourceCamera;

/// A headless app that renders DRRs of one CT on the GPU.
pub struct GpuDrr {
    app: App,
    target: Handle<Image>,
    settled: SettledFrames,
    raw: bool,
    /// Frames the last capture ran.
    capture_frames: u32,
}

impl GpuDrr {
    /// `mu`: the attenuation volume (the CPU twin's, so both integrate the same field). `raw`: read
    /// back optical lengths; otherwise the display image (sRGB grey).
    pub fn new(
        mu: &MuVolume,
        detector: &Detector,
        mut shading: DrrShading,
        raw: bool,
    ) -> Result<Self, String> {
        detector.validate()?;
        crate::gpu::probe_adapter()?;
        let mut app = App::new();
        app.add_plugins(headless_plugins().disable::<LogPlugin>())
            .add_plugins((
                medxr_volume::plugin::VolumePlugin,
                medxr_rendering::plugin::VolumeRenderingPlugin,
            ));
        // Raw bits must arrive as written: a linear target, no sRGB encoding.
        let format = if raw {
            TextureFormat::Rgba8Unorm
        } else {
            TextureFormat::Rgba8UnormSrgb
        };
        let [w, h] = detector.pixels;
        let target = image_target(&mut app, w as u32, h as u32, format);
        shading.raw = raw;
        let rendering = drr_rendering(shading);
        let attenuation = attenuation_volume(mu.geometry.clone(), mu.mu.clone())?;
        let handle = app
            .world_mut()
            .resource_mut::<Assets<VolumeAsset>>()
            .add(VolumeAsset(Arc::new(attenuation)));
        app.world_mut()
            .spawn((PatientVolume(handle), rendering, Transform::default()));
        app.world_mut().spawn((
            Camera3d::default(),
            Camera {
                clear_color: ClearColorConfig::Custom(Color::NONE),
                ..default()
            },
            RenderTarget::Image(target.clone().into()),
            Msaa::Off,
            Tonemapping::None,
            DebandDither::Disabled,
            Projection::Perspective(PerspectiveProjection::default()),
            Transform::default(),
            SourceCamera,
        ));
        let settled = finish_headless_app(&mut app);
        Ok(Self {
            app,
            target,
            settled,
            raw,
            capture_frames: 0,
        })
    }

    /// Put the camera at the beam's source looking along its axis, its frustum through the
    /// detector's edges (image right = the beam's X, up = its Y).
    pub fn set_beam(&mut self, frame: &BeamFrame, detector: &Detector) {
        let world = self.app.world_mut();
        let mut cameras =
            world.query_filtered::<(&mut Transform, &mut Projection), With<SourceCamera>>();
        let (mut transform, mut projection) = cameras.single_mut(world).expect("one camera");
        (*transform, *projection) = source_camera(frame, detector);
        self.settled.count.store(0, Ordering::Relaxed);
    }

    fn ready(world: &mut World) -> bool {
        let mut q = world.query::<(&VolumeRendering, Option<&VolumeTextures>)>();
        q.iter(world)
            .any(|(r, t)| t.is_some_and(|t| t.built_for() == r))
    }

    /// Seconds per DRR over `frames` frames once the pipeline is ready, ending with a capture so
    /// the GPU work queued is included.
    pub fn time_frames(&mut self, frames: u32) -> Result<f64, String> {
        self.capture()?;
        let start = std::time::Instant::now();
        for _ in 0..frames {
            self.app.update();
        }
        self.capture()?;
        Ok(start.elapsed().as_secs_f64() / (frames + self.capture_frames) as f64)
    }

    /// Run frames until the DRR is drawn and return the target's RGBA8 bytes.
    fn capture(&mut self) -> Result<(u32, u32, Vec<u8>), String> {
        let (image, frames) =
            capture_when_ready(&mut self.app, &self.target, &self.settled, |app| {
                Self::ready(app.world_mut())
            })?
            .ok_or(format!(
                "the GPU DRR produced no image within {MAX_FRAMES} frames"
            ))?;
        self.capture_frames = frames;
        let size = image.size();
        let data = image.data.ok_or("the screenshot has no pixel data")?;
        Ok((size.x, size.y, data))
    }

    /// Optical length per pixel, row-major from the top (a renderer made with `raw`).
    pub fn optical_length(&mut self) -> Result<Vec<f32>, String> {
        if !self.raw {
            return Err("this GPU DRR renders display images; make one with raw".into());
        }
        let (_, _, bytes) = self.capture()?;
        Ok(bytes
            .chunks_exact(4)
            .map(|b| f32::from_bits(u32::from_le_bytes([b[0], b[1], b[2], b[3]])))
            .collect())
    }

    /// The grey DRR as RGBA8 sRGB (a renderer made without `raw`).
    pub fn image(&mut self) -> Result<Vec<u8>, String> {
        if self.raw {
            return Err("this GPU DRR reads back optical lengths; make one without raw".into());
        }
        Ok(self.capture()?.2)
    }
}
