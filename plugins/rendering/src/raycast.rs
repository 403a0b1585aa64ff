//! The CPU reference ray marcher: the same ray setup, sampling, classification, shading and
//! compositing as `shaders/raymarch.wgsl`, step for step, so the GPU image can be checked against
//! it and `medxr render --backend cpu` can stand in where no GPU exists.

use crate::gradient::GradientOperator;
use crate::grid::{Bricks, GRADIENT_EPSILON, VolumeGrid, trilinear};
use crate::transfer::{TABLE_SIZE, TransferFunction, srgb_to_linear};
use glam::{Mat3, Mat4, Vec2, Vec3, Vec4, Vec4Swizzles};
use half::f16;
use rayon::prelude::*;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Mode {
    /// Direct volume rendering: front-to-back compositing through the transfer function.
    Dvr,
    /// Maximum intensity projection.
    Mip,
    /// Minimum intensity projection.
    MinIp,
    /// Mean along the ray (a ray sum normalised by its length).
    Average,
    /// First crossing of the iso value, refined by bisection.
    Iso,
    /// A digitally reconstructed radiograph of an attenuation volume: summed along the ray by
    /// Joseph's method (a sample per voxel plane). GPU only here: its CPU twin, with the same sampling, is
    /// `medxr_radiotherapy::drr`, and the headless DRR tests hold the two together.
    Drr,
}

impl Mode {
    pub const ALL: [Mode; 5] = [Self::Dvr, Self::Mip, Self::MinIp, Self::Average, Self::Iso];

    pub fn id(self) -> u32 {
        self as u32
    }

    pub fn name(self) -> &'static str {
        match self {
            Self::Dvr => "dvr",
            Self::Mip => "mip",
            Self::MinIp => "minip",
            Self::Average => "average",
            Self::Iso => "iso",
            Self::Drr => "drr",
        }
    }
}

/// Phong coefficients (eqs. 3-6 of the gradients paper) for a white headlight.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Phong {
    pub ambient: f32,
    pub diffuse: f32,
    pub specular: f32,
    pub shininess: f32,
}

impl Default for Phong {
    fn default() -> Self {
        Self {
            ambient: 0.3,
            diffuse: 0.7,
            specular: 0.25,
            shininess: 24.0,
        }
    }
}

/// Everything a ray needs besides the volume and the camera; the GPU uniform carries the same.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RayParams {
    pub mode: Mode,
    /// Ray step in world metres.
    pub step: f32,
    /// Step length over the 1 mm the transfer function's opacities are given for.
    pub opacity_exponent: f32,
    /// Iso value, normalised intensity.
    pub iso: f32,
    /// Linear colour of the isosurface.
    pub iso_color: Vec3,
    /// Grey window (normalised intensities) for the projection modes.
    pub window: Vec2,
    pub shading: bool,
    pub gradient: GradientOperator,
    /// Read gradients from the pre-computed gradient grid instead of the volume.
    pub precomputed: bool,
    pub phong: Phong,
    pub skip_empty: bool,
    pub jitter: bool,
    /// Crop box in texture coordinates (low and high corners).
    pub crop: [Vec3; 2],
    /// Clip planes in texture coordinates: a point t is kept where dot(xyz, t) >= w.
    pub clip_planes: [Vec4; MAX_CLIP_PLANES],
    pub clip_count: u32,
    pub drr: DrrParams,
    /// Colour DVR and isosurfaces with the voxels' own colour (the grid has it); the transfer
    /// function then gives the opacity alone.
    pub colour: bool,
}

/// What the DRR mode needs: the volume holds attenuation (1/mm, built by the radiotherapy
/// plugin with its tissue weights and beam hardening), summed along the ray; the display gamma,
/// and whether to write the optical length itself (its f32 bits in the four 8-bit channels of a
/// linear RGBA8 target) instead of a grey level.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DrrParams {
    pub gamma: f32,
    /// Physical values at normalised intensity 0 and 1.
    pub range: Vec2,
    pub raw: bool,
}

/// Clip planes a volume can have at once.
pub const MAX_CLIP_PLANES: usize = 4;

