//! `medxr segment`: one segment from a threshold or a grown region, cleaned up, appended to a
//! Slicer segmentation file, with its measurements.

use crate::cli::SegmentArgs;
use glam::DVec3;
use medxr_segmentation::grow::{Accept, region_grow};
use medxr_segmentation::io::{read_labels, write_seg_nrrd};
use medxr_segmentation::measure::segment_stats;
use medxr_segmentation::{Connectivity, LabelMap, Overwrite, components, morphology, threshold};
use medxr_volume::Volume;

fn interval(text: &str, what: &str) -> Result<(f64, f64), String> {
    let [lo, hi] = crate::cli::numbers::<2>(text, what, ':')?;
    if lo > hi {
        return Err(format!("{what}: the interval {lo}:{hi} is empty"));
    }
    Ok((lo, hi))
}

fn triple(text: &str, what: &str) -> Result<DVec3, String> {
    crate::cli::numbers::<3>(text, what, ',').map(DVec3::from)
}

/// The segment's mask as the flags ask: the region, opened, its largest island, closed, filled.
fn mask(args: &SegmentArgs, volume: &Volume) -> Result<Vec<bool>, String> {
    let g = &volume.geometry;
    let connectivity = match args.connectivity {
        crate::cli::ConnectivityArg::Six => Connectivity::Six,
        crate::cli::ConnectivityArg::TwentySix => Connectivity::TwentySix,
    };
    let mut mask = match (&args.threshold, &args.grow) {
        (Some(range), _) if range == "otsu" => {
            let t = threshold::otsu(volume).ok_or("otsu: the volume has a single value")?;
            println!("Otsu threshold: {t:.1} {}", volume.modality.unit());
            threshold::threshold(volume, t, f64::INFINITY)
        }
        (Some(range), _) => {
            let (lo, hi) = interval(range, "--threshold")?;
            threshold::threshold(volume, lo, hi)
        }
        (None, Some(spec)) => {
            let (seed, range) = spec
                .split_once(':')
                .ok_or_else(|| format!("--grow: expected X,Y,Z:LO:HI, got {spec:?}"))?;
            let seed_mm = triple(seed, "--grow seed")?;
            let (lo, hi) = interval(range, "--grow")?;
            let seed = g.nearest_voxel(seed_mm).ok_or_else(|| {
                format!(
                    "--grow: the seed ({}, {}, {}) mm is outside the volume",
                    seed_mm.x, seed_mm.y, seed_mm.z
                )
            })?;
            region_grow(
                volume,
                &[seed],
                Accept::Interval { lo, hi },
                connectivity,
                None,
            )
            .map_err(|e| format!("--grow: {e}"))?
        }
        (None, None) => return Err("give --threshold or --grow".into()),
    };
    if let Some(r) = args.open {
        mask = morphology::open(&mask, g.size, g.spacing, r);
    }
    if args.keep_largest {
        mask = components::keep_largest(&mask, g.size, connectivity);
    }
    if let Some(r) = args.close {
        mask = morphology::close(&mask, g.size, g.spacing, r);
    }
    if args.fill_holes {
        mask = morphology::fill_holes(&mask, g.size);
    }
    Ok(mask)
}

