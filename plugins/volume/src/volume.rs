//! The one volume type every plugin reads: voxels as the file stores them, patient geometry,
//! rescale to physical units and a description of the source.

use crate::colour::{Colour, ScalarOf};
use crate::geometry::Geometry;
use glam::DVec3;

/// Voxel storage in the file's own type, so 16-bit CT stays 16-bit in memory and on the GPU.
#[derive(Clone, Debug, PartialEq)]
pub enum Voxels {
    U8(Vec<u8>),
    I8(Vec<i8>),
    U16(Vec<u16>),
    I16(Vec<i16>),
    U32(Vec<u32>),
    I32(Vec<i32>),
    F32(Vec<f32>),
    F64(Vec<f64>),
}

/// Runs `$body` with `$v` bound to the typed vector of any variant.
macro_rules! each_voxel_type {
    ($voxels:expr, $v:ident => $body:expr) => {
        match $voxels {
            Voxels::U8($v) => $body,
            Voxels::I8($v) => $body,
            Voxels::U16($v) => $body,
            Voxels::I16($v) => $body,
            Voxels::U32($v) => $body,
            Voxels::I32($v) => $body,
            Voxels::F32($v) => $body,
            Voxels::F64($v) => $body,
        }
    };
}

impl Voxels {
    pub fn len(&self) -> usize {
        each_voxel_type!(self, v => v.len())
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Stored (not rescaled) value at a linear index; exact for every type.
    #[inline]
    // One body for every voxel type: for f64 voxels the cast is the identity.
    #[allow(clippy::unnecessary_cast)]
    pub fn stored(&self, index: usize) -> f64 {
        each_voxel_type!(self, v => v[index] as f64)
    }

    pub fn type_name(&self) -> &'static str {
        match self {
            Self::U8(_) => "uint8",
            Self::I8(_) => "int8",
            Self::U16(_) => "uint16",
            Self::I16(_) => "int16",
            Self::U32(_) => "uint32",
            Self::I32(_) => "int32",
            Self::F32(_) => "float32",
            Self::F64(_) => "float64",
        }
    }

    /// The voxels' bytes in memory order (native endianness), e.g. for a GPU upload.
    pub fn as_bytes(&self) -> &[u8] {
        each_voxel_type!(self, v => bytemuck::cast_slice(v))
    }

    pub(crate) fn as_bytes_mut(&mut self) -> &mut [u8] {
        each_voxel_type!(self, v => bytemuck::cast_slice_mut(v))
    }

    pub(crate) fn truncate(&mut self, len: usize) {
        each_voxel_type!(self, v => v.truncate(len))
    }

    /// Bytes per voxel.
    pub fn voxel_bytes(&self) -> usize {
        match self {
            Self::U8(_) | Self::I8(_) => 1,
            Self::U16(_) | Self::I16(_) => 2,
            Self::U32(_) | Self::I32(_) | Self::F32(_) => 4,
            Self::F64(_) => 8,
        }
    }
}

/// Linear map from stored values to physical units: `physical = slope * stored + intercept`
/// (DICOM RescaleSlope/RescaleIntercept, NIfTI scl_slope/scl_inter).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rescale {
    pub slope: f64,
    pub intercept: f64,
}

impl Rescale {
    pub const IDENTITY: Self = Self {
        slope: 1.0,
        intercept: 0.0,
    };

    #[inline]
    pub fn apply(&self, stored: f64) -> f64 {
        self.slope * stored + self.intercept
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Modality {
    Ct,
    Mr,
    /// An RTDOSE grid, values in Gy.
    Dose,
    Other,
}

impl Modality {
    /// The physical unit of the rescaled values.
    pub fn unit(&self) -> &'static str {
        match self {
            Self::Ct => "HU",
            Self::Dose => "Gy",
            Self::Mr | Self::Other => "",
        }
    }

    pub fn dicom_code(&self) -> &'static str {
        match self {
            Self::Ct => "CT",
            Self::Mr => "MR",
            Self::Dose => "RTDOSE",
            Self::Other => "OT",
        }
    }
}

#[derive(Clone, Debug, PartialEq)]
pub enum VolumeError {
    Geometry(crate::geometry::GeometryError),
    VoxelCountMismatch { expected: usize, found: usize },
}

impl std::fmt::Display for VolumeError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Geometry(e) => e.fmt(f),
            Self::VoxelCountMismatch { expected, found } => {
                write!(f, "grid needs {expected} voxels but {found} were given")
            }
        }
    }
}

