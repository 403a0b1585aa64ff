//! A segment's closed surface, extracted only over the segment's extent so that an edit of a small
//! structure in a large scan refreshes in milliseconds.

use crate::grid::IndexBox;
use crate::labelmap::LabelMap;
use medxr_mesh::Mesh;
use medxr_volume::{Geometry, Modality, Rescale, Volume, Voxels};
use rayon::prelude::*;

/// The surface (LPS mm) halfway between segment `value`'s voxels and the rest; empty when the
/// segment has no voxels. Closed wherever the segment meets the grid's border too.
pub fn segment_surface(map: &LabelMap, value: u8) -> Mesh {
    surface_of(&map.geometry, map.labels(), value)
}

/// [`segment_surface`] of label values on `g` (a snapshot a background task can own).
pub fn surface_of(g: &Geometry, labels: &[u8], value: u8) -> Mesh {
    let Some(extent) = IndexBox::of_mask(g.size, |n| labels[n] == value) else {
        return Mesh::default();
    };
    // One voxel of background around the extent, so the surface closes there.
    let grid = extent.padded_grid(g);
    let size = grid.size;
    let mut mask = vec![0u8; grid.voxel_count()];
    mask.par_chunks_mut(size[0] * size[1])
        .enumerate()
        .for_each(|(k, plane)| {
            if k == 0 || k + 1 == size[2] {
                return;
            }
            for j in 1..size[1] - 1 {
                let row =
                    g.linear_index(extent.min[0], extent.min[1] + j - 1, extent.min[2] + k - 1);
                for i in 1..size[0] - 1 {
                    plane[i + size[0] * j] = (labels[row + i - 1] == value) as u8;
                }
            }
        });
    let volume = Volume::new(
        grid,
        Voxels::U8(mask),
        Rescale::IDENTITY,
        Modality::Other,
        "segment",
    )
    .expect("sizes match");
    medxr_mesh::isosurface(&volume, 0.5)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::labelmap::Overwrite;
    use glam::DVec3;
    use medxr_mesh::measure::{enclosed_volume, topology};

    #[test]
    fn the_cropped_surface_is_the_full_grids_surface() {
        let g = Geometry::axis_aligned(
            [30, 20, 12],
            DVec3::new(0.8, 1.0, 2.0),
            DVec3::new(-5.0, 2.0, 7.0),
        )
        .unwrap();
        let mut map = LabelMap::new(&g);
        let a = map.add_segment("block", None).unwrap();
        let b = map.add_segment("edge", None).unwrap();
        let block: Vec<usize> = (0..g.voxel_count())
            .filter(|&n| {
                (5..9).contains(&(n % 30))
                    && (4..10).contains(&((n / 30) % 20))
                    && (3..6).contains(&(n / 600))
            })
            .collect();
        map.paint(a, &block, Overwrite::Others, "a");
        // A segment touching the grid's corner still closes.
        map.paint(b, &[0, 1, 30], Overwrite::Others, "b");
        let mesh = segment_surface(&map, a);
        let full = medxr_mesh::labels::label_surface(&map.to_volume(), a as i64);
        assert_eq!(mesh.triangles.len(), full.triangles.len());
        assert!((enclosed_volume(&mesh) - enclosed_volume(&full)).abs() < 1e-3);
        assert!(topology(&mesh).is_closed_manifold());
        assert!(topology(&segment_surface(&map, b)).is_closed_manifold());
        assert!(segment_surface(&map, 9).triangles.is_empty());
    }
}
