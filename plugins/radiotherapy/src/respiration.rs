//! Respiration-artifact smoothing of the body surface (the paper's chapter 4): the body contour
//! of every axial slice is traced at the same A angles from one centre axis (angular point
//! tracing), each angle's radii along the slices form a signal, and a multi-pass moving average
//! along the slices flattens the breathing wave. Passes stop by the SDE criterion (Eq 4.3-4.7);
//! the result is merged back into the original inside a slice range and an angle range, with
//! linear blending at their borders.

use crate::body::skin_value;
use glam::DVec3;
use medxr_mesh::Mesh;
use medxr_mesh::contours::ContourError;
use medxr_volume::Volume;
use rayon::prelude::*;

/// The traced body: `radii[k][a]` is the distance (mm) from the centre axis to the skin in slice
/// `k` at angle `a * 360 / A` degrees, angles measured in the slice plane from the grid's +i axis
/// towards +j (for an axial LPS grid: from the patient's left towards posterior).
/// Body contours that cannot be traced or smoothed as asked.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum RespirationError {
    #[error("{0} angles: use 8 to 3600")]
    Angles(usize),
    #[error("the body mask is empty")]
    EmptyBody,
    #[error("slice {0} holds no body; limit the slices to the body's extent")]
    NoBodyInSlice(usize),
    #[error("the moving-average kernel must be odd and at least 3, not {0}")]
    Kernel(usize),
    #[error("slice range {a}:{b} is outside the {slices} slices (0:{})", slices - 1)]
    SliceRange { a: usize, b: usize, slices: usize },
}

medxr_volume::error_messages!(RespirationError);

#[derive(Clone, Debug, PartialEq)]
pub struct BodyContours {
    /// The centre axis: a point of it (LPS) on slice 0 and the slice normal direction.
    pub centre: DVec3,
    pub axis_i: DVec3,
    pub axis_j: DVec3,
    pub slice_step: DVec3,
    pub radii: Vec<Vec<f64>>,
}

impl BodyContours {
    pub fn angles(&self) -> usize {
        self.radii.first().map_or(0, Vec::len)
    }

    fn angle(&self, a: usize) -> f64 {
        std::f64::consts::TAU * a as f64 / self.angles() as f64
    }

    /// The LPS point of slice `k` at angle index `a` and radius `r`.
    pub fn point(&self, k: usize, a: usize, r: f64) -> DVec3 {
        let t = self.angle(a);
        self.centre
            + self.slice_step * k as f64
            + (self.axis_i * t.cos() + self.axis_j * t.sin()) * r
    }

    /// The closed surface through every slice's contour.
    pub fn surface(&self) -> Result<Mesh, ContourError> {
        let contours: Vec<Vec<DVec3>> = (0..self.radii.len())
            .map(|k| {
                (0..self.angles())
                    .map(|a| self.point(k, a, self.radii[k][a]))
                    .collect()
            })
            .collect();
        medxr_mesh::contours::surface_from_contours(&contours)
    }
}

