//! Connected components of a mask: keep the largest, keep the one under the cursor, drop islands.

use crate::grid::{Connectivity, for_each_neighbour, ijk};

/// Each voxel's component number (0 outside the mask, then 1, 2, ... in scan order) and the size
/// of each component (index 0 unused).
pub fn label_components(
    mask: &[bool],
    size: [usize; 3],
    connectivity: Connectivity,
) -> (Vec<u32>, Vec<usize>) {
    let mut labels = vec![0u32; mask.len()];
    let mut sizes = vec![0usize];
    let mut queue = Vec::new();
    for start in 0..mask.len() {
        if !mask[start] || labels[start] != 0 {
            continue;
        }
        let id = sizes.len() as u32;
        labels[start] = id;
        queue.push(start);
        let mut count = 0;
        while let Some(n) = queue.pop() {
            count += 1;
            for_each_neighbour(size, ijk(size, n), connectivity, |m| {
                if mask[m] && labels[m] == 0 {
                    labels[m] = id;
                    queue.push(m);
                }
            });
        }
        sizes.push(count);
    }
    (labels, sizes)
}

/// The largest component (the first in scan order on a tie); empty for an empty mask.
pub fn keep_largest(mask: &[bool], size: [usize; 3], connectivity: Connectivity) -> Vec<bool> {
    let (labels, sizes) = label_components(mask, size, connectivity);
    let Some(best) = (1..sizes.len()).max_by_key(|&c| (sizes[c], std::cmp::Reverse(c))) else {
        return vec![false; mask.len()];
    };
    labels.iter().map(|&l| l == best as u32).collect()
}

/// The component containing voxel `at`; empty when `at` is outside the mask.
pub fn keep_at(
    mask: &[bool],
    size: [usize; 3],
    connectivity: Connectivity,
    at: usize,
) -> Vec<bool> {
    let (labels, _) = label_components(mask, size, connectivity);
    let wanted = labels[at];
    labels.iter().map(|&l| wanted != 0 && l == wanted).collect()
}

/// The mask without its components smaller than `min_voxels`.
pub fn remove_small(
    mask: &[bool],
    size: [usize; 3],
    connectivity: Connectivity,
    min_voxels: usize,
) -> Vec<bool> {
    let (labels, sizes) = label_components(mask, size, connectivity);
    labels
        .iter()
        .map(|&l| l != 0 && sizes[l as usize] >= min_voxels)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 6x1x1 row: two voxels, a gap, three voxels... and diagonal neighbours in 2D.
    #[test]
    fn components_sizes_and_selection() {
        let size = [7, 1, 1];
        let mask = [true, true, false, true, true, true, false]
            .map(|b| b)
            .to_vec();
        let (labels, sizes) = label_components(&mask, size, Connectivity::Six);
        assert_eq!(labels, vec![1, 1, 0, 2, 2, 2, 0]);
        assert_eq!(sizes, vec![0, 2, 3]);
        assert_eq!(
            keep_largest(&mask, size, Connectivity::Six),
            vec![false, false, false, true, true, true, false]
        );
        assert_eq!(
            keep_at(&mask, size, Connectivity::Six, 1),
            vec![true, true, false, false, false, false, false]
        );
        assert!(
            keep_at(&mask, size, Connectivity::Six, 2)
                .iter()
                .all(|&b| !b)
        );
        assert_eq!(
            remove_small(&mask, size, Connectivity::Six, 3),
            keep_largest(&mask, size, Connectivity::Six)
        );
    }

    #[test]
    fn diagonal_voxels_join_only_with_twenty_six() {
        let size = [2, 2, 1];
        let mask = vec![true, false, false, true];
        assert_eq!(label_components(&mask, size, Connectivity::Six).1.len(), 3);
        assert_eq!(
            label_components(&mask, size, Connectivity::TwentySix).1,
            vec![0, 2]
        );
    }
}
