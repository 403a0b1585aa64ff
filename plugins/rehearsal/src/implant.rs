//! Implants and instruments: a rigid model (a plate, a screw, a prosthesis) placed in the
//! patient by a pose, model millimetres to LPS millimetres. A placed model reports its distance
//! to each structure's surface and the volume of each structure it occupies; its pose is written
//! as JSON (a 4x4 matrix in LPS mm) and as an ITK text transform (`.tfm`, which 3D Slicer and
//! SimpleITK read). A bone screw of any size is generated here.

use crate::trajectory::{corners, segment_triangle};
use glam::{DMat3, DMat4, DQuat, DVec3};
use medxr_mesh::Mesh;
use medxr_volume::Geometry;
use rayon::prelude::*;
use serde_json::{Value, json};
use std::collections::BTreeMap;

/// A rigid placement: a model point `p` goes to `rotation * p + translation` (LPS mm).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose {
    pub rotation: DQuat,
    pub translation: DVec3,
}

/// Why a matrix or a file gives no pose.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum PoseError {
    #[error("the matrix has a value that is not a finite number")]
    NotFinite,
    #[error("the bottom row is {0:?}, not 0 0 0 1")]
    Projective([f64; 4]),
    #[error(
        "the 3x3 part is not a rotation (its columns are off orthonormal by {0:.2e}, or it mirrors): a rigid pose has no scale, shear or reflection"
    )]
    NotRigid(f64),
    #[error("not JSON: {0}")]
    Json(String),
    #[error("no `matrix` of 4 rows of 4 numbers")]
    NoMatrix,
    #[error("coordinate system {0:?}: write LPS or RAS")]
    CoordinateSystem(String),
    #[error("not an ITK transform file (no `#Insight Transform File V1.0` line)")]
    NotItk,
    #[error("the file holds {0} transforms; one affine transform is read")]
    TransformCount(usize),
    #[error("transform type {0:?}: an AffineTransform_double_3_3 (or float) is read")]
    TransformType(String),
    #[error("`{0}` holds {1} numbers; {2} are needed")]
    Parameters(&'static str, usize, usize),
}

/// How far from orthonormal a rotation read from a file may be (files hold ~15 digits; Slicer
/// writes its matrices through single precision at times).
const RIGID_TOLERANCE: f64 = 1e-5;

impl Pose {
    pub const IDENTITY: Self = Self {
        rotation: DQuat::IDENTITY,
        translation: DVec3::ZERO,
    };

    pub fn apply(&self, p: DVec3) -> DVec3 {
        self.rotation * p + self.translation
    }

    pub fn inverse(&self) -> Self {
        let rotation = self.rotation.inverse();
        Self {
            rotation,
            translation: -(rotation * self.translation),
        }
    }

    /// Model +z (a screw's axis, tip to head) along `tip → toward`, the model origin at `tip`;
    /// `None` when the two points are the same.
    pub fn aligned(tip: DVec3, toward: DVec3) -> Option<Self> {
        let axis = (toward - tip).try_normalize()?;
        Some(Self {
            rotation: DQuat::from_rotation_arc(DVec3::Z, axis),
            translation: tip,
        })
    }

    /// This pose carried by a hand that took hold at `held_at` (LPS), is now at `now_at` and
    /// has turned by `turn` (in LPS) since: the model moves rigidly with the hand.
    pub fn carried(&self, held_at: DVec3, now_at: DVec3, turn: DQuat) -> Self {
        Self {
            rotation: (turn * self.rotation).normalize(),
            translation: now_at + turn * (self.translation - held_at),
        }
    }

    /// How far this pose is from `other`: the translation apart (mm) and the angle of the
    /// rotation between them (degrees).
    pub fn difference(&self, other: &Self) -> (f64, f64) {
        let turn = self.rotation * other.rotation.inverse();
        (
            self.translation.distance(other.translation),
            turn.normalize().angle_between(DQuat::IDENTITY).to_degrees(),
        )
    }

    /// The 4x4 matrix (column vectors: `matrix * [p, 1]`).
    pub fn matrix(&self) -> DMat4 {
        DMat4::from_rotation_translation(self.rotation, self.translation)
    }

    /// The matrix as 4 rows of 4 numbers, as files write it.
    pub fn rows(&self) -> [[f64; 4]; 4] {
        self.matrix().transpose().to_cols_array_2d()
    }

    /// The rows rounded for print: the rotation to `rotation_decimals`, the translation to
    /// `translation_decimals`, and 0 rather than -0 where a value rounds to nothing (two poses
    /// that print alike are alike).
    pub fn rows_rounded(&self, rotation_decimals: i32, translation_decimals: i32) -> [[f64; 4]; 4] {
        let round = |v: f64, decimals: i32| {
            let scale = 10f64.powi(decimals);
            let r = (v * scale).round() / scale;
            if r == 0.0 { 0.0 } else { r }
        };
        self.rows().map(|row| {
            std::array::from_fn(|c| {
                round(
                    row[c],
                    if c == 3 {
                        translation_decimals
                    } else {
                        rotation_decimals
                    },
                )
            })
        })
    }

