//! The structures of a label map (a segmentation, the phantom's anatomy) as the rehearsal
//! tools measure against them: each segment's surface (the 0.5 isosurface of its voxels, as the
//! viewer shows it), a path's clearance from each, the voxels a burr must leave, what a
//! resection took from each, and the resection as a segmentation of its own.

use crate::resect::Resection;
use crate::trajectory::{Clearance, TooClose, Trajectory, clearance, too_close};
use medxr_mesh::Mesh;
use medxr_segmentation::labelmap::LabelMapError;
use medxr_segmentation::surface::segment_surface;
use medxr_segmentation::{LabelMap, Overwrite};
use rayon::prelude::*;

/// How finely a path is walked for the stretches within the margin (mm).
pub const MARGIN_STEP_MM: f64 = 0.5;

/// Every segment of `map` as (name, value, closed surface in LPS mm).
pub fn surfaces(map: &LabelMap) -> Vec<(String, u8, Mesh)> {
    map.segments()
        .par_iter()
        .map(|s| (s.name.clone(), s.value, segment_surface(map, s.value)))
        .collect()
}

/// The clearance of `path` from every structure of `map`, nearest first, each with the
/// stretches within `margin` mm of it.
pub fn clearances(
    path: &Trajectory,
    map: &LabelMap,
    margin: f64,
) -> Vec<(Clearance, Vec<TooClose>)> {
    let mut found: Vec<(Clearance, Vec<TooClose>)> = map
        .segments()
        .par_iter()
        .filter_map(|segment| {
            let surface = segment_surface(map, segment.value);
            let closest = clearance(path, &segment.name, segment.value, &surface)?;
            let near = too_close(path, &segment.name, &surface, margin, MARGIN_STEP_MM);
            Some((closest, near))
        })
        .collect();
    found.sort_by(|a, b| {
        a.0.distance_mm
            .total_cmp(&b.0.distance_mm)
            .then(a.0.depth_mm.total_cmp(&b.0.depth_mm))
    });
    found
}

/// A structure named that the label map does not have.
#[derive(Debug, thiserror::Error, PartialEq)]
#[error("{name:?}: no such structure (there are: {known})")]
pub struct UnknownStructure {
    pub name: String,
    pub known: String,
}

/// The voxels of the structures named in `names` (each a segment of `map`).
pub fn protected_mask(map: &LabelMap, names: &[String]) -> Result<Vec<bool>, UnknownStructure> {
    let mut mask = vec![false; map.labels().len()];
    for name in names {
        let value = map
            .segment_named(name)
            .ok_or_else(|| UnknownStructure {
                name: name.clone(),
                known: map
                    .segments()
                    .iter()
                    .map(|s| s.name.as_str())
                    .collect::<Vec<_>>()
                    .join(", "),
            })?
            .value;
        for (m, &l) in mask.iter_mut().zip(map.labels()) {
            *m |= l == value;
        }
    }
    Ok(mask)
}

/// What `cut` removed from each structure of `map` (ml), by name.
pub fn removed_per_structure(cut: &Resection, map: &LabelMap) -> Vec<(String, f64)> {
    cut.removed_per_label(map.labels())
        .into_iter()
        .map(|(value, ml)| {
            let name = map
                .segment(value)
                .map_or_else(|| "outside every structure".to_string(), |s| s.name.clone());
            (name, ml)
        })
        .collect()
}

/// The removed region (voxels more than half removed) as the segment "removed" of a
/// segmentation on the cut's grid, as a Slicer `.seg.nrrd` saves it.
pub fn removed_segmentation(cut: &Resection) -> Result<LabelMap, LabelMapError> {
    let mut map = LabelMap::new(&cut.geometry);
    let value = map.add_segment("removed", Some([0.95, 0.45, 0.1]))?;
    map.set_mask(value, cut.removed(), Overwrite::Others, "resection");
    Ok(map)
}
