//! The embedded default dataset: a deterministic CT phantom of a chest in Hounsfield units.
//!
//! Every structure is an analytic shape in patient LPS millimetres (origin at the grid centre), so
//! tests can ask exactly what lies at any point. The patient is supine on a couch; patient left is
//! +x, posterior +y, superior +z. Left/right asymmetry (heart on the left, tumour in the right lung)
//! makes flips visible.

use crate::geometry::Geometry;
use crate::volume::{Modality, Rescale, Volume, Voxels};
use glam::DVec3;

/// Grid of the phantom: a typical chest CT sampling (1.25 mm in-plane, 2.5 mm slices).
pub const SIZE: [usize; 3] = [320, 256, 128];
pub const SPACING: DVec3 = DVec3::new(1.25, 1.25, 2.5);

/// CT stores unsigned-offset values; the phantom does the same so the rescale path is exercised.
const RESCALE_INTERCEPT: f64 = -1024.0;

/// Anatomy, from what is painted last (wins) to what is painted first.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Structure {
    Air,
    Couch,
    Fat,
    Muscle,
    Lung,
    Airway,
    Myocardium,
    BloodPool,
    VertebralCortex,
    VertebralMarrow,
    Disc,
    Rib,
    Tumour,
}

impl Structure {
    pub const ALL: [Structure; 13] = [
        Self::Air,
        Self::Couch,
        Self::Fat,
        Self::Muscle,
        Self::Lung,
        Self::Airway,
        Self::Myocardium,
        Self::BloodPool,
        Self::VertebralCortex,
        Self::VertebralMarrow,
        Self::Disc,
        Self::Rib,
        Self::Tumour,
    ];

    /// Hounsfield value of the structure.
    pub fn hu(self) -> i16 {
        match self {
            Self::Air | Self::Airway => -1000,
            Self::Couch => 200,
            Self::Fat => -100,
            Self::Muscle | Self::Myocardium => 40,
            Self::Lung => -800,
            Self::BloodPool => 200,
            Self::VertebralCortex => 1200,
            Self::VertebralMarrow => 700,
            Self::Disc => 80,
            Self::Rib => 1000,
            Self::Tumour => 60,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Self::Air => "air",
            Self::Couch => "couch",
            Self::Fat => "subcutaneous fat",
            Self::Muscle => "muscle",
            Self::Lung => "lung",
            Self::Airway => "trachea and bronchi",
            Self::Myocardium => "myocardium",
            Self::BloodPool => "blood pool (contrast)",
            Self::VertebralCortex => "vertebral cortex",
            Self::VertebralMarrow => "vertebral marrow",
            Self::Disc => "intervertebral disc",
            Self::Rib => "rib",
            Self::Tumour => "tumour",
        }
    }
}

/// Shapes of the anatomy, in LPS mm.
pub mod anatomy {
    use glam::DVec3;

