//! The Bevy adapter: a `VolumeRendering` component on a volume entity becomes GPU textures in the
//! main world, and a render-world system in the `Core3d` schedule ray-marches them per view
//! between the opaque and transparent passes, stopping at and writing scene depth.

use crate::GradientOperator;
use crate::grid::{Bricks, Texels, VolumeGrid};
use crate::raycast::{Mode, RayParams};
use crate::settings::VolumeRendering;
use crate::transfer::TABLE_SIZE;
use bevy::asset::RenderAssetUsages;
use bevy::camera::visibility::RenderLayers;
use bevy::core_pipeline::core_3d::{main_opaque_pass_3d, main_transparent_pass_3d};
use bevy::core_pipeline::{Core3dSystems, FullscreenShader, schedule::Core3d};
use bevy::image::ImageSampler;
use bevy::platform::collections::HashMap;
use bevy::prelude::*;
use bevy::render::render_asset::RenderAssets;
use bevy::render::render_resource::binding_types::{
    sampler, texture_2d, texture_3d, texture_depth_2d, uniform_buffer,
};
use bevy::render::render_resource::*;
use bevy::render::renderer::{RenderContext, RenderDevice, RenderQueue, ViewQuery};
use bevy::render::texture::{CachedTexture, GpuImage, TextureCache};
use bevy::render::view::{ExtractedView, ViewDepthTexture, ViewTarget};
use bevy::render::{Extract, ExtractSchedule, Render, RenderApp, RenderStartup, RenderSystems};
use bevy::shader::ShaderDefVal;
use medxr_volume::plugin::{PatientVolume, VolumeAsset};
use std::sync::{Arc, Mutex};

/// What the device allows, learnt when the renderer starts and shared with the main world, which
/// builds the textures.
#[derive(Resource, Clone, Default)]
pub struct DeviceCaps(Arc<Mutex<Option<Caps>>>);

#[derive(Clone, Copy, Debug)]
pub struct Caps {
    pub max_texture_3d: u32,
    /// 16-bit normalised textures are filterable (otherwise intensities go to half floats).
    pub unorm16: bool,
}

impl DeviceCaps {
    pub fn get(&self) -> Option<Caps> {
        *self.0.lock().expect("caps lock")
    }
}

/// Bytes of GPU memory a volume's intensity texture may take before it is downsampled.
pub const MAX_VOLUME_TEXTURE_BYTES: usize = 2 << 30;

/// The GPU side of a volume: its grid (shared with the CPU reference) and the textures built from it.
#[derive(Component)]
pub struct VolumeTextures {
    pub grid: Arc<VolumeGrid>,
    pub bricks: Arc<Bricks>,
    pub volume: Handle<Image>,
    pub table: Handle<Image>,
    pub occupancy: Handle<Image>,
    pub gradients: Handle<Image>,
    /// A colour volume's own colour (1x1x1 for other volumes).
    pub colour: Handle<Image>,
    pub params: RayParams,
    /// The asset and settings these were built from.
    built_from: (AssetId<VolumeAsset>, VolumeRendering),
    gradients_for: Option<GradientOperator>,
}

impl VolumeTextures {
    /// The settings these textures were built for.
    pub fn built_for(&self) -> &VolumeRendering {
        &self.built_from.1
    }

    /// GPU memory of the intensity texture and of the pre-computed gradients, in bytes.
    pub fn memory(&self) -> (usize, usize) {
        (self.grid.texel_bytes().len(), self.grid.texel_count() * 4)
    }
}

/// A box of texels (as [`VolumeGrid::texels_of_box`] gives them) to write into a volume's
/// texture in place: a cut shown without uploading the volume again.
pub struct TexelBox {
    pub origin: [usize; 3],
    pub size: [usize; 3],
    pub bytes: Vec<u8>,
}

/// Texel boxes waiting for the render world, by the volume texture they go to (a
/// [`VolumeTextures::volume`]). Both worlds hold the same queue.
#[derive(Resource, Clone, Default)]
pub struct TexelEdits(pub Arc<std::sync::Mutex<Vec<(AssetId<Image>, TexelBox)>>>);

impl TexelEdits {
    pub fn push(&self, texture: AssetId<Image>, edit: TexelBox) {
        self.0
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .push((texture, edit));
    }
}

