//! Headless renders of the embedded phantom through the app's real plugins, checked pixel by pixel
//! against the phantom's known anatomy. Needs a Vulkan adapter (lavapipe on CI).

use glam::DVec3;
use medxr::headless::{RenderOptions, RenderedFrame, render_frame, render_frame_cpu};
use medxr::scene::BACKGROUND;
use medxr::scene::VolumeStyle;
use medxr::scene::camera::{ProjectionKind, StandardView};
use medxr_radiotherapy::beam::BeamPose;
use medxr_rendering::plugin::MAX_VOLUME_TEXTURE_BYTES;
use medxr_rendering::raycast::{RayCamera, pixel_ray};
use medxr_rendering::{ClipPlane, GradientOperator, Mode, Preset, VolumeGrid};
use medxr_slicing::WindowLevel;
use medxr_volume::Volume;
use medxr_volume::phantom::anatomy::{HEART_CENTER, TUMOUR_CENTER};
use medxr_volume::phantom::{self, Structure};
use std::sync::{Arc, OnceLock};

fn phantom_volume() -> Arc<Volume> {
    static VOLUME: OnceLock<Arc<Volume>> = OnceLock::new();
    VOLUME.get_or_init(|| Arc::new(phantom::generate())).clone()
}

fn render(view: StandardView, projection: ProjectionKind) -> RenderedFrame {
    let options = RenderOptions::slices(256, view, projection);
    render_frame(phantom_volume(), &options).expect("headless render")
}

/// The sRGB byte the default (wide) window gives a structure.
fn grey_of(structure: Structure) -> u8 {
    (WindowLevel::PRESETS[0].1.grey(structure.hu() as f64) * 255.0).round() as u8
}

fn background() -> [u8; 4] {
    let c = BACKGROUND.to_srgba();
    [
        (c.red * 255.0).round() as u8,
        (c.green * 255.0).round() as u8,
        (c.blue * 255.0).round() as u8,
        255,
    ]
}

/// The rendered pixel at an LPS point shows `structure`'s grey (within 2 levels of filtering).
/// Test points sit at least 4 mm inside their structure (a 256-pixel view has about 2.3 mm
/// pixels, the phantom 2.5 mm slices) and off the planes seen edge-on, whose outlines cross there.
fn assert_shows(frame: &RenderedFrame, lps: DVec3, structure: Structure) {
    for offset in [
        DVec3::ZERO,
        DVec3::X,
        -DVec3::X,
        DVec3::Y,
        -DVec3::Y,
        DVec3::Z,
        -DVec3::Z,
    ] {
        let p = lps + offset * 4.0;
        assert_eq!(
            phantom::structure_at(p),
            structure,
            "test point {lps} is not inside {structure:?} at {p}"
        );
    }
    let pixel = frame
        .pixel_at_lps(lps)
        .unwrap_or_else(|| panic!("{lps} is outside the image"));
    let expected = grey_of(structure);
    for channel in &pixel[..3] {
        assert!(
            channel.abs_diff(expected) <= 2,
            "at {lps} (pixel {:?}) expected {structure:?} grey {expected}, got {pixel:?}",
            frame.project_lps(lps)
        );
    }
}

fn assert_corners_are_background(frame: &RenderedFrame) {
    let (w, h) = (frame.width - 1, frame.height - 1);
    for (x, y) in [(0, 0), (w, 0), (0, h), (w, h)] {
        assert_eq!(frame.pixel(x, y), background(), "corner ({x}, {y})");
    }
}

fn x_of(frame: &RenderedFrame, lps: DVec3) -> f32 {
    frame.project_lps(lps).unwrap().x
}

fn y_of(frame: &RenderedFrame, lps: DVec3) -> f32 {
    frame.project_lps(lps).unwrap().y
}

/// A mirror of `p` through the mid-sagittal plane.
fn mirrored(p: DVec3) -> DVec3 {
    DVec3::new(-p.x, p.y, p.z)
}

#[test]
fn anterior_view_shows_the_coronal_slice_with_patient_left_on_the_right_and_head_up() {
    for projection in [ProjectionKind::Ortho, ProjectionKind::Perspective] {
        let frame = render(StandardView::Anterior, projection);
        assert_eq!((frame.width, frame.height), (256, 256));
        assert_corners_are_background(&frame);
        // The body fills the centre: the image centre is the heart at the grid centre.
        assert_eq!(
            frame.project_lps(DVec3::ZERO).map(|p| p.round()),
            Some(glam::Vec2::new(128.0, 128.0))
        );
        assert_shows(&frame, DVec3::new(10.0, 0.0, -20.0), Structure::Myocardium);
        // Patient left (+x) is on the image right, superior (+z) at the top.
        assert!(
            x_of(&frame, DVec3::new(100.0, 0.0, 0.0))
                > x_of(&frame, DVec3::new(-100.0, 0.0, 0.0)) + 50.0
        );
        assert!(
            y_of(&frame, DVec3::new(0.0, 0.0, 100.0)) + 50.0
                < y_of(&frame, DVec3::new(0.0, 0.0, -100.0))
        );
        // The tumour is in the right lung, on the image's left half; the mirror point is lung.
        assert!(x_of(&frame, TUMOUR_CENTER) < 128.0);
        assert_shows(&frame, TUMOUR_CENTER, Structure::Tumour);
        assert_shows(&frame, mirrored(TUMOUR_CENTER), Structure::Lung);
        // Lung apex high up, no lung at the mirrored height below: a head-feet flip would fail.
        assert_shows(&frame, DVec3::new(-80.0, 0.0, 135.0), Structure::Lung);
        assert_shows(&frame, DVec3::new(-80.0, 0.0, -135.0), Structure::Muscle);
    }
}

#[test]
fn left_view_shows_the_sagittal_slice_with_posterior_on_the_right() {
    let frame = render(StandardView::Left, ProjectionKind::Ortho);
    assert_corners_are_background(&frame);
    let spine = DVec3::new(0.0, 70.0, 15.0);
    assert!(x_of(&frame, spine) > x_of(&frame, DVec3::new(0.0, -70.0, 15.0)) + 40.0);
    assert!(y_of(&frame, DVec3::new(0.0, 0.0, 100.0)) < y_of(&frame, DVec3::new(0.0, 0.0, -100.0)));
    assert_shows(&frame, spine, Structure::VertebralMarrow);
    assert_shows(&frame, DVec3::new(0.0, -104.0, 60.0), Structure::Fat);
    assert_shows(&frame, DVec3::new(0.0, 116.0, 60.0), Structure::Couch);
}

#[test]
fn inferior_view_is_the_radiological_axial_view() {
    let frame = render(StandardView::Inferior, ProjectionKind::Ortho);
    assert_corners_are_background(&frame);
    // Seen from the feet: patient left on the image right, anterior at the top.
    assert!(
        x_of(&frame, DVec3::new(100.0, 0.0, 0.0))
            > x_of(&frame, DVec3::new(-100.0, 0.0, 0.0)) + 50.0
    );
    assert!(
        y_of(&frame, DVec3::new(0.0, -80.0, 0.0)) + 40.0 < y_of(&frame, DVec3::new(0.0, 80.0, 0.0))
    );
    let blood = DVec3::new(HEART_CENTER.x, HEART_CENTER.y, 0.0);
    assert_shows(&frame, blood, Structure::BloodPool);
    assert_shows(&frame, mirrored(blood), Structure::Myocardium);
    assert_shows(&frame, DVec3::new(80.0, 10.0, 0.0), Structure::Lung);
    assert_shows(&frame, DVec3::new(30.0, -150.0, 0.0), Structure::Air);
}

#[test]
fn posterior_and_superior_views_mirror_their_opposites() {
    let posterior = render(StandardView::Posterior, ProjectionKind::Ortho);
    assert!(
        x_of(&posterior, DVec3::new(100.0, 0.0, 0.0)) + 50.0
            < x_of(&posterior, DVec3::new(-100.0, 0.0, 0.0))
    );
    assert_shows(&posterior, TUMOUR_CENTER, Structure::Tumour);
    assert!(x_of(&posterior, TUMOUR_CENTER) > 128.0);
    let superior = render(StandardView::Superior, ProjectionKind::Ortho);
    assert!(
        x_of(&superior, DVec3::new(100.0, 0.0, 0.0)) + 50.0
            < x_of(&superior, DVec3::new(-100.0, 0.0, 0.0))
    );
    assert!(
        y_of(&superior, DVec3::new(0.0, -80.0, 0.0)) + 40.0
            < y_of(&superior, DVec3::new(0.0, 80.0, 0.0))
    );
    let right = render(StandardView::Right, ProjectionKind::Ortho);
    assert!(
        x_of(&right, DVec3::new(0.0, 70.0, 15.0)) + 40.0
            < x_of(&right, DVec3::new(0.0, -70.0, 15.0))
    );
}

