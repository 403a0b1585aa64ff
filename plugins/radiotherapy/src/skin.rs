//! Rays against the body surface: source-to-skin distance along the central axis or any ray, and
//! the light field (the aperture projected from the source onto the skin).

use crate::beam::{Aperture, BeamFrame};
use glam::{DVec2, DVec3};
use medxr_mesh::Mesh;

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
fn intersect(origin: DVec3, dir: DVec3, [a, b, c]: &[DVec3; 3]) -> Option<f64> {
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

/// Source-to-skin distance (mm) along the beam's central axis; `None` when the axis misses the body.
pub fn ssd(frame: &BeamFrame, skin: &RayMesh) -> Option<f64> {
    skin.first_hit(frame.source, -frame.towards_source)
}

/// Source-to-skin distance along the ray from the source through the isocentre-plane point `p`
/// (beam coordinates, mm) and where that ray enters the skin.
pub fn ssd_through(frame: &BeamFrame, skin: &RayMesh, p: DVec2) -> Option<(f64, DVec3)> {
    let dir = (frame.at_isocenter_plane(p) - frame.source).normalize();
    skin.first_hit(frame.source, dir)
        .map(|t| (t, frame.source + dir * t))
}

/// The light field on the skin: each aperture outline loop projected from the source, as polylines
/// of hit points (a loop breaks where its rays miss the body).
pub fn light_field(
    frame: &BeamFrame,
    aperture: &Aperture,
    skin: &RayMesh,
    step_mm: f64,
) -> Vec<Vec<DVec3>> {
    let mut lines = Vec::new();
    for outline in aperture.outline(step_mm) {
        let mut line: Vec<DVec3> = Vec::new();
        for p in outline.iter().chain(outline.first()) {
            match ssd_through(frame, skin, *p) {
                Some((_, hit)) => line.push(hit),
                None if line.len() > 1 => lines.push(std::mem::take(&mut line)),
                None => line.clear(),
            }
        }
        if line.len() > 1 {
            lines.push(line);
        }
    }
    lines
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::beam::{BeamPose, PatientPosition};
    use crate::body::{BodyOptions, SKIN_HU, body_mask, body_surface};
    use medxr_volume::phantom;

    /// Where a ray first meets the phantom's elliptical torso, analytically.
    fn ellipse_entry(origin: DVec3, dir: DVec3) -> f64 {
        let (a, b) = phantom::anatomy::TORSO_SEMI_AXES;
        let (ox, oy, dx, dy) = (origin.x / a, origin.y / b, dir.x / a, dir.y / b);
        let qa = dx * dx + dy * dy;
        let qb = 2.0 * (ox * dx + oy * dy);
        let qc = ox * ox + oy * oy - 1.0;
        (-qb - (qb * qb - 4.0 * qa * qc).sqrt()) / (2.0 * qa)
    }

    #[test]
    fn ssd_on_the_phantom_matches_the_analytic_torso_and_the_light_field_lies_on_it() {
        let ct = phantom::generate();
        let body = body_mask(&ct, &BodyOptions::default()).unwrap();
        let skin = RayMesh::new(&body_surface(&ct, &body, SKIN_HU));
        let mut worst: f64 = 0.0;
        for gantry in [0.0, 30.0, 45.0, 90.0, 135.0, 270.0, 315.0] {
            let pose = BeamPose {
                gantry,
                collimator: 0.0,
                couch: 0.0,
                isocenter: DVec3::new(-40.0, 10.0, 20.0),
                sad: 1000.0,
                patient_position: PatientPosition::HeadFirstSupine,
            };
            let f = pose.frame();
            let measured = ssd(&f, &skin).unwrap();
            let expected = ellipse_entry(f.source, -f.towards_source);
            worst = worst.max((measured - expected).abs());
            assert!(
                (measured - expected).abs() < 0.5,
                "gantry {gantry}: {measured} vs {expected}"
            );
            let off_axis = DVec2::new(30.0, -20.0);
            let (t, hit) = ssd_through(&f, &skin, off_axis).unwrap();
            let dir = (f.at_isocenter_plane(off_axis) - f.source).normalize();
            let e = ellipse_entry(f.source, dir);
            // Off the axis, rays meet the skin obliquely, where the point-sampled phantom's edge
            // error (up to 0.69 mm, see the body tests) shows more.
            assert!((t - e).abs() < 0.7, "gantry {gantry} off axis: {t} vs {e}");
            assert!((hit - (f.source + dir * t)).length() < 1e-9);
        }
        eprintln!("worst SSD error {worst:.3} mm");
        // A 10x10 cm field from the front: the light field is one closed loop on the skin.
        let pose = BeamPose {
            gantry: 0.0,
            collimator: 0.0,
            couch: 0.0,
            isocenter: DVec3::ZERO,
            sad: 1000.0,
            patient_position: PatientPosition::HeadFirstSupine,
        };
        let aperture = Aperture {
            rects: vec![[DVec2::splat(-50.0), DVec2::splat(50.0)]],
        };
        let lines = light_field(&pose.frame(), &aperture, &skin, 2.0);
        assert_eq!(lines.len(), 1);
        let (a, b) = phantom::anatomy::TORSO_SEMI_AXES;
        for p in &lines[0] {
            // First-order distance to the ellipse, |F| / |grad F|, within the sampling bound.
            let f = (p.x / a).powi(2) + (p.y / b).powi(2) - 1.0;
            let d = f.abs() / (2.0 * p.x / (a * a)).hypot(2.0 * p.y / (b * b));
            assert!(d < 0.7, "{p} is {d} mm off the skin");
        }
        // The field diverges: at the skin (about 890 mm from the source) it spans 89 mm, not 100.
        let width = lines[0]
            .iter()
            .map(|p| p.x)
            .fold(f64::NEG_INFINITY, f64::max)
            - lines[0].iter().map(|p| p.x).fold(f64::INFINITY, f64::min);
        assert!((width - 100.0 * 0.89).abs() < 1.5, "{width}");
    }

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
