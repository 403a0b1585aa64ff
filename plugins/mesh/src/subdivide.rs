//! Loop subdivision: every triangle becomes four, new edge points and moved old vertices by
//! Loop's weights (boundary edges and vertices by the cubic B-spline of their boundary curve), so
//! the surface converges to a smooth limit with the same topology.

use crate::Mesh;
use glam::Vec3;
use std::collections::HashMap;

/// Loop's weight of the neighbours of a vertex of valence `n`.
fn beta(n: usize) -> f32 {
    let n = n as f32;
    let c = 3.0 / 8.0 + 0.25 * (std::f32::consts::TAU / n).cos();
    (5.0 / 8.0 - c * c) / n
}

/// One level of Loop subdivision (4x the triangles); normals recomputed.
pub fn loop_subdivide(mesh: &Mesh) -> Mesh {
    let p: Vec<Vec3> = mesh
        .positions
        .iter()
        .map(|v| Vec3::from_array(*v))
        .collect();
    // Each edge's opposite corners (one on a boundary).
    let mut opposite: HashMap<(u32, u32), Vec<u32>> = HashMap::new();
    for t in &mesh.triangles {
        for k in 0..3 {
            let (a, b, c) = (t[k], t[(k + 1) % 3], t[(k + 2) % 3]);
            opposite.entry((a.min(b), a.max(b))).or_default().push(c);
        }
    }
    let mut neighbours: Vec<Vec<u32>> = vec![Vec::new(); p.len()];
    let mut boundary_neighbours: Vec<Vec<u32>> = vec![Vec::new(); p.len()];
    for (&(a, b), corners) in &opposite {
        neighbours[a as usize].push(b);
        neighbours[b as usize].push(a);
        if corners.len() == 1 {
            boundary_neighbours[a as usize].push(b);
            boundary_neighbours[b as usize].push(a);
        }
    }
    let mut out = Mesh {
        positions: (0..p.len())
            .map(|v| {
                let (ring, edge) = (&neighbours[v], &boundary_neighbours[v]);
                let moved = if edge.len() == 2 {
                    p[v] * 0.75 + (p[edge[0] as usize] + p[edge[1] as usize]) * 0.125
                } else if !edge.is_empty() || ring.is_empty() {
                    p[v]
                } else {
                    let b = beta(ring.len());
                    p[v] * (1.0 - ring.len() as f32 * b)
                        + ring.iter().map(|&w| p[w as usize]).sum::<Vec3>() * b
                };
                moved.to_array()
            })
            .collect(),
        ..Mesh::default()
    };
    let mut edge_point: HashMap<(u32, u32), u32> = HashMap::with_capacity(opposite.len());
    let mut keys: Vec<&(u32, u32)> = opposite.keys().collect();
    keys.sort_unstable();
    for &(a, b) in keys {
        let corners = &opposite[&(a, b)];
        let point = if corners.len() == 2 {
            (p[a as usize] + p[b as usize]) * 0.375
                + (p[corners[0] as usize] + p[corners[1] as usize]) * 0.125
        } else {
            (p[a as usize] + p[b as usize]) * 0.5
        };
        edge_point.insert((a, b), out.positions.len() as u32);
        out.positions.push(point.to_array());
    }
    let mid = |a: u32, b: u32| edge_point[&(a.min(b), a.max(b))];
    for &[a, b, c] in &mesh.triangles {
        let (ab, bc, ca) = (mid(a, b), mid(b, c), mid(c, a));
        out.triangles
            .extend([[a, ab, ca], [ab, b, bc], [ca, bc, c], [ab, bc, ca]]);
    }
    crate::smooth::recompute_normals(&mut out);
    out
}
