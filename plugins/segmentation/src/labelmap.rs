//! A label volume on a reference volume's grid: one byte a voxel (0 is background, each segment
//! has its own value), a table of segments, and undo/redo of every edit.

use medxr_volume::{Geometry, Modality, Rescale, Volume, Voxels};
use rayon::prelude::*;
use std::collections::BTreeMap;

/// Colours for new segments, in order (3D Slicer's first label colours).
use medxr_volume::palette::LABEL_PALETTE;

/// One segment: what the user calls it, how it is drawn and the voxel value that marks it.
/// A label map that cannot be made as asked.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum LabelMapError {
    #[error("{labels} label voxels for a grid of {grid}")]
    VoxelCount { labels: usize, grid: usize },
    #[error("segment {0:?} has label value 0, which is background")]
    Background(String),
    #[error("two segments share label value {0}")]
    SharedValue(u8),
    #[error("voxels have label value {0}, which no segment declares")]
    Undeclared(u8),
    #[error("all 255 label values are in use")]
    Full,
}

medxr_volume::error_messages!(LabelMapError);

#[derive(Clone, Debug, PartialEq)]
pub struct SegmentInfo {
    /// Stable identifier (Slicer's `SegmentN_ID`), kept through renames.
    pub id: String,
    pub name: String,
    /// sRGB components in [0, 1].
    pub color: [f32; 3],
    pub value: u8,
}

/// A label volume and its segments. Voxel order is the reference volume's (i fastest).
#[derive(Clone, Debug)]
pub struct LabelMap {
    pub geometry: Geometry,
    labels: Vec<u8>,
    segments: Vec<SegmentInfo>,
    history: History,
    /// While a brush stroke is open: the value each voxel it changed had before it.
    stroke: Option<BTreeMap<usize, u8>>,
}

/// How an edit treats voxels that already belong to another segment.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Overwrite {
    /// The edited segment takes them (Slicer's default, "overwrite all").
    Others,
    /// Only background voxels change.
    BackgroundOnly,
}

/// A contiguous run of voxels an edit changed, with their values before and after.
#[derive(Clone, Debug)]
struct Run {
    start: usize,
    before: Vec<u8>,
    after: Vec<u8>,
}

#[derive(Clone, Debug)]
struct Step {
    what: String,
    runs: Vec<Run>,
    segments_before: Vec<SegmentInfo>,
    segments_after: Vec<SegmentInfo>,
}

impl Step {
    fn bytes(&self) -> usize {
        self.runs
            .iter()
            .map(|r| 2 * r.before.len() + std::mem::size_of::<Run>())
            .sum()
    }
}

/// Undo and redo stacks, bounded in memory: the oldest steps go first.
#[derive(Clone, Debug, Default)]
struct History {
    undo: Vec<Step>,
    redo: Vec<Step>,
}

/// Memory the undo history may hold before its oldest steps are dropped.
pub const HISTORY_BUDGET_BYTES: usize = 1 << 30;

/// What one edit did, for the user and for the surfaces to refresh.
#[derive(Clone, Debug, PartialEq, Eq, Default)]
pub struct EditSummary {
    pub changed_voxels: usize,
    /// Segment values whose voxels changed (gained or lost).
    pub touched: Vec<u8>,
}

impl LabelMap {
    /// An empty label volume on `reference`'s grid.
    pub fn new(reference: &Geometry) -> Self {
        Self {
            geometry: reference.clone(),
            labels: vec![0; reference.voxel_count()],
            segments: Vec::new(),
            history: History::default(),
            stroke: None,
        }
    }

    /// A label volume from voxel values and a segment table (as read from a file); every non-zero
    /// value must belong to a segment.
    pub fn from_parts(
        geometry: Geometry,
        labels: Vec<u8>,
        segments: Vec<SegmentInfo>,
    ) -> Result<Self, LabelMapError> {
        if labels.len() != geometry.voxel_count() {
            return Err(LabelMapError::VoxelCount {
                labels: labels.len(),
                grid: geometry.voxel_count(),
            });
        }
        let mut known = [false; 256];
        for s in &segments {
            if s.value == 0 {
                return Err(LabelMapError::Background(s.name.clone()));
            }
            if std::mem::replace(&mut known[s.value as usize], true) {
                return Err(LabelMapError::SharedValue(s.value));
            }
        }
        if let Some(&v) = labels.iter().find(|&&v| v != 0 && !known[v as usize]) {
            return Err(LabelMapError::Undeclared(v));
        }
        Ok(Self {
            geometry,
            labels,
            segments,
            history: History::default(),
            stroke: None,
        })
    }