/// Build the segment, append it to `--out` and describe what was done.
pub fn run(args: &SegmentArgs, volume: &Volume) -> Result<String, String> {
    let out = &args.out;
    if !out
        .to_string_lossy()
        .to_ascii_lowercase()
        .ends_with(".seg.nrrd")
    {
        return Err(format!(
            "{}: the output must be a Slicer segmentation (.seg.nrrd)",
            out.display()
        ));
    }
    if let Some(input) = &args.source.path
        && super::overwrites(out, input)
    {
        return Err(format!(
            "{}: refusing to overwrite the input",
            out.display()
        ));
    }
    for (flag, r) in [("--open", args.open), ("--close", args.close)] {
        if r.is_some_and(|r| !(r.is_finite() && r > 0.0)) {
            return Err(format!(
                "{flag}: the radius must be a positive number of mm"
            ));
        }
    }
    let color = args
        .color
        .as_deref()
        .map(|c| triple(c, "--color"))
        .transpose()?;
    if color.is_some_and(|c| c.min_element() < 0.0 || c.max_element() > 1.0) {
        return Err("--color: components are in [0, 1]".into());
    }
    let mut map = if out.exists() {
        read_labels(out, Some(&volume.geometry)).map_err(String::from)?
    } else {
        LabelMap::new(&volume.geometry)
    };
    if map.segment_named(&args.name).is_some() {
        return Err(format!(
            "{}: there is already a segment named {:?}",
            out.display(),
            args.name
        ));
    }
    let mask = mask(args, volume)?;
    let value = map.add_segment(&args.name, color.map(|c| c.as_vec3().to_array()))?;
    let before = map.labels().to_vec();
    map.set_mask(value, &mask, Overwrite::Others, "segment");
    let taken = before
        .iter()
        .zip(map.labels())
        .filter(|(b, a)| **b != 0 && **a == value)
        .count();
    write_seg_nrrd(&map, out)?;
    let s = segment_stats(map.labels(), value, volume);
    let unit = match volume.modality.unit() {
        "" => "value",
        unit => unit,
    };
    let mut report = format!(
        "segment {:?} (label {value}): {} voxels, {:.3} ml",
        args.name, s.voxels, s.volume_ml
    );
    if let (Some(e), Some((lo, hi))) = (s.extent, s.bounds_lps) {
        report += &format!(
            "\n  voxels ({}..{}, {}..{}, {}..{}), LPS ({:.1}, {:.1}, {:.1}) to ({:.1}, {:.1}, {:.1}) mm\n  {unit} mean {:.1}, min {:.1}, max {:.1}",
            e.min[0],
            e.max[0],
            e.min[1],
            e.max[1],
            e.min[2],
            e.max[2],
            lo.x,
            lo.y,
            lo.z,
            hi.x,
            hi.y,
            hi.z,
            s.mean,
            s.min,
            s.max
        );
    }
    if taken > 0 {
        report += &format!("\n  took {taken} voxels from other segments");
    }
    report += &format!(
        "\nwrote {} ({} segments)",
        out.display(),
        map.segments().len()
    );
    Ok(report)
}

/// A 512x512x100 CT (0.7 x 0.5 x 3 mm) sampled from the phantom's anatomy: the size the
/// Segment Editor's live-feedback target is set for.
pub fn bench_ct() -> Volume {
    medxr_volume::phantom::sampled([512, 512, 100], DVec3::new(0.7, 0.5, 3.0))
}

