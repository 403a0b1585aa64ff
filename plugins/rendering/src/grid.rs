//! The volume as both renderers see it: normalised intensities on a texture grid placed in the
//! world (the volume's own 8- or 16-bit voxels where a normalised texture holds them, else
//! quantised to 16 bits), with the coarse min/max bricks for empty-space skipping and the optional
//! pre-computed gradients.

use crate::gradient::GradientOperator;
use glam::{DAffine3, DMat3, DVec3, Mat4, Vec3, Vec4};
use medxr_volume::{Volume, Voxels, lps_to_bevy};
use rayon::prelude::*;
use std::sync::Arc;

/// Voxels a side of one empty-space-skipping brick along the grid's finest axes.
pub const BRICK: usize = 8;

/// Voxels a brick spans along each axis: BRICK along the finest, fewer along coarser axes, so
/// bricks are about as deep in millimetres as they are wide (a 0.57 mm CT with 5 mm slices gets
/// one slice a brick, not a slab 40 mm deep that rarely holds nothing).
pub fn brick_voxels(spacing: DVec3) -> [usize; 3] {
    let finest = spacing.min_element();
    spacing
        .to_array()
        .map(|s| ((BRICK as f64 * finest / s).round() as usize).clamp(1, BRICK))
}

/// What a grid's texels hold, read as a normalised texture reads them (`raw`): the texture is
/// made from these bytes as they are.
#[derive(Clone, Debug)]
pub enum Texels {
    /// The volume's own 8- or 16-bit voxels (no copy): raw = stored / 255, 127, 65535 or
    /// 32767 (unsigned or signed normalised formats).
    Stored(Arc<Volume>),
    /// Intensities quantised to 16 bits, raw = q / 65535: other voxel types, averaged-down
    /// grids and devices without 16-bit normalised textures.
    Quantized(Vec<u16>),
}

/// Normalised intensities (u spans physical values `lo..hi`; u = raw * `texel_map`[0] +
/// `texel_map`[1]) on a grid whose texture coordinates [0, 1]^3 span the voxels' full extent,
/// as a GPU 3D texture is addressed.
#[derive(Clone, Debug)]
pub struct VolumeGrid {
    pub size: [usize; 3],
    pub texels: Texels,
    /// Raw texel value to normalised intensity: scale, offset.
    pub texel_map: [f32; 2],
    pub lo: f64,
    pub hi: f64,
    /// Texture coordinates to Bevy world metres.
    pub world_from_tex: Mat4,
    /// Texture coordinates to patient LPS millimetres.
    pub lps_from_tex: DAffine3,
    /// Voxel spacing (mm) of this grid (the volume's, times any downsampling).
    pub spacing: DVec3,
    /// Each grid voxel averages `downsampled`^3 of the volume's.
    pub downsampled: usize,
    /// The voxels' own colour on this grid (8-bit sRGB RGBA), for colour volumes.
    pub colour: Option<Arc<Vec<[u8; 4]>>>,
}

