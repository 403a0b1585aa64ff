//! Brushes: the voxels a paint or erase dab covers, as linear indices. A sphere at a 3D pointer,
//! and a disc on any slice plane (one voxel thick along the plane's normal).

use glam::DVec3;
use medxr_volume::Geometry;

/// Voxels whose centres lie within `radius_mm` of `center` (LPS mm). The voxel nearest the
/// centre is always included, so a brush smaller than a voxel still paints.
pub fn sphere(geometry: &Geometry, center: DVec3, radius_mm: f64) -> Vec<usize> {
    covered(geometry, center, radius_mm, |offset| {
        offset.length_squared() <= radius_mm * radius_mm
    })
}

/// Voxels cut by the plane through `center` with unit `normal` whose centres lie within
/// `radius_mm` of `center` in the plane. "Cut" means the plane passes through the voxel's box;
/// on a plane along the grid's axes that is exactly one voxel per column.
pub fn disc(geometry: &Geometry, center: DVec3, normal: DVec3, radius_mm: f64) -> Vec<usize> {
    let n = normal.normalize();
    let half_thickness: f64 = (0..3)
        .map(|a| 0.5 * geometry.spacing[a] * geometry.direction.col(a).dot(n).abs())
        .sum();
    let reach = radius_mm.max(half_thickness);
    covered(geometry, center, reach, |offset| {
        let along = offset.dot(n);
        let in_plane = offset - n * along;
        along > -half_thickness
            && along <= half_thickness + 1e-9
            && in_plane.length_squared() <= radius_mm * radius_mm
    })
}

/// The first point along the ray from `origin` in `direction` (LPS) where `volume`'s
/// (trilinear) value lies in `[lo, hi]`: where a 3D pointer's brush lands on the tissue of
/// that range. Steps half the smallest voxel spacing; `None` when the ray finds none.
pub fn pick_in_range(
    volume: &medxr_volume::Volume,
    origin: DVec3,
    direction: DVec3,
    lo: f64,
    hi: f64,
) -> Option<DVec3> {
    let g = &volume.geometry;
    let d = direction.normalize();
    // Clip the ray to the box spanned by the voxel centres, in index space.
    let (o, v) = (
        g.lps_to_index(origin),
        g.lps_to_index(origin + d) - g.lps_to_index(origin),
    );
    let (mut t0, mut t1) = (0.0f64, f64::INFINITY);
    for a in 0..3 {
        let max = g.size[a] as f64 - 1.0;
        if v[a].abs() < 1e-12 {
            if o[a] < 0.0 || o[a] > max {
                return None;
            }
            continue;
        }
        let (ta, tb) = ((0.0 - o[a]) / v[a], (max - o[a]) / v[a]);
        t0 = t0.max(ta.min(tb));
        t1 = t1.min(ta.max(tb));
    }
    if t0 > t1 {
        return None;
    }
    let step = 0.5 * g.spacing.min_element();
    let mut t = t0;
    while t <= t1 {
        let p = origin + d * t;
        if volume
            .sample_lps(p)
            .is_some_and(|value| value >= lo && value <= hi)
        {
            return Some(p);
        }
        t += step;
    }
    None
}

