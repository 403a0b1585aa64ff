//! Beam geometry per IEC 61217: gantry, collimator and couch angles turn the beam-limiting-device
//! frame into patient LPS millimetres, and jaws plus MLC leaves give the field aperture.

use glam::{DMat3, DVec2, DVec3};
use medxr_volume::rt::{Beam, ControlPoint};

/// How the patient lies on the couch (DICOM Patient Position); decides how the couch's frame maps
/// to the patient's LPS axes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PatientPosition {
    HeadFirstSupine,
    HeadFirstProne,
    FeetFirstSupine,
    FeetFirstProne,
}

/// A beam that cannot be placed as the plan or the command line gives it.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum BeamError {
    #[error("patient position {0:?} is not supported (HFS, HFP, FFS and FFP are)")]
    Position(String),
    #[error(
        "the MLC has {positions} leaf positions but {boundaries} leaf boundaries (expected one more than the {} pairs)",
        positions / 2
    )]
    Leaves { positions: usize, boundaries: usize },
    #[error("beam {beam} has {count} control points; there is no control point {index}")]
    NoControlPoint {
        beam: i64,
        count: usize,
        index: usize,
    },
    #[error("beam {beam} gives no isocentre at control point {index}")]
    NoIsocentre { beam: i64, index: usize },
    #[error("the plan has no beams")]
    NoBeams,
}

medxr_volume::error_messages!(BeamError);

impl PatientPosition {
    pub fn from_dicom(code: &str) -> Result<Self, BeamError> {
        match code.trim() {
            "HFS" => Ok(Self::HeadFirstSupine),
            "HFP" => Ok(Self::HeadFirstProne),
            "FFS" => Ok(Self::FeetFirstSupine),
            "FFP" => Ok(Self::FeetFirstProne),
            other => Err(BeamError::Position(other.to_string())),
        }
    }

    /// Columns: the LPS directions of the patient-support axes Xs, Ys, Zs.
    fn support_to_lps(self) -> DMat3 {
        let (l, p, s) = (DVec3::X, DVec3::Y, DVec3::Z);
        // Supine head first: Xs is the patient's left, Ys superior (towards the gantry), Zs anterior.
        let [x, y, z] = match self {
            Self::HeadFirstSupine => [l, s, -p],
            Self::HeadFirstProne => [-l, s, p],
            Self::FeetFirstSupine => [-l, -s, -p],
            Self::FeetFirstProne => [l, -s, p],
        };
        DMat3::from_cols(x, y, z)
    }
}

/// Where a beam is: angles in degrees (IEC 61217), isocentre in LPS mm, source-axis distance in mm.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BeamPose {
    pub gantry: f64,
    pub collimator: f64,
    pub couch: f64,
    pub isocenter: DVec3,
    pub sad: f64,
    pub patient_position: PatientPosition,
}

/// The beam-limiting-device frame in LPS: `x` and `y` are the jaws' X and Y directions, `towards_source`
/// points from the isocentre to the source (IEC Zb).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BeamFrame {
    pub source: DVec3,
    pub isocenter: DVec3,
    pub x: DVec3,
    pub y: DVec3,
    pub towards_source: DVec3,
    pub sad: f64,
}

impl BeamPose {
    /// A head-first supine patient's beam at the usual 1000 mm source-axis distance.
    pub fn head_first_supine(gantry: f64, collimator: f64, couch: f64, isocenter: DVec3) -> Self {
        Self {
            gantry,
            collimator,
            couch,
            isocenter,
            sad: 1000.0,
            patient_position: PatientPosition::HeadFirstSupine,
        }
    }

    /// The gantry angle (degrees, 0 to 360) that puts the source most nearly in `direction`
    /// (LPS) from the isocentre, collimator and couch as they are: how a hand turns the gantry.
    pub fn gantry_towards(&self, direction: DVec3) -> f64 {
        best_angle(
            |gantry| Self { gantry, ..*self }.frame().towards_source,
            direction,
        )
    }

    /// The gantry's rotation axis in LPS (IEC fixed Y: from the isocentre towards the gantry).
    pub fn gantry_axis(&self) -> DVec3 {
        (self.to_lps() * DVec3::Y).normalize()
    }

    /// The couch angle (degrees, 0 to 360) that turns the gantry axis most nearly towards
    /// `direction` (LPS): how a hand turns the couch under the patient.
    pub fn couch_towards(&self, direction: DVec3) -> f64 {
        best_angle(|couch| Self { couch, ..*self }.gantry_axis(), direction)
    }

