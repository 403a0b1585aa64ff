//! The CPU reference renderer against answers computed from the voxels: the MIP is the maximum
//! along the ray, the isosurface of a sphere lies on the sphere, opacity is corrected for step
//! size, and empty-space skipping changes nothing but speed.

use glam::{DMat3, DVec3, Mat4, Vec2, Vec3, Vec4};
use medxr_rendering::raycast::{Fragment, RayCamera};
use medxr_rendering::transfer::{ControlPoint, TransferFunction};
use medxr_rendering::{CpuRenderer, Mode, Preset, VolumeGrid, VolumeRendering};
use medxr_volume::{Geometry, Modality, Rescale, Volume, Voxels, lps_to_bevy};
use std::sync::Arc;

fn volume(size: [usize; 3], value: impl Fn(usize, usize, usize) -> f64) -> Arc<Volume> {
    // Centred on the LPS origin, 1 mm voxels.
    let origin = -DVec3::new(
        size[0] as f64 - 1.0,
        size[1] as f64 - 1.0,
        size[2] as f64 - 1.0,
    ) * 0.5;
    let g = Geometry::new(size, DVec3::ONE, origin, DMat3::IDENTITY).unwrap();
    let mut v = Vec::new();
    for k in 0..size[2] {
        for j in 0..size[1] {
            for i in 0..size[0] {
                v.push(value(i, j, k).round() as i16);
            }
        }
    }
    Arc::new(Volume::new(g, Voxels::I16(v), Rescale::IDENTITY, Modality::Ct, "test").unwrap())
}

/// An orthographic anterior view (looking along +P, superior up, patient left on the right) whose
/// pixels are the volume's voxel columns: pixel (x, y) looks down voxel column (x, ·, nz-1-y).
fn anterior_ortho(size: [usize; 3]) -> RayCamera {
    let half = |n: usize| n as f32 * 0.5 / 1000.0;
    let clip_from_view = Mat4::orthographic_rh(
        -half(size[0]),
        half(size[0]),
        -half(size[2]),
        half(size[2]),
        1.0,
        0.001,
    );
    // Bevy's camera looks along -Z: standing anterior (at LPS -y, Bevy +z), looking posteriorly.
    let view_from_world = Mat4::from_translation(Vec3::new(0.0, 0.0, -0.5));
    let clip_from_world = clip_from_view * view_from_world;
    RayCamera {
        world_from_clip: clip_from_world.inverse(),
        clip_from_world,
        width: size[0] as u32,
        height: size[2] as u32,
    }
}

/// A perspective camera at `eye` (Bevy world metres) looking at the origin.
fn perspective(eye: Vec3, size: u32) -> RayCamera {
    let clip_from_view =
        Mat4::perspective_infinite_reverse_rh(std::f32::consts::FRAC_PI_4, 1.0, 0.001);
    let view_from_world = Mat4::look_at_rh(eye, Vec3::ZERO, Vec3::Y);
    let clip_from_world = clip_from_view * view_from_world;
    RayCamera {
        world_from_clip: clip_from_world.inverse(),
        clip_from_world,
        width: size,
        height: size,
    }
}

/// A deterministic pseudo-random HU in -1000..1000.
fn noise(i: usize, j: usize, k: usize) -> f64 {
    let h = (i as u64 * 73_856_093) ^ (j as u64 * 19_349_663) ^ (k as u64 * 83_492_791);
    (h % 2001) as f64 - 1000.0
}

fn render(
    grid: &VolumeGrid,
    rendering: &VolumeRendering,
    camera: RayCamera,
    tweak: impl Fn(&mut medxr_rendering::RayParams),
) -> Vec<Option<Fragment>> {
    let bricks = grid.bricks();
    let classification = rendering.classify(grid, &bricks);
    let mut params = rendering.params(grid);
    tweak(&mut params);
    CpuRenderer::new(grid, &classification, None, params, camera).render(None)
}