    /// Torso: elliptical cylinder along S through the whole scan.
    pub const TORSO_SEMI_AXES: (f64, f64) = (170.0, 110.0);
    /// Inner boundary of the subcutaneous fat layer.
    pub const MUSCLE_SEMI_AXES: (f64, f64) = (158.0, 98.0);
    /// Couch top plate, under the back (posterior), full width and length.
    pub const COUCH_Y: (f64, f64) = (111.0, 121.0);
    pub const RIGHT_LUNG_CENTER: DVec3 = DVec3::new(-80.0, -5.0, 35.0);
    pub const LEFT_LUNG_CENTER: DVec3 = DVec3::new(80.0, -5.0, 35.0);
    pub const LUNG_SEMI_AXES: DVec3 = DVec3::new(55.0, 70.0, 105.0);
    pub const TRACHEA_AXIS: (f64, f64) = (0.0, -15.0);
    pub const TRACHEA_RADIUS: f64 = 9.0;
    /// The carina: where the trachea splits into the main bronchi.
    pub const CARINA: DVec3 = DVec3::new(0.0, -15.0, 100.0);
    pub const BRONCHUS_ENDS: [DVec3; 2] = [
        DVec3::new(-45.0, -10.0, 75.0),
        DVec3::new(45.0, -10.0, 75.0),
    ];
    pub const BRONCHUS_RADIUS: f64 = 6.0;
    pub const HEART_CENTER: DVec3 = DVec3::new(25.0, -35.0, -15.0);
    pub const HEART_SEMI_AXES: DVec3 = DVec3::new(60.0, 50.0, 55.0);
    pub const BLOOD_POOL_SEMI_AXES: DVec3 = DVec3::new(35.0, 30.0, 33.0);
    pub const SPINE_AXIS: (f64, f64) = (0.0, 70.0);
    pub const VERTEBRA_RADIUS: f64 = 20.0;
    pub const CORTEX_THICKNESS: f64 = 2.5;
    /// Vertebrae repeat every `VERTEBRA_PERIOD` mm along S; each starts with a disc of `DISC_HEIGHT`.
    pub const VERTEBRA_PERIOD: f64 = 30.0;
    pub const DISC_HEIGHT: f64 = 6.0;
    /// Ribs: tubes along the ellipse with these semi-axes, one per level, open anteriorly.
    pub const RIB_PATH_SEMI_AXES: (f64, f64) = (150.0, 92.0);
    pub const RIB_RADIUS: f64 = 5.0;
    pub const RIB_LEVELS: [f64; 8] = [-90.0, -60.0, -30.0, 0.0, 30.0, 60.0, 90.0, 120.0];
    /// Ribs end this far either side of the midline: anteriorly (no sternum) and posteriorly,
    /// where they would join the vertebrae.
    pub const RIB_ANTERIOR_GAP: f64 = 35.0;
    pub const RIB_POSTERIOR_GAP: f64 = 20.0;
    /// A 2 cm tumour in the right lung.
    pub const TUMOUR_CENTER: DVec3 = DVec3::new(-80.0, 0.0, 40.0);
    pub const TUMOUR_RADIUS: f64 = 10.0;
}

fn inside_ellipsoid(p: DVec3, center: DVec3, semi: DVec3) -> bool {
    ((p - center) / semi).length_squared() <= 1.0
}

fn inside_ellipse(x: f64, y: f64, (a, b): (f64, f64)) -> bool {
    (x / a).powi(2) + (y / b).powi(2) <= 1.0
}

fn distance_to_segment(p: DVec3, a: DVec3, b: DVec3) -> f64 {
    let ab = b - a;
    let t = ((p - a).dot(ab) / ab.length_squared()).clamp(0.0, 1.0);
    p.distance(a + ab * t)
}

/// What the phantom contains at an LPS point (mm).
pub fn structure_at(p: DVec3) -> Structure {
    use anatomy::*;
    let in_torso = inside_ellipse(p.x, p.y, TORSO_SEMI_AXES);
    if !in_torso {
        return if (COUCH_Y.0..=COUCH_Y.1).contains(&p.y) {
            Structure::Couch
        } else {
            Structure::Air
        };
    }
    if (p - TUMOUR_CENTER).length() <= TUMOUR_RADIUS {
        return Structure::Tumour;
    }
    if let Some(bone) = spine_at(p) {
        return bone;
    }
    if on_rib(p) {
        return Structure::Rib;
    }
    let trachea =
        p.z >= CARINA.z && (p.x - TRACHEA_AXIS.0).hypot(p.y - TRACHEA_AXIS.1) <= TRACHEA_RADIUS;
    let bronchus = BRONCHUS_ENDS
        .iter()
        .any(|&end| distance_to_segment(p, CARINA, end) <= BRONCHUS_RADIUS);
    if trachea || bronchus {
        return Structure::Airway;
    }
    if inside_ellipsoid(p, HEART_CENTER, HEART_SEMI_AXES) {
        return if inside_ellipsoid(p, HEART_CENTER, BLOOD_POOL_SEMI_AXES) {
            Structure::BloodPool
        } else {
            Structure::Myocardium
        };
    }
    if inside_ellipsoid(p, RIGHT_LUNG_CENTER, LUNG_SEMI_AXES)
        || inside_ellipsoid(p, LEFT_LUNG_CENTER, LUNG_SEMI_AXES)
    {
        return Structure::Lung;
    }
    if inside_ellipse(p.x, p.y, MUSCLE_SEMI_AXES) {
        Structure::Muscle
    } else {
        Structure::Fat
    }
}

