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
/// `iterations` rounds of one umbrella step per factor; `done(k)` after round k.
fn relax(mesh: &mut Mesh, factors: &[f32], iterations: usize, mut done: impl FnMut(usize)) {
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
        if step % factors.len() == factors.len() - 1 {
            done(step / factors.len() + 1);
        }
    }
    mesh.positions = positions.iter().map(|p| p.to_array()).collect();
    recompute_normals(mesh);
}

/// Whether `n` is a usable normal: finite and of unit length within 1e-3.
pub fn is_unit_normal(n: [f32; 3]) -> bool {
    let length = n.iter().map(|c| c * c).sum::<f32>().sqrt();
    (length - 1.0).abs() < 1e-3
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
    relax(mesh, &[lambda], iterations, |_| {});
}

/// Taubin's non-shrinking smoothing: each iteration a `lambda` step and a `mu` step back, with
/// the usual pass-band lambda = 0.5, mu = -0.53.
pub fn taubin(mesh: &mut Mesh, iterations: usize) {
    taubin_reporting(mesh, iterations, |_| {});
}

/// [`taubin`], calling `done(k)` after the k-th iteration (for a progress display).
pub fn taubin_reporting(mesh: &mut Mesh, iterations: usize, done: impl FnMut(usize)) {
    relax(mesh, &[0.5, -0.53], iterations, done);
}

/// Median edge length (mm): the scale the bilateral filter's spatial sigma is set from.
pub fn median_edge_length(mesh: &Mesh) -> f32 {
    let mut lengths: Vec<f32> = mesh
        .triangles
        .iter()
        .flat_map(|t| (0..3).map(move |k| (t[k], t[(k + 1) % 3])))
        .map(|(a, b)| {
            Vec3::from_array(mesh.positions[a as usize])
                .distance(Vec3::from_array(mesh.positions[b as usize]))
        })
        .collect();
    if lengths.is_empty() {
        return 0.0;
    }
    let mid = lengths.len() / 2;
    *lengths.select_nth_unstable_by(mid, f32::total_cmp).1
}

/// Bilateral mesh denoising (Fleishman, Drori and Cohen-Or 2003) with the NIfTI-to-mesh paper's
/// weights: each vertex moves along its normal by the weighted mean height of the vertices
/// within `2 sigma_d` mm, weighted by `exp(-d²/2 sigma_d²) exp(-(1 - n_i.n_j)²/2 sigma_theta²)`
/// (distance, and how alike the normals are), so noise goes and creases stay. Boundary vertices
/// stay. On a curved surface those heights average below the tangent plane, so on a closed
/// mesh every vertex then moves out along its normal by the one distance that restores the
/// enclosed volume (the paper's "volume preservation"). Normals are recomputed after each of
/// `iterations`.
pub fn bilateral(mesh: &mut Mesh, sigma_d: f32, sigma_theta: f32, iterations: usize) {
    let (_, boundary) = neighbourhoods(mesh);
    let closed = !boundary.iter().any(|&b| b);
    let radius = 2.0 * sigma_d;
    for _ in 0..iterations {
        recompute_normals(mesh);
        let volume_before = crate::measure::enclosed_volume(mesh);
        let positions: Vec<Vec3> = mesh
            .positions
            .iter()
            .map(|p| Vec3::from_array(*p))
            .collect();
        let normals: Vec<Vec3> = mesh.normals.iter().map(|n| Vec3::from_array(*n)).collect();
        // A grid of cells one radius wide: the neighbours are in the 27 cells around.
        let cell = |p: Vec3| (p / radius).floor().as_ivec3();
        let mut grid: std::collections::HashMap<glam::IVec3, Vec<u32>> =
            std::collections::HashMap::new();
        for (v, &p) in positions.iter().enumerate() {
            grid.entry(cell(p)).or_default().push(v as u32);
        }
        mesh.positions = (0..positions.len())
            .into_par_iter()
            .map(|i| {
                let (p, n) = (positions[i], normals[i]);
                if boundary[i] || n == Vec3::ZERO {
                    return p.to_array();
                }
                let c = cell(p);
                let (mut sum, mut weight) = (0.0f32, 0.0f32);
                for dz in -1..=1 {
                    for dy in -1..=1 {
                        for dx in -1..=1 {
                            let Some(list) = grid.get(&(c + glam::IVec3::new(dx, dy, dz))) else {
                                continue;
                            };
                            for &j in list {
                                let offset = positions[j as usize] - p;
                                let d2 = offset.length_squared();
                                if j as usize == i || d2 > radius * radius {
                                    continue;
                                }
                                let similarity = 1.0 - n.dot(normals[j as usize]);
                                let w = (-d2 / (2.0 * sigma_d * sigma_d)).exp()
                                    * (-(similarity * similarity)
                                        / (2.0 * sigma_theta * sigma_theta))
                                        .exp();
                                sum += w * offset.dot(n);
                                weight += w;
                            }
                        }
                    }
                }
                if weight > 0.0 {
                    (p + n * (sum / weight)).to_array()
                } else {
                    p.to_array()
                }
            })
            .collect();
        if closed {
            let area = crate::measure::area(mesh);
            if area > 0.0 {
                let delta = ((volume_before - crate::measure::enclosed_volume(mesh)) / area) as f32;
                for (p, n) in mesh.positions.iter_mut().zip(&normals) {
                    *p = (Vec3::from_array(*p) + *n * delta).to_array();
                }
            }
        }
    }
    recompute_normals(mesh);
}
