//! Rays against the body surface: source-to-skin distance along the central axis or any ray, and
//! the light field (the aperture projected from the source onto the skin).

use crate::beam::{Aperture, BeamFrame};
use glam::{DVec2, DVec3};
pub use medxr_mesh::raycast::RayMesh;

/// Source-to-skin distance (mm) along the beam's central axis; `None` when the axis misses the body.
pub fn ssd(frame: &BeamFrame, skin: &RayMesh) -> Option<f64> {
    skin.first_hit(frame.source, -frame.towards_source)
}

/// Source-to-skin distance along the ray from the source through the isocentre-plane point `p`
/// (beam coordinates, mm) and where that ray enters the skin.
pub fn ssd_through(frame: &BeamFrame, skin: &RayMesh, p: DVec2) -> Option<(f64, DVec3)> {
    let dir = (frame.at_isocenter_plane(p) - frame.source).normalize();
    skin.first_hit(frame.source, dir)
        .map(|t| (t, frame.source + dir * t))
}

/// The light field on the skin: each aperture outline loop projected from the source, as polylines
/// of hit points (a loop breaks where its rays miss the body).
pub fn light_field(
    frame: &BeamFrame,
    aperture: &Aperture,
    skin: &RayMesh,
    step_mm: f64,
) -> Vec<Vec<DVec3>> {
    let mut lines = Vec::new();
    for outline in aperture.outline(step_mm) {
        let mut line: Vec<DVec3> = Vec::new();
        for p in outline.iter().chain(outline.first()) {
            match ssd_through(frame, skin, *p) {
                Some((_, hit)) => line.push(hit),
                None if line.len() > 1 => lines.push(std::mem::take(&mut line)),
                None => line.clear(),
            }
        }
        if line.len() > 1 {
            lines.push(line);
        }
    }
    lines
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::beam::BeamPose;
    use crate::body::{BodyOptions, SKIN_HU, body_mask, body_surface};
    use medxr_volume::phantom;

    /// Where a ray first meets the phantom's elliptical torso, analytically.
    fn ellipse_entry(origin: DVec3, dir: DVec3) -> f64 {
        let (a, b) = phantom::anatomy::TORSO_SEMI_AXES;
        let (ox, oy, dx, dy) = (origin.x / a, origin.y / b, dir.x / a, dir.y / b);
        let qa = dx * dx + dy * dy;
        let qb = 2.0 * (ox * dx + oy * dy);
        let qc = ox * ox + oy * oy - 1.0;
        (-qb - (qb * qb - 4.0 * qa * qc).sqrt()) / (2.0 * qa)
    }

    #[test]
    fn ssd_on_the_phantom_matches_the_analytic_torso_and_the_light_field_lies_on_it() {
        let ct = phantom::generate();
        let body = body_mask(&ct, &BodyOptions::default()).unwrap();
        let skin = RayMesh::new(&body_surface(&ct, &body, SKIN_HU));
        let mut worst: f64 = 0.0;
        for gantry in [0.0, 30.0, 45.0, 90.0, 135.0, 270.0, 315.0] {
            let pose = BeamPose::head_first_supine(gantry, 0.0, 0.0, DVec3::new(-40.0, 10.0, 20.0));
            let f = pose.frame();
            let measured = ssd(&f, &skin).unwrap();
            let expected = ellipse_entry(f.source, -f.towards_source);
            worst = worst.max((measured - expected).abs());
            assert!(
                (measured - expected).abs() < 0.5,
                "gantry {gantry}: {measured} vs {expected}"
            );
            let off_axis = DVec2::new(30.0, -20.0);
            let (t, hit) = ssd_through(&f, &skin, off_axis).unwrap();
            let dir = (f.at_isocenter_plane(off_axis) - f.source).normalize();
            let e = ellipse_entry(f.source, dir);
            // Off the axis, rays meet the skin obliquely, where the point-sampled phantom's edge
            // error (up to 0.69 mm, see the body tests) shows more.
            assert!((t - e).abs() < 0.7, "gantry {gantry} off axis: {t} vs {e}");
            assert!((hit - (f.source + dir * t)).length() < 1e-9);
        }
        eprintln!("worst SSD error {worst:.3} mm");
        // A 10x10 cm field from the front: the light field is one closed loop on the skin.
        let pose = BeamPose::head_first_supine(0.0, 0.0, 0.0, DVec3::ZERO);
        let aperture = Aperture {
            rects: vec![[DVec2::splat(-50.0), DVec2::splat(50.0)]],
        };
        let lines = light_field(&pose.frame(), &aperture, &skin, 2.0);
        assert_eq!(lines.len(), 1);
        let (a, b) = phantom::anatomy::TORSO_SEMI_AXES;
        for p in &lines[0] {
            // First-order distance to the ellipse, |F| / |grad F|, within the sampling bound.
            let f = (p.x / a).powi(2) + (p.y / b).powi(2) - 1.0;
            let d = f.abs() / (2.0 * p.x / (a * a)).hypot(2.0 * p.y / (b * b));
            assert!(d < 0.7, "{p} is {d} mm off the skin");
        }
        // The field diverges: at the skin (about 890 mm from the source) it spans 89 mm, not 100.
        let width = lines[0]
            .iter()
            .map(|p| p.x)
            .fold(f64::NEG_INFINITY, f64::max)
            - lines[0].iter().map(|p| p.x).fold(f64::INFINITY, f64::min);
        assert!((width - 100.0 * 0.89).abs() < 1.5, "{width}");
    }
}