impl VolumeGrid {
    /// The volume as a texture grid, averaged down by the smallest factor that fits
    /// `max_dimension` voxels a side and `max_bytes` in all (the device's limits). Its own voxels
    /// are used when they are 8-bit, or 16-bit and `norm16` (the device filters 16-bit normalised
    /// textures); otherwise they are quantised to 16 bits over the value range.
    pub fn from_volume(
        volume: &Arc<Volume>,
        max_dimension: usize,
        max_bytes: usize,
        norm16: bool,
    ) -> Self {
        let g = &volume.geometry;
        let mut factor = 1;
        loop {
            let size = g.size.map(|n| n.div_ceil(factor));
            if size.iter().all(|&n| n <= max_dimension)
                && size.iter().product::<usize>() * 2 <= max_bytes
            {
                break;
            }
            factor += 1;
        }
        let size = g.size.map(|n| n.div_ceil(factor));
        let stats = volume.stats();
        let (lo, hi) = (
            stats.min,
            if stats.max > stats.min {
                stats.max
            } else {
                stats.min + 1.0
            },
        );
        let stored_unit = match &volume.voxels {
            Voxels::U8(_) => Some(255.0),
            Voxels::I8(_) => Some(127.0),
            Voxels::U16(_) if norm16 => Some(65535.0),
            Voxels::I16(_) if norm16 => Some(32767.0),
            _ => None,
        };
        let (texels, texel_map) = match stored_unit {
            Some(unit) if factor == 1 => {
                // u = (slope * raw * unit + intercept - lo) / (hi - lo)
                let r = volume.rescale;
                let map = [
                    (r.slope * unit / (hi - lo)) as f32,
                    ((r.intercept - lo) / (hi - lo)) as f32,
                ];
                (Texels::Stored(volume.clone()), map)
            }
            _ => (
                Texels::Quantized(quantized(volume, size, factor, lo, hi)),
                [1.0, 0.0],
            ),
        };
        let colour = volume
            .colour
            .as_ref()
            .map(|c| Arc::new(colour_texels(c, g.size, size, factor)));
        let spacing = g.spacing * factor as f64;
        // A grid voxel's centre is the centre of the block it averages.
        let origin = g.origin + g.direction * (g.spacing * ((factor - 1) as f64 * 0.5));
        let lps_from_tex = lps_from_tex(size, spacing, origin, g.direction);
        let world_from_tex = world_from_tex(&lps_from_tex);
        Self {
            size,
            texels,
            texel_map,
            lo,
            hi,
            world_from_tex,
            lps_from_tex,
            spacing,
            downsampled: factor,
            colour,
        }
    }

    /// The voxels' own colour at texture coordinates, linear RGB, trilinear as a GPU filters an
    /// sRGB texture (each texel decoded, then blended); `None` without colour.
    pub fn sample_colour(&self, p: Vec3) -> Option<Vec3> {
        let texels = self.colour.as_ref()?;
        let decode = srgb_decode_table();
        Some(trilinear(self.size, p, |n| {
            let [r, g, b, _] = texels[n];
            Vec3::new(decode[r as usize], decode[g as usize], decode[b as usize])
        }))
    }

    /// The texels' bytes as a texture of the grid's size is filled with them.
    pub fn texel_bytes(&self) -> &[u8] {
        match &self.texels {
            Texels::Stored(volume) => volume.voxels.as_bytes(),
            Texels::Quantized(q) => bytemuck::cast_slice(q),
        }
    }

    /// The texels of the box at grid index `origin` of `size` (i fastest) as the texture holds
    /// them, those of the voxels `emptied` names (by linear index) set to the grid's lowest
    /// value: what a cut writes into the texture in place. None on a downsampled grid, whose
    /// texels each average several voxels, or for a box off the grid.
    pub fn texels_of_box(
        &self,
        origin: [usize; 3],
        size: [usize; 3],
        emptied: impl Fn(usize) -> bool,
    ) -> Option<Vec<u8>> {
        if self.downsampled != 1 || (0..3).any(|a| origin[a] + size[a] > self.size[a]) {
            return None;
        }
        let bytes = self.texel_bytes();
        let width = bytes.len() / self.texel_count();
        let lowest: Vec<u8> = match &self.texels {
            Texels::Quantized(_) => vec![0; width],
            Texels::Stored(volume) => {
                let r = volume.rescale;
                let raw = ((self.lo - r.intercept) / r.slope).round();
                match &volume.voxels {
                    Voxels::U8(_) => vec![raw as u8],
                    Voxels::I8(_) => vec![raw as i8 as u8],
                    Voxels::U16(_) => (raw as u16).to_le_bytes().to_vec(),
                    Voxels::I16(_) => (raw as i16).to_le_bytes().to_vec(),
                    _ => unreachable!("only 8- and 16-bit voxels are used as they are"),
                }
            }
        };
        let [nx, ny, _] = self.size;
        let mut out = Vec::with_capacity(size.iter().product::<usize>() * width);
        for k in origin[2]..origin[2] + size[2] {
            for j in origin[1]..origin[1] + size[1] {
                for i in origin[0]..origin[0] + size[0] {
                    let n = i + nx * (j + ny * k);
                    if emptied(n) {
                        out.extend_from_slice(&lowest);
                    } else {
                        out.extend_from_slice(&bytes[n * width..(n + 1) * width]);
                    }
                }
            }
        }
        Some(out)
    }

