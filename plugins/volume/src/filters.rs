//! Volume pre-filters of the NIfTI-to-mesh pipelines, on `f32` grids in a volume's geometry:
//! Gaussian (sigma in mm or voxels), multi-scale Gaussian, Perona-Malik anisotropic diffusion,
//! cubic B-spline upsampling, normalisation to [0, 1], and padding.

use crate::{Geometry, Modality, Rescale, Volume, Voxels};
use glam::DVec3;
use rayon::prelude::*;

/// Values on a grid, ready to filter: what a [`Volume`] holds, as `f32` physical values.
#[derive(Clone, Debug, PartialEq)]
pub struct Field {
    pub geometry: Geometry,
    pub values: Vec<f32>,
}

impl Field {
    pub fn from_volume(volume: &Volume) -> Self {
        let values = (0..volume.voxels.len())
            .into_par_iter()
            .map(|n| volume.rescale.apply(volume.voxels.stored(n)) as f32)
            .collect();
        Self {
            geometry: volume.geometry.clone(),
            values,
        }
    }

    /// 1 inside `label`, 0 elsewhere.
    pub fn mask(volume: &Volume, label: i64) -> Self {
        let values = (0..volume.voxels.len())
            .into_par_iter()
            .map(|n| {
                (volume.rescale.apply(volume.voxels.stored(n)).round() as i64 == label) as u8 as f32
            })
            .collect();
        Self {
            geometry: volume.geometry.clone(),
            values,
        }
    }

    pub fn to_volume(&self) -> Volume {
        Volume::new(
            self.geometry.clone(),
            Voxels::F32(self.values.clone()),
            Rescale::IDENTITY,
            Modality::Other,
            "filtered",
        )
        .expect("values cover the grid")
    }

    /// The field grown by `n` voxels of `fill` on every side (so surfaces close and filters
    /// have room), in the same patient space.
    pub fn padded(&self, n: usize, fill: f32) -> Self {
        let g = &self.geometry;
        let size = g.size.map(|s| s + 2 * n);
        let origin = g.index_to_lps(DVec3::splat(-(n as f64)));
        let geometry =
            Geometry::new(size, g.spacing, origin, g.direction).expect("a larger grid is valid");
        let mut values = vec![fill; geometry.voxel_count()];
        let [nx, ny, _] = g.size;
        values
            .par_chunks_mut(size[0] * size[1])
            .enumerate()
            .for_each(|(k, plane)| {
                if k < n || k >= n + g.size[2] {
                    return;
                }
                for j in 0..ny {
                    let src = nx * (j + ny * (k - n));
                    let dst = n + size[0] * (j + n);
                    plane[dst..dst + nx].copy_from_slice(&self.values[src..src + nx]);
                }
            });
        Self { geometry, values }
    }
}

/// Apply `f` to every line of the grid along `axis` (0 = i, 1 = j, 2 = k), in parallel: the
/// loop of every separable filter.
pub fn along_axis<T: Copy + Default + Send + Sync>(
    values: &mut [T],
    size: [usize; 3],
    axis: usize,
    f: &(dyn Fn(&mut [T]) + Sync),
) {
    let [nx, ny, nz] = size;
    match axis {
        0 => values.par_chunks_mut(nx).for_each(f),
        1 => values.par_chunks_mut(nx * ny).for_each(|plane| {
            let mut line = vec![T::default(); ny];
            for i in 0..nx {
                (0..ny).for_each(|j| line[j] = plane[i + nx * j]);
                f(&mut line);
                (0..ny).for_each(|j| plane[i + nx * j] = line[j]);
            }
        }),
        _ => {
            let columns: Vec<Vec<T>> = (0..nx * ny)
                .into_par_iter()
                .map(|c| {
                    let mut line: Vec<T> = (0..nz).map(|k| values[c + nx * ny * k]).collect();
                    f(&mut line);
                    line
                })
                .collect();
            values
                .par_chunks_mut(nx * ny)
                .enumerate()
                .for_each(|(k, plane)| {
                    plane
                        .iter_mut()
                        .enumerate()
                        .for_each(|(c, v)| *v = columns[c][k])
                });
        }
    }
}