    /// A pose from 4 rows of 4 numbers, which must be rigid.
    pub fn from_rows(rows: [[f64; 4]; 4]) -> Result<Self, PoseError> {
        if rows.iter().flatten().any(|v| !v.is_finite()) {
            return Err(PoseError::NotFinite);
        }
        if rows[3] != [0.0, 0.0, 0.0, 1.0] {
            return Err(PoseError::Projective(rows[3]));
        }
        let m = DMat4::from_cols_array_2d(&rows).transpose();
        Self::from_parts(DMat3::from_mat4(m), m.w_axis.truncate())
    }

    fn from_parts(linear: DMat3, translation: DVec3) -> Result<Self, PoseError> {
        let off = (linear.transpose() * linear - DMat3::IDENTITY)
            .to_cols_array()
            .iter()
            .fold(0.0f64, |m, v| m.max(v.abs()));
        if off > RIGID_TOLERANCE || linear.determinant() < 0.0 {
            return Err(PoseError::NotRigid(off));
        }
        Ok(Self {
            rotation: DQuat::from_mat3(&linear).normalize(),
            translation,
        })
    }
}

/// The pose as JSON: `name`, `model` (the file it places), `coordinateSystem` LPS, `units` mm
/// and `matrix`, 4 rows of 4 numbers.
pub fn to_pose_json(name: &str, model: &str, pose: &Pose) -> String {
    let text = json!({
        "name": name,
        "model": model,
        "coordinateSystem": "LPS",
        "units": "mm",
        "matrix": pose.rows(),
    });
    serde_json::to_string_pretty(&text).expect("plain data")
}

/// A pose read back from [`to_pose_json`]'s format (a RAS matrix is turned into LPS).
pub fn from_pose_json(text: &str) -> Result<Pose, PoseError> {
    let value: Value = serde_json::from_str(text).map_err(|e| PoseError::Json(e.to_string()))?;
    let rows: [[f64; 4]; 4] = value
        .get("matrix")
        .and_then(|m| serde_json::from_value(m.clone()).ok())
        .ok_or(PoseError::NoMatrix)?;
    let pose = Pose::from_rows(rows)?;
    match value.get("coordinateSystem").and_then(Value::as_str) {
        None | Some("LPS") => Ok(pose),
        Some("RAS") => Ok(ras_flip(&pose)),
        Some(other) => Err(PoseError::CoordinateSystem(other.to_string())),
    }
}

/// The same placement seen in the other of RAS and LPS (x and y negated on both sides).
fn ras_flip(pose: &Pose) -> Pose {
    let flip = DMat3::from_diagonal(DVec3::new(-1.0, -1.0, 1.0));
    let linear = flip * DMat3::from_quat(pose.rotation) * flip;
    Pose {
        rotation: DQuat::from_mat3(&linear).normalize(),
        translation: flip * pose.translation,
    }
}

/// The pose as an ITK text transform. ITK stores the resampling transform, from the fixed
/// (patient) space to the moving (model) space, in LPS: the inverse of the pose, which is what
/// Slicer inverts back to place the model when the file is applied to it.
pub fn to_itk_tfm(pose: &Pose) -> String {
    let inverse = pose.inverse();
    let m = DMat3::from_quat(inverse.rotation);
    let mut parameters: Vec<String> = (0..3)
        .flat_map(|r| (0..3).map(move |c| (r, c)))
        .map(|(r, c)| number(m.col(c)[r]))
        .collect();
    parameters.extend(inverse.translation.to_array().map(number));
    format!(
        "#Insight Transform File V1.0\n#Transform 0\nTransform: AffineTransform_double_3_3\nParameters: {}\nFixedParameters: 0 0 0\n",
        parameters.join(" ")
    )
}

/// Shortest text that reads back as the same double, and no `-0`.
fn number(v: f64) -> String {
    if v == 0.0 { "0".into() } else { format!("{v}") }
}

/// The pose an ITK text transform places a model at (see [`to_itk_tfm`]), with the transform's
/// centre (its fixed parameters) taken into account.
pub fn from_itk_tfm(text: &str) -> Result<Pose, PoseError> {
    let mut lines = text.lines().map(str::trim).filter(|l| !l.is_empty());
    if lines.next() != Some("#Insight Transform File V1.0") {
        return Err(PoseError::NotItk);
    }
    let mut kinds = Vec::new();
    let (mut parameters, mut fixed) = (None, None);
    for line in lines {
        let Some((key, value)) = line.split_once(':') else {
            continue;
        };
        let numbers = || -> Vec<f64> {
            value
                .split_whitespace()
                .map(|n| n.parse().unwrap_or(f64::NAN))
                .collect()
        };
        match key.trim() {
            "Transform" => kinds.push(value.trim().to_string()),
            "Parameters" => parameters = Some(numbers()),
            "FixedParameters" => fixed = Some(numbers()),
            _ => {}
        }
    }
    if kinds.len() != 1 {
        return Err(PoseError::TransformCount(kinds.len()));
    }
    if !matches!(
        kinds[0].as_str(),
        "AffineTransform_double_3_3" | "AffineTransform_float_3_3"
    ) {
        return Err(PoseError::TransformType(kinds[0].clone()));
    }
    let parameters = parameters.unwrap_or_default();
    if parameters.len() != 12 {
        return Err(PoseError::Parameters("Parameters", parameters.len(), 12));
    }
    let fixed = fixed.unwrap_or_else(|| vec![0.0; 3]);
    if fixed.len() != 3 {
        return Err(PoseError::Parameters("FixedParameters", fixed.len(), 3));
    }
    if parameters.iter().chain(&fixed).any(|v| !v.is_finite()) {
        return Err(PoseError::NotFinite);
    }
    let p = &parameters;
    let linear = DMat3::from_cols(
        DVec3::new(p[0], p[3], p[6]),
        DVec3::new(p[1], p[4], p[7]),
        DVec3::new(p[2], p[5], p[8]),
    );
    // ITK: T(x) = A (x - c) + c + t.
    let centre = DVec3::new(fixed[0], fixed[1], fixed[2]);
    let offset = DVec3::new(p[9], p[10], p[11]) + centre - linear * centre;
    Ok(Pose::from_parts(linear, offset)?.inverse())
}

