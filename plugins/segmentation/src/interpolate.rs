//! Filling the slices between sparsely painted ones (Slicer's "fill between slices"), by
//! shape-based interpolation: the signed distance maps of the two painted slices on either side
//! are blended linearly and the blend's inside is the new contour.

use crate::morphology::squared_distance;
use glam::DVec3;
use rayon::prelude::*;

/// `mask` with every unpainted slice along `axis` (0 = i, 1 = j, 2 = k) that lies between two
/// painted slices filled in; painted slices are kept as they are.
pub fn fill_between_slices(
    mask: &[bool],
    size: [usize; 3],
    spacing: DVec3,
    axis: usize,
) -> Vec<bool> {
    let (u, v) = match axis {
        0 => (1, 2),
        1 => (0, 2),
        _ => (0, 1),
    };
    let plane = [size[u], size[v], 1];
    let plane_spacing = DVec3::new(spacing[u], spacing[v], 1.0);
    let index = |s: usize, a: usize, b: usize| {
        let mut p = [0; 3];
        p[axis] = s;
        p[u] = a;
        p[v] = b;
        p[0] + size[0] * (p[1] + size[1] * p[2])
    };
    let slice = |s: usize| -> Vec<bool> {
        (0..plane[0] * plane[1])
            .map(|n| mask[index(s, n % plane[0], n / plane[0])])
            .collect()
    };
    let painted: Vec<usize> = (0..size[axis])
        .filter(|&s| slice(s).iter().any(|&m| m))
        .collect();
    let mut out = mask.to_vec();
    let filled: Vec<(usize, Vec<bool>)> = painted
        .par_windows(2)
        .filter(|w| w[1] > w[0] + 1)
        .flat_map_iter(|w| {
            let (a, b) = (w[0], w[1]);
            let (da, db) = (
                signed_distance(&slice(a), plane, plane_spacing),
                signed_distance(&slice(b), plane, plane_spacing),
            );
            (a + 1..b).map(move |s| {
                let t = (s - a) as f64 / (b - a) as f64;
                (
                    s,
                    da.iter()
                        .zip(&db)
                        .map(|(x, y)| (1.0 - t) * x + t * y < 0.0)
                        .collect(),
                )
            })
        })
        .collect();
    for (s, inside) in filled {
        for (n, &m) in inside.iter().enumerate() {
            out[index(s, n % plane[0], n / plane[0])] = m;
        }
    }
    out
}

/// Negative inside (minus the distance to the nearest outside pixel), positive outside, in mm.
fn signed_distance(inside: &[bool], size: [usize; 3], spacing: DVec3) -> Vec<f64> {
    let to_inside = squared_distance(inside, size, spacing);
    let outside: Vec<bool> = inside.iter().map(|&m| !m).collect();
    let to_outside = squared_distance(&outside, size, spacing);
    inside
        .iter()
        .zip(to_inside.iter().zip(&to_outside))
        .map(|(&m, (a, b))| if m { -b.sqrt() } else { a.sqrt() })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn disc_slice(mask: &mut [bool], size: [usize; 3], k: usize, center: (f64, f64), r: f64) {
        for j in 0..size[1] {
            for i in 0..size[0] {
                if (i as f64 - center.0).hypot(j as f64 - center.1) <= r {
                    mask[i + size[0] * (j + size[1] * k)] = true;
                }
            }
        }
    }

    fn area(mask: &[bool], size: [usize; 3], k: usize) -> usize {
        mask[k * size[0] * size[1]..(k + 1) * size[0] * size[1]]
            .iter()
            .filter(|&&m| m)
            .count()
    }

    #[test]
    fn a_disc_painted_on_two_slices_fills_the_slices_between() {
        let size = [41, 41, 9];
        let mut mask = vec![false; 41 * 41 * 9];
        disc_slice(&mut mask, size, 2, (20.0, 20.0), 6.0);
        disc_slice(&mut mask, size, 6, (20.0, 20.0), 6.0);
        let filled = fill_between_slices(&mask, size, DVec3::new(1.0, 1.0, 3.0), 2);
        for k in 2..=6 {
            assert_eq!(
                area(&filled, size, k),
                area(&mask, size, 2),
                "slice {k} is the same disc"
            );
        }
        assert_eq!(area(&filled, size, 1), 0);
        assert_eq!(area(&filled, size, 7), 0);
    }

    #[test]
    fn between_two_overlapping_discs_the_contour_is_the_blend_of_their_distance_maps() {
        // Discs of 8 and 12 pixels, centres 8 apart. Halfway, the blend of the two distance maps
        // is negative where |p - a| + |p - b| < 20: an ellipse with foci at the centres.
        let size = [61, 61, 5];
        let (a, b) = ((26.0, 30.0), (34.0, 30.0));
        let mut mask = vec![false; 61 * 61 * 5];
        disc_slice(&mut mask, size, 0, a, 8.0);
        disc_slice(&mut mask, size, 4, b, 12.0);
        let filled = fill_between_slices(&mask, size, DVec3::ONE, 2);
        let ellipse = (0..61 * 61)
            .filter(|n| {
                let (x, y) = ((n % 61) as f64, (n / 61) as f64);
                (x - a.0).hypot(y - a.1) + (x - b.0).hypot(y - b.1) < 20.0
            })
            .count();
        let middle = area(&filled, size, 2);
        assert!(
            (middle as f64 - ellipse as f64).abs() / (ellipse as f64) < 0.05,
            "area {middle} vs {ellipse}"
        );
        let (first, last) = (area(&filled, size, 1), area(&filled, size, 3));
        assert!(
            area(&mask, size, 0) < first
                && first < middle
                && middle < last
                && last < area(&mask, size, 4)
        );
    }
}
