//! Reslicing a volume on a plane in patient space, and mapping values to display grey levels.

use glam::DVec3;
use medxr_volume::{Geometry, Volume};
use rayon::prelude::*;

/// The three standard planes, defined in patient coordinates (they stay axial/coronal/sagittal
/// for oblique scans), with the radiological display convention: axial seen from the feet
/// (patient left on the image right, anterior at the top), coronal from the front (patient left
/// on the right, superior at the top), sagittal from the patient's left (anterior on the left,
/// superior at the top).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Orientation {
    Axial,
    Coronal,
    Sagittal,
}

impl Orientation {
    pub const ALL: [Orientation; 3] = [Self::Axial, Self::Coronal, Self::Sagittal];

    /// Unit plane normal in LPS.
    pub fn normal(self) -> DVec3 {
        match self {
            Self::Axial => DVec3::Z,
            Self::Coronal => DVec3::Y,
            Self::Sagittal => DVec3::X,
        }
    }

    /// LPS directions of increasing image column (right) and row (down).
    pub fn image_axes(self) -> (DVec3, DVec3) {
        match self {
            Self::Axial => (DVec3::X, DVec3::Y),
            Self::Coronal => (DVec3::X, -DVec3::Z),
            Self::Sagittal => (DVec3::Y, -DVec3::Z),
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Self::Axial => "axial",
            Self::Coronal => "coronal",
            Self::Sagittal => "sagittal",
        }
    }
}

/// A rectangle in patient space on which to sample a volume.
#[derive(Clone, Debug, PartialEq)]
pub struct SlicePlane {
    /// LPS centre of the rectangle (mm).
    pub center: DVec3,
    /// Unit direction of increasing column.
    pub u: DVec3,
    /// Unit direction of increasing row (orthogonal to `u`).
    pub v: DVec3,
    pub width_mm: f64,
    pub height_mm: f64,
}

impl SlicePlane {
    /// The standard plane of `orientation` through `position_mm` along its normal, spanning the
    /// volume's voxels (their full extent, half a voxel beyond the outer centres) in the two
    /// in-plane directions, so that on an axis-aligned grid pixel centres fall on voxel centres.
    pub fn standard(geometry: &Geometry, orientation: Orientation, position_mm: f64) -> Self {
        let (u, v) = orientation.image_axes();
        Self::spanning(geometry, u, v, orientation.normal(), position_mm)
    }

    /// The plane spanned by unit vectors `u` (columns) and `v` (rows) at `position_mm` along the
    /// unit `normal` (u x v or its opposite), covering the projection of the volume's voxels.
    pub fn spanning(
        geometry: &Geometry,
        u: DVec3,
        v: DVec3,
        normal: DVec3,
        position_mm: f64,
    ) -> Self {
        let corners = voxel_extent_corners(geometry);
        let span = |axis: DVec3| {
            let (lo, hi) = corners
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), c| {
                    (lo.min(c.dot(axis)), hi.max(c.dot(axis)))
                });
            (lo, hi)
        };
        let ((u0, u1), (v0, v1)) = (span(u), span(v));
        let center = u * (u0 + u1) * 0.5 + v * (v0 + v1) * 0.5 + normal * position_mm;
        Self {
            center,
            u,
            v,
            width_mm: u1 - u0,
            height_mm: v1 - v0,
        }
    }

    pub fn normal(&self) -> DVec3 {
        self.u.cross(self.v)
    }

    /// LPS corners: top-left, top-right, bottom-right, bottom-left of the image.
    pub fn corners(&self) -> [DVec3; 4] {
        let (hu, hv) = (self.u * self.width_mm * 0.5, self.v * self.height_mm * 0.5);
        [
            self.center - hu - hv,
            self.center + hu - hv,
            self.center + hu + hv,
            self.center - hu + hv,
        ]
    }
}