/// Bisection steps that refine an isosurface hit: the error is 1/64 of a ray step.
pub const ISO_BISECTIONS: u32 = 6;
/// MIP and MinIP rays first read every this many of their samples, to skip from their entry the
/// bricks that cannot beat those.
pub const PROJECTION_SEED_STRIDE: u32 = 16;
/// How far (in 16-bit steps) a MIP brick's bound lies above its maximum, and a MinIP brick's
/// below its minimum.
pub const OCCUPANCY_MARGIN: u16 = 64;
/// MIP and MinIP rays take this many samples per brick test.
pub const PROJECTION_RUN: u32 = 2;
/// Accumulated opacity at which a ray stops.
pub const OPAQUE: f32 = 0.99;
/// Accumulated opacity at which a DVR ray writes its depth.
pub const DEPTH_OPACITY: f32 = 0.5;

impl RayParams {
    /// Defaults for a grid: half-voxel steps (scaled by `quality_scale`, > 1 for faster, coarser
    /// frames) and the volume's own window.
    pub fn new(mode: Mode, grid: &VolumeGrid, window_hu: (f64, f64), quality_scale: f32) -> Self {
        let step_mm = 0.5 * grid.min_spacing() as f32 * quality_scale;
        Self {
            mode,
            step: step_mm / 1000.0,
            opacity_exponent: step_mm,
            iso: grid.normalised(300.0),
            iso_color: Vec3::new(
                srgb_to_linear(0.93),
                srgb_to_linear(0.88),
                srgb_to_linear(0.78),
            ),
            window: Vec2::new(grid.normalised(window_hu.0), grid.normalised(window_hu.1)),
            shading: true,
            gradient: GradientOperator::Central,
            precomputed: false,
            phong: Phong::default(),
            skip_empty: true,
            jitter: true,
            crop: [Vec3::ZERO, Vec3::ONE],
            clip_planes: [Vec4::ZERO; MAX_CLIP_PLANES],
            clip_count: 0,
            drr: DrrParams {
                gamma: 1.0,
                range: Vec2::new(grid.lo as f32, grid.hi as f32),
                raw: false,
            },
            colour: grid.colour.is_some(),
        }
    }
}

/// What the mode needs from the grid besides its intensities, built when the transfer function,
/// iso value or mode changes (the GPU uploads the same arrays as textures).
pub struct Classification {
    pub table: Vec<[f16; 4]>,
    pub bricks: [usize; 3],
    pub brick_voxels: [usize; 3],
    /// Per brick: 1 to march and 0 to skip (DVR, isosurface), or the normalised 16-bit bound
    /// a ray must beat to march it (MIP, MinIP).
    pub occupancy: Vec<u16>,
}

impl Classification {
    pub fn new(
        grid: &VolumeGrid,
        bricks: &Bricks,
        tf: &TransferFunction,
        params: &RayParams,
    ) -> Self {
        let table = tf.table(grid.lo, grid.hi);
        let occupancy = match params.mode {
            // A brick is visible where any table entry its values can interpolate between is.
            Mode::Dvr => bricks.occupancy(|lo, hi| {
                let first = ((lo * TABLE_SIZE as f32 - 0.5).floor().max(0.0)) as usize;
                let last =
                    ((hi * TABLE_SIZE as f32 - 0.5).ceil().max(0.0) as usize).min(TABLE_SIZE - 1);
                table[first.min(last)..=last]
                    .iter()
                    .any(|e| e[3].to_f32() > 0.0)
            }),
            Mode::Iso => bricks.occupancy(|_, hi| hi >= params.iso),
            // A brick's maximum (raised by a margin) for MIP, its minimum (lowered) for MinIP: a
            // ray skips bricks strictly below (above) what it has seen, so the first sample of
            // its extreme, which sets its depth, is never skipped. The margin, 1/1024 of the
            // range, covers GPUs that filter 16-bit texels at half-float precision.
            Mode::Mip => bricks
                .max
                .iter()
                .map(|&hi| sixteen_bit_bound(hi, OCCUPANCY_MARGIN as i32))
                .collect(),
            Mode::MinIp => bricks
                .min
                .iter()
                .map(|&lo| sixteen_bit_bound(lo, -(OCCUPANCY_MARGIN as i32)))
                .collect(),
            Mode::Average | Mode::Drr => vec![1; bricks.min.len()],
        };
        Self {
            table,
            bricks: bricks.size,
            brick_voxels: bricks.voxels,
            occupancy,
        }
    }