impl std::error::Error for VolumeError {}

impl From<crate::geometry::GeometryError> for VolumeError {
    fn from(e: crate::geometry::GeometryError) -> Self {
        Self::Geometry(e)
    }
}

/// Summary statistics of the physical values.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ValueStats {
    pub min: f64,
    pub max: f64,
    pub mean: f64,
}

/// Trilinear interpolation of the 2x2x2 cell whose first corner is at linear index `at`, with
/// neighbour strides `strides` (i, j, k) and fractional position `t` inside the cell.
#[inline]
fn trilinear<T: Copy + Into<f64>>(v: &[T], at: usize, strides: [usize; 3], t: DVec3) -> f64 {
    let [si, sj, sk] = strides;
    let get = |o: usize| -> f64 { v[at + o].into() };
    let lerp = |a: f64, b: f64, w: f64| a + (b - a) * w;
    let row = |o: usize| lerp(get(o), get(o + si), t.x);
    let plane = |o: usize| lerp(row(o), row(o + sj), t.y);
    lerp(plane(0), plane(sk), t.z)
}

#[derive(Clone, Debug, PartialEq)]
pub struct Volume {
    pub geometry: Geometry,
    pub voxels: Voxels,
    pub rescale: Rescale,
    pub modality: Modality,
    /// Where the volume came from, free of patient identifiers (e.g. "CT, 512x512x120, chest.nrrd").
    pub description: String,
    /// Display with low values white (DICOM MONOCHROME1, as radiographs are often stored). Values
    /// stay as stored; only the grey scale is flipped.
    pub inverted_display: bool,
    /// The voxels' own colour, for colour volumes; `voxels` then holds their luminance (or the
    /// channel [`Volume::set_scalar`] chose).
    pub colour: Option<Colour>,
}

impl Volume {
    pub fn new(
        geometry: Geometry,
        voxels: Voxels,
        rescale: Rescale,
        modality: Modality,
        description: impl Into<String>,
    ) -> Result<Self, VolumeError> {
        if voxels.len() != geometry.voxel_count() {
            return Err(VolumeError::VoxelCountMismatch {
                expected: geometry.voxel_count(),
                found: voxels.len(),
            });
        }
        Ok(Self {
            geometry,
            voxels,
            rescale,
            modality,
            description: description.into(),
            inverted_display: false,
            colour: None,
        })
    }

    /// A colour volume: `colour`'s samples, its luminance as the scalar voxels.
    pub fn from_colour(
        geometry: Geometry,
        colour: Colour,
        modality: Modality,
        description: impl Into<String>,
    ) -> Result<Self, VolumeError> {
        let luminance = colour
            .scalar(ScalarOf::Luminance)
            .expect("luminance exists for every colour");
        let mut volume = Self::new(
            geometry,
            luminance,
            Rescale::IDENTITY,
            modality,
            description,
        )?;
        volume.colour = Some(colour);
        Ok(volume)
    }

    /// Make the scalar voxels of a colour volume its luminance or one of its channels (what the
    /// transfer function's opacity, thresholds and surfaces read); an error for a channel the
    /// volume lacks or a volume without colour.
    pub fn set_scalar(&mut self, of: ScalarOf) -> Result<(), String> {
        let colour = self
            .colour
            .as_mut()
            .ok_or("the volume has no colour channels")?;
        self.voxels = colour.scalar(of)?;
        colour.scalar = of;
        Ok(())
    }

    /// 1 where the physical value is at or above `threshold`, 0 elsewhere, in voxel order (one
    /// typed pass, in parallel).
    // One body for every voxel type: for f64 voxels the cast is the identity.
    #[allow(clippy::unnecessary_cast)]
    pub fn at_or_above(&self, threshold: f64) -> Vec<u8> {
        use rayon::prelude::*;
        let r = self.rescale;
        each_voxel_type!(&self.voxels, v => v
            .par_iter()
            .map(|&x| (r.apply(x as f64) >= threshold) as u8)
            .collect())
    }

    /// Physical value (HU for CT) of voxel (i, j, k); panics outside the grid like slice indexing.
    #[inline]
    pub fn value(&self, i: usize, j: usize, k: usize) -> f64 {
        self.rescale
            .apply(self.voxels.stored(self.geometry.linear_index(i, j, k)))
    }

