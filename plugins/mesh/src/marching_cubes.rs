//! Marching cubes with a case table built from the cube's faces, so that neighbouring cells agree.
//!
//! Each cell's surface is traced as closed loops through the edges its corners' signs cross. A
//! face crossed on all four edges (the ambiguous case) is always resolved the same way from its
//! own four corners, which the cell on the other side sees too: the two cells cut that face along
//! the same segments, so the surface has no cracks, and it is closed wherever it does not leave
//! the volume. Loops are oriented so triangles face the lower values and are fanned into
//! triangles. Vertices sit on grid edges, welded by edge, in LPS millimetres.

use crate::Mesh;
use glam::{DVec3, Vec3};
use medxr_volume::Volume;
use rayon::prelude::*;
use std::sync::OnceLock;

/// Corner c of a cell is at offset (c & 1, c >> 1 & 1, c >> 2 & 1).
fn corner_offset(c: usize) -> [usize; 3] {
    [c & 1, c >> 1 & 1, c >> 2 & 1]
}

/// The 12 cell edges as (lower corner, upper corner), ordered by (lower, axis).
fn edges() -> [(usize, usize); 12] {
    let mut out = [(0, 0); 12];
    let mut n = 0;
    for a in 0..8 {
        for axis in 0..3 {
            let b = a | 1 << axis;
            if b != a {
                out[n] = (a, b);
                n += 1;
            }
        }
    }
    out
}

/// The 6 faces as corner cycles.
const FACES: [[usize; 4]; 6] = [
    [0, 2, 6, 4],
    [1, 3, 7, 5],
    [0, 1, 5, 4],
    [2, 3, 7, 6],
    [0, 1, 3, 2],
    [4, 5, 7, 6],
];

/// Triangles (as cell edge numbers) for each of the 256 inside/outside patterns of a cell's
/// corners (bit c set: corner c is at or above the iso value).
fn case_table() -> &'static [Vec<[u8; 3]>; 256] {
    static TABLE: OnceLock<[Vec<[u8; 3]>; 256]> = OnceLock::new();
    TABLE.get_or_init(|| std::array::from_fn(build_case))
}

fn build_case(case: usize) -> Vec<[u8; 3]> {
    let edges = edges();
    let inside = |c: usize| case >> c & 1 == 1;
    let edge_of = |a: usize, b: usize| {
        edges
            .iter()
            .position(|&(p, q)| (p, q) == (a.min(b), a.max(b)))
            .expect("cell edge")
    };
    // Segments on each face, linking two crossed edges.
    let mut links: Vec<Vec<usize>> = vec![Vec::new(); 12];
    for face in FACES {
        let crossed: Vec<usize> = (0..4)
            .filter(|&n| inside(face[n]) != inside(face[(n + 1) % 4]))
            .collect();
        let side = |n: usize| edge_of(face[n], face[(n + 1) % 4]);
        let pairs: Vec<(usize, usize)> = match crossed.len() {
            2 => vec![(side(crossed[0]), side(crossed[1]))],
            4 => {
                // Ambiguous face: cut each inside corner off on its own (inside corners separated).
                (0..4)
                    .filter(|&n| inside(face[n]))
                    .map(|n| (side((n + 3) % 4), side(n)))
                    .collect()
            }
            _ => Vec::new(),
        };
        for (a, b) in pairs {
            links[a].push(b);
            links[b].push(a);
        }
    }
    let corner = |c: usize| {
        let o = corner_offset(c);
        Vec3::new(o[0] as f32, o[1] as f32, o[2] as f32)
    };
    let midpoint = |e: usize| (corner(edges[e].0) + corner(edges[e].1)) * 0.5;
    let mut used = [false; 12];
    let mut triangles = Vec::new();
    for start in 0..12 {
        if used[start] || links[start].is_empty() {
            continue;
        }
        // Walk the loop through this edge.
        let mut polygon = vec![start];
        used[start] = true;
        let (mut previous, mut current) = (start, links[start][0]);
        while current != start {
            polygon.push(current);
            used[current] = true;
            let next = if links[current][0] != previous {
                links[current][0]
            } else {
                links[current][1]
            };
            (previous, current) = (current, next);
        }
        // Face the lower values: the loop's normal must point from inside corners to outside ones.
        let mut normal = Vec3::ZERO;
        let mut outward = Vec3::ZERO;
        for (n, &e) in polygon.iter().enumerate() {
            let (p, q) = (midpoint(e), midpoint(polygon[(n + 1) % polygon.len()]));
            normal += p.cross(q);
            let (a, b) = edges[e];
            outward += if inside(a) {
                corner(b) - corner(a)
            } else {
                corner(a) - corner(b)
            };
        }
        if normal.dot(outward) < 0.0 {
            polygon.reverse();
        }
        triangles.extend(fan(&polygon, &|a, b| share_face(&edges, a, b)));
    }
    triangles
}

