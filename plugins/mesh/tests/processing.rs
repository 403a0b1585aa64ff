//! Decimation, subdivision, components and holes on analytic surfaces, checked for topology and
//! geometry in mm.

use glam::{DVec3, Vec3};
use medxr_mesh::clip::{HalfSpace, clip};
use medxr_mesh::decimate::decimate;
use medxr_mesh::measure::{components, enclosed_volume, holes, keep_components, topology};
use medxr_mesh::metrics::surface_distances;
use medxr_mesh::subdivide::loop_subdivide;
use medxr_mesh::{Mesh, isosurface};
use medxr_volume::{Geometry, Modality, Rescale, Volume, Voxels};

mod common;

/// A cube of `size` 1 mm voxels centred on the origin whose value is `f(LPS point)`.
fn field(size: usize, f: impl Fn(DVec3) -> f64) -> Volume {
    common::field([size; 3], DVec3::splat(-(size as f64 - 1.0) / 2.0), f)
}

/// A 20 mm sphere (inside positive, so triangles face out).
fn sphere() -> Mesh {
    isosurface(&field(48, |p| 20.0 - p.length()), 0.0)
}

/// A torus of radii 14 and 5 mm around S.
fn torus() -> Mesh {
    isosurface(
        &field(44, |p| (p.x.hypot(p.y) - 14.0).hypot(p.z) - 5.0),
        0.0,
    )
}

/// V - E + F.
fn euler(mesh: &Mesh) -> i64 {
    let mut edges = std::collections::HashSet::new();
    for t in &mesh.triangles {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            edges.insert((a.min(b), a.max(b)));
        }
    }
    let used: std::collections::HashSet<u32> = mesh.triangles.iter().flatten().copied().collect();
    used.len() as i64 - edges.len() as i64 + mesh.triangles.len() as i64
}

fn radius_error(mesh: &Mesh) -> f64 {
    mesh.positions
        .iter()
        .map(|p| (Vec3::from_array(*p).length() as f64 - 20.0).abs())
        .fold(0.0, f64::max)
}

#[test]
fn decimating_a_sphere_to_a_tenth_keeps_it_closed_a_sphere_and_within_half_a_millimetre() {
    let full = sphere();
    let target = full.triangles.len() / 10;
    let small = decimate(&full, target);
    assert!(
        small.triangles.len() <= target && small.triangles.len() > target - 4,
        "{} for {target}",
        small.triangles.len()
    );
    assert!(topology(&small).is_closed_manifold());
    assert_eq!(euler(&small), 2);
    let d = surface_distances(&small, &full);
    println!(
        "{} -> {} triangles: Hausdorff {:.3} mm, mean {:.3} mm",
        full.triangles.len(),
        small.triangles.len(),
        d.hausdorff,
        d.mean
    );
    assert!(d.hausdorff < 0.5, "Hausdorff {} mm", d.hausdorff);
    assert!(radius_error(&small) < 0.6);
    let (v0, v1) = (enclosed_volume(&full), enclosed_volume(&small));
    assert!(
        v0 > 33_000.0,
        "outward triangles enclose the sphere's 33,510 mm³: {v0}"
    );
    assert!((v1 - v0).abs() / v0 < 0.01, "volume {v0:.0} -> {v1:.0} mm³");
}

#[test]
fn decimation_keeps_the_genus_of_a_torus_and_the_boundary_of_an_open_surface() {
    let t = torus();
    assert_eq!(euler(&t), 0);
    let small = decimate(&t, t.triangles.len() / 20);
    assert!(topology(&small).is_closed_manifold());
    assert_eq!(euler(&small), 0, "still one hole through it");

    // The upper half of the sphere: its rim must stay on the cutting plane.
    let half = clip(
        &sphere(),
        &[HalfSpace {
            normal: Vec3::Z,
            offset: 0.0,
        }],
    );
    let rim = holes(&half);
    assert_eq!(rim.len(), 1);
    let small = decimate(&half, half.triangles.len() / 8);
    let after = holes(&small);
    assert_eq!(after.len(), 1, "one rim, still open");
    for &v in &after[0].vertices {
        assert!(
            small.positions[v as usize][2].abs() < 1e-3,
            "rim vertex off the plane: {:?}",
            small.positions[v as usize]
        );
    }
    assert!((after[0].perimeter_mm - rim[0].perimeter_mm).abs() / rim[0].perimeter_mm < 0.02);
}