fn spine_at(p: DVec3) -> Option<Structure> {
    use anatomy::*;
    let r = (p.x - SPINE_AXIS.0).hypot(p.y - SPINE_AXIS.1);
    if r > VERTEBRA_RADIUS {
        return None;
    }
    let phase = p.z.rem_euclid(VERTEBRA_PERIOD);
    Some(if phase < DISC_HEIGHT {
        Structure::Disc
    } else if r > VERTEBRA_RADIUS - CORTEX_THICKNESS
        || !(DISC_HEIGHT + CORTEX_THICKNESS..=VERTEBRA_PERIOD - CORTEX_THICKNESS).contains(&phase)
    {
        Structure::VertebralCortex
    } else {
        Structure::VertebralMarrow
    })
}

fn on_rib(p: DVec3) -> bool {
    use anatomy::*;
    let (a, b) = RIB_PATH_SEMI_AXES;
    let gap = if p.y < 0.0 {
        RIB_ANTERIOR_GAP
    } else {
        RIB_POSTERIOR_GAP
    };
    if p.x.abs() < gap {
        return false;
    }
    let Some(&level) = RIB_LEVELS
        .iter()
        .min_by(|l, m| (p.z - **l).abs().total_cmp(&(p.z - **m).abs()))
    else {
        return false;
    };
    // Nearest point on the rib path, taken along the ray from the axis (exact on the axes, within
    // a fraction of a millimetre elsewhere for these semi-axes).
    let theta = (p.y / b).atan2(p.x / a);
    let on_path = glam::DVec2::new(a * theta.cos(), b * theta.sin());
    let in_plane = glam::DVec2::new(p.x, p.y).distance(on_path);
    in_plane.hypot(p.z - level) <= RIB_RADIUS
}

/// The phantom's grid, centred on the LPS origin.
pub fn geometry() -> Geometry {
    centred_grid(SIZE, SPACING)
}

fn centred_grid(size: [usize; 3], spacing: DVec3) -> Geometry {
    let extent = DVec3::new(size[0] as f64, size[1] as f64, size[2] as f64);
    let origin = -(extent - DVec3::ONE) * 0.5 * spacing;
    Geometry::axis_aligned(size, spacing, origin).expect("a centred grid of positive size is valid")
}

/// Generate the phantom volume, one structure sampled at each voxel centre.
pub fn generate() -> Volume {
    sampled(SIZE, SPACING)
}

/// The phantom's anatomy sampled at the voxel centres of a centred grid of `size` voxels of
/// `spacing` mm (each at least 1 voxel and a positive spacing): larger or finer CTs of the same
/// patient, for benchmarks and tests of large volumes.
pub fn sampled(size: [usize; 3], spacing: DVec3) -> Volume {
    use rayon::prelude::*;
    let geometry = centred_grid(size, spacing);
    let [nx, ny, nz] = size;
    let mut voxels = vec![0i16; geometry.voxel_count()];
    voxels
        .par_chunks_mut(nx * ny)
        .enumerate()
        .for_each(|(k, slice)| {
            for (n, value) in slice.iter_mut().enumerate() {
                let index = DVec3::new((n % nx) as f64, (n / nx) as f64, k as f64);
                let hu = structure_at(geometry.index_to_lps(index)).hu();
                *value = (hu as f64 - RESCALE_INTERCEPT) as i16;
            }
        });
    let description = format!(
        "Embedded chest CT phantom, {nx}x{ny}x{nz} voxels of {} x {} x {} mm",
        spacing.x, spacing.y, spacing.z
    );
    Volume::new(
        geometry,
        Voxels::I16(voxels),
        Rescale {
            slope: 1.0,
            intercept: RESCALE_INTERCEPT,
        },
        Modality::Ct,
        description,
    )
    .expect("phantom voxel count matches its grid")
}

/// The phantom's field of view (mm along each axis, its grid's extent) sampled by `size` voxels:
/// the same patient at another resolution.
pub fn resampled(size: [usize; 3]) -> Volume {
    let field = DVec3::new(SIZE[0] as f64, SIZE[1] as f64, SIZE[2] as f64) * SPACING;
    let spacing = field / DVec3::new(size[0] as f64, size[1] as f64, size[2] as f64);
    sampled(size, spacing)
}

#[cfg(test)]
mod tests {
    use super::anatomy::*;
    use super::*;

