//! The embedded phantom's anatomy as a label map: one segment per structure, so lessons and
//! tests can name and point at its structures.

use crate::labelmap::{LabelMap, SegmentInfo};
use glam::DVec3;
use medxr_volume::phantom::{self, Structure};
use rayon::prelude::*;

/// Display colour of each labelled structure (sRGB).
fn color(structure: Structure) -> [f32; 3] {
    match structure {
        Structure::Air => [0.0, 0.0, 0.0],
        Structure::Couch => [0.55, 0.55, 0.6],
        Structure::Fat => [0.9, 0.8, 0.55],
        Structure::Muscle => [0.75, 0.35, 0.3],
        Structure::Lung => [0.55, 0.75, 0.9],
        Structure::Airway => [0.35, 0.6, 0.95],
        Structure::Myocardium => [0.8, 0.25, 0.3],
        Structure::BloodPool => [0.9, 0.1, 0.15],
        Structure::VertebralCortex => [0.95, 0.92, 0.82],
        Structure::VertebralMarrow => [0.85, 0.7, 0.55],
        Structure::Disc => [0.5, 0.75, 0.6],
        Structure::Rib => [0.9, 0.88, 0.78],
        Structure::Tumour => [0.95, 0.75, 0.1],
    }
}

/// The phantom's structures (all but air) labelled on its grid, named as `Structure::name`.
pub fn labels() -> LabelMap {
    let g = phantom::geometry();
    let [nx, ny, _] = g.size;
    let value_of = |s: Structure| {
        Structure::ALL
            .iter()
            .position(|&t| t == s)
            .expect("every structure is listed") as u8
    };
    let labels: Vec<u8> = (0..g.voxel_count())
        .into_par_iter()
        .map(|n| {
            value_of(phantom::structure_at(g.index_to_lps(DVec3::new(
                (n % nx) as f64,
                ((n / nx) % ny) as f64,
                (n / (nx * ny)) as f64,
            ))))
        })
        .collect();
    let segments = Structure::ALL[1..]
        .iter()
        .map(|&s| SegmentInfo {
            id: format!("Segment_{}", value_of(s)),
            name: s.name().to_string(),
            color: color(s),
            value: value_of(s),
        })
        .collect();
    LabelMap::from_parts(g, labels, segments).expect("every phantom label has a segment")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_phantom_labels_name_its_structures_where_they_are() {
        let map = labels();
        assert_eq!(map.segments().len(), 12);
        assert_eq!(
            map.segment_at(phantom::anatomy::TUMOUR_CENTER)
                .map(|s| s.name.as_str()),
            Some("tumour")
        );
        assert_eq!(
            map.segment_at(DVec3::new(80.0, -5.0, 35.0))
                .map(|s| s.name.as_str()),
            Some("lung")
        );
        assert_eq!(
            map.segment_at(DVec3::new(0.0, -150.0, 0.0)),
            None,
            "air in front of the chest"
        );
        assert_eq!(map.segment_at(DVec3::splat(1e4)), None);
    }
}
