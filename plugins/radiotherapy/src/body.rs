//! Masks by region growing (the paper's section 5.4) and the body surface: background air grown
//! from the volume's corners, the body as the largest connected rest (which leaves the couch
//! behind), the airway grown from a picked point; the skin as a sub-voxel isosurface of the CT
//! inside the body mask, or from the EXTERNAL/BODY contours of a structure set.

use crate::structures::PlanarStructure;
use glam::DVec3;
use medxr_mesh::Mesh;
use medxr_segmentation::components::keep_largest;
use medxr_segmentation::grow::{Accept, GrowError, region_grow};
use medxr_segmentation::morphology::{dilate, erode};
use medxr_segmentation::{Connectivity, IndexBox};
use medxr_volume::rt::StructureSet;
use medxr_volume::{Modality, Rescale, Volume, Voxels};

/// Skin threshold (HU): half-way between air and fat, where treatment planning systems draw the
/// external contour.
pub const SKIN_HU: f64 = -500.0;

/// Settings of the body mask.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BodyOptions {
    pub skin_hu: f64,
    /// Erode by this much before keeping the largest piece (then grow back inside the original),
    /// to cut thin bridges between the body and the couch or immobilisation devices; 0 skips it.
    pub bridge_cut_mm: f64,
}

impl Default for BodyOptions {
    fn default() -> Self {
        Self {
            skin_hu: SKIN_HU,
            bridge_cut_mm: 0.0,
        }
    }
}