    /// Texels on the grid.
    pub fn texel_count(&self) -> usize {
        self.size.iter().product()
    }

    /// The raw value (as the texture reads it) of texel `n`.
    #[inline]
    fn raw(&self, n: usize) -> f32 {
        match &self.texels {
            Texels::Quantized(q) => q[n] as f32 / 65535.0,
            Texels::Stored(volume) => match &volume.voxels {
                Voxels::U8(v) => v[n] as f32 / 255.0,
                Voxels::I8(v) => (v[n] as f32 / 127.0).max(-1.0),
                Voxels::U16(v) => v[n] as f32 / 65535.0,
                Voxels::I16(v) => (v[n] as f32 / 32767.0).max(-1.0),
                _ => unreachable!("only 8- and 16-bit voxels are used as they are"),
            },
        }
    }

    /// Normalised intensity of a physical value.
    pub fn normalised(&self, value: f64) -> f32 {
        ((value - self.lo) / (self.hi - self.lo)) as f32
    }

    pub fn physical(&self, u: f32) -> f64 {
        self.lo + u as f64 * (self.hi - self.lo)
    }

    fn at(&self, i: usize, j: usize, k: usize) -> f32 {
        let [scale, offset] = self.texel_map;
        self.raw(i + self.size[0] * (j + self.size[1] * k)) * scale + offset
    }

    /// Trilinear sample at texture coordinates, clamped to the edge: what a GPU's linear filter
    /// returns (the filter runs on raw texels, then they are mapped, as in the shader).
    pub fn sample(&self, p: Vec3) -> f32 {
        let [scale, offset] = self.texel_map;
        trilinear(self.size, p, |n| self.raw(n)) * scale + offset
    }

    /// Texture coordinates of one voxel step along each axis.
    pub fn texel(&self) -> Vec3 {
        Vec3::new(
            1.0 / self.size[0] as f32,
            1.0 / self.size[1] as f32,
            1.0 / self.size[2] as f32,
        )
    }

    /// Maps a gradient in voxel units (per index step) to a world-space direction: the transpose
    /// of the linear part of index-from-world.
    pub fn gradient_to_world(&self) -> glam::Mat3 {
        let n = Vec3::new(
            self.size[0] as f32,
            self.size[1] as f32,
            self.size[2] as f32,
        );
        let index_from_world = Mat4::from_scale(n) * self.world_from_tex.inverse();
        glam::Mat3::from_mat4(index_from_world).transpose()
    }

    /// The smallest voxel spacing (mm): rays step a fraction of it.
    pub fn min_spacing(&self) -> f64 {
        self.spacing.min_element()
    }

    pub fn bricks(&self) -> Bricks {
        Bricks::new(self)
    }

