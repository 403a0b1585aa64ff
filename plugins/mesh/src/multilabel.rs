//! Multi-material surfaces of a label map by surface nets (Gibson 1998; VTK's vtkSurfaceNets3D):
//! one quad for every face between two voxels of different labels, on vertices placed one per
//! dual cell and relaxed within that cell. Every interface triangle knows the two labels it
//! separates and is shared by both labels' surfaces, so neighbours have no gaps or overlaps
//! (the Amira paper's multi-material requirement) and their enclosed volumes add up exactly.

use crate::Mesh;
use glam::DVec3;
use medxr_volume::Volume;
use rayon::prelude::*;

/// All interfaces of a label map: one mesh, and per triangle the label behind it and the label
/// its normal points into (0 is background).
#[derive(Clone, Debug, Default)]
pub struct LabelSurfaces {
    pub mesh: Mesh,
    pub sides: Vec<[i64; 2]>,
}

impl LabelSurfaces {
    /// The closed surface of `label`: its interface triangles, facing out of it.
    pub fn surface_of(&self, label: i64) -> Mesh {
        self.pick(|[inside, outside]| {
            if inside == label {
                Some(false)
            } else if outside == label {
                Some(true)
            } else {
                None
            }
        })
    }

    /// The interface between `a` and `b`, facing from `a` into `b`.
    pub fn interface(&self, a: i64, b: i64) -> Mesh {
        self.pick(|sides| {
            if sides == [a, b] {
                Some(false)
            } else if sides == [b, a] {
                Some(true)
            } else {
                None
            }
        })
    }

    /// The pairs of labels that touch, each once (lower first).
    pub fn touching(&self) -> Vec<(i64, i64)> {
        let mut pairs: Vec<(i64, i64)> = self
            .sides
            .iter()
            .map(|&[a, b]| (a.min(b), a.max(b)))
            .collect();
        pairs.sort_unstable();
        pairs.dedup();
        pairs
    }

    /// The triangles `keep` accepts (flipped when it says so), over the vertices they use.
    fn pick(&self, keep: impl Fn([i64; 2]) -> Option<bool>) -> Mesh {
        let mut index = vec![u32::MAX; self.mesh.positions.len()];
        let mut out = Mesh::default();
        for (t, &sides) in self.mesh.triangles.iter().zip(&self.sides) {
            let Some(flip) = keep(sides) else { continue };
            let t = if flip { [t[0], t[2], t[1]] } else { *t };
            out.triangles.push(t.map(|v| {
                if index[v as usize] == u32::MAX {
                    index[v as usize] = out.positions.len() as u32;
                    out.positions.push(self.mesh.positions[v as usize]);
                }
                index[v as usize]
            }));
        }
        out.normals = vec![[0.0; 3]; out.positions.len()];
        crate::smooth::recompute_normals(&mut out);
        out
    }
}

/// How far (voxels, along each axis) relaxation may move a vertex from its cell's centre: the
/// middle half of the cell, so small objects do not collapse.
pub const CELL_CONSTRAINT: f64 = 0.25;

