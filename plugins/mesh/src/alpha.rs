//! Alpha shapes of planar point sets, on spade's Delaunay triangulation: the triangles whose
//! circumradius is at most alpha, and their outline as closed loops (outer boundaries
//! counter-clockwise, holes clockwise). For outlining a cloud of points on a slice, such as skin
//! or organ boundary samples, where a convex hull would bridge concavities.

use crate::delaunay3::TriangulationError;
use glam::DVec2;
use spade::{DelaunayTriangulation, Point2, Triangulation};
use std::collections::HashMap;

/// The alpha shape of `points`: its triangles (indices into `points`, counter-clockwise) and its
/// boundary loops.
#[derive(Clone, Debug, PartialEq)]
pub struct AlphaShape {
    pub triangles: Vec<[usize; 3]>,
    pub loops: Vec<Vec<DVec2>>,
}

impl AlphaShape {
    /// Area enclosed: the kept triangles' total.
    pub fn area(&self, points: &[DVec2]) -> f64 {
        self.triangles
            .iter()
            .map(|&[a, b, c]| 0.5 * (points[b] - points[a]).perp_dot(points[c] - points[a]))
            .sum()
    }
}

pub fn alpha_shape(points: &[DVec2], alpha: f64) -> Result<AlphaShape, TriangulationError> {
    if !(alpha > 0.0 && alpha.is_finite()) {
        return Err(TriangulationError::Alpha(alpha));
    }
    let mut dt: DelaunayTriangulation<Point2<f64>> = DelaunayTriangulation::new();
    // spade merges repeated points; map its vertices back to the caller's indices.
    let mut index = Vec::new();
    for (n, p) in points.iter().enumerate() {
        let handle = dt
            .insert(Point2::new(p.x, p.y))
            .map_err(|e| TriangulationError::Refused {
                index: n,
                x: p.x,
                y: p.y,
                reason: format!("{e:?}"),
            })?;
        if handle.index() == index.len() {
            index.push(n);
        }
    }
    let at = |v: usize| points[index[v]];
    let kept = |face: [usize; 3]| {
        let [a, b, c] = face.map(at);
        let (ab, bc, ca) = (a.distance(b), b.distance(c), c.distance(a));
        let twice_area = (b - a).perp_dot(c - a).abs();
        twice_area > 0.0 && ab * bc * ca / (2.0 * twice_area) <= alpha
    };
    let mut triangles = Vec::new();
    // Directed boundary edges of the kept region: from -> to, the region on their left.
    let mut next: HashMap<usize, usize> = HashMap::new();
    for face in dt.inner_faces() {
        let vertices = face.vertices().map(|v| v.fix().index());
        if !kept(vertices) {
            continue;
        }
        triangles.push(vertices.map(|v| index[v]));
        for edge in face.adjacent_edges() {
            let other = edge.rev().face();
            let other_kept = other
                .as_inner()
                .is_some_and(|f| kept(f.vertices().map(|v| v.fix().index())));
            if !other_kept {
                next.insert(edge.from().fix().index(), edge.to().fix().index());
            }
        }
    }
    let mut loops = Vec::new();
    while let Some(&start) = next.keys().min() {
        let mut ring = Vec::new();
        let mut v = start;
        while let Some(to) = next.remove(&v) {
            ring.push(at(v));
            v = to;
        }
        loops.push(ring);
    }
    Ok(AlphaShape { triangles, loops })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Signed area of a closed loop (positive counter-clockwise).
    fn loop_area(ring: &[DVec2]) -> f64 {
        (0..ring.len())
            .map(|n| 0.5 * ring[n].perp_dot(ring[(n + 1) % ring.len()]))
            .sum()
    }

    #[test]
    fn an_annulus_of_points_gives_its_ring_with_the_hole_and_no_bridge() {
        // Points on a 1 mm grid between radii 20 and 40 mm.
        let points: Vec<DVec2> = (-45..=45)
            .flat_map(|x| (-45..=45).map(move |y| DVec2::new(x as f64, y as f64)))
            .filter(|p| (20.0..=40.0).contains(&p.length()))
            .collect();
        let shape = alpha_shape(&points, 1.5).unwrap();
        assert_eq!(shape.loops.len(), 2, "outer boundary and hole");
        let mut areas: Vec<f64> = shape.loops.iter().map(|l| loop_area(l)).collect();
        areas.sort_by(f64::total_cmp);
        // The hole runs clockwise, the outside counter-clockwise; the grid's staircase edges sit
        // within a millimetre of the circles.
        let pi = std::f64::consts::PI;
        assert!(areas[0] < 0.0 && (-areas[0] - pi * 20.0f64.powi(2)).abs() < 2.0 * pi * 20.0);
        assert!((areas[1] - pi * 40.0f64.powi(2)).abs() < 2.0 * pi * 40.0);
        assert!((shape.area(&points) - (areas[0] + areas[1])).abs() < 1e-6);
        // A large alpha bridges the hole: the convex hull.
        let hull = alpha_shape(&points, 1e6).unwrap();
        assert_eq!(hull.loops.len(), 1);
        assert_eq!(
            alpha_shape(&points, 0.0).unwrap_err().to_string(),
            "alpha must be a positive radius, not 0"
        );
    }
}