#[test]
fn changing_the_window_re_windows_the_slices_on_screen() {
    let lung = WindowLevel::PRESETS[1].1;
    let options = RenderOptions {
        window: Some(lung),
        ..RenderOptions::slices(256, StandardView::Anterior, ProjectionKind::Ortho)
    };
    let frame = render_frame(phantom_volume(), &options).expect("headless render");
    let pixel = frame.pixel_at_lps(TUMOUR_CENTER).unwrap();
    // Tumour +60 HU in the lung window (-1350..150 HU) is near white; the wide window gave 135.
    let expected = (lung.grey(60.0) * 255.0).round() as u8;
    assert!(
        pixel[0].abs_diff(expected) <= 2,
        "tumour shows {pixel:?}, expected grey {expected}"
    );
}

/// Mean and 99th percentile of the absolute difference (in 1/255 levels) over the colour
/// channels of two RGBA8 images.
fn difference(a: &[u8], b: &[u8]) -> (f64, u8) {
    assert_eq!(a.len(), b.len());
    let mut diffs: Vec<u8> = a
        .chunks(4)
        .zip(b.chunks(4))
        .flat_map(|(p, q)| (0..3).map(move |c| p[c].abs_diff(q[c])))
        .collect();
    let mean = diffs.iter().map(|&d| d as f64).sum::<f64>() / diffs.len() as f64;
    diffs.sort_unstable();
    (mean, diffs[diffs.len() * 99 / 100])
}

fn rendered(
    mode: Mode,
    size: u32,
    view: StandardView,
    projection: ProjectionKind,
) -> RenderOptions {
    RenderOptions {
        style: VolumeStyle::rendered(mode),
        ..RenderOptions::slices(size, view, projection)
    }
}

#[test]
fn every_ray_marching_mode_on_the_gpu_matches_the_cpu_reference() {
    let soft = VolumeStyle {
        preset: Some(Preset::CtSoftTissue),
        gradient: GradientOperator::Sobel,
        ..VolumeStyle::rendered(Mode::Dvr)
    };
    let precomputed = VolumeStyle {
        precomputed_gradients: true,
        gradient: GradientOperator::ZuckerHummel,
        ..VolumeStyle::rendered(Mode::Dvr)
    };
    let intermediate = VolumeStyle {
        gradient: GradientOperator::Intermediate,
        ..VolumeStyle::rendered(Mode::Iso)
    };
    let neumann = VolumeStyle {
        gradient: GradientOperator::Neumann,
        iso_hu: -500.0,
        ..VolumeStyle::rendered(Mode::Iso)
    };
    // Cut open: the anterior third cropped away and the patient's right clipped off at x = -40 mm.
    let clipped = VolumeStyle {
        crop: [DVec3::new(0.0, 0.33, 0.0), DVec3::ONE],
        clip_planes: vec![ClipPlane {
            normal: DVec3::X,
            offset_mm: -40.0,
        }],
        ..VolumeStyle::rendered(Mode::Dvr)
    };
    let mut cases: Vec<(String, RenderOptions)> = Mode::ALL
        .into_iter()
        .map(|mode| {
            (
                mode.name().to_string(),
                rendered(
                    mode,
                    128,
                    StandardView::Anterior,
                    ProjectionKind::Perspective,
                ),
            )
        })
        .collect();
    for (name, style, view) in [
        ("dvr soft tissue sobel", soft, StandardView::Left),
        (
            "dvr precomputed zucker-hummel",
            precomputed,
            StandardView::Superior,
        ),
        ("iso intermediate", intermediate, StandardView::Posterior),
        ("iso skin neumann", neumann, StandardView::Right),
        ("dvr cropped and clipped", clipped, StandardView::Anterior),
    ] {
        cases.push((
            name.to_string(),
            RenderOptions {
                style,
                ..RenderOptions::slices(128, view, ProjectionKind::Perspective)
            },
        ));
    }
    for (name, options) in cases {
        let gpu = render_frame(phantom_volume(), &options).expect("gpu render");
        let cpu = render_frame_cpu(phantom_volume(), &options).expect("cpu render");
        // Both renderers see the volume through the same camera.
        let (g, c) = (gpu.clip_from_world(), cpu.clip_from_world());
        assert!(g.abs_diff_eq(c, 1e-5), "{name}: camera {g} vs {c}");
        assert_shows_the_volume_as_the_cpu_does(&name, &gpu, &cpu);
    }
}

/// A 128-pixel GPU frame shows the volume over a tenth of its pixels at least, and differs from
/// the CPU reference's by under 1/255 on average and 4/255 at the 99th percentile.
fn assert_shows_the_volume_as_the_cpu_does(name: &str, gpu: &RenderedFrame, cpu: &RenderedFrame) {
    let (mean, p99) = difference(&gpu.rgba, &cpu.rgba);
    println!("{name}: mean difference {mean:.3}/255, 99th percentile {p99}/255");
    let shown = gpu
        .rgba
        .chunks(4)
        .filter(|p| p[..3] != background()[..3])
        .count();
    assert!(
        shown > 128 * 128 / 10,
        "{name}: only {shown} pixels show the volume"
    );
    assert!(
        mean < 1.0 && p99 < 4,
        "{name}: GPU differs from the CPU reference by {mean:.3}/255 on average, {p99}/255 at the 99th percentile"
    );
}

/// A 40 mm cube of black (transparent) voxels holding three 8-bit RGB boxes of about the same
/// luminance side by side along patient right-left: red on the right (x < 0), green in the
/// middle, blue on the left.
fn colour_boxes() -> Arc<Volume> {
    use medxr_volume::{Colour, Geometry, Modality, Voxels};
    let n = 40usize;
    let geometry = Geometry::axis_aligned([n; 3], DVec3::ONE, DVec3::splat(-19.5)).unwrap();
    let mut samples = vec![0u8; n * n * n * 3];
    for k in 0..n {
        for j in 0..n {
            for i in 0..n {
                let p = geometry.index_to_lps(DVec3::new(i as f64, j as f64, k as f64));
                if p.y.abs() > 12.0 || p.z.abs() > 12.0 {
                    continue;
                }
                let rgb = match p.x {
                    x if (-18.0..=-7.0).contains(&x) => [255, 70, 70],
                    x if (-5.0..=5.0).contains(&x) => [50, 170, 50],
                    x if (7.0..=18.0).contains(&x) => [110, 110, 255],
                    _ => continue,
                };
                let at = 3 * geometry.linear_index(i, j, k);
                samples[at..at + 3].copy_from_slice(&rgb);
            }
        }
    }
    let colour = Colour::new(3, Voxels::U8(samples), 255.0).unwrap();
    Arc::new(Volume::from_colour(geometry, colour, Modality::Other, "colour boxes").unwrap())
}

/// Linear RGB of sRGB bytes over its largest channel.
fn chromaticity(rgb: &[u8]) -> [f32; 3] {
    let linear = |v: u8| medxr_rendering::transfer::srgb_to_linear(v as f32 / 255.0);
    let max = rgb.iter().map(|&v| linear(v)).fold(0.0, f32::max);
    std::array::from_fn(|c| linear(rgb[c]) / max)
}

#[test]
fn a_colour_volume_renders_in_its_own_colours_on_the_gpu_as_on_the_cpu() {
    let volume = colour_boxes();
    // Shaded DVR keeps each box's hue; the unshaded isosurface shows the voxels' colour.
    for (mode, shading) in [(Mode::Dvr, true), (Mode::Iso, false)] {
        let mut options = rendered(
            mode,
            128,
            StandardView::Anterior,
            ProjectionKind::Perspective,
        );
        options.style.shading = shading;
        // The boxes' luminance is about 120 of 255: the surface at half of it.
        options.style.iso_hu = 60.0;
        let gpu = render_frame(volume.clone(), &options).expect("gpu render");
        let cpu = render_frame_cpu(volume.clone(), &options).expect("cpu render");
        let name = format!("colour boxes {}", mode.name());
        assert_shows_the_volume_as_the_cpu_does(&name, &gpu, &cpu);
        // The front face of each box, seen from the front (patient right on the image's left).
        for (x, rgb) in [
            (-12.5, [255u8, 70, 70]),
            (0.0, [50, 170, 50]),
            (12.5, [110, 110, 255]),
        ] {
            let lps = DVec3::new(x, -12.0, 0.0);
            let hue = (0..3).max_by_key(|&c| rgb[c]).unwrap();
            for frame in [&gpu, &cpu] {
                let pixel = frame.pixel_at_lps(lps).expect("on the image");
                let others = (0..3).filter(|&c| c != hue).map(|c| pixel[c]);
                assert!(
                    others.clone().all(|o| pixel[hue] >= o.saturating_add(40)),
                    "{name}: the box of {rgb:?} at {lps} shows {pixel:?}"
                );
                if !shading {
                    // At the surface the colour is blended with the black outside, which scales
                    // linear RGB: the chromaticity is the voxels' own.
                    let (seen, own) = (chromaticity(&pixel[..3]), chromaticity(&rgb));
                    assert!(
                        (0..3).all(|c| (seen[c] - own[c]).abs() < 0.03),
                        "{name}: the box of {rgb:?} at {lps} shows {pixel:?} ({seen:?} vs {own:?})"
                    );
                }
            }
            if x != 0.0 {
                assert_eq!(
                    x_of(&gpu, lps) < 64.0,
                    x < 0.0,
                    "{name}: patient right is on the image's left"
                );
            }
        }
    }
}