    /// Linear interpolation of the table at u, clamped to its ends (a GPU linear sampler).
    pub fn lookup(&self, u: f32) -> Vec4 {
        let x = (u * TABLE_SIZE as f32 - 0.5).clamp(0.0, (TABLE_SIZE - 1) as f32);
        let i0 = x.floor() as usize;
        let i1 = (i0 + 1).min(TABLE_SIZE - 1);
        let f = x - i0 as f32;
        let entry = |i: usize| Vec4::from_array(self.table[i].map(f16::to_f32));
        entry(i0).lerp(entry(i1), f)
    }
}

/// A normalised intensity in 16-bit steps moved by `margin` steps, as the occupancy texture
/// holds brick bounds.
fn sixteen_bit_bound(u: f32, margin: i32) -> u16 {
    ((u * 65535.0).round() as i32 + margin).clamp(0, 65535) as u16
}

/// The camera: `world_from_clip` turns pixels into rays, `clip_from_world` hit points into depth.
#[derive(Clone, Copy, Debug)]
pub struct RayCamera {
    pub world_from_clip: Mat4,
    pub clip_from_world: Mat4,
    pub width: u32,
    pub height: u32,
}

/// One pixel's result: premultiplied linear colour and the depth (reverse-Z NDC) it writes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Fragment {
    pub color: Vec4,
    pub depth: f32,
}

/// The jitter of a pixel's ray start, a fraction of a step (PCG hash, as in the shader).
pub fn jitter(x: u32, y: u32) -> f32 {
    let state = (x.wrapping_mul(1973).wrapping_add(y.wrapping_mul(9277)))
        .wrapping_mul(747_796_405)
        .wrapping_add(2_891_336_453);
    let word = ((state >> ((state >> 28) + 4)) ^ state).wrapping_mul(277_803_737);
    let hash = (word >> 22) ^ word;
    (hash >> 8) as f32 / 16_777_216.0
}

/// Entry and exit of a ray (texture space) through the box [lo, hi]; `None` if it misses.
fn slab(origin: Vec3, dir: Vec3, lo: Vec3, hi: Vec3) -> (f32, f32) {
    let inv = Vec3::ONE / dir;
    let (a, b) = ((lo - origin) * inv, (hi - origin) * inv);
    (a.min(b).max_element(), a.max(b).min_element())
}

/// A direction component too small to divide by is replaced by this, keeping its sign.
const MIN_DIRECTION: f32 = 1e-12;

fn safe_direction(d: Vec3) -> Vec3 {
    let fix = |c: f32| {
        if c.abs() < MIN_DIRECTION {
            if c < 0.0 {
                -MIN_DIRECTION
            } else {
                MIN_DIRECTION
            }
        } else {
            c
        }
    };
    Vec3::new(fix(d.x), fix(d.y), fix(d.z))
}

pub struct CpuRenderer<'a> {
    grid: &'a VolumeGrid,
    classification: &'a Classification,
    gradients: Option<&'a [[i8; 4]]>,
    params: RayParams,
    camera: RayCamera,
    /// The grid's matrices, inverted once rather than per ray or per shaded sample.
    tex_from_world: Mat4,
    gradient_to_world: Mat3,
}

impl<'a> CpuRenderer<'a> {
    /// A renderer of `grid` classified by `classification`; `gradients` are the pre-computed
    /// ones, read when `params.precomputed` is set.
    pub fn new(
        grid: &'a VolumeGrid,
        classification: &'a Classification,
        gradients: Option<&'a [[i8; 4]]>,
        params: RayParams,
        camera: RayCamera,
    ) -> Self {
        let (tex_from_world, gradient_to_world) =
            (grid.world_from_tex.inverse(), grid.gradient_to_world());
        Self {
            grid,
            classification,
            gradients,
            params,
            camera,
            tex_from_world,
            gradient_to_world,
        }
    }

