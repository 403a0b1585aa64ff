//! Patient geometry of a voxel grid: the one place where voxel indices, patient LPS millimetres and
//! Bevy world metres meet.

use glam::{DMat3, DVec3};

/// Where a voxel grid sits in the patient, exactly as SimpleITK reports it.
///
/// Voxel index (i, j, k) maps to LPS millimetres by `origin + direction · diag(spacing) · (i, j, k)`;
/// `origin` is the centre of voxel (0, 0, 0) and the columns of `direction` are the unit i/j/k axes.
#[derive(Clone, Debug, PartialEq)]
pub struct Geometry {
    pub size: [usize; 3],
    pub spacing: DVec3,
    pub origin: DVec3,
    pub direction: DMat3,
}

/// Reasons a geometry cannot describe a real grid.
#[derive(Clone, Debug, PartialEq)]
pub enum GeometryError {
    EmptySize([usize; 3]),
    BadSpacing(DVec3),
    BadDirection(DMat3),
}

impl std::fmt::Display for GeometryError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::EmptySize(s) => write!(f, "grid size {}x{}x{} has no voxels", s[0], s[1], s[2]),
            Self::BadSpacing(s) => {
                write!(
                    f,
                    "voxel spacing ({}, {}, {}) mm must be finite and positive",
                    s.x, s.y, s.z
                )
            }
            Self::BadDirection(d) => {
                write!(
                    f,
                    "direction cosines {:?} are not an orthonormal basis",
                    d.to_cols_array()
                )
            }
        }
    }
}

impl std::error::Error for GeometryError {}

/// How far from orthonormal a direction matrix may be: DICOM stores cosines as decimal strings,
/// typically with 6 significant digits.
const DIRECTION_TOLERANCE: f64 = 1e-4;

impl Geometry {
    pub fn new(
        size: [usize; 3],
        spacing: DVec3,
        origin: DVec3,
        direction: DMat3,
    ) -> Result<Self, GeometryError> {
        if size.contains(&0) {
            return Err(GeometryError::EmptySize(size));
        }
        if !(spacing.is_finite() && spacing.min_element() > 0.0) {
            return Err(GeometryError::BadSpacing(spacing));
        }
        let gram = direction.transpose() * direction;
        let orthonormal = (gram - DMat3::IDENTITY)
            .to_cols_array()
            .iter()
            .all(|e| e.abs() < DIRECTION_TOLERANCE);
        if !(direction.is_finite() && orthonormal) {
            return Err(GeometryError::BadDirection(direction));
        }
        Ok(Self {
            size,
            spacing,
            origin,
            direction,
        })
    }

    /// An axis-aligned grid (identity direction).
    pub fn axis_aligned(
        size: [usize; 3],
        spacing: DVec3,
        origin: DVec3,
    ) -> Result<Self, GeometryError> {
        Self::new(size, spacing, origin, DMat3::IDENTITY)
    }

    pub fn voxel_count(&self) -> usize {
        self.size.iter().product()
    }

    /// Linear index of voxel (i, j, k), i fastest (the order every supported format stores).
    pub fn linear_index(&self, i: usize, j: usize, k: usize) -> usize {
        i + self.size[0] * (j + self.size[1] * k)
    }

    /// Matrix taking continuous index offsets to LPS millimetre offsets.
    pub fn index_to_physical_matrix(&self) -> DMat3 {
        self.direction * DMat3::from_diagonal(self.spacing)
    }

    /// LPS position (mm) of a continuous index.
    pub fn index_to_lps(&self, index: DVec3) -> DVec3 {
        self.origin + self.index_to_physical_matrix() * index
    }

    /// Continuous index of an LPS position (mm); the inverse of [`Self::index_to_lps`].
    pub fn lps_to_index(&self, lps: DVec3) -> DVec3 {
        // direction is orthonormal, so its inverse is its transpose.
        (self.direction.transpose() * (lps - self.origin)) / self.spacing
    }