/// A CT of issue 21's size (512x512x480 int16, 250 MB): its own voxels are the texture, written
/// in slabs, and it renders as the CPU reference does.
#[test]
fn a_large_ct_renders_as_the_cpu_reference_does() {
    let volume = Arc::new(phantom::resampled([512, 512, 480]));
    assert!(matches!(volume.voxels, medxr_volume::Voxels::I16(_)));
    let options = rendered(
        Mode::Mip,
        128,
        StandardView::Anterior,
        ProjectionKind::Perspective,
    );
    let gpu = render_frame(volume.clone(), &options).expect("gpu render");
    let cpu = render_frame_cpu(volume, &options).expect("cpu render");
    assert_shows_the_volume_as_the_cpu_does("512x512x480 MIP", &gpu, &cpu);
}

#[test]
fn both_eyes_of_a_stereo_pair_ray_march_their_own_view_as_the_cpu_reference_does() {
    // A headset's eyes are 64 mm apart: each eye's camera is a view of its own in one frame.
    let options = rendered(
        Mode::Dvr,
        128,
        StandardView::Anterior,
        ProjectionKind::Perspective,
    );
    let eyes = medxr::headless::render_stereo(phantom_volume(), &options, 0.064).expect("stereo");
    for (name, eye) in ["left", "right"].iter().zip(&eyes) {
        let cpu =
            medxr::headless::render_cpu_from(phantom_volume(), &options, eye.clip_from_world())
                .expect("cpu render");
        let (mean, p99) = difference(&eye.rgba, &cpu.rgba);
        println!("{name} eye: mean difference {mean:.3}/255, 99th percentile {p99}/255");
        assert!(
            mean < 1.0 && p99 < 4,
            "{name} eye: GPU differs from the CPU reference by {mean:.3}/255 on average, {p99}/255 at the 99th percentile"
        );
    }
    // The eyes see the phantom from 64 mm apart: the images differ (parallax), the cameras by
    // exactly that offset.
    let (differs, _) = difference(&eyes[0].rgba, &eyes[1].rgba);
    assert!(differs > 1.0, "the eyes' images are alike: {differs}");
    // Two world points on each eye's central ray: on its near plane (reverse Z: depth 1) and
    // further out (depth 0.5).
    let central_ray = |m: bevy::math::Mat4| {
        let inverse = m.inverse();
        (
            inverse.project_point3(bevy::math::Vec3::new(0.0, 0.0, 1.0)),
            inverse.project_point3(bevy::math::Vec3::new(0.0, 0.0, 0.5)),
        )
    };
    let (l_near, l_mid) = central_ray(eyes[0].clip_from_world());
    let (r_near, r_mid) = central_ray(eyes[1].clip_from_world());
    let baseline = (r_near - l_near).length();
    assert!((baseline - 0.064).abs() < 1e-4, "eyes {baseline} m apart");
    // Parallel eyes: the same view direction.
    assert!(((l_mid - l_near).normalize() - (r_mid - r_near).normalize()).length() < 1e-4);
}

#[test]
fn orthographic_anterior_mip_is_the_maximum_of_the_voxels_along_anterior_posterior() {
    let volume = phantom_volume();
    let frame = render_frame(
        volume.clone(),
        &rendered(
            Mode::Mip,
            200,
            StandardView::Anterior,
            ProjectionKind::Ortho,
        ),
    )
    .expect("render");
    let window = WindowLevel::PRESETS[0].1;
    let g = &volume.geometry;
    let (lo, hi) = g.bounds_lps();
    let world_from_clip = frame.clip_from_world().inverse();
    let (mut compared, mut off) = (0, 0);
    let mut worst = 0;
    for y in 0..frame.height {
        for x in 0..frame.width {
            // The pixel centre's ray, in LPS: orthographic anterior rays run along +P.
            let ndc = glam::Vec4::new(
                (x as f32 + 0.5) / frame.width as f32 * 2.0 - 1.0,
                1.0 - (y as f32 + 0.5) / frame.height as f32 * 2.0,
                1.0,
                1.0,
            );
            let p = world_from_clip * ndc;
            let lps = medxr_volume::bevy_to_lps(p.truncate() / p.w);
            // Keep a voxel clear of the box's sides, where the GPU clamps and the grid ends.
            if lps.x < lo.x + 2.0 || lps.x > hi.x - 2.0 || lps.z < lo.z + 4.0 || lps.z > hi.z - 4.0
            {
                continue;
            }
            let max = (0..g.size[1])
                .filter_map(|j| {
                    volume.sample_lps(DVec3::new(
                        lps.x,
                        g.index_to_lps(DVec3::new(0.0, j as f64, 0.0)).y,
                        lps.z,
                    ))
                })
                .fold(f64::MIN, f64::max);
            let expected = (window.grey(max) * 255.0).round() as u8;
            let got = frame.pixel(x, y);
            let d = got[0].abs_diff(expected);
            worst = worst.max(d);
            compared += 1;
            if d > 2 {
                off += 1;
            }
        }
    }
    // The box covers about 130x105 of the 200x200 pixels.
    assert!(compared > 10_000, "{compared} pixels compared");
    // Half-voxel jittered steps sample within a quarter voxel of every peak: within 2 levels.
    assert_eq!(
        off, 0,
        "{off} of {compared} pixels differ from the max-projection by more than 2 levels (worst {worst})"
    );
    // Superior at the top and the patient's left on the right: the spine's axis, the heart left of midline.
    assert!(frame.project_lps(HEART_CENTER).unwrap().x > 100.0);
}

#[test]
fn a_sphere_half_inside_the_volume_occludes_and_is_occluded_by_bone() {
    // From the front: the sphere sits on the volume's posterior face (half outside it), behind
    // the spine and the anterior ribs but in front of the posterior ribs.
    let (centre, radius) = (DVec3::new(0.0, 160.0, 0.0), 100.0);
    let options = RenderOptions {
        spheres: vec![(centre, radius)],
        ..rendered(
            Mode::Iso,
            160,
            StandardView::Anterior,
            ProjectionKind::Ortho,
        )
    };
    let volume = phantom_volume();
    let gpu = render_frame(volume.clone(), &options).expect("gpu render");
    // The CPU reference, told where the sphere is: its depth and colour per pixel.
    let clip_from_world = gpu.clip_from_world();
    let camera = RayCamera {
        world_from_clip: clip_from_world.inverse(),
        clip_from_world,
        width: 160,
        height: 160,
    };
    let sphere_world = medxr_volume::lps_to_bevy(centre);
    let r = radius as f32 / 1000.0;
    let mut depth = vec![0f32; 160 * 160];
    for (n, d) in depth.iter_mut().enumerate() {
        let (origin, dir) = pixel_ray(&camera, (n % 160) as f32 + 0.5, (n / 160) as f32 + 0.5);
        let oc = origin - sphere_world;
        let (b, c) = (oc.dot(dir), oc.length_squared() - r * r);
        if b * b - c >= 0.0 {
            let clip = clip_from_world * (origin + dir * (-b - (b * b - c).sqrt())).extend(1.0);
            *d = clip.z / clip.w;
        }
    }
    let green = [0u8, 255, 0];
    let rendering = options
        .style
        .rendering(
            &volume,
            &volume.stats(),
            medxr_slicing::default_window(&volume),
        )
        .unwrap();
    let grid = VolumeGrid::from_volume(&volume, 2048, MAX_VOLUME_TEXTURE_BYTES, true);
    let bg = background();
    let cpu = rendering.render_cpu(
        &grid,
        camera,
        [bg[0], bg[1], bg[2]],
        Some((&depth, &vec![green; depth.len()])),
    );
    let (mean, p99) = difference(&gpu.rgba, &cpu);
    println!("sphere in the volume: mean difference {mean:.3}/255, 99th percentile {p99}/255");
    assert!(
        mean < 1.0 && p99 < 4,
        "GPU differs from the CPU reference by {mean:.3}/255 on average, {p99}/255 at the 99th percentile"
    );
    // The sphere hides the posterior rib at (30, 90, 0) but not the spine at its centre.
    let rib = DVec3::new(30.0, 90.0, 0.0);
    assert_eq!(phantom::structure_at(rib), Structure::Rib);
    assert_eq!(gpu.pixel_at_lps(rib).unwrap()[..3], green);
    let spine = DVec3::new(0.0, 55.0, 15.0);
    assert!(matches!(
        phantom::structure_at(spine),
        Structure::VertebralCortex | Structure::VertebralMarrow
    ));
    let shown = gpu.pixel_at_lps(spine).unwrap();
    assert_ne!(shown[..3], green, "the spine in front of the sphere");
    assert_ne!(shown[..3], bg[..3]);
}