    /// Trilinear interpolation of the physical value at a continuous index; `None` outside the box
    /// spanned by the voxel centres.
    pub fn sample_index(&self, index: DVec3) -> Option<f64> {
        each_voxel_type!(&self.voxels, v => self.sample_in(v, index))
    }

    /// [`Self::sample_index`] at `start + step * n` into each `out[n]` (`NaN` outside), with the
    /// voxel type dispatched once for the run rather than per sample: a resliced row.
    pub fn sample_index_run(&self, start: DVec3, step: DVec3, out: &mut [f32]) {
        each_voxel_type!(&self.voxels, v => {
            for (n, value) in out.iter_mut().enumerate() {
                *value = self
                    .sample_in(v, start + step * n as f64)
                    .map_or(f32::NAN, |x| x as f32);
            }
        })
    }

    #[inline(always)]
    fn sample_in<T: Copy + Into<f64>>(&self, voxels: &[T], index: DVec3) -> Option<f64> {
        let (at, strides, t) = self.cell(index)?;
        let stored = trilinear(voxels, at, strides, t);
        // The rescale is linear, so it applies once to the interpolated stored value.
        Some(self.rescale.apply(stored))
    }

    /// The interpolation cell of a continuous index: its first corner's linear index, the
    /// neighbour strides (i, j, k) and the position inside it; `None` outside the box spanned by
    /// the voxel centres.
    #[inline(always)]
    fn cell(&self, index: DVec3) -> Option<(usize, [usize; 3], DVec3)> {
        let max = self.geometry.max_index();
        // Points on the box's faces arrive with rounding error; a millionth of a voxel is inside.
        const EDGE: f64 = 1e-6;
        if !(index.cmpge(DVec3::splat(-EDGE)).all() && index.cmple(max + EDGE).all()) {
            return None;
        }
        let index = index.clamp(DVec3::ZERO, max);
        let [nx, ny, nz] = self.geometry.size;
        let base = index.floor();
        // Clamp so the upper neighbour exists; on the last plane the weight of that neighbour is 0.
        let i0 = (base.x as usize).min(nx.saturating_sub(2));
        let j0 = (base.y as usize).min(ny.saturating_sub(2));
        let k0 = (base.z as usize).min(nz.saturating_sub(2));
        let t = index - DVec3::new(i0 as f64, j0 as f64, k0 as f64);
        // Neighbour offsets in the linear layout (0 along an axis of size 1).
        let strides = [
            (nx > 1) as usize,
            if ny > 1 { nx } else { 0 },
            if nz > 1 { nx * ny } else { 0 },
        ];
        Some((self.geometry.linear_index(i0, j0, k0), strides, t))
    }

    /// The colour of a colour volume at a continuous index, trilinear per channel, each in [0, 1]
    /// of the full scale (alpha 1 for RGB); `None` outside the box or without colour.
    pub fn sample_colour_index(&self, index: DVec3) -> Option<[f32; 4]> {
        let colour = self.colour.as_ref()?;
        let (at, strides, t) = self.cell(index)?;
        let n = colour.channels;
        let strides = strides.map(|s| s * n);
        let channel = |c: usize| -> f32 {
            let value =
                each_voxel_type!(&colour.samples, v => trilinear(v, at * n + c, strides, t));
            (value / colour.full_scale).clamp(0.0, 1.0) as f32
        };
        Some([
            channel(0),
            channel(1),
            channel(2),
            if n == 4 { channel(3) } else { 1.0 },
        ])
    }

    /// Trilinear interpolation of the physical value at an LPS position (mm).
    pub fn sample_lps(&self, lps: DVec3) -> Option<f64> {
        self.sample_index(self.geometry.lps_to_index(lps))
    }

