//! A closed surface from a stack of planar contours (an RTSTRUCT ROI, body contours): the bands
//! between consecutive contours tiled by the shortest diagonal (Christiansen and Sederberg), the
//! first and last contours capped by a constrained Delaunay triangulation (spade). The surface's
//! vertices are the contours' own points, so it passes through every contour exactly.

use crate::Mesh;
use glam::{DVec2, DVec3};
use spade::{ConstrainedDelaunayTriangulation, Point2, Triangulation};

/// Contours that do not make a closed surface.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum ContourError {
    #[error("{0} usable contours: a surface needs two or more")]
    TooFew(usize),
    #[error("the contours are not in parallel planes")]
    NotParallel,
    #[error("two contours lie in the plane at {0:.2} mm: branching structures are not joined yet")]
    SamePlane(f64),
    #[error("cannot triangulate a contour: {0}")]
    Triangulate(String),
    #[error("a contour touches itself (two points coincide)")]
    TouchesItself,
    #[error("a contour crosses itself")]
    CrossesItself,
}

medxr_volume::error_messages!(ContourError);

/// Newell's normal of a closed polygon (length twice its area).
fn newell(points: &[DVec3]) -> DVec3 {
    (0..points.len())
        .map(|i| points[i].cross(points[(i + 1) % points.len()]))
        .sum()
}

/// A closed surface through `contours` (each a closed planar polygon in LPS mm, all in parallel
/// planes, one per plane). Triangles face outwards.
pub fn surface_from_contours(contours: &[Vec<DVec3>]) -> Result<Mesh, ContourError> {
    // Drop repeated points (closing point included) and degenerate contours.
    let mut rings: Vec<Vec<DVec3>> = contours
        .iter()
        .map(|c| {
            let mut ring: Vec<DVec3> = Vec::with_capacity(c.len());
            for &p in c {
                if ring.last().is_none_or(|q: &DVec3| q.distance(p) > 1e-6) {
                    ring.push(p);
                }
            }
            if ring.len() > 1 && ring[0].distance(ring[ring.len() - 1]) <= 1e-6 {
                ring.pop();
            }
            ring
        })
        .filter(|r| r.len() >= 3)
        .collect();
    if rings.len() < 2 {
        return Err(ContourError::TooFew(rings.len()));
    }
    let normal = newell(&rings[0]).normalize();
    for ring in &rings {
        let n = newell(ring).normalize();
        if n.cross(normal).length() > 1e-3 {
            return Err(ContourError::NotParallel);
        }
    }
    // Sort along the normal; one contour per plane.
    rings.sort_by(|a, b| a[0].dot(normal).total_cmp(&b[0].dot(normal)));
    for pair in rings.windows(2) {
        if (pair[1][0].dot(normal) - pair[0][0].dot(normal)).abs() < 1e-6 {
            return Err(ContourError::SamePlane(pair[0][0].dot(normal)));
        }
    }
    // Every ring counter-clockwise seen from along +normal.
    for ring in &mut rings {
        if newell(ring).dot(normal) < 0.0 {
            ring.reverse();
        }
    }
    let mut mesh = Mesh::default();
    let mut starts = Vec::new();
    for ring in &rings {
        starts.push(mesh.positions.len() as u32);
        mesh.positions
            .extend(ring.iter().map(|p| p.as_vec3().to_array()));
    }
    for k in 0..rings.len() - 1 {
        tile(
            &mut mesh,
            &rings[k],
            starts[k],
            &rings[k + 1],
            starts[k + 1],
        );
    }
    let (u, v) = plane_axes(normal);
    let last = rings.len() - 1;
    cap(&mut mesh, &rings[0], starts[0], u, v, false)?;
    cap(&mut mesh, &rings[last], starts[last], u, v, true)?;
    mesh.normals = vec![[0.0; 3]; mesh.positions.len()];
    crate::smooth::recompute_normals(&mut mesh);
    Ok(mesh)
}

fn plane_axes(normal: DVec3) -> (DVec3, DVec3) {
    let u = normal.any_orthonormal_vector();
    (u, normal.cross(u))
}

/// The band between `a` (lower) and `b` (upper), both counter-clockwise seen from above: start
/// at the closest pair, then always advance along the ring whose next diagonal is shorter.
fn tile(mesh: &mut Mesh, a: &[DVec3], a0: u32, b: &[DVec3], b0: u32) {
    let start_b = (0..b.len())
        .min_by(|&i, &j| {
            a[0].distance_squared(b[i])
                .total_cmp(&a[0].distance_squared(b[j]))
        })
        .expect("rings have points");
    let (n, m) = (a.len(), b.len());
    let (mut i, mut j) = (0usize, 0usize);
    let ai = |i: usize| (i % n) as u32 + a0;
    let bj = |j: usize| ((start_b + j) % m) as u32 + b0;
    let pa = |i: usize| a[i % n];
    let pb = |j: usize| b[(start_b + j) % m];
    while i < n || j < m {
        // Advance along a (triangle a_i, a_i+1, b_j) or along b (a_i, b_j+1, b_j); outward
        // faces: seen from outside, the lower ring runs left to right.
        let advance_a = j >= m || (i < n && pa(i + 1).distance(pb(j)) <= pa(i).distance(pb(j + 1)));
        if advance_a {
            mesh.triangles.push([ai(i), ai(i + 1), bj(j)]);
            i += 1;
        } else {
            mesh.triangles.push([ai(i), bj(j + 1), bj(j)]);
            j += 1;
        }
    }
}

