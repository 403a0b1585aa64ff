//! Straight paths for a needle, drill or electrode: an entry and a target point in LPS mm and a
//! diameter. A path reports its length, its angles to the patient axes and, against the
//! structures of a label map, the clearance of its cylinder from each: the smallest distance
//! between the cylinder and the structure's surface (the 0.5 isosurface of its voxels), and the
//! stretches of the path that come within a margin of it.

use glam::DVec3;
use medxr_mesh::Mesh;
use rayon::prelude::*;

/// A planned path.
#[derive(Clone, Debug, PartialEq)]
pub struct Trajectory {
    pub name: String,
    pub entry: DVec3,
    pub target: DVec3,
    pub diameter_mm: f64,
}

/// Why a path cannot be planned as given.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum TrajectoryError {
    #[error("the entry and the target are the same point")]
    ZeroLength,
    #[error("the diameter {0} mm must be finite and not negative")]
    Diameter(f64),
    #[error("the {0} point is not finite")]
    NotFinite(&'static str),
}

impl Trajectory {
    pub fn new(
        name: impl Into<String>,
        entry: DVec3,
        target: DVec3,
        diameter_mm: f64,
    ) -> Result<Self, TrajectoryError> {
        if !entry.is_finite() {
            return Err(TrajectoryError::NotFinite("entry"));
        }
        if !target.is_finite() {
            return Err(TrajectoryError::NotFinite("target"));
        }
        if !(diameter_mm.is_finite() && diameter_mm >= 0.0) {
            return Err(TrajectoryError::Diameter(diameter_mm));
        }
        if entry.distance(target) < 1e-9 {
            return Err(TrajectoryError::ZeroLength);
        }
        Ok(Self {
            name: name.into(),
            entry,
            target,
            diameter_mm,
        })
    }

    pub fn length_mm(&self) -> f64 {
        self.entry.distance(self.target)
    }

    /// The unit direction from the entry to the target.
    pub fn direction(&self) -> DVec3 {
        (self.target - self.entry).normalize()
    }

    /// The angles in degrees between the direction and the patient's left (+x), posterior (+y)
    /// and superior (+z) axes, each in 0..=180.
    pub fn angles_to_axes_deg(&self) -> [f64; 3] {
        let d = self.direction();
        [d.x, d.y, d.z].map(|c| c.clamp(-1.0, 1.0).acos().to_degrees())
    }

    /// The point `depth_mm` along the path from the entry (clamped to the path).
    pub fn point_at(&self, depth_mm: f64) -> DVec3 {
        self.entry + self.direction() * depth_mm.clamp(0.0, self.length_mm())
    }

    /// Two unit vectors across the path, with the direction a right-handed frame: the frame of
    /// the plane across the path at a depth (a probe's-eye view) and, with the direction, of the
    /// plane along it. The first lies in the axial plane unless the path is axial-normal.
    pub fn across(&self) -> (DVec3, DVec3) {
        let d = self.direction();
        let helper = if d.z.abs() < 0.9 { DVec3::Z } else { DVec3::X };
        let u = helper.cross(d).normalize();
        (u, d.cross(u))
    }
}

/// The three planes that follow a path at a depth, each as a unit normal and a point (LPS): the
/// plane across the path through the point at that depth (the probe's-eye view) and the two
/// planes along the path, each holding it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ProbePlanes {
    pub across: (DVec3, DVec3),
    pub along: [(DVec3, DVec3); 2],
}

impl ProbePlanes {
    /// The planes as `(normal, point)`, each given to the view whose own normal in
    /// `view_normals` it lies closest to (the permutation with the largest summed |cos|), so no
    /// view turns further than it must. Index `n` of the result is for `view_normals[n]`.
    pub fn for_views(&self, view_normals: [DVec3; 3]) -> [(DVec3, DVec3); 3] {
        let planes = [self.across, self.along[0], self.along[1]];
        const ORDERS: [[usize; 3]; 6] = [
            [0, 1, 2],
            [0, 2, 1],
            [1, 0, 2],
            [1, 2, 0],
            [2, 0, 1],
            [2, 1, 0],
        ];
        let fit = |order: &[usize; 3]| -> f64 {
            (0..3)
                .map(|n| planes[order[n]].0.dot(view_normals[n]).abs())
                .sum()
        };
        let best = ORDERS
            .iter()
            .max_by(|a, b| fit(a).total_cmp(&fit(b)))
            .expect("six orders");
        // Each normal keeps the side its view looks from.
        std::array::from_fn(|n| {
            let (normal, point) = planes[best[n]];
            (normal * normal.dot(view_normals[n]).signum(), point)
        })
    }
}