/// A volume ray-marched only for the cameras that share its render layers, and not a patient
/// volume the app's tools act on (the attenuation volume of a beam's-eye DRR, say).
#[derive(Component, Clone, Debug)]
#[require(Transform, RenderLayers)]
pub struct OffscreenVolume(pub Handle<VolumeAsset>);

pub struct VolumeRenderingPlugin;

impl Plugin for VolumeRenderingPlugin {
    fn build(&self, app: &mut App) {
        let caps = DeviceCaps::default();
        let edits = TexelEdits::default();
        app.insert_resource(caps.clone())
            .insert_resource(edits.clone())
            .add_systems(
                Update,
                adapt_quality.run_if(resource_exists::<AdaptiveQuality>),
            )
            .add_systems(
                PostUpdate,
                (configure_cameras, build_textures, drop_textures),
            );
        let shader = app
            .world_mut()
            .resource_mut::<Assets<Shader>>()
            .add(Shader::from_wgsl(
                include_str!("../../../shaders/raymarch.wgsl"),
                "shaders/raymarch.wgsl",
            ));
        let Some(render_app) = app.get_sub_app_mut(RenderApp) else {
            return;
        };
        render_app
            .insert_resource(caps)
            .insert_resource(edits)
            .insert_resource(RayMarchShader(shader))
            .init_resource::<RayMarchUniforms>()
            .init_resource::<UploadTimings>()
            .add_systems(RenderStartup, (learn_caps, init_pipeline))
            .add_systems(ExtractSchedule, extract_volumes)
            .add_systems(
                Render,
                (
                    (upload_volumes, upload_edits)
                        .chain()
                        .in_set(RenderSystems::PrepareResources),
                    prepare_draws.in_set(RenderSystems::PrepareBindGroups),
                    report_first_frames.in_set(RenderSystems::Cleanup),
                ),
            )
            .add_systems(
                Core3d,
                ray_march_pass
                    .after(main_opaque_pass_3d)
                    .before(main_transparent_pass_3d)
                    .in_set(Core3dSystems::MainPass),
            );
    }
}

/// Coarser ray steps while the camera moves or frames run over budget, full quality once it
/// rests (present the resource to turn it on).
#[derive(Resource, Clone, Debug)]
pub struct AdaptiveQuality {
    /// Frame time to stay under, in seconds (a 90 Hz headset has 11 ms).
    pub frame_budget: f32,
    /// Stillness (seconds) after which full quality returns.
    pub settle: f32,
    still_for: f32,
}

impl Default for AdaptiveQuality {
    fn default() -> Self {
        Self {
            frame_budget: 1.0 / 60.0,
            settle: 0.25,
            still_for: 0.0,
        }
    }
}

/// The largest step multiple adaptive quality uses.
pub const COARSEST_QUALITY: f32 = 4.0;

fn adapt_quality(
    time: Res<Time>,
    mut quality: ResMut<AdaptiveQuality>,
    moved: Query<(), (With<Camera3d>, Changed<GlobalTransform>)>,
    mut volumes: Query<&mut VolumeRendering>,
) {
    let dt = time.delta_secs();
    quality.still_for = if moved.is_empty() {
        quality.still_for + dt
    } else {
        0.0
    };
    for mut rendering in &mut volumes {
        // A DRR samples every voxel plane it crosses whatever the step.
        if rendering.mode == Mode::Drr {
            continue;
        }
        let scale = if quality.still_for >= quality.settle {
            1.0
        } else {
            // While moving, step coarser in proportion to how far the frame runs over budget.
            (rendering.quality_scale * (dt / quality.frame_budget).max(1.0))
                .clamp(2.0, COARSEST_QUALITY)
        };
        if rendering.quality_scale != scale {
            rendering.quality_scale = scale;
        }
    }
}

/// Rays read the scene's depth (copied out of the depth texture) and blend over single-sampled
/// colour: cameras get a copyable depth texture and no MSAA.
fn configure_cameras(
    mut commands: Commands,
    mut cameras: Query<(Entity, &mut Camera3d), Added<Camera3d>>,
) {
    for (entity, mut camera) in &mut cameras {
        let usages = TextureUsages::from_bits_truncate(camera.depth_texture_usages.0)
            | TextureUsages::COPY_SRC;
        camera.depth_texture_usages = usages.into();
        commands.entity(entity).insert(Msaa::Off);
    }
}