    // One body for every voxel type: for f64 voxels the cast is the identity.
    #[allow(clippy::unnecessary_cast)]
    pub fn stats(&self) -> ValueStats {
        use rayon::prelude::*;
        // One typed pass over the stored values, in parallel; the rescale is linear, so it is
        // applied to the extremes and the mean after (a negative slope swaps the extremes).
        let (lo, hi, sum) = each_voxel_type!(&self.voxels, v => v
        .par_chunks(1 << 16)
        .map(|chunk| {
            let (mut lo, mut hi, mut sum) = (f64::INFINITY, f64::NEG_INFINITY, 0.0);
            for &x in chunk {
                let x = x as f64;
                lo = lo.min(x);
                hi = hi.max(x);
                sum += x;
            }
            (lo, hi, sum)
        })
        .reduce(
            || (f64::INFINITY, f64::NEG_INFINITY, 0.0),
            |a, b| (a.0.min(b.0), a.1.max(b.1), a.2 + b.2),
        ));
        let (a, b) = (self.rescale.apply(lo), self.rescale.apply(hi));
        ValueStats {
            min: a.min(b),
            max: a.max(b),
            mean: self.rescale.apply(sum / self.voxels.len() as f64),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DMat3;

    /// 3x2x2 grid whose stored value is i + 10j + 100k, with rescale 2x - 1000.
    fn ramp(direction: DMat3) -> Volume {
        let g = Geometry::new(
            [3, 2, 2],
            DVec3::new(1.0, 2.0, 4.0),
            DVec3::new(10.0, 20.0, 30.0),
            direction,
        )
        .unwrap();
        let mut v = Vec::new();
        for k in 0..2 {
            for j in 0..2 {
                for i in 0..3 {
                    v.push((i + 10 * j + 100 * k) as i16);
                }
            }
        }
        Volume::new(
            g,
            Voxels::I16(v),
            Rescale {
                slope: 2.0,
                intercept: -1000.0,
            },
            Modality::Ct,
            "ramp",
        )
        .unwrap()
    }

    #[test]
    fn values_are_rescaled_to_physical_units() {
        let vol = ramp(DMat3::IDENTITY);
        assert_eq!(vol.value(2, 1, 1), 2.0 * 112.0 - 1000.0);
        let s = vol.stats();
        assert_eq!((s.min, s.max), (-1000.0, 2.0 * 112.0 - 1000.0));
        // Mean of i + 10j + 100k over the grid is 1 + 5 + 50 = 56.
        assert!((s.mean - (2.0 * 56.0 - 1000.0)).abs() < 1e-9);
    }

    #[test]
    fn a_run_of_samples_is_sample_index_at_each_step_and_nan_outside() {
        let vol = ramp(DMat3::IDENTITY);
        let (start, step) = (DVec3::new(-0.5, 0.25, 0.75), DVec3::new(0.5, 0.1, 0.0));
        let mut run = [0.0f32; 7];
        vol.sample_index_run(start, step, &mut run);
        assert!(run[0].is_nan() && run[6].is_nan(), "{run:?}");
        for (n, value) in run.iter().enumerate().take(6).skip(1) {
            let expected = vol.sample_index(start + step * n as f64).unwrap() as f32;
            assert_eq!(*value, expected, "sample {n}");
        }
    }

    #[test]
    fn trilinear_sampling_in_physical_space() {
        let vol = ramp(DMat3::IDENTITY);
        // LPS (11.5, 21, 32) is index (1.5, 0.5, 0.5): stored 1.5 + 5 + 50 = 56.5 (the ramp is linear).
        let v = vol.sample_lps(DVec3::new(11.5, 21.0, 32.0)).unwrap();
        assert!((v - (2.0 * 56.5 - 1000.0)).abs() < 1e-9, "{v}");
        // Exactly on the far corner voxel.
        let far = vol.sample_lps(DVec3::new(12.0, 22.0, 34.0)).unwrap();
        assert!((far - vol.value(2, 1, 1)).abs() < 1e-9);
        assert_eq!(vol.sample_lps(DVec3::new(9.9, 21.0, 32.0)), None);
        assert_eq!(vol.sample_lps(DVec3::new(11.0, 21.0, 34.1)), None);
    }

    #[test]
    fn sampling_follows_an_oblique_direction() {
        // i runs toward -S, j toward L, k toward P.
        let dir = DMat3::from_cols(-DVec3::Z, DVec3::X, DVec3::Y);
        let vol = ramp(dir);
        // Index (2, 1, 1) sits at origin + 2*1mm*(-S) + 1*2mm*L + 1*4mm*P = (12, 24, 28).
        let v = vol.sample_lps(DVec3::new(12.0, 24.0, 28.0)).unwrap();
        assert!((v - vol.value(2, 1, 1)).abs() < 1e-9, "{v}");
    }

    #[test]
    fn voxel_count_must_match_the_grid() {
        let g = Geometry::axis_aligned([2, 2, 2], DVec3::ONE, DVec3::ZERO).unwrap();
        let e = Volume::new(
            g,
            Voxels::F32(vec![0.0; 7]),
            Rescale::IDENTITY,
            Modality::Other,
            "x",
        )
        .unwrap_err();
        assert_eq!(e.to_string(), "grid needs 8 voxels but 7 were given");
    }
}