    pub fn labels(&self) -> &[u8] {
        &self.labels
    }

    pub fn segments(&self) -> &[SegmentInfo] {
        &self.segments
    }

    pub fn segment(&self, value: u8) -> Option<&SegmentInfo> {
        self.segments.iter().find(|s| s.value == value)
    }

    pub fn segment_named(&self, name: &str) -> Option<&SegmentInfo> {
        self.segments.iter().find(|s| s.name == name)
    }

    /// Add an empty segment with the lowest free value and the next palette colour when `color`
    /// is `None`; an undoable step.
    pub fn add_segment(
        &mut self,
        name: &str,
        color: Option<[f32; 3]>,
    ) -> Result<u8, LabelMapError> {
        let value = (1..=u8::MAX)
            .find(|v| self.segment(*v).is_none())
            .ok_or(LabelMapError::Full)?;
        let color = color.unwrap_or(LABEL_PALETTE[(value as usize - 1) % LABEL_PALETTE.len()]);
        let id = (1..)
            .map(|n| format!("Segment_{n}"))
            .find(|id| self.segments.iter().all(|s| &s.id != id))
            .expect("unbounded");
        self.edit(&format!("add segment {name}"), |_, segments| {
            segments.push(SegmentInfo {
                id,
                name: name.to_string(),
                color,
                value,
            });
        });
        Ok(value)
    }

    /// Remove a segment and clear its voxels; an undoable step.
    pub fn remove_segment(&mut self, value: u8) -> EditSummary {
        let name = self
            .segment(value)
            .map_or_else(String::new, |s| s.name.clone());
        self.edit(&format!("remove segment {name}"), |labels, segments| {
            segments.retain(|s| s.value != value);
            labels
                .par_iter_mut()
                .filter(|l| **l == value)
                .for_each(|l| *l = 0);
        })
    }

    /// Rename or recolour a segment; an undoable step.
    pub fn set_segment_style(&mut self, value: u8, name: &str, color: [f32; 3]) {
        self.edit(&format!("restyle segment {name}"), |_, segments| {
            if let Some(s) = segments.iter_mut().find(|s| s.value == value) {
                s.name = name.to_string();
                s.color = color;
            }
        });
    }

    /// The segment at an LPS point (its nearest voxel); `None` on background or off the grid.
    pub fn segment_at(&self, lps: glam::DVec3) -> Option<&SegmentInfo> {
        let [i, j, k] = self.geometry.nearest_voxel(lps)?;
        self.segment(self.labels[self.geometry.linear_index(i, j, k)])
    }

    /// The voxels of segment `value`.
    pub fn mask(&self, value: u8) -> Vec<bool> {
        self.labels.par_iter().map(|&l| l == value).collect()
    }

    /// Make segment `value` exactly `mask` (within what `overwrite` allows): its voxels outside
    /// the mask become background.
    pub fn set_mask(
        &mut self,
        value: u8,
        mask: &[bool],
        overwrite: Overwrite,
        what: &str,
    ) -> EditSummary {
        assert_eq!(mask.len(), self.labels.len(), "mask on another grid");
        self.edit(what, |labels, _| {
            labels
                .par_iter_mut()
                .zip(mask.par_iter())
                .for_each(|(l, &m)| {
                    if m {
                        if *l == 0 || overwrite == Overwrite::Others {
                            *l = value;
                        }
                    } else if *l == value {
                        *l = 0;
                    }
                })
        })
    }