/// Angular point tracing: in every slice, rays from the centre axis at `angles` equal angles; each
/// finds where the bilinear [`skin_value`] field last crosses `skin_hu` going outwards, refined by bisection to 0.01 mm.
pub fn trace(
    ct: &Volume,
    body: &[bool],
    skin_hu: f64,
    angles: usize,
) -> Result<BodyContours, RespirationError> {
    let g = &ct.geometry;
    if !(8..=3600).contains(&angles) {
        return Err(RespirationError::Angles(angles));
    }
    let [nx, ny, nz] = g.size;
    // The centre axis: the middle of the body's in-plane bounding box, one axis for all slices.
    let (mut lo, mut hi) = ([usize::MAX; 2], [0usize; 2]);
    for (n, _) in body.iter().enumerate().filter(|(_, b)| **b) {
        let (i, j) = (n % nx, (n / nx) % ny);
        lo = [lo[0].min(i), lo[1].min(j)];
        hi = [hi[0].max(i), hi[1].max(j)];
    }
    if lo[0] == usize::MAX {
        return Err(RespirationError::EmptyBody);
    }
    let centre_index = DVec3::new(
        0.5 * (lo[0] + hi[0]) as f64,
        0.5 * (lo[1] + hi[1]) as f64,
        0.0,
    );
    let (axis_i, axis_j, axis_k) = (g.direction.col(0), g.direction.col(1), g.direction.col(2));
    let centre = g.index_to_lps(centre_index);
    let reach = (nx as f64 * g.spacing.x).hypot(ny as f64 * g.spacing.y);
    let field = |p: DVec3| -> f64 {
        let q = g.lps_to_index(p);
        let (x, y, k) = (q.x, q.y, q.z.round() as usize);
        if x < 0.0 || y < 0.0 || x > (nx - 1) as f64 || y > (ny - 1) as f64 {
            return f64::NEG_INFINITY;
        }
        let (i0, j0) = (
            (x as usize).min(nx.saturating_sub(2)),
            (y as usize).min(ny.saturating_sub(2)),
        );
        let (tx, ty) = (x - i0 as f64, y - j0 as f64);
        let v = |i: usize, j: usize| {
            let (i, j) = (i.min(nx - 1), j.min(ny - 1));
            skin_value(ct.value(i, j, k), body[g.linear_index(i, j, k)], skin_hu)
        };
        let a = v(i0, j0) + (v(i0 + 1, j0) - v(i0, j0)) * tx;
        let b = v(i0, j0 + 1) + (v(i0 + 1, j0 + 1) - v(i0, j0 + 1)) * tx;
        a + (b - a) * ty
    };
    let step = 0.25 * g.spacing.x.min(g.spacing.y);
    let radii: Vec<Vec<f64>> = (0..nz)
        .into_par_iter()
        .map(|k| {
            let slice_centre = centre + axis_k * g.spacing.z * k as f64;
            (0..angles)
                .map(|a| {
                    let t = std::f64::consts::TAU * a as f64 / angles as f64;
                    let dir = axis_i * t.cos() + axis_j * t.sin();
                    let at = |r: f64| field(slice_centre + dir * r);
                    // Inwards from beyond the grid to the first point inside the skin.
                    let mut r = reach;
                    while r > 0.0 && at(r) < skin_hu {
                        r -= step;
                    }
                    if r <= 0.0 {
                        return 0.0;
                    }
                    let (mut inside, mut outside) = (r, r + step);
                    while outside - inside > 0.01 {
                        let mid = 0.5 * (inside + outside);
                        if at(mid) >= skin_hu {
                            inside = mid;
                        } else {
                            outside = mid;
                        }
                    }
                    0.5 * (inside + outside)
                })
                .collect()
        })
        .collect();
    if let Some(k) = radii.iter().position(|r| r.iter().all(|v| *v == 0.0)) {
        return Err(RespirationError::NoBodyInSlice(k));
    }
    Ok(BodyContours {
        centre,
        axis_i,
        axis_j,
        slice_step: axis_k * g.spacing.z,
        radii,
    })
}

/// Where and how much to smooth.
#[derive(Clone, Debug, PartialEq)]
pub struct SmoothOptions {
    /// Moving-average kernel size N (odd, slices).
    pub kernel: usize,
    /// Stop once a pass adds less than `1 / sde_factor` of the first pass's T_SDE.
    pub sde_factor: f64,
    pub max_passes: usize,
    /// Slices whose smoothed radii are kept (inclusive), `None` for all.
    pub slices: Option<(usize, usize)>,
    /// Angles (degrees, as in [`BodyContours`]) whose smoothed radii are kept; may wrap past 360.
    pub angle_range: Option<(f64, f64)>,
    /// Width of the linear blend outside the slice range (slices) and the angle range (degrees).
    pub blend_slices: usize,
    pub blend_degrees: f64,
}

impl Default for SmoothOptions {
    fn default() -> Self {
        Self {
            kernel: 3,
            sde_factor: 5.0,
            max_passes: 50,
            slices: None,
            angle_range: None,
            blend_slices: 3,
            blend_degrees: 10.0,
        }
    }
}

/// What the smoothing did.
#[derive(Clone, Debug, PartialEq)]
pub struct SmoothReport {
    pub passes: usize,
    /// T_SDE (Eq 4.7, summed over the angles in range) after each pass, percent.
    pub t_sde: Vec<f64>,
    /// Per slice: the largest and the mean radial displacement (mm).
    pub max_displacement: Vec<f64>,
    pub mean_displacement: Vec<f64>,
}

/// Standard error of the mean of one angle's signal (Eq 4.3-4.5).
fn sde(signal: &[f64]) -> f64 {
    let n = signal.len() as f64;
    let mean = signal.iter().sum::<f64>() / n;
    let sd = (signal.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n).sqrt();
    sd / n.sqrt()
}

/// One moving-average pass (Eq 4.2) with the ends replicated.
fn moving_average(signal: &[f64], kernel: usize) -> Vec<f64> {
    let h = (kernel / 2) as isize;
    let n = signal.len() as isize;
    (0..n)
        .map(|i| {
            (-h..=h)
                .map(|j| signal[(i + j).clamp(0, n - 1) as usize])
                .sum::<f64>()
                / kernel as f64
        })
        .collect()
}

/// 1 inside `[lo, hi]`, falling linearly to 0 over `width` outside it.
fn ramp(x: f64, lo: f64, hi: f64, width: f64) -> f64 {
    let outside = (lo - x).max(x - hi).max(0.0);
    if width <= 0.0 {
        return (outside == 0.0) as u8 as f64;
    }
    (1.0 - outside / width).max(0.0)
}