/// Corners of the region the voxels cover (voxel centres extended by half a voxel).
fn voxel_extent_corners(geometry: &Geometry) -> [DVec3; 8] {
    let max = geometry.max_index() + DVec3::splat(0.5);
    std::array::from_fn(|n| {
        let pick = |bit: usize, m: f64| if n >> bit & 1 == 1 { m } else { -0.5 };
        geometry.index_to_lps(DVec3::new(pick(0, max.x), pick(1, max.y), pick(2, max.z)))
    })
}

/// The volume axis (0, 1, 2 for i, j, k) parallel to `direction`, if one is (within 1e-6).
fn parallel_axis(geometry: &Geometry, direction: DVec3) -> Option<usize> {
    (0..3).find(|&a| geometry.direction.col(a).dot(direction).abs() > 1.0 - 1e-6)
}

/// Pixel sizes (column, row) in mm for a plane: the voxel spacing along `u` and `v` when the
/// volume has axes along them (so slices reproduce voxel planes exactly), the finest spacing
/// otherwise.
pub fn native_pixel_size(geometry: &Geometry, u: DVec3, v: DVec3) -> (f64, f64) {
    (spacing_along(geometry, u), spacing_along(geometry, v))
}

/// The voxel spacing along `direction` when a volume axis is parallel to it, the finest spacing
/// otherwise: one voxel step in that direction.
pub fn spacing_along(geometry: &Geometry, direction: DVec3) -> f64 {
    parallel_axis(geometry, direction)
        .map_or(geometry.spacing.min_element(), |a| geometry.spacing[a])
}

/// Position (mm along the plane normal) of the centre of voxel plane `index` of the volume axis
/// parallel to `normal`; `None` when no axis is parallel or the index is outside the grid.
pub fn index_position(geometry: &Geometry, normal: DVec3, index: usize) -> Option<f64> {
    let axis = parallel_axis(geometry, normal)?;
    if index >= geometry.size[axis] {
        return None;
    }
    let mut at = geometry.max_index() * 0.5;
    at[axis] = index as f64;
    Some(geometry.index_to_lps(at).dot(normal))
}

/// Range of positions (mm) along a standard plane's normal that cut through the volume.
pub fn position_range(geometry: &Geometry, orientation: Orientation) -> (f64, f64) {
    position_range_along(geometry, orientation.normal())
}

/// Range of positions (mm) along any unit normal at which a plane meets the volume's voxel centres.
pub fn position_range_along(geometry: &Geometry, normal: DVec3) -> (f64, f64) {
    geometry
        .corners_lps()
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), c| {
            (lo.min(c.dot(normal)), hi.max(c.dot(normal)))
        })
}

/// Physical values sampled on a plane; `NaN` where the plane leaves the volume.
#[derive(Clone, Debug, PartialEq)]
pub struct SliceImage {
    pub plane: SlicePlane,
    pub width: usize,
    pub height: usize,
    /// Pixel size along columns (u) and rows (v), mm.
    pub pixel_mm: (f64, f64),
    /// Row-major, top row first.
    pub values: Vec<f32>,
    /// A colour volume's own colour on the pixels (8-bit RGBA of the samples' full scale, alpha
    /// 0 outside the volume): for a slab, the mean colour (average) or the colour of the sample
    /// the projection chose (MIP, MinIP).
    pub colour: Option<Vec<[u8; 4]>>,
}

impl SliceImage {
    /// LPS position of the centre of pixel (column, row).
    pub fn pixel_center(&self, column: usize, row: usize) -> DVec3 {
        let top_left = self.plane.corners()[0];
        top_left
            + self.plane.u * ((column as f64 + 0.5) * self.pixel_mm.0)
            + self.plane.v * ((row as f64 + 0.5) * self.pixel_mm.1)
    }
}

/// The pixels whose nearest voxel `removed` marks (a resection, the grid's linear order) become
/// empty, as outside the volume: the slice shows the cut as a hole. A mask of another grid's
/// size changes nothing.
pub fn cut_away(image: &mut SliceImage, geometry: &Geometry, removed: &[bool]) {
    if removed.len() != geometry.voxel_count() {
        return;
    }
    let size = geometry.size.map(|n| n as f64);
    for row in 0..image.height {
        for column in 0..image.width {
            let index = geometry
                .lps_to_index(image.pixel_center(column, row))
                .round();
            if (0..3).any(|a| index[a] < 0.0 || index[a] >= size[a]) {
                continue;
            }
            let [i, j, k] = index.to_array().map(|c| c as usize);
            if removed[geometry.linear_index(i, j, k)] {
                let n = row * image.width + column;
                image.values[n] = f32::NAN;
                if let Some(colour) = image.colour.as_mut() {
                    colour[n] = [0; 4];
                }
            }
        }
    }
}

