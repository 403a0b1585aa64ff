//! Cumulative dose-volume histograms of structures on a dose grid, as planning systems and
//! dicompyler-core compute them: each contour plane is sampled on its own (not only where it meets
//! a dose slice), at the dose grid's pixel centres moved along the slice normal into the plane
//! (optionally subdivided), inside by the even-odd rule, the dose interpolated between slices;
//! each sample stands for its pixel's area times the contour spacing.

use crate::structures::{PlanarStructure, inside_indices};
use glam::{DVec2, DVec3};
use medxr_volume::Volume;

/// A structure's DVH: the dose at each sample, sorted, and the structure's volume.
#[derive(Clone, Debug, PartialEq)]
pub struct Dvh {
    pub name: String,
    pub color: [u8; 3],
    /// The structure's volume (mm³) from its contours (even-odd area times the spacing), inside
    /// the dose grid or not.
    pub volume_mm3: f64,
    /// Fraction of the samples that fall outside the dose grid (left out of the dose statistics,
    /// which then describe the part inside).
    pub outside_fraction: f64,
    /// Doses (Gy) of the samples inside the grid, ascending.
    doses: Vec<f64>,
}

/// Why a DVH cannot be computed.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum DvhError {
    #[error(
        "ROI {roi:?} is smaller than the dose grid resolves: no pixel centre falls inside it (subdivide the pixels)"
    )]
    TooSmall { roi: String },
    #[error("ROI {roi:?} lies outside the dose grid")]
    OutsideGrid { roi: String },
    #[error(
        "ROI {roi:?} would take {samples:.0} samples on this dose grid (at most {MAX_SAMPLES})"
    )]
    TooManySamples { roi: String, samples: f64 },
}

medxr_volume::error_messages!(DvhError);

/// The most samples one DVH may take (a 2 m body in 0.5 mm pixels is under a tenth of this).
pub const MAX_SAMPLES: f64 = 2e9;

/// How far (mm) outside the first or last dose slice a contour plane still takes that slice's dose.
const SLICE_TOLERANCE_MM: f64 = 0.5;