    /// Add the voxels at `indices` to segment `value` (a brush dab): one undoable step, or part
    /// of the open stroke.
    pub fn paint(
        &mut self,
        value: u8,
        indices: &[usize],
        overwrite: Overwrite,
        what: &str,
    ) -> EditSummary {
        self.change_voxels(what, indices, |l| {
            if l == 0 || overwrite == Overwrite::Others {
                value
            } else {
                l
            }
        })
    }

    /// Clear the voxels at `indices` that belong to segment `value` (the eraser).
    pub fn erase(&mut self, value: u8, indices: &[usize], what: &str) -> EditSummary {
        self.change_voxels(what, indices, |l| if l == value { 0 } else { l })
    }

    /// Start a brush stroke: the dabs until [`Self::end_stroke`] undo as one step.
    pub fn begin_stroke(&mut self) {
        self.stroke.get_or_insert_with(BTreeMap::new);
    }

    /// Close the open stroke into one undoable step (nothing when no stroke is open).
    pub fn end_stroke(&mut self, what: &str) -> EditSummary {
        let Some(originals) = self.stroke.take() else {
            return EditSummary::default();
        };
        let changes: Vec<(usize, u8, u8)> = originals
            .into_iter()
            .map(|(n, before)| (n, before, self.labels[n]))
            .filter(|(_, b, a)| b != a)
            .collect();
        let runs = runs_of(&changes);
        self.push_step(what, runs, self.segments.clone())
    }

    /// Set the voxels at `indices` to `new(old)`, recording only what changed.
    fn change_voxels(
        &mut self,
        what: &str,
        indices: &[usize],
        new: impl Fn(u8) -> u8,
    ) -> EditSummary {
        let mut changes: Vec<(usize, u8, u8)> = Vec::new();
        for &n in indices {
            let (before, after) = (self.labels[n], new(self.labels[n]));
            if before != after {
                self.labels[n] = after;
                changes.push((n, before, after));
            }
        }
        changes.sort_unstable_by_key(|c| c.0);
        let runs = runs_of(&changes);
        match &mut self.stroke {
            Some(originals) => {
                for &(n, before, _) in &changes {
                    originals.entry(n).or_insert(before);
                }
                summarise(&runs)
            }
            None => self.push_step(what, runs, self.segments.clone()),
        }
    }

    /// Run `change` on the voxels and the segment table as one undoable step (closing any open
    /// stroke first, so steps undo in the order they were made).
    pub fn edit(
        &mut self,
        what: &str,
        change: impl FnOnce(&mut Vec<u8>, &mut Vec<SegmentInfo>),
    ) -> EditSummary {
        let mut summary = self.end_stroke("brush stroke");
        let before = self.labels.clone();
        let segments_before = self.segments.clone();
        change(&mut self.labels, &mut self.segments);
        let runs = changed_runs(&before, &self.labels);
        let edited = self.push_step(what, runs, segments_before);
        summary.changed_voxels += edited.changed_voxels;
        for v in edited.touched {
            if !summary.touched.contains(&v) {
                summary.touched.push(v);
            }
        }
        summary
    }

    /// Record a step of `runs` (already applied) unless nothing changed at all.
    fn push_step(
        &mut self,
        what: &str,
        runs: Vec<Run>,
        segments_before: Vec<SegmentInfo>,
    ) -> EditSummary {
        if runs.is_empty() && segments_before == self.segments {
            return EditSummary::default();
        }
        let summary = summarise(&runs);
        self.history.redo.clear();
        self.history.undo.push(Step {
            what: what.to_string(),
            runs,
            segments_before,
            segments_after: self.segments.clone(),
        });
        let mut total: usize = self.history.undo.iter().map(Step::bytes).sum();
        while total > HISTORY_BUDGET_BYTES && self.history.undo.len() > 1 {
            total -= self.history.undo.remove(0).bytes();
        }
        summary
    }

    /// What the next undo would take back.
    pub fn undo_name(&self) -> Option<&str> {
        self.history.undo.last().map(|s| s.what.as_str())
    }

    pub fn redo_name(&self) -> Option<&str> {
        self.history.redo.last().map(|s| s.what.as_str())
    }