/// `model` at `pose`.
pub fn placed(model: &Mesh, pose: &Pose) -> Mesh {
    let rotation = pose.rotation.as_quat();
    Mesh {
        positions: model
            .positions
            .iter()
            .map(|&p| {
                pose.apply(DVec3::from(p.map(f64::from)))
                    .as_vec3()
                    .to_array()
            })
            .collect(),
        normals: model
            .normals
            .iter()
            .map(|&n| (rotation * glam::Vec3::from(n)).to_array())
            .collect(),
        triangles: model.triangles.clone(),
    }
}

/// The pose moved along the model's axis so that its tip (the model's origin) lies on the first
/// surface at `iso` ahead of it (driven along model -z, as a screw from its head to its tip), or,
/// when the tip is inside already, where it came in; None when no surface lies within 200 mm.
pub fn snap_tip(pose: &Pose, volume: &medxr_volume::Volume, iso: f64) -> Option<Pose> {
    const REACH_MM: f64 = 200.0;
    let tip = pose.translation;
    let drive = pose.rotation * DVec3::NEG_Z;
    let above = |p: DVec3| volume.sample_lps(p).is_some_and(|v| v >= iso);
    // Inside: back along the axis to where it came in. Outside: on to the surface.
    let (direction, inside) = if above(tip) {
        (-drive, true)
    } else {
        (drive, false)
    };
    let step = 0.25 * volume.geometry.spacing.min_element();
    let mut last = 0.0;
    let mut t = step;
    while t <= REACH_MM {
        if above(tip + direction * t) != inside {
            // Bisection between the last sample on this side and the first beyond.
            let (mut a, mut b) = (last, t);
            for _ in 0..30 {
                let m = 0.5 * (a + b);
                if above(tip + direction * m) != inside {
                    b = m;
                } else {
                    a = m;
                }
            }
            return Some(Pose {
                rotation: pose.rotation,
                translation: tip + direction * b,
            });
        }
        last = t;
        t += step;
    }
    None
}

/// Where the placed model crosses the plane through `point` with `normal` (LPS mm): one segment
/// per triangle it cuts, for the implant's outline on a slice.
pub fn section(model: &Mesh, pose: &Pose, point: DVec3, normal: DVec3) -> Vec<[DVec3; 2]> {
    let placed: Vec<DVec3> = model
        .positions
        .iter()
        .map(|&p| pose.apply(DVec3::from(p.map(f64::from))))
        .collect();
    let side: Vec<f64> = placed.iter().map(|&p| (p - point).dot(normal)).collect();
    model
        .triangles
        .iter()
        .filter_map(|t| {
            let [a, b, c] = t.map(|i| i as usize);
            // A vertex on the plane counts as in front, so a crossing is found once.
            let crossings: Vec<DVec3> = [(a, b), (b, c), (c, a)]
                .into_iter()
                .filter(|&(i, j)| (side[i] >= 0.0) != (side[j] >= 0.0))
                .map(|(i, j)| {
                    let t = side[i] / (side[i] - side[j]);
                    placed[i] + (placed[j] - placed[i]) * t
                })
                .collect();
            match crossings[..] {
                [p, q] => Some([p, q]),
                _ => None,
            }
        })
        .collect()
}

/// The closest approach of two surfaces: the distance (0 where they cross) and a closest point
/// on each. `None` when either has no triangles.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Approach {
    pub distance_mm: f64,
    pub on_a: DVec3,
    pub on_b: DVec3,
}

/// The exact closest approach of surfaces `a` and `b`: for triangles apart, the closest pair
/// of points has one on an edge of one of them, so every edge of each is met with every
/// triangle of the other. `b`'s triangles are taken nearest `a`'s box first, each against a
/// box tree of `a`'s, until the next one's box is farther than the closest approach so far.
pub fn surface_approach(a: &Mesh, b: &Mesh) -> Option<Approach> {
    let tree = BoxTree::new(a.triangles.iter().map(|&t| corners(a, t)).collect())?;
    let root = tree.nodes[0].bounds;
    let mut order: Vec<(f64, [DVec3; 3])> = b
        .triangles
        .par_iter()
        .map(|&t| {
            let tb = corners(b, t);
            (box_distance(triangle_box(&tb), root), tb)
        })
        .collect();
    order.par_sort_unstable_by(|x, y| x.0.total_cmp(&y.0));
    let mut best: Option<Approach> = None;
    for (lower, tb) in &order {
        if best.is_some_and(|b| *lower >= b.distance_mm) {
            break;
        }
        tree.closest(tb, &mut best);
        if best.is_some_and(|b| b.distance_mm == 0.0) {
            break;
        }
    }
    best
}