/// What of a path a slice plane shows: the stretch within `band_mm` of the plane, projected onto
/// it, and where the path crosses the plane, if it does between entry and target.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PathOnPlane {
    pub near: Option<[DVec3; 2]>,
    pub crossing: Option<DVec3>,
}

impl Trajectory {
    /// The planes following the path at `depth_mm` from the entry (clamped to the path).
    pub fn probe_planes(&self, depth_mm: f64) -> ProbePlanes {
        let (u, v) = self.across();
        ProbePlanes {
            across: (self.direction(), self.point_at(depth_mm)),
            along: [(u, self.entry), (v, self.entry)],
        }
    }

    /// The path as the plane through `point` with unit `normal` shows it.
    pub fn on_plane(&self, point: DVec3, normal: DVec3, band_mm: f64) -> PathOnPlane {
        let height = |p: DVec3| (p - point).dot(normal);
        let (a, b) = (height(self.entry), height(self.target));
        let project = |p: DVec3| p - normal * height(p);
        let at = |t: f64| self.entry + (self.target - self.entry) * t;
        // The parameter range of the path where |height| <= band: the path's height is linear.
        let (lo, hi) = if (b - a).abs() < 1e-12 {
            if a.abs() <= band_mm {
                (0.0, 1.0)
            } else {
                (1.0, 0.0)
            }
        } else {
            let (t1, t2) = ((-band_mm - a) / (b - a), (band_mm - a) / (b - a));
            (t1.min(t2).max(0.0), t1.max(t2).min(1.0))
        };
        let near = (lo <= hi).then(|| [project(at(lo)), project(at(hi))]);
        let crossing = (a * b <= 0.0 && (b - a).abs() > 1e-12).then(|| at(a / (a - b)));
        PathOnPlane { near, crossing }
    }
}

/// The clearance of a path's cylinder from one structure.
#[derive(Clone, Debug, PartialEq)]
pub struct Clearance {
    /// The structure's name and label value.
    pub structure: String,
    pub value: u8,
    /// From the cylinder's surface to the structure's surface, in mm; 0 where the cylinder
    /// touches or enters it.
    pub distance_mm: f64,
    /// Where along the path (from the entry) and on the structure the closest approach is.
    pub depth_mm: f64,
    pub on_structure: DVec3,
    /// Whether the path's axis crosses the structure's surface.
    pub crosses: bool,
}

/// A stretch of the path within the margin of a structure: from and to depth (mm from the entry).
#[derive(Clone, Debug, PartialEq)]
pub struct TooClose {
    pub structure: String,
    pub from_mm: f64,
    pub to_mm: f64,
}

/// The clearance of `path` from a structure whose surface is `surface` (closed, LPS mm).
/// `None` for an empty surface.
pub fn clearance(
    path: &Trajectory,
    structure: &str,
    value: u8,
    surface: &Mesh,
) -> Option<Clearance> {
    let (p0, p1) = (path.entry, path.target);
    let closest = surface
        .triangles
        .par_iter()
        .map(|&t| {
            let [a, b, c] = corners(surface, t);
            segment_triangle(p0, p1, a, b, c)
        })
        .min_by(|x, y| x.distance.total_cmp(&y.distance))?;
    let radius = path.diameter_mm / 2.0;
    Some(Clearance {
        structure: structure.to_string(),
        value,
        distance_mm: (closest.distance - radius).max(0.0),
        depth_mm: closest.along * path.length_mm(),
        on_structure: closest.on_triangle,
        crosses: closest.distance == 0.0,
    })
}