    /// Fixed-frame (IEC) vectors to patient LPS, through the couch's turn.
    fn to_lps(self) -> DMat3 {
        let t = self.couch.to_radians();
        // Couch: the patient support turns about Zf; a fixed-frame vector seen in the support frame.
        let (xs, ys) = (
            DVec3::new(t.cos(), t.sin(), 0.0),
            DVec3::new(-t.sin(), t.cos(), 0.0),
        );
        let fixed_to_support = DMat3::from_cols(xs, ys, DVec3::Z).transpose();
        self.patient_position.support_to_lps() * fixed_to_support
    }

    pub fn frame(&self) -> BeamFrame {
        let (g, c) = (self.gantry.to_radians(), self.collimator.to_radians());
        // Gantry frame in the fixed frame: rotation about Yf (the source moves from +Zf towards +Xf).
        let zg = DVec3::new(g.sin(), 0.0, g.cos());
        let xg = DVec3::new(g.cos(), 0.0, -g.sin());
        let yg = DVec3::Y;
        // Collimator: rotation about Zg, counter-clockwise seen from the source.
        let xb = xg * c.cos() + yg * c.sin();
        let yb = -xg * c.sin() + yg * c.cos();
        let to_lps = self.to_lps();
        let towards_source = (to_lps * zg).normalize();
        BeamFrame {
            source: self.isocenter + towards_source * self.sad,
            isocenter: self.isocenter,
            x: (to_lps * xb).normalize(),
            y: (to_lps * yb).normalize(),
            towards_source,
            sad: self.sad,
        }
    }
}

/// The angle (degrees, 0 to 360, to 0.01) at which `along(angle)` points most nearly towards
/// `direction`: a whole turn in 1 degree steps, then finer steps around the best.
fn best_angle(along: impl Fn(f64) -> DVec3, direction: DVec3) -> f64 {
    let target = direction.normalize_or_zero();
    let score = |a: f64| along(a).dot(target);
    let mut best = (0..360)
        .map(f64::from)
        .max_by(|a, b| score(*a).total_cmp(&score(*b)))
        .expect("360 angles");
    for step in [0.1, 0.01] {
        best = (-10..=10)
            .map(|k| best + k as f64 * step)
            .max_by(|a, b| score(*a).total_cmp(&score(*b)))
            .expect("21 angles");
    }
    best.rem_euclid(360.0)
}

impl BeamFrame {
    /// The LPS point of beam coordinates (x, y) on the isocentre plane.
    pub fn at_isocenter_plane(&self, p: DVec2) -> DVec3 {
        self.isocenter + self.x * p.x + self.y * p.y
    }

    /// Where the ray from the source through LPS point `p` crosses the isocentre plane, in beam
    /// coordinates; `None` for points at or behind the source.
    pub fn project_to_isocenter_plane(&self, p: DVec3) -> Option<DVec2> {
        let d = p - self.source;
        let along = -d.dot(self.towards_source);
        if along <= 1e-9 {
            return None;
        }
        let scale = self.sad / along;
        Some(DVec2::new(d.dot(self.x), d.dot(self.y)) * scale)
    }
}

/// The field opening at the isocentre plane: rectangles in beam coordinates (mm), one per open MLC
/// leaf pair (clipped by the jaws), or the jaw rectangle alone.
#[derive(Clone, Debug, PartialEq)]
pub struct Aperture {
    pub rects: Vec<[DVec2; 2]>,
}

/// A field larger than any linac's when the plan gives no jaws.
const OPEN_FIELD_HALF_MM: f64 = 200.0;

impl Aperture {
    pub fn from_control_point(
        cp: &ControlPoint,
        leaf_boundaries: &[f64],
    ) -> Result<Self, BeamError> {
        let [x1, x2] = cp
            .jaws_x
            .unwrap_or([-OPEN_FIELD_HALF_MM, OPEN_FIELD_HALF_MM]);
        let [y1, y2] = cp
            .jaws_y
            .unwrap_or([-OPEN_FIELD_HALF_MM, OPEN_FIELD_HALF_MM]);
        let jaws = [DVec2::new(x1, y1), DVec2::new(x2, y2)];
        let Some(leaves) = &cp.mlc else {
            return Ok(Self { rects: vec![jaws] });
        };
        let pairs = leaves.len() / 2;
        if leaves.len() % 2 != 0 || leaf_boundaries.len() != pairs + 1 {
            return Err(BeamError::Leaves {
                positions: leaves.len(),
                boundaries: leaf_boundaries.len(),
            });
        }
        let rects = (0..pairs)
            .filter_map(|n| {
                let lo = DVec2::new(leaves[n].max(x1), leaf_boundaries[n].max(y1));
                let hi = DVec2::new(leaves[pairs + n].min(x2), leaf_boundaries[n + 1].min(y2));
                (hi.x > lo.x && hi.y > lo.y).then_some([lo, hi])
            })
            .collect();
        Ok(Self { rects })
    }

