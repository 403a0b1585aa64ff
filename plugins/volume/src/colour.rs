//! Colour volumes (cryosections, photographs, ultrasound, DICOM RGB and palette images): the
//! voxels' own RGB(A) samples beside the one scalar channel every algorithm reads (thresholds,
//! surfaces, the transfer function's opacity). The scalar is the luminance, or one channel when
//! the user chooses it.

use crate::volume::Voxels;

/// The colour of every voxel: `channels` samples per voxel (3: RGB, 4: RGBA), voxel-major
/// (the channels of one voxel next to each other), in the file's own type.
#[derive(Clone, Debug, PartialEq)]
pub struct Colour {
    pub channels: usize,
    pub samples: Voxels,
    /// The sample value shown at full intensity: 255 for 8-bit samples, 2^BitsStored - 1 for
    /// DICOM, the largest sample for floating-point data above 1.
    pub full_scale: f64,
    /// What the volume's scalar voxels were made from.
    pub scalar: ScalarOf,
}

/// What the scalar voxels of a colour volume hold.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum ScalarOf {
    /// ITU-R BT.601 luma, 0.299 R + 0.587 G + 0.114 B, as colour is turned grey for display.
    #[default]
    Luminance,
    /// One channel: 0 red, 1 green, 2 blue, 3 alpha.
    Channel(usize),
}

impl ScalarOf {
    pub fn name(&self) -> &'static str {
        match self {
            Self::Luminance => "luminance",
            Self::Channel(0) => "red",
            Self::Channel(1) => "green",
            Self::Channel(2) => "blue",
            Self::Channel(_) => "alpha",
        }
    }
}

const LUMA: [f64; 3] = [0.299, 0.587, 0.114];

/// Runs `$body` with `$v` bound to the typed vector of any variant (as `each_voxel_type!`), for
/// building a new `Voxels` of the same variant from `$v`.
macro_rules! same_type {
    ($voxels:expr, $v:ident => $body:expr) => {
        match $voxels {
            Voxels::U8($v) => Voxels::U8($body),
            Voxels::I8($v) => Voxels::I8($body),
            Voxels::U16($v) => Voxels::U16($body),
            Voxels::I16($v) => Voxels::I16($body),
            Voxels::U32($v) => Voxels::U32($body),
            Voxels::I32($v) => Voxels::I32($body),
            Voxels::F32($v) => Voxels::F32($body),
            Voxels::F64($v) => Voxels::F64($body),
        }
    };
}

/// Conversion back to a sample type from the f64 a mix of samples gives (rounded and clamped
/// for integer types).
trait FromMix: Copy {
    fn from_mix(v: f64) -> Self;
}

macro_rules! from_mix_int {
    ($($t:ty),*) => {$(impl FromMix for $t {
        #[inline]
        fn from_mix(v: f64) -> Self { v.round().clamp(<$t>::MIN as f64, <$t>::MAX as f64) as $t }
    })*};
}
from_mix_int!(u8, i8, u16, i16, u32, i32);
impl FromMix for f32 {
    fn from_mix(v: f64) -> Self {
        v as f32
    }
}
impl FromMix for f64 {
    fn from_mix(v: f64) -> Self {
        v
    }
}

fn mix<T: Copy + Into<f64> + FromMix + Send + Sync>(
    samples: &[T],
    channels: usize,
    of: ScalarOf,
) -> Vec<T> {
    use rayon::prelude::*;
    samples
        .par_chunks_exact(channels)
        .map(|c| match of {
            ScalarOf::Luminance => T::from_mix((0..3).map(|n| LUMA[n] * c[n].into()).sum::<f64>()),
            ScalarOf::Channel(n) => c[n],
        })
        .collect()
}

impl Colour {
    /// `samples` of `channels` per voxel; the caller's voxel count is checked by the volume.
    pub fn new(channels: usize, samples: Voxels, full_scale: f64) -> Result<Self, String> {
        if !matches!(channels, 3 | 4) {
            return Err(format!(
                "{channels} channels per voxel: colour volumes have 3 (RGB) or 4 (RGBA)"
            ));
        }
        if !samples.len().is_multiple_of(channels) {
            return Err(format!(
                "{} samples do not divide into voxels of {channels} channels",
                samples.len()
            ));
        }
        if !(full_scale.is_finite() && full_scale > 0.0) {
            return Err(format!("full scale {full_scale} is not a positive number"));
        }
        Ok(Self {
            channels,
            samples,
            full_scale,
            scalar: ScalarOf::Luminance,
        })
    }

