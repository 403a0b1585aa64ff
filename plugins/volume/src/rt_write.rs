//! Segments out as a DICOM RT structure set: each segment's mask becomes closed planar contours,
//! one per island and hole in each slice of its grid (marching squares through the midpoints
//! between voxel centres), so the even-odd rule planning systems fill contours by gives the mask
//! back at every voxel centre.

use crate::dicom_out::{
    ImageReference, RoiMask, decimal, derived_object_elements, item, new_uid, now, sequence, text,
    write_object,
};
use crate::error::WriteError;
use crate::geometry::Geometry;
use dicom_core::value::PrimitiveValue;
use dicom_core::{DataElement, VR};
use dicom_dictionary_std::{tags, uids};
use dicom_object::InMemDicomObject;
use glam::DVec3;
use std::collections::HashMap;
use std::path::Path;

/// A crossing of the mask's boundary with a cell edge: horizontal edges join (i, j) and (i+1, j),
/// vertical ones (i, j) and (i, j+1); indices may be -1 (the padding outside the grid).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
enum Edge {
    Horizontal(i64, i64),
    Vertical(i64, i64),
}

impl Edge {
    /// The edge's midpoint in (i, j) index coordinates.
    fn point(self) -> [f64; 2] {
        match self {
            Edge::Horizontal(i, j) => [i as f64 + 0.5, j as f64],
            Edge::Vertical(i, j) => [i as f64, j as f64 + 0.5],
        }
    }
}

/// The closed boundaries of a 2D mask (`width` x `height`, row-major) in index coordinates: outer
/// boundaries counter-clockwise, holes clockwise, each island and hole its own loop; points where
/// the boundary runs straight on are dropped. Diagonal neighbours are separate islands.
pub fn mask_boundaries(mask: &[bool], width: usize, height: usize) -> Vec<Vec<[f64; 2]>> {
    let inside = |i: i64, j: i64| {
        i >= 0 && j >= 0 && (i as usize) < width && (j as usize) < height && {
            mask[i as usize + width * j as usize]
        }
    };
    // Each crossing starts exactly one segment: from where the boundary leaves a cell, walking
    // its corners counter-clockwise, to where it enters, the inside on the left.
    let mut next: HashMap<Edge, Edge> = HashMap::new();
    for j in -1..height as i64 {
        for i in -1..width as i64 {
            let corners = [
                inside(i, j),
                inside(i + 1, j),
                inside(i + 1, j + 1),
                inside(i, j + 1),
            ];
            let edges = [
                Edge::Horizontal(i, j),
                Edge::Vertical(i + 1, j),
                Edge::Horizontal(i, j + 1),
                Edge::Vertical(i, j),
            ];
            for n in 0..4 {
                // Edge n runs from corner n to corner n+1: leaving the inside there, the segment
                // goes to the entering edge just before it, n-1 (in a saddle cell this keeps the
                // two inside corners apart).
                if corners[n] && !corners[(n + 1) % 4] {
                    let entering = (n + 3) % 4;
                    let mut e = entering;
                    while corners[e] || !corners[(e + 1) % 4] {
                        e = (e + 3) % 4;
                    }
                    next.insert(edges[n], edges[e]);
                }
            }
        }
    }
    // Loops walked from their first crossing in index order, so the output is reproducible.
    let mut starts: Vec<Edge> = next.keys().copied().collect();
    starts.sort_by(|a, b| a.point().partial_cmp(&b.point()).expect("finite"));
    let mut loops = Vec::new();
    for start in starts {
        let mut points = Vec::new();
        let mut at = start;
        while let Some(to) = next.remove(&at) {
            points.push(at.point());
            at = to;
        }
        if !points.is_empty() {
            loops.push(without_straight_runs(points));
        }
    }
    // Deterministic order: by the first point.
    loops.sort_by(|a, b| a[0].partial_cmp(&b[0]).expect("finite"));
    loops
}

/// A closed polygon without the points where it runs straight on.
fn without_straight_runs(points: Vec<[f64; 2]>) -> Vec<[f64; 2]> {
    let n = points.len();
    let kept: Vec<[f64; 2]> = (0..n)
        .filter(|&k| {
            let (a, b, c) = (points[(k + n - 1) % n], points[k], points[(k + 1) % n]);
            let cross = (b[0] - a[0]) * (c[1] - b[1]) - (b[1] - a[1]) * (c[0] - b[0]);
            cross.abs() > 1e-12
        })
        .map(|k| points[k])
        .collect();
    if kept.len() >= 3 { kept } else { points }
}

