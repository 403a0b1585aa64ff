//! Every frame medxr's coordinates cross, and the one function for each crossing.
//!
//! - **Patient LPS millimetres** (DICOM's frame, and what SimpleITK reports): +x toward the
//!   patient's left, +y posterior, +z superior. Every algorithm works here; voxel (i, j, k) lies
//!   at `origin + direction · diag(spacing) · (i, j, k)` ([`crate::Geometry::index_to_lps`]).
//! - **RAS millimetres** (NIfTI headers, 3D Slicer's files): x and y negated. That is a rotation
//!   by 180° about S, so it keeps triangle windings, and it is its own inverse.
//! - **The world** (Bevy's scene, and glTF files): metres, Y up, -Z forward,
//!   `world = (x_L, z_S, -y_P) / 1000`. A rotation of -90° about x and a scale, so windings are
//!   kept and a patient stands upright facing a viewer who looks along -Z: an anterior view
//!   sees the patient's left on the image's right.

use glam::{DQuat, DVec3, Vec3};

/// Millimetres (patient space) in a metre (world space).
pub const MM_PER_METRE: f64 = 1000.0;

/// Patient LPS mm to world metres.
pub fn lps_to_world(lps: DVec3) -> DVec3 {
    DVec3::new(lps.x, lps.z, -lps.y) / MM_PER_METRE
}

/// World metres to patient LPS mm: the inverse of [`lps_to_world`].
pub fn world_to_lps(world: DVec3) -> DVec3 {
    DVec3::new(world.x, -world.z, world.y) * MM_PER_METRE
}

/// [`lps_to_world`]'s change of axes as a rotation (L stays, P goes to -Z, S to +Y).
pub fn lps_axes_in_world() -> DQuat {
    DQuat::from_rotation_x(-std::f64::consts::FRAC_PI_2)
}

/// [`lps_to_world`] in Bevy's single precision.
pub fn lps_to_bevy(lps: DVec3) -> Vec3 {
    lps_to_world(lps).as_vec3()
}

/// [`world_to_lps`] from Bevy's single precision.
pub fn bevy_to_lps(world: Vec3) -> DVec3 {
    world_to_lps(world.as_dvec3())
}

/// A patient direction (LPS) as a unit Bevy world direction.
pub fn lps_direction_to_bevy(direction: DVec3) -> Vec3 {
    lps_to_bevy(direction).normalize()
}

/// [`lps_to_world`] on a mesh file's single-precision point (glTF's positions).
pub fn lps_to_world_f32(p: [f32; 3]) -> [f32; 3] {
    lps_to_world(DVec3::from_array(p.map(f64::from)))
        .as_vec3()
        .to_array()
}

/// Patient LPS to RAS (or back: the map is its own inverse).
pub fn lps_to_ras(p: DVec3) -> DVec3 {
    DVec3::new(-p.x, -p.y, p.z)
}

/// Patient RAS to LPS: the same flip as [`lps_to_ras`].
pub fn ras_to_lps(p: DVec3) -> DVec3 {
    lps_to_ras(p)
}

/// [`lps_to_ras`] on a mesh file's single-precision point.
pub fn lps_to_ras_f32(p: [f32; 3]) -> [f32; 3] {
    [-p[0], -p[1], p[2]]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_double_precision_maps_invert_each_other_and_agree_with_the_rotation() {
        let p = DVec3::new(12.5, -40.25, 300.0);
        assert!(world_to_lps(lps_to_world(p)).abs_diff_eq(p, 1e-12));
        assert!(
            (lps_axes_in_world() * p / MM_PER_METRE).abs_diff_eq(lps_to_world(p), 1e-15),
            "the rotation is the same map"
        );
        assert_eq!(lps_to_ras(lps_to_ras(p)), p);
        assert_eq!(lps_to_ras_f32([1.0, 2.0, 3.0]), [-1.0, -2.0, 3.0]);
        assert_eq!(lps_to_world_f32([1000.0, 2000.0, 3000.0]), [1.0, 3.0, -2.0]);
    }

    #[test]
    fn lps_maps_to_an_upright_patient_facing_the_viewer() {
        // Patient left is world +X, superior is +Y, anterior (-P) faces the viewer at +Z; mm -> m.
        assert_eq!(lps_to_bevy(DVec3::new(1000.0, 0.0, 0.0)), Vec3::X);
        assert_eq!(lps_to_bevy(DVec3::new(0.0, 0.0, 1000.0)), Vec3::Y);
        assert_eq!(lps_to_bevy(DVec3::new(0.0, -1000.0, 0.0)), Vec3::Z);
        let p = DVec3::new(12.5, -40.0, 310.0);
        // Bevy works in f32: a round trip keeps well under a micrometre at chest scale.
        assert!((bevy_to_lps(lps_to_bevy(p)) - p).abs().max_element() < 1e-4);
        // A rotation, not a mirror: L x P = S in LPS and X x (-Z) = Y in Bevy.
        let m = glam::Mat3::from_cols(
            lps_direction_to_bevy(DVec3::X),
            lps_direction_to_bevy(DVec3::Y),
            lps_direction_to_bevy(DVec3::Z),
        );
        assert!((m.determinant() - 1.0).abs() < 1e-6);
    }
}