fn learn_caps(device: Res<RenderDevice>, caps: Res<DeviceCaps>) {
    let unorm16 = device
        .features()
        .contains(WgpuFeatures::TEXTURE_FORMAT_16BIT_NORM);
    *caps.0.lock().expect("caps lock") = Some(Caps {
        max_texture_3d: device.limits().max_texture_dimension_3d,
        unorm16,
    });
    if !unorm16 {
        info!(
            "16-bit normalised textures are unavailable: volume intensities are stored as half floats"
        );
    }
}

fn image(
    size: [usize; 3],
    dimension: TextureDimension,
    data: Vec<u8>,
    format: TextureFormat,
) -> Image {
    let mut image = Image::new(
        extent(size),
        dimension,
        data,
        format,
        RenderAssetUsages::RENDER_WORLD,
    );
    image.sampler = ImageSampler::linear();
    image
}

fn extent(size: [usize; 3]) -> Extent3d {
    Extent3d {
        width: size[0] as u32,
        height: size[1] as u32,
        depth_or_array_layers: size[2] as u32,
    }
}

/// The texture format that reads the grid's texels as its raw values: the volume's own type
/// where it is used as it is, else 16-bit steps (as half floats where the device has no 16-bit
/// normalised textures).
fn texture_format(grid: &VolumeGrid, unorm16: bool) -> TextureFormat {
    use medxr_volume::Voxels;
    match &grid.texels {
        Texels::Stored(volume) => match volume.voxels {
            Voxels::U8(_) => TextureFormat::R8Unorm,
            Voxels::I8(_) => TextureFormat::R8Snorm,
            Voxels::U16(_) => TextureFormat::R16Unorm,
            Voxels::I16(_) => TextureFormat::R16Snorm,
            _ => unreachable!("the grid uses 8- and 16-bit voxels as they are"),
        },
        Texels::Quantized(_) if unorm16 => TextureFormat::R16Unorm,
        Texels::Quantized(_) => TextureFormat::R16Float,
    }
}

/// Each write to a volume texture carries at most this many bytes (whole planes): the staging
/// copy the queue makes stays small.
const UPLOAD_SLAB_BYTES: usize = 16 << 20;

/// Fill each newly prepared volume texture from its grid's texels, a slab of planes at a time.
fn upload_volumes(
    volumes: Option<Res<ExtractedVolumes>>,
    images: Res<RenderAssets<GpuImage>>,
    device: Res<RenderDevice>,
    queue: Res<RenderQueue>,
    mut uploaded: Local<bevy::platform::collections::HashSet<AssetId<Image>>>,
    mut timings: ResMut<UploadTimings>,
) {
    let Some(volumes) = volumes else { return };
    uploaded.retain(|id| volumes.0.iter().any(|v| v.volume == *id));
    for v in &volumes.0 {
        if uploaded.contains(&v.volume) {
            continue;
        }
        let Some(image) = images.get(v.volume) else {
            continue;
        };
        let start = std::time::Instant::now();
        upload_grid(
            &device,
            &queue,
            &image.texture,
            image.texture_descriptor.format,
            &v.grid,
        );
        timings
            .0
            .push((start, start.elapsed(), v.grid.texel_bytes().len()));
        uploaded.insert(v.volume);
    }
}

/// Write the waiting texel boxes into their volume textures (those not on the GPU yet wait).
fn upload_edits(
    edits: Res<TexelEdits>,
    images: Res<RenderAssets<GpuImage>>,
    queue: Res<RenderQueue>,
) {
    let mut waiting = edits
        .0
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    waiting.retain(|(texture, edit)| {
        let Some(image) = images.get(*texture) else {
            return true;
        };
        write_box(
            &queue,
            &image.texture,
            image.texture_descriptor.format,
            edit.origin,
            edit.size,
            &edit.bytes,
        );
        false
    });
}