/// A body that cannot be found or changed as asked.
#[derive(Debug, thiserror::Error)]
pub enum BodyError {
    #[error("no corner of the volume is air (below {0} HU), so the background cannot be grown")]
    NoAirCorner(f64),
    #[error("the volume holds no body (every voxel is background air)")]
    NoBody,
    #[error("the airway seed ({:.1}, {:.1}, {:.1}) mm is outside the volume", .0[0], .0[1], .0[2])]
    SeedOutside([f64; 3]),
    #[error(
        "the airway seed voxel {seed:?} is {value:.0} HU, outside the airway range {lo}..{hi} HU"
    )]
    SeedValue {
        seed: [usize; 3],
        value: f64,
        lo: f64,
        hi: f64,
    },
    #[error("a skin depth of {0} mm is outside 0..100 mm")]
    SkinDepth(f64),
    #[error(
        "the structure set has no body outline ROI (named one of {}); it has: {}",
        BODY_ROI_NAMES.join(", "),
        .0.join(", ")
    )]
    NoOutline(Vec<String>),
    #[error(transparent)]
    Grow(#[from] GrowError),
    #[error(transparent)]
    Volume(#[from] medxr_volume::VolumeError),
    #[error(transparent)]
    Structure(#[from] crate::structures::StructureError),
}

medxr_volume::error_messages!(BodyError);

/// The air around the patient: voxels below `skin_hu` 6-connected to any corner of the volume
/// that is itself air.
pub fn background(ct: &Volume, skin_hu: f64) -> Result<Vec<bool>, BodyError> {
    let [nx, ny, nz] = ct.geometry.size;
    let seeds: Vec<[usize; 3]> = [0, nx - 1]
        .into_iter()
        .flat_map(|i| [0, ny - 1].into_iter().map(move |j| (i, j)))
        .flat_map(|(i, j)| [0, nz - 1].into_iter().map(move |k| [i, j, k]))
        .filter(|&[i, j, k]| ct.value(i, j, k) < skin_hu)
        .collect();
    if seeds.is_empty() {
        return Err(BodyError::NoAirCorner(skin_hu));
    }
    region_grow(
        ct,
        &seeds,
        Accept::Interval {
            lo: f64::NEG_INFINITY,
            hi: skin_hu,
        },
        Connectivity::Six,
        None,
    )
    .map_err(BodyError::Grow)
}

/// The patient's body: everything not background, reduced to its largest connected piece (the
/// couch and other separate objects drop out). Lungs and airways stay inside.
pub fn body_mask(ct: &Volume, options: &BodyOptions) -> Result<Vec<bool>, BodyError> {
    let g = &ct.geometry;
    let outside = background(ct, options.skin_hu)?;
    let candidate: Vec<bool> = outside.iter().map(|b| !b).collect();
    let body = if options.bridge_cut_mm > 0.0 {
        let core = keep_largest(
            &erode(&candidate, g.size, g.spacing, options.bridge_cut_mm),
            g.size,
            Connectivity::Six,
        );
        let grown = dilate(&core, g.size, g.spacing, options.bridge_cut_mm);
        grown
            .iter()
            .zip(&candidate)
            .map(|(a, b)| *a && *b)
            .collect()
    } else {
        candidate
    };
    let body = keep_largest(&body, g.size, Connectivity::Six);
    if !body.iter().any(|b| *b) {
        return Err(BodyError::NoBody);
    }
    Ok(body)
}

/// Airway or lung air grown 6-connected from a picked LPS point within `[lo, hi]` HU, then dilated
/// by `dilate_mm` (to cover the partial-volume rim, as the paper dilates its background volume).
pub fn airway_mask(
    ct: &Volume,
    seed_lps: DVec3,
    (lo, hi): (f64, f64),
    dilate_mm: f64,
) -> Result<Vec<bool>, BodyError> {
    let g = &ct.geometry;
    let seed = g
        .nearest_voxel(seed_lps)
        .ok_or(BodyError::SeedOutside(seed_lps.to_array()))?;
    let value = ct.value(seed[0], seed[1], seed[2]);
    if !(lo..=hi).contains(&value) {
        return Err(BodyError::SeedValue {
            seed,
            value,
            lo,
            hi,
        });
    }
    let grown = region_grow(
        ct,
        &[seed],
        Accept::Interval { lo, hi },
        Connectivity::Six,
        None,
    )?;
    Ok(if dilate_mm > 0.0 {
        dilate(&grown, g.size, g.spacing, dilate_mm)
    } else {
        grown
    })
}

/// The value the skin is traced on: the CT inside the body raised above the skin level (enclosed
/// air such as lungs counts as body), and outside it the room air as scanned (its partial-volume
/// rim keeps the crossing sub-voxel) with anything denser (couch, devices) read as air.
pub fn skin_value(hu: f64, in_body: bool, skin_hu: f64) -> f64 {
    if in_body {
        hu.max(skin_hu + 1.0)
    } else if hu <= skin_hu {
        hu
    } else {
        (skin_hu - 1.0).min(-1000.0)
    }
}

/// The skin: the isosurface at `skin_hu` of [`skin_value`]s, so the surface is sub-voxel accurate,
/// single and couch-free. Extracted over the body's extent.
pub fn body_surface(ct: &Volume, body: &[bool], skin_hu: f64) -> Mesh {
    let g = &ct.geometry;
    let Some(extent) = IndexBox::of_mask(g.size, |n| body[n]) else {
        return Mesh::default();
    };
    // One voxel of air around the extent closes the surface where the body meets the grid's border.
    let grid = extent.padded_grid(g);
    let size = grid.size;
    let mut values = vec![skin_value(f64::INFINITY, false, skin_hu) as f32; grid.voxel_count()];
    for k in 1..size[2] - 1 {
        for j in 1..size[1] - 1 {
            for i in 1..size[0] - 1 {
                let (si, sj, sk) = (
                    extent.min[0] + i - 1,
                    extent.min[1] + j - 1,
                    extent.min[2] + k - 1,
                );
                let n = g.linear_index(si, sj, sk);
                values[grid.linear_index(i, j, k)] =
                    skin_value(ct.value(si, sj, sk), body[n], skin_hu) as f32;
            }
        }
    }
    let sub = Volume::new(
        grid,
        Voxels::F32(values),
        Rescale::IDENTITY,
        Modality::Ct,
        "body",
    )
    .expect("values match the grid");
    medxr_mesh::isosurface(&sub, skin_hu)
}

/// The volume with its outer `depth_mm` of body read as air: the background grown from the
/// corners, dilated by `depth_mm`, set to the volume's lowest value. Volume rendering then shows
/// what lies under the skin (the paper's section 5.5.1, where the dilated background gets zero
/// opacity).
pub fn strip_skin(ct: &Volume, depth_mm: f64) -> Result<Volume, BodyError> {
    if !(0.0..=100.0).contains(&depth_mm) {
        return Err(BodyError::SkinDepth(depth_mm));
    }
    let g = &ct.geometry;
    let outside = dilate(&background(ct, SKIN_HU)?, g.size, g.spacing, depth_mm);
    let air = ct.stats().min;
    let [nx, ny, _] = g.size;
    let values = (0..g.voxel_count())
        .map(|n| {
            if outside[n] {
                air as f32
            } else {
                ct.value(n % nx, (n / nx) % ny, n / (nx * ny)) as f32
            }
        })
        .collect();
    let mut stripped = Volume::new(
        g.clone(),
        Voxels::F32(values),
        Rescale::IDENTITY,
        ct.modality,
        format!("{} without {depth_mm} mm of skin", ct.description),
    )?;
    stripped.inverted_display = ct.inverted_display;
    Ok(stripped)
}

/// Names planning systems give the body outline.
const BODY_ROI_NAMES: [&str; 5] = ["external", "body", "skin", "outline", "patient"];

/// Whether an ROI's name is one planning systems give the body outline (ignoring case).
pub fn is_body_outline(name: &str) -> bool {
    BODY_ROI_NAMES.contains(&name.trim().to_lowercase().as_str())
}

/// The body surface from a structure set's EXTERNAL/BODY ROI (the first whose name matches, ignoring
/// case): the closed surface around its contour slabs, whatever its contours do (islands, holes,
/// branches), with the contours that were skipped or repaired.
pub fn body_from_structures(set: &StructureSet) -> Result<(PlanarStructure, Mesh), BodyError> {
    let structure = PlanarStructure::from_roi(&set.rois[body_roi(set)?])?;
    let mesh = structure.surface(structure.default_pixel_mm());
    Ok((structure, mesh))
}

/// Where the body outline (BODY, EXTERNAL, ...) is among the set's ROIs.
pub fn body_roi(set: &StructureSet) -> Result<usize, BodyError> {
    set.rois
        .iter()
        .position(|r| is_body_outline(&r.name))
        .ok_or_else(|| BodyError::NoOutline(set.rois.iter().map(|r| r.name.clone()).collect()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use medxr_volume::phantom::{self, Structure};

    #[test]
    fn the_phantom_body_mask_is_the_torso_without_the_couch() {
        let ct = phantom::generate();
        let g = &ct.geometry;
        let body = body_mask(&ct, &BodyOptions::default()).unwrap();
        let mut wrong = 0;
        for n in 0..g.voxel_count() {
            let (i, j, k) = (
                n % g.size[0],
                (n / g.size[0]) % g.size[1],
                n / (g.size[0] * g.size[1]),
            );
            let s = phantom::structure_at(g.index_to_lps(DVec3::new(i as f64, j as f64, k as f64)));
            let expected = !matches!(s, Structure::Air | Structure::Couch);
            wrong += (body[n] != expected) as usize;
        }
        assert_eq!(
            wrong, 0,
            "lungs and airway inside, couch and room air outside"
        );
        let trachea = DVec3::new(0.0, -15.0, 130.0);
        let airway = airway_mask(&ct, trachea, (-1024.0, -500.0), 0.0).unwrap();
        assert!(airway[g.linear_index(160, 116, 115)]);
        let e = airway_mask(&ct, DVec3::ZERO, (-700.0, -500.0), 0.0).unwrap_err();
        assert!(
            e.to_string()
                .contains("outside the airway range -700..-500 HU"),
            "{e}"
        );
    }

    #[test]
    fn stripping_the_skin_clears_the_outer_layer_only() {
        let ct = phantom::generate();
        let stripped = strip_skin(&ct, 5.0).unwrap();
        let g = &ct.geometry;
        let at = |v: &Volume, p: DVec3| {
            let [i, j, k] = g.nearest_voxel(p).unwrap();
            v.value(i, j, k)
        };
        // Fat 2 mm under the front skin (y = -110) is gone; muscle 20 mm under it stays.
        assert_eq!(at(&stripped, DVec3::new(0.0, -108.0, 0.0)), -1000.0);
        assert_eq!(at(&ct, DVec3::new(0.0, -108.0, 0.0)), -100.0);
        assert_eq!(at(&stripped, DVec3::new(0.0, -90.0, 0.0)), 40.0);
        assert!(
            strip_skin(&ct, -1.0)
                .unwrap_err()
                .to_string()
                .contains("outside 0..100 mm")
        );
    }

    #[test]
    fn the_skin_surface_sits_on_the_torso_ellipse_and_contours_give_a_body() {
        let ct = phantom::generate();
        let body = body_mask(&ct, &BodyOptions::default()).unwrap();
        let skin = body_surface(&ct, &body, SKIN_HU);
        let (a, b) = phantom::anatomy::TORSO_SEMI_AXES;
        // Every vertex lies on the ellipse within what a point-sampled edge allows: the crossing
        // sits 5/9 of a 1.25 mm voxel from the air sample (-500 between -1000 and -100), so the true
        // edge can be up to 0.69 mm away along the grid line.
        let worst = skin
            .positions
            .iter()
            .filter(|p| p[2].abs() < 150.0)
            .map(|p| {
                let (x, y) = (p[0] as f64, p[1] as f64);
                // First-order distance to the ellipse: |F| / |grad F|.
                let f = (x / a).powi(2) + (y / b).powi(2) - 1.0;
                f.abs() / (2.0 * x / (a * a)).hypot(2.0 * y / (b * b))
            })
            .fold(0.0, f64::max);
        assert!(worst < 0.7, "worst {worst} mm");
        let set = StructureSet {
            label: "box".into(),
            frame_of_reference: None,
            rois: vec![medxr_volume::rt::Roi {
                number: 1,
                name: "BODY".into(),
                color: [0, 255, 0],
                contours: [-10.0, 0.0, 10.0]
                    .iter()
                    .map(|&z| medxr_volume::rt::Contour {
                        kind: medxr_volume::rt::ContourKind::ClosedPlanar,
                        points: vec![
                            DVec3::new(-50.0, -40.0, z),
                            DVec3::new(50.0, -40.0, z),
                            DVec3::new(50.0, 40.0, z),
                            DVec3::new(-50.0, 40.0, z),
                        ],
                    })
                    .collect(),
            }],
        };
        let (body, mesh) = body_from_structures(&set).unwrap();
        assert_eq!(body.name, "BODY");
        // Three 10 mm slabs: the ends flat half a slab out, the walls straight, the corners rounded
        // within a pixel.
        let v = medxr_mesh::measure::enclosed_volume(&mesh);
        assert!((v / (100.0 * 80.0 * 30.0) - 1.0).abs() < 5e-4, "{v}");
        // Shared, the outline is built once for two askers at the same time: the same surface.
        let shared = crate::structures::SharedStructures::new(set.clone());
        let index = body_roi(&shared.set).unwrap();
        let (first, second) = std::thread::scope(|scope| {
            let other = scope.spawn(|| shared.roi(index).unwrap());
            (shared.roi(index).unwrap(), other.join().unwrap())
        });
        assert!(std::sync::Arc::ptr_eq(&first.1, &second.1));
        assert_eq!(first.1.triangles, mesh.triangles);
        let none = StructureSet {
            rois: vec![],
            ..set
        };
        assert!(
            body_from_structures(&none)
                .unwrap_err()
                .to_string()
                .contains("no body outline ROI")
        );
    }
}