    /// Take back the last edit: voxels and segment table return to exactly what they were.
    pub fn undo(&mut self) -> Option<EditSummary> {
        self.end_stroke("brush stroke");
        let step = self.history.undo.pop()?;
        for run in &step.runs {
            self.labels[run.start..run.start + run.before.len()].copy_from_slice(&run.before);
        }
        self.segments = step.segments_before.clone();
        let summary = summarise(&step.runs);
        self.history.redo.push(step);
        Some(summary)
    }

    pub fn redo(&mut self) -> Option<EditSummary> {
        if self.stroke.is_some() {
            return None;
        }
        let step = self.history.redo.pop()?;
        for run in &step.runs {
            self.labels[run.start..run.start + run.after.len()].copy_from_slice(&run.after);
        }
        self.segments = step.segments_after.clone();
        let summary = summarise(&step.runs);
        self.history.undo.push(step);
        Some(summary)
    }

    /// The label values as a volume on the reference grid (for overlays, surfaces and files).
    pub fn to_volume(&self) -> Volume {
        Volume::new(
            self.geometry.clone(),
            Voxels::U8(self.labels.clone()),
            Rescale::IDENTITY,
            Modality::Other,
            "label map",
        )
        .expect("labels cover the grid")
    }
}

/// Runs of differing voxels; the scan is split into chunks searched in parallel.
fn changed_runs(before: &[u8], after: &[u8]) -> Vec<Run> {
    const CHUNK: usize = 1 << 16;
    before
        .par_chunks(CHUNK)
        .zip(after.par_chunks(CHUNK))
        .enumerate()
        .flat_map_iter(|(c, (b, a))| {
            let mut runs = Vec::new();
            let mut n = 0;
            while n < b.len() {
                if b[n] == a[n] {
                    n += 1;
                    continue;
                }
                let start = n;
                while n < b.len() && b[n] != a[n] {
                    n += 1;
                }
                runs.push(Run {
                    start: c * CHUNK + start,
                    before: b[start..n].to_vec(),
                    after: a[start..n].to_vec(),
                });
            }
            runs
        })
        .collect()
}

/// Runs of consecutive voxels from `(index, before, after)` changes sorted by index.
fn runs_of(changes: &[(usize, u8, u8)]) -> Vec<Run> {
    let mut runs: Vec<Run> = Vec::new();
    for &(n, before, after) in changes {
        match runs.last_mut() {
            Some(run) if run.start + run.before.len() == n => {
                run.before.push(before);
                run.after.push(after);
            }
            _ => runs.push(Run {
                start: n,
                before: vec![before],
                after: vec![after],
            }),
        }
    }
    runs
}