/// Write `bytes` (the grid's texels, i fastest) into the box of `texture` at `origin` of
/// `size`; quantised 16-bit steps go in as half floats of the same normalised value where the
/// texture is `R16Float`.
fn write_box(
    queue: &RenderQueue,
    texture: &Texture,
    format: TextureFormat,
    origin: [usize; 3],
    size: [usize; 3],
    bytes: &[u8],
) {
    let half: Vec<u8>;
    let data = if format == TextureFormat::R16Float {
        half = bytemuck::cast_slice::<u8, u16>(bytes)
            .iter()
            .flat_map(|&q| {
                half::f16::from_f32(q as f32 / 65535.0)
                    .to_bits()
                    .to_le_bytes()
            })
            .collect();
        &half
    } else {
        bytes
    };
    let [nx, ny, nz] = size;
    let texel = data.len() / (nx * ny * nz).max(1);
    let mut target = texture.as_image_copy();
    target.origin = Origin3d {
        x: origin[0] as u32,
        y: origin[1] as u32,
        z: origin[2] as u32,
    };
    queue.write_texture(
        target,
        data,
        TexelCopyBufferLayout {
            offset: 0,
            bytes_per_row: Some((nx * texel) as u32),
            rows_per_image: Some(ny as u32),
        },
        extent(size),
    );
}

/// Volume textures uploaded this frame: when the upload began, how long it took, its bytes.
#[derive(Resource, Default)]
struct UploadTimings(Vec<(std::time::Instant, std::time::Duration, usize)>);

/// Once the frame that uploaded a volume has been submitted: the upload's time and the time to
/// that first frame drawn with it.
fn report_first_frames(mut timings: ResMut<UploadTimings>) {
    for (start, upload, bytes) in timings.0.drain(..) {
        info!(
            "volume texture uploaded in {:.3} s ({:.0} MB); first frame with it submitted {:.3} s after the upload began",
            upload.as_secs_f64(),
            bytes as f64 / 1e6,
            start.elapsed().as_secs_f64()
        );
    }
}

fn upload_grid(
    device: &RenderDevice,
    queue: &RenderQueue,
    texture: &Texture,
    format: TextureFormat,
    grid: &VolumeGrid,
) {
    let [nx, ny, nz] = grid.size;
    let bytes = grid.texel_bytes();
    let texel = bytes.len() / grid.texel_count();
    let plane = nx * ny * texel;
    let planes_per_slab = (UPLOAD_SLAB_BYTES / plane).max(1);
    for first in (0..nz).step_by(planes_per_slab) {
        let last = (first + planes_per_slab).min(nz);
        write_box(
            queue,
            texture,
            format,
            [0, 0, first],
            [nx, ny, last - first],
            &bytes[first * plane..last * plane],
        );
        // Each write is staged in memory until a submission has run: submit and wait, so
        // one slab's staging is alive at a time instead of a copy of the whole volume.
        queue.submit([]);
        if let Err(e) = device.poll(PollType::wait_indefinitely()) {
            warn!("waiting for a volume upload: {e}");
        }
    }
}