    pub fn area_mm2(&self) -> f64 {
        self.rects
            .iter()
            .map(|[lo, hi]| (hi.x - lo.x) * (hi.y - lo.y))
            .sum()
    }

    pub fn contains(&self, p: DVec2) -> bool {
        self.rects
            .iter()
            .any(|[lo, hi]| p.x >= lo.x && p.x <= hi.x && p.y >= lo.y && p.y <= hi.y)
    }

    /// The aperture's outline: closed loops of points at most `step` mm apart (the union of the
    /// leaf rectangles, traced along the cell boundaries of their shared grid).
    pub fn outline(&self, step: f64) -> Vec<Vec<DVec2>> {
        let mut xs: Vec<f64> = self.rects.iter().flat_map(|[a, b]| [a.x, b.x]).collect();
        let mut ys: Vec<f64> = self.rects.iter().flat_map(|[a, b]| [a.y, b.y]).collect();
        for v in [&mut xs, &mut ys] {
            v.sort_by(f64::total_cmp);
            v.dedup();
        }
        if xs.len() < 2 || ys.len() < 2 {
            return Vec::new();
        }
        let (nx, ny) = (xs.len() - 1, ys.len() - 1);
        let open = |i: isize, j: isize| {
            i >= 0
                && j >= 0
                && (i as usize) < nx
                && (j as usize) < ny
                && self.contains(DVec2::new(
                    0.5 * (xs[i as usize] + xs[i as usize + 1]),
                    0.5 * (ys[j as usize] + ys[j as usize + 1]),
                ))
        };
        // Directed boundary edges between grid corners, the open cell on their left.
        let mut next = std::collections::HashMap::new();
        for j in 0..ny as isize {
            for i in 0..nx as isize {
                if !open(i, j) {
                    continue;
                }
                let (a, b, c, d) = ((i, j), (i + 1, j), (i + 1, j + 1), (i, j + 1));
                if !open(i, j - 1) {
                    next.insert(a, b);
                }
                if !open(i + 1, j) {
                    next.insert(b, c);
                }
                if !open(i, j + 1) {
                    next.insert(c, d);
                }
                if !open(i - 1, j) {
                    next.insert(d, a);
                }
            }
        }
        let corner = |(i, j): (isize, isize)| DVec2::new(xs[i as usize], ys[j as usize]);
        let mut loops = Vec::new();
        while let Some(&start) = next.keys().min() {
            let mut points = Vec::new();
            let mut at = start;
            while let Some(to) = next.remove(&at) {
                let (a, b) = (corner(at), corner(to));
                let pieces = ((b - a).length() / step).ceil().max(1.0) as usize;
                points.extend((0..pieces).map(|n| a.lerp(b, n as f64 / pieces as f64)));
                at = to;
            }
            loops.push(points);
        }
        loops
    }
}