    /// Every pixel, top row first; `scene_depth` (reverse-Z, 0 = nothing) stops rays at meshes.
    pub fn render(&self, scene_depth: Option<&[f32]>) -> Vec<Option<Fragment>> {
        let (w, h) = (self.camera.width, self.camera.height);
        (0..h)
            .into_par_iter()
            .flat_map_iter(|y| {
                (0..w).map(move |x| {
                    let depth = scene_depth.map_or(0.0, |d| d[(y * w + x) as usize]);
                    self.pixel(x, y, depth)
                })
            })
            .collect()
    }

    fn sample(&self, p: Vec3) -> f32 {
        self.grid.sample(p)
    }

    fn gradient(&self, p: Vec3) -> Vec3 {
        if let (true, Some(g)) = (self.params.precomputed, self.gradients) {
            // Signed 8-bit directions, as the GPU's Rgba8Snorm texture reads them.
            return trilinear(self.grid.size, p, |n| {
                Vec3::new(g[n][0] as f32, g[n][1] as f32, g[n][2] as f32) / 127.0
            });
        }
        let texel = self.grid.texel();
        self.params
            .gradient
            .apply(|a, b, c| self.sample(p + Vec3::new(a as f32, b as f32, c as f32) * texel))
    }

    /// The voxels' own colour at `p` when the parameters ask for it.
    fn voxel_colour(&self, p: Vec3) -> Option<Vec3> {
        self.params
            .colour
            .then(|| self.grid.sample_colour(p))
            .flatten()
    }

    /// Phong shading with a headlight; unshaded where the gradient vanishes.
    fn shade(&self, color: Vec3, p: Vec3, view: Vec3) -> Vec3 {
        let g = self.gradient(p);
        if g.length() <= GRADIENT_EPSILON {
            return color;
        }
        let n = (self.gradient_to_world * g).normalize();
        let phong = self.params.phong;
        let diffuse = n.dot(view).abs();
        let specular = diffuse.powf(phong.shininess);
        color * (phong.ambient + phong.diffuse * diffuse) + Vec3::splat(phong.specular * specular)
    }

    /// The ray through pixel (x, y): origin on the near plane and unit direction, in world space.
    pub fn ray(&self, x: u32, y: u32) -> (Vec3, Vec3) {
        pixel_ray(&self.camera, x as f32 + 0.5, y as f32 + 0.5)
    }