    /// Gradient directions at the voxel centres (zero where the volume is flat), quantised to
    /// signed 8 bits as the GPU's gradient texture stores them.
    pub fn precomputed_gradients(&self, op: GradientOperator) -> Vec<[i8; 4]> {
        let [nx, ny, nz] = self.size;
        let mut out = vec![[0i8; 4]; self.texel_count()];
        out.par_chunks_mut(nx * ny)
            .enumerate()
            .for_each(|(k, plane)| {
                for j in 0..ny {
                    for i in 0..nx {
                        let f = |a: i32, b: i32, c: i32| {
                            let clamp = |x: usize, d: i32, n: usize| {
                                (x as i64 + d as i64).clamp(0, n as i64 - 1) as usize
                            };
                            self.at(clamp(i, a, nx), clamp(j, b, ny), clamp(k, c, nz))
                        };
                        let g = op.apply(f);
                        let dir = if g.length() > GRADIENT_EPSILON {
                            g.normalize()
                        } else {
                            Vec3::ZERO
                        };
                        let q = |x: f32| (x.clamp(-1.0, 1.0) * 127.0).round() as i8;
                        plane[i + nx * j] = [q(dir.x), q(dir.y), q(dir.z), 0];
                    }
                }
            });
        out
    }
}

/// The volume's physical values averaged over blocks of `factor`^3 voxels and quantised to 16
/// bits over `lo..hi`, on a grid of `size`.
fn quantized(volume: &Volume, size: [usize; 3], factor: usize, lo: f64, hi: f64) -> Vec<u16> {
    let g = &volume.geometry;
    let scale = 65535.0 / (hi - lo);
    let [nx, ny, _] = size;
    let mut data = vec![0u16; size.iter().product()];
    data.par_chunks_mut(nx * ny)
        .enumerate()
        .for_each(|(k, plane)| {
            for j in 0..ny {
                for i in 0..nx {
                    let (mut sum, mut count) = (0.0, 0usize);
                    for dk in 0..factor {
                        for dj in 0..factor {
                            for di in 0..factor {
                                let (a, b, c) = (i * factor + di, j * factor + dj, k * factor + dk);
                                if a < g.size[0] && b < g.size[1] && c < g.size[2] {
                                    sum += volume.value(a, b, c);
                                    count += 1;
                                }
                            }
                        }
                    }
                    plane[i + nx * j] = ((sum / count as f64 - lo) * scale)
                        .round()
                        .clamp(0.0, 65535.0) as u16;
                }
            }
        });
    data
}

/// 8-bit sRGB to linear, as a GPU decodes an sRGB texture.
fn srgb_decode_table() -> &'static [f32; 256] {
    static TABLE: std::sync::OnceLock<[f32; 256]> = std::sync::OnceLock::new();
    TABLE.get_or_init(|| std::array::from_fn(|n| crate::transfer::srgb_to_linear(n as f32 / 255.0)))
}

/// A colour volume's RGBA8 texels on a grid `factor` times coarser than its `full` one, each
/// the mean of the block it covers.
fn colour_texels(
    colour: &medxr_volume::Colour,
    full: [usize; 3],
    size: [usize; 3],
    factor: usize,
) -> Vec<[u8; 4]> {
    if factor == 1 {
        return colour.rgba8();
    }
    let [nx, ny, _] = size;
    let mut data = vec![[0u8; 4]; size.iter().product()];
    data.par_chunks_mut(nx * ny)
        .enumerate()
        .for_each(|(k, plane)| {
            for j in 0..ny {
                for i in 0..nx {
                    let (mut sum, mut count) = ([0u32; 4], 0u32);
                    for (a, b, c) in (0..factor).flat_map(|dk| {
                        (0..factor).flat_map(move |dj| {
                            (0..factor)
                                .map(move |di| (i * factor + di, j * factor + dj, k * factor + dk))
                        })
                    }) {
                        if a < full[0] && b < full[1] && c < full[2] {
                            let texel = colour.rgba8_at(a + full[0] * (b + full[1] * c));
                            for (s, t) in sum.iter_mut().zip(texel) {
                                *s += t as u32;
                            }
                            count += 1;
                        }
                    }
                    plane[i + nx * j] = sum.map(|s| ((s + count / 2) / count) as u8);
                }
            }
        });
    data
}

