//! Mesh smoothing over vertex neighbourhoods: Laplacian (shrinks) and Taubin's lambda/mu
//! (non-shrinking low-pass). Each iteration is one pass over the edges; boundary vertices of an
//! open mesh stay where they are.

use crate::Mesh;
use glam::Vec3;
use rayon::prelude::*;

/// Each vertex's neighbours (sorted, unique) and whether it lies on a boundary.
fn neighbourhoods(mesh: &Mesh) -> (Vec<Vec<u32>>, Vec<bool>) {
    let mut neighbours = vec![Vec::new(); mesh.positions.len()];
    for t in &mesh.triangles {
        for n in 0..3 {
            let (a, b) = (t[n], t[(n + 1) % 3]);
            neighbours[a as usize].push(b);
            neighbours[b as usize].push(a);
        }
    }
    let boundary = neighbours
        .par_iter_mut()
        .map(|list| {
            // On a closed manifold every neighbour is reached by two edges (one per adjacent
            // triangle); a neighbour reached once marks a boundary edge.
            list.sort_unstable();
            let once = list.chunk_by(|a, b| a == b).any(|run| run.len() == 1);
            list.dedup();
            once
        })
        .collect();
    (neighbours, boundary)
}

/// Move every interior vertex `factor` of the way to the mean of its neighbours, `iterations`
/// times, alternating factors as given (Taubin: `[lambda, mu]`; Laplacian: `[lambda]`).
fn relax(mesh: &mut Mesh, factors: &[f32], iterations: usize) {
    let (neighbours, boundary) = neighbourhoods(mesh);
    let mut positions: Vec<Vec3> = mesh
        .positions
        .iter()
        .map(|p| Vec3::from_array(*p))
        .collect();
    for step in 0..iterations * factors.len() {
        let factor = factors[step % factors.len()];
        positions = (0..positions.len())
            .into_par_iter()
            .map(|v| {
                let p = positions[v];
                if boundary[v] || neighbours[v].is_empty() {
                    return p;
                }
                let mean = neighbours[v]
                    .iter()
                    .map(|&n| positions[n as usize])
                    .sum::<Vec3>()
                    / neighbours[v].len() as f32;
                p + (mean - p) * factor
            })
            .collect();
    }
    mesh.positions = positions.iter().map(|p| p.to_array()).collect();
    recompute_normals(mesh);
}

/// Vertex normals as the area-weighted mean of the adjacent triangles' normals (once vertices
/// have moved, the volume gradient no longer describes them).
pub fn recompute_normals(mesh: &mut Mesh) {
    let mut sums = vec![Vec3::ZERO; mesh.positions.len()];
    for t in &mesh.triangles {
        let [a, b, c] = t.map(|v| Vec3::from_array(mesh.positions[v as usize]));
        let weighted = (b - a).cross(c - a);
        for v in t {
            sums[*v as usize] += weighted;
        }
    }
    mesh.normals = sums
        .iter()
        .map(|n| n.normalize_or_zero().to_array())
        .collect();
}

/// Laplacian smoothing: `iterations` steps of `lambda` (0..1) toward the neighbours' mean.
pub fn laplacian(mesh: &mut Mesh, iterations: usize, lambda: f32) {
    relax(mesh, &[lambda], iterations);
}

/// Taubin's non-shrinking smoothing: each iteration a `lambda` step and a `mu` step back, with
/// the usual pass-band lambda = 0.5, mu = -0.53.
pub fn taubin(mesh: &mut Mesh, iterations: usize) {
    relax(mesh, &[0.5, -0.53], iterations);
}