#[test]
fn loop_subdivision_quadruples_the_triangles_and_smooths_towards_the_sphere() {
    let coarse = decimate(&sphere(), 400);
    let fine = loop_subdivide(&coarse);
    assert_eq!(fine.triangles.len(), 4 * coarse.triangles.len());
    assert!(topology(&fine).is_closed_manifold());
    assert_eq!(euler(&fine), 2);
    // Loop's limit surface lies inside the control mesh; it stays within a millimetre here.
    assert!(radius_error(&fine) < 1.0, "{}", radius_error(&fine));
    // A flat square grid stays flat and its interior vertices stay where they are.
    let mut flat = Mesh::default();
    for j in 0..5 {
        for i in 0..5 {
            flat.positions.push([i as f32, j as f32, 0.0]);
        }
    }
    for j in 0..4u32 {
        for i in 0..4u32 {
            let a = i + 5 * j;
            flat.triangles.push([a, a + 1, a + 6]);
            flat.triangles.push([a, a + 6, a + 5]);
        }
    }
    let fine = loop_subdivide(&flat);
    assert!(fine.positions.iter().all(|p| p[2] == 0.0));
    assert_eq!(fine.positions[12], [2.0, 2.0, 0.0]);
}

#[test]
fn components_are_counted_kept_and_dropped_by_size() {
    let big = sphere();
    let small = isosurface(&field(20, |p| 5.0 - p.length()), 0.0);
    let mut both = big.clone();
    let offset = both.positions.len() as u32;
    both.positions
        .extend(small.positions.iter().map(|p| [p[0] + 60.0, p[1], p[2]]));
    both.normals.extend(small.normals.iter().copied());
    both.triangles
        .extend(small.triangles.iter().map(|t| t.map(|v| v + offset)));
    let (label, sizes) = components(&both);
    assert_eq!(sizes, vec![big.triangles.len(), small.triangles.len()]);
    assert!(label[..big.triangles.len()].iter().all(|&l| l == 0));
    assert_eq!(
        keep_components(&both, usize::MAX).triangles.len(),
        big.triangles.len()
    );
    assert_eq!(
        keep_components(&both, small.triangles.len())
            .triangles
            .len(),
        both.triangles.len()
    );
    assert_eq!(
        keep_components(&both, small.triangles.len() + 1)
            .positions
            .len(),
        big.positions.len()
    );
    assert!(holes(&both).is_empty());
}

/// The sphere with every vertex pushed along its normal by up to 0.3 mm (deterministic noise).
fn noisy_sphere() -> Mesh {
    let mut mesh = sphere();
    let mut state = 7u64;
    for (p, n) in mesh.positions.iter_mut().zip(&mesh.normals) {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        let amount = ((state >> 40) as f32 / (1u64 << 24) as f32 - 0.5) * 0.6;
        *p = (Vec3::from_array(*p) + Vec3::from_array(*n) * amount).to_array();
    }
    mesh
}

fn rms_radius_error(mesh: &Mesh) -> f64 {
    let sum: f64 = mesh
        .positions
        .iter()
        .map(|p| (Vec3::from_array(*p).length() as f64 - 20.0).powi(2))
        .sum();
    (sum / mesh.positions.len() as f64).sqrt()
}