/// Trilinear interpolation at texture coordinates `p` of values on a `size` grid (`at` reads the
/// value at a linear index), clamped to the edge as a GPU's linear filter is; x first, then y,
/// then z, in the order the GPU comparison relies on.
pub fn trilinear<V>(size: [usize; 3], p: Vec3, at: impl Fn(usize) -> V) -> V
where
    V: Copy
        + std::ops::Add<Output = V>
        + std::ops::Sub<Output = V>
        + std::ops::Mul<f32, Output = V>,
{
    let n = Vec3::new(size[0] as f32, size[1] as f32, size[2] as f32);
    let v = (p * n - 0.5).clamp(Vec3::ZERO, n - 1.0);
    let base = v.floor();
    let f = v - base;
    let i0 = [base.x as usize, base.y as usize, base.z as usize];
    let i1 = [0, 1, 2].map(|a| (i0[a] + 1).min(size[a] - 1));
    let value = |i: usize, j: usize, k: usize| at(i + size[0] * (j + size[1] * k));
    let lerp = |a: V, b: V, t: f32| a + (b - a) * t;
    let x00 = lerp(value(i0[0], i0[1], i0[2]), value(i1[0], i0[1], i0[2]), f.x);
    let x10 = lerp(value(i0[0], i1[1], i0[2]), value(i1[0], i1[1], i0[2]), f.x);
    let x01 = lerp(value(i0[0], i0[1], i1[2]), value(i1[0], i0[1], i1[2]), f.x);
    let x11 = lerp(value(i0[0], i1[1], i1[2]), value(i1[0], i1[1], i1[2]), f.x);
    lerp(lerp(x00, x10, f.y), lerp(x01, x11, f.y), f.z)
}

/// Below this gradient length (normalised intensity per voxel) a sample is unshaded: the volume is
/// flat there and its normal is noise. 1e-5 of a 4096 HU range is 0.04 HU per voxel.
pub const GRADIENT_EPSILON: f32 = 1e-5;

/// Texture coordinates [0, 1]^3 (spanning voxel edges) to LPS millimetres:
/// LPS(t) = origin + D * diag(spacing) * (t * n - 0.5).
pub fn lps_from_tex(size: [usize; 3], spacing: DVec3, origin: DVec3, direction: DMat3) -> DAffine3 {
    let n = DVec3::new(size[0] as f64, size[1] as f64, size[2] as f64);
    let axes = direction * DMat3::from_diagonal(spacing);
    DAffine3 {
        matrix3: axes * DMat3::from_diagonal(n),
        translation: origin - axes * DVec3::splat(0.5),
    }
}

/// Texture coordinates to Bevy world metres (through [`lps_to_bevy`], the one mapping).
pub fn world_from_tex(lps_from_tex: &DAffine3) -> Mat4 {
    let m = lps_from_tex.matrix3;
    Mat4::from_cols(
        lps_to_bevy(m.x_axis).extend(0.0),
        lps_to_bevy(m.y_axis).extend(0.0),
        lps_to_bevy(m.z_axis).extend(0.0),
        Vec4::from((lps_to_bevy(lps_from_tex.translation), 1.0)),
    )
}

/// Min/max intensity per brick of [`brick_voxels`], over the voxels a trilinear sample inside
/// the brick can touch (its own and the next plane along each axis).
#[derive(Clone, Debug)]
pub struct Bricks {
    /// Bricks along each axis.
    pub size: [usize; 3],
    /// Voxels a brick spans along each axis.
    pub voxels: [usize; 3],
    /// Normalised intensities.
    pub min: Vec<f32>,
    pub max: Vec<f32>,
}

