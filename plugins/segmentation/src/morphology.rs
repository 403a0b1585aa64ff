//! Binary morphology with a ball of radius in millimetres (anisotropic voxels handled exactly),
//! through the squared Euclidean distance transform (Felzenszwalb and Huttenlocher), and hole
//! filling.
//!
//! The grid's outside is neither object nor background: erosion does not eat in from the
//! border, so closing never loses a voxel and opening never gains one, as their definitions say.

use crate::grid::{Connectivity, IndexBox, for_each_neighbour, ijk};
use glam::DVec3;
use rayon::prelude::*;
use std::collections::VecDeque;

/// Voxels whose centre lies within `radius_mm` of a voxel of `mask`.
pub fn dilate(mask: &[bool], size: [usize; 3], spacing: DVec3, radius_mm: f64) -> Vec<bool> {
    within_distance(mask, size, spacing, radius_mm, true)
}

/// Voxels of `mask` with no background voxel within `radius_mm`.
pub fn erode(mask: &[bool], size: [usize; 3], spacing: DVec3, radius_mm: f64) -> Vec<bool> {
    let near_background = within_distance(mask, size, spacing, radius_mm, false);
    mask.par_iter()
        .zip(near_background)
        .map(|(&m, near)| m && !near)
        .collect()
}

/// Erosion then dilation: removes what the ball does not fit into.
pub fn open(mask: &[bool], size: [usize; 3], spacing: DVec3, radius_mm: f64) -> Vec<bool> {
    dilate(
        &erode(mask, size, spacing, radius_mm),
        size,
        spacing,
        radius_mm,
    )
}

/// Dilation then erosion: fills gaps and dents the ball does not fit into.
pub fn close(mask: &[bool], size: [usize; 3], spacing: DVec3, radius_mm: f64) -> Vec<bool> {
    erode(
        &dilate(mask, size, spacing, radius_mm),
        size,
        spacing,
        radius_mm,
    )
}

/// The mask with its holes filled: background that no 6-connected path links to the grid's
/// border becomes object.
pub fn fill_holes(mask: &[bool], size: [usize; 3]) -> Vec<bool> {
    let mut outside = vec![false; mask.len()];
    let mut queue = VecDeque::new();
    for (n, &m) in mask.iter().enumerate() {
        let p = ijk(size, n);
        let on_border = (0..3).any(|a| p[a] == 0 || p[a] + 1 == size[a]);
        if on_border && !m {
            outside[n] = true;
            queue.push_back(n);
        }
    }
    while let Some(n) = queue.pop_front() {
        for_each_neighbour(size, ijk(size, n), Connectivity::Six, |m| {
            if !mask[m] && !outside[m] {
                outside[m] = true;
                queue.push_back(m);
            }
        });
    }
    outside.into_iter().map(|o| !o).collect()
}

/// Voxels within `radius_mm` of a voxel where `mask == of`, computed on the part of the grid
/// that can be that close to the mask.
fn within_distance(
    mask: &[bool],
    size: [usize; 3],
    spacing: DVec3,
    radius_mm: f64,
    of: bool,
) -> Vec<bool> {
    let mut out = vec![false; mask.len()];
    let Some(bounds) = IndexBox::of_mask(size, |n| mask[n]) else {
        return out;
    };
    let reach = [0, 1, 2].map(|a| (radius_mm / spacing[a]).floor() as usize + 1);
    let min = [0, 1, 2].map(|a| bounds.min[a].saturating_sub(reach[a]));
    let max = [0, 1, 2].map(|a| (bounds.max[a] + reach[a]).min(size[a] - 1));
    let crop = [0, 1, 2].map(|a| max[a] - min[a] + 1);
    let index =
        |[i, j, k]: [usize; 3]| (i + min[0]) + size[0] * ((j + min[1]) + size[1] * (k + min[2]));
    let features: Vec<bool> = (0..crop[0] * crop[1] * crop[2])
        .map(|c| mask[index(ijk(crop, c))] == of)
        .collect();
    let distance = squared_distance(&features, crop, spacing);
    // A voxel exactly on the ball's surface counts as inside, whatever the rounding of its sum.
    let r2 = radius_mm * radius_mm * (1.0 + 1e-12);
    for (c, d) in distance.iter().enumerate() {
        out[index(ijk(crop, c))] = *d <= r2;
    }
    out
}

