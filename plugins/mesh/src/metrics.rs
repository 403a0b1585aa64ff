//! Accuracy of a surface: distances between two meshes (Hausdorff, HD95, mean), and a closed
//! mesh voxelised back onto a grid to compare with a mask (Dice and A_vox: `medxr_volume::masks`).

use crate::Mesh;
use glam::{DVec3, IVec3};
use medxr_volume::Geometry;
use rayon::prelude::*;
use std::collections::HashMap;

/// Triangles bucketed in cubes of `cell` mm, for nearest-point queries.
struct TriangleGrid<'a> {
    mesh: &'a Mesh,
    cell: f64,
    buckets: HashMap<IVec3, Vec<u32>>,
}

fn vertex(mesh: &Mesh, v: u32) -> DVec3 {
    DVec3::from_array(mesh.positions[v as usize].map(f64::from))
}

/// Distance from `p` to the triangle abc.
pub fn point_triangle_distance(p: DVec3, a: DVec3, b: DVec3, c: DVec3) -> f64 {
    let n = (b - a).cross(c - a);
    if n.length_squared() > 0.0 {
        let n = n.normalize();
        let q = p - n * (p - a).dot(n);
        if [(a, b), (b, c), (c, a)]
            .iter()
            .all(|&(u, v)| (v - u).cross(q - u).dot(n) >= 0.0)
        {
            return (p - q).length();
        }
    }
    let segment = |u: DVec3, v: DVec3| {
        let length = (v - u).length_squared();
        let t = if length > 0.0 {
            ((p - u).dot(v - u) / length).clamp(0.0, 1.0)
        } else {
            0.0
        };
        (p - (u + (v - u) * t)).length()
    };
    segment(a, b).min(segment(b, c)).min(segment(c, a))
}

impl<'a> TriangleGrid<'a> {
    fn new(mesh: &'a Mesh, cell: f64) -> Self {
        let mut buckets: HashMap<IVec3, Vec<u32>> = HashMap::new();
        for (n, t) in mesh.triangles.iter().enumerate() {
            let [a, b, c] = t.map(|v| vertex(mesh, v));
            let (lo, hi) = (
                (a.min(b).min(c) / cell).floor().as_ivec3(),
                (a.max(b).max(c) / cell).floor().as_ivec3(),
            );
            for z in lo.z..=hi.z {
                for y in lo.y..=hi.y {
                    for x in lo.x..=hi.x {
                        buckets
                            .entry(IVec3::new(x, y, z))
                            .or_default()
                            .push(n as u32);
                    }
                }
            }
        }
        Self {
            mesh,
            cell,
            buckets,
        }
    }

    /// Distance from `p` to the nearest point of the mesh, searching shells of cells outward
    /// until no nearer triangle can exist.
    fn distance(&self, p: DVec3) -> f64 {
        let home = (p / self.cell).floor().as_ivec3();
        let mut best = f64::INFINITY;
        for ring in 0..=4096i32 {
            for z in -ring..=ring {
                for y in -ring..=ring {
                    for x in -ring..=ring {
                        if x.abs().max(y.abs()).max(z.abs()) != ring {
                            continue;
                        }
                        if let Some(list) = self.buckets.get(&(home + IVec3::new(x, y, z))) {
                            for &t in list {
                                let [a, b, c] =
                                    self.mesh.triangles[t as usize].map(|v| vertex(self.mesh, v));
                                best = best.min(point_triangle_distance(p, a, b, c));
                            }
                        }
                    }
                }
            }
            // Everything outside this shell is at least `ring` cells away.
            if best <= ring as f64 * self.cell {
                break;
            }
        }
        best
    }
}

/// Surface distances between two meshes, from each one's vertices to the other's surface.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SurfaceDistances {
    pub hausdorff: f64,
    /// 95th percentile of the distances both ways.
    pub hd95: f64,
    pub mean: f64,
}