/// Convolve one line with a normalised Gaussian of `sigma` samples, edges clamped.
fn gaussian_line(line: &mut [f32], sigma: f64) {
    if sigma <= 0.0 || line.len() < 2 {
        return;
    }
    let radius = (3.0 * sigma).ceil() as isize;
    let kernel: Vec<f64> = (-radius..=radius)
        .map(|x| (-(x * x) as f64 / (2.0 * sigma * sigma)).exp())
        .collect();
    let total: f64 = kernel.iter().sum();
    let n = line.len() as isize;
    let input = line.to_vec();
    for (i, out) in line.iter_mut().enumerate() {
        let sum: f64 = kernel
            .iter()
            .enumerate()
            .map(|(k, w)| {
                w * input[(i as isize + k as isize - radius).clamp(0, n - 1) as usize] as f64
            })
            .sum();
        *out = (sum / total) as f32;
    }
}

/// Gaussian smoothing with `sigma_mm` millimetres along every axis.
pub fn gaussian(field: &Field, sigma_mm: f64) -> Field {
    let s = field.geometry.spacing;
    gaussian_voxels(field, [sigma_mm / s.x, sigma_mm / s.y, sigma_mm / s.z])
}

/// Gaussian smoothing with the given sigma in voxels along i, j and k.
pub fn gaussian_voxels(field: &Field, sigma: [f64; 3]) -> Field {
    let mut values = field.values.clone();
    for (axis, &s) in sigma.iter().enumerate() {
        along_axis(&mut values, field.geometry.size, axis, &|line| {
            gaussian_line(line, s)
        });
    }
    Field {
        geometry: field.geometry.clone(),
        values,
    }
}

/// The mean of Gaussian smoothings at each sigma (voxels): coarse shape and fine detail in one.
pub fn multiscale_gaussian(field: &Field, sigmas: &[f64]) -> Field {
    let smoothed: Vec<Field> = sigmas
        .iter()
        .map(|&s| gaussian_voxels(field, [s; 3]))
        .collect();
    let values = (0..field.values.len())
        .into_par_iter()
        .map(|n| smoothed.iter().map(|f| f.values[n]).sum::<f32>() / sigmas.len() as f32)
        .collect();
    Field {
        geometry: field.geometry.clone(),
        values,
    }
}

/// Values scaled linearly to [0, 1] (a constant field becomes 0).
pub fn normalise(field: &Field) -> Field {
    let (lo, hi) = field
        .values
        .par_iter()
        .fold(
            || (f32::INFINITY, f32::NEG_INFINITY),
            |(a, b), &v| (a.min(v), b.max(v)),
        )
        .reduce(
            || (f32::INFINITY, f32::NEG_INFINITY),
            |a, b| (a.0.min(b.0), a.1.max(b.1)),
        );
    let range = hi - lo;
    let values = field
        .values
        .par_iter()
        .map(|&v| if range > 0.0 { (v - lo) / range } else { 0.0 })
        .collect();
    Field {
        geometry: field.geometry.clone(),
        values,
    }
}

/// Perona-Malik anisotropic diffusion: `iterations` explicit steps of
/// `dI/dt = div(g(|grad I|) grad I)` with `g(x) = exp(-(x/kappa)²)` over the six face
/// neighbours (differences per mm), time step `dt` (stable up to 1/6 of the smallest squared spacing).
pub fn perona_malik(field: &Field, iterations: usize, kappa: f32, dt: f32) -> Field {
    let g = &field.geometry;
    let [nx, ny, nz] = g.size;
    let s = g.spacing.as_vec3();
    let step = dt.min(s.min_element().powi(2) / 6.0);
    let mut values = field.values.clone();
    for _ in 0..iterations {
        let current = values.clone();
        values
            .par_chunks_mut(nx * ny)
            .enumerate()
            .for_each(|(k, plane)| {
                for j in 0..ny {
                    for i in 0..nx {
                        let at = i + nx * (j + ny * k);
                        let v = current[at];
                        let mut flow = 0.0;
                        let mut side = |inside: bool, n: usize, h: f32| {
                            if inside {
                                let d = (current[n] - v) / h;
                                flow += (-(d / kappa).powi(2)).exp() * d / h;
                            }
                        };
                        side(i > 0, at.wrapping_sub(1), s.x);
                        side(i + 1 < nx, at + 1, s.x);
                        side(j > 0, at.wrapping_sub(nx), s.y);
                        side(j + 1 < ny, at + nx, s.y);
                        side(k > 0, at.wrapping_sub(nx * ny), s.z);
                        side(k + 1 < nz, at + nx * ny, s.z);
                        plane[i + nx * j] = v + step * flow;
                    }
                }
            });
    }
    Field {
        geometry: field.geometry.clone(),
        values,
    }
}