/// Squared distance in mm² from each voxel centre to the nearest `true` voxel centre (infinite
/// when there is none), separably along i, j and k.
pub fn squared_distance(features: &[bool], size: [usize; 3], spacing: DVec3) -> Vec<f64> {
    let mut d: Vec<f64> = features
        .par_iter()
        .map(|&f| if f { 0.0 } else { f64::INFINITY })
        .collect();
    for (axis, s) in spacing.to_array().into_iter().enumerate() {
        medxr_volume::filters::along_axis(&mut d, size, axis, &|line| distance_1d(line, s));
    }
    d
}

/// In place: `f[p] <- min_q (p - q)² s² + f[q]`, by the lower envelope of parabolas.
fn distance_1d(f: &mut [f64], s: f64) {
    let n = f.len();
    let sites: Vec<usize> = (0..n).filter(|&q| f[q].is_finite()).collect();
    if sites.is_empty() {
        return;
    }
    let x = |q: usize| q as f64 * s;
    // Envelope: parabola roots `v` and the boundaries `z` between them.
    let mut v: Vec<usize> = Vec::with_capacity(sites.len());
    let mut z: Vec<f64> = Vec::with_capacity(sites.len() + 1);
    for &q in &sites {
        loop {
            let Some(&p) = v.last() else {
                v.push(q);
                z.push(f64::NEG_INFINITY);
                break;
            };
            let meet = ((f[q] + x(q) * x(q)) - (f[p] + x(p) * x(p))) / (2.0 * (x(q) - x(p)));
            if meet <= *z.last().expect("one boundary per parabola") {
                v.pop();
                z.pop();
            } else {
                v.push(q);
                z.push(meet);
                break;
            }
        }
    }
    let values: Vec<f64> = v.iter().map(|&q| f[q]).collect();
    let mut at = 0;
    for p in 0..n {
        while at + 1 < v.len() && z[at + 1] < x(p) {
            at += 1;
        }
        let dx = (p as f64 - v[at] as f64) * s;
        f[p] = dx * dx + values[at];
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn index(size: [usize; 3], [i, j, k]: [usize; 3]) -> usize {
        i + size[0] * (j + size[1] * k)
    }

    /// Dilation and erosion straight from their definitions with the ball's voxel offsets.
    fn by_definition(
        mask: &[bool],
        size: [usize; 3],
        s: DVec3,
        r: f64,
        dilation: bool,
    ) -> Vec<bool> {
        let reach = [0, 1, 2].map(|a| (r / s[a]).floor() as isize);
        let mut offsets = Vec::new();
        for dk in -reach[2]..=reach[2] {
            for dj in -reach[1]..=reach[1] {
                for di in -reach[0]..=reach[0] {
                    if (DVec3::new(di as f64, dj as f64, dk as f64) * s).length_squared() <= r * r {
                        offsets.push([di, dj, dk]);
                    }
                }
            }
        }
        (0..mask.len())
            .map(|n| {
                let p = ijk(size, n);
                let mut hits = offsets.iter().filter_map(|o| {
                    let q = [0, 1, 2].map(|a| p[a] as isize + o[a]);
                    (0..3)
                        .all(|a| q[a] >= 0 && (q[a] as usize) < size[a])
                        .then(|| mask[index(size, q.map(|v| v as usize))])
                });
                if dilation {
                    hits.any(|m| m)
                } else {
                    mask[n] && hits.all(|m| m)
                }
            })
            .collect()
    }

    fn pseudo_random_mask(size: [usize; 3]) -> Vec<bool> {
        let mut state = 12345u64;
        (0..size[0] * size[1] * size[2])
            .map(|_| {
                state = state
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                (state >> 33) % 5 < 2
            })
            .collect()
    }

    #[test]
    fn dilation_and_erosion_equal_their_definitions_on_anisotropic_voxels() {
        let size = [13, 11, 7];
        let s = DVec3::new(0.7, 1.0, 2.5);
        let mask = pseudo_random_mask(size);
        for r in [0.5, 1.0, 1.9, 2.5, 3.2] {
            assert_eq!(
                dilate(&mask, size, s, r),
                by_definition(&mask, size, s, r, true),
                "dilation r={r}"
            );
            assert_eq!(
                erode(&mask, size, s, r),
                by_definition(&mask, size, s, r, false),
                "erosion r={r}"
            );
        }
    }

    #[test]
    fn opening_and_closing_equal_their_definitions() {
        let size = [12, 10, 8];
        let s = DVec3::new(0.8, 1.0, 2.0);
        let mask = pseudo_random_mask(size);
        for r in [1.0, 2.1] {
            let opened = by_definition(&by_definition(&mask, size, s, r, false), size, s, r, true);
            assert_eq!(open(&mask, size, s, r), opened, "opening r={r}");
            let closed = by_definition(&by_definition(&mask, size, s, r, true), size, s, r, false);
            assert_eq!(close(&mask, size, s, r), closed, "closing r={r}");
            assert!(
                opened.iter().zip(&mask).all(|(&o, &m)| !o || m),
                "opening never adds"
            );
            assert!(
                closed.iter().zip(&mask).all(|(&c, &m)| c || !m),
                "closing never removes"
            );
        }
    }

    #[test]
    fn closing_bridges_a_one_voxel_gap_where_the_ball_fits() {
        // Two 3x3x3 cubes one voxel apart along i in a 1 mm grid. A 1 mm ball is the voxel and
        // its six face neighbours: it fits in the dilated bridge only at the bridge's centre.
        let size = [11, 7, 7];
        let mut mask = vec![false; 11 * 7 * 7];
        for k in 2..5 {
            for j in 2..5 {
                for i in (2..5).chain(6..9) {
                    mask[index(size, [i, j, k])] = true;
                }
            }
        }
        let closed = close(&mask, size, DVec3::ONE, 1.0);
        let mut expected = mask.clone();
        expected[index(size, [5, 3, 3])] = true;
        assert_eq!(closed, expected);
        assert_eq!(
            close(&closed, size, DVec3::ONE, 1.0),
            closed,
            "closing is idempotent"
        );
        // A ball of sqrt(3) mm reaches the corners too: the whole 3x3 bridge is filled.
        let closed = close(&mask, size, DVec3::ONE, 3f64.sqrt());
        assert_eq!(closed.iter().filter(|&&c| c).count(), 54 + 9);
        assert_eq!(
            close(&mask, size, DVec3::ONE, 0.5),
            mask,
            "a ball of one voxel changes nothing"
        );
    }

    #[test]
    fn opening_removes_a_spur_the_ball_does_not_fit() {
        let size = [9, 9, 9];
        let mut mask = vec![false; 729];
        for k in 1..7 {
            for j in 1..7 {
                for i in 1..7 {
                    mask[index(size, [i, j, k])] = true;
                }
            }
        }
        mask[index(size, [7, 7, 4])] = true; // touches the cube along an edge only
        let opened = open(&mask, size, DVec3::ONE, 1.0);
        assert!(!opened[index(size, [7, 7, 4])]);
        assert!(opened[index(size, [1, 3, 3])] && opened[index(size, [4, 4, 4])]);
    }

    #[test]
    fn a_mask_on_the_border_is_not_eroded_from_outside_the_grid() {
        let size = [4, 4, 4];
        let mask = vec![true; 64];
        assert_eq!(erode(&mask, size, DVec3::ONE, 1.5), mask);
    }

    #[test]
    fn fill_holes_fills_enclosed_cavities_only() {
        // A hollow 5x5x5 shell with a 1x1x1 cavity centre and a tunnel to the outside elsewhere.
        let size = [7, 7, 7];
        let mut mask = vec![false; 343];
        for k in 1..6 {
            for j in 1..6 {
                for i in 1..6 {
                    let p = [i, j, k];
                    // The whole 5x5x5 block but the cavity and the tunnel to it.
                    let cavity = p == [3, 3, 3];
                    let tunnel = i == 3 && j == 3 && k < 3;
                    mask[index(size, p)] = !(cavity || tunnel);
                }
            }
        }
        // The centre voxel (3,3,3) and the tunnel (3,3,1..2) are background; the tunnel opens
        // through the shell at (3,3,1) so the cavity joins the outside.
        assert!(!mask[index(size, [3, 3, 3])] && !mask[index(size, [3, 3, 1])]);
        let filled = fill_holes(&mask, size);
        assert_eq!(
            filled, mask,
            "the cavity is reachable from the border: not a hole"
        );
        mask[index(size, [3, 3, 1])] = true; // seal the tunnel
        let filled = fill_holes(&mask, size);
        assert!(filled[index(size, [3, 3, 3])] && filled[index(size, [3, 3, 2])]);
        assert_eq!(filled.iter().filter(|&&f| f).count(), 125);
        assert!(!filled[index(size, [0, 0, 0])]);
    }

    #[test]
    fn squared_distance_is_exact_in_mm() {
        let size = [5, 4, 3];
        let mut f = vec![false; 60];
        f[index(size, [0, 0, 0])] = true;
        let d = squared_distance(&f, size, DVec3::new(0.5, 2.0, 3.0));
        assert_eq!(
            d[index(size, [4, 3, 2])],
            2.0f64.powi(2) + 6.0f64.powi(2) + 6.0f64.powi(2)
        );
        assert!(
            squared_distance(&[false; 60], size, DVec3::ONE)
                .iter()
                .all(|v| v.is_infinite())
        );
    }
}