/// A bounding-box tree over a surface's triangles: nodes split at the median along their
/// longest side, leaves of a few triangles.
struct BoxTree {
    triangles: Vec<[DVec3; 3]>,
    nodes: Vec<Node>,
}

struct Node {
    bounds: (DVec3, DVec3),
    /// Children (a leaf: none) or the leaf's triangles as a range.
    children: Option<[usize; 2]>,
    range: std::ops::Range<usize>,
}

const LEAF_TRIANGLES: usize = 8;

impl BoxTree {
    fn new(mut triangles: Vec<[DVec3; 3]>) -> Option<Self> {
        if triangles.is_empty() {
            return None;
        }
        let mut nodes = Vec::new();
        Self::build(&mut triangles, 0, &mut nodes);
        Some(Self { triangles, nodes })
    }

    fn build(triangles: &mut [[DVec3; 3]], offset: usize, nodes: &mut Vec<Node>) -> usize {
        let bounds = bounds(triangles.iter().flatten().copied()).expect("a node has triangles");
        let at = nodes.len();
        nodes.push(Node {
            bounds,
            children: None,
            range: offset..offset + triangles.len(),
        });
        if triangles.len() > LEAF_TRIANGLES {
            let axis = (bounds.1 - bounds.0).max_position();
            let centre = |t: &[DVec3; 3]| (t[0][axis] + t[1][axis] + t[2][axis]) / 3.0;
            let half = triangles.len() / 2;
            triangles.select_nth_unstable_by(half, |x, y| centre(x).total_cmp(&centre(y)));
            let (low, high) = triangles.split_at_mut(half);
            let first = Self::build(low, offset, nodes);
            let second = Self::build(high, offset + half, nodes);
            nodes[at].children = Some([first, second]);
        }
        at
    }

    /// Lowers `best` (`on_a` on this tree's surface) to the closest approach of `other`, where
    /// closer than it.
    fn closest(&self, other: &[DVec3; 3], best: &mut Option<Approach>) {
        let other_box = triangle_box(other);
        let mut stack = vec![0];
        while let Some(n) = stack.pop() {
            let node = &self.nodes[n];
            if best.is_some_and(|b| box_distance(node.bounds, other_box) >= b.distance_mm) {
                continue;
            }
            match node.children {
                Some(children) => stack.extend(children),
                None => {
                    for t in &self.triangles[node.range.clone()] {
                        let found = triangle_approach(t, other);
                        if best.is_none_or(|b| found.distance_mm < b.distance_mm) {
                            *best = Some(found);
                        }
                    }
                }
            }
        }
    }
}

fn triangle_box(t: &[DVec3; 3]) -> (DVec3, DVec3) {
    (t[0].min(t[1]).min(t[2]), t[0].max(t[1]).max(t[2]))
}

fn triangle_approach(a: &[DVec3; 3], b: &[DVec3; 3]) -> Approach {
    let mut best = Approach {
        distance_mm: f64::INFINITY,
        on_a: a[0],
        on_b: b[0],
    };
    for (edges_of, triangle, from_a) in [(a, b, true), (b, a, false)] {
        for (p0, p1) in [
            (edges_of[0], edges_of[1]),
            (edges_of[1], edges_of[2]),
            (edges_of[2], edges_of[0]),
        ] {
            let hit = segment_triangle(p0, p1, triangle[0], triangle[1], triangle[2]);
            if hit.distance < best.distance_mm {
                let on_edge = p0 + (p1 - p0) * hit.along;
                best = if from_a {
                    Approach {
                        distance_mm: hit.distance,
                        on_a: on_edge,
                        on_b: hit.on_triangle,
                    }
                } else {
                    Approach {
                        distance_mm: hit.distance,
                        on_a: hit.on_triangle,
                        on_b: on_edge,
                    }
                };
            }
        }
    }
    best
}

fn bounds(points: impl Iterator<Item = DVec3>) -> Option<(DVec3, DVec3)> {
    points.fold(None, |b, p| match b {
        None => Some((p, p)),
        Some((lo, hi)) => Some((lo.min(p), hi.max(p))),
    })
}

/// The box of a mesh's vertices.
fn vertex_bounds(mesh: &Mesh) -> Option<(DVec3, DVec3)> {
    bounds(mesh.positions.iter().map(|p| DVec3::from(p.map(f64::from))))
}

fn box_distance((alo, ahi): (DVec3, DVec3), (blo, bhi): (DVec3, DVec3)) -> f64 {
    ((blo - ahi).max(alo - bhi)).max(DVec3::ZERO).length()
}