    pub fn pixel(&self, x: u32, y: u32, scene_depth: f32) -> Option<Fragment> {
        if self.params.mode == Mode::Drr {
            // The DRR's CPU twin is medxr_radiotherapy::drr (beam and detector geometry, Siddon).
            return None;
        }
        let (origin, dir) = self.ray(x, y);
        let o = self.tex_from_world.transform_point3(origin);
        let d = safe_direction(self.tex_from_world.transform_vector3(dir));
        let p = self.params;
        let (enter, exit) = slab(o, d, p.crop[0], p.crop[1]);
        let mut t0 = enter.max(0.0);
        let mut t_end = exit;
        for plane in &p.clip_planes[..p.clip_count as usize] {
            let (along, at) = (plane.xyz().dot(d), plane.xyz().dot(o));
            let t = (plane.w - at) / along;
            if along > 0.0 {
                t0 = t0.max(t);
            } else if along < 0.0 {
                t_end = t_end.min(t);
            } else if at < plane.w {
                return None;
            }
        }
        if scene_depth > 0.0 {
            let hit = unproject(
                &self.camera,
                ndc_of(&self.camera, x as f32 + 0.5, y as f32 + 0.5),
                scene_depth,
            );
            t_end = t_end.min((hit - origin).dot(dir));
        }
        if t_end <= t0 {
            return None;
        }
        let offset = if p.jitter { jitter(x, y) } else { 0.0 };
        let n = Vec3::new(
            self.grid.size[0] as f32,
            self.grid.size[1] as f32,
            self.grid.size[2] as f32,
        );
        let bricks = self.classification.bricks;
        let brick_count = Vec3::new(bricks[0] as f32, bricks[1] as f32, bricks[2] as f32);
        let brick = Vec3::from_array(self.classification.brick_voxels.map(|v| v as f32));
        let depth_at = |t: f32| {
            let clip = self.camera.clip_from_world * (origin + dir * t).extend(1.0);
            clip.z / clip.w
        };

        let mut color = Vec3::ZERO;
        let mut alpha = 0.0f32;
        let mut depth_t = -1.0f32;
        let mut extreme = if p.mode == Mode::MinIp {
            1.0f32
        } else {
            0.0f32
        };
        let (mut sum, mut count) = (0.0f32, 0u32);
        // MIP and MinIP skip bricks that cannot beat `limit`, seeded from every
        // PROJECTION_SEED_STRIDE-th of the ray's own samples (see the shader).
        let bounded = p.skip_empty && matches!(p.mode, Mode::Mip | Mode::MinIp);
        let mut limit = extreme;
        if bounded {
            limit = self.sample(o + d * (t0 + offset * p.step));
            for j in (PROJECTION_SEED_STRIDE..).step_by(PROJECTION_SEED_STRIDE as usize) {
                let t = t0 + (j as f32 + offset) * p.step;
                if t >= t_end {
                    break;
                }
                let value = self.sample(o + d * t);
                limit = if p.mode == Mode::Mip {
                    limit.max(value)
                } else {
                    limit.min(value)
                };
            }
        }
        let mut i = 0u32;
        loop {
            let t = t0 + (i as f32 + offset) * p.step;
            if t >= t_end {
                break;
            }
            let pos = o + d * t;
            if p.skip_empty {
                let v = (pos * n - 0.5).clamp(Vec3::ZERO, n - 1.0);
                let b = (v / brick).floor().min(brick_count - 1.0);
                let index = b.x as usize + bricks[0] * (b.y as usize + bricks[1] * b.z as usize);
                let level = self.classification.occupancy[index];
                let skip = match p.mode {
                    Mode::Dvr | Mode::Iso => level == 0,
                    Mode::Mip => (level as f32 / 65535.0) < limit,
                    Mode::MinIp => level as f32 / 65535.0 > limit,
                    Mode::Average | Mode::Drr => false,
                };
                if skip {
                    // Exit of this brick (the outer bricks reach the box faces), in whole steps.
                    let lo = Vec3::select(b.cmpeq(Vec3::ZERO), Vec3::ZERO, (b * brick + 0.5) / n);
                    let last = b.cmpeq(brick_count - 1.0);
                    let hi = Vec3::select(last, Vec3::ONE, ((b + 1.0) * brick + 0.5) / n);
                    let (_, brick_exit) = slab(o, d, lo, hi);
                    let next = ((brick_exit - t0) / p.step - offset).ceil();
                    i = (i + 1).max(next.max(0.0) as u32);
                    continue;
                }
            }
            if matches!(p.mode, Mode::Mip | Mode::MinIp) {
                // A run of samples per brick test: sampling more than skipping would is harmless
                // here, as only samples beyond `limit` change the result.
                for k in 0..PROJECTION_RUN {
                    let tk = t0 + ((i + k) as f32 + offset) * p.step;
                    let u = self.sample(o + d * tk);
                    let beats = if p.mode == Mode::Mip {
                        u > extreme
                    } else {
                        u < extreme
                    };
                    if tk < t_end && (beats || depth_t < 0.0) {
                        extreme = u;
                        depth_t = tk;
                        limit = if p.mode == Mode::Mip {
                            limit.max(u)
                        } else {
                            limit.min(u)
                        };
                    }
                }
                i += PROJECTION_RUN;
                continue;
            }
            let u = self.sample(pos);
            match p.mode {
                Mode::Dvr => {
                    let entry = self.classification.lookup(u);
                    if entry.w > 0.0 {
                        let a = 1.0 - (1.0 - entry.w).powf(p.opacity_exponent);
                        let base = self.voxel_colour(pos).unwrap_or(entry.xyz());
                        let c = if p.shading {
                            self.shade(base, pos, -dir)
                        } else {
                            base
                        };
                        color += (1.0 - alpha) * a * c;
                        alpha += (1.0 - alpha) * a;
                        if depth_t < 0.0 && alpha >= DEPTH_OPACITY {
                            depth_t = t;
                        }
                        if alpha >= OPAQUE {
                            break;
                        }
                    }
                }
                Mode::Average => {
                    sum += u;
                    count += 1;
                }
                Mode::Mip | Mode::MinIp | Mode::Drr => {}
                Mode::Iso => {
                    if u >= p.iso {
                        let (mut lo, mut hi) = ((t - p.step).max(t0), t);
                        for _ in 0..ISO_BISECTIONS {
                            let mid = 0.5 * (lo + hi);
                            if self.sample(o + d * mid) >= p.iso {
                                hi = mid;
                            } else {
                                lo = mid;
                            }
                        }
                        let base = self.voxel_colour(o + d * hi).unwrap_or(p.iso_color);
                        let c = if p.shading {
                            self.shade(base, o + d * hi, -dir)
                        } else {
                            base
                        };
                        return Some(Fragment {
                            color: c.extend(1.0),
                            depth: depth_at(hi),
                        });
                    }
                }
            }
            i += 1;
        }
        let grey = |u: f32| {
            let g = ((u - p.window.x) / (p.window.y - p.window.x)).clamp(0.0, 1.0);
            Vec3::splat(srgb_to_linear(g)).extend(1.0)
        };
        match p.mode {
            Mode::Dvr if alpha > 0.0 => Some(Fragment {
                color: color.extend(alpha),
                depth: if depth_t >= 0.0 {
                    depth_at(depth_t)
                } else {
                    scene_depth
                },
            }),
            Mode::Mip | Mode::MinIp if depth_t >= 0.0 => Some(Fragment {
                color: grey(extreme),
                depth: depth_at(depth_t),
            }),
            Mode::Average if count > 0 => Some(Fragment {
                color: grey(sum / count as f32),
                depth: depth_at(t0),
            }),
            _ => None,
        }
    }
}

