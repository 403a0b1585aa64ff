//! Isosurfaces of analytic volumes against their exact answers.

use glam::DVec3;
use medxr_mesh::export::{Format, write};
use medxr_mesh::measure::{area, enclosed_volume, topology};
use medxr_mesh::{Mesh, isosurface};
mod common;
use common::field;

fn point(mesh: &Mesh, v: u32) -> DVec3 {
    DVec3::from_array(mesh.positions[v as usize].map(f64::from))
}

/// Distance from `p` to the triangle abc.
fn point_triangle_distance(p: DVec3, a: DVec3, b: DVec3, c: DVec3) -> f64 {
    let n = (b - a).cross(c - a).normalize();
    let q = p - n * (p - a).dot(n);
    let inside = [(a, b), (b, c), (c, a)]
        .iter()
        .all(|&(u, v)| (v - u).cross(q - u).dot(n) >= 0.0);
    if inside {
        return (p - q).length();
    }
    let segment = |u: DVec3, v: DVec3| {
        let t = ((p - u).dot(v - u) / (v - u).length_squared()).clamp(0.0, 1.0);
        (p - (u + (v - u) * t)).length()
    };
    segment(a, b).min(segment(b, c)).min(segment(c, a))
}

#[test]
fn a_sphere_of_20_mm_is_closed_and_right_in_area_volume_and_shape() {
    let (r, centre) = (20.0, DVec3::new(0.3, -0.2, 0.1));
    let vol = field([48, 48, 48], DVec3::splat(-23.5), |p| {
        r - (p - centre).length()
    });
    let mesh = isosurface(&vol, 0.0);
    let topo = topology(&mesh);
    assert!(topo.is_closed_manifold(), "{topo:?}");
    let area_exact = 4.0 * std::f64::consts::PI * r * r;
    let volume_exact = 4.0 / 3.0 * std::f64::consts::PI * r * r * r;
    let (a, v) = (area(&mesh), enclosed_volume(&mesh));
    assert!(
        (a / area_exact - 1.0).abs() < 0.01,
        "area {a} vs {area_exact}"
    );
    assert!(
        (v / volume_exact - 1.0).abs() < 0.01,
        "volume {v} vs {volume_exact}"
    );
    // Hausdorff: mesh to sphere (every vertex), and sphere to mesh (a spiral of sphere points).
    let to_sphere = (0..mesh.positions.len() as u32)
        .map(|n| ((point(&mesh, n) - centre).length() - r).abs())
        .fold(0.0, f64::max);
    assert!(to_sphere < 0.5, "a vertex is {to_sphere} mm off the sphere");
    let samples = 200;
    let mut to_mesh: f64 = 0.0;
    for s in 0..samples {
        let z = 1.0 - 2.0 * (s as f64 + 0.5) / samples as f64;
        let phi = s as f64 * 2.399_963; // golden angle
        let p = centre
            + DVec3::new(
                (1.0 - z * z).sqrt() * phi.cos(),
                (1.0 - z * z).sqrt() * phi.sin(),
                z,
            ) * r;
        let nearest = mesh
            .triangles
            .iter()
            .map(|t| {
                point_triangle_distance(
                    p,
                    point(&mesh, t[0]),
                    point(&mesh, t[1]),
                    point(&mesh, t[2]),
                )
            })
            .fold(f64::MAX, f64::min);
        to_mesh = to_mesh.max(nearest);
    }
    assert!(
        to_mesh < 0.5,
        "a sphere point is {to_mesh} mm from the mesh"
    );
    // Normals point out of the sphere.
    for (n, normal) in mesh.normals.iter().enumerate() {
        let radial = (point(&mesh, n as u32) - centre).normalize();
        assert!(
            DVec3::from_array(normal.map(f64::from)).dot(radial) > 0.99,
            "normal {n}"
        );
    }
}