/// (Re)build a volume's textures when its asset or its rendering settings change; the
/// intensities only when the asset does, the gradients only when they are asked for.
fn build_textures(
    mut commands: Commands,
    caps: Res<DeviceCaps>,
    volumes: Res<Assets<VolumeAsset>>,
    mut images: ResMut<Assets<Image>>,
    mut query: Query<(
        Entity,
        AnyOf<(&PatientVolume, &OffscreenVolume)>,
        &VolumeRendering,
        Option<&mut VolumeTextures>,
    )>,
) {
    let Some(caps) = caps.get() else { return };
    for (entity, (patient, offscreen), rendering, textures) in &mut query {
        let Some(handle) = patient.map(|p| &p.0).or(offscreen.map(|o| &o.0)) else {
            continue;
        };
        let Some(asset) = volumes.get(handle) else {
            continue;
        };
        let key = (handle.id(), rendering.clone());
        if textures.as_ref().is_some_and(|t| t.built_from == key) {
            continue;
        }
        let fresh = textures.as_ref().is_none_or(|t| t.built_from.0 != key.0);
        let (grid, bricks, volume, colour) = match (&textures, fresh) {
            (Some(t), false) => (
                t.grid.clone(),
                t.bricks.clone(),
                t.volume.clone(),
                t.colour.clone(),
            ),
            _ => {
                let grid = VolumeGrid::from_volume(
                    &asset.0,
                    caps.max_texture_3d as usize,
                    MAX_VOLUME_TEXTURE_BYTES,
                    caps.unorm16,
                );
                if grid.downsampled > 1 {
                    warn!(
                        "{} exceeds the GPU's 3D texture limits ({} a side, {} MiB): rendering it averaged {}x down to {}x{}x{}",
                        asset.0.description,
                        caps.max_texture_3d,
                        MAX_VOLUME_TEXTURE_BYTES >> 20,
                        grid.downsampled,
                        grid.size[0],
                        grid.size[1],
                        grid.size[2]
                    );
                }
                // Filled from the grid's texels in the render world (upload_volumes), so the
                // voxels are never copied whole on the way to the GPU.
                let mut texture = Image::new_uninit(
                    extent(grid.size),
                    TextureDimension::D3,
                    texture_format(&grid, caps.unorm16),
                    RenderAssetUsages::RENDER_WORLD,
                );
                texture.sampler = ImageSampler::linear();
                let volume = images.add(texture);
                let (size, texels) = match &grid.colour {
                    Some(texels) => (grid.size, bytemuck::cast_slice(texels).to_vec()),
                    None => ([1, 1, 1], vec![255; 4]),
                };
                let colour = images.add(image(
                    size,
                    TextureDimension::D3,
                    texels,
                    TextureFormat::Rgba8UnormSrgb,
                ));
                let bricks = Arc::new(grid.bricks());
                (Arc::new(grid), bricks, volume, colour)
            }
        };
        let params = rendering.params(&grid);
        let classification = rendering.classify(&grid, &bricks);
        let table_bytes = classification
            .table
            .iter()
            .flatten()
            .flat_map(|h| h.to_bits().to_le_bytes())
            .collect();
        let table = images.add(image(
            [TABLE_SIZE, 1, 1],
            TextureDimension::D2,
            table_bytes,
            TextureFormat::Rgba16Float,
        ));
        let mut occupancy_image = image(
            bricks.size,
            TextureDimension::D3,
            classification
                .occupancy
                .iter()
                .flat_map(|level| level.to_le_bytes())
                .collect(),
            TextureFormat::R16Uint,
        );
        occupancy_image.sampler = ImageSampler::nearest();
        let occupancy = images.add(occupancy_image);
        let wanted = rendering
            .precomputed_gradients
            .then_some(rendering.gradient);
        let kept = textures
            .as_ref()
            .filter(|t| !fresh && t.gradients_for == wanted)
            .map(|t| t.gradients.clone());
        let gradients = kept.unwrap_or_else(|| {
            let (size, bytes) = match wanted {
                Some(op) => (
                    grid.size,
                    grid.precomputed_gradients(op)
                        .into_iter()
                        .flatten()
                        .map(|b| b as u8)
                        .collect(),
                ),
                None => ([1, 1, 1], vec![0; 4]),
            };
            images.add(image(
                size,
                TextureDimension::D3,
                bytes,
                TextureFormat::Rgba8Snorm,
            ))
        });
        commands.entity(entity).insert(VolumeTextures {
            grid,
            bricks,
            volume,
            table,
            occupancy,
            gradients,
            colour,
            params,
            built_from: key,
            gradients_for: wanted,
        });
    }
}

/// A volume no longer ray-marched (its rendering component removed) gives its textures up.
fn drop_textures(
    mut commands: Commands,
    unrendered: Query<Entity, (With<VolumeTextures>, Without<VolumeRendering>)>,
) {
    for entity in &unrendered {
        commands.entity(entity).remove::<VolumeTextures>();
    }
}

/// A volume as the render world draws it.
#[derive(Clone)]
struct ExtractedVolume {
    volume: AssetId<Image>,
    /// What the volume texture is filled with.
    grid: Arc<VolumeGrid>,
    table: AssetId<Image>,
    occupancy: AssetId<Image>,
    gradients: AssetId<Image>,
    colour: AssetId<Image>,
    params: RayParams,
    world_from_tex: Mat4,
    gradient_to_world: Mat3,
    size: Vec3,
    bricks: Vec3,
    brick: Vec3,
    /// Drawn only by views sharing one of these.
    layers: RenderLayers,
}

#[derive(Resource, Default)]
struct ExtractedVolumes(Vec<ExtractedVolume>);