/// Surface nets of every label of `volume` (values rounded to integers), relaxed `iterations`
/// times: each vertex moves halfway to the mean of its neighbours, kept within
/// [`CELL_CONSTRAINT`] of its dual cell's centre.
pub fn surface_nets(volume: &Volume, iterations: usize) -> LabelSurfaces {
    let g = &volume.geometry;
    let [nx, ny, nz] = g.size;
    // Labels padded by one voxel of background, so every surface closes.
    let (px, py, pz) = (nx + 2, ny + 2, nz + 2);
    let mut labels = vec![0i64; px * py * pz];
    labels
        .par_chunks_mut(px * py)
        .enumerate()
        .for_each(|(k, plane)| {
            if k == 0 || k > nz {
                return;
            }
            for j in 0..ny {
                for i in 0..nx {
                    plane[(i + 1) + px * (j + 1)] = volume
                        .rescale
                        .apply(volume.voxels.stored(g.linear_index(i, j, k - 1)))
                        .round() as i64;
                }
            }
        });
    let label = |i: usize, j: usize, k: usize| labels[i + px * (j + py * k)];
    // Dual cells: cell (i, j, k) spans padded voxels i..=i+1 along each axis.
    let (cx, cy) = (px - 1, py - 1);
    let cell_id = |i: usize, j: usize, k: usize| i + cx * (j + cy * k);
    let mut vertex_of = vec![u32::MAX; cx * cy * (pz - 1)];
    let mut cells: Vec<[usize; 3]> = Vec::new();
    let mut triangles: Vec<[u32; 3]> = Vec::new();
    let mut sides: Vec<[i64; 2]> = Vec::new();
    let mut vertex = |c: [usize; 3], cells: &mut Vec<[usize; 3]>| {
        let id = cell_id(c[0], c[1], c[2]);
        if vertex_of[id] == u32::MAX {
            vertex_of[id] = cells.len() as u32;
            cells.push(c);
        }
        vertex_of[id]
    };
    for k in 0..pz {
        for j in 0..py {
            for i in 0..px {
                let here = label(i, j, k);
                for axis in 0..3 {
                    let q = match axis {
                        0 if i + 1 < px => [i + 1, j, k],
                        1 if j + 1 < py => [i, j + 1, k],
                        2 if k + 1 < pz => [i, j, k + 1],
                        _ => continue,
                    };
                    let there = label(q[0], q[1], q[2]);
                    if here == there {
                        continue;
                    }
                    // The four cells around the face, counter-clockwise seen from `there`.
                    let p = [i, j, k];
                    let (b, c) = ((axis + 1) % 3, (axis + 2) % 3);
                    let corner = |db: usize, dc: usize| {
                        let mut cell = p;
                        cell[b] = p[b] + db - 1;
                        cell[c] = p[c] + dc - 1;
                        cell
                    };
                    let quad = [corner(0, 0), corner(1, 0), corner(1, 1), corner(0, 1)]
                        .map(|cell| vertex(cell, &mut cells));
                    triangles.push([quad[0], quad[1], quad[2]]);
                    triangles.push([quad[0], quad[2], quad[3]]);
                    sides.push([here, there]);
                    sides.push([here, there]);
                }
            }
        }
    }
    // Start at the cell centres (padded index c + 0.5 is original index c - 0.5).
    let centre =
        |c: [usize; 3]| DVec3::new(c[0] as f64 - 0.5, c[1] as f64 - 0.5, c[2] as f64 - 0.5);
    let mut positions: Vec<DVec3> = cells.iter().map(|&c| centre(c)).collect();
    let mut neighbours: Vec<Vec<u32>> = vec![Vec::new(); positions.len()];
    for t in &triangles {
        for n in 0..3 {
            // The quads' diagonals are not edges of the net.
            let (a, b) = (t[n], t[(n + 1) % 3]);
            let (ca, cb) = (cells[a as usize], cells[b as usize]);
            if (0..3).filter(|&x| ca[x] != cb[x]).count() == 1 {
                neighbours[a as usize].push(b);
                neighbours[b as usize].push(a);
            }
        }
    }
    neighbours.par_iter_mut().for_each(|list| {
        list.sort_unstable();
        list.dedup();
    });
    for _ in 0..iterations {
        positions = (0..positions.len())
            .into_par_iter()
            .map(|v| {
                let list = &neighbours[v];
                if list.is_empty() {
                    return positions[v];
                }
                let mean =
                    list.iter().map(|&w| positions[w as usize]).sum::<DVec3>() / list.len() as f64;
                let c = centre(cells[v]);
                (positions[v] + (mean - positions[v]) * 0.5)
                    .clamp(c - CELL_CONSTRAINT, c + CELL_CONSTRAINT)
            })
            .collect();
    }
    // A left-handed voxel frame (e.g. LSA) mirrors the quads: turn them back to face out.
    if g.direction.determinant() < 0.0 {
        triangles.iter_mut().for_each(|t| t.swap(1, 2));
    }
    let mut mesh = Mesh {
        positions: positions
            .iter()
            .map(|&p| g.index_to_lps(p).as_vec3().to_array())
            .collect(),
        normals: Vec::new(),
        triangles,
    };
    mesh.normals = vec![[0.0; 3]; mesh.positions.len()];
    crate::smooth::recompute_normals(&mut mesh);
    LabelSurfaces { mesh, sides }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::measure::{enclosed_volume, topology};
    use medxr_volume::{Geometry, Modality, Rescale, Voxels};

    /// Three touching labels: a slab of 1 under a slab of 2, and a ball of 3 cutting into both
    /// and out into the background.
    fn three_labels() -> Volume {
        let g =
            Geometry::axis_aligned([24, 24, 24], DVec3::new(1.0, 1.0, 1.5), DVec3::ZERO).unwrap();
        let v: Vec<u8> = (0..g.voxel_count())
            .map(|n| {
                let (i, j, k) = (n % 24, (n / 24) % 24, n / 576);
                let p = g.index_to_lps(DVec3::new(i as f64, j as f64, k as f64));
                if p.distance(DVec3::new(12.0, 5.0, 18.0)) < 6.0 {
                    3
                } else if (4..20).contains(&i) && (4..20).contains(&j) && (4..12).contains(&k) {
                    1
                } else if (4..20).contains(&i) && (4..20).contains(&j) && (12..20).contains(&k) {
                    2
                } else {
                    0
                }
            })
            .collect();
        Volume::new(
            g,
            Voxels::U8(v),
            Rescale::IDENTITY,
            Modality::Other,
            "labels",
        )
        .unwrap()
    }

    #[test]
    fn touching_labels_share_their_interface_and_their_volumes_add_up() {
        let volume = three_labels();
        let nets = surface_nets(&volume, 16);
        assert_eq!(
            nets.touching(),
            vec![(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)]
        );
        let voxel = 1.5;
        let mut total = 0.0;
        for label in 1..=3 {
            let surface = nets.surface_of(label);
            assert_eq!(
                topology(&surface).boundary_edges,
                0,
                "label {label} is closed"
            );
            assert_eq!(
                topology(&surface).inconsistent_edges,
                0,
                "label {label} is oriented"
            );
            let count = (0..volume.voxels.len())
                .filter(|&n| volume.voxels.stored(n) as i64 == label)
                .count() as f64;
            let v = enclosed_volume(&surface);
            assert!(
                (v - count * voxel).abs() / (count * voxel) < 0.1,
                "label {label}: {v:.0} mm³ for {count} voxels"
            );
            total += v;
        }
        // No gaps, no overlaps: the labels' volumes add up to the volume inside the background.
        let union = enclosed_volume(&nets.interface(0, 1))
            + enclosed_volume(&nets.interface(0, 2))
            + enclosed_volume(&nets.interface(0, 3));
        assert!(
            (total + union).abs() < 1e-6 * total,
            "labels {total} vs union {}",
            -union
        );
        // The interface 1|2 is the same triangles in both labels' surfaces, facing opposite ways.
        let (ab, ba) = (nets.interface(1, 2), nets.interface(2, 1));
        assert_eq!(ab.triangles.len(), ba.triangles.len());
        assert!((enclosed_volume(&ab) + enclosed_volume(&ba)).abs() < 1e-9);
    }

    #[test]
    fn a_single_voxel_is_a_closed_octahedron_inside_its_voxel() {
        let g = Geometry::axis_aligned([3, 3, 3], DVec3::ONE, DVec3::ZERO).unwrap();
        let mut v = vec![0u8; 27];
        v[13] = 5;
        let volume =
            Volume::new(g, Voxels::U8(v), Rescale::IDENTITY, Modality::Other, "dot").unwrap();
        let surface = surface_nets(&volume, 8).surface_of(5);
        assert_eq!(surface.triangles.len(), 12, "6 faces, 2 triangles each");
        assert!(topology(&surface).is_closed_manifold());
        assert!(enclosed_volume(&surface) > 0.0);
        for p in &surface.positions {
            assert!(
                p.iter().all(|&c| (0.75..=1.25).contains(&c)),
                "{p:?} stays in the middle of its cell"
            );
        }
    }
}