pub fn surface_distances(a: &Mesh, b: &Mesh) -> SurfaceDistances {
    let one_way = |from: &Mesh, to: &Mesh| {
        let grid = TriangleGrid::new(to, 2.0);
        (0..from.positions.len() as u32)
            .into_par_iter()
            .map(|v| grid.distance(vertex(from, v)))
            .collect::<Vec<_>>()
    };
    let mut all = one_way(a, b);
    all.extend(one_way(b, a));
    all.sort_by(f64::total_cmp);
    let n = all.len().max(1);
    SurfaceDistances {
        hausdorff: all.last().copied().unwrap_or(0.0),
        hd95: all
            .get((n * 95).div_ceil(100).saturating_sub(1))
            .copied()
            .unwrap_or(0.0),
        mean: all.iter().sum::<f64>() / n as f64,
    }
}

/// The voxels of `geometry` whose centres lie inside the closed `mesh`, by the parity of a ray's
/// crossings along each row of the grid's i axis.
pub fn voxelise(mesh: &Mesh, geometry: &Geometry) -> Vec<bool> {
    let [nx, ny, nz] = geometry.size;
    // Triangles in index space, where rows run along i.
    let corners: Vec<[DVec3; 3]> = mesh
        .triangles
        .iter()
        .map(|t| t.map(|v| geometry.lps_to_index(vertex(mesh, v))))
        .collect();
    // Surface vertices and edges can lie on the rows through voxel centres (marching cubes puts
    // them on grid lines): rows run a little off them, far enough for the crossings to stay
    // well-conditioned, near enough to classify every centre alike.
    let (dy, dz) = (1.3e-3, 2.9e-3);
    // Each slice's triangles, by the rows (j) their bounding boxes span.
    let mut by_slice: Vec<Vec<(usize, usize, u32)>> = vec![Vec::new(); nz];
    for (n, [a, b, c]) in corners.iter().enumerate() {
        let (lo, hi) = (a.min(*b).min(*c), a.max(*b).max(*c));
        let rows = |l: f64, h: f64, d: f64, count: usize| {
            (
                (l - d).ceil().max(0.0) as usize,
                ((h - d).floor() + 1.0).clamp(0.0, count as f64) as usize,
            )
        };
        let (j0, j1) = rows(lo.y, hi.y, dy, ny);
        let (k0, k1) = rows(lo.z, hi.z, dz, nz);
        for slice in by_slice.iter_mut().take(k1).skip(k0) {
            slice.push((j0, j1, n as u32));
        }
    }
    let mut inside = vec![false; nx * ny * nz];
    inside
        .par_chunks_mut(nx * ny)
        .zip(by_slice.par_iter())
        .enumerate()
        .for_each(|(k, (plane, triangles))| {
            let mut rows: Vec<Vec<f64>> = vec![Vec::new(); ny];
            let z = k as f64 + dz;
            for &(j0, j1, n) in triangles {
                let [a, b, c] = corners[n as usize];
                let d = (b.y - a.y) * (c.z - a.z) - (c.y - a.y) * (b.z - a.z);
                if d == 0.0 {
                    continue;
                }
                for (j, hits) in rows.iter_mut().enumerate().take(j1).skip(j0) {
                    // Where row (·, y, z) crosses the triangle, in barycentric terms on the y-z plane.
                    let y = j as f64 + dy;
                    let u = ((y - a.y) * (c.z - a.z) - (c.y - a.y) * (z - a.z)) / d;
                    let v = ((b.y - a.y) * (z - a.z) - (y - a.y) * (b.z - a.z)) / d;
                    if u >= 0.0 && v >= 0.0 && u + v <= 1.0 {
                        hits.push(a.x + u * (b.x - a.x) + v * (c.x - a.x));
                    }
                }
            }
            for (j, hits) in rows.iter_mut().enumerate() {
                hits.sort_by(f64::total_cmp);
                let row = &mut plane[j * nx..(j + 1) * nx];
                for pair in hits.chunks_exact(2) {
                    // Voxel centres i with entry <= i <= exit.
                    let start = (pair[0].ceil().max(0.0) as usize).min(nx);
                    let end = ((pair[1].floor() + 1.0).max(0.0) as usize).clamp(start, nx);
                    row[start..end].fill(true);
                }
            }
        });
    inside
}