    /// LPS position of the grid's centre (mid-point of the first and last voxel centres).
    pub fn center_lps(&self) -> DVec3 {
        self.index_to_lps(self.max_index() * 0.5)
    }

    /// The grid grown by one voxel on every side, with the same spacing and axes: room for a
    /// layer of padding around the volume.
    pub fn grown_by_one(&self) -> Geometry {
        let [nx, ny, nz] = self.size;
        Geometry::new(
            [nx + 2, ny + 2, nz + 2],
            self.spacing,
            self.index_to_lps(DVec3::splat(-1.0)),
            self.direction,
        )
        .expect("a valid grid one voxel larger is valid")
    }

    /// Continuous index of the last voxel centre.
    pub fn max_index(&self) -> DVec3 {
        DVec3::new(
            (self.size[0] - 1) as f64,
            (self.size[1] - 1) as f64,
            (self.size[2] - 1) as f64,
        )
    }

    /// The voxel whose centre is nearest an LPS point (mm); `None` outside the grid.
    pub fn nearest_voxel(&self, lps: DVec3) -> Option<[usize; 3]> {
        let index = self.lps_to_index(lps).round();
        (index.cmpge(DVec3::ZERO).all() && index.cmple(self.max_index()).all())
            .then(|| index.to_array().map(|v| v as usize))
    }

    /// The index ranges (i, j, k) of the voxels whose centres may lie in the LPS axis box
    /// `lo..=hi`, rounded outward and kept to the grid; `None` when the box misses the grid.
    pub fn index_ranges_of_box(
        &self,
        lo: DVec3,
        hi: DVec3,
    ) -> Option<[std::ops::RangeInclusive<usize>; 3]> {
        let (mut first, mut last) = (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY));
        for corner in 0..8 {
            let pick = |bit: usize, a: f64, b: f64| if corner >> bit & 1 == 1 { b } else { a };
            let index = self.lps_to_index(DVec3::new(
                pick(0, lo.x, hi.x),
                pick(1, lo.y, hi.y),
                pick(2, lo.z, hi.z),
            ));
            first = first.min(index);
            last = last.max(index);
        }
        let first = first.floor().max(DVec3::ZERO);
        let last = last.ceil().min(self.max_index());
        first
            .cmple(last)
            .all()
            .then(|| std::array::from_fn(|a| first[a] as usize..=last[a] as usize))
    }

    /// The eight corners of the box spanned by the voxel centres, in LPS mm; corner `n` takes
    /// index bit 0 of `n` for i, bit 1 for j and bit 2 for k.
    pub fn corners_lps(&self) -> [DVec3; 8] {
        let max = self.max_index();
        std::array::from_fn(|n| {
            let pick = |bit: usize, m: f64| if n >> bit & 1 == 1 { m } else { 0.0 };
            self.index_to_lps(DVec3::new(pick(0, max.x), pick(1, max.y), pick(2, max.z)))
        })
    }

    /// Axis-aligned LPS bounds (min, max) of the voxel-centre box.
    pub fn bounds_lps(&self) -> (DVec3, DVec3) {
        let corners = self.corners_lps();
        let min = corners.iter().copied().fold(DVec3::INFINITY, DVec3::min);
        let max = corners
            .iter()
            .copied()
            .fold(DVec3::NEG_INFINITY, DVec3::max);
        (min, max)
    }
}

