//! Virtual resection and drilling: a burr (a sphere of a chosen radius) moved along a stroke, or a
//! blade (a thin rectangle reaching into the tissue from its tip) swept by the hand, removes what
//! it sweeps from the volume's grid. Each voxel is sampled at 4 x 4 x 4 points, so the
//! removed volume is measured to a fraction of a voxel (what a coarse CT's whole voxels would
//! miss by 10 % for a 5 mm burr), and a voxel counts as removed for display once more than half
//! of it is. Voxels of a protected structure stay and are reported as contact. Each stroke is
//! undone and redone whole, and the removed volume is reported in ml per structure.

use glam::{DMat3, DQuat, DVec3};
use medxr_volume::Geometry;
use std::collections::HashMap;

/// Samples per voxel edge; a voxel's 64 samples are the bits of a `u64`.
const SAMPLES: usize = 4;
const ALL_SAMPLES: u32 = (SAMPLES * SAMPLES * SAMPLES) as u32;

/// What one stroke did.
#[derive(Clone, Debug, PartialEq)]
pub struct StrokeReport {
    /// Voxels this stroke took past half removed, and the volume it removed (what earlier
    /// strokes had removed not counted again).
    pub removed_voxels: usize,
    pub removed_ml: f64,
    /// Protected voxels the burr reached and left in place.
    pub protected_contact: usize,
    /// The index box (i, j, k) of the voxels the stroke took past half removed: what a renderer
    /// of the volume uploads again. None when no voxel changed.
    pub changed: Option<IndexBox>,
}

/// Inclusive index ranges along i, j and k.
pub type IndexBox = [std::ops::RangeInclusive<usize>; 3];

/// Why a stroke cannot be made as given.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ResectError {
    #[error("the burr radius {0} mm must be finite and positive")]
    Radius(f64),
    #[error("a stroke needs at least one point")]
    NoPoints,
    #[error("stroke point {0} is not finite")]
    NotFinite(usize),
    #[error("the protected mask has {got} voxels; the grid has {expected}")]
    ProtectedSize { got: usize, expected: usize },
    #[error("the blade's depth, width and thickness ({0:?} mm) must be finite and positive")]
    BladeSize([f64; 3]),
    #[error("the blade's pose is not finite, or its directions are not perpendicular unit vectors")]
    BladePose,
}

/// Where a blade is, in LPS mm: its tip, the direction it reaches into the tissue from there
/// (`along`) and the direction its edge runs (`across`); both unit vectors, perpendicular.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BladePose {
    pub tip: DVec3,
    pub along: DVec3,
    pub across: DVec3,
}

impl BladePose {
    fn is_valid(&self) -> bool {
        let unit = |v: DVec3| (v.length() - 1.0).abs() < 1e-6;
        self.tip.is_finite()
            && unit(self.along)
            && unit(self.across)
            && self.along.dot(self.across).abs() < 1e-6
    }

    /// The pose's frame: along, across and their normal as the columns of a rotation.
    fn rotation(&self) -> DQuat {
        DQuat::from_mat3(&DMat3::from_cols(
            self.along,
            self.across,
            self.along.cross(self.across),
        ))
    }

    /// The pose a fraction `t` of the way from `self` to `to` (tip straight, turn shortest).
    fn towards(&self, to: &Self, t: f64) -> Self {
        let turn = self.rotation().slerp(to.rotation(), t);
        Self {
            tip: self.tip.lerp(to.tip, t),
            along: turn * DVec3::X,
            across: turn * DVec3::Y,
        }
    }
}

/// A blade's size in mm: how far it reaches from the tip, how wide its edge is, and how thick it
/// is (the width of the cut it leaves).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Blade {
    pub depth_mm: f64,
    pub width_mm: f64,
    pub thickness_mm: f64,
}

impl Blade {
    /// A scalpel-like blade: 15 mm deep, a 10 mm edge, 1 mm thick.
    pub const DEFAULT: Self = Self {
        depth_mm: 15.0,
        width_mm: 10.0,
        thickness_mm: 1.0,
    };

