//! 3D Delaunay tetrahedralisation (Bowyer-Watson, points inserted along a Morton curve, exact
//! orientation and in-sphere predicates from the `robust` crate) and the alpha shapes of point
//! clouds built on it: the tetrahedra whose circumradius is at most alpha, bounded by the faces
//! they do not share. spade, used for the planar cases, is 2D only.
//!
//! Input points are nudged by a deterministic offset of 1e-9 of the cloud's size, so that the
//! cospherical and coplanar sets a scan's grid produces do not make flat tetrahedra; the output
//! refers to the caller's points, unmoved.

use crate::Mesh;
use glam::DVec3;
use robust::{Coord3D, insphere, orient3d};

/// Points that cannot be triangulated as asked, or an alpha that is no radius.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum TriangulationError {
    #[error("{0} points: a tetrahedralisation needs four")]
    TooFew(usize),
    #[error(
        "{0} points: at most {MAX_POINTS} are tetrahedralised (about 6 tetrahedra a point); thin the cloud first"
    )]
    TooMany(usize),
    #[error("point {0} is not finite: {1:?}")]
    NotFinite(usize, [f64; 3]),
    #[error("point {0} is outside the triangulation")]
    Outside(u32),
    #[error("point {0}: a flat tetrahedron (degenerate input)")]
    Flat(u32),
    #[error("point {0}: the cavity's boundary is not closed")]
    OpenCavity(u32),
    /// spade refused a point of a plane triangulation.
    #[error("point {index} ({x}, {y}): {reason}")]
    Refused {
        index: usize,
        x: f64,
        y: f64,
        reason: String,
    },
    #[error("alpha must be a positive radius, not {0}")]
    Alpha(f64),
}

medxr_volume::error_messages!(TriangulationError);

const NONE: u32 = u32::MAX;
/// The largest cloud taken: its tetrahedra need about 300 bytes a point.
pub const MAX_POINTS: usize = 10_000_000;

#[derive(Clone, Copy, Debug)]
struct Tet {
    /// Corners, positively oriented (`orient3d(v0, v1, v2, v3) > 0`).
    v: [u32; 4],
    /// The neighbour across the face opposite each corner.
    n: [u32; 4],
    alive: bool,
}

/// The faces of a tet as corner triples, face i opposite corner i, each ordered so that
/// `orient3d(face..., v[i]) > 0`: an even permutation of the tet's corners, so the face's
/// normal (right-handed) points away from corner i, out of the tet.
const FACES: [[usize; 3]; 4] = [[1, 3, 2], [0, 2, 3], [0, 3, 1], [0, 1, 2]];

pub struct Delaunay {
    points: Vec<DVec3>,
    /// How many of `points` are the caller's (the rest: the enclosing tetrahedron's corners).
    real: usize,
    tets: Vec<Tet>,
}

fn coord(p: DVec3) -> Coord3D<f64> {
    Coord3D {
        x: p.x,
        y: p.y,
        z: p.z,
    }
}

/// Interleaves the low 21 bits of three coordinates: a Morton code, so consecutive insertions
/// lie close together and the walk to each is short.
fn morton(q: [u32; 3]) -> u64 {
    let spread = |v: u32| {
        let mut x = v as u64 & 0x1f_ffff;
        x = (x | x << 32) & 0x1f00000000ffff;
        x = (x | x << 16) & 0x1f0000ff0000ff;
        x = (x | x << 8) & 0x100f00f00f00f00f;
        x = (x | x << 4) & 0x10c30c30c30c30c3;
        (x | x << 2) & 0x1249249249249249
    };
    spread(q[0]) | spread(q[1]) << 1 | spread(q[2]) << 2
}

