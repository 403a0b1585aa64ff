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
use medxr_volume::{Geometry, Volume, Voxels};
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

/// For each case, whether each used (row q, axis) edge at the cell's own position is crossed,
/// read from the cell's corners: the x edge of row q joins corners 2q and 2q + 1, the y edges of
/// rows 0 and 2 join corners 0-2 and 4-6, the z edges of rows 0 and 1 join corners 0-4 and 2-6.
static CROSSED_HERE: std::sync::LazyLock<[[[bool; 3]; 4]; 256]> = std::sync::LazyLock::new(|| {
    std::array::from_fn(|case| {
        let differ = |a: usize, b: usize| (case >> a & 1) != (case >> b & 1);
        let mut here = [[false; 3]; 4];
        for (q, row) in here.iter_mut().enumerate() {
            row[0] = differ(2 * q, 2 * q + 1);
        }
        here[0][1] = differ(0, 2);
        here[2][1] = differ(4, 6);
        here[0][2] = differ(0, 4);
        here[1][2] = differ(2, 6);
        here
    })
});

/// What one grid row (fixed j, k) holds: its crossed edges per axis (x to i+1, y to j+1, z to
/// k+1, each starting at a voxel of the row) and the span of positions where any is crossed.
#[derive(Clone, Copy)]
struct Row {
    crossed: [u32; 3],
    first: usize,
    end: usize,
}

/// Every crossed edge's vertex, row by row (x, then y, then z crossings, each in order along the
/// row: the numbering the cells use): where the edge crosses the iso value, and the normal there
/// from the central differences at its two grid points, interpolated alike (lower values
/// outward). `value` reads a voxel's physical value by linear index.
fn row_vertices(
    value: impl Fn(usize) -> f64 + Sync,
    (g, iso, above, rows, total): (&Geometry, f64, &[u8], &[Row], usize),
) -> (Vec<[f32; 3]>, Vec<[f32; 3]>) {
    let [nx, ny, nz] = g.size;
    let steps = [1, nx, nx * ny];
    let grid_gradient = |p: usize, at: [usize; 3]| {
        let mut gradient = DVec3::ZERO;
        for axis in 0..3 {
            let down = (at[axis] > 0) as usize;
            let up = (at[axis] + 1 < g.size[axis]) as usize;
            let span = ((down + up) as f64 * g.spacing[axis]).max(f64::EPSILON);
            gradient[axis] = (value(p + up * steps[axis]) - value(p - down * steps[axis])) / span;
        }
        gradient
    };
    let vertex = |p: usize, lower: [usize; 3], axis: usize| {
        let mut upper = lower;
        upper[axis] += 1;
        let q = p + steps[axis];
        let (a, b) = (value(p), value(q));
        let t = if a != b {
            ((iso - a) / (b - a)).clamp(0.0, 1.0)
        } else {
            0.5
        };
        let mut index = DVec3::new(lower[0] as f64, lower[1] as f64, lower[2] as f64);
        index[axis] += t;
        let gradient = grid_gradient(p, lower).lerp(grid_gradient(q, upper), t);
        (
            g.index_to_lps(index).as_vec3().to_array(),
            (-(g.direction * gradient))
                .normalize_or_zero()
                .as_vec3()
                .to_array(),
        )
    };
    // Every row writes its own run of the outputs, numbered as the counts said: no gathering.
    let mut positions = vec![[0f32; 3]; total];
    let mut normals = vec![[0f32; 3]; total];
    let mut runs = Vec::with_capacity(rows.len());
    let (mut p_rest, mut n_rest) = (positions.as_mut_slice(), normals.as_mut_slice());
    for (r, row) in rows.iter().enumerate() {
        let n = row.crossed.iter().sum::<u32>() as usize;
        let (p_run, p_tail) = std::mem::take(&mut p_rest).split_at_mut(n);
        let (n_run, n_tail) = std::mem::take(&mut n_rest).split_at_mut(n);
        (p_rest, n_rest) = (p_tail, n_tail);
        if n > 0 {
            runs.push((r, p_run, n_run));
        }
    }
    runs.into_par_iter().for_each(|(r, p_run, n_run)| {
        let (j, k) = (r % ny, r / ny);
        let row = rows[r];
        let mut next = [0, row.crossed[0], row.crossed[0] + row.crossed[1]].map(|c| c as usize);
        let has = [true, j + 1 < ny, k + 1 < nz];
        // One sweep along the row; x crossings stop one short of its end.
        for i in row.first..row.end {
            let p = nx * r + i;
            let crossed = [
                i + 1 < nx && above[p] != above[p + 1],
                has[1] && above[p] != above[p + nx],
                has[2] && above[p] != above[p + nx * ny],
            ];
            if crossed == [false; 3] {
                continue;
            }
            for axis in 0..3 {
                if crossed[axis] {
                    let (position, normal) = vertex(p, [i, j, k], axis);
                    p_run[next[axis]] = position;
                    n_run[next[axis]] = normal;
                    next[axis] += 1;
                }
            }
        }
    });
    (positions, normals)
}