/// Normalised device coordinates of a point on the image (pixels, y down).
fn ndc_of(camera: &RayCamera, x: f32, y: f32) -> Vec2 {
    Vec2::new(
        x / camera.width as f32 * 2.0 - 1.0,
        1.0 - y / camera.height as f32 * 2.0,
    )
}

fn unproject(camera: &RayCamera, ndc: Vec2, z: f32) -> Vec3 {
    let p = camera.world_from_clip * Vec4::new(ndc.x, ndc.y, z, 1.0);
    p.xyz() / p.w
}

/// Ray through an image point: from the near plane (reverse-Z depth 1) towards depth 0.5, which
/// is finite for perspective and orthographic projections alike.
pub fn pixel_ray(camera: &RayCamera, x: f32, y: f32) -> (Vec3, Vec3) {
    let ndc = ndc_of(camera, x, y);
    let near = unproject(camera, ndc, 1.0);
    let mid = unproject(camera, ndc, 0.5);
    (near, (mid - near).normalize())
}

/// Composite fragments over what lies behind them (sRGB bytes per pixel: the background, or the
/// meshes the rays stopped at) as the GPU's blend does in linear light, and encode to RGBA8 sRGB.
pub fn composite_srgb8(
    fragments: &[Option<Fragment>],
    behind: impl Fn(usize) -> [u8; 3],
) -> Vec<u8> {
    let encode =
        |c: f32| (crate::transfer::linear_to_srgb(c.clamp(0.0, 1.0)) * 255.0).round() as u8;
    fragments
        .iter()
        .enumerate()
        .flat_map(|(n, f)| {
            let bg = Vec3::from_array(behind(n).map(|c| srgb_to_linear(c as f32 / 255.0)));
            let c = match f {
                Some(f) => f.color.xyz() + bg * (1.0 - f.color.w),
                None => bg,
            };
            [encode(c.x), encode(c.y), encode(c.z), 255]
        })
        .collect()
}