/// Triangulate the polygon `ring` (its own vertices only) facing +normal when `up`, else -normal.
fn cap(
    mesh: &mut Mesh,
    ring: &[DVec3],
    start: u32,
    u: DVec3,
    v: DVec3,
    up: bool,
) -> Result<(), ContourError> {
    let flat: Vec<DVec2> = ring
        .iter()
        .map(|p| DVec2::new(p.dot(u), p.dot(v)))
        .collect();
    let mut cdt: ConstrainedDelaunayTriangulation<Point2<f64>> =
        ConstrainedDelaunayTriangulation::new();
    let mut handles = Vec::with_capacity(flat.len());
    for p in &flat {
        handles.push(
            cdt.insert(Point2::new(p.x, p.y))
                .map_err(|e| ContourError::Triangulate(format!("{e:?}")))?,
        );
    }
    if handles.iter().enumerate().any(|(k, h)| h.index() != k) {
        return Err(ContourError::TouchesItself);
    }
    for k in 0..handles.len() {
        let (from, to) = (handles[k], handles[(k + 1) % handles.len()]);
        if !cdt.can_add_constraint(from, to) {
            return Err(ContourError::CrossesItself);
        }
        cdt.add_constraint(from, to);
    }
    let inside = |q: DVec2| {
        let mut crossings = false;
        for k in 0..flat.len() {
            let (a, b) = (flat[k], flat[(k + 1) % flat.len()]);
            if (a.y > q.y) != (b.y > q.y) && q.x < a.x + (q.y - a.y) / (b.y - a.y) * (b.x - a.x) {
                crossings = !crossings;
            }
        }
        crossings
    };
    for face in cdt.inner_faces() {
        let [p, q, r] = face.vertices().map(|h| h.fix().index());
        let centroid = (flat[p] + flat[q] + flat[r]) / 3.0;
        if !inside(centroid) {
            continue;
        }
        // spade gives counter-clockwise (u, v) order, which faces +normal.
        let t = [p, q, r].map(|k| start + k as u32);
        mesh.triangles.push(if up { t } else { [t[0], t[2], t[1]] });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::measure::{enclosed_volume, topology};

    fn circle(z: f64, r: f64, n: usize, phase: f64) -> Vec<DVec3> {
        (0..n)
            .map(|k| {
                let a = phase + std::f64::consts::TAU * k as f64 / n as f64;
                DVec3::new(r * a.cos(), r * a.sin(), z)
            })
            .collect()
    }

    #[test]
    fn a_stack_of_circles_becomes_a_closed_surface_through_them() {
        // A sphere of radius 20 mm sliced every 4 mm, contours of differing point counts, some
        // clockwise, as planning systems write them.
        let mut contours = Vec::new();
        for (k, z) in (-4i32..=4).map(|k| (k, k as f64 * 4.0)) {
            let r = (400.0 - z * z).sqrt();
            let mut c = circle(z, r, 24 + 4 * k.unsigned_abs() as usize, 0.1 * k as f64);
            if k % 2 == 0 {
                c.reverse();
            }
            contours.push(c);
        }
        let mesh = surface_from_contours(&contours).unwrap();
        assert!(topology(&mesh).is_closed_manifold());
        // Frustums between the slices: between the sphere's volume and the slab stack's.
        let v = enclosed_volume(&mesh);
        let slab_sphere: f64 = (-4..4)
            .map(|k| {
                let (z0, z1) = (k as f64 * 4.0, (k + 1) as f64 * 4.0);
                let (r0, r1) = ((400.0 - z0 * z0).sqrt(), (400.0 - z1 * z1).sqrt());
                std::f64::consts::PI * 4.0 / 3.0 * (r0 * r0 + r0 * r1 + r1 * r1)
            })
            .sum();
        assert!(
            (v - slab_sphere).abs() / slab_sphere < 0.03,
            "{v:.0} vs {slab_sphere:.0} mm³"
        );
        assert_eq!(
            mesh.positions.len(),
            contours.iter().map(Vec::len).sum::<usize>(),
            "the contours' points, no others"
        );
    }

    #[test]
    fn contours_that_cannot_make_a_surface_are_explained() {
        assert_eq!(
            surface_from_contours(&[circle(0.0, 5.0, 8, 0.0)])
                .unwrap_err()
                .to_string(),
            "1 usable contours: a surface needs two or more"
        );
        let err = surface_from_contours(&[circle(0.0, 5.0, 8, 0.0), circle(0.0, 2.0, 8, 0.0)])
            .unwrap_err()
            .to_string();
        assert!(
            err.starts_with("two contours lie in the plane at 0.00 mm"),
            "{err}"
        );
        let tilted: Vec<DVec3> = circle(5.0, 5.0, 8, 0.0)
            .into_iter()
            .map(|p| DVec3::new(p.x, p.y, p.z + p.x))
            .collect();
        assert_eq!(
            surface_from_contours(&[circle(0.0, 5.0, 8, 0.0), tilted]).unwrap_err(),
            ContourError::NotParallel
        );
    }
}