impl Dvh {
    /// Sample `structure` on `dose`'s grid, each dose pixel subdivided `subdivide` times along
    /// both in-plane axes (1: the pixel centres themselves).
    pub fn compute(
        structure: &PlanarStructure,
        dose: &Volume,
        subdivide: usize,
    ) -> Result<Self, DvhError> {
        let g = &dose.geometry;
        let n = subdivide.max(1);
        let axis = |c: usize| g.direction.col(c) * g.spacing[c];
        let (step_i, step_j, step_k) = (axis(0), axis(1), axis(2));
        let normal = structure.normal;
        let parallel = step_k.normalize().cross(normal).length() < 1e-6;
        // Bound the work before doing it: rows times columns per plane, subdivided.
        let planes = structure.planes.len() as f64;
        let lattice = if parallel {
            (g.size[0] * g.size[1]) as f64 * (n * n) as f64
        } else {
            let pitch = g.spacing.min_element() / n as f64;
            structure
                .planes
                .iter()
                .map(|p| {
                    let (lo, hi) = p.bounds();
                    ((hi.x - lo.x) / pitch + 2.0) * ((hi.y - lo.y) / pitch + 2.0)
                })
                .fold(0.0, f64::max)
        };
        if !(lattice * planes <= MAX_SAMPLES) {
            return Err(DvhError::TooManySamples {
                roi: structure.name.clone(),
                samples: lattice * planes,
            });
        }
        let mut doses = Vec::new();
        let mut outside = 0usize;
        let mut total = 0usize;
        let flat = |p: DVec3| DVec2::new(p.dot(structure.u), p.dot(structure.v));
        let mut hits = Vec::new();
        for plane in &structure.planes {
            if parallel {
                // The continuous slice index of the plane; i and j do not move along the normal.
                let k = (plane.offset - g.origin.dot(normal)) / step_k.dot(normal);
                let last = g.size[2] as f64 - 1.0;
                let tolerance = SLICE_TOLERANCE_MM / g.spacing.z;
                let k_in = (k >= -tolerance && k <= last + tolerance).then(|| k.clamp(0.0, last));
                let rows = g.size[1] * n;
                for r in 0..rows {
                    let j = (r as f64 + 0.5) / n as f64 - 0.5;
                    // Sub-columns as separate lines so each row's hits are pixel indices.
                    for q in 0..n {
                        let i0 = (q as f64 + 0.5) / n as f64 - 0.5;
                        let start = g.origin + step_i * i0 + step_j * j + step_k * k;
                        plane.line_crossings(flat(start), flat(step_i), &mut hits);
                        for i in inside_indices(&hits, g.size[0]) {
                            total += 1;
                            match k_in
                                .and_then(|k| dose.sample_index(DVec3::new(i as f64 + i0, j, k)))
                            {
                                Some(d) => doses.push(d),
                                None => outside += 1,
                            }
                        }
                    }
                }
            } else {
                // Dose slices oblique to the contours: a lattice in the contour plane at the dose
                // grid's finest in-plane spacing, the dose interpolated in 3D.
                let pitch = g.spacing.min_element() / n as f64;
                let (lo, hi) = plane.bounds();
                let columns = ((hi.x - lo.x) / pitch).ceil() as usize + 1;
                let rows = ((hi.y - lo.y) / pitch).ceil() as usize + 1;
                for r in 0..rows {
                    let y = lo.y + r as f64 * pitch;
                    let start = DVec2::new(lo.x, y);
                    plane.line_crossings(start, DVec2::new(pitch, 0.0), &mut hits);
                    for c in inside_indices(&hits, columns) {
                        total += 1;
                        let p =
                            structure.to_lps(DVec2::new(lo.x + c as f64 * pitch, y), plane.offset);
                        match dose.sample_lps(p) {
                            Some(d) => doses.push(d),
                            None => outside += 1,
                        }
                    }
                }
            }
        }
        if total == 0 {
            return Err(DvhError::TooSmall {
                roi: structure.name.clone(),
            });
        }
        if doses.is_empty() {
            return Err(DvhError::OutsideGrid {
                roi: structure.name.clone(),
            });
        }
        doses.sort_by(f64::total_cmp);
        Ok(Self {
            name: structure.name.clone(),
            color: structure.color,
            volume_mm3: structure.stack_volume(),
            outside_fraction: outside as f64 / total as f64,
            doses,
        })
    }

    pub fn samples(&self) -> usize {
        self.doses.len()
    }

    pub fn min(&self) -> f64 {
        self.doses[0]
    }

    pub fn max(&self) -> f64 {
        self.doses[self.doses.len() - 1]
    }

    pub fn mean(&self) -> f64 {
        self.doses.iter().sum::<f64>() / self.doses.len() as f64
    }

    /// D(x %): the least dose the hottest `percent` of the volume receives.
    pub fn dose_to_percent(&self, percent: f64) -> f64 {
        let n = self.doses.len();
        let index = ((1.0 - percent / 100.0) * n as f64).floor();
        self.doses[(index.max(0.0) as usize).min(n - 1)]
    }

    /// V(x Gy): the volume (mm³) receiving at least `gy`.
    pub fn volume_at_least(&self, gy: f64) -> f64 {
        let below = self.doses.partition_point(|&d| d < gy);
        self.volume_mm3 * (self.doses.len() - below) as f64 / self.doses.len() as f64
    }