/// The voxels of the label map `labels` (on `geometry`) whose centres lie inside the closed
/// surface `placed`, counted per label value (0, the background, included).
pub fn occupied_voxels(placed: &Mesh, labels: &[u8], geometry: &Geometry) -> BTreeMap<u8, usize> {
    let mut counts = BTreeMap::new();
    let Some((lo, hi)) = vertex_bounds(placed) else {
        return counts;
    };
    let Some([ri, rj, rk]) = geometry.index_ranges_of_box(lo, hi) else {
        return counts;
    };
    // Only the grid around the model is walked: a screw in a chest CT is a few thousand voxels.
    let (i0, j0, k0) = (*ri.start(), *rj.start(), *rk.start());
    let size = [ri.count(), rj.count(), rk.count()];
    let origin = geometry.index_to_lps(DVec3::new(i0 as f64, j0 as f64, k0 as f64));
    let Ok(part) = Geometry::new(size, geometry.spacing, origin, geometry.direction) else {
        return counts;
    };
    let inside = medxr_mesh::metrics::voxelise(placed, &part);
    for k in 0..size[2] {
        for j in 0..size[1] {
            for i in 0..size[0] {
                if inside[i + size[0] * (j + size[1] * k)] {
                    let value = labels[geometry.linear_index(i0 + i, j0 + j, k0 + k)];
                    *counts.entry(value).or_default() += 1;
                }
            }
        }
    }
    counts
}

/// A bone screw: `diameter_mm` across the thread, `length_mm` from the tip to under the head,
/// a cortical thread (core 2/3 of the diameter, pitch 0.39 diameters, right-handed), a conical
/// tip of two pitches and a round head 1.78 diameters across and 0.78 high. Model frame: the
/// tip at the origin, the axis along +z to the head. A closed surface, outward facing.
pub fn screw(diameter_mm: f64, length_mm: f64) -> Mesh {
    const SEGMENTS: usize = 32;
    let major = diameter_mm / 2.0;
    let core = major * 2.0 / 3.0;
    let pitch = 0.39 * diameter_mm;
    let tip = (2.0 * pitch).min(length_mm / 2.0);
    let (head_radius, head_height) = (0.89 * diameter_mm, 0.78 * diameter_mm);
    // Six rings per pitch follow the thread's flanks.
    let rings = (length_mm / (pitch / 6.0)).ceil() as usize;
    let thread = |theta: f64, z: f64| {
        // Trapezoid profile: crest, flank, root, flank.
        let u = (z / pitch - theta / std::f64::consts::TAU).rem_euclid(1.0);
        let f = match u {
            u if u < 0.2 => 1.0,
            u if u < 0.5 => (0.5 - u) / 0.3,
            u if u < 0.7 => 0.0,
            u => (u - 0.7) / 0.3,
        };
        (core + (major - core) * f) * (z / tip).min(1.0)
    };
    let ring = |z: f64, radius: &dyn Fn(f64) -> f64| -> Vec<DVec3> {
        (0..SEGMENTS)
            .map(|s| {
                let theta = s as f64 / SEGMENTS as f64 * std::f64::consts::TAU;
                let r = radius(theta);
                DVec3::new(r * theta.cos(), r * theta.sin(), z)
            })
            .collect()
    };
    let mut outline: Vec<Vec<DVec3>> = vec![vec![DVec3::ZERO]];
    for n in 1..=rings {
        let z = length_mm * n as f64 / rings as f64;
        outline.push(ring(z, &|theta| thread(theta, z)));
    }
    outline.push(ring(length_mm, &|_| head_radius));
    outline.push(ring(length_mm + head_height, &|_| head_radius));
    outline.push(vec![DVec3::new(0.0, 0.0, length_mm + head_height)]);
    surface_of_rings(&outline)
}

/// The closed surface through `rings` in order, each a single point (an end) or the same
/// number of points counter-clockwise about +z; faces outward when the rings run up the axis.
fn surface_of_rings(rings: &[Vec<DVec3>]) -> Mesh {
    let mut positions = Vec::new();
    let mut starts = Vec::new();
    for ring in rings {
        starts.push(positions.len() as u32);
        positions.extend(ring.iter().map(|p| p.as_vec3().to_array()));
    }
    let mut triangles = Vec::new();
    for (r, pair) in rings.windows(2).enumerate() {
        let (a, b) = (starts[r], starts[r + 1]);
        let (na, nb) = (pair[0].len() as u32, pair[1].len() as u32);
        let count = na.max(nb);
        for s in 0..count {
            let t = (s + 1) % count;
            let (ai, aj) = (a + s.min(na - 1), a + t.min(na - 1));
            let (bi, bj) = (b + s.min(nb - 1), b + t.min(nb - 1));
            if na > 1 {
                triangles.push([ai, aj, bj]);
            }
            if nb > 1 {
                triangles.push([ai, bj, bi]);
            }
        }
    }
    let mut mesh = Mesh {
        normals: vec![[0.0; 3]; positions.len()],
        positions,
        triangles,
    };
    medxr_mesh::smooth::recompute_normals(&mut mesh);
    mesh
}

/// What a placed implant touches: per structure, the distance from the implant's surface to the
/// structure's (0 where the implant holds some of the structure's voxels), the closest points
/// when apart, and the volume of the structure inside the implant.
#[derive(Clone, Debug, PartialEq)]
pub struct Contact {
    pub structure: String,
    pub value: u8,
    pub distance_mm: f64,
    pub closest: Option<Approach>,
    pub inside_ml: f64,
}

impl Contact {
    pub fn intersects(&self) -> bool {
        self.distance_mm == 0.0
    }
}