#[test]
fn switching_from_ray_marching_to_slices_leaves_only_the_slices() {
    let options = rendered(
        Mode::Dvr,
        256,
        StandardView::Anterior,
        ProjectionKind::Ortho,
    );
    let mut renderer =
        medxr::headless::HeadlessRenderer::new(phantom_volume(), &options).expect("renderer");
    let dvr = renderer.capture(None).expect("dvr frame");
    renderer.set_style(VolumeStyle::slices());
    let slices = renderer.capture(None).expect("slices frame");
    // The coronal slice faces the viewer now: its lung grey where the ray-marched rib at level
    // 30 mm (in front of the slice) showed before.
    let behind_rib = DVec3::new(-95.0, 0.0, 28.0);
    assert_shows(&slices, behind_rib, Structure::Lung);
    assert_ne!(
        dvr.pixel_at_lps(behind_rib),
        slices.pixel_at_lps(behind_rib)
    );
}

#[test]
fn a_slice_plane_cuts_the_surfaces_as_it_cuts_the_volume() {
    use medxr_mesh::plugin::SurfaceRequest;
    use medxr_slicing::Orientation;
    use medxr_slicing::plugin::SliceView;
    use medxr_volume::plugin::PatientVolume;
    // The bone surface alone: no ray marching, no slice planes in the scene.
    let style = VolumeStyle {
        slices_in_3d: false,
        ..VolumeStyle::slices()
    };
    let options = RenderOptions {
        style,
        ..RenderOptions::slices(256, StandardView::Anterior, ProjectionKind::Ortho)
    };
    let mut renderer =
        medxr::headless::HeadlessRenderer::new(phantom_volume(), &options).expect("renderer");
    renderer.capture(None).expect("first frame");
    let world = renderer.world_mut();
    let volume = world
        .query_filtered::<bevy::prelude::Entity, bevy::prelude::With<PatientVolume>>()
        .single(world)
        .unwrap();
    let request = SurfaceRequest {
        iso: 300.0,
        taubin: 0,
        color: bevy::prelude::Color::WHITE,
    };
    world.spawn((request, bevy::prelude::ChildOf(volume)));
    let whole = renderer.capture(None).expect("surface frame");
    // Anterior ribs at levels +30 and -30 mm, seen from the front.
    let (upper, lower) = (
        DVec3::new(-95.0, -71.0, 30.0),
        DVec3::new(-95.0, -71.0, -30.0),
    );
    for rib in [upper, lower] {
        assert_eq!(phantom::structure_at(rib), Structure::Rib);
        assert_ne!(
            whole.pixel_at_lps(rib).unwrap(),
            background(),
            "rib at {rib}"
        );
    }
    // The axial plane at S = 0 cutting away what is superior of it.
    let world = renderer.world_mut();
    let mut slices = world.query::<&mut SliceView>();
    for mut slice in slices.iter_mut(world) {
        if slice.orientation == Orientation::Axial {
            slice.position_mm = 0.0;
            slice.clip = Some(false);
        }
    }
    let cut = renderer.capture(None).expect("cut frame");
    assert_eq!(
        cut.pixel_at_lps(upper).unwrap(),
        background(),
        "the upper rib is cut away"
    );
    assert_ne!(
        cut.pixel_at_lps(lower).unwrap(),
        background(),
        "the lower rib stays"
    );
}

#[test]
fn a_translucent_mesh_behind_the_isosurface_respects_the_depth_the_volume_writes() {
    // A half-transparent sphere behind the spine (front at y = 50 mm), drawn after the volume.
    let (centre, radius) = (DVec3::new(0.0, 100.0, 15.0), 35.0);
    let plain = rendered(
        Mode::Iso,
        160,
        StandardView::Anterior,
        ProjectionKind::Ortho,
    );
    let with_sphere = RenderOptions {
        spheres: vec![(centre, radius)],
        sphere_opacity: 0.5,
        ..plain.clone()
    };
    let (a, b) = (
        render_frame(phantom_volume(), &plain).unwrap(),
        render_frame(phantom_volume(), &with_sphere).unwrap(),
    );
    // Mid-vertebra the isosurface hides the sphere: the pixel is as without it.
    let spine = DVec3::new(0.0, 55.0, 15.0);
    assert!(matches!(
        phantom::structure_at(spine),
        Structure::VertebralCortex | Structure::VertebralMarrow
    ));
    assert_eq!(a.pixel_at_lps(spine), b.pixel_at_lps(spine));
    // Beside the spine, between rib levels, no bone is in front of it: it tints the background.
    let aside = DVec3::new(28.0, 80.0, 15.0);
    let (before, after) = (
        a.pixel_at_lps(aside).unwrap(),
        b.pixel_at_lps(aside).unwrap(),
    );
    assert_eq!(before, background());
    assert!(
        after[1] > before[1] + 60 && after[0] < before[0] + 5,
        "{before:?} -> {after:?}"
    );
}

#[test]
fn an_edited_segment_shows_on_the_slices_at_once_and_then_as_its_surface() {
    use medxr_mesh::plugin::Surface;
    use medxr_segmentation::plugin::{SegmentEditor, SegmentSurface};
    use medxr_segmentation::{Overwrite, brush};
    let options = RenderOptions::slices(256, StandardView::Anterior, ProjectionKind::Ortho);
    let mut renderer =
        medxr::headless::HeadlessRenderer::new(phantom_volume(), &options).expect("renderer");
    let before = renderer.capture(None).expect("first frame");
    // A 15 mm ball of a pure red segment around the tumour, which the coronal plane cuts.
    let radius = 15.0;
    let world = renderer.world_mut();
    let mut editor = world.resource_mut::<SegmentEditor>();
    let map = editor
        .map
        .as_mut()
        .expect("the shown volume has a label map");
    let value = map.add_segment("ball", Some([1.0, 0.0, 0.0])).unwrap();
    let cells = brush::sphere(&map.geometry, TUMOUR_CENTER, radius);
    let summary = map.paint(value, &cells, Overwrite::Others, "paint");
    editor.active = Some(value);
    editor.changed(&summary);
    let painted = renderer.capture(None).expect("painted frame");
    let grey = grey_of(Structure::Tumour) as f32;
    let blend = |c: f32| (0.5 * grey + 0.5 * c).round() as u8;
    let expected = [blend(255.0), blend(0.0), blend(0.0)];
    let at = painted.pixel_at_lps(TUMOUR_CENTER).unwrap();
    for c in 0..3 {
        assert!(
            at[c].abs_diff(expected[c]) <= 2,
            "the tumour shows red over its grey: {at:?}, expected {expected:?}"
        );
    }
    let heart = DVec3::new(HEART_CENTER.x, 0.0, HEART_CENTER.z);
    assert_eq!(
        painted.pixel_at_lps(heart),
        before.pixel_at_lps(heart),
        "elsewhere nothing changes"
    );

    // With surfaces on, the ball appears as a closed surface of its volume.
    renderer
        .world_mut()
        .resource_mut::<SegmentEditor>()
        .surfaces = true;
    renderer
        .world_mut()
        .resource_mut::<SegmentEditor>()
        .changed_all();
    let with_surface = renderer.capture(None).expect("surface frame");
    let world = renderer.world_mut();
    let mut surfaces = world.query::<(&SegmentSurface, &Surface)>();
    let (segment, surface) = surfaces.single(world).expect("one segment surface");
    assert_eq!(segment.0, value);
    assert!(medxr_mesh::measure::topology(&surface.0).is_closed_manifold());
    let enclosed = medxr_mesh::measure::enclosed_volume(&surface.0);
    let ball = 4.0 / 3.0 * std::f64::consts::PI * radius.powi(3);
    assert!(
        (enclosed - ball).abs() / ball < 0.05,
        "enclosed {enclosed:.0} mm³ vs {ball:.0} mm³"
    );
    // Its front half stands before the coronal plane: the pixel is now the lit surface.
    assert_ne!(
        with_surface.pixel_at_lps(TUMOUR_CENTER),
        painted.pixel_at_lps(TUMOUR_CENTER)
    );
}

fn lesson_dir(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("medxr-lesson-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn png_pixels(path: &std::path::Path) -> Vec<u8> {
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(path).unwrap()));
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    buf.truncate(info.buffer_size());
    buf
}