/// The pose and aperture of `beam` at control point `index`.
pub fn beam_at(
    beam: &Beam,
    index: usize,
    patient_position: PatientPosition,
) -> Result<(BeamPose, Aperture), BeamError> {
    let cp = beam
        .control_points
        .get(index)
        .ok_or(BeamError::NoControlPoint {
            beam: beam.number,
            count: beam.control_points.len(),
            index,
        })?;
    let isocenter = cp.isocenter.ok_or(BeamError::NoIsocentre {
        beam: beam.number,
        index,
    })?;
    let pose = BeamPose {
        gantry: cp.gantry_angle,
        collimator: cp.collimator_angle,
        couch: cp.couch_angle,
        isocenter,
        sad: beam.source_axis_distance.unwrap_or(1000.0),
        patient_position,
    };
    Ok((
        pose,
        Aperture::from_control_point(cp, &beam.leaf_boundaries)?,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pose(gantry: f64, collimator: f64, couch: f64) -> BeamPose {
        BeamPose::head_first_supine(gantry, collimator, couch, DVec3::new(10.0, 20.0, 30.0))
    }

    fn close(a: DVec3, b: DVec3) {
        assert!((a - b).length() < 1e-9, "{a} != {b}");
    }

    #[test]
    fn a_hand_direction_turns_the_gantry_and_the_couch_to_it() {
        for (gantry, couch) in [(0.0, 0.0), (37.5, 0.0), (212.25, 15.0), (300.0, 270.0)] {
            let wanted = pose(gantry, 10.0, couch);
            let start = pose(0.0, 10.0, couch);
            let found = start.gantry_towards(wanted.frame().towards_source * 3.0);
            assert!((found - gantry).abs() < 0.011, "{gantry}: {found}");
            let found = pose(gantry, 10.0, 0.0).couch_towards(wanted.gantry_axis());
            assert!((found - couch).abs() < 0.011, "{couch}: {found}");
        }
        // Gantry 90 for a supine patient: the source on the patient's left (LPS +x).
        let g = pose(0.0, 0.0, 0.0).gantry_towards(DVec3::new(1.0, 0.0, 0.0));
        assert!((g - 90.0).abs() < 0.011, "{g}");
    }

    #[test]
    fn iec_angles_place_the_source_where_a_therapist_expects_for_a_supine_patient() {
        let iso = DVec3::new(10.0, 20.0, 30.0);
        // Gantry 0: from above, i.e. anterior (LPS -y). Jaw X towards the patient's left, Y superior.
        let f = pose(0.0, 0.0, 0.0).frame();
        close(f.source, iso - DVec3::Y * 1000.0);
        close(f.x, DVec3::X);
        close(f.y, DVec3::Z);
        // Gantry 90: from the patient's left; 270 from the right; 180 from posterior.
        close(pose(90.0, 0.0, 0.0).frame().towards_source, DVec3::X);
        close(pose(270.0, 0.0, 0.0).frame().towards_source, -DVec3::X);
        close(pose(180.0, 0.0, 0.0).frame().towards_source, DVec3::Y);
        // Collimator 90: jaw X turns to superior... counter-clockwise seen from the source.
        let c = pose(0.0, 90.0, 0.0).frame();
        close(c.x, DVec3::Z);
        close(c.y, -DVec3::X);
        // Couch 90 turns the patient under a lateral beam so it enters from the feet... or head.
        let t = pose(90.0, 0.0, 90.0).frame();
        close(t.towards_source, -DVec3::Z);
        // Prone: gantry 0 now looks at the patient's back.
        let prone = BeamPose {
            patient_position: PatientPosition::HeadFirstProne,
            ..pose(0.0, 0.0, 0.0)
        };
        close(prone.frame().towards_source, DVec3::Y);
    }

    #[test]
    fn points_project_through_the_source_onto_the_isocentre_plane() {
        let f = pose(30.0, 15.0, 10.0).frame();
        let on_plane = f.at_isocenter_plane(DVec2::new(12.0, -7.0));
        let deeper = f.source + (on_plane - f.source) * 1.3;
        let back = f.project_to_isocenter_plane(deeper).unwrap();
        assert!((back - DVec2::new(12.0, -7.0)).length() < 1e-9);
        assert!(
            f.project_to_isocenter_plane(f.source + f.towards_source)
                .is_none()
        );
    }

    #[test]
    fn mlc_leaves_and_jaws_shape_the_aperture_and_its_outline() {
        let cp = ControlPoint {
            index: 0,
            gantry_angle: 0.0,
            collimator_angle: 0.0,
            couch_angle: 0.0,
            isocenter: Some(DVec3::ZERO),
            jaws_x: Some([-30.0, 30.0]),
            jaws_y: Some([-15.0, 20.0]),
            // Three 10 mm pairs from -15 to 15; the middle pair is shut.
            mlc: Some(vec![-50.0, 0.0, -10.0, 40.0, 0.0, 20.0]),
            source_to_surface_distance: None,
        };
        let a = Aperture::from_control_point(&cp, &[-15.0, -5.0, 5.0, 15.0]).unwrap();
        // Pair 0: x -30..30 (jaw-clipped), pair 2: x -10..20; y clipped to the jaws where they bite.
        assert_eq!(a.area_mm2(), 60.0 * 10.0 + 30.0 * 10.0);
        assert!(a.contains(DVec2::new(25.0, -10.0)));
        assert!(!a.contains(DVec2::new(0.0, 0.0)), "the shut pair");
        let loops = a.outline(5.0);
        assert_eq!(loops.len(), 2, "two separate openings");
        let perimeter: f64 = loops
            .iter()
            .map(|l| {
                (0..l.len())
                    .map(|n| l[n].distance(l[(n + 1) % l.len()]))
                    .sum::<f64>()
            })
            .sum();
        assert!((perimeter - (2.0 * 70.0 + 2.0 * 40.0)).abs() < 1e-9);
        let bad = Aperture::from_control_point(&cp, &[0.0, 1.0]).unwrap_err();
        assert!(
            bad.to_string()
                .contains("6 leaf positions but 2 leaf boundaries"),
            "{bad}"
        );
    }
}