impl Bricks {
    fn new(grid: &VolumeGrid) -> Self {
        let voxels = brick_voxels(grid.spacing);
        let size = [0, 1, 2].map(|a| grid.size[a].div_ceil(voxels[a]));
        let [nx, ny, nz] = grid.size;
        let (min, max) = (0..size.iter().product::<usize>())
            .into_par_iter()
            .map(|b| {
                let (bx, by, bz) = (b % size[0], b / size[0] % size[1], b / (size[0] * size[1]));
                let range = |b: usize, a: usize, n: usize| {
                    b * voxels[a]..=(b * voxels[a] + voxels[a]).min(n - 1)
                };
                let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
                for k in range(bz, 2, nz) {
                    for j in range(by, 1, ny) {
                        for i in range(bx, 0, nx) {
                            let v = grid.at(i, j, k);
                            lo = lo.min(v);
                            hi = hi.max(v);
                        }
                    }
                }
                (lo, hi)
            })
            .unzip();
        Self {
            size,
            voxels,
            min,
            max,
        }
    }

    /// 1 for each brick where `visible(min_u, max_u)` holds, 0 where a ray may skip it.
    pub fn occupancy(&self, visible: impl Fn(f32, f32) -> bool) -> Vec<u16> {
        self.min
            .iter()
            .zip(&self.max)
            .map(|(&lo, &hi)| visible(lo, hi) as u16)
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use medxr_volume::{Geometry, Modality, Rescale, Voxels};

    fn ramp_volume(size: [usize; 3], direction: DMat3) -> Arc<Volume> {
        let g = Geometry::new(
            size,
            DVec3::new(1.0, 2.0, 3.0),
            DVec3::new(-10.0, 5.0, 40.0),
            direction,
        )
        .unwrap();
        let mut v = Vec::new();
        for k in 0..size[2] {
            for j in 0..size[1] {
                for i in 0..size[0] {
                    v.push((i + 2 * j + 3 * k) as i16);
                }
            }
        }
        Volume::new(g, Voxels::I16(v), Rescale::IDENTITY, Modality::Ct, "ramp")
            .map(Arc::new)
            .unwrap()
    }

    #[test]
    fn texture_coordinates_of_voxel_centres_land_on_their_lps_positions() {
        let dir = DMat3::from_cols(DVec3::Y, -DVec3::X, DVec3::Z);
        let vol = ramp_volume([4, 5, 6], dir);
        let grid = VolumeGrid::from_volume(&vol, 2048, 1 << 30, true);
        assert_eq!(grid.downsampled, 1);
        for index in [
            DVec3::ZERO,
            DVec3::new(3.0, 4.0, 5.0),
            DVec3::new(1.0, 2.0, 3.0),
        ] {
            let t = (index + 0.5) / DVec3::new(4.0, 5.0, 6.0);
            let world = grid.world_from_tex.transform_point3(t.as_vec3());
            let expected = medxr_volume::lps_to_bevy(vol.geometry.index_to_lps(index));
            assert!(
                (world - expected).length() < 1e-6,
                "{index}: {world} vs {expected}"
            );
        }
    }

    #[test]
    fn samples_at_voxel_centres_are_the_quantised_values_and_interpolate_between() {
        let vol = ramp_volume([4, 5, 6], DMat3::IDENTITY);
        let grid = VolumeGrid::from_volume(&vol, 2048, 1 << 30, true);
        assert_eq!((grid.lo, grid.hi), (0.0, 26.0));
        let centre =
            |i: f32, j: f32, k: f32| Vec3::new((i + 0.5) / 4.0, (j + 0.5) / 5.0, (k + 0.5) / 6.0);
        let hu = |p: Vec3| grid.physical(grid.sample(p));
        assert!((hu(centre(3.0, 4.0, 5.0)) - 26.0).abs() < 1e-3);
        assert!((hu(centre(1.5, 2.0, 0.25)) - (1.5 + 4.0 + 0.75)).abs() < 1e-3);
        // Beyond the last centre the edge value holds, as with clamp-to-edge addressing.
        assert!((hu(Vec3::new(1.0, 1.0, 1.0)) - 26.0).abs() < 1e-3);
    }

    #[test]
    fn sixteen_bit_voxels_are_the_texture_as_they_are_and_sample_as_quantised_ones() {
        let mut vol = ramp_volume([4, 5, 6], DMat3::IDENTITY);
        Arc::get_mut(&mut vol).unwrap().rescale = Rescale {
            slope: 2.0,
            intercept: -1024.0,
        };
        let own = VolumeGrid::from_volume(&vol, 2048, 1 << 30, true);
        // The texture is made from the volume's own buffer: no copy of the voxels.
        assert_eq!(own.texel_bytes().as_ptr(), vol.voxels.as_bytes().as_ptr());
        let quantised = VolumeGrid::from_volume(&vol, 2048, 1 << 30, false);
        assert!(matches!(quantised.texels, Texels::Quantized(_)));
        assert_eq!(quantised.texel_bytes().len(), own.texel_bytes().len());
        for p in [Vec3::splat(0.3), Vec3::new(0.9, 0.1, 0.55), Vec3::ONE] {
            let (a, b) = (
                own.physical(own.sample(p)),
                quantised.physical(quantised.sample(p)),
            );
            assert!((a - b).abs() < 1e-3, "{p}: {a} vs {b}");
        }
        assert!((own.physical(own.at(3, 4, 5)) - (2.0 * 26.0 - 1024.0)).abs() < 1e-3);
    }

    #[test]
    fn volumes_over_the_device_limits_are_averaged_down() {
        let vol = ramp_volume([9, 4, 4], DMat3::IDENTITY);
        let grid = VolumeGrid::from_volume(&vol, 4, 1 << 30, true);
        assert_eq!((grid.size, grid.downsampled), ([3, 2, 2], 3));
        assert_eq!(grid.spacing, DVec3::new(3.0, 6.0, 9.0));
        // Grid voxel (0, 0, 0) averages i, j, k in 0..3 (j, k only to 3 of 4): 1 + 2*1 + 3*1.
        assert!((grid.physical(grid.at(0, 0, 0)) - 6.0).abs() < 1e-3);
        // Its centre is the centre of the block it averages.
        let world = grid
            .world_from_tex
            .transform_point3(Vec3::new(1.0 / 6.0, 0.25, 0.25));
        let expected =
            medxr_volume::lps_to_bevy(vol.geometry.index_to_lps(DVec3::new(1.0, 1.0, 1.0)));
        assert!((world - expected).length() < 1e-6, "{world} vs {expected}");
    }

    #[test]
    fn bricks_are_about_as_deep_in_millimetres_as_they_are_wide() {
        assert_eq!(brick_voxels(DVec3::splat(0.7)), [8, 8, 8]);
        // The chest CT: 0.57 mm pixels, 5 mm slices.
        assert_eq!(brick_voxels(DVec3::new(0.5703, 0.5703, 5.0)), [8, 8, 1]);
        assert_eq!(brick_voxels(DVec3::new(1.0, 2.5, 1.0)), [8, 3, 8]);
    }

    #[test]
    fn bricks_bound_every_value_a_sample_inside_them_can_read() {
        let vol = ramp_volume([20, 9, 9], DMat3::IDENTITY);
        let grid = VolumeGrid::from_volume(&vol, 2048, 1 << 30, true);
        let bricks = grid.bricks();
        // Spacing 1, 2 and 3 mm: bricks of 8, 4 and 3 voxels.
        assert_eq!((bricks.voxels, bricks.size), ([8, 4, 3], [3, 3, 3]));
        // Brick (1, 0, 0) holds i in 8..=16, j in 0..=4 and k in 0..=3.
        let close = |a: f32, b: f32| (a - b).abs() < 1e-6;
        assert!(close(bricks.min[1], grid.normalised(8.0)));
        assert!(close(
            bricks.max[1],
            grid.normalised(16.0 + 2.0 * 4.0 + 3.0 * 3.0)
        ));
        let occupied = bricks.occupancy(|_, hi| hi > grid.normalised(30.0));
        assert_eq!(occupied[..3], [0, 1, 1]);
    }
}
