//! Agreement of two masks on one grid: Dice, the voxel-wise accuracy A_vox and their weighted
//! combination (the NIfTI-to-mesh paper's accuracy measures), for label maps, segmentations and
//! surfaces voxelised back.

/// Voxel-wise accuracy A_vox: the share of voxels where two masks on a grid of `size` agree,
/// counted in the box around both masks grown by one voxel (over the whole grid the background
/// would make any pair read close to 1). 1 when both are empty.
pub fn voxel_accuracy(a: &[bool], b: &[bool], size: [usize; 3]) -> f64 {
    let [nx, ny, _] = size;
    let (mut lo, mut hi) = ([usize::MAX; 3], [0usize; 3]);
    for (n, _) in a.iter().zip(b).enumerate().filter(|(_, (x, y))| **x || **y) {
        let p = [n % nx, (n / nx) % ny, n / (nx * ny)];
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    if lo[0] == usize::MAX {
        return 1.0;
    }
    let (mut agree, mut total) = (0usize, 0usize);
    for k in lo[2].saturating_sub(1)..=(hi[2] + 1).min(size[2] - 1) {
        for j in lo[1].saturating_sub(1)..=(hi[1] + 1).min(ny - 1) {
            let row = (k * ny + j) * nx;
            for i in lo[0].saturating_sub(1)..=(hi[0] + 1).min(nx - 1) {
                agree += (a[row + i] == b[row + i]) as usize;
                total += 1;
            }
        }
    }
    agree as f64 / total as f64
}

/// The combined accuracy A_total: the weighted mean of Dice and A_vox (weights need not sum to
/// one; they are normalised).
pub fn combined_accuracy(dice: f64, voxel_accuracy: f64, weights: [f64; 2]) -> f64 {
    (weights[0] * dice + weights[1] * voxel_accuracy) / (weights[0] + weights[1])
}

/// Dice coefficient of two masks on one grid: 2 |A and B| / (|A| + |B|).
pub fn dice(a: &[bool], b: &[bool]) -> f64 {
    let (mut both, mut count) = (0usize, 0usize);
    for (&x, &y) in a.iter().zip(b) {
        both += (x && y) as usize;
        count += x as usize + y as usize;
    }
    if count == 0 {
        1.0
    } else {
        2.0 * both as f64 / count as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A mask of the voxels inside the box `lo..=hi` (inclusive indices) on a grid of `size`.
    fn cuboid(size: [usize; 3], lo: [usize; 3], hi: [usize; 3]) -> Vec<bool> {
        (0..size[0] * size[1] * size[2])
            .map(|n| {
                let p = [
                    n % size[0],
                    (n / size[0]) % size[1],
                    n / (size[0] * size[1]),
                ];
                (0..3).all(|k| (lo[k]..=hi[k]).contains(&p[k]))
            })
            .collect()
    }

    #[test]
    fn voxel_accuracy_counts_agreement_in_the_box_around_both_masks() {
        let size = [20, 20, 20];
        // 4x4x4 against the same cube shifted one voxel along x: 48 shared, 16 in each alone.
        let a = cuboid(size, [5, 5, 5], [8, 8, 8]);
        let b = cuboid(size, [6, 5, 5], [9, 8, 8]);
        // The box around both, grown by a voxel: x 4..=10 (7), y and z 4..=9 (6 each).
        let box_voxels = 7.0 * 6.0 * 6.0;
        let expected = (box_voxels - 32.0) / box_voxels;
        assert!((voxel_accuracy(&a, &b, size) - expected).abs() < 1e-12);
        assert!((dice(&a, &b) - 96.0 / 128.0).abs() < 1e-12);
        assert_eq!(voxel_accuracy(&a, &a, size), 1.0);
        let empty = vec![false; a.len()];
        assert_eq!(voxel_accuracy(&empty, &empty, size), 1.0);
        // At the grid's edge the box is clipped to the grid.
        let corner = cuboid(size, [0, 0, 0], [1, 1, 1]);
        // The 2x2x2 corner grown to 3x3x3: 8 of its 27 voxels disagree.
        assert_eq!(voxel_accuracy(&corner, &empty, size), 19.0 / 27.0);
        let total = combined_accuracy(0.75, expected, [1.0, 3.0]);
        assert!((total - (0.75 + 3.0 * expected) / 4.0).abs() < 1e-12);
    }
}
