//! Quadric-error decimation (Garland and Heckbert 1997): edges collapse cheapest first, each to
//! the point minimising the summed squared distances to its vertices' planes. A collapse is taken
//! only when it keeps the surface a manifold of the same topology (the link condition), flips no
//! triangle and keeps boundaries where they are (a boundary vertex only moves along its boundary).
//! Order: passes over the candidate collapses in memory order (cache-friendly), each taking those
//! under the cost below which about as many candidates lie as collapses are still needed; the
//! changed edges' new candidates join the next pass.

use crate::Mesh;
use glam::{DMat3, DVec3};
use rayon::prelude::*;

/// A symmetric 4x4 quadric: `v^T A v + 2 b.v + c`.
#[derive(Clone, Copy, Debug, Default)]
struct Quadric {
    a: [f64; 6],
    b: DVec3,
    c: f64,
}

impl Quadric {
    /// The squared distance to the plane through `p` with unit normal `n`, times `weight`.
    fn plane(n: DVec3, p: DVec3, weight: f64) -> Self {
        let d = -n.dot(p);
        Self {
            a: [
                n.x * n.x,
                n.x * n.y,
                n.x * n.z,
                n.y * n.y,
                n.y * n.z,
                n.z * n.z,
            ]
            .map(|v| v * weight),
            b: n * d * weight,
            c: d * d * weight,
        }
    }

    fn add(&self, o: &Self) -> Self {
        let mut a = self.a;
        a.iter_mut().zip(o.a).for_each(|(x, y)| *x += y);
        Self {
            a,
            b: self.b + o.b,
            c: self.c + o.c,
        }
    }

    fn matrix(&self) -> DMat3 {
        let a = self.a;
        DMat3::from_cols_array(&[a[0], a[1], a[2], a[1], a[3], a[4], a[2], a[4], a[5]])
    }

    fn error(&self, v: DVec3) -> f64 {
        (v.dot(self.matrix() * v) + 2.0 * self.b.dot(v) + self.c).max(0.0)
    }

    /// The point of least error: the quadric's minimum when well conditioned, else the best of
    /// the two ends and the midpoint.
    fn best(&self, p: DVec3, q: DVec3) -> DVec3 {
        let m = self.matrix();
        if m.determinant().abs() > 1e-10 {
            let v = m.inverse() * -self.b;
            if v.is_finite() && v.distance(p.midpoint(q)) <= 2.0 * p.distance(q) + 1e-9 {
                return v;
            }
        }
        [p, q, p.midpoint(q)]
            .into_iter()
            .min_by(|a, b| self.error(*a).total_cmp(&self.error(*b)))
            .expect("three candidates")
    }
}

/// A candidate collapse; stale once either vertex has changed since.
#[derive(Clone, Copy, Debug)]
struct Candidate {
    cost: f32,
    u: u32,
    v: u32,
    stamps: (u32, u32),
}

/// Each vertex's faces in one flat array (a vertex's run is moved to the end when it grows), so
/// collapses allocate nothing and neighbouring runs sit together in memory.
struct FaceLists {
    start: Vec<u32>,
    len: Vec<u32>,
    refs: Vec<u32>,
}

impl FaceLists {
    fn new(vertices: usize, triangles: &[[u32; 3]]) -> Self {
        let mut len = vec![0u32; vertices];
        for t in triangles {
            for &v in t {
                len[v as usize] += 1;
            }
        }
        let mut start = Vec::with_capacity(vertices);
        let mut next = 0u32;
        for &n in &len {
            start.push(next);
            next += n;
        }
        let mut refs = vec![0u32; next as usize];
        let mut fill = start.clone();
        for (f, t) in triangles.iter().enumerate() {
            for &v in t {
                refs[fill[v as usize] as usize] = f as u32;
                fill[v as usize] += 1;
            }
        }
        Self { start, len, refs }
    }

    fn of(&self, v: u32) -> &[u32] {
        let s = self.start[v as usize] as usize;
        &self.refs[s..s + self.len[v as usize] as usize]
    }

    /// Drops face `f` from `v`'s run (order within a run does not matter).
    fn remove(&mut self, v: u32, f: u32) {
        let (s, n) = (
            self.start[v as usize] as usize,
            self.len[v as usize] as usize,
        );
        let run = &mut self.refs[s..s + n];
        if let Some(i) = run.iter().position(|&g| g == f) {
            run.swap(i, n - 1);
            self.len[v as usize] -= 1;
        }
    }