#[test]
fn orthographic_anterior_mip_is_the_maximum_along_the_anterior_posterior_axis() {
    let size = [16, 12, 10];
    // A bright marker at the patient's left (high i), superior (high k), posterior (high j).
    let vol = volume(size, |i, j, k| {
        if (i, j, k) == (13, 10, 8) {
            3000.0
        } else {
            noise(i, j, k)
        }
    });
    let grid = VolumeGrid::from_volume(&vol, 2048, 1 << 30, true);
    let window = (-1000.0, 3000.0);
    let rendering = VolumeRendering::new(Mode::Mip, Preset::CtBone, window);
    // Half-voxel steps from the box face land on every voxel centre when the start is not jittered.
    let frags = render(&grid, &rendering, anterior_ortho(size), |p| {
        p.jitter = false
    });
    let image = medxr_rendering::composite_srgb8(&frags, |_| [0, 0, 0]);
    assert_max_projection(&vol, &image, window, 0..size[0]);
    // The marker: patient left is image right, superior is up.
    assert_eq!(image[4 * (size[0] + 13)], 255);
}

#[test]
fn jittered_mip_stays_within_interpolation_of_the_maximum() {
    let size = [16, 12, 10];
    // Smooth along j so interpolation between samples costs little.
    let vol = volume(size, |i, j, k| {
        100.0 * (i + k) as f64 - 40.0 * (j as f64 - 5.0).powi(2)
    });
    let grid = VolumeGrid::from_volume(&vol, 2048, 1 << 30, true);
    let window = (-2000.0, 2500.0);
    let rendering = VolumeRendering::new(Mode::Mip, Preset::CtBone, window);
    let image = medxr_rendering::composite_srgb8(
        &render(&grid, &rendering, anterior_ortho(size), |_| {}),
        |_| [0, 0, 0],
    );
    // Within a quarter voxel of the peak the parabola drops at most 40 * 0.25^2 = 2.5 HU.
    assert_max_projection(&vol, &image, window, 0..size[0]);
}

/// Each pixel of an [`anterior_ortho`] image, in columns `columns`, shows the windowed maximum of
/// its voxel column within one grey level.
fn assert_max_projection(
    vol: &Volume,
    image: &[u8],
    window: (f64, f64),
    columns: std::ops::Range<usize>,
) {
    let size = vol.geometry.size;
    for y in 0..size[2] {
        for x in columns.clone() {
            let k = size[2] - 1 - y;
            let max = (0..size[1])
                .map(|j| vol.value(x, j, k))
                .fold(f64::MIN, f64::max);
            let expected = ((max - window.0) / (window.1 - window.0) * 255.0).round() as i32;
            let got = image[4 * (y * size[0] + x)] as i32;
            assert!(
                (got - expected).abs() <= 1,
                "pixel ({x}, {y}): {got}, max-projection {expected}"
            );
        }
    }
}

#[test]
fn isosurface_of_a_sphere_lies_on_the_sphere() {
    let size = [40, 40, 40];
    let radius = 12.0;
    let centre = DVec3::splat(19.5);
    // HU falls linearly through the surface, so trilinear interpolation keeps it at the radius.
    let vol = volume(size, |i, j, k| {
        ((radius - (DVec3::new(i as f64, j as f64, k as f64) - centre).length()) * 250.0)
            .clamp(-1000.0, 1000.0)
    });
    let grid = VolumeGrid::from_volume(&vol, 2048, 1 << 30, true);
    let mut rendering = VolumeRendering::new(Mode::Iso, Preset::CtBone, (-1000.0, 1000.0));
    rendering.iso_hu = 0.0;
    let camera = perspective(Vec3::new(0.02, 0.03, 0.08), 64);
    let frags = render(&grid, &rendering, camera, |_| {});
    let mut hits = 0;
    for (n, f) in frags.iter().enumerate() {
        let Some(f) = f else { continue };
        let (x, y) = ((n % 64) as f32 + 0.5, (n / 64) as f32 + 0.5);
        let ndc = Vec2::new(x / 64.0 * 2.0 - 1.0, 1.0 - y / 64.0 * 2.0);
        let p = camera.world_from_clip * Vec4::new(ndc.x, ndc.y, f.depth, 1.0);
        let world = p.truncate() / p.w;
        let r = (world - lps_to_bevy(DVec3::ZERO)).length() * 1000.0;
        assert!(
            (r - radius as f32).abs() < 0.1,
            "hit at pixel ({x}, {y}) is {r} mm from the centre"
        );
        hits += 1;
    }
    // The sphere (24 mm across) seen from 89 mm with a 45 degree field covers about 300 pixels.
    assert!(hits > 200, "{hits} pixels hit the sphere");
}