    /// The signed distance (mm, negative inside) from `p` to the blade at `pose`: a box from the
    /// tip to `depth_mm` along, `width_mm` across, centred on the tip across and through.
    fn distance(&self, pose: &BladePose, p: DVec3) -> f64 {
        let d = p - pose.tip;
        let normal = pose.along.cross(pose.across);
        let half = DVec3::new(self.depth_mm, self.width_mm, self.thickness_mm) / 2.0;
        let local = DVec3::new(
            d.dot(pose.along) - half.x,
            d.dot(pose.across),
            d.dot(normal),
        );
        let q = local.abs() - half;
        q.max(DVec3::ZERO).length() + q.max_element().min(0.0)
    }

    /// The corners of the blade at `pose`, for its bounding box.
    fn corners(&self, pose: &BladePose) -> [DVec3; 8] {
        let normal = pose.along.cross(pose.across);
        std::array::from_fn(|n| {
            let sign = |bit: usize| if n >> bit & 1 == 1 { 0.5 } else { -0.5 };
            pose.tip
                + pose.along * self.depth_mm * (sign(0) + 0.5)
                + pose.across * self.width_mm * sign(1)
                + normal * self.thickness_mm * sign(2)
        })
    }
}

/// What has been removed from a volume, stroke by stroke.
#[derive(Clone, Debug)]
pub struct Resection {
    pub geometry: Geometry,
    /// Whether more than half of each voxel (in the grid's linear order) is removed.
    removed: Vec<bool>,
    /// The removed samples of every voxel a stroke has reached.
    samples: HashMap<usize, u64>,
    /// Each stroke's changes (voxel, samples before, samples after), oldest first; `undone`
    /// holds undone strokes.
    done: Vec<Vec<(usize, u64, u64)>>,
    undone: Vec<Vec<(usize, u64, u64)>>,
    /// Counts the changes to what is removed.
    revision: u64,
}

impl Resection {
    pub fn new(geometry: &Geometry) -> Self {
        Self {
            geometry: geometry.clone(),
            removed: vec![false; geometry.voxel_count()],
            samples: HashMap::new(),
            done: Vec::new(),
            undone: Vec::new(),
            revision: 0,
        }
    }

    /// Changes with every stroke, extension, undo and redo, so what follows the removal (a
    /// surface rebuilt without it) knows when to follow again.
    pub fn revision(&self) -> u64 {
        self.revision
    }

    /// Whether each voxel (in the grid's linear order) has been removed.
    pub fn removed(&self) -> &[bool] {
        &self.removed
    }

    fn voxel_ml(&self) -> f64 {
        let s = self.geometry.spacing;
        s.x * s.y * s.z / 1000.0
    }

    pub fn removed_ml(&self) -> f64 {
        let samples: u32 = self.samples.values().map(|s| s.count_ones()).sum();
        samples as f64 / ALL_SAMPLES as f64 * self.voxel_ml()
    }

    fn set_samples(&mut self, voxel: usize, bits: u64) {
        self.revision += 1;
        self.samples.insert(voxel, bits);
        self.removed[voxel] = bits.count_ones() > ALL_SAMPLES / 2;
    }

    /// The burr of `radius_mm` moved through `points` (LPS mm; one point is a single dab),
    /// removing every voxel sample within `radius_mm` of the path, except in the voxels
    /// `protected` marks. A new stroke clears what was undone.
    pub fn stroke(
        &mut self,
        points: &[DVec3],
        radius_mm: f64,
        protected: Option<&[bool]>,
    ) -> Result<StrokeReport, ResectError> {
        self.sweep(points, radius_mm, protected, false)
    }

    /// As [`Resection::stroke`], but part of the last stroke (undone and redone with it): a
    /// burr held down while it moves, frame by frame.
    pub fn extend(
        &mut self,
        points: &[DVec3],
        radius_mm: f64,
        protected: Option<&[bool]>,
    ) -> Result<StrokeReport, ResectError> {
        let merge = !self.done.is_empty();
        self.sweep(points, radius_mm, protected, merge)
    }