fn extract_volumes(
    mut commands: Commands,
    query: Extract<
        Query<(
            &VolumeTextures,
            Option<&GlobalTransform>,
            Option<&RenderLayers>,
        )>,
    >,
) {
    let volumes = query
        .iter()
        .map(|(t, transform, layers)| {
            let placed = transform.map_or(Mat4::IDENTITY, GlobalTransform::to_matrix);
            let world_from_tex = placed * t.grid.world_from_tex;
            let grid = &t.grid;
            ExtractedVolume {
                volume: t.volume.id(),
                grid: t.grid.clone(),
                table: t.table.id(),
                occupancy: t.occupancy.id(),
                gradients: t.gradients.id(),
                colour: t.colour.id(),
                params: t.params,
                world_from_tex,
                gradient_to_world: Mat3::from_mat4(placed) * grid.gradient_to_world(),
                size: Vec3::new(
                    grid.size[0] as f32,
                    grid.size[1] as f32,
                    grid.size[2] as f32,
                ),
                bricks: Vec3::from_array(t.bricks.size.map(|n| n as f32)),
                brick: Vec3::from_array(t.bricks.voxels.map(|n| n as f32)),
                layers: layers.cloned().unwrap_or_default(),
            }
        })
        .collect();
    commands.insert_resource(ExtractedVolumes(volumes));
}

/// The shader's uniform (`RayMarch` in raymarch.wgsl), field for field.
#[derive(Clone, ShaderType)]
struct RayMarchUniform {
    clip_from_world: Mat4,
    world_from_clip: Mat4,
    tex_from_world: Mat4,
    gradient_to_world: Mat3,
    iso_color: Vec3,
    step: f32,
    size: Vec3,
    opacity_exponent: f32,
    bricks: Vec3,
    iso: f32,
    window: Vec2,
    viewport_origin: Vec2,
    viewport_size: Vec2,
    ambient: f32,
    diffuse: f32,
    specular: f32,
    shininess: f32,
    flags: u32,
    clip_count: u32,
    crop_lo: Vec3,
    crop_hi: Vec3,
    clip_planes: [Vec4; crate::raycast::MAX_CLIP_PLANES],
    /// DRR: unused, gamma, attenuation at intensities 0 and 1.
    drr: Vec4,
    brick: Vec3,
    /// Raw texel to normalised intensity: scale, offset.
    texel_map: Vec2,
}

#[derive(Resource, Default)]
struct RayMarchUniforms(DynamicUniformBuffer<RayMarchUniform>);

#[derive(Resource)]
struct RayMarchShader(Handle<Shader>);

#[derive(Resource)]
struct RayMarchPipeline {
    layout: BindGroupLayoutDescriptor,
    sampler: Sampler,
    shader: Handle<Shader>,
    fullscreen: VertexState,
    ids: HashMap<PipelineKey, CachedRenderPipelineId>,
}

fn init_pipeline(
    mut commands: Commands,
    device: Res<RenderDevice>,
    fullscreen: Res<FullscreenShader>,
    shader: Res<RayMarchShader>,
) {
    let layout = BindGroupLayoutDescriptor::new(
        "ray_march_layout",
        &BindGroupLayoutEntries::sequential(
            ShaderStages::FRAGMENT,
            (
                uniform_buffer::<RayMarchUniform>(true),
                texture_3d(TextureSampleType::Float { filterable: true }),
                sampler(SamplerBindingType::Filtering),
                texture_2d(TextureSampleType::Float { filterable: true }),
                texture_3d(TextureSampleType::Uint),
                texture_3d(TextureSampleType::Float { filterable: true }),
                texture_depth_2d(),
                texture_3d(TextureSampleType::Float { filterable: true }),
            ),
        ),
    );
    let sampler = device.create_sampler(&SamplerDescriptor {
        label: Some("ray_march_sampler"),
        mag_filter: FilterMode::Linear,
        min_filter: FilterMode::Linear,
        ..default()
    });
    commands.insert_resource(RayMarchPipeline {
        layout,
        sampler,
        shader: shader.0.clone(),
        fullscreen: fullscreen.to_vertex_state(),
        ids: HashMap::default(),
    });
}

