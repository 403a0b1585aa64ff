//! What each segment measures: voxels, volume in ml, extent and the intensities it covers.

use crate::grid::IndexBox;
use glam::DVec3;
use medxr_volume::Volume;
use rayon::prelude::*;

#[derive(Clone, Debug, PartialEq)]
pub struct SegmentStats {
    pub voxels: usize,
    pub volume_ml: f64,
    /// Inclusive voxel-index extent; `None` for an empty segment.
    pub extent: Option<IndexBox>,
    /// The extent's voxel centres in LPS mm: the corner with the lowest and highest coordinates.
    pub bounds_lps: Option<(DVec3, DVec3)>,
    /// Physical values (HU for CT) of the reference volume under the segment.
    pub mean: f64,
    pub min: f64,
    pub max: f64,
}

/// Statistics of the voxels labelled `value`, over the reference volume's values.
pub fn segment_stats(labels: &[u8], value: u8, reference: &Volume) -> SegmentStats {
    let g = &reference.geometry;
    assert_eq!(labels.len(), g.voxel_count(), "labels on another grid");
    let (voxels, sum, min, max) = labels
        .par_iter()
        .enumerate()
        .filter(|(_, l)| **l == value)
        .map(|(n, _)| {
            let v = reference.rescale.apply(reference.voxels.stored(n));
            (1usize, v, v, v)
        })
        .reduce(
            || (0, 0.0, f64::INFINITY, f64::NEG_INFINITY),
            |a, b| (a.0 + b.0, a.1 + b.1, a.2.min(b.2), a.3.max(b.3)),
        );
    let extent = IndexBox::of_mask(g.size, |n| labels[n] == value);
    let bounds_lps = extent.map(|b| {
        let (mut lo, mut hi) = (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY));
        for corner in 0..8 {
            let pick = |a: usize| if corner >> a & 1 == 0 { b.min[a] } else { b.max[a] } as f64;
            let p = g.index_to_lps(DVec3::new(pick(0), pick(1), pick(2)));
            lo = lo.min(p);
            hi = hi.max(p);
        }
        (lo, hi)
    });
    let voxel_ml = g.spacing.x * g.spacing.y * g.spacing.z / 1000.0;
    SegmentStats {
        voxels,
        volume_ml: voxels as f64 * voxel_ml,
        extent,
        bounds_lps,
        mean: if voxels == 0 {
            f64::NAN
        } else {
            sum / voxels as f64
        },
        min: if voxels == 0 { f64::NAN } else { min },
        max: if voxels == 0 { f64::NAN } else { max },
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use medxr_volume::{Geometry, Modality, Rescale, Voxels};

    #[test]
    fn stats_in_ml_mm_and_hu() {
        let g = Geometry::axis_aligned(
            [4, 3, 2],
            DVec3::new(0.5, 2.0, 5.0),
            DVec3::new(10.0, 0.0, -5.0),
        )
        .unwrap();
        let values: Vec<i16> = (0..24).collect();
        let volume = Volume::new(
            g,
            Voxels::I16(values),
            Rescale {
                slope: 2.0,
                intercept: -100.0,
            },
            Modality::Ct,
            "t",
        )
        .unwrap();
        let mut labels = vec![0u8; 24];
        for n in [5, 6, 17] {
            labels[n] = 3;
        }
        let s = segment_stats(&labels, 3, &volume);
        assert_eq!(s.voxels, 3);
        assert!((s.volume_ml - 3.0 * 5.0 / 1000.0).abs() < 1e-15);
        assert_eq!(
            s.extent,
            Some(IndexBox {
                min: [1, 1, 0],
                max: [2, 1, 1]
            })
        );
        assert_eq!(
            s.bounds_lps,
            Some((DVec3::new(10.5, 2.0, -5.0), DVec3::new(11.0, 2.0, 0.0)))
        );
        assert_eq!((s.min, s.max), (-90.0, -66.0));
        assert!((s.mean - (-90.0 - 88.0 - 66.0) / 3.0).abs() < 1e-12);
        assert_eq!(segment_stats(&labels, 1, &volume).voxels, 0);
    }
}