impl Delaunay {
    /// The Delaunay tetrahedralisation of `points` (finite, at least four, not all coplanar).
    pub fn new(points: &[DVec3]) -> Result<Self, TriangulationError> {
        if points.len() < 4 {
            return Err(TriangulationError::TooFew(points.len()));
        }
        if points.len() > MAX_POINTS {
            return Err(TriangulationError::TooMany(points.len()));
        }
        if let Some(n) = points.iter().position(|p| !p.is_finite()) {
            return Err(TriangulationError::NotFinite(n, points[n].to_array()));
        }
        let (lo, hi) = points.iter().fold((points[0], points[0]), |(lo, hi), p| {
            (lo.min(*p), hi.max(*p))
        });
        let size = (hi - lo).max_element().max(1e-9);
        // A deterministic nudge (a hash of the index), far below any scan's resolution.
        let nudge = |n: usize| {
            let h = |k: u64| {
                let x = (n as u64 ^ k).wrapping_mul(0x9e37_79b9_7f4a_7c15);
                ((x >> 11) as f64 / (1u64 << 53) as f64) - 0.5
            };
            DVec3::new(h(1), h(2), h(3)) * (size * 1e-9)
        };
        let mut moved: Vec<DVec3> = points
            .iter()
            .enumerate()
            .map(|(n, p)| *p + nudge(n))
            .collect();
        // The enclosing tetrahedron, far enough out not to bend the hull of the cloud.
        let centre = (lo + hi) * 0.5;
        let r = size * 1e3;
        moved.extend([
            centre + DVec3::new(-r, -r, -r),
            centre + DVec3::new(r, r, -r),
            centre + DVec3::new(r, -r, r),
            centre + DVec3::new(-r, r, r),
        ]);
        let real = points.len();
        let s = real as u32;
        let mut v = [s, s + 1, s + 2, s + 3];
        if orient3d(
            coord(moved[v[0] as usize]),
            coord(moved[v[1] as usize]),
            coord(moved[v[2] as usize]),
            coord(moved[v[3] as usize]),
        ) < 0.0
        {
            v.swap(2, 3);
        }
        let mut d = Self {
            points: moved,
            real,
            tets: vec![Tet {
                v,
                n: [NONE; 4],
                alive: true,
            }],
        };
        let scale = (1u32 << 21) as f64 - 1.0;
        let mut order: Vec<(u64, u32)> = points
            .iter()
            .enumerate()
            .map(|(n, p)| {
                let q = ((*p - lo) / size * scale).clamp(DVec3::ZERO, DVec3::splat(scale));
                (morton([q.x as u32, q.y as u32, q.z as u32]), n as u32)
            })
            .collect();
        order.sort_unstable();
        let mut state = Insertion::default();
        for (_, n) in order {
            d.insert(n, &mut state)?;
        }
        Ok(d)
    }

    fn orient(&self, t: &[u32; 4]) -> f64 {
        let p = |i: usize| coord(self.points[t[i] as usize]);
        orient3d(p(0), p(1), p(2), p(3))
    }

    /// Whether point `p` lies on the far side of face `f` of tet `t` (where the neighbour is).
    fn beyond(&self, t: &Tet, f: usize, p: u32) -> bool {
        let [a, b, c] = FACES[f].map(|k| t.v[k]);
        self.orient(&[a, b, c, p]) < 0.0
    }

    fn in_sphere(&self, t: &Tet, p: u32) -> bool {
        let q = |i: usize| coord(self.points[t.v[i] as usize]);
        insphere(q(0), q(1), q(2), q(3), coord(self.points[p as usize])) > 0.0
    }

    /// A live tet containing point `p`: a walk from the last tet made, else a scan.
    fn locate(&self, p: u32, from: u32) -> Option<u32> {
        let mut t = from;
        for _ in 0..self.tets.len().min(100_000) {
            let tet = &self.tets[t as usize];
            match (0..4).find(|&f| self.beyond(tet, f, p)) {
                None => return Some(t),
                Some(f) if tet.n[f] != NONE => t = tet.n[f],
                Some(_) => break,
            }
        }
        (0..self.tets.len() as u32).find(|&t| {
            let tet = &self.tets[t as usize];
            tet.alive && (0..4).all(|f| !self.beyond(tet, f, p))
        })
    }