    /// The full scale a set of samples is shown at when the file states none: the type's range
    /// for integers, 1 for floating-point samples within [0, 1], else their largest value.
    pub fn natural_full_scale(samples: &Voxels) -> f64 {
        match samples {
            Voxels::U8(_) => u8::MAX as f64,
            Voxels::I8(_) => i8::MAX as f64,
            Voxels::U16(_) => u16::MAX as f64,
            Voxels::I16(_) => i16::MAX as f64,
            Voxels::U32(_) => u32::MAX as f64,
            Voxels::I32(_) => i32::MAX as f64,
            Voxels::F32(_) | Voxels::F64(_) => {
                let max = (0..samples.len())
                    .map(|n| samples.stored(n))
                    .filter(|v| v.is_finite())
                    .fold(0.0, f64::max);
                if max > 1.0 { max } else { 1.0 }
            }
        }
    }

    pub fn voxel_count(&self) -> usize {
        self.samples.len() / self.channels
    }

    /// The scalar channel `of` in the samples' own type, one value per voxel.
    pub fn scalar(&self, of: ScalarOf) -> Result<Voxels, String> {
        if let ScalarOf::Channel(n) = of
            && n >= self.channels
        {
            return Err(format!(
                "channel {} ({}) asked of a volume of {} channels",
                n,
                of.name(),
                self.channels
            ));
        }
        let channels = self.channels;
        Ok(same_type!(&self.samples, v => mix(v, channels, of)))
    }

    /// Channel `n` of voxel `index` in [0, 1] of the full scale.
    #[inline]
    pub fn intensity(&self, index: usize, n: usize) -> f64 {
        (self.samples.stored(index * self.channels + n) / self.full_scale).clamp(0.0, 1.0)
    }

    /// Every voxel as 8-bit RGBA (alpha 255 for RGB), for display and the GPU texture.
    pub fn rgba8(&self) -> Vec<[u8; 4]> {
        use rayon::prelude::*;
        (0..self.voxel_count())
            .into_par_iter()
            .map(|v| self.rgba8_at(v))
            .collect()
    }

    /// 8-bit RGBA of one voxel (alpha 255 for RGB).
    pub fn rgba8_at(&self, index: usize) -> [u8; 4] {
        let byte = |n: usize| (self.intensity(index, n) * 255.0).round() as u8;
        [
            byte(0),
            byte(1),
            byte(2),
            if self.channels == 4 { byte(3) } else { 255 },
        ]
    }
}

/// YCbCr (DICOM YBR_FULL, full range) to RGB in place, three samples a pixel, with the matrix
/// PS3.3 C.7.6.3.1.2 gives (as pydicom and dicom-rs convert), rounded and clamped to `max`.
pub fn ybr_full_to_rgb(samples: &mut [f64], max: f64) {
    let half = (max + 1.0) / 2.0;
    for p in samples.chunks_exact_mut(3) {
        let (y, cb, cr) = (p[0], p[1] - half, p[2] - half);
        let r = y + 1.402 * cr;
        let g = y - (0.114 * 1.772 / 0.587) * cb - (0.299 * 1.402 / 0.587) * cr;
        let b = y + 1.772 * cb;
        for (out, v) in p.iter_mut().zip([r, g, b]) {
            *out = v.round().clamp(0.0, max);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn luminance_and_channels_keep_the_sample_type() {
        let colour =
            Colour::new(3, Voxels::U8(vec![255, 0, 0, 0, 255, 0, 10, 20, 30]), 255.0).unwrap();
        assert_eq!(
            colour.scalar(ScalarOf::Luminance).unwrap(),
            Voxels::U8(vec![76, 150, 18])
        );
        assert_eq!(
            colour.scalar(ScalarOf::Channel(2)).unwrap(),
            Voxels::U8(vec![0, 0, 30])
        );
        assert_eq!(
            colour.scalar(ScalarOf::Channel(3)).unwrap_err(),
            "channel 3 (alpha) asked of a volume of 3 channels"
        );
        assert_eq!(colour.rgba8_at(2), [10, 20, 30, 255]);
    }

    #[test]
    fn sixteen_bit_samples_scale_to_their_full_scale() {
        let colour = Colour::new(4, Voxels::U16(vec![4095, 2048, 0, 4095]), 4095.0).unwrap();
        assert_eq!(colour.rgba8(), vec![[255, 128, 0, 255]]);
    }

    #[test]
    fn ycbcr_grey_and_primaries_convert_to_rgb() {
        // Grey has no chroma; pure red is Y 76, Cb 85, Cr 255 in full-range BT.601.
        let mut px = [128.0, 128.0, 128.0, 76.0, 85.0, 255.0];
        ybr_full_to_rgb(&mut px, 255.0);
        assert_eq!(px[..3], [128.0, 128.0, 128.0]);
        assert!(
            (px[3] - 254.0).abs() <= 1.0 && px[4] <= 1.0 && px[5] <= 1.0,
            "{px:?}"
        );
    }

    #[test]
    fn channel_counts_other_than_three_or_four_are_refused() {
        assert_eq!(
            Colour::new(2, Voxels::U8(vec![0; 4]), 255.0).unwrap_err(),
            "2 channels per voxel: colour volumes have 3 (RGB) or 4 (RGBA)"
        );
    }
}