    fn sweep(
        &mut self,
        points: &[DVec3],
        radius_mm: f64,
        protected: Option<&[bool]>,
        merge: bool,
    ) -> Result<StrokeReport, ResectError> {
        if !(radius_mm.is_finite() && radius_mm > 0.0) {
            return Err(ResectError::Radius(radius_mm));
        }
        if points.is_empty() {
            return Err(ResectError::NoPoints);
        }
        if let Some(n) = points.iter().position(|p| !p.is_finite()) {
            return Err(ResectError::NotFinite(n));
        }
        self.check_protected(protected)?;
        let segments: Vec<(DVec3, DVec3)> = if points.len() == 1 {
            vec![(points[0], points[0])]
        } else {
            points.windows(2).map(|w| (w[0], w[1])).collect()
        };
        let mut swept: HashMap<usize, u64> = HashMap::new();
        for (a, b) in segments {
            let reach = DVec3::splat(radius_mm);
            let ab = b - a;
            let length2 = ab.length_squared();
            let distance = |p: DVec3| {
                let t = if length2 > 0.0 {
                    ((p - a).dot(ab) / length2).clamp(0.0, 1.0)
                } else {
                    0.0
                };
                p.distance(a + ab * t) - radius_mm
            };
            for (n, bits) in self.samples_within(a.min(b) - reach, a.max(b) + reach, distance) {
                *swept.entry(n).or_default() |= bits;
            }
        }
        Ok(self.remove(swept, protected, merge))
    }

    /// The blade moved from `from` to `to` (one frame of a cut; `from == to` for where it starts),
    /// removing what it passes through, except in the voxels `protected` marks. With `extend`
    /// the cut is part of the last stroke (undone and redone with it), as a blade held down while
    /// it moves is; else it starts a stroke and clears what was undone.
    pub fn cut(
        &mut self,
        from: &BladePose,
        to: &BladePose,
        blade: &Blade,
        protected: Option<&[bool]>,
        extend: bool,
    ) -> Result<StrokeReport, ResectError> {
        let size = [blade.depth_mm, blade.width_mm, blade.thickness_mm];
        if !size.iter().all(|v| v.is_finite() && *v > 0.0) {
            return Err(ResectError::BladeSize(size));
        }
        if !(from.is_valid() && to.is_valid()) {
            return Err(ResectError::BladePose);
        }
        self.check_protected(protected)?;
        // Poses close enough that each one's blade overlaps the last's: no corner moves more
        // than half the thickness from one to the next.
        let (a, b) = (blade.corners(from), blade.corners(to));
        let travel = a
            .iter()
            .zip(&b)
            .map(|(p, q)| p.distance(*q))
            .fold(0.0, f64::max);
        let steps = ((travel / (blade.thickness_mm / 2.0)).ceil() as usize).clamp(1, 10_000);
        let mut swept: HashMap<usize, u64> = HashMap::new();
        for step in 0..=steps {
            let pose = from.towards(to, step as f64 / steps as f64);
            let corners = blade.corners(&pose);
            let lo = corners.iter().copied().fold(DVec3::INFINITY, DVec3::min);
            let hi = corners
                .iter()
                .copied()
                .fold(DVec3::NEG_INFINITY, DVec3::max);
            for (n, bits) in self.samples_within(lo, hi, |p| blade.distance(&pose, p)) {
                *swept.entry(n).or_default() |= bits;
            }
        }
        let merge = extend && !self.done.is_empty();
        Ok(self.remove(swept, protected, merge))
    }

    fn check_protected(&self, protected: Option<&[bool]>) -> Result<(), ResectError> {
        match protected {
            Some(mask) if mask.len() != self.removed.len() => Err(ResectError::ProtectedSize {
                got: mask.len(),
                expected: self.removed.len(),
            }),
            _ => Ok(()),
        }
    }

    /// Removes the `swept` samples (by voxel), except in protected voxels, as one stroke or as
    /// part of the last (`merge`).
    fn remove(
        &mut self,
        swept: HashMap<usize, u64>,
        protected: Option<&[bool]>,
        merge: bool,
    ) -> StrokeReport {
        let mut changes = Vec::new();
        let mut contact = 0;
        let mut new_samples = 0u32;
        let mut newly_removed = 0;
        let mut flipped = Vec::new();
        for (n, bits) in swept {
            if protected.is_some_and(|mask| mask[n]) {
                contact += 1;
                continue;
            }
            let before = self.samples.get(&n).copied().unwrap_or(0);
            let after = before | bits;
            if after == before {
                continue;
            }
            new_samples += (after & !before).count_ones();
            let was_removed = self.removed[n];
            self.set_samples(n, after);
            if self.removed[n] && !was_removed {
                newly_removed += 1;
                flipped.push(n);
            }
            changes.push((n, before, after));
        }
        let report = StrokeReport {
            removed_voxels: newly_removed,
            removed_ml: new_samples as f64 / ALL_SAMPLES as f64 * self.voxel_ml(),
            protected_contact: contact,
            changed: self.box_of(flipped),
        };
        match self.done.last_mut() {
            Some(last) if merge => last.extend(changes),
            _ => self.done.push(changes),
        }
        self.undone.clear();
        report
    }

