//! Threshold masks over physical values, and Otsu's threshold as the default suggestion.

use medxr_volume::Volume;
use rayon::prelude::*;

/// Voxels whose physical value (HU for CT) lies in `[lo, hi]`.
pub fn threshold(volume: &Volume, lo: f64, hi: f64) -> Vec<bool> {
    (0..volume.voxels.len())
        .into_par_iter()
        .map(|n| {
            let v = volume.rescale.apply(volume.voxels.stored(n));
            v >= lo && v <= hi
        })
        .collect()
}

/// Bins of the histogram Otsu's method searches.
pub const OTSU_BINS: usize = 1024;

/// Otsu's threshold: the value splitting the histogram into two classes of maximal between-class
/// variance. Voxels above it form the brighter class. `None` for a constant volume.
pub fn otsu(volume: &Volume) -> Option<f64> {
    let stats = volume.stats();
    let (lo, hi) = (stats.min, stats.max);
    if !(hi > lo) {
        return None;
    }
    let width = (hi - lo) / OTSU_BINS as f64;
    let bin = |v: f64| (((v - lo) / width) as usize).min(OTSU_BINS - 1);
    let histogram = (0..volume.voxels.len())
        .into_par_iter()
        .fold(
            || vec![0u64; OTSU_BINS],
            |mut h, n| {
                h[bin(volume.rescale.apply(volume.voxels.stored(n)))] += 1;
                h
            },
        )
        .reduce(
            || vec![0u64; OTSU_BINS],
            |mut a, b| {
                a.iter_mut().zip(b).for_each(|(x, y)| *x += y);
                a
            },
        );
    otsu_bin(&histogram).map(|b| lo + (b + 1) as f64 * width)
}

/// The last bin of the lower class that maximises the between-class variance; of a run of bins
/// that tie (an empty gap between the classes), the middle one.
fn otsu_bin(histogram: &[u64]) -> Option<usize> {
    let total: f64 = histogram.iter().sum::<u64>() as f64;
    let sum_all: f64 = histogram
        .iter()
        .enumerate()
        .map(|(b, &c)| b as f64 * c as f64)
        .sum();
    let (mut weight_low, mut sum_low) = (0.0, 0.0);
    let mut best: Option<(usize, usize, f64)> = None;
    for (b, &count) in histogram.iter().enumerate().take(histogram.len() - 1) {
        weight_low += count as f64;
        sum_low += b as f64 * count as f64;
        let weight_high = total - weight_low;
        if weight_low == 0.0 || weight_high == 0.0 {
            continue;
        }
        let mean_low = sum_low / weight_low;
        let mean_high = (sum_all - sum_low) / weight_high;
        let between = weight_low * weight_high * (mean_low - mean_high).powi(2);
        match best {
            Some((_, ref mut last, v))
                if count == 0 && (between - v).abs() <= 1e-12 * v && *last + 1 == b =>
            {
                *last = b
            }
            Some((_, _, v)) if between <= v => {}
            _ => best = Some((b, b, between)),
        }
    }
    best.map(|(first, last, _)| (first + last) / 2)
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DVec3;
    use medxr_volume::{Geometry, Modality, Rescale, Voxels};

    fn volume(values: Vec<i16>) -> Volume {
        let g = Geometry::axis_aligned([values.len(), 1, 1], DVec3::ONE, DVec3::ZERO).unwrap();
        Volume::new(
            g,
            Voxels::I16(values),
            Rescale {
                slope: 1.0,
                intercept: -1024.0,
            },
            Modality::Ct,
            "t",
        )
        .unwrap()
    }

    #[test]
    fn threshold_is_inclusive_on_physical_values() {
        let v = volume(vec![0, 924, 1024, 1124, 2000]);
        assert_eq!(
            threshold(&v, -100.0, 100.0),
            vec![false, true, true, true, false]
        );
    }

    #[test]
    fn otsu_splits_two_populations_between_them() {
        // 300 voxels of air (-1000 HU) and 100 of soft tissue (40 HU) with a little spread.
        let mut values: Vec<i16> = (0..300).map(|n| 24 + (n % 11) as i16).collect();
        values.extend((0..100).map(|n| 1064 + (n % 7) as i16 * 3));
        let v = volume(values);
        let t = otsu(&v).unwrap();
        // Every split in the empty gap between the classes is as good: the middle one is taken.
        assert!((t - (-990.0 + 40.0) / 2.0).abs() < 2.0, "threshold {t}");
        assert_eq!(
            threshold(&v, t, f64::INFINITY)
                .iter()
                .filter(|&&m| m)
                .count(),
            100
        );
        assert_eq!(otsu(&volume(vec![5; 10])), None);
    }
}