    /// `u` takes `v`'s faces as well; `v` keeps none.
    fn merge_into(&mut self, u: u32, v: u32) {
        let at = self.refs.len() as u32;
        for w in [u, v] {
            let s = self.start[w as usize] as usize;
            let n = self.len[w as usize] as usize;
            self.refs.extend_from_within(s..s + n);
        }
        self.len[u as usize] += self.len[v as usize];
        self.start[u as usize] = at;
        self.len[v as usize] = 0;
    }
}

/// Weight of the planes that hold a boundary in place, relative to the surface's own planes.
const BOUNDARY_WEIGHT: f64 = 1e3;

/// Reduce `mesh` to at most `target_triangles` triangles (or as close as the topology and
/// boundaries allow). Normals are recomputed from the faces.
pub fn decimate(mesh: &Mesh, target_triangles: usize) -> Mesh {
    let mut positions: Vec<DVec3> = mesh
        .positions
        .iter()
        .map(|p| DVec3::from_array(p.map(f64::from)))
        .collect();
    let mut triangles: Vec<[u32; 3]> = mesh.triangles.clone();
    let mut alive = vec![true; triangles.len()];
    let mut faces_of = FaceLists::new(positions.len(), &triangles);
    let normal = |t: &[u32; 3], positions: &[DVec3]| {
        let [a, b, c] = t.map(|v| positions[v as usize]);
        (b - a).cross(c - a)
    };
    // Each face's (unnormalised) normal, kept up to date as collapses move its corners.
    let mut face_normals: Vec<DVec3> = triangles
        .par_iter()
        .map(|t| normal(t, &positions))
        .collect();
    // Every edge once (sorted pairs), and those seen once: boundary edges.
    let mut pairs: Vec<(u32, u32)> = triangles
        .par_iter()
        .flat_map_iter(|t| {
            (0..3).map(move |n| (t[n].min(t[(n + 1) % 3]), t[n].max(t[(n + 1) % 3])))
        })
        .collect();
    pairs.par_sort_unstable();
    let mut edges: Vec<(u32, u32)> = Vec::with_capacity(pairs.len() / 2 + 1);
    let mut boundary: std::collections::HashSet<(u32, u32)> = std::collections::HashSet::new();
    for run in pairs.chunk_by(|a, b| a == b) {
        edges.push(run[0]);
        if run.len() == 1 {
            boundary.insert(run[0]);
        }
    }
    drop(pairs);
    let mut on_boundary = vec![false; positions.len()];
    let mut quadrics = vec![Quadric::default(); positions.len()];
    for (t, &n) in triangles.iter().zip(&face_normals) {
        if n.length() == 0.0 {
            continue;
        }
        let q = Quadric::plane(n.normalize(), positions[t[0] as usize], 1.0);
        for &v in t {
            quadrics[v as usize] = quadrics[v as usize].add(&q);
        }
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            if !boundary.is_empty() && boundary.contains(&(a.min(b), a.max(b))) {
                // A plane through the boundary edge, perpendicular to the face, holds it.
                let along = positions[b as usize] - positions[a as usize];
                let side = along.cross(n).normalize_or_zero();
                let q = Quadric::plane(side, positions[a as usize], BOUNDARY_WEIGHT);
                for v in [a, b] {
                    quadrics[v as usize] = quadrics[v as usize].add(&q);
                    on_boundary[v as usize] = true;
                }
            }
        }
    }
    let mut stamps = vec![0u32; positions.len()];
    let candidate = |u: u32, v: u32, quadrics: &[Quadric], positions: &[DVec3], stamps: &[u32]| {
        let q = quadrics[u as usize].add(&quadrics[v as usize]);
        let at = q.best(positions[u as usize], positions[v as usize]);
        Candidate {
            cost: q.error(at) as f32,
            u,
            v,
            stamps: (stamps[u as usize], stamps[v as usize]),
        }
    };
    let mut list: Vec<Candidate> = edges
        .par_iter()
        .map(|&(a, b)| candidate(a, b, &quadrics, &positions, &stamps))
        .collect();
    drop(edges);
    let mut costs: Vec<f32> = Vec::new();
    let mut remaining = triangles.len();
    // Per-vertex marks for neighbourhood tests without sorting: a vertex is marked when its mark
    // equals the current token, and every collapse takes fresh tokens.
    let mut marks = vec![0u32; positions.len()];
    let mut token = 0u32;
    let (mut shared, mut after, mut around) = (Vec::new(), Vec::new(), Vec::new());
    let target = target_triangles.max(4);
    while remaining > target && !list.is_empty() {
        // This pass collapses the candidates under the cost below which lie about as many as
        // collapses are still needed, in the list's order.
        let need = (remaining - target).div_ceil(2);
        // The quantile from a sample of the costs (a few hundred thousand at most).
        let every = (list.len() / (1 << 18)).max(1);
        costs.clear();
        costs.extend(list.iter().step_by(every).map(|c| c.cost));
        let rank = (2 * need / every).min(costs.len() - 1);
        let threshold = *costs.select_nth_unstable_by(rank, f32::total_cmp).1;
        for c in std::mem::take(&mut list) {
            if remaining <= target {
                break;
            }
            let (u, v) = (c.u, c.v);
            let fresh = c.stamps == (stamps[u as usize], stamps[v as usize]);
            if c.cost > threshold {
                // Stale ones go: a newer candidate for the edge is in the list.
                if fresh {
                    list.push(c);
                }
                continue;
            }
            if c.stamps != (stamps[u as usize], stamps[v as usize])
                || faces_of.of(u).is_empty()
                || faces_of.of(v).is_empty()
            {
                continue;
            }
            shared.clear();
            shared.extend(
                faces_of
                    .of(u)
                    .iter()
                    .copied()
                    .filter(|f| triangles[*f as usize].contains(&v)),
            );
            if shared.is_empty() {
                continue;
            }
            // On a manifold an edge with one face is a boundary edge.
            let boundary_edge = shared.len() == 1;
            // A boundary vertex may only slide along its own boundary.
            if (on_boundary[u as usize] || on_boundary[v as usize]) && !boundary_edge {
                continue;
            }
            // Link condition: the vertices adjacent to both are exactly the faces' opposite corners.
            let (around_u, counted) = (token + 1, token + 2);
            token += 2;
            for &f in faces_of.of(u) {
                for w in triangles[f as usize] {
                    if w != u {
                        marks[w as usize] = around_u;
                    }
                }
            }
            let mut common = 0;
            for &f in faces_of.of(v) {
                for w in triangles[f as usize] {
                    if w != v && marks[w as usize] == around_u {
                        marks[w as usize] = counted;
                        common += 1;
                    }
                }
            }
            if common != shared.len() {
                continue;
            }
            let q = quadrics[u as usize].add(&quadrics[v as usize]);
            let at = q.best(positions[u as usize], positions[v as usize]);
            // No face around u or v may flip, fold past 75 degrees or degenerate.
            let corner = |w: u32| {
                if w == u || w == v {
                    at
                } else {
                    positions[w as usize]
                }
            };
            after.clear();
            let mut flips = false;
            for &f in faces_of.of(u).iter().chain(faces_of.of(v)) {
                if shared.contains(&f) {
                    continue;
                }
                let before = face_normals[f as usize];
                let [a, b, c] = triangles[f as usize].map(corner);
                let now = (b - a).cross(c - a);
                let (lb, la) = (before.length(), now.length());
                if la <= 1e-12 * lb || before.dot(now) < 0.26 * lb * la {
                    flips = true;
                    break;
                }
                after.push((f, now));
            }
            if flips {
                continue;
            }
            for &(f, n) in &after {
                face_normals[f as usize] = n;
            }
            for &f in &shared {
                alive[f as usize] = false;
                remaining -= 1;
                for w in triangles[f as usize] {
                    faces_of.remove(w, f);
                }
            }
            for &f in faces_of.of(v) {
                for w in triangles[f as usize].iter_mut() {
                    if *w == v {
                        *w = u;
                    }
                }
            }
            faces_of.merge_into(u, v);
            positions[u as usize] = at;
            quadrics[u as usize] = q;
            on_boundary[u as usize] |= on_boundary[v as usize];
            stamps[u as usize] += 1;
            stamps[v as usize] += 1;
            // u's neighbours now, each once.
            let seen = token + 1;
            token += 1;
            around.clear();
            for &f in faces_of.of(u) {
                for w in triangles[f as usize] {
                    if w != u && marks[w as usize] != seen {
                        marks[w as usize] = seen;
                        around.push(w);
                    }
                }
            }
            for &w in &around {
                list.push(candidate(u, w, &quadrics, &positions, &stamps));
            }
        }
    }
    compact(&positions, &triangles, &alive)
}

/// The live triangles over the vertices they use, with face-averaged normals.
fn compact(positions: &[DVec3], triangles: &[[u32; 3]], alive: &[bool]) -> Mesh {
    let mut index = vec![u32::MAX; positions.len()];
    let mut out = Mesh::default();
    for (t, _) in triangles.iter().zip(alive).filter(|(_, a)| **a) {
        let mapped = t.map(|v| {
            if index[v as usize] == u32::MAX {
                index[v as usize] = out.positions.len() as u32;
                out.positions
                    .push(positions[v as usize].as_vec3().to_array());
            }
            index[v as usize]
        });
        out.triangles.push(mapped);
    }
    out.normals = vec![[0.0; 3]; out.positions.len()];
    crate::smooth::recompute_normals(&mut out);
    out
}
