//! The structures of a label map (a segmentation, the phantom's anatomy) as the rehearsal
//! tools measure against them: each segment's surface (the 0.5 isosurface of its voxels, as the
//! viewer shows it), a path's clearance from each.

use crate::trajectory::{Clearance, TooClose, Trajectory, clearance, too_close};
use medxr_mesh::Mesh;
use medxr_segmentation::LabelMap;
use medxr_segmentation::surface::segment_surface;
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