impl RayMarchPipeline {
    /// The pipeline for a view's colour format (HDR views and image targets differ) and a
    /// volume's mode and shading.
    fn id(&mut self, cache: &PipelineCache, key: PipelineKey) -> CachedRenderPipelineId {
        *self.ids.entry(key).or_insert_with(|| {
            cache.queue_render_pipeline(RenderPipelineDescriptor {
                label: Some("ray_march_pipeline".into()),
                layout: vec![self.layout.clone()],
                vertex: self.fullscreen.clone(),
                fragment: Some(FragmentState {
                    shader: self.shader.clone(),
                    entry_point: Some("fragment".into()),
                    shader_defs: vec![
                        ShaderDefVal::UInt("RAY_MODE".into(), key.mode),
                        ShaderDefVal::UInt("GRADIENT_OP".into(), key.gradient),
                        ShaderDefVal::UInt("RAY_FLAGS".into(), key.flags),
                    ],
                    targets: vec![Some(ColorTargetState {
                        format: key.format,
                        // Premultiplied colour over what the opaque pass drew; a DRR is a whole
                        // image (and its raw form is bits that must arrive unblended).
                        blend: (key.mode != Mode::Drr.id())
                            .then_some(BlendState::PREMULTIPLIED_ALPHA_BLENDING),
                        write_mask: ColorWrites::ALL,
                    })],
                }),
                depth_stencil: Some(DepthStencilState {
                    format: TextureFormat::Depth32Float,
                    depth_write_enabled: Some(true),
                    // Rays stop at the scene's depth themselves; every fragment writes its own.
                    depth_compare: Some(CompareFunction::Always),
                    stencil: default(),
                    bias: default(),
                }),
                ..default()
            })
        })
    }
}

/// What one view draws: its copy of the scene depth and a bind group per volume.
#[derive(Component)]
struct RayMarchDraws {
    depth_copy: CachedTexture,
    /// The camera's viewport (x, y, width, height in pixels).
    viewport: UVec4,
    /// Per volume: its pipeline, bind group and uniform offset.
    draws: Vec<(CachedRenderPipelineId, BindGroup, u32)>,
}

/// The switches the uniform carries (bits as in the shader's FLAG_*).
fn runtime_flags(p: &RayParams) -> u32 {
    (p.skip_empty as u32) << 2 | (p.jitter as u32) << 3 | (p.drr.raw as u32) << 4
}

/// What a pipeline is specialised to: the colour format, the mode, the gradient operator and the
/// shading switches (constants in the shader, so each pipeline carries only its own code).
#[derive(Clone, Copy, PartialEq, Eq, Hash)]
struct PipelineKey {
    format: TextureFormat,
    mode: u32,
    gradient: u32,
    flags: u32,
}

impl PipelineKey {
    fn new(format: TextureFormat, p: &RayParams) -> Self {
        Self {
            format,
            mode: p.mode.id(),
            gradient: p.gradient.id(),
            flags: (p.shading as u32) | (p.precomputed as u32) << 1 | (p.colour as u32) << 5,
        }
    }
}