#[test]
fn noise_gives_a_closed_oriented_surface_through_every_ambiguous_case() {
    // Values in -1..1 everywhere inside, -1 on the border: the surface cannot leave the volume,
    // so any crack between cells shows as a boundary edge.
    let size = [24, 20, 18];
    let hash = |p: DVec3| {
        let h = ((p.x * 73.0) as i64 * 73_856_093)
            ^ ((p.y * 37.0) as i64 * 19_349_663)
            ^ ((p.z * 11.0) as i64 * 83_492_791);
        (h.rem_euclid(2001) as f64 - 1000.0) / 1000.0
    };
    let lo = DVec3::ZERO;
    let hi = DVec3::new(23.0, 19.0, 17.0);
    let vol = field(size, lo, |p| {
        if p.cmpeq(lo).any() || p.cmpeq(hi).any() {
            -1.0
        } else {
            hash(p)
        }
    });
    let mesh = isosurface(&vol, 0.05);
    assert!(mesh.triangles.len() > 5000);
    let topo = topology(&mesh);
    assert!(topo.is_closed_manifold(), "{topo:?}");
    assert!(enclosed_volume(&mesh) > 0.0);
}

#[test]
fn exports_hold_every_triangle_in_lps_or_ras() {
    let vol = field([12, 12, 12], DVec3::splat(-5.5), |p| 4.0 - p.length());
    let mesh = isosurface(&vol, 0.0);
    let dir = std::env::temp_dir().join(format!("medxr-mesh-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let stl = dir.join("ball.stl");
    write(&mesh, &stl, Format::from_path(&stl).unwrap(), false).unwrap();
    let bytes = std::fs::read(&stl).unwrap();
    assert_eq!(
        u32::from_le_bytes(bytes[80..84].try_into().unwrap()) as usize,
        mesh.triangles.len()
    );
    assert_eq!(bytes.len(), 84 + 50 * mesh.triangles.len());
    let obj = dir.join("ball.obj");
    write(&mesh, &obj, Format::Obj, true).unwrap();
    let text = std::fs::read_to_string(&obj).unwrap();
    assert_eq!(
        text.lines().filter(|l| l.starts_with("f ")).count(),
        mesh.triangles.len()
    );
    // RAS flips x and y of the first vertex.
    let first: Vec<f32> = text.lines().find(|l| l.starts_with("v ")).unwrap()[2..]
        .split(' ')
        .map(|x| x.parse().unwrap())
        .collect();
    let p = mesh.positions[0];
    assert_eq!(first, vec![-p[0], -p[1], p[2]]);
    let ply = dir.join("ball.ply");
    write(&mesh, &ply, Format::Ply, false).unwrap();
    let bytes = std::fs::read(&ply).unwrap();
    let header_end = bytes
        .windows(11)
        .position(|w| w == b"end_header\n")
        .unwrap()
        + 11;
    assert_eq!(
        bytes.len() - header_end,
        mesh.positions.len() * 24 + mesh.triangles.len() * 13
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn taubin_smoothing_keeps_the_volume_where_laplacian_shrinks_it() {
    let (r, centre) = (20.0, DVec3::ZERO);
    let vol = field([48, 48, 48], DVec3::splat(-23.5), |p| {
        r - (p - centre).length()
    });
    let mesh = isosurface(&vol, 0.0);
    let before = enclosed_volume(&mesh);
    let mut taubin = mesh.clone();
    // Progress is reported after each of the 50 iterations, in order.
    let mut reported = Vec::new();
    medxr_mesh::smooth::taubin_reporting(&mut taubin, 50, |k| reported.push(k));
    assert_eq!(reported, (1..=50).collect::<Vec<_>>());
    let change = enclosed_volume(&taubin) / before - 1.0;
    assert!(
        change.abs() < 0.01,
        "Taubin changed the volume by {:.3} %",
        change * 100.0
    );
    assert!(topology(&taubin).is_closed_manifold());
    let mut laplacian = mesh.clone();
    medxr_mesh::smooth::laplacian(&mut laplacian, 50, 0.5);
    let shrink = enclosed_volume(&laplacian) / before - 1.0;
    assert!(
        shrink < -0.02,
        "Laplacian changed the volume by only {:.3} %",
        shrink * 100.0
    );
    // The shape stays: every vertex within a tenth of a voxel of the sphere.
    let worst = (0..taubin.positions.len() as u32)
        .map(|n| ((point(&taubin, n) - centre).length() - r).abs())
        .fold(0.0, f64::max);
    assert!(
        worst < 0.1,
        "a smoothed vertex is {worst} mm off the sphere"
    );
}

#[test]
fn a_sphere_cut_through_its_centre_keeps_the_half_on_the_kept_side() {
    let (r, centre) = (20.0, DVec3::ZERO);
    let vol = field([48, 48, 48], DVec3::splat(-23.5), |p| {
        r - (p - centre).length()
    });
    let mesh = isosurface(&vol, 0.0);
    use medxr_mesh::clip::{HalfSpace, clip};
    let keep_superior = HalfSpace {
        normal: glam::Vec3::Z,
        offset: 0.0,
    };
    let half = clip(&mesh, &[keep_superior]);
    assert!(
        half.positions.iter().all(|p| p[2] >= -1e-4),
        "a vertex below the cut"
    );
    assert!(
        (area(&half) / area(&mesh) - 0.5).abs() < 0.01,
        "{} of {}",
        area(&half),
        area(&mesh)
    );
    // The cut is one open circle of radius 20 mm: its boundary edges add up to 2 pi r.
    let topo = topology(&half);
    assert!(
        topo.boundary_edges > 100 && topo.non_manifold_edges == 0 && topo.inconsistent_edges == 0,
        "{topo:?}"
    );
    // Two planes keep a quarter.
    let quarter = clip(
        &mesh,
        &[
            keep_superior,
            HalfSpace {
                normal: glam::Vec3::X,
                offset: 0.0,
            },
        ],
    );
    assert!((area(&quarter) / area(&mesh) - 0.25).abs() < 0.01);
}

#[test]
fn a_mask_round_trips_through_its_surface_with_dice_above_0_99() {
    use medxr_mesh::metrics::voxelise;
    use medxr_volume::masks::dice;
    // An ellipsoid and a box touching it: one label map, one surface.
    let vol = field([40, 36, 30], DVec3::ZERO, |p| {
        let e = (p - DVec3::new(18.0, 17.0, 14.0)) / DVec3::new(12.0, 9.0, 7.0);
        let inside = e.length_squared() <= 1.0
            || (p.x >= 28.0
                && p.x <= 34.0
                && p.y >= 5.0
                && p.y <= 25.0
                && p.z >= 10.0
                && p.z <= 18.0);
        inside as u8 as f64
    });
    let mesh = isosurface(&vol, 0.5);
    assert!(topology(&mesh).is_closed_manifold());
    let mask: Vec<bool> = (0..vol.voxels.len())
        .map(|n| vol.voxels.stored(n) > 0.5)
        .collect();
    let back = voxelise(&mesh, &vol.geometry);
    let d = dice(&mask, &back);
    let only_mask = mask.iter().zip(&back).filter(|(a, b)| **a && !**b).count();
    let only_back = mask.iter().zip(&back).filter(|(a, b)| !**a && **b).count();
    let first = mask.iter().zip(&back).position(|(a, b)| a != b);
    assert!(
        d > 0.99,
        "Dice {d}: {only_mask} only in the mask, {only_back} only in the surface's voxels, first at {first:?} of {}",
        mask.iter().filter(|m| **m).count()
    );
}

#[test]
fn surface_distances_measure_a_known_shift() {
    use medxr_mesh::metrics::surface_distances;
    let vol = field([32, 32, 32], DVec3::splat(-15.5), |p| 10.0 - p.length());
    let mesh = isosurface(&vol, 0.0);
    let same = surface_distances(&mesh, &mesh);
    assert!(same.hausdorff < 1e-9, "{same:?}");
    // Shifted 0.4 mm along x: the farthest points are the poles on that axis, 0.4 mm apart.
    let mut moved = mesh.clone();
    for p in &mut moved.positions {
        p[0] += 0.4;
    }
    let d = surface_distances(&mesh, &moved);
    assert!((d.hausdorff - 0.4).abs() < 0.05, "{d:?}");
    assert!(
        d.hd95 <= d.hausdorff && d.mean < d.hd95 && d.mean > 0.1,
        "{d:?}"
    );
}

#[test]
fn stl_obj_and_ply_read_back_what_medxr_wrote() {
    let mesh = isosurface(
        &field([24, 24, 24], DVec3::splat(-11.5), |p| 8.0 - p.length()),
        0.0,
    );
    let dir = std::env::temp_dir().join(format!("medxr-read-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for (name, format) in [
        ("m.stl", Format::Stl),
        ("m.obj", Format::Obj),
        ("m.ply", Format::Ply),
    ] {
        let path = dir.join(name);
        write(&mesh, &path, format, false).unwrap();
        let back = medxr_mesh::readers::read(&path).unwrap();
        assert_eq!(back.triangles.len(), mesh.triangles.len(), "{name}");
        assert_eq!(
            back.positions.len(),
            mesh.positions.len(),
            "{name}: vertices welded"
        );
        assert!(
            (enclosed_volume(&back) - enclosed_volume(&mesh)).abs() < 1e-3 * enclosed_volume(&mesh),
            "{name}"
        );
        assert!(topology(&back).is_closed_manifold(), "{name}");
    }
    std::fs::write(
        dir.join("short.stl"),
        [&[0u8; 80][..], &100u32.to_le_bytes()].concat(),
    )
    .unwrap();
    let err = medxr_volume::error::error_line(
        &medxr_mesh::readers::read(&dir.join("short.stl")).unwrap_err(),
    );
    assert!(
        err.ends_with("short.stl: declares 100 triangles but holds 0"),
        "{err}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn points_sampled_on_a_sphere_lie_on_it_spread_evenly_and_read_back() {
    use medxr_mesh::export::{sample_points, write_point_cloud};
    use medxr_mesh::readers::read;
    let mesh = isosurface(
        &field([48, 48, 48], DVec3::splat(-23.5), |p| 20.0 - p.length()),
        0.0,
    );
    let points = sample_points(&mesh, 4000);
    assert_eq!(points.len(), 4000);
    assert_eq!(
        points,
        sample_points(&mesh, 4000),
        "the same points every time"
    );
    let radius_error = points
        .iter()
        .map(|(p, _)| (DVec3::from_array(p.map(f64::from)).length() - 20.0).abs())
        .fold(0.0, f64::max);
    assert!(radius_error < 0.15, "{radius_error}");
    // Evenly spread: each octant holds an eighth, within sampling noise.
    for octant in 0..8 {
        let n = points
            .iter()
            .filter(|(p, _)| (0..3).all(|a| (p[a] >= 0.0) == (octant >> a & 1 == 1)))
            .count();
        assert!((n as f64 - 500.0).abs() < 80.0, "octant {octant}: {n}");
    }
    // Normals point out.
    assert!(points.iter().all(|(p, n)| {
        DVec3::from_array(p.map(f64::from)).dot(DVec3::from_array(n.map(f64::from))) > 0.0
    }));
    let path = std::env::temp_dir().join(format!("medxr-points-{}.ply", std::process::id()));
    write_point_cloud(&points, &path, false).unwrap();
    let back = read(&path).unwrap();
    assert_eq!((back.positions.len(), back.triangles.len()), (4000, 0));
    std::fs::remove_file(&path).unwrap();
}

#[test]
fn a_capped_isosurface_closes_at_the_grid_bounds_and_keeps_the_inside() {
    use medxr_mesh::marching_cubes::capped_isosurface;
    // A ball of radius 14 mm on a grid that cuts it at x = 8.5 mm: open there uncapped.
    let ball = field([24, 32, 32], DVec3::new(-15.5, -15.5, -15.5), |p| {
        14.0 - p.length()
    });
    let open = isosurface(&ball, 0.0);
    assert!(!topology(&open).is_closed_manifold());
    let capped = capped_isosurface(&ball, 0.0);
    assert!(topology(&capped).is_closed_manifold());
    // The cap lies in the plane of the last voxel centres, x = 7.5 mm; no vertex goes past it.
    let max_x = capped
        .positions
        .iter()
        .map(|p| p[0])
        .fold(f32::MIN, f32::max);
    assert!((max_x - 7.5).abs() < 1e-4, "{max_x}");
    // The ball cut at x = 7.5: the spherical cap past it removed from the sphere's volume.
    let (r, d) = (14.0f64, 7.5f64);
    let h = r - d;
    let expected = 4.0 / 3.0 * std::f64::consts::PI * r.powi(3)
        - std::f64::consts::PI * h * h * (3.0 * r - h) / 3.0;
    let volume = enclosed_volume(&capped);
    assert!(
        (volume - expected).abs() < 0.01 * expected,
        "{volume} mm³ against {expected}"
    );
    // Where the grid does not reach the surface, capping changes nothing.
    let inside = field([32, 32, 32], DVec3::splat(-15.5), |p| 10.0 - p.length());
    let (capped, plain) = (capped_isosurface(&inside, 0.0), isosurface(&inside, 0.0));
    assert_eq!(capped.triangles, plain.triangles);
    for (a, b) in capped.positions.iter().zip(&plain.positions) {
        assert!(
            (0..3).all(|c| (a[c] - b[c]).abs() < 1e-4),
            "{a:?} against {b:?}"
        );
    }
}