/// The parameters `t` in `[0, t_max]` where `origin + t * direction` is inside the axis-aligned
/// box `[lo, hi]` (slabs), or `None` when the ray misses it.
pub fn ray_box(
    origin: DVec3,
    direction: DVec3,
    lo: DVec3,
    hi: DVec3,
    t_max: f64,
) -> Option<(f64, f64)> {
    let (mut t0, mut t1) = (0.0f64, t_max);
    for axis in 0..3 {
        let (o, d) = (origin[axis], direction[axis]);
        if d.abs() < 1e-12 {
            if o < lo[axis] || o > hi[axis] {
                return None;
            }
            continue;
        }
        let (a, b) = ((lo[axis] - o) / d, (hi[axis] - o) / d);
        t0 = t0.max(a.min(b));
        t1 = t1.min(a.max(b));
    }
    (t1 > t0).then_some((t0, t1))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: DVec3, b: DVec3) -> bool {
        (a - b).abs().max_element() < 1e-9
    }

    #[test]
    fn axis_aligned_index_to_lps_adds_scaled_index_to_origin() {
        let g = Geometry::axis_aligned(
            [10, 20, 30],
            DVec3::new(0.5, 0.75, 2.5),
            DVec3::new(-10.0, 5.0, 100.0),
        )
        .unwrap();
        // (-10 + 2*0.5, 5 + 4*0.75, 100 + 6*2.5)
        assert!(close(
            g.index_to_lps(DVec3::new(2.0, 4.0, 6.0)),
            DVec3::new(-9.0, 8.0, 115.0)
        ));
        assert!(close(
            g.lps_to_index(DVec3::new(-9.0, 8.0, 115.0)),
            DVec3::new(2.0, 4.0, 6.0)
        ));
    }

    #[test]
    fn oblique_direction_rotates_the_scaled_index() {
        // i axis along (L+P)/√2, j along (-L+P)/√2, k along S: a 45° rotation about S.
        let h = std::f64::consts::FRAC_1_SQRT_2;
        let dir = DMat3::from_cols(DVec3::new(h, h, 0.0), DVec3::new(-h, h, 0.0), DVec3::Z);
        let g = Geometry::new(
            [4, 4, 4],
            DVec3::new(2.0, 1.0, 3.0),
            DVec3::new(1.0, 2.0, 3.0),
            dir,
        )
        .unwrap();
        // index (1, 2, 1): 1*2mm along i, 2*1mm along j, 1*3mm along k.
        // x = 1 + 2h - 2h = 1, y = 2 + 2h + 2h = 2 + 2√2, z = 3 + 3 = 6.
        let p = g.index_to_lps(DVec3::new(1.0, 2.0, 1.0));
        assert!(
            close(
                p,
                DVec3::new(1.0, 2.0 + 2.0 * std::f64::consts::SQRT_2, 6.0)
            ),
            "{p}"
        );
        assert!(close(g.lps_to_index(p), DVec3::new(1.0, 2.0, 1.0)));
    }

    #[test]
    fn bounds_cover_all_corners_of_an_oblique_grid() {
        let h = std::f64::consts::FRAC_1_SQRT_2;
        let dir = DMat3::from_cols(DVec3::new(h, h, 0.0), DVec3::new(-h, h, 0.0), DVec3::Z);
        let g = Geometry::new([11, 11, 2], DVec3::ONE, DVec3::ZERO, dir).unwrap();
        let (min, max) = g.bounds_lps();
        // Corners (0,0), (10h,10h), (-10h,10h), (0, 20h) in x/y.
        assert!(close(min, DVec3::new(-10.0 * h, 0.0, 0.0)), "{min}");
        assert!(close(max, DVec3::new(10.0 * h, 20.0 * h, 1.0)), "{max}");
        assert!(close(g.center_lps(), DVec3::new(0.0, 10.0 * h, 0.5)));
    }

    #[test]
    fn invalid_geometries_are_refused_with_reasons() {
        let e = Geometry::axis_aligned([0, 4, 4], DVec3::ONE, DVec3::ZERO).unwrap_err();
        assert_eq!(e.to_string(), "grid size 0x4x4 has no voxels");
        let e =
            Geometry::axis_aligned([4, 4, 4], DVec3::new(1.0, 0.0, 1.0), DVec3::ZERO).unwrap_err();
        assert!(e.to_string().contains("must be finite and positive"));
        let skew = DMat3::from_cols(DVec3::X, DVec3::new(1.0, 1.0, 0.0), DVec3::Z);
        let e = Geometry::new([4, 4, 4], DVec3::ONE, DVec3::ZERO, skew).unwrap_err();
        assert!(e.to_string().contains("not an orthonormal basis"));
    }
}