    #[test]
    fn landmarks_hold_the_structures_named() {
        assert_eq!(structure_at(DVec3::new(0.0, -150.0, 0.0)), Structure::Air);
        assert_eq!(structure_at(DVec3::new(0.0, 116.0, 0.0)), Structure::Couch);
        assert_eq!(structure_at(DVec3::new(0.0, -105.0, 0.0)), Structure::Fat);
        assert_eq!(structure_at(TUMOUR_CENTER), Structure::Tumour);
        assert_eq!(
            structure_at(TUMOUR_CENTER + DVec3::new(0.0, 0.0, TUMOUR_RADIUS + 1.0)),
            Structure::Lung
        );
        // Mirror image of the tumour is healthy left lung: the phantom is not symmetric.
        let mirror = DVec3::new(-TUMOUR_CENTER.x, TUMOUR_CENTER.y, TUMOUR_CENTER.z);
        assert_eq!(structure_at(mirror), Structure::Lung);
        assert_eq!(structure_at(HEART_CENTER), Structure::BloodPool);
        assert_eq!(
            structure_at(HEART_CENTER + DVec3::new(0.0, -45.0, 0.0)),
            Structure::Myocardium
        );
        assert_eq!(
            structure_at(DVec3::new(0.0, -15.0, 130.0)),
            Structure::Airway
        );
        assert_eq!(
            structure_at(DVec3::new(0.0, 70.0, 15.0)),
            Structure::VertebralMarrow
        );
        assert_eq!(structure_at(DVec3::new(0.0, 70.0, 3.0)), Structure::Disc);
        assert_eq!(
            structure_at(DVec3::new(0.0, 70.0 + 19.0, 15.0)),
            Structure::VertebralCortex
        );
        assert_eq!(structure_at(DVec3::new(150.0, 0.0, 30.0)), Structure::Rib);
        assert_eq!(
            structure_at(DVec3::new(0.0, 92.0, 30.0)),
            Structure::Muscle,
            "spine, not rib, at the back midline"
        );
        assert_eq!(
            structure_at(DVec3::new(10.0, -92.0, 30.0)),
            Structure::Muscle,
            "no sternum"
        );
        assert_eq!(
            structure_at(DVec3::new(0.0, 0.0, 60.0)),
            Structure::Muscle,
            "mediastinum"
        );
        assert_eq!(
            structure_at(DVec3::ZERO),
            Structure::Myocardium,
            "the heart reaches the grid centre"
        );
    }

    #[test]
    fn voxels_hold_the_hounsfield_value_of_the_structure_at_their_centre() {
        let vol = generate();
        assert_eq!(vol.geometry.size, SIZE);
        assert_eq!(vol.modality, Modality::Ct);
        let g = &vol.geometry;
        // Voxel centres are symmetric about the LPS origin.
        assert!((g.center_lps()).length() < 1e-9);
        for (i, j, k) in [
            (0, 0, 0),
            (160, 128, 64),
            (319, 255, 127),
            (96, 128, 80),
            (200, 40, 10),
        ] {
            let p = g.index_to_lps(DVec3::new(i as f64, j as f64, k as f64));
            assert_eq!(
                vol.value(i, j, k),
                structure_at(p).hu() as f64,
                "voxel ({i},{j},{k}) at {p}"
            );
        }
        let tumour = g.lps_to_index(TUMOUR_CENTER).round();
        assert_eq!(
            vol.value(tumour.x as usize, tumour.y as usize, tumour.z as usize),
            60.0
        );
        let stats = vol.stats();
        assert_eq!((stats.min, stats.max), (-1000.0, 1200.0));
    }

    #[test]
    fn tumour_volume_matches_a_two_centimetre_sphere() {
        let vol = generate();
        let tumour_voxels = (0..vol.voxels.len())
            .filter(|&n| vol.rescale.apply(vol.voxels.stored(n)) == 60.0)
            .count();
        let voxel_ml = SPACING.x * SPACING.y * SPACING.z / 1000.0;
        let sphere_ml = 4.0 / 3.0 * std::f64::consts::PI * TUMOUR_RADIUS.powi(3) / 1000.0;
        let measured = tumour_voxels as f64 * voxel_ml;
        assert!(
            (measured - sphere_ml).abs() / sphere_ml < 0.05,
            "{measured} ml vs {sphere_ml} ml"
        );
    }

    #[test]
    fn generation_is_deterministic() {
        assert_eq!(generate().voxels, generate().voxels);
    }
}
