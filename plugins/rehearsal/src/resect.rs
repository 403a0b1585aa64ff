//! Virtual resection and drilling: a burr (a sphere of a chosen radius) moved along a stroke removes
//! what it sweeps from the volume's grid. Each voxel is sampled at 4 x 4 x 4 points, so the
//! removed volume is measured to a fraction of a voxel (what a coarse CT's whole voxels would
//! miss by 10 % for a 5 mm burr), and a voxel counts as removed for display once more than half
//! of it is. Voxels of a protected structure stay and are reported as contact. Each stroke is
//! undone and redone whole, and the removed volume is reported in ml per structure.

use glam::DVec3;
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
        if let Some(mask) = protected
            && mask.len() != self.removed.len()
        {
            return Err(ResectError::ProtectedSize {
                got: mask.len(),
                expected: self.removed.len(),
            });
        }
        let segments: Vec<(DVec3, DVec3)> = if points.len() == 1 {
            vec![(points[0], points[0])]
        } else {
            points.windows(2).map(|w| (w[0], w[1])).collect()
        };
        let mut swept: HashMap<usize, u64> = HashMap::new();
        for (a, b) in segments {
            for (n, bits) in self.samples_near(a, b, radius_mm) {
                *swept.entry(n).or_default() |= bits;
            }
        }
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
        Ok(report)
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

    /// The voxels (linear indices) with samples within `radius` of the segment a-b, and which.
    fn samples_near(&self, a: DVec3, b: DVec3, radius: f64) -> Vec<(usize, u64)> {
        let g = &self.geometry;
        // The segment's box grown by the radius: every sample inside lies in a voxel it reaches.
        let reach = DVec3::splat(radius);
        let Some([ri, rj, rk]) = g.index_ranges_of_box(a.min(b) - reach, a.max(b) + reach) else {
            return Vec::new();
        };
        let offset = |s: usize| (s as f64 + 0.5) / SAMPLES as f64 - 0.5;
        let ab = b - a;
        let length2 = ab.length_squared();
        let inside = |p: DVec3| {
            let t = if length2 > 0.0 {
                ((p - a).dot(ab) / length2).clamp(0.0, 1.0)
            } else {
                0.0
            };
            p.distance_squared(a + ab * t) <= radius * radius
        };
        let mut found = Vec::new();
        for k in rk {
            for j in rj.clone() {
                for i in ri.clone() {
                    let mut bits = 0u64;
                    for s in 0..SAMPLES * SAMPLES * SAMPLES {
                        let index = DVec3::new(
                            i as f64 + offset(s % SAMPLES),
                            j as f64 + offset(s / SAMPLES % SAMPLES),
                            k as f64 + offset(s / (SAMPLES * SAMPLES)),
                        );
                        if inside(g.index_to_lps(index)) {
                            bits |= 1 << s;
                        }
                    }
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