/// Whether two cell edges lie on one face of the cell.
fn share_face(edges: &[(usize, usize); 12], a: usize, b: usize) -> bool {
    let on = |face: &[usize; 4], e: usize| face.contains(&edges[e].0) && face.contains(&edges[e].1);
    FACES.iter().any(|f| on(f, a) && on(f, b))
}

/// Triangulate a loop without a diagonal between two vertices on one face of the cell: the cell
/// beside that face has its own segment there, and the edge would border three triangles.
fn fan(polygon: &[usize], share_face: &dyn Fn(usize, usize) -> bool) -> Vec<[u8; 3]> {
    let n = polygon.len();
    if n == 3 {
        return vec![[polygon[0] as u8, polygon[1] as u8, polygon[2] as u8]];
    }
    // Cut an ear (a, b, c) whose diagonal a-c crosses the cell's inside, then the rest.
    for start in 0..n {
        let (a, b, c) = (
            polygon[start],
            polygon[(start + 1) % n],
            polygon[(start + 2) % n],
        );
        if share_face(a, c) {
            continue;
        }
        let rest: Vec<usize> = (0..n)
            .filter(|&k| k != (start + 1) % n)
            .map(|k| polygon[k])
            .collect();
        let mut out = vec![[a as u8, b as u8, c as u8]];
        out.extend(fan(&rest, share_face));
        return out;
    }
    panic!("cell loop {polygon:?} has no diagonal off the faces");
}