/// The stretches of `path`, sampled every `step_mm`, whose cylinder comes within `margin_mm` of
/// the surface (closed, LPS mm) of `structure`.
pub fn too_close(
    path: &Trajectory,
    structure: &str,
    surface: &Mesh,
    margin_mm: f64,
    step_mm: f64,
) -> Vec<TooClose> {
    let length = path.length_mm();
    let samples = (length / step_mm).ceil().max(1.0) as usize;
    let radius = path.diameter_mm / 2.0;
    // Only triangles whose box comes within reach of the path's box can be within the margin:
    // the rest of a large surface (skin, fat) is never walked.
    let reach = DVec3::splat(margin_mm + radius);
    let (lo, hi) = (
        path.entry.min(path.target) - reach,
        path.entry.max(path.target) + reach,
    );
    let nearby: Vec<[DVec3; 3]> = surface
        .triangles
        .iter()
        .map(|&t| corners(surface, t))
        .filter(|[a, b, c]| a.min(*b).min(*c).cmple(hi).all() && a.max(*b).max(*c).cmpge(lo).all())
        .collect();
    if nearby.is_empty() {
        return Vec::new();
    }
    let near: Vec<(f64, bool)> = (0..=samples)
        .into_par_iter()
        .map(|s| {
            let depth = length * s as f64 / samples as f64;
            let p = path.point_at(depth);
            let d = nearby
                .iter()
                .map(|&[a, b, c]| p.distance(closest_on_triangle(p, a, b, c)))
                .fold(f64::INFINITY, f64::min);
            (depth, d - radius < margin_mm)
        })
        .collect();
    let mut stretches: Vec<TooClose> = Vec::new();
    let mut open: Option<f64> = None;
    for (i, &(depth, close)) in near.iter().enumerate() {
        match (close, open) {
            (true, None) => open = Some(depth),
            (false, Some(from)) => {
                stretches.push(TooClose {
                    structure: structure.to_string(),
                    from_mm: from,
                    to_mm: near[i - 1].0,
                });
                open = None;
            }
            _ => {}
        }
    }
    if let Some(from) = open {
        stretches.push(TooClose {
            structure: structure.to_string(),
            from_mm: from,
            to_mm: length,
        });
    }
    stretches
}

/// A triangle's corners in LPS mm.
pub(crate) fn corners(surface: &Mesh, triangle: [u32; 3]) -> [DVec3; 3] {
    triangle.map(|i| DVec3::from(surface.positions[i as usize].map(f64::from)))
}

/// The closest approach between a segment and a triangle.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Approach {
    pub distance: f64,
    /// The fraction along the segment (0 at its start).
    pub along: f64,
    pub on_triangle: DVec3,
}

pub(crate) fn segment_triangle(p0: DVec3, p1: DVec3, a: DVec3, b: DVec3, c: DVec3) -> Approach {
    if let Some(t) = segment_crosses_triangle(p0, p1, a, b, c) {
        let at = p0 + (p1 - p0) * t;
        return Approach {
            distance: 0.0,
            along: t,
            on_triangle: at,
        };
    }
    // Apart, the closest pair has one point on the segment's ends or on the triangle's edges.
    let mut best = Approach {
        distance: f64::INFINITY,
        along: 0.0,
        on_triangle: a,
    };
    for (t, p) in [(0.0, p0), (1.0, p1)] {
        let q = closest_on_triangle(p, a, b, c);
        let d = p.distance(q);
        if d < best.distance {
            best = Approach {
                distance: d,
                along: t,
                on_triangle: q,
            };
        }
    }
    for (e0, e1) in [(a, b), (b, c), (c, a)] {
        let (s, t) = closest_between_segments(p0, p1, e0, e1);
        let (p, q) = (p0 + (p1 - p0) * s, e0 + (e1 - e0) * t);
        let d = p.distance(q);
        if d < best.distance {
            best = Approach {
                distance: d,
                along: s,
                on_triangle: q,
            };
        }
    }
    best
}

/// Where along p0→p1 (0..=1) the segment passes through triangle abc, if it does.
fn segment_crosses_triangle(p0: DVec3, p1: DVec3, a: DVec3, b: DVec3, c: DVec3) -> Option<f64> {
    medxr_mesh::raycast::intersect(p0, p1 - p0, &[a, b, c]).filter(|t| *t <= 1.0)
}

/// The point of triangle abc closest to p (by the triangle's Voronoi regions).
fn closest_on_triangle(p: DVec3, a: DVec3, b: DVec3, c: DVec3) -> DVec3 {
    let (ab, ac, ap) = (b - a, c - a, p - a);
    let (d1, d2) = (ab.dot(ap), ac.dot(ap));
    if d1 <= 0.0 && d2 <= 0.0 {
        return a;
    }
    let bp = p - b;
    let (d3, d4) = (ab.dot(bp), ac.dot(bp));
    if d3 >= 0.0 && d4 <= d3 {
        return b;
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        return a + ab * (d1 / (d1 - d3));
    }
    let cp = p - c;
    let (d5, d6) = (ab.dot(cp), ac.dot(cp));
    if d6 >= 0.0 && d5 <= d6 {
        return c;
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        return a + ac * (d2 / (d2 - d6));
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        return b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6)));
    }
    let denom = 1.0 / (va + vb + vc);
    a + ab * (vb * denom) + ac * (vc * denom)
}