/// Time each step of an edit as the app performs it, median of five runs each.
pub fn bench(volume: &Volume) -> Result<(), String> {
    use medxr_segmentation::brush;
    use medxr_segmentation::surface::segment_surface;
    use medxr_slicing::overlay::{OverlayKind, reslice_overlay};
    use medxr_volume::phantom::anatomy;
    use std::time::Instant;
    let g = &volume.geometry;
    let [nx, ny, nz] = g.size;
    println!("volume {nx}x{ny}x{nz} ({})", volume.description);
    let median = |name: &str, f: &mut dyn FnMut() -> String| {
        let mut seconds = Vec::new();
        let mut note = String::new();
        for _ in 0..5 {
            let start = Instant::now();
            note = f();
            seconds.push(start.elapsed().as_secs_f64());
        }
        seconds.sort_by(f64::total_cmp);
        println!(
            "{name}_seconds {:.5}{}",
            seconds[2],
            if note.is_empty() {
                String::new()
            } else {
                format!("  ({note})")
            }
        );
    };
    let seed = |lps: DVec3| {
        g.lps_to_index(lps)
            .round()
            .clamp(DVec3::ZERO, g.max_index())
            .to_array()
            .map(|v| v as usize)
    };
    let mut map = LabelMap::new(g);
    let tumour = map.add_segment("tumour", None)?;
    let lung = map.add_segment("lung", None)?;
    let grow = |at: DVec3, lo: f64, hi: f64| {
        region_grow(
            volume,
            &[seed(at)],
            Accept::Interval { lo, hi },
            Connectivity::Six,
            None,
        )
    };
    let tumour_mask = grow(anatomy::TUMOUR_CENTER, -500.0, 3071.0)?;
    let lung_mask = grow(
        anatomy::RIGHT_LUNG_CENTER + DVec3::new(0.0, -30.0, 0.0),
        -900.0,
        -700.0,
    )?;
    let count = |m: &[bool]| format!("{} voxels", m.iter().filter(|&&b| b).count());
    median("grow_tumour", &mut || {
        grow(anatomy::TUMOUR_CENTER, -500.0, 3071.0)
            .map(|m| count(&m))
            .unwrap_or_default()
    });
    median("grow_lung", &mut || {
        grow(
            anatomy::RIGHT_LUNG_CENTER + DVec3::new(0.0, -30.0, 0.0),
            -900.0,
            -700.0,
        )
        .map(|m| count(&m))
        .unwrap_or_default()
    });
    // Alternately the grown lung and nothing, so every run changes 1.6 M voxels.
    let empty = vec![false; lung_mask.len()];
    let mut run = 0;
    median("set_segment_with_undo_record", &mut || {
        run += 1;
        let mask = if run % 2 == 1 { &lung_mask } else { &empty };
        format!(
            "{} voxels changed",
            map.set_mask(lung, mask, Overwrite::Others, "grow")
                .changed_voxels
        )
    });
    map.set_mask(lung, &lung_mask, Overwrite::Others, "grow");
    map.set_mask(tumour, &tumour_mask, Overwrite::Others, "grow");
    let mut dab = 0;
    median("brush_dab_5mm", &mut || {
        dab += 1;
        // Dabs 12 mm apart down the lung: each paints fresh voxels.
        let cells = brush::sphere(
            g,
            anatomy::RIGHT_LUNG_CENTER + DVec3::new(0.0, 0.0, 12.0 * dab as f64),
            5.0,
        );
        format!(
            "{} voxels painted",
            map.paint(tumour, &cells, Overwrite::Others, "dab")
                .changed_voxels
        )
    });
    median("undo_redo", &mut || {
        map.undo();
        map.redo();
        String::new()
    });
    let kind = OverlayKind::Labels {
        colors: map
            .segments()
            .iter()
            .map(|s| (s.value as i64, s.color))
            .collect(),
        opacity: Vec::new(),
    };
    // The slices' grey images stay; an edit re-samples only the labels on their pixels.
    let images: Vec<_> = medxr_slicing::Orientation::ALL
        .into_iter()
        .map(|orientation| {
            let plane = medxr_slicing::SlicePlane::standard(
                g,
                orientation,
                anatomy::TUMOUR_CENTER.dot(orientation.normal()),
            );
            medxr_slicing::reslice(
                volume,
                &plane,
                medxr_slicing::native_pixel_size(g, plane.u, plane.v),
            )
        })
        .collect();
    median("overlay_refresh_3_planes", &mut || {
        let labels = map.to_volume();
        images
            .iter()
            .for_each(|image| drop(reslice_overlay(&labels, &kind, image)));
        String::new()
    });
    median("surface_tumour", &mut || {
        format!(
            "{} triangles",
            segment_surface(&map, tumour).triangles.len()
        )
    });
    median("surface_lung", &mut || {
        format!("{} triangles", segment_surface(&map, lung).triangles.len())
    });
    median("close_3mm_lung", &mut || {
        let closed = medxr_segmentation::morphology::close(&lung_mask, g.size, g.spacing, 3.0);
        format!("{} voxels", closed.iter().filter(|&&m| m).count())
    });
    Ok(())
}