/// The contacts of the placed implant `placed` with each structure (name, label value, closed
/// surface) of the label map `labels` on `geometry`, nearest first. The surfaces of structures
/// the implant holds voxels of are not searched: they touch.
pub fn contacts(
    placed: &Mesh,
    structures: &[(String, u8, Mesh)],
    labels: &[u8],
    geometry: &Geometry,
) -> Vec<Contact> {
    let occupied = occupied_voxels(placed, labels, geometry);
    let s = geometry.spacing;
    let voxel_ml = s.x * s.y * s.z / 1000.0;
    let mut found: Vec<Contact> = structures
        .par_iter()
        .filter_map(|(name, value, surface)| {
            let inside = occupied.get(value).copied().unwrap_or(0);
            let closest = if inside > 0 {
                None
            } else {
                Some(surface_approach(placed, surface)?)
            };
            Some(Contact {
                structure: name.clone(),
                value: *value,
                distance_mm: closest.map_or(0.0, |c| c.distance_mm),
                closest,
                inside_ml: inside as f64 * voxel_ml,
            })
        })
        .collect();
    found.sort_by(|a, b| {
        a.distance_mm
            .total_cmp(&b.distance_mm)
            .then(b.inside_ml.total_cmp(&a.inside_ml))
    });
    found
}