#[test]
fn the_phantom_lesson_plays_headless_one_distinct_image_per_step_and_scores_scripted_answers() {
    let lesson =
        std::path::PathBuf::from(std::env::var_os("CARGO_MANIFEST_DIR").expect("run by cargo"))
            .join("assets/lessons/phantom-thorax.toml");
    let loaded = medxr::scene::lesson::read(&lesson).expect("the sample lesson is valid");
    let steps = loaded.lesson.steps.len();
    let dir = lesson_dir("play");
    let right = dir.join("right.json");
    std::fs::write(&right, r#"{"who": "A", "answers": [{"step": 1, "choice": 1}, {"step": 4, "point": [-80, 0, 40]}, {"step": 5, "measure": 21.0}, {"step": 6, "path": {"entry": [-80, -97, 45], "target": [-80, 0, 40]}}]}"#).unwrap();
    let report =
        medxr::commands::lesson::run_headless(&loaded, &dir.join("right"), Some(&right), 192)
            .unwrap();
    assert!(report.ends_with("score 4/4"), "{report}");
    // The path between the ribs: its clearance from the rib surface, as plan-path measures it.
    assert!(
        report.contains("step 7 answer: right Right: the path ends 0.0 mm from the target, 8."),
        "{report}"
    );
    let mut previous: Option<Vec<u8>> = None;
    for n in 1..=steps {
        let image = png_pixels(&dir.join(format!("right/step-{n:02}.png")));
        assert!(
            previous.as_ref().is_none_or(|p| *p != image),
            "step {n} looks like the step before"
        );
        previous = Some(image);
    }
    let results: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("right/results.json")).unwrap())
            .unwrap();
    assert_eq!(
        (
            results["who"].as_str(),
            results["score"].as_u64(),
            results["questions"].as_u64()
        ),
        (Some("A"), Some(4), Some(4))
    );

    // Wrong answers: the right lung, a point in the heart, 30 mm, a path grazing the rib at
    // z = 30 mm (its top 5 mm above the path's start, 4.4 mm from the needle's surface).
    let wrong = dir.join("wrong.json");
    std::fs::write(&wrong, r#"{"who": "B", "answers": [{"step": 1, "choice": 0}, {"step": 4, "point": [25, -35, -15]}, {"step": 5, "measure": 30.0}, {"step": 6, "path": {"entry": [-80, -97, 40], "target": [-80, 0, 40]}}]}"#).unwrap();
    let report =
        medxr::commands::lesson::run_headless(&loaded, &dir.join("wrong"), Some(&wrong), 192)
            .unwrap();
    assert!(
        report.contains("step 5 answer: wrong That is the blood pool (contrast), not the tumour."),
        "{report}"
    );
    assert!(
        report.contains(
            "step 7 answer: wrong Not yet: it comes 4.4 mm from the rib (5.0 mm is needed)."
        ),
        "{report}"
    );
    assert!(report.ends_with("score 0/4"), "{report}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn an_authored_lesson_saved_and_reloaded_renders_what_the_author_captured() {
    use medxr::scene::camera::OrbitCamera;
    use medxr_segmentation::plugin::SegmentEditor;
    use medxr_slicing::plugin::{SliceView, SliceWindow};
    let size = 160;
    let options = RenderOptions::slices(size, StandardView::Anterior, ProjectionKind::Perspective);
    let mut renderer =
        medxr::headless::HeadlessRenderer::new(phantom_volume(), &options).expect("renderer");
    renderer
        .world_mut()
        .resource_mut::<SegmentEditor>()
        .pending_map = Some(medxr_segmentation::phantom::labels());
    renderer.capture(None).unwrap();
    let dir = lesson_dir("author");
    let mut steps = Vec::new();
    let mut captured = Vec::new();
    // Three states an author might set up by hand.
    for n in 0..3 {
        let world = renderer.world_mut();
        match n {
            0 => {}
            1 => {
                *world.resource_mut::<VolumeStyle>() = VolumeStyle::slices();
                world.resource_mut::<SliceWindow>().0 = WindowLevel::PRESETS[1].1;
                for mut view in world.query::<&mut SliceView>().iter_mut(world) {
                    view.position_mm = TUMOUR_CENTER.dot(view.normal());
                }
                for mut orbit in world.query::<&mut OrbitCamera>().iter_mut(world) {
                    orbit.rotation =
                        StandardView::Left.rotation() * bevy::prelude::Quat::from_rotation_y(0.3);
                    orbit.zoom = 1.4;
                }
                let mut editor = world.resource_mut::<SegmentEditor>();
                let keep = [
                    editor
                        .map
                        .as_ref()
                        .unwrap()
                        .segment_named("tumour")
                        .unwrap()
                        .value,
                    editor
                        .map
                        .as_ref()
                        .unwrap()
                        .segment_named("lung")
                        .unwrap()
                        .value,
                ];
                editor.hidden = editor
                    .map
                    .as_ref()
                    .unwrap()
                    .segments()
                    .iter()
                    .map(|s| s.value)
                    .filter(|v| !keep.contains(v))
                    .collect();
                editor.changed_all();
            }
            _ => {
                let mut style = VolumeStyle::rendered(Mode::Mip);
                style.crop = [DVec3::new(0.0, 0.0, 0.3), DVec3::new(1.0, 0.6, 1.0)];
                *world.resource_mut::<VolumeStyle>() = style;
            }
        }
        let image = renderer.capture(None).unwrap();
        let mut step = medxr::scene::lesson::capture_step(renderer.world_mut());
        step.narration = format!("state {n}");
        steps.push(step);
        captured.push(image.rgba);
    }
    let lesson = medxr_lessons::Lesson {
        format: medxr_lessons::format::FORMAT,
        title: "authored".into(),
        author: String::new(),
        dataset: medxr_lessons::format::Dataset {
            volume: "phantom".into(),
            labels: None,
        },
        steps,
    };
    let path = dir.join("authored.toml");
    std::fs::write(&path, medxr_lessons::to_toml(&lesson)).unwrap();
    let loaded = medxr::scene::lesson::read(&path).expect("the saved lesson is valid");
    assert_eq!(loaded.lesson, lesson, "saved and reloaded unchanged");
    medxr::commands::lesson::run_headless(&loaded, &dir.join("played"), None, size).unwrap();
    for (n, expected) in captured.iter().enumerate() {
        let played = png_pixels(&dir.join(format!("played/step-{:02}.png", n + 1)));
        let (mean, max) = difference(&played, expected);
        assert!(
            max <= 1 && mean < 0.01,
            "step {}: played differs from captured (mean {mean}, max {max})",
            n + 1
        );
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The GPU DRR node's optical lengths for a beam, and its CPU twin's at the same geometry.
fn gpu_and_cpu_drr(
    ct: &Volume,
    pose: medxr_radiotherapy::beam::BeamPose,
    detector: &medxr_radiotherapy::drr::Detector,
) -> (Vec<f32>, Vec<f32>) {
    use medxr_radiotherapy::drr::{Attenuation, Integrator, MuVolume, optical_length};
    let mu = MuVolume::new(ct, &Attenuation::default(), None).unwrap();
    let frame = pose.frame();
    let mut gpu = medxr::headless::drr::GpuDrr::new(
        &mu,
        detector,
        medxr_rendering::DrrShading::default(),
        true,
    )
    .expect("GPU DRR");
    gpu.set_beam(&frame, detector);
    let on_gpu = gpu.optical_length().expect("GPU DRR readback");
    let on_cpu = optical_length(&mu, &frame, detector, Integrator::Sampled).unwrap();
    (on_gpu, on_cpu)
}

/// Every pixel within 1 % of the CPU twin (and 1e-4 absolute, for rays that barely graze the CT).
fn assert_drrs_agree(gpu: &[f32], cpu: &[f32], what: &str) {
    assert_eq!(gpu.len(), cpu.len());
    let mut worst: f32 = 0.0;
    for (n, (g, c)) in gpu.iter().zip(cpu).enumerate() {
        let error = (g - c).abs();
        assert!(
            error <= 0.01 * c + 1e-4,
            "{what}: pixel {n}: GPU {g} vs CPU {c}"
        );
        worst = worst.max(error / c.max(1e-3));
    }
    eprintln!("{what}: worst relative difference {worst:.2e}");
}

#[test]
fn the_gpu_drr_of_a_water_box_is_mu_times_the_analytic_path_length() {
    use medxr_radiotherapy::drr::{Detector, MU_WATER};
    use medxr_volume::{Geometry, Modality, Rescale, Voxels};
    // 160x120x80 mm of water in 1 mm voxels, faces on voxel edges, in air.
    let (size, lo, hi) = ([200, 160, 120], [20, 20, 20], [180, 140, 100]);
    let g = Geometry::axis_aligned(size, DVec3::ONE, DVec3::new(-99.5, -79.5, -59.5)).unwrap();
    let voxels = (0..g.voxel_count())
        .map(|n| {
            let p = [n % 200, (n / 200) % 160, n / (200 * 160)];
            if (0..3).all(|a| p[a] >= lo[a] && p[a] < hi[a]) {
                0i16
            } else {
                -1000
            }
        })
        .collect();
    let ct = Volume::new(
        g,
        Voxels::I16(voxels),
        Rescale::IDENTITY,
        Modality::Ct,
        "box",
    )
    .unwrap();
    let detector = Detector {
        sid: 1500.0,
        size_mm: [300.0, 240.0],
        pixels: [100, 80],
    };
    let beam = BeamPose::head_first_supine(0.0, 0.0, 0.0, DVec3::ZERO);
    let (gpu, cpu) = gpu_and_cpu_drr(&ct, beam, &detector);
    assert_drrs_agree(&gpu, &cpu, "water box");
    // Anterior beam: rays that enter the front face (y = -60) and leave the back face (y = 60)
    // at least 1.5 mm inside their edges cross exactly 120 mm of water, over their cosine.
    let frame = beam.frame();
    let mut checked = 0;
    for row in 0..80 {
        for column in 0..100 {
            let target = detector.pixel_lps(&frame, column, row);
            let d = target - frame.source;
            let at = |y: f64| frame.source + d * ((y - frame.source.y) / d.y);
            let inside = |p: DVec3| p.x.abs() < 80.0 - 1.5 && p.z.abs() < 40.0 - 1.5;
            if !(inside(at(-60.0)) && inside(at(60.0))) {
                continue;
            }
            let length = 120.0 * d.length() / d.y;
            let value = gpu[row * 100 + column] as f64;
            let error = (value - MU_WATER * length).abs() / (MU_WATER * length);
            assert!(
                error < 0.005,
                "pixel ({column}, {row}): {value} vs {}",
                MU_WATER * length
            );
            checked += 1;
        }
    }
    assert!(checked > 1000, "{checked} pixels checked");
}

#[test]
fn the_gpu_drr_matches_its_cpu_twin_on_the_phantom_and_the_chest_ct() {
    use medxr_radiotherapy::drr::Detector;
    let detector = Detector {
        sid: 1500.0,
        size_mm: [400.0, 400.0],
        pixels: [128, 128],
    };
    let phantom = phantom_volume();
    let (gpu, cpu) = gpu_and_cpu_drr(
        &phantom,
        BeamPose::head_first_supine(30.0, 15.0, 10.0, TUMOUR_CENTER),
        &detector,
    );
    assert_drrs_agree(&gpu, &cpu, "phantom, oblique beam");
    // Pixels 3.125 mm wide and 6.25 mm tall, as a detector binned unevenly has.
    let binned = Detector {
        sid: 1500.0,
        size_mm: [400.0, 400.0],
        pixels: [128, 64],
    };
    let (gpu, cpu) = gpu_and_cpu_drr(
        &phantom,
        BeamPose::head_first_supine(30.0, 15.0, 10.0, TUMOUR_CENTER),
        &binned,
    );
    assert_drrs_agree(&gpu, &cpu, "phantom, non-square pixels");
    let Some(path) = medxr_volume::shared_data("ct-chest-nrrd/lung1_image.nrrd") else {
        return;
    };
    let ct = medxr_volume::open(&path, &Default::default()).unwrap();
    let (gpu, cpu) = gpu_and_cpu_drr(
        &ct,
        BeamPose::head_first_supine(0.0, 0.0, 0.0, ct.geometry.center_lps()),
        &detector,
    );
    assert_drrs_agree(&gpu, &cpu, "chest CT, anterior beam");
}

/// The beam's-eye view as the viewer draws it (the GPU node's DRR mode, seen by the BEV camera),
/// read back and held against the CPU twin at `pose`: every pixel grey, opaque, and within the
/// grey levels that optical lengths 1 % (and 1e-4) either side of the CPU's map to, plus one for
/// the sRGB round trip. Returns the image.
fn bev_matching_the_cpu_twin(
    renderer: &mut medxr::headless::HeadlessRenderer,
    ct: &Volume,
    pose: &BeamPose,
) -> Vec<u8> {
    use medxr_radiotherapy::drr::{Attenuation, Integrator, MuVolume, intensity, optical_length};
    let bev = renderer
        .world_mut()
        .resource::<medxr_radiotherapy::plugin::BevView>()
        .clone();
    let image = renderer.capture_image(&bev.image).unwrap();
    assert_eq!(
        [image.width() as usize, image.height() as usize],
        bev.detector.pixels
    );
    let rgba = image.data.unwrap();
    let mu = MuVolume::new(ct, &Attenuation::default(), None).unwrap();
    let lengths = optical_length(&mu, &pose.frame(), &bev.detector, Integrator::Sampled).unwrap();
    let level = |l: f32| (intensity(l, 1.0) * 255.0).round() as i32;
    let mut through_the_body = 0;
    for (n, (pixel, &l)) in rgba.chunks_exact(4).zip(&lengths).enumerate() {
        let grey = pixel[0] as i32;
        assert!(
            pixel[1] == pixel[0] && pixel[2] == pixel[0] && pixel[3] == 255,
            "pixel {n}: {pixel:?} is not opaque grey"
        );
        let (lo, hi) = (level(l * 0.99 - 1e-4) - 1, level(l * 1.01 + 1e-4) + 1);
        assert!(
            (lo..=hi).contains(&grey),
            "pixel {n}: GPU grey {grey}, CPU twin {} (optical length {l})",
            level(l)
        );
        through_the_body += usize::from(l > 1.0);
    }
    // The torso fills much of the 400 mm detector.
    assert!(through_the_body > rgba.len() / 4 / 4, "{through_the_body}");
    rgba
}

#[test]
fn a_plan_beam_on_the_phantom_shows_its_ssd_drr_and_a_light_field_that_follows_the_gantry() {
    use medxr_radiotherapy::plugin::RtScene;
    let beams = if let Some(plan) = medxr_volume::shared_data("rt/06MV_plan.dcm") {
        let plan = medxr_volume::rt::read_plan(&plan).unwrap();
        medxr_radiotherapy::plan::planned_beams(&plan, 0).unwrap()
    } else {
        // Without the plan (not in CI, where shared_data insists on it) a beam made here stands in.
        vec![medxr_radiotherapy::plan::PlannedBeam {
            number: 6,
            name: "10x10".into(),
            pose: BeamPose::head_first_supine(0.0, 0.0, 0.0, DVec3::new(0.0, -200.0, 0.0)),
            aperture: medxr_radiotherapy::beam::Aperture {
                rects: vec![[glam::DVec2::splat(-50.0), glam::DVec2::splat(50.0)]],
            },
            plan_ssd: Some(900.0),
        }]
    };
    let mut renderer = medxr::headless::HeadlessRenderer::new(
        phantom_volume(),
        &RenderOptions::slices(128, StandardView::Anterior, ProjectionKind::Perspective),
    )
    .unwrap();
    let ten = beams.iter().position(|b| b.name == "10x10").unwrap();
    let mut scene = RtScene::new(beams, None);
    scene.select(ten);
    renderer.world_mut().insert_resource(scene);
    let settle = |renderer: &mut medxr::headless::HeadlessRenderer| {
        for _ in 0..200 {
            renderer.capture(None).unwrap();
            if renderer.world_mut().resource::<RtScene>().settled() {
                return;
            }
            std::thread::sleep(std::time::Duration::from_millis(50));
        }
        panic!("the beam's SSD, light field and DRR never settled");
    };
    settle(&mut renderer);
    let (a, b) = medxr_volume::phantom::anatomy::TORSO_SEMI_AXES;
    let on_skin = |p: &DVec3| {
        let f = (p.x / a).powi(2) + (p.y / b).powi(2) - 1.0;
        f.abs() / (2.0 * p.x / (a * a)).hypot(2.0 * p.y / (b * b)) < 0.7
    };
    let front_field = {
        let scene = renderer.world_mut().resource::<RtScene>();
        // Anterior beam, isocentre 200 mm in front of the phantom's centre: the source is 1200 mm
        // in front, the skin 110 mm.
        assert!((scene.ssd.unwrap() - 1090.0).abs() < 0.5, "{:?}", scene.ssd);
        assert_eq!(scene.light_field.len(), 1);
        assert!(scene.light_field[0].iter().all(on_skin));
        scene.light_field[0].clone()
    };
    let pose = renderer.world_mut().resource::<RtScene>().pose.unwrap();
    let front_drr = bev_matching_the_cpu_twin(&mut renderer, &phantom_volume(), &pose);
    // Drag the gantry to 30 degrees: the source swings to the patient's left and, the isocentre
    // being 90 mm in front of the skin, the field on the skin swings to the right.
    let mut turned = renderer.world_mut().resource::<RtScene>().pose.unwrap();
    turned.gantry = 30.0;
    renderer
        .world_mut()
        .resource_mut::<RtScene>()
        .set_pose(turned);
    settle(&mut renderer);
    let turned_drr = bev_matching_the_cpu_twin(&mut renderer, &phantom_volume(), &turned);
    assert_ne!(turned_drr, front_drr);
    let scene = renderer.world_mut().resource::<RtScene>();
    let field = &scene.light_field[0];
    assert!(field.iter().all(on_skin));
    let mean_x = |f: &[DVec3]| f.iter().map(|p| p.x).sum::<f64>() / f.len() as f64;
    assert!(
        mean_x(field) < mean_x(&front_field) - 20.0,
        "{} vs {}",
        mean_x(field),
        mean_x(&front_field)
    );
    // The tilted axis meets the torso's ellipse where the quadratic says.
    let f = turned.frame();
    let (o, d) = (f.source, -f.towards_source);
    let (ox, oy, dx, dy) = (o.x / a, o.y / b, d.x / a, d.y / b);
    let (qa, qb, qc) = (
        dx * dx + dy * dy,
        2.0 * (ox * dx + oy * dy),
        ox * ox + oy * oy - 1.0,
    );
    let expected = (-qb - (qb * qb - 4.0 * qa * qc).sqrt()) / (2.0 * qa);
    assert!(
        (scene.ssd.unwrap() - expected).abs() < 0.7,
        "{:?} vs {expected}",
        scene.ssd
    );
    // Another scan shown (here the phantom 50 mm to the patient's left): the skin, the SSD and the
    // beam's-eye view are made again for it, and the first one's view is gone.
    let mut moved = (*phantom_volume()).clone();
    moved.geometry.origin.x += 50.0;
    let moved = Arc::new(moved);
    renderer
        .world_mut()
        .insert_resource(medxr::scene::ShownVolume(Some(
            medxr::scene::Shown::from_loaded(medxr_volume::Loaded::generated((*moved).clone())),
        )));
    renderer
        .world_mut()
        .resource_mut::<RtScene>()
        .set_pose(pose);
    settle(&mut renderer);
    // Anterior, isocentre 200 mm in front of the old centre: the torso's front 50 mm off its own
    // centre lies at y = -b sqrt(1 - (50 / a)^2).
    let skin_y = -b * (1.0 - (50.0 / a) * (50.0f64 / a)).sqrt();
    let ssd = renderer.world_mut().resource::<RtScene>().ssd.unwrap();
    assert!(
        (ssd - (1200.0 + skin_y)).abs() < 0.7,
        "{ssd} vs {}",
        1200.0 + skin_y
    );
    let world = renderer.world_mut();
    let views = world
        .query::<&medxr_rendering::plugin::OffscreenVolume>()
        .iter(world)
        .count();
    assert_eq!(views, 1, "one beam's-eye view");
    bev_matching_the_cpu_twin(&mut renderer, &moved, &pose);
}

/// The phantom with what a resection removed set to air, as the viewer shows it.
fn resected(cut: &medxr_rehearsal::resect::Resection) -> Arc<Volume> {
    let volume = phantom_volume();
    let medxr_volume::Voxels::I16(stored) = &volume.voxels else {
        panic!("the phantom is 16-bit");
    };
    let whole = volume.geometry.size.map(|n| 0..=n - 1);
    let air = *stored.iter().min().unwrap();
    Arc::new(
        Volume::new(
            volume.geometry.clone(),
            medxr_volume::Voxels::I16(cut.masked(stored, &whole, air)),
            volume.rescale,
            volume.modality,
            "phantom after a resection",
        )
        .unwrap(),
    )
}

#[test]
fn after_a_resection_the_ray_marcher_shows_what_lies_behind_the_cut_as_the_cpu_reference_does() {
    // A 24 mm burr through the anterior chest wall over the heart, from outside the skin (at
    // y = -110 mm here) to 10 mm short of the heart's front (y = -85 mm).
    let mut cut = medxr_rehearsal::resect::Resection::new(&phantom_volume().geometry);
    let (outside, inside) = (
        DVec3::new(25.0, -125.0, -15.0),
        DVec3::new(25.0, -95.0, -15.0),
    );
    cut.stroke(&[outside, inside], 12.0, None).unwrap();
    let after = resected(&cut);
    // Soft tissue composited front to back, framed on the cut.
    let options = RenderOptions {
        style: VolumeStyle {
            preset: Some(Preset::CtSoftTissue),
            ..VolumeStyle::rendered(Mode::Dvr)
        },
        frame: Some((inside, 40.0)),
        ..RenderOptions::slices(128, StandardView::Anterior, ProjectionKind::Ortho)
    };
    let before = render_frame(phantom_volume(), &options).expect("gpu render");
    let gpu = render_frame(after.clone(), &options).expect("gpu render");
    let cpu = render_frame_cpu(after, &options).expect("cpu render");
    assert_shows_the_volume_as_the_cpu_does("iso after a resection", &gpu, &cpu);
    // In the hole the rays pass the removed skin, fat and muscle and reach the heart.
    let hole = gpu.pixel_at_lps(inside).unwrap();
    let skin = before.pixel_at_lps(inside).unwrap();
    let apart = (0..3)
        .map(|c| hole[c].abs_diff(skin[c]) as u32)
        .sum::<u32>();
    println!("pixel over the cut: {skin:?} before, {hole:?} after");
    assert!(apart > 30, "{skin:?} before, {hole:?} after");
    // Away from the cut the surface is untouched.
    let away = DVec3::new(25.0 - 30.0, -100.0, -15.0 - 30.0);
    assert_eq!(gpu.pixel_at_lps(away), before.pixel_at_lps(away));
}

#[test]
fn the_viewers_burr_writes_only_the_changed_box_into_the_volume_texture_and_shows_the_cut() {
    use medxr::scene::rehearsal::Rehearsal;
    use medxr::scene::tools::ToolState;
    use medxr_gestures::tools::{Hand, ToolEvent};
    let options = RenderOptions {
        style: VolumeStyle {
            preset: Some(Preset::CtSoftTissue),
            ..VolumeStyle::rendered(Mode::Dvr)
        },
        frame: Some((DVec3::new(25.0, -95.0, -15.0), 40.0)),
        ..RenderOptions::slices(128, StandardView::Anterior, ProjectionKind::Ortho)
    };
    let mut renderer =
        medxr::headless::HeadlessRenderer::new(phantom_volume(), &options).expect("renderer");
    let before = renderer.capture(None).unwrap();
    // The burr held down while it moves from outside the skin into the chest wall, frame by
    // frame, as the tools report it.
    renderer.world_mut().insert_resource(ToolState::default());
    let dabs: Vec<DVec3> = (0..=30)
        .map(|n| DVec3::new(25.0, -125.0 + n as f64, -15.0))
        .collect();
    {
        let world = renderer.world_mut();
        world.resource_mut::<Rehearsal>().burr_diameter_mm = 24.0;
        let mut desk = world.resource_mut::<ToolState>();
        desk.rehearsal_events
            .extend(dabs.iter().map(|&lps| ToolEvent::Burred {
                hand: Hand::Right,
                lps,
            }));
        desk.rehearsal_events
            .push(ToolEvent::BurrLifted { hand: Hand::Right });
    }
    let after = renderer.capture(None).unwrap();
    // The same cut made whole, its volume uploaded whole.
    let mut cut = medxr_rehearsal::resect::Resection::new(&phantom_volume().geometry);
    cut.stroke(&dabs, 12.0, None).unwrap();
    let whole = render_frame(resected(&cut), &options).expect("gpu render");
    let removed = renderer
        .world_mut()
        .resource::<ToolState>()
        .cut
        .as_ref()
        .map(|c| c.resection.removed_ml())
        .unwrap();
    assert!((removed - cut.removed_ml()).abs() < 1e-9, "{removed} ml");
    let (mean, p99) = difference(&after.rgba, &whole.rgba);
    println!("in place vs whole upload: mean {mean:.3}/255, 99th percentile {p99}/255");
    assert!(
        mean < 0.05 && p99 <= 1,
        "mean {mean}, 99th percentile {p99}"
    );
    let inside = DVec3::new(25.0, -95.0, -15.0);
    assert_ne!(after.pixel_at_lps(inside), before.pixel_at_lps(inside));
}

#[test]
fn the_viewers_blade_cuts_a_slab_through_the_chest_wall_as_the_resection_alone_does() {
    use medxr::scene::rehearsal::Rehearsal;
    use medxr::scene::tools::ToolState;
    use medxr_gestures::tools::{Hand, ToolEvent};
    use medxr_rehearsal::resect::{Blade, BladePose, Resection};
    let options = RenderOptions {
        style: VolumeStyle {
            preset: Some(Preset::CtSoftTissue),
            ..VolumeStyle::rendered(Mode::Dvr)
        },
        frame: Some((DVec3::new(25.0, -95.0, -15.0), 40.0)),
        ..RenderOptions::slices(128, StandardView::Anterior, ProjectionKind::Ortho)
    };
    let mut renderer =
        medxr::headless::HeadlessRenderer::new(phantom_volume(), &options).expect("renderer");
    let before = renderer.capture(None).unwrap();
    // A blade held upright from in front of the skin, reaching 40 mm back into the chest, swept
    // 30 mm to the patient's left frame by frame, as the tools report it.
    renderer.world_mut().insert_resource(ToolState::default());
    let blade = Blade {
        depth_mm: 40.0,
        width_mm: 24.0,
        thickness_mm: 2.0,
    };
    let poses: Vec<BladePose> = (0..=15)
        .map(|n| BladePose {
            tip: DVec3::new(10.0 + 2.0 * n as f64, -135.0, -15.0),
            along: DVec3::Y,
            across: DVec3::Z,
        })
        .collect();
    {
        let world = renderer.world_mut();
        world.resource_mut::<Rehearsal>().blade = blade;
        let mut desk = world.resource_mut::<ToolState>();
        desk.rehearsal_events
            .extend(poses.iter().map(|p| ToolEvent::Bladed {
                hand: Hand::Right,
                tip: p.tip,
                along: p.along,
                across: p.across,
            }));
        desk.rehearsal_events
            .push(ToolEvent::BladeLifted { hand: Hand::Right });
    }
    let after = renderer.capture(None).unwrap();
    // The same cut made by the resection alone, its volume uploaded whole.
    let mut cut = Resection::new(&phantom_volume().geometry);
    cut.cut(&poses[0], &poses[0], &blade, None, false).unwrap();
    for pair in poses.windows(2) {
        cut.cut(&pair[0], &pair[1], &blade, None, true).unwrap();
    }
    let desk = renderer.world_mut().resource::<ToolState>();
    let viewer_cut = &desk.cut.as_ref().unwrap().resection;
    assert!((viewer_cut.removed_ml() - cut.removed_ml()).abs() < 1e-9);
    // The slab, all inside the phantom's grid: 40 mm deep, 24 wide, 30 + 2 mm along x.
    assert!(
        (cut.removed_ml() - 40.0 * 24.0 * 32.0 / 1000.0).abs() < 0.05 * 30.72,
        "{} ml",
        cut.removed_ml()
    );
    let whole = render_frame(resected(&cut), &options).expect("gpu render");
    let (mean, p99) = difference(&after.rgba, &whole.rgba);
    println!("blade, in place vs whole upload: mean {mean:.3}/255, 99th percentile {p99}/255");
    assert!(
        mean < 0.05 && p99 <= 1,
        "mean {mean}, 99th percentile {p99}"
    );
    let inside = DVec3::new(25.0, -110.0, -15.0);
    assert_ne!(after.pixel_at_lps(inside), before.pixel_at_lps(inside));
    // The frames of one held blade are one stroke: one undo takes it all back.
    let mut undone = cut.clone();
    assert!(undone.undo().is_some() && undone.removed_ml() == 0.0);
}

#[test]
fn a_burr_stroke_opens_the_slices_the_isosurface_and_the_segment_surfaces_where_it_cut() {
    use bevy::prelude::{ChildOf, Color, Entity, With};
    use medxr::scene::tools::ToolState;
    use medxr_gestures::tools::{Hand, ToolEvent};
    use medxr_mesh::plugin::{Surface, SurfaceRequest};
    use medxr_segmentation::plugin::{SegmentEditor, SegmentSurface};
    use medxr_segmentation::{Overwrite, brush};
    use medxr_slicing::Orientation;
    use medxr_slicing::plugin::{SliceRender, SliceView};
    use medxr_volume::plugin::PatientVolume;
    let options = RenderOptions::slices(64, StandardView::Anterior, ProjectionKind::Ortho);
    let mut renderer =
        medxr::headless::HeadlessRenderer::new(phantom_volume(), &options).expect("renderer");
    renderer.capture(None).expect("first frame");
    // The skin's surface, and a 15 mm ball segment in the chest wall in front of the heart.
    let ball = DVec3::new(25.0, -100.0, -15.0);
    let world = renderer.world_mut();
    let volume = world
        .query_filtered::<Entity, With<PatientVolume>>()
        .single(world)
        .unwrap();
    world.spawn((
        SurfaceRequest {
            iso: -500.0,
            taubin: 0,
            color: Color::WHITE,
        },
        ChildOf(volume),
    ));
    let mut editor = world.resource_mut::<SegmentEditor>();
    let map = editor
        .map
        .as_mut()
        .expect("the shown volume has a label map");
    let value = map.add_segment("wall", Some([1.0, 0.0, 0.0])).unwrap();
    let cells = brush::sphere(&map.geometry, ball, 15.0);
    map.paint(value, &cells, Overwrite::Others, "paint");
    editor.surfaces = true;
    editor.changed_all();
    // The axial plane through the burr's axis.
    let world = renderer.world_mut();
    for mut view in world.query::<&mut SliceView>().iter_mut(world) {
        if view.orientation == Orientation::Axial {
            view.position_mm = ball.z;
        }
    }
    renderer.capture(None).expect("surfaces frame");
    // The axial slice's value at an LPS point on it.
    let axial_at = |renderer: &mut medxr::headless::HeadlessRenderer, lps: DVec3| {
        let world = renderer.world_mut();
        let mut views = world.query::<(&SliceView, &SliceRender)>();
        let (_, render) = views
            .iter(world)
            .find(|(v, _)| v.orientation == Orientation::Axial)
            .unwrap();
        let image = &render.image;
        let d = lps - image.plane.corners()[0];
        let column = (d.dot(image.plane.u) / image.pixel_mm.0) as usize;
        let row = (d.dot(image.plane.v) / image.pixel_mm.1) as usize;
        image.values[row * image.width + column]
    };
    let in_the_wall = DVec3::new(25.0, -105.0, ball.z);
    assert!(
        axial_at(&mut renderer, in_the_wall) > -200.0,
        "tissue before the cut"
    );
    // A 24 mm burr from outside the skin (y = -110 mm) into the ball, as the tools report it.
    let (from, to, radius) = (DVec3::new(25.0, -125.0, -15.0), ball, 12.0);
    let inside_the_cut = |surface: &medxr_mesh::Mesh| {
        surface
            .positions
            .iter()
            .filter(|p| {
                let p = DVec3::from_array(p.map(f64::from));
                let t = ((p - from).dot(to - from) / (to - from).length_squared()).clamp(0.0, 1.0);
                // A voxel (up to 2.5 mm here) inside the burr's capsule.
                p.distance(from + (to - from) * t) < radius - 2.5
            })
            .count()
    };
    let surfaces = |renderer: &mut medxr::headless::HeadlessRenderer| {
        let world = renderer.world_mut();
        let mut query =
            world.query::<(&Surface, Option<&SurfaceRequest>, Option<&SegmentSurface>)>();
        let skin = query
            .iter(world)
            .find(|(_, r, _)| r.is_some())
            .unwrap()
            .0
            .0
            .clone();
        let wall = query
            .iter(world)
            .find(|(_, _, s)| s.is_some())
            .unwrap()
            .0
            .0
            .clone();
        (skin, wall)
    };
    let (skin, wall) = surfaces(&mut renderer);
    assert!(inside_the_cut(&skin) > 50 && inside_the_cut(&wall) > 50);
    renderer.world_mut().insert_resource(ToolState::default());
    {
        let mut desk = renderer.world_mut().resource_mut::<ToolState>();
        desk.rehearsal_events
            .extend((0..=25).map(|n| ToolEvent::Burred {
                hand: Hand::Right,
                lps: from + (to - from) * (n as f64 / 25.0),
            }));
        desk.rehearsal_events
            .push(ToolEvent::BurrLifted { hand: Hand::Right });
    }
    renderer
        .world_mut()
        .resource_mut::<medxr::scene::rehearsal::Rehearsal>()
        .burr_diameter_mm = 2.0 * radius;
    renderer.capture(None).expect("cut frame");
    let (cut_skin, cut_wall) = surfaces(&mut renderer);
    // The slice shows the cut as empty; beside it the tissue stays.
    assert!(axial_at(&mut renderer, in_the_wall).is_nan());
    assert!(axial_at(&mut renderer, in_the_wall + DVec3::X * 20.0) > -200.0);
    assert_eq!(inside_the_cut(&cut_skin), 0);
    assert_eq!(inside_the_cut(&cut_wall), 0);
    // The hole's wall: the cut ball's surface now reaches into the capsule's rim, and it encloses
    // less than the whole ball.
    let enclosed = |m: &medxr_mesh::Mesh| medxr_mesh::measure::enclosed_volume(m);
    assert!(enclosed(&cut_wall) < enclosed(&wall) - 1000.0);
    // Undone, the surfaces are whole again.
    let mut desk = renderer.world_mut().resource_mut::<ToolState>();
    let cut = desk.cut.as_mut().unwrap();
    cut.resection.undo().unwrap();
    renderer.capture(None).expect("undone frame");
    let (skin_again, wall_again) = surfaces(&mut renderer);
    assert!(axial_at(&mut renderer, in_the_wall) > -200.0);
    assert_eq!(skin_again.positions, skin.positions);
    assert_eq!(wall_again.positions, wall.positions);
}