fn summarise(runs: &[Run]) -> EditSummary {
    let mut seen = [false; 256];
    let mut changed_voxels = 0;
    for run in runs {
        changed_voxels += run.before.len();
        for (&b, &a) in run.before.iter().zip(&run.after) {
            seen[b as usize] = true;
            seen[a as usize] = true;
        }
    }
    let touched = (1..=u8::MAX).filter(|&v| seen[v as usize]).collect();
    EditSummary {
        changed_voxels,
        touched,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DVec3;

    fn grid() -> Geometry {
        Geometry::axis_aligned(
            [40, 30, 20],
            DVec3::new(0.8, 0.8, 2.0),
            DVec3::new(-10.0, 5.0, 3.0),
        )
        .unwrap()
    }

    #[test]
    fn undo_and_redo_restore_every_voxel_and_the_table_bit_for_bit() {
        let mut map = LabelMap::new(&grid());
        let a = map.add_segment("liver", None).unwrap();
        let b = map.add_segment("tumour", Some([1.0, 0.0, 0.0])).unwrap();
        let n = map.labels().len();
        let first: Vec<bool> = (0..n).map(|i| i % 7 < 3).collect();
        map.set_mask(a, &first, Overwrite::Others, "threshold");
        let after_first = map.labels().to_vec();
        let second: Vec<bool> = (0..n).map(|i| i % 5 == 0).collect();
        let summary = map.set_mask(b, &second, Overwrite::Others, "grow");
        assert_eq!(summary.touched, vec![a, b]);
        assert!(summary.changed_voxels > 0);
        let after_second = map.labels().to_vec();
        map.remove_segment(a);
        assert!(map.segment(a).is_none() && !map.labels().contains(&a));

        assert_eq!(map.undo_name(), Some("remove segment liver"));
        map.undo();
        assert_eq!(map.labels(), &after_second[..]);
        assert_eq!(map.segment(a).unwrap().name, "liver");
        map.undo();
        assert_eq!(map.labels(), &after_first[..]);
        map.redo();
        assert_eq!(map.labels(), &after_second[..]);
        map.undo();
        map.undo();
        map.undo();
        map.undo();
        assert!(map.labels().iter().all(|&l| l == 0) && map.segments().is_empty());
        assert!(map.undo().is_none());
    }

    #[test]
    fn an_edit_after_undo_drops_the_redo_stack_and_a_no_op_is_not_a_step() {
        let mut map = LabelMap::new(&grid());
        let a = map.add_segment("a", None).unwrap();
        map.paint(a, &[1, 2, 3], Overwrite::Others, "dab");
        map.undo();
        assert_eq!(map.redo_name(), Some("dab"));
        map.paint(a, &[4], Overwrite::Others, "dab");
        assert!(map.redo_name().is_none());
        let summary = map.paint(a, &[4], Overwrite::Others, "same dab");
        assert_eq!(summary, EditSummary::default());
        assert_eq!(map.undo_name(), Some("dab"));
    }

    #[test]
    fn a_brush_stroke_undoes_as_one_step() {
        let mut map = LabelMap::new(&grid());
        let a = map.add_segment("a", None).unwrap();
        map.paint(a, &[1], Overwrite::Others, "dab");
        let before_stroke = map.labels().to_vec();
        map.begin_stroke();
        map.paint(a, &[5, 6, 7], Overwrite::Others, "dab");
        map.paint(a, &[7, 8, 100], Overwrite::Others, "dab");
        map.erase(a, &[1, 6], "erase");
        assert_eq!(
            map.undo_name(),
            Some("dab"),
            "the open stroke is not a step yet"
        );
        let summary = map.end_stroke("paint");
        assert_eq!(
            summary.changed_voxels, 5,
            "voxels 5, 7, 8, 100 gained and 1 lost; 6 came and went"
        );
        let after_stroke = map.labels().to_vec();
        map.undo();
        assert_eq!(map.labels(), &before_stroke[..]);
        map.redo();
        assert_eq!(map.labels(), &after_stroke[..]);
        // An undo during a stroke closes it first, then takes it back.
        map.begin_stroke();
        map.paint(a, &[200], Overwrite::Others, "dab");
        map.undo();
        assert_eq!(map.labels(), &after_stroke[..]);
    }

    #[test]
    fn background_only_edits_leave_other_segments_alone() {
        let mut map = LabelMap::new(&grid());
        let a = map.add_segment("a", None).unwrap();
        let b = map.add_segment("b", None).unwrap();
        map.paint(a, &[10, 11], Overwrite::Others, "a");
        map.paint(b, &[11, 12], Overwrite::BackgroundOnly, "b");
        assert_eq!(&map.labels()[10..13], &[a, a, b]);
        map.paint(b, &[10], Overwrite::Others, "b");
        assert_eq!(map.labels()[10], b);
        map.erase(a, &[10, 11], "erase");
        assert_eq!(&map.labels()[10..13], &[b, 0, b]);
    }

    #[test]
    fn a_table_that_does_not_explain_the_voxels_is_refused() {
        let g = Geometry::axis_aligned([2, 1, 1], DVec3::ONE, DVec3::ZERO).unwrap();
        let seg = SegmentInfo {
            id: "s".into(),
            name: "s".into(),
            color: [1.0; 3],
            value: 1,
        };
        let err = LabelMap::from_parts(g.clone(), vec![1, 2], vec![seg.clone()]).unwrap_err();
        assert_eq!(
            err.to_string(),
            "voxels have label value 2, which no segment declares"
        );
        let err = LabelMap::from_parts(g, vec![1, 1], vec![seg.clone(), seg]).unwrap_err();
        assert_eq!(err.to_string(), "two segments share label value 1");
    }
}