/// Smooth the contours' radii along the slices; returns the smoothed contours and the report.
pub fn smooth(
    contours: &BodyContours,
    options: &SmoothOptions,
) -> Result<(BodyContours, SmoothReport), RespirationError> {
    if options.kernel < 3 || options.kernel.is_multiple_of(2) {
        return Err(RespirationError::Kernel(options.kernel));
    }
    let slices = contours.radii.len();
    let angles = contours.angles();
    if let Some((a, b)) = options.slices
        && (a > b || b >= slices)
    {
        return Err(RespirationError::SliceRange { a, b, slices });
    }
    let angle_weight = |a: usize| -> f64 {
        let Some((lo, hi)) = options.angle_range else {
            return 1.0;
        };
        let deg = 360.0 * a as f64 / angles as f64;
        // The range may wrap past 360; test the angle and its turns either side.
        [-360.0, 0.0, 360.0]
            .iter()
            .map(|turn| ramp(deg + turn, lo, hi.max(lo), options.blend_degrees))
            .fold(0.0, f64::max)
    };
    let slice_weight = |k: usize| -> f64 {
        options.slices.map_or(1.0, |(a, b)| {
            ramp(k as f64, a as f64, b as f64, options.blend_slices as f64)
        })
    };
    let signal = |a: usize| -> Vec<f64> { contours.radii.iter().map(|r| r[a]).collect() };
    let original: Vec<Vec<f64>> = (0..angles).map(signal).collect();
    let sde_original: Vec<f64> = original.iter().map(|s| sde(s)).collect();
    let in_range: Vec<usize> = (0..angles).filter(|&a| angle_weight(a) > 0.0).collect();
    let mut current = original.clone();
    let mut t_sde = Vec::new();
    for _ in 0..options.max_passes {
        current = current
            .iter()
            .map(|s| moving_average(s, options.kernel))
            .collect();
        // Eq 4.6 per angle (a flat signal has nothing to reduce), Eq 4.7 over the angles in range.
        let total: f64 = in_range
            .iter()
            .filter(|&&a| sde_original[a] > 1e-12)
            .map(|&a| 100.0 * (sde_original[a] - sde(&current[a])) / sde_original[a])
            .sum();
        t_sde.push(total);
        let n = t_sde.len();
        if n >= 2 && t_sde[n - 1] - t_sde[n - 2] < t_sde[0] / options.sde_factor {
            break;
        }
    }
    let mut smoothed = contours.clone();
    let mut max_displacement = vec![0.0; slices];
    let mut mean_displacement = vec![0.0; slices];
    for k in 0..slices {
        for a in 0..angles {
            let w = slice_weight(k) * angle_weight(a);
            let r = original[a][k] + w * (current[a][k] - original[a][k]);
            let moved = (r - original[a][k]).abs();
            max_displacement[k] = f64::max(max_displacement[k], moved);
            mean_displacement[k] += moved / angles as f64;
            smoothed.radii[k][a] = r;
        }
    }
    Ok((
        smoothed,
        SmoothReport {
            passes: t_sde.len(),
            t_sde,
            max_displacement,
            mean_displacement,
        },
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::body::{BodyOptions, SKIN_HU, body_mask};
    use medxr_volume::{Geometry, Modality, Rescale, Voxels};

    const SEMI: (f64, f64) = (120.0, 80.0);
    const WAVE_MM: f64 = 5.0;
    const WAVE_SLICES: f64 = 6.0;

    /// An elliptical water body whose anterior half breathes: its y semi-axis grows by a sinusoid
    /// along the slices. Edges are partial-volume (4x4 supersampled) so tracing is sub-voxel.
    fn breathing_phantom() -> Volume {
        let size = [160, 120, 40];
        let spacing = DVec3::new(2.0, 2.0, 3.0);
        let origin = DVec3::new(-159.0, -119.0, 0.0);
        let g = Geometry::axis_aligned(size, spacing, origin).unwrap();
        let mut v = vec![0f32; g.voxel_count()];
        for k in 0..size[2] {
            let wave = WAVE_MM * (std::f64::consts::TAU * k as f64 / WAVE_SLICES).sin();
            for j in 0..size[1] {
                for i in 0..size[0] {
                    let mut inside = 0;
                    for s in 0..16 {
                        let x = origin.x + (i as f64 + ((s % 4) as f64 + 0.5) / 4.0 - 0.5) * 2.0;
                        let y = origin.y + (j as f64 + ((s / 4) as f64 + 0.5) / 4.0 - 0.5) * 2.0;
                        let b = if y < 0.0 { SEMI.1 + wave } else { SEMI.1 };
                        inside += ((x / SEMI.0).powi(2) + (y / b).powi(2) <= 1.0) as usize;
                    }
                    v[g.linear_index(i, j, k)] = -1000.0 + 1000.0 * inside as f32 / 16.0;
                }
            }
        }
        Volume::new(
            g,
            Voxels::F32(v),
            Rescale::IDENTITY,
            Modality::Ct,
            "breathing",
        )
        .unwrap()
    }

    /// Distance from the traced centre `c` at angle `t` to the un-waved ellipse.
    fn still_radius(c: DVec3, t: f64) -> f64 {
        let (ox, oy, dx, dy) = (
            c.x / SEMI.0,
            c.y / SEMI.1,
            t.cos() / SEMI.0,
            t.sin() / SEMI.1,
        );
        let (qa, qb, qc) = (
            dx * dx + dy * dy,
            2.0 * (ox * dx + oy * dy),
            ox * ox + oy * oy - 1.0,
        );
        (-qb + (qb * qb - 4.0 * qa * qc).sqrt()) / (2.0 * qa)
    }

    #[test]
    fn smoothing_removes_a_breathing_wave_and_keeps_the_volume() {
        let ct = breathing_phantom();
        let body = body_mask(&ct, &BodyOptions::default()).unwrap();
        let traced = trace(&ct, &body, SKIN_HU, 80).unwrap();
        let slices = traced.radii.len();
        // Tracing is sub-voxel: posterior radii (no wave) sit on the ellipse.
        let posterior = 20; // 90 degrees: +j, posterior.
        for k in 0..slices {
            let e = (traced.radii[k][posterior]
                - still_radius(traced.centre, std::f64::consts::FRAC_PI_2))
            .abs();
            assert!(e < 0.15, "slice {k}: traced {e} mm off");
        }
        let (smoothed, report) = smooth(&traced, &SmoothOptions::default()).unwrap();
        // Away from the first and last slices (the moving average replicates the ends, so a wave
        // cut mid-cycle there cannot be flattened), the anterior skin returns to the still ellipse.
        let reach = report.passes + 1;
        let mut worst: f64 = 0.0;
        for k in reach..slices - reach {
            for a in 0..80 {
                let t = std::f64::consts::TAU * a as f64 / 80.0;
                let e = (smoothed.radii[k][a] - still_radius(traced.centre, t)).abs();
                worst = worst.max(e);
            }
        }
        eprintln!(
            "passes {} T_SDE {:?} worst residual {worst:.3} mm",
            report.passes, report.t_sde
        );
        assert!(worst < 1.0, "residual {worst} mm");
        // The sampled wave peaks at 5 sin(60) = 4.33 mm; nearly all of it was moved.
        let moved = report.max_displacement.iter().cloned().fold(0.0, f64::max);
        assert!(moved > 3.5, "moved {moved} mm");
        let before = medxr_mesh::measure::enclosed_volume(&traced.surface().unwrap());
        let after = medxr_mesh::measure::enclosed_volume(&smoothed.surface().unwrap());
        let change = (after - before).abs() / before;
        eprintln!(
            "volume {before:.0} -> {after:.0} mm3 ({:.3} %)",
            100.0 * change
        );
        assert!(change < 0.01);
    }

    #[test]
    fn constraints_keep_the_original_outside_their_ranges_and_blend_at_the_borders() {
        let ct = breathing_phantom();
        let body = body_mask(&ct, &BodyOptions::default()).unwrap();
        let traced = trace(&ct, &body, SKIN_HU, 72).unwrap();
        let options = SmoothOptions {
            slices: Some((10, 25)),
            angle_range: Some((200.0, 340.0)),
            ..SmoothOptions::default()
        };
        let (s, _) = smooth(&traced, &options).unwrap();
        // Slice 5 is beyond the 3-slice blend; angle 90 (posterior) is outside the range.
        assert_eq!(s.radii[5], traced.radii[5]);
        assert!((0..40).all(|k| s.radii[k][18] == traced.radii[k][18]));
        // Slice 27 is two slices past the range: a third of the smoothing is kept.
        let full = smooth(
            &traced,
            &SmoothOptions {
                angle_range: options.angle_range,
                ..SmoothOptions::default()
            },
        )
        .unwrap()
        .0;
        let a = 270 / 5;
        let kept =
            (s.radii[27][a] - traced.radii[27][a]) / (full.radii[27][a] - traced.radii[27][a]);
        assert!((kept - 1.0 / 3.0).abs() < 1e-9, "{kept}");
        let bad = smooth(
            &traced,
            &SmoothOptions {
                slices: Some((10, 99)),
                ..SmoothOptions::default()
            },
        );
        assert!(
            bad.unwrap_err()
                .to_string()
                .contains("outside the 40 slices")
        );
    }
}