#[test]
fn bilateral_smoothing_removes_noise_keeps_volume_and_keeps_a_box_square() {
    use medxr_mesh::smooth::{bilateral, laplacian, median_edge_length};
    let mut noisy = noisy_sphere();
    let before = rms_radius_error(&noisy);
    let v0 = enclosed_volume(&sphere());
    let sigma_d = 2.0 * median_edge_length(&noisy);
    bilateral(&mut noisy, sigma_d, 0.15, 2);
    let after = rms_radius_error(&noisy);
    println!("RMS radius error {before:.3} -> {after:.3} mm (sigma_d {sigma_d:.2} mm)");
    assert!(after < 0.5 * before, "{before} -> {after}");
    assert!((enclosed_volume(&noisy) - v0).abs() / v0 < 0.01);

    // A 24 mm box: the filter keeps its volume where Laplacian smoothing loses it; with the
    // paper's sigma_d its edges are rounded by under a millimetre (measured 0.86 mm).
    let boxed = isosurface(&field(40, |p| 12.0 - p.abs().max_element()), 0.0);
    let off_box = |m: &Mesh| {
        m.positions
            .iter()
            .map(|p| (Vec3::from_array(*p).abs().max_element() - 12.0).abs())
            .fold(0.0, f32::max)
    };
    let mut b = boxed.clone();
    bilateral(&mut b, 2.0 * median_edge_length(&boxed), 0.15, 2);
    let mut l = boxed.clone();
    laplacian(&mut l, 2, 0.5);
    let (vb, vl, v0) = (
        enclosed_volume(&b),
        enclosed_volume(&l),
        enclosed_volume(&boxed),
    );
    println!(
        "box: bilateral off by {:.3} mm, volume {vb:.0}; Laplacian off by {:.3} mm, volume {vl:.0}; box {v0:.0} mm³",
        off_box(&b),
        off_box(&l)
    );
    assert!((vb - v0).abs() / v0 < 1e-3 && (vl - v0).abs() / v0 > 5e-3);
    assert!(off_box(&b) < 1.0);
}

/// Dice of the mesh voxelised on the mask's grid, and HD95 / Hausdorff to the mask's own
/// surface (mm).
fn against_mask(mesh: &Mesh, labels: &Volume, label: i64) -> (f64, f64, f64) {
    let mask: Vec<bool> = (0..labels.voxels.len())
        .map(|n| labels.voxels.stored(n) as i64 == label)
        .collect();
    let voxelised = medxr_mesh::metrics::voxelise(mesh, &labels.geometry);
    let d = surface_distances(mesh, &medxr_mesh::labels::label_surface(labels, label));
    (
        medxr_volume::masks::dice(&mask, &voxelised),
        d.hd95,
        d.hausdorff,
    )
}

#[test]
fn the_three_pipelines_of_the_paper_reconstruct_a_ball_mask() {
    use medxr_mesh::pipelines::{Pipeline, reconstruct};
    // A 12 mm ball labelled 3 on a 1 x 1 x 2 mm grid.
    let g = Geometry::axis_aligned(
        [40, 40, 20],
        DVec3::new(1.0, 1.0, 2.0),
        DVec3::new(-19.5, -19.5, -19.0),
    )
    .unwrap();
    let labels: Vec<u8> = (0..g.voxel_count())
        .map(|n| {
            let p = g.index_to_lps(DVec3::new(
                (n % 40) as f64,
                ((n / 40) % 40) as f64,
                (n / 1600) as f64,
            ));
            if p.length() <= 12.0 { 3 } else { 0 }
        })
        .collect();
    let volume = Volume::new(
        g,
        Voxels::U8(labels),
        Rescale::IDENTITY,
        Modality::Other,
        "ball",
    )
    .unwrap();
    for pipeline in Pipeline::ALL {
        let mesh = reconstruct(&volume, 3, pipeline);
        assert!(topology(&mesh).is_closed_manifold(), "{}", pipeline.name());
        let (dice, hd95, hausdorff) = against_mask(&mesh, &volume, 3);
        println!(
            "{}: {} triangles, Dice {dice:.4}, HD95 {hd95:.3} mm, Hausdorff {hausdorff:.3} mm",
            pipeline.name(),
            mesh.triangles.len()
        );
        assert!(dice > 0.95, "{}: Dice {dice}", pipeline.name());
        if pipeline == Pipeline::Model3 {
            // The bar: Dice > 0.99 and HD95 under one voxel (1 mm here).
            assert!(
                dice > 0.99 && hd95 < 1.0,
                "model3: Dice {dice}, HD95 {hd95}"
            );
        }
    }
}