/// The cubic B-spline coefficients of one line (Unser's recursive prefilter, mirror edges).
fn bspline_coefficients(line: &mut [f32]) {
    let n = line.len();
    if n < 2 {
        return;
    }
    let z = 3f64.sqrt() - 2.0;
    let lambda = (1.0 - z) * (1.0 - 1.0 / z);
    let mut c: Vec<f64> = line.iter().map(|&v| v as f64 * lambda).collect();
    // Causal initialisation over the mirrored signal, truncated where z^k is negligible.
    let horizon = n.min(((1e-9f64).ln() / z.abs().ln()).ceil() as usize);
    let mut sum = c[0];
    let mut zk = z;
    for value in c.iter().take(horizon).skip(1) {
        sum += zk * value;
        zk *= z;
    }
    c[0] = sum;
    for k in 1..n {
        c[k] += z * c[k - 1];
    }
    c[n - 1] = (z / (z * z - 1.0)) * (z * c[n - 2] + c[n - 1]);
    for k in (0..n - 1).rev() {
        c[k] = z * (c[k + 1] - c[k]);
    }
    line.iter_mut().zip(c).for_each(|(v, c)| *v = c as f32);
}

/// The cubic B-spline weights of the four samples around fractional offset `t` in [0, 1).
fn bspline_weights(t: f64) -> [f64; 4] {
    let t2 = t * t;
    let t3 = t2 * t;
    [
        (1.0 - t).powi(3) / 6.0,
        (3.0 * t3 - 6.0 * t2 + 4.0) / 6.0,
        (-3.0 * t3 + 3.0 * t2 + 3.0 * t + 1.0) / 6.0,
        t3 / 6.0,
    ]
}

/// Resample one line of B-spline coefficients at `m` points spanning the same first-to-last
/// sample extent.
fn bspline_resample(coefficients: &[f32], m: usize) -> Vec<f32> {
    let n = coefficients.len() as isize;
    let mirror = |k: isize| -> f64 {
        let period = 2 * (n - 1).max(1);
        let k = k.rem_euclid(period);
        coefficients[(if k < n { k } else { period - k }) as usize] as f64
    };
    (0..m)
        .map(|q| {
            let x = if m > 1 {
                q as f64 * (n - 1) as f64 / (m - 1) as f64
            } else {
                0.0
            };
            let base = x.floor();
            let w = bspline_weights(x - base);
            (0..4)
                .map(|k| w[k] * mirror(base as isize - 1 + k as isize))
                .sum::<f64>() as f32
        })
        .collect()
}