/// [`isosurface`], closed where the region at or above `iso` reaches the grid's bounds (as 3D
/// printing and Slicer's closed surfaces need): the grid is padded by one voxel of the stored
/// type's physically lowest value, and the vertices that land on that padding are put back on
/// the bounds, so each cap lies in the plane of the outermost voxel centres.
pub fn capped_isosurface(volume: &Volume, iso: f64) -> Mesh {
    let g = &volume.geometry;
    fn pad<T: Copy + Send + Sync>(v: &[T], [nx, ny, nz]: [usize; 3], fill: T) -> Vec<T> {
        let mut out = vec![fill; (nx + 2) * (ny + 2) * (nz + 2)];
        out.par_chunks_mut((nx + 2) * (ny + 2))
            .enumerate()
            .filter(|(k, _)| (1..=nz).contains(k))
            .for_each(|(k, plane)| {
                for j in 0..ny {
                    let row = &v[nx * (j + ny * (k - 1))..][..nx];
                    plane[1 + (nx + 2) * (j + 1)..][..nx].copy_from_slice(row);
                }
            });
        out
    }
    // Whichever end of the stored type maps lower (a rescale slope may be negative).
    let lowest = |min: f64, max: f64| volume.rescale.apply(min) <= volume.rescale.apply(max);
    macro_rules! padded {
        ($variant:ident, $v:expr, $t:ty) => {
            Voxels::$variant(pad(
                $v,
                g.size,
                if lowest(<$t>::MIN as f64, <$t>::MAX as f64) {
                    <$t>::MIN
                } else {
                    <$t>::MAX
                },
            ))
        };
    }
    let voxels = match &volume.voxels {
        Voxels::U8(v) => padded!(U8, v, u8),
        Voxels::I8(v) => padded!(I8, v, i8),
        Voxels::U16(v) => padded!(U16, v, u16),
        Voxels::I16(v) => padded!(I16, v, i16),
        Voxels::U32(v) => padded!(U32, v, u32),
        Voxels::I32(v) => padded!(I32, v, i32),
        Voxels::F32(v) => padded!(F32, v, f32),
        Voxels::F64(v) => padded!(F64, v, f64),
    };
    let padded = Volume::new(
        g.grown_by_one(),
        voxels,
        volume.rescale,
        volume.modality,
        volume.description.clone(),
    )
    .expect("sizes match");
    let mut mesh = isosurface(&padded, iso);
    let last = g.max_index();
    for p in &mut mesh.positions {
        let index = g.lps_to_index(DVec3::from_array(p.map(f64::from)));
        let on_grid = index.clamp(DVec3::ZERO, last);
        if on_grid != index {
            *p = g.index_to_lps(on_grid).as_vec3().to_array();
        }
    }
    mesh
}

/// [`isosurface`] with the voxels `removed` marks (the grid's linear order) taken out: they read
/// as the volume's physically lowest value (air in a CT), so a cut opens the surface as it opens
/// the volume. A mask of another size, or one removing nothing, leaves the surface whole.
pub fn isosurface_without(volume: &Volume, iso: f64, removed: &[bool]) -> Mesh {
    if removed.len() != volume.geometry.voxel_count() || !removed.contains(&true) {
        return isosurface(volume, iso);
    }
    // The stored value that maps lowest, whichever way the rescale slope runs.
    let ascending = volume.rescale.apply(0.0) <= volume.rescale.apply(1.0);
    fn without<T: Copy + PartialOrd + Send + Sync>(
        v: &[T],
        removed: &[bool],
        ascending: bool,
    ) -> Vec<T> {
        let lowest = v
            .par_iter()
            .copied()
            .reduce_with(|a, b| if (b < a) == ascending { b } else { a })
            .expect("a grid has voxels");
        v.par_iter()
            .zip(removed)
            .map(|(&x, &gone)| if gone { lowest } else { x })
            .collect()
    }
    let voxels = match &volume.voxels {
        Voxels::U8(v) => Voxels::U8(without(v, removed, ascending)),
        Voxels::I8(v) => Voxels::I8(without(v, removed, ascending)),
        Voxels::U16(v) => Voxels::U16(without(v, removed, ascending)),
        Voxels::I16(v) => Voxels::I16(without(v, removed, ascending)),
        Voxels::U32(v) => Voxels::U32(without(v, removed, ascending)),
        Voxels::I32(v) => Voxels::I32(without(v, removed, ascending)),
        Voxels::F32(v) => Voxels::F32(without(v, removed, ascending)),
        Voxels::F64(v) => Voxels::F64(without(v, removed, ascending)),
    };
    let cut = Volume::new(
        volume.geometry.clone(),
        voxels,
        volume.rescale,
        volume.modality,
        volume.description.clone(),
    )
    .expect("sizes match");
    isosurface(&cut, iso)
}