    fn insert(&mut self, p: u32, state: &mut Insertion) -> Result<(), TriangulationError> {
        let start = self
            .locate(p, state.last)
            .ok_or(TriangulationError::Outside(p))?;
        // The cavity: tets whose circumsphere holds p, connected to the one containing it.
        state.cavity.clear();
        state.stack.clear();
        state.stack.push(start);
        state.mark.resize(self.tets.len(), 0);
        state.token += 1;
        state.mark[start as usize] = state.token;
        while let Some(t) = state.stack.pop() {
            state.cavity.push(t);
            for f in 0..4 {
                let n = self.tets[t as usize].n[f];
                if n != NONE
                    && state.mark[n as usize] != state.token
                    && self.in_sphere(&self.tets[n as usize], p)
                {
                    state.mark[n as usize] = state.token;
                    state.stack.push(n);
                }
            }
        }
        // Its boundary faces, each joined to p; neighbours across shared edges found by key.
        state.edges.clear();
        let mut made = Vec::new();
        for &t in &state.cavity {
            let tet = self.tets[t as usize];
            for f in 0..4 {
                let n = tet.n[f];
                if n != NONE && state.mark[n as usize] == state.token {
                    continue;
                }
                let face = FACES[f].map(|k| tet.v[k]);
                // (face, p): p lies where the removed corner was, on the positive side.
                let new = Tet {
                    v: [face[0], face[1], face[2], p],
                    n: [NONE, NONE, NONE, n],
                    alive: true,
                };
                if self.orient(&new.v) <= 0.0 {
                    return Err(TriangulationError::Flat(p));
                }
                made.push(new);
            }
        }
        for &t in &state.cavity {
            self.tets[t as usize].alive = false;
            state.free.push(t);
        }
        let mut ids = Vec::with_capacity(made.len());
        for tet in made {
            let id = match state.free.pop() {
                Some(id) => {
                    self.tets[id as usize] = tet;
                    id
                }
                None => {
                    self.tets.push(tet);
                    (self.tets.len() - 1) as u32
                }
            };
            ids.push(id);
            let outside = tet.n[3];
            if outside != NONE {
                // The outside tet's face that matches ours now points back to us.
                let o = &mut self.tets[outside as usize];
                let shared = [tet.v[0], tet.v[1], tet.v[2]];
                if let Some(k) = (0..4).find(|&k| !shared.contains(&o.v[k])) {
                    o.n[k] = id;
                }
            }
        }
        // New tets meet across the edges of the cavity's boundary: faces opposite corners 0..2
        // all contain p and one edge of the boundary face.
        for &id in &ids {
            let v = self.tets[id as usize].v;
            for f in 0..3 {
                let [a, b] = {
                    let mut e = [v[(f + 1) % 3], v[(f + 2) % 3]];
                    e.sort_unstable();
                    e
                };
                match state.edges.remove(&(a, b)) {
                    Some((other, g)) => {
                        self.tets[id as usize].n[f] = other;
                        self.tets[other as usize].n[g] = id;
                    }
                    None => {
                        state.edges.insert((a, b), (id, f));
                    }
                }
            }
        }
        if !state.edges.is_empty() {
            return Err(TriangulationError::OpenCavity(p));
        }
        state.last = *ids.last().expect("a cavity has faces");
        Ok(())
    }

    /// The radius of tetrahedron `t`'s circumsphere, on the nudged points: the flat tetrahedra
    /// that exactly coplanar points make have the radius of their circle, not an infinite one.
    pub fn circumradius(&self, t: [u32; 4]) -> f64 {
        let [a, b, c, d] = t.map(|v| self.points[v as usize]);
        circumradius(a, b, c, d)
    }