    /// The index box of the voxels `voxels` (linear indices); None for none.
    fn box_of(&self, voxels: impl IntoIterator<Item = usize>) -> Option<IndexBox> {
        let [nx, ny, _] = self.geometry.size;
        let mut bounds: Option<([usize; 3], [usize; 3])> = None;
        for n in voxels {
            let at = [n % nx, (n / nx) % ny, n / (nx * ny)];
            let (lo, hi) = bounds.get_or_insert((at, at));
            for a in 0..3 {
                lo[a] = lo[a].min(at[a]);
                hi[a] = hi[a].max(at[a]);
            }
        }
        bounds.map(|(lo, hi)| std::array::from_fn(|a| lo[a]..=hi[a]))
    }

    /// Sets each voxel's samples to `before` (undo) or `after` (redo) of `stroke`: the box of
    /// the voxels whose removal changed.
    fn revert(&mut self, stroke: &[(usize, u64, u64)], undo: bool) -> Option<IndexBox> {
        let was: Vec<bool> = stroke.iter().map(|&(n, ..)| self.removed[n]).collect();
        if undo {
            for &(n, before, _) in stroke.iter().rev() {
                self.set_samples(n, before);
            }
        } else {
            for &(n, _, after) in stroke {
                self.set_samples(n, after);
            }
        }
        let flipped: Vec<usize> = stroke
            .iter()
            .zip(was)
            .filter(|((n, ..), was)| self.removed[*n] != *was)
            .map(|((n, ..), _)| *n)
            .collect();
        self.box_of(flipped)
    }

    /// The voxels (linear indices) reaching into the box `lo`..`hi` with samples where
    /// `distance` (a signed distance in mm, negative inside a shape within the box) is not
    /// positive, and which samples. A voxel whose centre is farther from the surface than its
    /// half diagonal is wholly in or out, without sampling.
    fn samples_within(
        &self,
        lo: DVec3,
        hi: DVec3,
        distance: impl Fn(DVec3) -> f64,
    ) -> Vec<(usize, u64)> {
        let g = &self.geometry;
        let Some([ri, rj, rk]) = g.index_ranges_of_box(lo, hi) else {
            return Vec::new();
        };
        let half_diagonal = g.spacing.length() / 2.0;
        let offset = |s: usize| (s as f64 + 0.5) / SAMPLES as f64 - 0.5;
        let mut found = Vec::new();
        for k in rk {
            for j in rj.clone() {
                for i in ri.clone() {
                    let centre = distance(g.index_to_lps(DVec3::new(i as f64, j as f64, k as f64)));
                    let bits = if centre > half_diagonal {
                        0
                    } else if centre < -half_diagonal {
                        u64::MAX >> (64 - ALL_SAMPLES)
                    } else {
                        let mut bits = 0u64;
                        for s in 0..SAMPLES * SAMPLES * SAMPLES {
                            let index = DVec3::new(
                                i as f64 + offset(s % SAMPLES),
                                j as f64 + offset(s / SAMPLES % SAMPLES),
                                k as f64 + offset(s / (SAMPLES * SAMPLES)),
                            );
                            if distance(g.index_to_lps(index)) <= 0.0 {
                                bits |= 1 << s;
                            }
                        }
                        bits
                    };
                    if bits != 0 {
                        found.push((g.linear_index(i, j, k), bits));
                    }
                }
            }
        }
        found
    }

    /// Puts back what the last stroke removed: None when there is nothing to undo, else the box
    /// of the voxels that came back (None inside when none did).
    pub fn undo(&mut self) -> Option<Option<IndexBox>> {
        let stroke = self.done.pop()?;
        let changed = self.revert(&stroke, true);
        self.undone.push(stroke);
        Some(changed)
    }

