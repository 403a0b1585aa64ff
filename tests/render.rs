//! Headless renders of the embedded phantom through the app's real plugins, checked pixel by pixel
//! against the phantom's known anatomy. Needs a Vulkan adapter (lavapipe on CI).

use glam::DVec3;
use medxr::camera::{ProjectionKind, StandardView};
use medxr::headless::{RenderOptions, RenderedFrame, render_frame};
use medxr::scene::BACKGROUND;
use medxr_slicing::WindowLevel;
use medxr_volume::phantom::anatomy::{HEART_CENTER, TUMOUR_CENTER};
use medxr_volume::phantom::{self, Structure};
use medxr_volume::Volume;
use std::sync::{Arc, OnceLock};

fn phantom_volume() -> Arc<Volume> {
    static VOLUME: OnceLock<Arc<Volume>> = OnceLock::new();
    VOLUME.get_or_init(|| Arc::new(phantom::generate())).clone()
}

fn render(view: StandardView, projection: ProjectionKind) -> RenderedFrame {
    let options = RenderOptions { width: 256, height: 256, view, projection, log: false, window: None };
    render_frame(phantom_volume(), &options).expect("headless render")
}

/// The sRGB byte the default (wide) window gives a structure.
fn grey_of(structure: Structure) -> u8 {
    (WindowLevel::PRESETS[0].1.grey(structure.hu() as f64) * 255.0).round() as u8
}

fn background() -> [u8; 4] {
    let c = BACKGROUND.to_srgba();
    [(c.red * 255.0).round() as u8, (c.green * 255.0).round() as u8, (c.blue * 255.0).round() as u8, 255]
}

/// The rendered pixel at an LPS point shows `structure`'s grey (within 2 levels of filtering).
/// Test points sit at least 4 mm inside their structure (a 256-pixel view has about 2.3 mm
/// pixels, the phantom 2.5 mm slices) and off the planes seen edge-on, whose outlines cross there.
fn assert_shows(frame: &RenderedFrame, lps: DVec3, structure: Structure) {
    for offset in [DVec3::ZERO, DVec3::X, -DVec3::X, DVec3::Y, -DVec3::Y, DVec3::Z, -DVec3::Z] {
        let p = lps + offset * 4.0;
        assert_eq!(phantom::structure_at(p), structure, "test point {lps} is not inside {structure:?} at {p}");
    }
    let pixel = frame.pixel_at_lps(lps).unwrap_or_else(|| panic!("{lps} is outside the image"));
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
        assert_eq!(frame.project_lps(DVec3::ZERO).map(|p| p.round()), Some(glam::Vec2::new(128.0, 128.0)));
        assert_shows(&frame, DVec3::new(10.0, 0.0, -20.0), Structure::Myocardium);
        // Patient left (+x) is on the image right, superior (+z) at the top.
        assert!(x_of(&frame, DVec3::new(100.0, 0.0, 0.0)) > x_of(&frame, DVec3::new(-100.0, 0.0, 0.0)) + 50.0);
        assert!(y_of(&frame, DVec3::new(0.0, 0.0, 100.0)) + 50.0 < y_of(&frame, DVec3::new(0.0, 0.0, -100.0)));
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
    assert!(x_of(&frame, DVec3::new(100.0, 0.0, 0.0)) > x_of(&frame, DVec3::new(-100.0, 0.0, 0.0)) + 50.0);
    assert!(y_of(&frame, DVec3::new(0.0, -80.0, 0.0)) + 40.0 < y_of(&frame, DVec3::new(0.0, 80.0, 0.0)));
    let blood = DVec3::new(HEART_CENTER.x, HEART_CENTER.y, 0.0);
    assert_shows(&frame, blood, Structure::BloodPool);
    assert_shows(&frame, mirrored(blood), Structure::Myocardium);
    assert_shows(&frame, DVec3::new(80.0, 10.0, 0.0), Structure::Lung);
    assert_shows(&frame, DVec3::new(30.0, -150.0, 0.0), Structure::Air);
}

#[test]
fn posterior_and_superior_views_mirror_their_opposites() {
    let posterior = render(StandardView::Posterior, ProjectionKind::Ortho);
    assert!(x_of(&posterior, DVec3::new(100.0, 0.0, 0.0)) + 50.0 < x_of(&posterior, DVec3::new(-100.0, 0.0, 0.0)));
    assert_shows(&posterior, TUMOUR_CENTER, Structure::Tumour);
    assert!(x_of(&posterior, TUMOUR_CENTER) > 128.0);
    let superior = render(StandardView::Superior, ProjectionKind::Ortho);
    assert!(x_of(&superior, DVec3::new(100.0, 0.0, 0.0)) + 50.0 < x_of(&superior, DVec3::new(-100.0, 0.0, 0.0)));
    assert!(y_of(&superior, DVec3::new(0.0, -80.0, 0.0)) + 40.0 < y_of(&superior, DVec3::new(0.0, 80.0, 0.0)));
    let right = render(StandardView::Right, ProjectionKind::Ortho);
    assert!(x_of(&right, DVec3::new(0.0, 70.0, 15.0)) + 40.0 < x_of(&right, DVec3::new(0.0, -70.0, 15.0)));
}

#[test]
fn changing_the_window_re_windows_the_slices_on_screen() {
    let lung = WindowLevel::PRESETS[1].1;
    let options = RenderOptions {
        width: 256,
        height: 256,
        view: StandardView::Anterior,
        projection: ProjectionKind::Ortho,
        log: false,
        window: Some(lung),
    };
    let frame = render_frame(phantom_volume(), &options).expect("headless render");
    let pixel = frame.pixel_at_lps(TUMOUR_CENTER).unwrap();
    // Tumour +60 HU in the lung window (-1350..150 HU) is near white; the wide window gave 135.
    let expected = (lung.grey(60.0) * 255.0).round() as u8;
    assert!(pixel[0].abs_diff(expected) <= 2, "tumour shows {pixel:?}, expected grey {expected}");
}