/// A model's axis-aligned box centre (model mm): where a hand takes hold of it.
pub fn model_centre(model: &Mesh) -> DVec3 {
    vertex_bounds(model).map_or(DVec3::ZERO, |(lo, hi)| (lo + hi) * 0.5)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_tip_snaps_onto_the_phantoms_tumour_from_outside_and_from_inside() {
        let volume = medxr_volume::phantom::generate();
        // Driven along +y (model -z): the model's +z turned onto LPS -y.
        let rotation = DQuat::from_rotation_x(std::f64::consts::FRAC_PI_2);
        assert!((rotation * DVec3::NEG_Z - DVec3::Y).length() < 1e-12);
        // The tumour: centre (-80, 0, 40), radius 10 mm, in the lung; its surface at y = -10 on
        // this axis, half-way through the lung-tumour voxel step at -500 HU (within a voxel).
        for start in [-40.0, -5.0] {
            let pose = Pose {
                rotation,
                translation: DVec3::new(-80.0, start, 40.0),
            };
            let snapped = snap_tip(&pose, &volume, -500.0).expect("the tumour is ahead");
            assert_eq!(snapped.rotation, rotation);
            let at = snapped.translation;
            assert!((at.y + 10.0).abs() <= 1.25, "from {start}: {at}");
            assert!((at.x + 80.0).abs() < 1e-9 && (at.z - 40.0).abs() < 1e-9);
        }
        // Pointing out of the body into the air: nothing to snap to.
        let outward = Pose {
            rotation: DQuat::from_rotation_x(-std::f64::consts::FRAC_PI_2),
            translation: DVec3::new(-80.0, -300.0, 40.0),
        };
        assert!(snap_tip(&outward, &volume, -500.0).is_none());
    }

    #[test]
    fn a_placed_cubes_section_is_its_square_on_the_plane() {
        // A 10 mm cube (12 triangles), turned 90 degrees about z and moved.
        let positions: Vec<[f32; 3]> = (0..8)
            .map(|k| {
                [
                    (k & 1) as f32 * 10.0,
                    ((k >> 1) & 1) as f32 * 10.0,
                    ((k >> 2) & 1) as f32 * 10.0,
                ]
            })
            .collect();
        let triangles = vec![
            [0, 1, 3],
            [0, 3, 2],
            [4, 6, 7],
            [4, 7, 5],
            [0, 4, 5],
            [0, 5, 1],
            [2, 3, 7],
            [2, 7, 6],
            [0, 2, 6],
            [0, 6, 4],
            [1, 5, 7],
            [1, 7, 3],
        ];
        let cube = Mesh {
            normals: vec![[0.0, 0.0, 1.0]; 8],
            positions,
            triangles,
        };
        let pose = Pose {
            rotation: DQuat::from_rotation_z(std::f64::consts::FRAC_PI_2),
            translation: DVec3::new(100.0, 0.0, -20.0),
        };
        // z = -15 in LPS is the model's z = 5: the square's perimeter, 40 mm.
        let cut = section(&cube, &pose, DVec3::new(0.0, 0.0, -15.0), DVec3::Z);
        let perimeter: f64 = cut.iter().map(|[p, q]| p.distance(*q)).sum();
        assert!((perimeter - 40.0).abs() < 1e-9, "{perimeter}");
        for p in cut.iter().flatten() {
            assert!((p.z + 15.0).abs() < 1e-9);
            assert!(
                (90.0 - 1e-9..=100.0 + 1e-9).contains(&p.x)
                    && (0.0 - 1e-9..=10.0 + 1e-9).contains(&p.y),
                "{p}"
            );
        }
        assert!(section(&cube, &pose, DVec3::new(0.0, 0.0, 5.0), DVec3::Z).is_empty());
    }
    use glam::DVec4;

    /// The rows applied to a point as a 4-vector, as a reader of the file would.
    fn apply_rows(rows: &[[f64; 4]; 4], p: DVec3) -> DVec3 {
        let v = DVec4::new(p.x, p.y, p.z, 1.0);
        DVec3::new(
            DVec4::from(rows[0]).dot(v),
            DVec4::from(rows[1]).dot(v),
            DVec4::from(rows[2]).dot(v),
        )
    }

    fn turned() -> Pose {
        Pose {
            rotation: DQuat::from_axis_angle(DVec3::new(1.0, 2.0, 3.0).normalize(), 0.7),
            translation: DVec3::new(10.0, -20.5, 33.25),
        }
    }

    #[test]
    fn a_pose_reads_back_from_its_json_and_its_rows_apply_as_the_pose() {
        let pose = turned();
        let p = DVec3::new(1.0, 2.0, 3.0);
        assert!((apply_rows(&pose.rows(), p) - pose.apply(p)).length() < 1e-12);
        let back = from_pose_json(&to_pose_json("screw", "screw.stl", &pose)).unwrap();
        let (mm, deg) = back.difference(&pose);
        assert!(mm < 1e-12 && deg < 1e-6, "{mm} {deg}");
        // The same placement written in RAS reads back as the LPS one.
        let ras = to_pose_json("s", "s.stl", &ras_flip(&pose)).replace("LPS", "RAS");
        let (mm, deg) = from_pose_json(&ras).unwrap().difference(&pose);
        assert!(mm < 1e-12 && deg < 1e-6, "{mm} {deg}");
    }

    #[test]
    fn matrices_that_are_not_rigid_are_refused() {
        let mut rows = turned().rows();
        rows[0][0] *= 2.0;
        assert!(matches!(Pose::from_rows(rows), Err(PoseError::NotRigid(_))));
        let mirror = [
            [-1.0, 0.0, 0.0, 0.0],
            [0.0, 1.0, 0.0, 0.0],
            [0.0, 0.0, 1.0, 0.0],
            [0.0, 0.0, 0.0, 1.0],
        ];
        assert!(matches!(
            Pose::from_rows(mirror),
            Err(PoseError::NotRigid(_))
        ));
        let mut projective = turned().rows();
        projective[3][0] = 0.1;
        assert_eq!(
            Pose::from_rows(projective),
            Err(PoseError::Projective([0.1, 0.0, 0.0, 1.0]))
        );
        assert_eq!(from_pose_json("{}"), Err(PoseError::NoMatrix));
    }

    #[test]
    fn the_itk_transform_is_the_inverse_of_the_pose_and_reads_back() {
        let pose = Pose {
            rotation: DQuat::from_rotation_z(std::f64::consts::FRAC_PI_2),
            translation: DVec3::new(5.0, 0.0, 0.0),
        };
        let text = to_itk_tfm(&pose);
        // Fixed to moving, the pose's inverse: the quarter turn back (rows 0 1 0, -1 0 0,
        // 0 0 1) and then (0, 5, 0), so the patient point (5, 1, 0), where the model's
        // (1, 0, 0) is placed, goes back to (1, 0, 0).
        let line = text
            .lines()
            .find(|l| l.starts_with("Parameters: "))
            .unwrap();
        let parameters: Vec<f64> = line[12..].split(' ').map(|n| n.parse().unwrap()).collect();
        let expected = [0.0, 1.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 5.0, 0.0];
        assert!(
            parameters
                .iter()
                .zip(expected)
                .all(|(p, e)| (p - e).abs() < 1e-12),
            "{text}"
        );
        assert!(text.starts_with("#Insight Transform File V1.0\n#Transform 0\n"));
        let back = from_itk_tfm(&text).unwrap();
        let (mm, deg) = back.difference(&pose);
        assert!(mm < 1e-12 && deg < 1e-6, "{mm} {deg}");
        let general = turned();
        let (mm, deg) = from_itk_tfm(&to_itk_tfm(&general))
            .unwrap()
            .difference(&general);
        assert!(mm < 1e-9 && deg < 1e-6, "{mm} {deg}");
    }

    #[test]
    fn an_itk_transform_about_a_centre_is_read_with_its_centre() {
        // A half turn about z centred on (10, 0, 0): T(x) = A (x - c) + c. The model origin,
        // where the pose (T's inverse, the same half turn) puts it: (20, 0, 0).
        let text = "#Insight Transform File V1.0\n#Transform 0\nTransform: AffineTransform_double_3_3\nParameters: -1 0 0 0 -1 0 0 0 1 0 0 0\nFixedParameters: 10 0 0\n";
        let pose = from_itk_tfm(text).unwrap();
        assert!((pose.apply(DVec3::ZERO) - DVec3::new(20.0, 0.0, 0.0)).length() < 1e-12);
        assert_eq!(
            from_itk_tfm(
                &text.replace("AffineTransform_double_3_3", "BSplineTransform_double_3_3")
            ),
            Err(PoseError::TransformType(
                "BSplineTransform_double_3_3".into()
            ))
        );
        assert_eq!(
            from_itk_tfm(&text.replace("0 0 1 0 0 0\n", "0 0 1 0 0\n")),
            Err(PoseError::Parameters("Parameters", 11, 12))
        );
        assert_eq!(from_itk_tfm("Transform: x"), Err(PoseError::NotItk));
    }

    #[test]
    fn a_carried_pose_moves_with_the_hand() {
        let pose = Pose::aligned(DVec3::ZERO, DVec3::Z).unwrap();
        let turn = DQuat::from_rotation_x(std::f64::consts::FRAC_PI_2);
        // Held at (0, 0, 20) (half-way up a 40 mm model), carried to (100, 0, 0) turning a
        // quarter about x: the tip, 20 mm along -z from the hand, turns to 20 mm along +y.
        let moved = pose.carried(
            DVec3::new(0.0, 0.0, 20.0),
            DVec3::new(100.0, 0.0, 0.0),
            turn,
        );
        let tip = moved.apply(DVec3::ZERO);
        assert!(
            (tip - DVec3::new(100.0, 20.0, 0.0)).length() < 1e-12,
            "{tip}"
        );
        let (mm, deg) = moved.difference(&pose);
        assert!((mm - tip.length()).abs() < 1e-12 && (deg - 90.0).abs() < 1e-9);
    }

    fn cube(centre: DVec3, half: f64) -> Mesh {
        let mut rings = vec![vec![centre - DVec3::Z * half]];
        for z in [-half, half] {
            rings.push(
                [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)]
                    .iter()
                    .map(|&(x, y)| centre + DVec3::new(x * half, y * half, z))
                    .collect(),
            );
        }
        rings.push(vec![centre + DVec3::Z * half]);
        surface_of_rings(&rings)
    }

    #[test]
    fn surfaces_apart_report_the_gap_edge_to_edge_and_crossing_surfaces_zero() {
        let a = cube(DVec3::ZERO, 5.0);
        // Face to face, 3 mm apart.
        let b = cube(DVec3::new(13.0, 0.0, 0.0), 5.0);
        let gap = surface_approach(&a, &b).unwrap();
        assert!((gap.distance_mm - 3.0).abs() < 1e-9, "{gap:?}");
        assert!((gap.on_a.x - 5.0).abs() < 1e-9 && (gap.on_b.x - 8.0).abs() < 1e-9);
        // Corner to corner along the diagonal: between two vertices only the edges meet.
        let c = cube(DVec3::splat(14.0), 5.0);
        let corner = surface_approach(&a, &c).unwrap();
        assert!(
            (corner.distance_mm - (4.0f64 * 4.0 * 3.0).sqrt()).abs() < 1e-9,
            "{corner:?}"
        );
        // Far apart: found after the reach has grown.
        let far = surface_approach(&a, &cube(DVec3::new(0.0, 0.0, 110.0), 5.0)).unwrap();
        assert!((far.distance_mm - 100.0).abs() < 1e-9, "{far:?}");
        let crossing = surface_approach(&a, &cube(DVec3::new(8.0, 1.0, 2.0), 5.0)).unwrap();
        assert_eq!(crossing.distance_mm, 0.0);
    }

    #[test]
    fn the_screw_is_a_closed_outward_surface_of_the_size_asked() {
        let screw = screw(4.5, 40.0);
        let topology = medxr_mesh::measure::topology(&screw);
        assert!(topology.is_closed_manifold(), "{topology:?}");
        let points: Vec<DVec3> = screw
            .positions
            .iter()
            .map(|p| DVec3::from(p.map(f64::from)))
            .collect();
        let (lo, hi) = bounds(points.iter().copied()).unwrap();
        // 40 mm to under the head, a head of 0.78 x 4.5 = 3.51 mm, 1.78 x 4.5 = 8.01 mm across.
        assert!(
            lo.z.abs() < 1e-6 && (hi.z - 43.51).abs() < 1e-4,
            "{lo} {hi}"
        );
        assert!((hi.x - 4.005).abs() < 1e-4, "{hi}");
        // The shank's thread crests reach 2.25 mm from the axis, its roots 1.5 mm.
        let shank: Vec<f64> = points
            .iter()
            .filter(|p| p.z > 10.0 && p.z < 39.0)
            .map(|p| p.truncate().length())
            .collect();
        let (least, most) = shank
            .iter()
            .fold((f64::INFINITY, 0.0f64), |(l, m), &r| (l.min(r), m.max(r)));
        assert!((least - 1.5).abs() < 1e-4 && (most - 2.25).abs() < 1e-4);
        // Its volume lies between the core's and the crest's cylinders, plus the head.
        let volume = medxr_mesh::measure::enclosed_volume(&screw);
        let head = std::f64::consts::PI * 4.005f64.powi(2) * 3.51;
        let cylinder = |r: f64| std::f64::consts::PI * r * r * 40.0;
        assert!(volume > cylinder(1.5) * 0.9 + head && volume < cylinder(2.25) + head);
    }

    #[test]
    fn the_voxels_inside_a_placed_model_are_counted_per_label() {
        let geometry = Geometry::axis_aligned([20, 20, 20], DVec3::ONE, DVec3::ZERO).unwrap();
        // Label 1 below z = 10, 2 above.
        let labels: Vec<u8> = (0..8000)
            .map(|n| if n / 400 < 10 { 1 } else { 2 })
            .collect();
        // A 4 mm cube about (10, 10, 9.5): voxel centres 8..=11 in x and y, 8..=11 in z.
        let counts = occupied_voxels(&cube(DVec3::new(9.5, 9.5, 9.5), 2.0), &labels, &geometry);
        assert_eq!(counts.get(&1), Some(&32));
        assert_eq!(counts.get(&2), Some(&32));
    }
}