    /// Removes again what the last undo put back, as [`Resection::undo`] reports.
    pub fn redo(&mut self) -> Option<Option<IndexBox>> {
        let stroke = self.undone.pop()?;
        let changed = self.revert(&stroke, false);
        self.done.push(stroke);
        Some(changed)
    }

    /// The voxels of `within` (i fastest, then j, then k) taken from `values` (the grid's, in its
    /// linear order), the removed ones replaced by `empty`: what a renderer shows of the box.
    pub fn masked<T: Copy>(&self, values: &[T], within: &IndexBox, empty: T) -> Vec<T> {
        let g = &self.geometry;
        let mut out = Vec::with_capacity(within.iter().map(|r| r.clone().count()).product());
        for k in within[2].clone() {
            for j in within[1].clone() {
                let row = g.linear_index(*within[0].start(), j, k);
                let count = within[0].clone().count();
                out.extend(
                    values[row..row + count]
                        .iter()
                        .zip(&self.removed[row..row + count])
                        .map(|(&v, &gone)| if gone { empty } else { v }),
                );
            }
        }
        out
    }

    /// The removed volume in ml under each label value of `labels` (on the same grid), for the
    /// labels that lost any, by label.
    pub fn removed_per_label(&self, labels: &[u8]) -> Vec<(u8, f64)> {
        let mut samples = [0u64; 256];
        for (&n, bits) in &self.samples {
            samples[labels[n] as usize] += bits.count_ones() as u64;
        }
        samples
            .iter()
            .enumerate()
            .filter(|(_, s)| **s > 0)
            .map(|(label, s)| {
                (
                    label as u8,
                    *s as f64 / ALL_SAMPLES as f64 * self.voxel_ml(),
                )
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid(spacing: f64) -> Geometry {
        let n = (60.0 / spacing) as usize;
        Geometry::axis_aligned([n, n, n], DVec3::splat(spacing), DVec3::splat(-30.0)).unwrap()
    }

    #[test]
    fn a_stroke_removes_the_swept_capsule_and_undo_redo_take_it_back_whole() {
        // A 4 mm burr drawn 20 mm on a 0.5 mm grid: pi r^2 L + 4/3 pi r^3. The axis is off the
        // grid's lines: on them, the lattice points on the boundary make the count 2 % low.
        let mut cut = Resection::new(&grid(0.5));
        let (r, length) = (4.0, 20.0);
        let at = |x: f64| DVec3::new(x, 0.13, 0.21);
        let report = cut
            .stroke(&[at(-10.0), at(0.0), at(10.0)], r, None)
            .unwrap();
        let analytic = (std::f64::consts::PI * r * r * length
            + 4.0 / 3.0 * std::f64::consts::PI * r.powi(3))
            / 1000.0;
        assert!(
            (report.removed_ml / analytic - 1.0).abs() < 0.01,
            "{} vs {analytic}",
            report.removed_ml
        );
        // The second segment's start overlaps the first's end: no voxel is counted twice.
        assert_eq!(
            cut.removed().iter().filter(|&&r| r).count(),
            report.removed_voxels
        );
        let dab = cut
            .stroke(&[DVec3::new(10.0, 0.0, 0.0)], 2.0, None)
            .unwrap();
        assert_eq!(
            (dab.removed_voxels, dab.removed_ml),
            (0, 0.0),
            "inside what the first stroke removed"
        );
        // The dab changed no voxel; undoing the stroke brings back the box it took.
        assert_eq!(cut.undo(), Some(None));
        assert_eq!(cut.undo(), Some(report.changed.clone()));
        assert_eq!(cut.removed_ml(), 0.0);
        assert_eq!(cut.redo(), Some(report.changed.clone()));
        assert!((cut.removed_ml() - report.removed_ml).abs() < 1e-12);
        assert!(cut.redo().is_some() && cut.redo().is_none());
    }

    #[test]
    fn a_stroke_extended_frame_by_frame_is_undone_whole() {
        let mut cut = Resection::new(&grid(1.0));
        let at = |x: f64| DVec3::new(x, 0.13, 0.21);
        let whole = cut
            .stroke(&[at(-6.0), at(6.0)], 2.0, None)
            .unwrap()
            .removed_ml;
        cut.undo();
        cut.stroke(&[at(-6.0)], 2.0, None).unwrap();
        for x in [-4.0, -2.0, 0.0, 2.0, 4.0, 6.0] {
            cut.extend(&[at(x - 2.0), at(x)], 2.0, None).unwrap();
        }
        assert!((cut.removed_ml() - whole).abs() < 1e-12);
        // Each change shows in the revision, and only a change does.
        let extended = cut.revision();
        assert!(cut.undo().is_some());
        let undone = cut.revision();
        assert!(undone > extended);
        assert_eq!(cut.removed_ml(), 0.0);
        assert!(cut.undo().is_none());
        assert_eq!(cut.revision(), undone);
        assert!(cut.redo().is_some());
        assert!(cut.revision() > undone);
    }

    #[test]
    fn protected_voxels_stay_and_count_as_contact() {
        let g = grid(1.0);
        let mut cut = Resection::new(&g);
        // Protect the half-space x > 0.
        let protected: Vec<bool> = (0..g.voxel_count())
            .map(|n| {
                g.index_to_lps(DVec3::new((n % g.size[0]) as f64, 0.0, 0.0))
                    .x
                    > 0.0
            })
            .collect();
        let report = cut.stroke(&[DVec3::ZERO], 5.0, Some(&protected)).unwrap();
        assert!(report.protected_contact > 0);
        assert!(
            cut.removed()
                .iter()
                .zip(&protected)
                .all(|(r, p)| !(*r && *p))
        );
        assert_eq!(
            cut.stroke(&[DVec3::ZERO], 0.0, None),
            Err(ResectError::Radius(0.0))
        );
        assert_eq!(cut.stroke(&[], 1.0, None), Err(ResectError::NoPoints));
        assert_eq!(
            cut.stroke(&[DVec3::ZERO], 1.0, Some(&[true])),
            Err(ResectError::ProtectedSize {
                got: 1,
                expected: g.voxel_count()
            })
        );
    }

    #[test]
    fn a_stroke_reports_the_box_it_changed_and_the_masked_box_shows_it_empty() {
        // A 1 mm grid from -30 mm: a 3 mm dab at the origin, voxel (30, 30, 30), takes the
        // voxels more than half inside it, those 2 mm or less along an axis: 28..=32.
        let g = grid(1.0);
        let mut cut = Resection::new(&g);
        let report = cut.stroke(&[DVec3::ZERO], 3.0, None).unwrap();
        let changed = report.changed.clone().expect("voxels removed");
        assert_eq!(changed, [28..=32, 28..=32, 28..=32], "{report:?}");
        let values: Vec<i16> = (0..g.voxel_count()).map(|n| n as i16).collect();
        let masked = cut.masked(&values, &changed, -1000);
        assert_eq!(masked.len(), 5 * 5 * 5);
        // The centre voxel is gone; the box's corner, 3.5 mm out, is kept.
        let at = |i: usize, j: usize, k: usize| masked[(i - 28) + 5 * ((j - 28) + 5 * (k - 28))];
        assert_eq!(at(30, 30, 30), -1000);
        assert_eq!(at(28, 28, 28), values[g.linear_index(28, 28, 28)]);
        let gone = masked.iter().filter(|&&v| v == -1000).count();
        assert_eq!(gone, report.removed_voxels);
        // Nothing more to take: no box.
        assert_eq!(cut.stroke(&[DVec3::ZERO], 3.0, None).unwrap().changed, None);
    }

    fn blade() -> Blade {
        Blade {
            depth_mm: 10.0,
            width_mm: 20.0,
            thickness_mm: 1.0,
        }
    }

    #[test]
    fn a_blade_swept_through_its_normal_removes_the_slab_it_passes_and_undo_takes_it_back() {
        // A 10 x 20 mm blade reaching down -z from z = 5, its edge along y, moved 12 mm along x
        // in three frames of one stroke: a 10 x 20 x (12 + 1) mm slab.
        let mut cut = Resection::new(&grid(0.5));
        let at = |x: f64| BladePose {
            tip: DVec3::new(x, 0.13, 5.0),
            along: -DVec3::Z,
            across: DVec3::Y,
        };
        let mut removed = 0.0;
        for (n, x) in [-6.0, -2.0, 2.0, 6.0].windows(2).enumerate() {
            removed += cut
                .cut(&at(x[0]), &at(x[1]), &blade(), None, n > 0)
                .unwrap()
                .removed_ml;
        }
        let analytic = 10.0 * 20.0 * 13.0 / 1000.0;
        assert!(
            (removed / analytic - 1.0).abs() < 0.01,
            "{removed} vs {analytic}"
        );
        assert!((cut.removed_ml() - removed).abs() < 1e-12);
        // Nothing above the tip, below its reach, or past its edge.
        let g = cut.geometry.clone();
        let gone = |p: DVec3| {
            let i = g.lps_to_index(p).round();
            cut.removed()[g.linear_index(i.x as usize, i.y as usize, i.z as usize)]
        };
        assert!(gone(DVec3::new(0.0, 0.0, 0.0)) && gone(DVec3::new(6.0, 9.5, -4.5)));
        assert!(!gone(DVec3::new(0.0, 0.0, 6.0)) && !gone(DVec3::new(0.0, 0.0, -6.0)));
        assert!(!gone(DVec3::new(0.0, 11.0, 0.0)) && !gone(DVec3::new(7.5, 0.0, 0.0)));
        // One stroke: undone whole.
        assert!(cut.undo().is_some());
        assert_eq!(cut.removed_ml(), 0.0);
        assert!(cut.undo().is_none());
    }

    #[test]
    fn a_blade_drawn_along_its_edge_leaves_a_kerf_and_a_turning_blade_sweeps_a_fan() {
        let mut cut = Resection::new(&grid(0.5));
        let pose = |x: f64| BladePose {
            tip: DVec3::new(x, 0.13, 5.0),
            along: -DVec3::Z,
            across: DVec3::X,
        };
        let kerf = cut
            .cut(&pose(-10.0), &pose(10.0), &blade(), None, false)
            .unwrap();
        // 10 deep, 20 + 20 long, 1 thick.
        let analytic = 10.0 * 40.0 * 1.0 / 1000.0;
        assert!(
            (kerf.removed_ml / analytic - 1.0).abs() < 0.02,
            "{} vs {analytic}",
            kerf.removed_ml
        );
        // Turned a quarter about its own reach (z) with the tip still: the two quarter discs its
        // edge sweeps, and the outer halves of its thickness where it starts and ends, all
        // `depth` deep: (pi 10^2 / 2 + 4 x 10 x 0.5) x 10 mm^3.
        let mut turn = Resection::new(&grid(0.5));
        let start = BladePose {
            tip: DVec3::new(0.1, 0.13, 5.0),
            along: -DVec3::Z,
            across: DVec3::X,
        };
        let end = BladePose {
            across: DVec3::Y,
            ..start
        };
        let fan = turn
            .cut(&start, &end, &blade(), None, false)
            .unwrap()
            .removed_ml;
        let analytic = (std::f64::consts::PI * 100.0 / 2.0 + 20.0) * 10.0 / 1000.0;
        assert!((fan / analytic - 1.0).abs() < 0.01, "{fan} vs {analytic}");
    }

    #[test]
    fn a_blade_of_no_size_or_a_skewed_pose_is_refused() {
        let mut cut = Resection::new(&grid(1.0));
        let pose = BladePose {
            tip: DVec3::ZERO,
            along: DVec3::Z,
            across: DVec3::X,
        };
        let thin = Blade {
            thickness_mm: 0.0,
            ..blade()
        };
        assert_eq!(
            cut.cut(&pose, &pose, &thin, None, false),
            Err(ResectError::BladeSize([10.0, 20.0, 0.0]))
        );
        let skewed = BladePose {
            across: DVec3::new(1.0, 0.0, 1.0).normalize(),
            ..pose
        };
        assert_eq!(
            cut.cut(&pose, &skewed, &blade(), None, false),
            Err(ResectError::BladePose)
        );
    }

    #[test]
    fn a_stroke_outside_the_grid_removes_nothing() {
        let mut cut = Resection::new(&grid(1.0));
        let report = cut
            .stroke(
                &[DVec3::new(100.0, 0.0, 0.0), DVec3::new(200.0, 0.0, 0.0)],
                5.0,
                None,
            )
            .unwrap();
        assert_eq!(report.removed_voxels, 0);
    }
}