#[test]
fn opacity_is_corrected_for_the_step_length() {
    let size = [8, 20, 8];
    let vol = volume(size, |_, _, _| 100.0);
    let grid = VolumeGrid::from_volume(&vol, 2048, 1 << 30, true);
    let mut rendering = VolumeRendering::new(Mode::Dvr, Preset::CtBone, (-1000.0, 1000.0));
    rendering.transfer = TransferFunction {
        points: vec![ControlPoint {
            value: 0.0,
            color: [1.0, 1.0, 1.0],
            opacity: 0.1,
        }],
    };
    rendering.shading = false;
    // 20 mm at 10% per mm lets 0.9^20 = 12% through, at any step length.
    for quality in [1.0, 0.5, 0.25] {
        rendering.quality_scale = quality;
        let frags = render(&grid, &rendering, anterior_ortho(size), |_| {});
        let alpha = frags[4 * 8 + 4].unwrap().color.w;
        let step_mm = 0.5 * quality;
        let (thin, thick) = (
            1.0 - 0.9f32.powf(20.0 - step_mm),
            1.0 - 0.9f32.powf(20.0 + step_mm),
        );
        assert!(
            alpha >= thin - 1e-4 && alpha <= thick + 1e-4,
            "step {step_mm} mm: alpha {alpha} not in {thin}..{thick}"
        );
    }
}

#[test]
fn empty_space_skipping_changes_nothing_but_the_work() {
    let size = [48, 40, 32];
    // Bone blobs in air: most bricks hold nothing the bone preset shows.
    let vol = volume(size, |i, j, k| {
        if (i / 12 + j / 10 + k / 8) % 3 == 0 && noise(i, j, k) > 0.0 {
            1200.0
        } else {
            -1000.0
        }
    });
    let grid = VolumeGrid::from_volume(&vol, 2048, 1 << 30, true);
    let camera = perspective(Vec3::new(0.04, 0.05, 0.09), 48);
    for mode in [Mode::Dvr, Mode::Iso, Mode::Mip, Mode::MinIp] {
        let rendering = VolumeRendering::new(mode, Preset::CtBone, (-1000.0, 1000.0));
        let occupancy = rendering.classify(&grid, &grid.bricks()).occupancy;
        if matches!(mode, Mode::Dvr | Mode::Iso) {
            assert!(
                occupancy.contains(&0) && occupancy.contains(&1),
                "{mode:?}: {occupancy:?}"
            );
        }
        let skipped = render(&grid, &rendering, camera, |_| {});
        let marched = render(&grid, &rendering, camera, |p| p.skip_empty = false);
        assert!(
            skipped.iter().filter(|f| f.is_some()).count() > 100,
            "{mode:?} shows too little"
        );
        assert_eq!(skipped, marched, "{mode:?}");
    }
}

#[test]
fn a_crop_box_and_a_clip_plane_cut_the_volume_alike() {
    let size = [16, 12, 10];
    let vol = volume(size, noise);
    let grid = VolumeGrid::from_volume(&vol, 2048, 1 << 30, true);
    let window = (-1000.0, 1000.0);
    let mut rendering = VolumeRendering::new(Mode::Mip, Preset::CtBone, window);
    // Keep the patient's left half (LPS x >= 0: voxels i >= 8) by a crop box, then by a plane.
    rendering.crop = [DVec3::new(0.5, 0.0, 0.0), DVec3::ONE];
    let cropped = render(&grid, &rendering, anterior_ortho(size), |p| {
        p.jitter = false
    });
    rendering.crop = [DVec3::ZERO, DVec3::ONE];
    rendering.clip_planes = vec![medxr_rendering::ClipPlane {
        normal: DVec3::X,
        offset_mm: 0.0,
    }];
    let clipped = render(&grid, &rendering, anterior_ortho(size), |p| {
        p.jitter = false
    });
    for (n, (a, b)) in cropped.iter().zip(&clipped).enumerate() {
        let x = n % size[0];
        assert_eq!(a.is_some(), x >= 8, "pixel {n}");
        assert_eq!(a.map(|f| f.color), b.map(|f| f.color), "pixel {n}");
    }
    // Kept pixels are the maximum of the kept voxels.
    assert_max_projection(
        &vol,
        &medxr_rendering::composite_srgb8(&clipped, |_| [0, 0, 0]),
        window,
        8..size[0],
    );
}