/// How a slab's samples along the normal combine into one pixel.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SlabMode {
    Mip,
    Minip,
    Average,
}

/// Sample `volume` trilinearly at the centre of every `pixel_mm` (column, row) cell of `plane`.
/// The plane's extent is rounded to whole pixels (at least one). Cost: one trilinear sample per
/// pixel.
pub fn reslice(volume: &Volume, plane: &SlicePlane, pixel_mm: (f64, f64)) -> SliceImage {
    reslice_slab(volume, plane, pixel_mm, 0.0, SlabMode::Average)
}

/// Like [`reslice`], combining samples through a slab `slab_mm` thick centred on the plane, taken
/// at the volume's finest spacing along the normal. Samples outside the volume are skipped; a
/// pixel with none is `NaN`. Cost: one trilinear sample per pixel per slab step.
pub fn reslice_slab(
    volume: &Volume,
    plane: &SlicePlane,
    pixel_mm: (f64, f64),
    slab_mm: f64,
    mode: SlabMode,
) -> SliceImage {
    let width = ((plane.width_mm / pixel_mm.0).round() as usize).max(1);
    let height = ((plane.height_mm / pixel_mm.1).round() as usize).max(1);
    let plane = SlicePlane {
        width_mm: width as f64 * pixel_mm.0,
        height_mm: height as f64 * pixel_mm.1,
        ..plane.clone()
    };
    let step = volume.geometry.spacing.min_element();
    let steps = if slab_mm > 0.0 {
        (slab_mm / step).round() as usize
    } else {
        0
    };
    let normal = plane.normal();
    let mut image = SliceImage {
        plane,
        width,
        height,
        pixel_mm,
        values: vec![f32::NAN; width * height],
        colour: None,
    };
    // Walk the plane in continuous index space: one matrix product per image, not per sample.
    let g = &volume.geometry;
    let to_index = |d: DVec3| (g.direction.transpose() * d) / g.spacing;
    let first = g.lps_to_index(image.pixel_center(0, 0));
    let (di, dj) = (
        to_index(image.plane.u * pixel_mm.0),
        to_index(image.plane.v * pixel_mm.1),
    );
    let offsets: Vec<DVec3> = (0..=steps)
        .map(|s| to_index(normal * ((s as f64 - steps as f64 / 2.0) * step)))
        .collect();
    let mut values = std::mem::take(&mut image.values);
    let coloured = volume.colour.is_some();
    let mut colour = vec![[0u8; 4]; if coloured { width * height } else { 0 }];
    let colour_rows: Vec<&mut [[u8; 4]]> = if coloured {
        colour.chunks_mut(width).collect()
    } else {
        (0..height).map(|_| &mut [][..]).collect()
    };
    // Rows in parallel: a 512x512 plane is a quarter of a million trilinear samples.
    values
        .par_chunks_mut(width)
        .zip(colour_rows)
        .enumerate()
        .for_each(|(row, (out, colour_out))| {
            let row_start = first + dj * row as f64;
            volume.sample_index_run(row_start + offsets[0], di, out);
            // The slab layer each pixel's colour comes from (all of them for the average).
            let mut chosen = vec![0usize; if coloured { width } else { 0 }];
            let colour_row = |chosen: &[usize], colour_out: &mut [[u8; 4]]| {
                for (n, pixel) in colour_out.iter_mut().enumerate() {
                    let at = |layer: usize| {
                        volume.sample_colour_index(row_start + di * n as f64 + offsets[layer])
                    };
                    let mean = if steps > 0 && mode == SlabMode::Average {
                        let inside: Vec<[f32; 4]> = (0..=steps).filter_map(at).collect();
                        (!inside.is_empty()).then(|| {
                            std::array::from_fn(|c| {
                                inside.iter().map(|s| s[c]).sum::<f32>() / inside.len() as f32
                            })
                        })
                    } else {
                        at(chosen[n])
                    };
                    *pixel = mean.map_or([0; 4], |rgba| {
                        let byte = |v: f32| (v * 255.0).round() as u8;
                        [byte(rgba[0]), byte(rgba[1]), byte(rgba[2]), 255]
                    });
                }
            };
            if steps == 0 {
                if coloured {
                    colour_row(&chosen, colour_out);
                }
                return;
            }
            // The slab's further layers a row at a time, combined into the first (NaN: outside).
            let mut layer = vec![0.0f32; width];
            let mut sums: Vec<(f64, u32)> = out
                .iter()
                .map(|v| if v.is_nan() { (0.0, 0) } else { (*v as f64, 1) })
                .collect();
            for (at, offset) in offsets.iter().enumerate().skip(1) {
                volume.sample_index_run(row_start + *offset, di, &mut layer);
                for (n, ((value, sum), sample)) in
                    out.iter_mut().zip(&mut sums).zip(&layer).enumerate()
                {
                    let beats = match mode {
                        SlabMode::Mip => *sample > *value,
                        SlabMode::Minip => *sample < *value,
                        SlabMode::Average => false,
                    };
                    if beats || value.is_nan() {
                        *value = *sample;
                        if coloured && !sample.is_nan() {
                            chosen[n] = at;
                        }
                    }
                    if !sample.is_nan() {
                        *sum = (sum.0 + *sample as f64, sum.1 + 1);
                    }
                }
            }
            if mode == SlabMode::Average {
                for (value, (sum, count)) in out.iter_mut().zip(sums) {
                    *value = if count > 0 {
                        (sum / count as f64) as f32
                    } else {
                        f32::NAN
                    };
                }
            }
            if coloured {
                colour_row(&chosen, colour_out);
            }
        });
    image.values = values;
    image.colour = coloured.then_some(colour);
    image
}