    /// The cumulative DVH at every `step_gy` from 0 to past the maximum: (dose, volume mm³).
    pub fn cumulative(&self, step_gy: f64) -> Vec<(f64, f64)> {
        let steps = (self.max() / step_gy).floor() as usize + 2;
        (0..steps)
            .map(|s| {
                let d = s as f64 * step_gy;
                (d, self.volume_at_least(d))
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use medxr_volume::rt::{Contour, ContourKind, Roi};
    use medxr_volume::{Geometry, Modality, Rescale, Voxels};

    /// A dose rising 1 Gy per mm along x (0 Gy at x = 0), on a 2 mm grid with 3 mm slices.
    fn ramp() -> Volume {
        let g = Geometry::axis_aligned(
            [51, 51, 21],
            DVec3::new(2.0, 2.0, 3.0),
            DVec3::new(0.0, -50.0, -30.0),
        )
        .unwrap();
        let values: Vec<f32> = (0..g.voxel_count())
            .map(|n| (n % 51) as f32 * 2.0)
            .collect();
        Volume::new(
            g,
            Voxels::F32(values),
            Rescale::IDENTITY,
            Modality::Dose,
            "ramp",
        )
        .unwrap()
    }

    fn square_roi(x0: f64, x1: f64, planes: &[f64]) -> PlanarStructure {
        let contours = planes
            .iter()
            .map(|&z| Contour {
                kind: ContourKind::ClosedPlanar,
                points: vec![
                    DVec3::new(x0, -10.0, z),
                    DVec3::new(x1, -10.0, z),
                    DVec3::new(x1, 10.0, z),
                    DVec3::new(x0, 10.0, z),
                ],
            })
            .collect();
        PlanarStructure::from_roi(&Roi {
            number: 1,
            name: "box".into(),
            color: [0, 0, 255],
            contours,
        })
        .unwrap()
    }

    #[test]
    fn a_box_in_a_dose_ramp_has_the_ramps_statistics() {
        // x from 21 to 61 mm: pixel centres at 22, 24, ..., 60 (20 columns), planes between the
        // dose slices (at 1.5 mm offsets).
        let s = square_roi(21.0, 61.0, &[-4.5, -1.5, 1.5, 4.5]);
        let dvh = Dvh::compute(&s, &ramp(), 1).unwrap();
        assert_eq!(dvh.samples(), 20 * 10 * 4);
        assert_eq!(dvh.volume_mm3, 40.0 * 20.0 * 12.0);
        assert_eq!(dvh.outside_fraction, 0.0);
        assert_eq!((dvh.min(), dvh.max()), (22.0, 60.0));
        assert!((dvh.mean() - 41.0).abs() < 1e-9);
        // The hottest 5 % is the top column (60 Gy), the hottest half from 42 Gy.
        assert_eq!(dvh.dose_to_percent(5.0), 60.0);
        assert_eq!(dvh.dose_to_percent(50.0), 42.0);
        assert_eq!(dvh.dose_to_percent(100.0), 22.0);
        assert_eq!(dvh.volume_at_least(50.0), dvh.volume_mm3 * 6.0 / 20.0);
        let curve = dvh.cumulative(10.0);
        assert_eq!(curve[0], (0.0, dvh.volume_mm3));
        assert_eq!(curve[3], (30.0, dvh.volume_mm3 * 16.0 / 20.0));
        assert_eq!(curve.last().unwrap().1, 0.0);
        // Subdividing the pixels samples the ramp at 21.5, 22.5, ...: the same mean.
        let fine = Dvh::compute(&s, &ramp(), 2).unwrap();
        assert_eq!(fine.samples(), 4 * dvh.samples());
        assert!((fine.mean() - 41.0).abs() < 1e-9);
        assert_eq!(fine.min(), 21.5);
    }

    #[test]
    fn planes_outside_the_grid_count_in_the_volume_only() {
        // Slices span z -30..30 mm; the planes at 33 and 36 mm are outside.
        let s = square_roi(21.0, 61.0, &[27.0, 30.0, 33.0, 36.0]);
        let dvh = Dvh::compute(&s, &ramp(), 1).unwrap();
        assert_eq!(dvh.outside_fraction, 0.5);
        assert_eq!(dvh.volume_mm3, 40.0 * 20.0 * 12.0);
        assert_eq!(dvh.volume_at_least(0.0), dvh.volume_mm3);
        let away = square_roi(21.0, 61.0, &[90.0, 93.0]);
        assert_eq!(
            Dvh::compute(&away, &ramp(), 1).unwrap_err().to_string(),
            "ROI \"box\" lies outside the dose grid"
        );
        let thin = square_roi(22.5, 23.5, &[0.0, 3.0]);
        assert!(matches!(
            Dvh::compute(&thin, &ramp(), 1),
            Err(DvhError::TooSmall { .. })
        ));
        assert_eq!(Dvh::compute(&thin, &ramp(), 4).unwrap().min(), 22.75);
    }
}