/// The surface where `volume` crosses `iso` (physical units), cells in parallel by slice.
/// Cost: one pass over the voxels plus one interpolation per crossed edge.
pub fn isosurface(volume: &Volume, iso: f64) -> Mesh {
    let g = &volume.geometry;
    let [nx, ny, nz] = g.size;
    if nx < 2 || ny < 2 || nz < 2 {
        return Mesh::default();
    }
    let table = case_table();
    let edges = edges();
    let value = |i: usize, j: usize, k: usize| volume.value(i, j, k);
    // An edge is named by its lower corner's linear index and its axis.
    let edge_id = |i: usize, j: usize, k: usize, e: usize| {
        let (a, b) = edges[e];
        let o = corner_offset(a);
        let axis = (a ^ b).trailing_zeros() as u64;
        (((i + o[0]) + nx * ((j + o[1]) + ny * (k + o[2]))) as u64) * 3 + axis
    };
    // Which voxels are at or above the iso value, once: each is a corner of up to 8 cells.
    let mut above = vec![false; nx * ny * nz];
    above
        .par_chunks_mut(nx * ny)
        .enumerate()
        .for_each(|(k, plane)| {
            for (n, a) in plane.iter_mut().enumerate() {
                *a = volume.rescale.apply(volume.voxels.stored(n + k * nx * ny)) >= iso;
            }
        });
    let corner_steps: [usize; 8] = std::array::from_fn(|c| {
        let o = corner_offset(c);
        o[0] + nx * (o[1] + ny * o[2])
    });
    let cells: Vec<[u64; 3]> = (0..nz - 1)
        .into_par_iter()
        .flat_map_iter(|k| {
            let mut out = Vec::new();
            for j in 0..ny - 1 {
                for i in 0..nx - 1 {
                    let base = i + nx * (j + ny * k);
                    let mut case = 0;
                    for (c, step) in corner_steps.iter().enumerate() {
                        case |= (above[base + step] as usize) << c;
                    }
                    for t in &table[case] {
                        out.push(t.map(|e| edge_id(i, j, k, e as usize)));
                    }
                }
            }
            out
        })
        .collect();
    // Weld: sort the triangles' corner edges, number each distinct edge once, and write the
    // numbers back to the corners they came from.
    let mut corners: Vec<(u64, u32)> = cells
        .iter()
        .flatten()
        .enumerate()
        .map(|(n, &id)| (id, n as u32))
        .collect();
    corners.par_sort_unstable_by_key(|&(id, _)| id);
    let mut ids: Vec<u64> = Vec::new();
    let mut flat = vec![0u32; corners.len()];
    for &(id, at) in &corners {
        if ids.last() != Some(&id) {
            ids.push(id);
        }
        flat[at as usize] = ids.len() as u32 - 1;
    }
    drop(corners);
    // Each vertex: where the edge crosses the iso value, and the normal there from the central
    // differences at the edge's two grid points, interpolated alike (lower values outward).
    let grid_gradient = |p: [usize; 3]| {
        let mut gradient = DVec3::ZERO;
        for axis in 0..3 {
            let (mut lo, mut hi) = (p, p);
            lo[axis] = lo[axis].saturating_sub(1);
            hi[axis] = (hi[axis] + 1).min(g.size[axis] - 1);
            let span = ((hi[axis] - lo[axis]) as f64 * g.spacing[axis]).max(f64::EPSILON);
            gradient[axis] = (value(hi[0], hi[1], hi[2]) - value(lo[0], lo[1], lo[2])) / span;
        }
        gradient
    };
    let vertices: Vec<(DVec3, Vec3)> = ids
        .par_iter()
        .map(|&id| {
            let (linear, axis) = ((id / 3) as usize, (id % 3) as usize);
            let lower = [linear % nx, linear / nx % ny, linear / (nx * ny)];
            let mut upper = lower;
            upper[axis] += 1;
            let (a, b) = (
                value(lower[0], lower[1], lower[2]),
                value(upper[0], upper[1], upper[2]),
            );
            let t = if a != b {
                ((iso - a) / (b - a)).clamp(0.0, 1.0)
            } else {
                0.5
            };
            let mut index = DVec3::new(lower[0] as f64, lower[1] as f64, lower[2] as f64);
            index[axis] += t;
            let gradient = grid_gradient(lower).lerp(grid_gradient(upper), t);
            (
                index,
                (-(g.direction * gradient)).normalize_or_zero().as_vec3(),
            )
        })
        .collect();
    let positions = vertices
        .iter()
        .map(|(p, _)| g.index_to_lps(*p).as_vec3().to_array())
        .collect();
    let normals = vertices.iter().map(|(_, n)| n.to_array()).collect();
    let triangles = flat
        .chunks_exact(3)
        .map(|t| [t[0], t[1], t[2]])
        // Corners exactly at the iso value can collapse a triangle onto an edge: drop those.
        .filter(|t| t[0] != t[1] && t[1] != t[2] && t[0] != t[2])
        .collect();
    Mesh {
        positions,
        normals,
        triangles,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_case_gives_closed_loops_on_the_cell_faces() {
        let edges = edges();
        for (case, triangles) in case_table().iter().enumerate() {
            // Each crossed edge is used, and only crossed edges are.
            let crossed: Vec<usize> = (0..12)
                .filter(|&e| (case >> edges[e].0 & 1) != (case >> edges[e].1 & 1))
                .collect();
            let used: std::collections::BTreeSet<usize> =
                triangles.iter().flatten().map(|&e| e as usize).collect();
            assert_eq!(used.into_iter().collect::<Vec<_>>(), crossed, "case {case}");
        }
        assert!(case_table()[0].is_empty() && case_table()[255].is_empty());
        assert_eq!(case_table()[1].len(), 1);
    }
}