/// The fractions (s along p0→p1, t along q0→q1) of the closest points of two segments.
fn closest_between_segments(p0: DVec3, p1: DVec3, q0: DVec3, q1: DVec3) -> (f64, f64) {
    let (d1, d2, r) = (p1 - p0, q1 - q0, p0 - q0);
    let (a, e, f) = (d1.length_squared(), d2.length_squared(), d2.dot(r));
    if a < 1e-18 && e < 1e-18 {
        return (0.0, 0.0);
    }
    if a < 1e-18 {
        return (0.0, (f / e).clamp(0.0, 1.0));
    }
    let c = d1.dot(r);
    if e < 1e-18 {
        return ((-c / a).clamp(0.0, 1.0), 0.0);
    }
    let b = d1.dot(d2);
    let denom = a * e - b * b;
    let mut s = if denom > 1e-18 {
        ((b * f - c * e) / denom).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let mut t = (b * s + f) / e;
    if t < 0.0 {
        t = 0.0;
        s = (-c / a).clamp(0.0, 1.0);
    } else if t > 1.0 {
        t = 1.0;
        s = ((b - c) / a).clamp(0.0, 1.0);
    }
    (s, t)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square_at_z(z: f32) -> Mesh {
        Mesh {
            positions: vec![
                [-10.0, -10.0, z],
                [10.0, -10.0, z],
                [10.0, 10.0, z],
                [-10.0, 10.0, z],
            ],
            normals: vec![[0.0, 0.0, 1.0]; 4],
            triangles: vec![[0, 1, 2], [0, 2, 3]],
        }
    }

    #[test]
    fn a_path_reports_its_length_and_angles_to_the_patient_axes() {
        let path = Trajectory::new("p", DVec3::ZERO, DVec3::new(0.0, 30.0, 40.0), 2.0).unwrap();
        assert!((path.length_mm() - 50.0).abs() < 1e-12);
        let [l, p, s] = path.angles_to_axes_deg();
        assert!((l - 90.0).abs() < 1e-9);
        assert!((p - 53.130_102).abs() < 1e-5, "{p}");
        assert!((s - 36.869_898).abs() < 1e-5, "{s}");
        let (u, v) = path.across();
        let d = path.direction();
        assert!(u.dot(d).abs() < 1e-12 && v.dot(d).abs() < 1e-12 && u.cross(v).dot(d) > 0.999);
        assert_eq!(
            Trajectory::new("p", DVec3::ONE, DVec3::ONE, 1.0),
            Err(TrajectoryError::ZeroLength)
        );
        assert_eq!(
            Trajectory::new("p", DVec3::ZERO, DVec3::ONE, -1.0),
            Err(TrajectoryError::Diameter(-1.0))
        );
    }

    #[test]
    fn the_clearance_is_from_the_cylinder_to_the_surface_and_zero_when_it_crosses() {
        // A path parallel to the square, 7 mm above it, of 2 mm diameter: 6 mm.
        let square = square_at_z(0.0);
        let above = Trajectory::new(
            "a",
            DVec3::new(-20.0, 3.0, 7.0),
            DVec3::new(20.0, 3.0, 7.0),
            2.0,
        )
        .unwrap();
        let c = clearance(&above, "plate", 1, &square).unwrap();
        assert!((c.distance_mm - 6.0).abs() < 1e-9, "{c:?}");
        assert!(!c.crosses);
        // Down through it: 0, crossing at 10 mm deep.
        let down = Trajectory::new(
            "d",
            DVec3::new(1.0, 2.0, 10.0),
            DVec3::new(1.0, 2.0, -5.0),
            2.0,
        )
        .unwrap();
        let c = clearance(&down, "plate", 1, &square).unwrap();
        assert_eq!(c.distance_mm, 0.0);
        assert!(c.crosses && (c.depth_mm - 10.0).abs() < 1e-9, "{c:?}");
        // Ending 4 mm short of it, beside its edge: from the end point to the edge.
        let short = Trajectory::new(
            "s",
            DVec3::new(13.0, 0.0, 30.0),
            DVec3::new(13.0, 0.0, 4.0),
            0.0,
        )
        .unwrap();
        let c = clearance(&short, "plate", 1, &square).unwrap();
        assert!((c.distance_mm - 5.0).abs() < 1e-9, "{c:?}");
        assert!((c.on_structure - DVec3::new(10.0, 0.0, 0.0)).length() < 1e-9);
    }

    #[test]
    fn the_stretches_within_the_margin_are_where_the_path_passes_over_the_surface() {
        // 3 mm over a 20 mm square, margin 5 mm: within it from x = -14 to 14 (4 mm past each
        // edge, where the distance to the edge is 5 mm).
        let square = square_at_z(0.0);
        let path = Trajectory::new(
            "a",
            DVec3::new(-30.0, 0.0, 3.0),
            DVec3::new(30.0, 0.0, 3.0),
            0.0,
        )
        .unwrap();
        let close = too_close(&path, "plate", &square, 5.0, 0.5);
        assert_eq!(close.len(), 1, "{close:?}");
        assert!((close[0].from_mm - 16.5).abs() < 0.51, "{close:?}");
        assert!((close[0].to_mm - 43.5).abs() < 0.51, "{close:?}");
    }

    #[test]
    fn the_planes_that_follow_a_path_go_to_the_views_they_lie_closest_to() {
        // A needle from the front, tipped 20 degrees towards the head.
        let (t, c) = (20f64.to_radians().sin(), 20f64.to_radians().cos());
        let entry = DVec3::new(10.0, -100.0, 5.0);
        let path = Trajectory::new("p", entry, entry + DVec3::new(0.0, c, t) * 80.0, 2.0).unwrap();
        let planes = path.probe_planes(30.0);
        let (normal, point) = planes.across;
        assert!((normal - path.direction()).length() < 1e-12);
        assert!((point - (entry + path.direction() * 30.0)).length() < 1e-9);
        for (normal, point) in planes.along {
            // Each along-plane holds the whole path.
            assert!(normal.dot(path.direction()).abs() < 1e-12);
            assert!((path.target - point).dot(normal).abs() < 1e-9);
        }
        // Views: axial (+z), coronal (+y), sagittal (+x). The path runs mostly along y, so the
        // plane across it goes to the coronal view and the along-planes to the other two.
        let views = [DVec3::Z, DVec3::Y, DVec3::X];
        let assigned = planes.for_views(views);
        assert!((assigned[1].0 - path.direction()).length() < 1e-12);
        assert!(assigned[0].0.z > 0.9 && assigned[2].0.x.abs() > 0.99);
        for (n, (normal, _)) in assigned.iter().enumerate() {
            assert!(normal.dot(views[n]) > 0.0, "view {n} keeps its side");
        }
        // A path taken the other way round gives the coronal view a normal on the view's side.
        let back = Trajectory::new("b", path.target, path.entry, 2.0).unwrap();
        assert!(back.probe_planes(0.0).for_views(views)[1].0.y > 0.9);
    }

    #[test]
    fn a_slice_plane_shows_the_stretch_of_a_path_near_it_and_where_it_crosses() {
        let path = Trajectory::new(
            "p",
            DVec3::new(0.0, 0.0, -20.0),
            DVec3::new(40.0, 0.0, 20.0),
            2.0,
        )
        .unwrap();
        // The axial plane z = 10: crossed at x = 30; within 5 mm of it from z = 5 to z = 15.
        let seen = path.on_plane(DVec3::new(7.0, 3.0, 10.0), DVec3::Z, 5.0);
        assert!((seen.crossing.unwrap() - DVec3::new(30.0, 0.0, 10.0)).length() < 1e-9);
        let [a, b] = seen.near.unwrap();
        assert!((a - DVec3::new(25.0, 0.0, 10.0)).length() < 1e-9, "{a}");
        assert!((b - DVec3::new(35.0, 0.0, 10.0)).length() < 1e-9, "{b}");
        // Near the target's end the stretch stops at the target; beyond it there is no crossing.
        let end = path.on_plane(DVec3::new(0.0, 0.0, 22.0), DVec3::Z, 5.0);
        assert_eq!(end.crossing, None);
        let [a, b] = end.near.unwrap();
        assert!((a - DVec3::new(37.0, 0.0, 22.0)).length() < 1e-9, "{a}");
        assert!((b - DVec3::new(40.0, 0.0, 22.0)).length() < 1e-9, "{b}");
        assert_eq!(
            path.on_plane(DVec3::new(0.0, 0.0, 30.0), DVec3::Z, 5.0)
                .near,
            None
        );
        // A plane holding the path shows all of it, crossing nowhere in particular.
        let along = path.on_plane(DVec3::ZERO, DVec3::Y, 1.0);
        assert_eq!(along.near, Some([path.entry, path.target]));
        assert_eq!(along.crossing, None);
    }
}