/// Voxels within the axis box of `reach` mm around `center` for which `inside(centre - center)`.
fn covered(
    geometry: &Geometry,
    center: DVec3,
    reach: f64,
    inside: impl Fn(DVec3) -> bool,
) -> Vec<usize> {
    let mut out = Vec::new();
    let reach = DVec3::splat(reach);
    if let Some([ri, rj, rk]) = geometry.index_ranges_of_box(center - reach, center + reach) {
        for k in rk {
            for j in rj.clone() {
                for i in ri.clone() {
                    let p = geometry.index_to_lps(DVec3::new(i as f64, j as f64, k as f64));
                    if inside(p - center) {
                        out.push(geometry.linear_index(i, j, k));
                    }
                }
            }
        }
    }
    if let Some([i, j, k]) = geometry.nearest_voxel(center) {
        let n = geometry.linear_index(i, j, k);
        if !out.contains(&n) {
            out.push(n);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DMat3;

    fn grid() -> Geometry {
        Geometry::axis_aligned(
            [40, 40, 20],
            DVec3::new(1.0, 1.0, 2.5),
            DVec3::new(-20.0, -20.0, 0.0),
        )
        .unwrap()
    }

    #[test]
    fn a_sphere_covers_the_voxel_centres_within_its_radius() {
        let g = grid();
        let c = DVec3::new(0.0, 0.0, 25.0); // the centre of voxel (20, 20, 10)
        let dab = sphere(&g, c, 3.0);
        // In-plane discs of radius 3 (29 voxels), 2.0 at +-2.5 mm (radius sqrt(9-6.25)=1.66: 9 voxels).
        assert_eq!(dab.len(), 29 + 2 * 9);
        assert!(
            dab.contains(&g.linear_index(20, 20, 10)) && dab.contains(&g.linear_index(23, 20, 10))
        );
        assert!(!dab.contains(&g.linear_index(20, 20, 12)));
        assert_eq!(
            sphere(&g, c + DVec3::splat(0.2), 0.1),
            vec![g.linear_index(20, 20, 10)],
            "a tiny brush paints its voxel"
        );
        assert!(sphere(&g, DVec3::splat(1e4), 2.0).is_empty());
    }

    #[test]
    fn a_disc_on_an_axial_plane_is_one_slice_thick_even_between_voxel_centres() {
        let g = grid();
        // Voxel centres at 25 and 27.5 mm: a plane on the boundary between them takes the upper.
        for (z, k) in [(25.0, 10), (26.0, 10), (26.25, 11)] {
            let dab = disc(&g, DVec3::new(0.0, 0.0, z), DVec3::Z, 3.0);
            assert_eq!(dab.len(), 29, "z = {z}");
            assert!(dab.iter().all(|&n| n / (40 * 40) == k), "z = {z}");
        }
    }

    #[test]
    fn a_pointer_ray_lands_on_the_first_tissue_in_range() {
        use medxr_volume::{Modality, Rescale, Volume, Voxels};
        // A 40 mm grid of air with a bone slab from y = 10 mm to 14 mm and soft tissue beyond.
        let g = Geometry::axis_aligned([41, 41, 41], DVec3::ONE, DVec3::ZERO).unwrap();
        let v: Vec<i16> = (0..41 * 41 * 41)
            .map(|n| match (n / 41) % 41 {
                10..=14 => 1000,
                15.. => 40,
                _ => -1000,
            })
            .collect();
        let volume =
            Volume::new(g, Voxels::I16(v), Rescale::IDENTITY, Modality::Ct, "slab").unwrap();
        let from = DVec3::new(20.0, -50.0, 20.0);
        let bone = pick_in_range(&volume, from, DVec3::Y, 300.0, 3000.0).unwrap();
        // Trilinear values pass 300 HU 0.35 voxel before the slab's first voxel centre.
        assert!((bone.y - 9.65).abs() <= 0.5 + 1e-9, "{bone}");
        // From inside the bone, the soft tissue beyond it (at the half-millimetre steps).
        let soft =
            pick_in_range(&volume, DVec3::new(20.0, 12.0, 20.0), DVec3::Y, 0.0, 100.0).unwrap();
        assert_eq!(soft.y, 15.0, "{soft}");
        assert_eq!(
            pick_in_range(&volume, from, DVec3::X, 300.0, 3000.0),
            None,
            "misses the grid"
        );
        assert_eq!(
            pick_in_range(&volume, from, -DVec3::Y, 300.0, 3000.0),
            None,
            "points away"
        );
    }

    #[test]
    fn a_disc_on_an_oblique_plane_covers_every_voxel_it_passes_through() {
        let g = Geometry::new([30, 30, 30], DVec3::ONE, DVec3::ZERO, DMat3::IDENTITY).unwrap();
        let normal = DVec3::new(1.0, 0.0, 1.0).normalize();
        let dab = disc(&g, DVec3::splat(15.0), normal, 5.0);
        // Every voxel the plane passes through within the disc: its box reaches both sides.
        for &n in &dab {
            let p = DVec3::new((n % 30) as f64, ((n / 30) % 30) as f64, (n / 900) as f64)
                - DVec3::splat(15.0);
            assert!(p.dot(normal).abs() <= 0.5 * 2f64.sqrt() + 1e-9);
        }
        assert!(
            dab.len() > 78,
            "at least the disc's area in voxels: {}",
            dab.len()
        );
    }
}