/// A display window: values from `level - width/2` to `level + width/2` map to black..white.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WindowLevel {
    pub width: f64,
    pub level: f64,
}

impl WindowLevel {
    /// Named CT presets (width, level) as radiologists use them.
    pub const PRESETS: [(&'static str, WindowLevel); 5] = [
        (
            "wide",
            WindowLevel {
                width: 2000.0,
                level: 0.0,
            },
        ),
        (
            "lung",
            WindowLevel {
                width: 1500.0,
                level: -600.0,
            },
        ),
        (
            "mediastinum",
            WindowLevel {
                width: 400.0,
                level: 40.0,
            },
        ),
        (
            "bone",
            WindowLevel {
                width: 1800.0,
                level: 400.0,
            },
        ),
        (
            "brain",
            WindowLevel {
                width: 80.0,
                level: 40.0,
            },
        ),
    ];

    /// Grey level in [0, 1] of a physical value.
    pub fn grey(&self, value: f64) -> f64 {
        ((value - (self.level - self.width * 0.5)) / self.width).clamp(0.0, 1.0)
    }
}

/// The window a volume opens with: the wide CT window for CT, otherwise the range between the
/// 0.5th and 99.5th percentiles of the values, so a few hot voxels do not darken an MR.
pub fn default_window(volume: &Volume) -> WindowLevel {
    if volume.modality == medxr_volume::Modality::Ct {
        return WindowLevel::PRESETS[0].1;
    }
    // A strided sample of about a million values is plenty for percentiles.
    let n = volume.voxels.len();
    let stride = (n / 1_000_000).max(1);
    let mut values: Vec<f64> = (0..n)
        .step_by(stride)
        .map(|i| volume.rescale.apply(volume.voxels.stored(i)))
        .collect();
    values.sort_by(f64::total_cmp);
    let at = |q: f64| values[((values.len() - 1) as f64 * q).round() as usize];
    let (lo, hi) = (at(0.005), at(0.995));
    let width = if hi > lo { hi - lo } else { 1.0 };
    WindowLevel {
        width,
        level: (lo + hi) * 0.5,
    }
}

/// RGBA8 pixels of a slice under a window: grey, opaque inside the volume and transparent outside;
/// `inverted` flips the grey scale (MONOCHROME1 images).
pub fn to_rgba8(image: &SliceImage, window: WindowLevel, inverted: bool) -> Vec<u8> {
    if let Some(colour) = &image.colour {
        // A colour image shows its own colours; the window is for grey values.
        return colour.as_flattened().to_vec();
    }
    image
        .values
        .iter()
        .flat_map(|&v| {
            if v.is_nan() {
                [0, 0, 0, 0]
            } else {
                let grey = window.grey(v as f64);
                let g = ((if inverted { 1.0 - grey } else { grey }) * 255.0).round() as u8;
                [g, g, g, 255]
            }
        })
        .collect()
}

/// The two tilts (degrees: about `u`, then about `v`, as a slice view applies them) that turn the
/// frame's normal `n` onto `target`, for a hand turning a plane.
pub fn tilts_towards(u: DVec3, v: DVec3, n: DVec3, target: DVec3) -> [f64; 2] {
    let t = target.normalize();
    // Turning n about v moves it along v x n, about u along u x n: each is +-u or +-v.
    let s1 = v.cross(n).dot(u).signum();
    let s2 = u.cross(n).dot(v).signum();
    let b = (s1 * t.dot(u)).clamp(-1.0, 1.0).asin();
    let a = (s2 * t.dot(v)).atan2(t.dot(n));
    [a.to_degrees(), b.to_degrees()]
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::{DMat3, DQuat};

    #[test]
    fn tilts_towards_a_normal_reproduce_it_in_every_standard_frame() {
        let targets = [
            DVec3::new(0.3, -0.2, 0.93),
            DVec3::new(-0.7, 0.1, 0.2),
            DVec3::new(0.0, 0.9, -0.4),
            DVec3::Z,
        ];
        for orientation in Orientation::ALL {
            let (u, v) = orientation.image_axes();
            let n = orientation.normal();
            for target in targets {
                let [a, b] = tilts_towards(u, v, n, target);
                let tilt = DQuat::from_axis_angle(u, a.to_radians())
                    * DQuat::from_axis_angle(v, b.to_radians());
                let got = tilt * n;
                assert!(
                    (got - target.normalize()).length() < 1e-9,
                    "{orientation:?} {target}: {got}"
                );
            }
        }
    }
    use medxr_volume::{Modality, Rescale, Voxels, phantom};

    /// Volume whose value is its LPS x coordinate + 1000 * z, so any sample tells where it was taken.
    fn coordinate_volume(direction: DMat3) -> Volume {
        let g = Geometry::new(
            [21, 11, 6],
            DVec3::new(1.0, 2.0, 4.0),
            DVec3::new(-10.0, -10.0, -10.0),
            direction,
        )
        .unwrap();
        let mut v = Vec::new();
        for k in 0..6 {
            for j in 0..11 {
                for i in 0..21 {
                    let p = g.index_to_lps(DVec3::new(i as f64, j as f64, k as f64));
                    v.push((p.x + 1000.0 * p.z) as f32);
                }
            }
        }
        Volume::new(
            g,
            Voxels::F32(v),
            Rescale::IDENTITY,
            Modality::Other,
            "coords",
        )
        .unwrap()
    }

    /// 2x1x3 colour voxels along the slices: red, green, blue planes, the green one the
    /// brightest (so a MIP slab picks it).
    fn colour_planes() -> Volume {
        let g = Geometry::axis_aligned([2, 1, 3], DVec3::ONE, DVec3::ZERO).unwrap();
        let samples = [[200u8, 0, 0], [0, 250, 0], [0, 0, 200]]
            .iter()
            .flat_map(|rgb| rgb.repeat(2))
            .collect();
        let colour = medxr_volume::Colour::new(3, Voxels::U8(samples), 255.0).unwrap();
        Volume::from_colour(g, colour, Modality::Other, "planes").unwrap()
    }

    #[test]
    fn colour_slices_show_the_voxels_colour_and_a_mip_slab_the_chosen_samples() {
        let vol = colour_planes();
        let thin = reslice(
            &vol,
            &SlicePlane::standard(&vol.geometry, Orientation::Axial, 2.0),
            (1.0, 1.0),
        );
        assert_eq!(thin.colour.as_deref(), Some(&[[0, 0, 200, 255]; 2][..]));
        assert_eq!(
            to_rgba8(&thin, default_window(&vol), false),
            [0, 0, 200, 255].repeat(2)
        );
        let plane = SlicePlane::standard(&vol.geometry, Orientation::Axial, 1.0);
        let mip = reslice_slab(&vol, &plane, (1.0, 1.0), 2.0, SlabMode::Mip);
        assert_eq!(mip.colour.as_deref(), Some(&[[0, 250, 0, 255]; 2][..]));
        let mean = reslice_slab(&vol, &plane, (1.0, 1.0), 2.0, SlabMode::Average);
        assert_eq!(mean.colour.as_deref(), Some(&[[67, 83, 67, 255]; 2][..]));
    }

    #[test]
    fn coronal_slice_follows_the_display_convention() {
        let vol = coordinate_volume(DMat3::IDENTITY);
        let plane = SlicePlane::standard(&vol.geometry, Orientation::Coronal, 0.0);
        // Voxel centres span x -10..10 (1 mm), z -10..10 (4 mm); voxels reach half a voxel further.
        assert_eq!(plane.center, DVec3::new(0.0, 0.0, 0.0));
        assert_eq!((plane.width_mm, plane.height_mm), (21.0, 24.0));
        let (u, v) = Orientation::Coronal.image_axes();
        assert_eq!(native_pixel_size(&vol.geometry, u, v), (1.0, 4.0));
        let img = reslice(&vol, &plane, (1.0, 4.0));
        assert_eq!((img.width, img.height), (21, 6));
        // Top-left pixel centre is the voxel centre at patient right (x=-10), superior (z=+10).
        assert_eq!(img.pixel_center(0, 0), DVec3::new(-10.0, 0.0, 10.0));
        assert_eq!(img.values[0], -10.0 + 10000.0);
        // Moving right increases x (patient left is on the image right).
        assert!(img.values[1] > img.values[0]);
        // Moving down decreases z (superior at the top).
        assert!(img.values[img.width] < img.values[0]);
    }

    #[test]
    fn axial_slice_at_a_position_samples_that_height() {
        let vol = coordinate_volume(DMat3::IDENTITY);
        let img = reslice(
            &vol,
            &SlicePlane::standard(&vol.geometry, Orientation::Axial, 3.0),
            (1.0, 2.0),
        );
        for (n, &value) in img.values.iter().enumerate() {
            let p = img.pixel_center(n % img.width, n / img.width);
            assert_eq!(p.z, 3.0);
            assert!(
                (value as f64 - (p.x + 3000.0)).abs() < 1e-3,
                "pixel {n} at {p}: {value}"
            );
        }
        assert_eq!(
            position_range(&vol.geometry, Orientation::Axial),
            (-10.0, 10.0)
        );
    }

    #[test]
    fn oblique_scan_is_resliced_in_patient_space() {
        // A scan whose i axis runs toward S and k toward -L: the axial plane must still be z = const.
        let dir = DMat3::from_cols(DVec3::Z, DVec3::Y, -DVec3::X);
        let vol = coordinate_volume(dir);
        let plane = SlicePlane::standard(&vol.geometry, Orientation::Axial, 0.0);
        let img = reslice(&vol, &plane, (1.0, 1.0));
        let valid: Vec<_> = img
            .values
            .iter()
            .enumerate()
            .filter(|(_, v)| !v.is_nan())
            .map(|(n, &v)| (img.pixel_center(n % img.width, n / img.width), v))
            .collect();
        assert!(valid.len() > 10);
        for (p, v) in valid {
            assert!((v as f64 - (p.x + 1000.0 * p.z)).abs() < 1e-3, "{p}: {v}");
        }
    }

    #[test]
    fn index_slices_reproduce_voxel_planes_exactly() {
        let vol = coordinate_volume(DMat3::IDENTITY);
        let g = &vol.geometry;
        for orientation in Orientation::ALL {
            let axis = match orientation {
                Orientation::Axial => 2,
                Orientation::Coronal => 1,
                Orientation::Sagittal => 0,
            };
            for index in [0, g.size[axis] / 2, g.size[axis] - 1] {
                let position = index_position(g, orientation.normal(), index).unwrap();
                let plane = SlicePlane::standard(g, orientation, position);
                let (u, v) = orientation.image_axes();
                let img = reslice(&vol, &plane, native_pixel_size(g, u, v));
                assert_eq!(
                    img.width * img.height,
                    g.voxel_count() / g.size[axis],
                    "{orientation:?}"
                );
                for (n, &value) in img.values.iter().enumerate() {
                    let p = img.pixel_center(n % img.width, n / img.width);
                    let voxel = g.lps_to_index(p);
                    assert!(
                        (voxel - voxel.round()).abs().max_element() < 1e-9,
                        "{orientation:?} {index}: pixel {n} not on a voxel centre"
                    );
                    assert_eq!(voxel.round()[axis] as usize, index);
                    let r = voxel.round();
                    assert_eq!(
                        value as f64,
                        vol.value(r.x as usize, r.y as usize, r.z as usize),
                        "{orientation:?} {index} pixel {n}"
                    );
                }
            }
        }
        assert_eq!(index_position(g, DVec3::Z, 6), None, "past the last slice");
    }

    /// MIP, MinIP and mean of a 4 mm axial slab at `z_mm` through the coordinate volume (value
    /// x + 1000 z) at one pixel, less that pixel's x.
    fn slab_at_pixel_5(vol: &Volume, z_mm: f64) -> [f64; 3] {
        let plane = SlicePlane::standard(&vol.geometry, Orientation::Axial, z_mm);
        let x = reslice(vol, &plane, (1.0, 2.0)).pixel_center(5, 0).x;
        [SlabMode::Mip, SlabMode::Minip, SlabMode::Average]
            .map(|mode| reslice_slab(vol, &plane, (1.0, 2.0), 4.0, mode).values[5] as f64 - x)
    }

    fn assert_near(got: [f64; 3], expected: [f64; 3]) {
        for (g, e) in got.iter().zip(expected) {
            assert!((g - e).abs() < 1e-3, "{got:?} vs {expected:?}");
        }
    }

    #[test]
    fn slabs_combine_samples_through_their_thickness() {
        // The finest spacing is 1 mm, so samples sit at z = -2..2: the maximum at the top face.
        let vol = coordinate_volume(DMat3::IDENTITY);
        assert_near(slab_at_pixel_5(&vol, 0.0), [2000.0, -2000.0, 0.0]);
    }

    #[test]
    fn a_slab_past_the_volume_combines_only_the_samples_inside() {
        // The top voxel plane is z = 10: a 4 mm slab at z = 9 samples z = 7..11, 11 outside.
        let vol = coordinate_volume(DMat3::IDENTITY);
        assert_near(slab_at_pixel_5(&vol, 9.0), [10_000.0, 7000.0, 8500.0]);
        // Wholly above the volume, nothing is inside.
        let above = SlicePlane::standard(&vol.geometry, Orientation::Axial, 14.0);
        for mode in [SlabMode::Mip, SlabMode::Minip, SlabMode::Average] {
            let image = reslice_slab(&vol, &above, (1.0, 2.0), 4.0, mode);
            assert!(image.values.iter().all(|v| v.is_nan()), "{mode:?}");
        }
    }

    #[test]
    fn default_window_ignores_outliers_outside_ct() {
        let g = Geometry::axis_aligned([1000, 1, 1], DVec3::ONE, DVec3::ZERO).unwrap();
        let mut v: Vec<f32> = (0..1000).map(|i| (i % 100) as f32).collect();
        v[7] = 30000.0;
        let vol = Volume::new(g, Voxels::F32(v), Rescale::IDENTITY, Modality::Mr, "mr").unwrap();
        let w = default_window(&vol);
        assert_eq!(
            (w.level - w.width / 2.0, w.level + w.width / 2.0),
            (0.0, 99.0)
        );
        assert_eq!(
            default_window(&phantom::generate()),
            WindowLevel::PRESETS[0].1
        );
    }

    #[test]
    fn windowing_maps_the_phantom_tissues_to_distinct_greys() {
        let w = WindowLevel::PRESETS[0].1;
        assert_eq!(w.grey(-1000.0), 0.0);
        assert_eq!(w.grey(1000.0), 1.0);
        assert_eq!(w.grey(0.0), 0.5);
        let lung = WindowLevel::PRESETS[1].1;
        assert_eq!(lung.grey(-1350.0), 0.0);
        assert_eq!(lung.grey(150.0), 1.0);
        let vol = phantom::generate();
        let plane = SlicePlane::standard(
            &vol.geometry,
            Orientation::Coronal,
            phantom::anatomy::TUMOUR_CENTER.y,
        );
        let img = reslice(&vol, &plane, (1.25, 1.25));
        let rgba = to_rgba8(&img, w, false);
        let centre = 4 * (img.height / 2 * img.width + img.width / 2);
        assert_eq!(
            to_rgba8(&img, w, true)[centre],
            255 - rgba[centre],
            "MONOCHROME1 flips the grey"
        );
        let grey_at = |p: DVec3| {
            let local = p - img.plane.corners()[0];
            let (c, r) = (
                (local.dot(img.plane.u) / img.pixel_mm.0) as usize,
                (local.dot(img.plane.v) / img.pixel_mm.1) as usize,
            );
            rgba[4 * (r * img.width + c)]
        };
        let tumour = phantom::anatomy::TUMOUR_CENTER;
        assert_eq!(grey_at(tumour), (w.grey(60.0) * 255.0).round() as u8);
        assert_eq!(
            grey_at(DVec3::new(-tumour.x, tumour.y, tumour.z)),
            (w.grey(-800.0) * 255.0).round() as u8
        );
    }

    #[test]
    fn a_cut_shows_as_empty_pixels_where_its_voxels_are() {
        let g = Geometry::axis_aligned([10, 10, 10], DVec3::ONE, DVec3::ZERO).unwrap();
        let volume = Volume::new(
            g.clone(),
            medxr_volume::Voxels::I16(vec![100; 1000]),
            medxr_volume::Rescale::IDENTITY,
            medxr_volume::Modality::Ct,
            "block",
        )
        .unwrap();
        // Voxels x 2..=4 of plane z = 5 cut away (and z = 6, which this plane does not show).
        let removed: Vec<bool> = (0..1000)
            .map(|n| (2..=4).contains(&(n % 10)) && (5..=6).contains(&(n / 100)))
            .collect();
        let plane = SlicePlane::standard(&g, Orientation::Axial, 5.0);
        let mut image = reslice(&volume, &plane, (1.0, 1.0));
        let whole = image.clone();
        cut_away(&mut image, &g, &removed);
        for row in 0..image.height {
            for column in 0..image.width {
                let x = image.pixel_center(column, row).x;
                let n = row * image.width + column;
                if (1.5..4.5).contains(&x) {
                    assert!(image.values[n].is_nan(), "x = {x} is cut away");
                } else {
                    assert_eq!(image.values[n], whole.values[n], "x = {x} stays");
                }
            }
        }
        // Another plane through uncut voxels, and a mask of another size, change nothing.
        let mut below = reslice(
            &volume,
            &SlicePlane::standard(&g, Orientation::Axial, 3.0),
            (1.0, 1.0),
        );
        let kept = below.clone();
        cut_away(&mut below, &g, &removed);
        assert_eq!(below, kept);
        let mut other = whole.clone();
        cut_away(&mut other, &g, &[true; 3]);
        assert_eq!(other, whole);
    }
}
