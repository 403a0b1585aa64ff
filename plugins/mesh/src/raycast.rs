//! First hits of rays on a triangle mesh (a bounding-volume hierarchy): the skin for the
//! source-to-skin distance and the light field, meshes picked by a pointer.

use crate::Mesh;
use glam::DVec3;

/// A bounding-volume hierarchy over a mesh's triangles for first-hit ray queries.
pub struct RayMesh {
    triangles: Vec<[DVec3; 3]>,
    nodes: Vec<Node>,
}

struct Node {
    lo: DVec3,
    hi: DVec3,
    /// Leaves: `first..first + count` in `triangles`; inner nodes: children at `first`, `first + 1`.
    first: usize,
    count: usize,
}

const LEAF_SIZE: usize = 4;

impl RayMesh {
    pub fn new(mesh: &Mesh) -> Self {
        let p = |i: u32| DVec3::from(mesh.positions[i as usize].map(f64::from));
        let mut triangles: Vec<[DVec3; 3]> = mesh
            .triangles
            .iter()
            .map(|t| [p(t[0]), p(t[1]), p(t[2])])
            .collect();
        let mut nodes = Vec::with_capacity(2 * triangles.len() / LEAF_SIZE + 1);
        if !triangles.is_empty() {
            let n = triangles.len();
            nodes.push(Node {
                lo: DVec3::ZERO,
                hi: DVec3::ZERO,
                first: 0,
                count: n,
            });
            build(&mut triangles, &mut nodes, 0, 0);
        }
        Self { triangles, nodes }
    }

    /// Distance (mm) along the unit direction `dir` from `origin` to the nearest triangle.
    pub fn first_hit(&self, origin: DVec3, dir: DVec3) -> Option<f64> {
        self.nearest(origin, dir).map(|(t, _)| t)
    }

    /// [`Self::first_hit`] and the unit normal of the triangle hit.
    pub fn first_hit_normal(&self, origin: DVec3, dir: DVec3) -> Option<(f64, DVec3)> {
        self.nearest(origin, dir)
            .map(|(t, [a, b, c])| (t, (b - a).cross(c - a).normalize()))
    }

    fn nearest(&self, origin: DVec3, dir: DVec3) -> Option<(f64, [DVec3; 3])> {
        if self.nodes.is_empty() {
            return None;
        }
        let inv = dir.recip();
        let mut best = f64::INFINITY;
        let mut hit = None;
        let mut stack = vec![0usize];
        while let Some(n) = stack.pop() {
            let node = &self.nodes[n];
            if slab_entry(origin, inv, node.lo, node.hi).is_none_or(|t| t >= best) {
                continue;
            }
            if node.count > 0 {
                for tri in &self.triangles[node.first..node.first + node.count] {
                    if let Some(t) = intersect(origin, dir, tri).filter(|t| *t < best) {
                        best = t;
                        hit = Some(*tri);
                    }
                }
            } else {
                stack.push(node.first);
                stack.push(node.first + 1);
            }
        }
        hit.map(|tri| (best, tri))
    }
}

fn bounds(tris: &[[DVec3; 3]]) -> (DVec3, DVec3) {
    tris.iter().flatten().fold(
        (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)),
        |(lo, hi), p| (lo.min(*p), hi.max(*p)),
    )
}

/// Splits node `n` (covering `triangles[first..first + count]`) at the median of its longest axis.
fn build(triangles: &mut [[DVec3; 3]], nodes: &mut Vec<Node>, n: usize, depth: usize) {
    let (first, count) = (nodes[n].first, nodes[n].count);
    let (lo, hi) = bounds(&triangles[first..first + count]);
    nodes[n].lo = lo;
    nodes[n].hi = hi;
    if count <= LEAF_SIZE || depth > 48 {
        return;
    }
    let axis = (hi - lo).max_position();
    let centre = |t: &[DVec3; 3]| t[0][axis] + t[1][axis] + t[2][axis];
    let half = count / 2;
    triangles[first..first + count]
        .select_nth_unstable_by(half, |a, b| centre(a).total_cmp(&centre(b)));
    let children = nodes.len();
    nodes.push(Node {
        lo,
        hi,
        first,
        count: half,
    });
    nodes.push(Node {
        lo,
        hi,
        first: first + half,
        count: count - half,
    });
    nodes[n].first = children;
    nodes[n].count = 0;
    build(triangles, nodes, children, depth + 1);
    build(triangles, nodes, children + 1, depth + 1);
}

fn slab_entry(origin: DVec3, inv: DVec3, lo: DVec3, hi: DVec3) -> Option<f64> {
    let a = (lo - origin) * inv;
    let b = (hi - origin) * inv;
    let t0 = a.min(b).max_element().max(0.0);
    let t1 = a.max(b).min_element();
    (t1 >= t0).then_some(t0)
}

/// Möller-Trumbore: the ray parameter of a hit in front of the origin, either side of the triangle.
pub fn intersect(origin: DVec3, dir: DVec3, [a, b, c]: &[DVec3; 3]) -> Option<f64> {
    let (e1, e2) = (*b - *a, *c - *a);
    let p = dir.cross(e2);
    let det = e1.dot(p);
    if det.abs() < 1e-12 {
        return None;
    }
    let s = origin - *a;
    let u = s.dot(p) / det;
    if !(0.0..=1.0).contains(&u) {
        return None;
    }
    let q = s.cross(e1);
    let v = dir.dot(q) / det;
    if v < 0.0 || u + v > 1.0 {
        return None;
    }
    let t = e2.dot(q) / det;
    (t > 1e-9).then_some(t)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rays_hit_the_nearest_triangle_of_a_cube() {
        let mut mesh = Mesh::default();
        let c = |x: f32, y: f32, z: f32| [x, y, z];
        mesh.positions = vec![
            c(0., 0., 0.),
            c(1., 0., 0.),
            c(1., 1., 0.),
            c(0., 1., 0.),
            c(0., 0., 1.),
            c(1., 0., 1.),
            c(1., 1., 1.),
            c(0., 1., 1.),
        ];
        mesh.triangles = vec![
            [0, 2, 1],
            [0, 3, 2],
            [4, 5, 6],
            [4, 6, 7],
            [0, 1, 5],
            [0, 5, 4],
            [2, 3, 7],
            [2, 7, 6],
            [1, 2, 6],
            [1, 6, 5],
            [0, 4, 7],
            [0, 7, 3],
        ];
        let rm = RayMesh::new(&mesh);
        assert_eq!(
            rm.first_hit(DVec3::new(0.5, 0.5, -2.0), DVec3::Z),
            Some(2.0)
        );
        assert_eq!(rm.first_hit(DVec3::new(0.5, 0.5, 0.5), DVec3::Z), Some(0.5));
        assert_eq!(rm.first_hit(DVec3::new(2.0, 0.5, -2.0), DVec3::Z), None);
        let (_, normal) = rm
            .first_hit_normal(DVec3::new(0.5, 0.5, -2.0), DVec3::Z)
            .unwrap();
        assert_eq!(normal.abs(), DVec3::Z);
    }
}