/// The closed planar contours (LPS mm) of `mask` on `geometry`, one set per slice k (in the
/// plane of the slice's voxel centres).
pub fn mask_contours(mask: &[bool], geometry: &Geometry) -> Vec<(usize, Vec<Vec<DVec3>>)> {
    let [nx, ny, nz] = geometry.size;
    (0..nz)
        .filter_map(|k| {
            let plane = &mask[k * nx * ny..(k + 1) * nx * ny];
            if !plane.iter().any(|&v| v) {
                return None;
            }
            let loops = mask_boundaries(plane, nx, ny)
                .into_iter()
                .map(|points| {
                    points
                        .iter()
                        .map(|&[i, j]| geometry.index_to_lps(DVec3::new(i, j, k as f64)))
                        .collect()
                })
                .collect();
            Some((k, loops))
        })
        .collect()
}

/// Write `rois` (masks on `geometry`) as an RT structure set on `reference`'s frame of
/// reference; returns the number of contours written.
pub fn write_structure_set(
    path: &Path,
    geometry: &Geometry,
    rois: &[RoiMask],
    reference: &ImageReference,
    label: &str,
) -> Result<usize, WriteError> {
    let refuse = |problem: String| WriteError::refused(path, problem);
    let [nx, ny, nz] = geometry.size;
    if let Some(roi) = rois.iter().find(|r| r.mask.len() != nx * ny * nz) {
        return Err(refuse(format!(
            "segment {:?} has {} voxels but the grid {}x{}x{} has {}",
            roi.name,
            roi.mask.len(),
            nx,
            ny,
            nz,
            nx * ny * nz
        )));
    }
    if !reference.slices.is_empty() && reference.slices.len() != nz {
        return Err(refuse(format!(
            "the referenced series has {} images for {nz} slices",
            reference.slices.len()
        )));
    }
    let instance = new_uid();
    let (date, time) = now();
    let mut obj = InMemDicomObject::new_empty();
    for element in [
        text(tags::SOP_CLASS_UID, VR::UI, uids::RT_STRUCTURE_SET_STORAGE),
        text(tags::SOP_INSTANCE_UID, VR::UI, &instance),
        text(tags::OPERATORS_NAME, VR::PN, ""),
        text(tags::STRUCTURE_SET_LABEL, VR::SH, label),
        text(tags::STRUCTURE_SET_DATE, VR::DA, &date),
        text(tags::STRUCTURE_SET_TIME, VR::TM, &time),
    ]
    .into_iter()
    .chain(derived_object_elements(
        reference,
        "RTSTRUCT",
        "1",
        (&date, &time),
    )) {
        obj.put(element);
    }
    let image_item = |k: usize| -> Vec<InMemDicomObject> {
        reference
            .slices
            .get(k)
            .map(|(class, instance)| {
                item(vec![
                    text(tags::REFERENCED_SOP_CLASS_UID, VR::UI, class),
                    text(tags::REFERENCED_SOP_INSTANCE_UID, VR::UI, instance),
                ])
            })
            .into_iter()
            .collect()
    };
    let mut frame = vec![text(
        tags::FRAME_OF_REFERENCE_UID,
        VR::UI,
        &reference.frame_of_reference,
    )];
    if !reference.slices.is_empty() {
        let series = item(vec![
            text(tags::SERIES_INSTANCE_UID, VR::UI, &reference.series),
            sequence(
                tags::CONTOUR_IMAGE_SEQUENCE,
                (0..nz).flat_map(image_item).collect(),
            ),
        ]);
        let study = item(vec![
            // Detached Study Management, as structure sets reference their study.
            text(
                tags::REFERENCED_SOP_CLASS_UID,
                VR::UI,
                "1.2.840.10008.3.1.2.3.1",
            ),
            text(tags::REFERENCED_SOP_INSTANCE_UID, VR::UI, &reference.study),
            sequence(tags::RT_REFERENCED_SERIES_SEQUENCE, vec![series]),
        ]);
        frame.push(sequence(tags::RT_REFERENCED_STUDY_SEQUENCE, vec![study]));
    }
    obj.put(sequence(
        tags::REFERENCED_FRAME_OF_REFERENCE_SEQUENCE,
        vec![item(frame)],
    ));
    let mut structure_rois = Vec::new();
    let mut roi_contours = Vec::new();
    let mut observations = Vec::new();
    let mut written = 0;
    for (n, roi) in rois.iter().enumerate() {
        let number = (n + 1).to_string();
        structure_rois.push(item(vec![
            text(tags::ROI_NUMBER, VR::IS, &number),
            text(
                tags::REFERENCED_FRAME_OF_REFERENCE_UID,
                VR::UI,
                &reference.frame_of_reference,
            ),
            text(tags::ROI_NAME, VR::LO, roi.name),
            text(tags::ROI_GENERATION_ALGORITHM, VR::CS, "SEMIAUTOMATIC"),
        ]));
        let mut contours = Vec::new();
        for (k, loops) in mask_contours(roi.mask, geometry) {
            for points in loops {
                let data: Vec<String> = points
                    .iter()
                    .flat_map(|p| [p.x, p.y, p.z].map(|v| decimal(v, 4)))
                    .collect();
                let mut elements = vec![];
                let images = image_item(k);
                if !images.is_empty() {
                    elements.push(sequence(tags::CONTOUR_IMAGE_SEQUENCE, images));
                }
                elements.extend([
                    text(tags::CONTOUR_GEOMETRIC_TYPE, VR::CS, "CLOSED_PLANAR"),
                    text(
                        tags::NUMBER_OF_CONTOUR_POINTS,
                        VR::IS,
                        &points.len().to_string(),
                    ),
                    DataElement::new(
                        tags::CONTOUR_DATA,
                        VR::DS,
                        PrimitiveValue::Strs(data.into()),
                    ),
                ]);
                contours.push(item(elements));
            }
        }
        written += contours.len();
        roi_contours.push(item(vec![
            DataElement::new(
                tags::ROI_DISPLAY_COLOR,
                VR::IS,
                PrimitiveValue::Strs(roi.colour.map(|c| c.to_string()).to_vec().into()),
            ),
            sequence(tags::CONTOUR_SEQUENCE, contours),
            text(tags::REFERENCED_ROI_NUMBER, VR::IS, &number),
        ]));
        observations.push(item(vec![
            text(tags::OBSERVATION_NUMBER, VR::IS, &number),
            text(tags::REFERENCED_ROI_NUMBER, VR::IS, &number),
            text(tags::RTROI_INTERPRETED_TYPE, VR::CS, ""),
            text(tags::ROI_INTERPRETER, VR::PN, ""),
        ]));
    }
    obj.put(sequence(tags::STRUCTURE_SET_ROI_SEQUENCE, structure_rois));
    obj.put(sequence(tags::ROI_CONTOUR_SEQUENCE, roi_contours));
    obj.put(sequence(tags::RTROI_OBSERVATIONS_SEQUENCE, observations));
    write_object(obj, path, uids::RT_STRUCTURE_SET_STORAGE, &instance)?;
    Ok(written)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Whether (x, y) lies inside an odd number of the loops (the even-odd rule).
    fn even_odd(loops: &[Vec<[f64; 2]>], x: f64, y: f64) -> bool {
        let mut inside = false;
        for points in loops {
            for n in 0..points.len() {
                let (a, b) = (points[n], points[(n + 1) % points.len()]);
                if (a[1] > y) != (b[1] > y) {
                    let cross = a[0] + (y - a[1]) / (b[1] - a[1]) * (b[0] - a[0]);
                    if x < cross {
                        inside = !inside;
                    }
                }
            }
        }
        inside
    }

    #[test]
    fn islands_holes_and_diagonal_neighbours_fill_back_to_the_mask_by_the_even_odd_rule() {
        // A ring (an island with a hole holding another island), a lone pixel touching a
        // corner of another pixel diagonally, and a pixel on the grid's edge.
        let rows = [
            "#######...",
            "#.....#...",
            "#.###.#.#.",
            "#.###.#..#",
            "#.....#...",
            "#######..#",
        ];
        let (width, height) = (rows[0].len(), rows.len());
        let mask: Vec<bool> = rows
            .iter()
            .flat_map(|r| r.chars().map(|c| c == '#'))
            .collect();
        let loops = mask_boundaries(&mask, width, height);
        // Ring outside, ring hole, inner block, the two diagonal pixels, the edge pixel.
        assert_eq!(loops.len(), 6, "{loops:?}");
        for j in 0..height {
            for i in 0..width {
                assert_eq!(
                    even_odd(&loops, i as f64, j as f64),
                    mask[i + width * j],
                    "pixel ({i}, {j})"
                );
            }
        }
        // Straight runs keep only their corners and the diagonal cuts: the ring's outer
        // boundary is a 7x6 block's 8 points.
        assert!(loops.iter().any(|l| l.len() == 8));
    }
}