#[allow(clippy::too_many_arguments)]
fn prepare_draws(
    mut commands: Commands,
    volumes: Option<Res<ExtractedVolumes>>,
    views: Query<(
        Entity,
        &ExtractedView,
        &ViewTarget,
        &ViewDepthTexture,
        Option<&RenderLayers>,
    )>,
    images: Res<RenderAssets<GpuImage>>,
    pipeline: Option<ResMut<RayMarchPipeline>>,
    cache: Res<PipelineCache>,
    mut uniforms: ResMut<RayMarchUniforms>,
    mut texture_cache: ResMut<TextureCache>,
    device: Res<RenderDevice>,
    queue: Res<RenderQueue>,
) {
    let (Some(volumes), Some(mut pipeline)) = (volumes, pipeline) else {
        return;
    };
    uniforms.0.clear();
    let mut per_view = Vec::new();
    for (entity, view, target, depth, view_layers) in &views {
        let view_layers = view_layers.cloned().unwrap_or_default();
        let ready: Vec<_> = volumes
            .0
            .iter()
            .filter(|v| v.layers.intersects(&view_layers))
            .filter_map(|v| {
                Some((
                    v,
                    images.get(v.volume)?,
                    images.get(v.table)?,
                    images.get(v.occupancy)?,
                    images.get(v.gradients)?,
                    images.get(v.colour)?,
                ))
            })
            .collect();
        if ready.is_empty() {
            commands.entity(entity).remove::<RayMarchDraws>();
            continue;
        }
        let clip_from_world = view
            .clip_from_world
            .unwrap_or_else(|| view.clip_from_view * view.world_from_view.to_matrix().inverse());
        let world_from_clip = clip_from_world.inverse();
        let mut offsets = Vec::new();
        let format = target.main_texture_format();
        for (v, ..) in &ready {
            let p = &v.params;
            let id = pipeline.id(&cache, PipelineKey::new(format, p));
            offsets.push((
                id,
                uniforms.0.push(&RayMarchUniform {
                    clip_from_world,
                    world_from_clip,
                    tex_from_world: v.world_from_tex.inverse(),
                    gradient_to_world: v.gradient_to_world,
                    iso_color: p.iso_color,
                    step: p.step,
                    size: v.size,
                    opacity_exponent: p.opacity_exponent,
                    bricks: v.bricks,
                    iso: p.iso,
                    window: p.window,
                    viewport_origin: Vec2::new(view.viewport.x as f32, view.viewport.y as f32),
                    viewport_size: Vec2::new(view.viewport.z as f32, view.viewport.w as f32),
                    ambient: p.phong.ambient,
                    diffuse: p.phong.diffuse,
                    specular: p.phong.specular,
                    shininess: p.phong.shininess,
                    flags: runtime_flags(p),
                    clip_count: p.clip_count,
                    crop_lo: p.crop[0],
                    crop_hi: p.crop[1],
                    clip_planes: p.clip_planes,
                    drr: Vec4::new(0.0, p.drr.gamma, p.drr.range.x, p.drr.range.y),
                    brick: v.brick,
                    texel_map: Vec2::from_array(v.grid.texel_map),
                }),
            ));
        }
        let size = depth.texture.size();
        let depth_copy = texture_cache.get(
            &device,
            TextureDescriptor {
                label: Some("ray_march_scene_depth"),
                size,
                mip_level_count: 1,
                sample_count: 1,
                dimension: TextureDimension::D2,
                format: TextureFormat::Depth32Float,
                usage: TextureUsages::TEXTURE_BINDING | TextureUsages::COPY_DST,
                view_formats: &[],
            },
        );
        let textures: Vec<_> = ready.iter().map(|r| (r.1, r.2, r.3, r.4, r.5)).collect();
        per_view.push((entity, view.viewport, textures, offsets, depth_copy));
    }
    uniforms.0.write_buffer(&device, &queue);
    let Some(binding) = uniforms.0.binding() else {
        return;
    };
    let layout = cache.get_bind_group_layout(&pipeline.layout);
    for (entity, viewport, textures, offsets, depth_copy) in per_view {
        let draws = textures
            .into_iter()
            .zip(offsets)
            .map(
                |((volume, table, occupancy, gradients, colour), (id, offset))| {
                    let group = device.create_bind_group(
                        "ray_march_bind_group",
                        &layout,
                        &BindGroupEntries::sequential((
                            binding.clone(),
                            &volume.texture_view,
                            &pipeline.sampler,
                            &table.texture_view,
                            &occupancy.texture_view,
                            &gradients.texture_view,
                            &depth_copy.default_view,
                            &colour.texture_view,
                        )),
                    );
                    (id, group, offset)
                },
            )
            .collect();
        commands.entity(entity).insert(RayMarchDraws {
            depth_copy,
            viewport,
            draws,
        });
    }
}

fn ray_march_pass(
    view: ViewQuery<(&ViewTarget, &ViewDepthTexture, &RayMarchDraws)>,
    cache: Res<PipelineCache>,
    mut ctx: RenderContext,
) {
    let (target, depth, draws) = view.into_inner();
    ctx.command_encoder().copy_texture_to_texture(
        depth.texture.as_image_copy(),
        draws.depth_copy.texture.as_image_copy(),
        depth.texture.size(),
    );
    let mut pass = ctx
        .command_encoder()
        .begin_render_pass(&RenderPassDescriptor {
            label: Some("ray_march_pass"),
            color_attachments: &[Some(target.get_color_attachment())],
            depth_stencil_attachment: Some(RenderPassDepthStencilAttachment {
                view: depth.view(),
                depth_ops: Some(Operations {
                    load: LoadOp::Load,
                    store: StoreOp::Store,
                }),
                stencil_ops: None,
            }),
            timestamp_writes: None,
            occlusion_query_set: None,
            multiview_mask: None,
        });
    let v = draws.viewport.as_vec4();
    pass.set_viewport(v.x, v.y, v.z, v.w, 0.0, 1.0);
    for (id, group, offset) in &draws.draws {
        // A pipeline still compiling skips its volume this frame.
        let Some(pipeline) = cache.get_render_pipeline(*id) else {
            continue;
        };
        pass.set_pipeline(pipeline);
        pass.set_bind_group(0, group, &[*offset]);
        pass.draw(0..3, 0..1);
    }
}
