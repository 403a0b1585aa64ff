//! Region growing on the embedded phantom (exact answer from its analytic anatomy) and on the
//! real chest CT against its tumour mask (skipped, saying why, when ../shared/data is absent).

use glam::DVec3;
use medxr_segmentation::grow::{Accept, region_grow};
use medxr_segmentation::io::read_labels;
use medxr_segmentation::measure::segment_stats;
use medxr_segmentation::morphology::{close, fill_holes};
use medxr_segmentation::{Connectivity, LabelMap, Overwrite};
use medxr_volume::masks::dice;
use medxr_volume::phantom::{self, Structure, anatomy};
use medxr_volume::{LoadOptions, open};

fn seed_index(geometry: &medxr_volume::Geometry, lps: DVec3) -> [usize; 3] {
    geometry
        .lps_to_index(lps)
        .round()
        .to_array()
        .map(|v| v as usize)
}

#[test]
fn growing_inside_the_phantom_tumour_with_lung_excluded_gives_exactly_the_tumour() {
    let ct = phantom::generate();
    let g = &ct.geometry;
    // Lung is -800 HU: anything from -500 HU up is accepted.
    let region = region_grow(
        &ct,
        &[seed_index(g, anatomy::TUMOUR_CENTER)],
        Accept::Interval {
            lo: -500.0,
            hi: 3071.0,
        },
        Connectivity::Six,
        None,
    )
    .unwrap();
    let mut expected = 0;
    for k in 0..g.size[2] {
        for j in 0..g.size[1] {
            for i in 0..g.size[0] {
                let at = g.index_to_lps(DVec3::new(i as f64, j as f64, k as f64));
                let tumour = phantom::structure_at(at) == Structure::Tumour;
                expected += tumour as usize;
                assert_eq!(
                    region[g.linear_index(i, j, k)],
                    tumour,
                    "voxel ({i}, {j}, {k})"
                );
            }
        }
    }
    let mut map = LabelMap::new(g);
    let value = map.add_segment("tumour", None).unwrap();
    map.set_mask(value, &region, Overwrite::Others, "grow");
    let stats = segment_stats(map.labels(), value, &ct);
    assert_eq!(stats.voxels, expected);
    let sphere_ml = 4.0 / 3.0 * std::f64::consts::PI * anatomy::TUMOUR_RADIUS.powi(3) / 1000.0;
    assert!(
        (stats.volume_ml - sphere_ml).abs() / sphere_ml < 0.05,
        "{} ml vs {sphere_ml} ml",
        stats.volume_ml
    );
    assert_eq!((stats.min, stats.max), (60.0, 60.0));
}

#[test]
fn undo_restores_the_label_volume_bit_for_bit_after_each_tool() {
    let ct = phantom::generate();
    let g = &ct.geometry;
    let mut map = LabelMap::new(g);
    let lung = map.add_segment("right lung", None).unwrap();
    let grown = region_grow(
        &ct,
        &[seed_index(
            g,
            anatomy::RIGHT_LUNG_CENTER + DVec3::new(0.0, -30.0, 0.0),
        )],
        Accept::Interval {
            lo: -900.0,
            hi: -700.0,
        },
        Connectivity::Six,
        None,
    )
    .unwrap();
    let mut snapshots = vec![map.labels().to_vec()];
    map.set_mask(lung, &grown, Overwrite::Others, "grow");
    snapshots.push(map.labels().to_vec());
    let closed = close(&map.mask(lung), g.size, g.spacing, 5.0);
    map.set_mask(lung, &closed, Overwrite::Others, "close 5 mm");
    snapshots.push(map.labels().to_vec());
    let filled = fill_holes(&map.mask(lung), g.size);
    map.set_mask(lung, &filled, Overwrite::Others, "fill holes");
    assert_ne!(map.labels(), &snapshots[2][..], "the tumour hole is filled");
    let [i, j, k] = seed_index(g, anatomy::TUMOUR_CENTER);
    let tumour_voxel = g.linear_index(i, j, k);
    assert_eq!(
        map.labels()[tumour_voxel],
        lung,
        "the tumour inside the lung is a hole of the lung mask"
    );
    while let Some(expected) = snapshots.pop() {
        map.undo();
        assert_eq!(map.labels(), &expected[..]);
    }
}

#[test]
fn growing_from_inside_the_chest_ct_tumour_reproduces_its_mask() {
    let Some(data) = medxr_volume::shared_data("ct-chest-nrrd") else {
        return;
    };
    let ct = open(&data.join("lung1_image.nrrd"), &LoadOptions::default()).unwrap();
    let truth = read_labels(&data.join("lung1_label.nrrd"), Some(&ct.geometry)).unwrap();
    // The centroid of the mask, and the interval reported in the README.
    let seed = DVec3::new(-21.67, -120.26, -612.5);
    let region = region_grow(
        &ct,
        &[seed_index(&ct.geometry, seed)],
        Accept::Interval {
            lo: -300.0,
            hi: 200.0,
        },
        Connectivity::Six,
        None,
    )
    .unwrap();
    let score = dice(&region, &truth.mask(1));
    println!(
        "Dice {score:.3}: {} grown voxels, {} in the mask",
        region.iter().filter(|&&m| m).count(),
        truth.labels().iter().filter(|&&l| l == 1).count()
    );
    assert!(score > 0.8, "Dice {score}");
}