/// Cubic B-spline upsampling by `factor` along every axis: `round((n - 1) factor) + 1` samples
/// spanning the same voxel-centre extent, so the grid keeps its patient-space position (the
/// "affine back" is the new geometry).
pub fn bspline_upsample(field: &Field, factor: f64) -> Field {
    let g = &field.geometry;
    let new_size = g.size.map(|n| {
        if n > 1 {
            ((n - 1) as f64 * factor).round() as usize + 1
        } else {
            1
        }
    });
    let spacing = DVec3::from_array([0, 1, 2].map(|a| {
        if new_size[a] > 1 {
            g.spacing[a] * (g.size[a] - 1) as f64 / (new_size[a] - 1) as f64
        } else {
            g.spacing[a]
        }
    }));
    let mut values = field.values.clone();
    let mut size = g.size;
    for axis in 0..3 {
        along_axis(&mut values, size, axis, &bspline_coefficients);
        // Resample this axis: lines of the old length become lines of the new.
        let mut next_size = size;
        next_size[axis] = new_size[axis];
        let [nx, ny, _] = size;
        let [mx, my, mz] = next_size;
        let mut out = vec![0.0f32; mx * my * mz];
        let line_of = |a: usize, b: usize| -> Vec<f32> {
            match axis {
                0 => values[nx * (a + ny * b)..nx * (a + ny * b) + nx].to_vec(),
                1 => (0..ny).map(|j| values[a + nx * (j + ny * b)]).collect(),
                _ => (0..size[2])
                    .map(|k| values[a + nx * (b + ny * k)])
                    .collect(),
            }
        };
        let (outer_a, outer_b) = match axis {
            0 => (ny, size[2]),
            1 => (nx, size[2]),
            _ => (nx, ny),
        };
        let lines: Vec<Vec<f32>> = (0..outer_a * outer_b)
            .into_par_iter()
            .map(|c| bspline_resample(&line_of(c % outer_a, c / outer_a), new_size[axis]))
            .collect();
        for (c, line) in lines.iter().enumerate() {
            let (a, b) = (c % outer_a, c / outer_a);
            for (q, &v) in line.iter().enumerate() {
                let at = match axis {
                    0 => q + mx * (a + my * b),
                    1 => a + mx * (q + my * b),
                    _ => a + mx * (b + my * q),
                };
                out[at] = v;
            }
        }
        values = out;
        size = next_size;
    }
    let geometry = Geometry::new(new_size, spacing, g.origin, g.direction)
        .expect("an upsampled grid is valid");
    Field { geometry, values }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn field(size: [usize; 3], spacing: DVec3, f: impl Fn(DVec3) -> f32) -> Field {
        let geometry = Geometry::axis_aligned(size, spacing, DVec3::new(-3.0, 2.0, 10.0)).unwrap();
        let values = (0..geometry.voxel_count())
            .map(|n| {
                f(geometry.index_to_lps(DVec3::new(
                    (n % size[0]) as f64,
                    ((n / size[0]) % size[1]) as f64,
                    (n / (size[0] * size[1])) as f64,
                )))
            })
            .collect();
        Field { geometry, values }
    }

    #[test]
    fn gaussian_keeps_a_constant_and_the_mass_of_a_spike_and_spreads_it_by_sigma() {
        let flat = field([9, 8, 7], DVec3::ONE, |_| 3.0);
        assert!(
            gaussian(&flat, 2.0)
                .values
                .iter()
                .all(|&v| (v - 3.0).abs() < 1e-5)
        );
        let mut spike = field([41, 1, 1], DVec3::splat(0.5), |_| 0.0);
        spike.values[20] = 1.0;
        let smoothed = gaussian(&spike, 2.0); // 4 samples
        let mass: f32 = smoothed.values.iter().sum();
        assert!((mass - 1.0).abs() < 1e-5);
        let variance: f32 = smoothed
            .values
            .iter()
            .enumerate()
            .map(|(i, v)| v * ((i as f32 - 20.0) * 0.5).powi(2))
            .sum();
        assert!(
            (variance.sqrt() - 2.0).abs() < 0.02,
            "sigma {} mm",
            variance.sqrt()
        );
    }

    #[test]
    fn bspline_upsampling_keeps_the_extent_and_reproduces_a_cubic_inside() {
        let cubic = |p: DVec3| (0.02 * p.x.powi(3) - 0.3 * p.y * p.y + p.z) as f32;
        let coarse = field([12, 10, 9], DVec3::new(1.0, 2.0, 1.5), cubic);
        let fine = bspline_upsample(&coarse, 1.5);
        // The corner samples, where both grids have a voxel centre, come back exactly.
        let at =
            |f: &Field, i: usize, j: usize, k: usize| f.values[f.geometry.linear_index(i, j, k)];
        assert!(
            (at(&fine, 0, 0, 0) - at(&coarse, 0, 0, 0)).abs() < 1e-3,
            "{} vs {}",
            at(&fine, 0, 0, 0),
            at(&coarse, 0, 0, 0)
        );
        assert!((at(&fine, 17, 14, 12) - at(&coarse, 11, 9, 8)).abs() < 1e-3);
        assert_eq!(fine.geometry.size, [18, 15, 13]);
        let (a, b) = (
            coarse.geometry.index_to_lps(coarse.geometry.max_index()),
            fine.geometry.index_to_lps(fine.geometry.max_index()),
        );
        assert!(
            (a - b).length() < 1e-9,
            "the last voxel centre stays at {a}"
        );
        assert_eq!(fine.geometry.origin, coarse.geometry.origin);
        // Cubic B-splines reproduce cubic polynomials; the mirrored edges' error decays by
        // 0.27 a sample, so look four coarse samples in.
        let g = &fine.geometry;
        let (coarse_size, mut checked) = (coarse.geometry.size, 0);
        for n in 0..fine.values.len() {
            let ijk = [n % 18, (n / 18) % 15, n / 270];
            let coarse_at =
                |k: usize| ijk[k] as f64 * (coarse_size[k] - 1) as f64 / (g.size[k] - 1) as f64;
            if (0..3).all(|k| coarse_at(k) >= 4.0 && coarse_at(k) <= (coarse_size[k] - 5) as f64) {
                checked += 1;
                let p = g.index_to_lps(DVec3::new(ijk[0] as f64, ijk[1] as f64, ijk[2] as f64));
                // Within 0.1 % of the field's 40-unit range.
                assert!(
                    (fine.values[n] - cubic(p)).abs() < 0.04,
                    "at {p}: {} vs {}",
                    fine.values[n],
                    cubic(p)
                );
            }
        }
        assert!(checked >= 4, "{checked} points checked");
    }

    #[test]
    fn perona_malik_smooths_noise_inside_regions_but_keeps_a_strong_edge() {
        // A step from 0 to 1 along i with small ripples on both sides.
        let stepped = field(
            [20, 6, 6],
            DVec3::ONE,
            |p| if p.x < 6.5 { 0.0 } else { 1.0 } + 0.02 * ((p.y * 3.0 + p.z * 5.0).sin() as f32),
        );
        let out = perona_malik(&stepped, 15, 0.1, 0.15);
        let ripple = |f: &Field| {
            (0..36)
                .map(|c| f.values[2 + 20 * c])
                .fold(f32::NEG_INFINITY, f32::max)
                - (0..36)
                    .map(|c| f.values[2 + 20 * c])
                    .fold(f32::INFINITY, f32::min)
        };
        assert!(
            ripple(&out) < 0.5 * ripple(&stepped),
            "{} -> {}",
            ripple(&stepped),
            ripple(&out)
        );
        let edge = |f: &Field| f.values[10 + 20 * 14] - f.values[9 + 20 * 14];
        assert!(
            edge(&out) > 0.9 * edge(&stepped),
            "the edge stays: {} -> {}",
            edge(&stepped),
            edge(&out)
        );
        let n = normalise(&out);
        let (lo, hi) = n
            .values
            .iter()
            .fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), &v| {
                (a.min(v), b.max(v))
            });
        assert_eq!((lo, hi), (0.0, 1.0));
    }

    #[test]
    fn padding_keeps_values_in_their_patient_position() {
        let f = field([3, 4, 5], DVec3::new(1.0, 2.0, 3.0), |p| p.x as f32);
        let p = f.padded(2, -7.0);
        assert_eq!(p.geometry.size, [7, 8, 9]);
        let at =
            |f: &Field, i: usize, j: usize, k: usize| f.values[f.geometry.linear_index(i, j, k)];
        assert_eq!(at(&p, 3, 3, 3), at(&f, 1, 1, 1));
        assert_eq!(
            p.geometry.index_to_lps(DVec3::new(3.0, 3.0, 3.0)),
            f.geometry.index_to_lps(DVec3::ONE)
        );
        assert_eq!(at(&p, 0, 0, 0), -7.0);
    }
}