    /// The tetrahedra among the caller's points (indices into them), positively oriented.
    pub fn tetrahedra(&self) -> Vec<[u32; 4]> {
        let real = self.real as u32;
        self.tets
            .iter()
            .filter(|t| t.alive && t.v.iter().all(|&v| v < real))
            .map(|t| t.v)
            .collect()
    }
}

#[derive(Default)]
struct Insertion {
    last: u32,
    cavity: Vec<u32>,
    stack: Vec<u32>,
    free: Vec<u32>,
    mark: Vec<u32>,
    token: u32,
    edges: std::collections::HashMap<(u32, u32), (u32, usize)>,
}

/// The radius of the sphere through a tetrahedron's corners.
fn circumradius(a: DVec3, b: DVec3, c: DVec3, d: DVec3) -> f64 {
    let (u, v, w) = (b - a, c - a, d - a);
    let det = 2.0 * u.dot(v.cross(w));
    if det.abs() < 1e-300 {
        return f64::INFINITY;
    }
    let centre = (v.cross(w) * u.length_squared()
        + w.cross(u) * v.length_squared()
        + u.cross(v) * w.length_squared())
        / det;
    centre.length()
}

/// The alpha shape of a point cloud: the boundary of the union of the Delaunay tetrahedra whose
/// circumradius is at most `alpha` (mm), as triangles facing out, on the cloud's points
/// (those on no kept tetrahedron are left out). Closed wherever the kept tetrahedra are.
pub fn alpha_shape(points: &[DVec3], alpha: f64) -> Result<Mesh, TriangulationError> {
    if !(alpha > 0.0 && alpha.is_finite()) {
        return Err(TriangulationError::Alpha(alpha));
    }
    let dt = Delaunay::new(points)?;
    let tets = dt.tetrahedra();
    let kept: Vec<[u32; 4]> = tets
        .into_iter()
        .filter(|t| dt.circumradius(*t) <= alpha)
        .collect();
    // Faces used once are the boundary; a face is keyed by its sorted corners.
    let mut faces: std::collections::HashMap<[u32; 3], Option<[u32; 3]>> =
        std::collections::HashMap::with_capacity(kept.len() * 2);
    for t in &kept {
        for face in FACES {
            let outward = face.map(|k| t[k]);
            let mut key = outward;
            key.sort_unstable();
            faces
                .entry(key)
                .and_modify(|f| *f = None)
                .or_insert(Some(outward));
        }
    }
    let mut index = vec![u32::MAX; points.len()];
    let mut mesh = Mesh::default();
    let mut boundary: Vec<[u32; 3]> = faces.into_values().flatten().collect();
    boundary.sort_unstable();
    for face in boundary {
        let t = face.map(|v| {
            if index[v as usize] == u32::MAX {
                index[v as usize] = mesh.positions.len() as u32;
                mesh.positions.push(points[v as usize].as_vec3().to_array());
            }
            index[v as usize]
        });
        mesh.triangles.push(t);
    }
    mesh.normals = vec![[0.0; 3]; mesh.positions.len()];
    crate::smooth::recompute_normals(&mut mesh);
    Ok(mesh)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Points of a grid with `spacing` (mm) inside `inside`, within a cube of half-size `half`.
    fn cloud(spacing: f64, half: f64, inside: impl Fn(DVec3) -> bool) -> Vec<DVec3> {
        let n = (half / spacing).ceil() as i32;
        let mut out = Vec::new();
        for k in -n..=n {
            for j in -n..=n {
                for i in -n..=n {
                    let p = DVec3::new(i as f64, j as f64, k as f64) * spacing;
                    if inside(p) {
                        out.push(p);
                    }
                }
            }
        }
        out
    }

    #[test]
    fn the_tetrahedra_of_a_cube_s_corners_and_centre_fill_it_and_are_delaunay() {
        let mut points: Vec<DVec3> = (0..8)
            .map(|c| DVec3::new((c & 1) as f64, (c >> 1 & 1) as f64, (c >> 2 & 1) as f64))
            .collect();
        points.push(DVec3::splat(0.5));
        let dt = Delaunay::new(&points).unwrap();
        let tets = dt.tetrahedra();
        // Positively oriented in orient3d's sense is a negative triple product: each tet's
        // volume counts once, with one sign, and together they fill the cube.
        let volumes: Vec<f64> = tets
            .iter()
            .map(|t| {
                let [a, b, c, d] = t.map(|v| points[v as usize]);
                -(b - a).dot((c - a).cross(d - a)) / 6.0
            })
            .collect();
        assert!(volumes.iter().all(|&v| v > 0.0), "{volumes:?}");
        let volume: f64 = volumes.iter().sum();
        assert!((volume - 1.0).abs() < 1e-9, "{volume}");
        // Empty circumspheres: no point strictly inside any tet's sphere (beyond rounding).
        for t in &tets {
            let [a, b, c, d] = t.map(|v| points[v as usize]);
            let r = circumradius(a, b, c, d);
            let (u, v, w) = (b - a, c - a, d - a);
            let det = 2.0 * u.dot(v.cross(w));
            let centre = a
                + (v.cross(w) * u.length_squared()
                    + w.cross(u) * v.length_squared()
                    + u.cross(v) * w.length_squared())
                    / det;
            for p in &points {
                assert!(p.distance(centre) >= r - 1e-6, "{t:?}");
            }
        }
    }

    #[test]
    fn the_alpha_shape_of_a_solid_ball_is_a_closed_sphere_and_of_a_torus_keeps_its_hole() {
        let ball = cloud(2.0, 20.0, |p| p.length() <= 20.0);
        let mesh = alpha_shape(&ball, 2.0).unwrap();
        let topology = crate::measure::topology(&mesh);
        assert!(topology.is_closed_manifold(), "{topology:?}");
        // Its vertices are the cloud's outermost points: within a grid step of the sphere.
        for p in &mesh.positions {
            let r = glam::Vec3::from_array(*p).length();
            assert!((18.0..=20.0 + 1e-4).contains(&r), "vertex at radius {r}");
        }
        // Inscribed in the ball (its vertices are the cloud's points), and within a grid step of
        // it: the shell between radius 18 and 20 holds 27 % of the ball.
        let volume = crate::measure::enclosed_volume(&mesh);
        let ball_volume = 4.0 / 3.0 * std::f64::consts::PI * 20f64.powi(3);
        assert!(
            volume < ball_volume && volume > 0.73 * ball_volume,
            "{volume} of {ball_volume}"
        );
        // The convex hull would fill a torus's hole; the alpha shape keeps it (genus 1).
        let torus = cloud(1.5, 20.0, |p| {
            let ring = (p.x.hypot(p.y) - 12.0).hypot(p.z);
            ring <= 5.0
        });
        let mesh = alpha_shape(&torus, 1.5).unwrap();
        let topology = crate::measure::topology(&mesh);
        assert!(topology.is_closed_manifold(), "{topology:?}");
        let (v, e, f) = (
            mesh.positions.len() as i64,
            mesh.triangles.len() as i64 * 3 / 2,
            mesh.triangles.len() as i64,
        );
        assert_eq!(v - e + f, 0, "Euler characteristic of a torus");
        assert!(alpha_shape(&torus, 0.0).is_err());
        assert!(alpha_shape(&torus[..3], 1.0).is_err());
        // A flat cloud has no volume to bound: an answer or a message, never a panic.
        let flat = cloud(1.0, 5.0, |p| p.z == 0.0);
        if let Ok(mesh) = alpha_shape(&flat, 1.0) {
            assert!(crate::measure::enclosed_volume(&mesh).abs() < 1e-3);
        }
        let far = [
            DVec3::ZERO,
            DVec3::X,
            DVec3::Y,
            DVec3::new(f64::NAN, 0.0, 0.0),
        ];
        assert!(matches!(
            Delaunay::new(&far).err().unwrap(),
            TriangulationError::NotFinite(..)
        ));
    }
}