/// The surface where `volume` crosses `iso` (physical units). Flying-edges style: one pass counts
/// each grid row's crossed edges, so every vertex gets its number from its row's offset and its
/// rank along the row (no sorting or hashing to weld); then rows compute their vertices and
/// slabs of cells their triangles, in parallel, each cell row trimmed to where its four grid
/// rows have crossings.
pub fn isosurface(volume: &Volume, iso: f64) -> Mesh {
    let g = &volume.geometry;
    let [nx, ny, nz] = g.size;
    if nx < 2 || ny < 2 || nz < 2 {
        return Mesh::default();
    }
    let table = case_table();
    let edges = edges();
    // Which voxels are at or above the iso value, once: each is a corner of up to 8 cells.
    let above = volume.at_or_above(iso);
    let above = above.as_slice();
    let rows: Vec<Row> = (0..ny * nz)
        .into_par_iter()
        .map(|r| {
            let (j, k) = (r % ny, r / ny);
            let row = &above[nx * r..nx * (r + 1)];
            let next = |step: usize, exists: bool| {
                exists.then(|| &above[nx * r + step..nx * (r + 1) + step])
            };
            let (up, on) = (next(nx, j + 1 < ny), next(nx * ny, k + 1 < nz));
            // Most rows of a scan cross nothing: uniform and equal to their neighbours.
            let uniform = row.iter().all(|&a| a == row[0]);
            if uniform && up.is_none_or(|u| u == row) && on.is_none_or(|o| o == row) {
                return Row {
                    crossed: [0; 3],
                    first: usize::MAX,
                    end: 0,
                };
            }
            // Flags are 0 or 1: a difference is their xor, summed branch-free (vectorised).
            let differences =
                |a: &[u8], b: &[u8]| a.iter().zip(b).map(|(x, y)| (x ^ y) as u32).sum::<u32>();
            let differ = |other: Option<&[u8]>| other.map_or(0, |o| differences(row, o));
            let along = differences(&row[..nx - 1], &row[1..]);
            let any = |i: usize| {
                (i + 1 < nx && row[i] != row[i + 1])
                    || up.is_some_and(|u| u[i] != row[i])
                    || on.is_some_and(|o| o[i] != row[i])
            };
            let first = (0..nx).find(|&i| any(i)).unwrap_or(usize::MAX);
            let end = (0..nx).rev().find(|&i| any(i)).map_or(0, |i| i + 1);
            Row {
                crossed: [along, differ(up), differ(on)],
                first,
                end,
            }
        })
        .collect();
    // Where each row's vertices start: x crossings, then y, then z, in order along the row.
    let mut row_start = Vec::with_capacity(rows.len() + 1);
    let mut total = 0u32;
    for row in &rows {
        row_start.push(total);
        total += row.crossed.iter().sum::<u32>();
    }
    let axis_start =
        |r: usize, axis: usize| row_start[r] + rows[r].crossed[..axis].iter().sum::<u32>();
    // Values are read many times per vertex: through the voxels' own type, not the enum.
    let r = volume.rescale;
    let at = (g, iso, above, rows.as_slice(), total as usize);
    let vertices = match &volume.voxels {
        Voxels::U8(v) => row_vertices(|p| r.apply(v[p] as f64), at),
        Voxels::I8(v) => row_vertices(|p| r.apply(v[p] as f64), at),
        Voxels::U16(v) => row_vertices(|p| r.apply(v[p] as f64), at),
        Voxels::I16(v) => row_vertices(|p| r.apply(v[p] as f64), at),
        Voxels::U32(v) => row_vertices(|p| r.apply(v[p] as f64), at),
        Voxels::I32(v) => row_vertices(|p| r.apply(v[p] as f64), at),
        Voxels::F32(v) => row_vertices(|p| r.apply(v[p] as f64), at),
        Voxels::F64(v) => row_vertices(|p| r.apply(v[p]), at),
    };
    // The edges a cell uses, by the grid row they lie in (q = dj + 2 dk of their lower corner),
    // their axis and whether they start one voxel on (di = 1).
    let cell_edges: [(usize, usize, usize); 12] = std::array::from_fn(|e| {
        let (a, b) = edges[e];
        let o = corner_offset(a);
        (o[1] + 2 * o[2], (a ^ b).trailing_zeros() as usize, o[0])
    });
    // The (row, axis) pairs cells use: x edges in all four rows, y in the two at dj = 0, z in the
    // two at dk = 0.
    const USED: [(usize, usize); 8] = [
        (0, 0),
        (1, 0),
        (2, 0),
        (3, 0),
        (0, 1),
        (2, 1),
        (0, 2),
        (1, 2),
    ];
    let crossed_here = &*CROSSED_HERE;
    let triangles: Vec<[u32; 3]> = (0..nz - 1)
        .into_par_iter()
        .flat_map_iter(|k| {
            let mut out = Vec::new();
            for j in 0..ny - 1 {
                let quad = [
                    j + ny * k,
                    j + 1 + ny * k,
                    j + ny * (k + 1),
                    j + 1 + ny * (k + 1),
                ];
                let first = quad
                    .iter()
                    .map(|&r| rows[r].first)
                    .min()
                    .unwrap_or(usize::MAX);
                if first == usize::MAX {
                    continue;
                }
                let end = quad
                    .iter()
                    .map(|&r| rows[r].end)
                    .max()
                    .unwrap_or(0)
                    .min(nx - 1);
                let starts: [[u32; 3]; 4] =
                    std::array::from_fn(|q| std::array::from_fn(|axis| axis_start(quad[q], axis)));
                // Crossings of each used (row, axis) before the current cell's position.
                let mut before = [[0u32; 3]; 4];
                let start = first.saturating_sub(1);
                let bit = |q: usize, i: usize| above[nx * quad[q] + i] as usize;
                // Corner c = dx + 2 (dy + 2 dz): row q = dy + 2 dz holds corners 2q (dx = 0) and
                // 2q + 1 (dx = 1). Moving one cell on, the dx = 1 corners become the dx = 0 ones.
                let mut case = 0;
                for q in 0..4 {
                    case |= bit(q, start) << (2 * q + 1);
                }
                for i in start..end {
                    case = (case >> 1 & 0b0101_0101) | {
                        let mut next = 0;
                        for q in 0..4 {
                            next |= bit(q, i + 1) << (2 * q + 1);
                        }
                        next
                    };
                    // All inside or all outside: no triangles, no crossings to count.
                    if case == 0 || case == 0xff {
                        continue;
                    }
                    let here = &crossed_here[case];
                    for t in &table[case] {
                        let t = t.map(|e| {
                            let (q, axis, di) = cell_edges[e as usize];
                            let at_i = di == 1 && here[q][axis];
                            starts[q][axis] + before[q][axis] + at_i as u32
                        });
                        // Corners exactly at the iso value can collapse a triangle onto an
                        // edge: drop those.
                        if t[0] != t[1] && t[1] != t[2] && t[0] != t[2] {
                            out.push(t);
                        }
                    }
                    for &(q, axis) in &USED {
                        before[q][axis] += here[q][axis] as u32;
                    }
                }
            }
            out
        })
        .collect();
    let (positions, normals) = vertices;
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

    #[test]
    fn removed_voxels_open_the_surface_as_air() {
        use medxr_volume::{Geometry, Modality, Rescale};
        // A 12 mm cube of 1000 in -1000 (the air) on a 1 mm grid.
        let g = Geometry::axis_aligned([20, 20, 20], glam::DVec3::ONE, glam::DVec3::ZERO).unwrap();
        let block = |from_x: usize| {
            let inside = move |n: usize| {
                let [i, j, k] = [n % 20, (n / 20) % 20, n / 400];
                (from_x..16).contains(&i) && (4..16).contains(&j) && (4..16).contains(&k)
            };
            let values = (0..8000)
                .map(|n| if inside(n) { 1000i16 } else { -1000 })
                .collect();
            Volume::new(
                g.clone(),
                Voxels::I16(values),
                Rescale::IDENTITY,
                Modality::Ct,
                "block",
            )
            .unwrap()
        };
        let cube = block(4);
        let whole = isosurface(&cube, 0.0);
        // Its first four layers along x cut away: the surface of the block that never had them.
        let removed: Vec<bool> = (0..8000).map(|n| (4..8).contains(&(n % 20))).collect();
        let cut = isosurface_without(&cube, 0.0, &removed);
        assert!(crate::measure::topology(&cut).is_closed_manifold());
        assert_eq!(cut.positions, isosurface(&block(8), 0.0).positions);
        let (left, all) = (
            crate::measure::enclosed_volume(&cut),
            crate::measure::enclosed_volume(&whole),
        );
        // 8 of the 12 mm left, less marching cubes' chamfered edges.
        assert!((left / all - 8.0 / 12.0).abs() < 0.01, "{left} of {all}");
        // A mask removing nothing, or of another grid, leaves the surface whole.
        for mask in [vec![false; 8000], vec![true; 10]] {
            assert_eq!(
                isosurface_without(&cube, 0.0, &mask).positions,
                whole.positions
            );
        }
    }
}
