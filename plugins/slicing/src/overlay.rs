//! Label and dose volumes over the grey image: resliced on the same pixels (nearest neighbour for
//! labels, so no label is invented between two others; trilinear for dose) and blended in colour.

use crate::reslice::{SliceImage, reslice};
use medxr_volume::Volume;
use medxr_volume::palette::LABEL_PALETTE;
use rayon::prelude::*;

/// What an overlay volume holds.
#[derive(Clone, Debug, PartialEq)]
pub enum OverlayKind {
    /// Integer labels; 0 is background. Colours from `colors` (label value, sRGB in [0, 1]), as a
    /// Slicer segmentation names them, else from [`LABEL_PALETTE`].
    /// `opacity` scales the overlay's opacity per label (1 for labels it does not list).
    Labels {
        colors: Vec<(i64, [f32; 3])>,
        opacity: Vec<(i64, f32)>,
    },
    /// A dose in Gy: a colour wash from 10 % of `max_gy` (blue) to `max_gy` (red).
    Dose { max_gy: f64 },
}

/// Dose below this fraction of the maximum is left uncoloured.
pub const DOSE_FLOOR: f64 = 0.1;

/// `volume` sampled at the centres of `image`'s pixels by nearest neighbour; `NaN` outside.
pub fn reslice_nearest(volume: &Volume, image: &SliceImage) -> SliceImage {
    let g = &volume.geometry;
    let mut out = SliceImage {
        values: vec![f32::NAN; image.width * image.height],
        colour: None,
        ..image.clone()
    };
    out.values
        .par_chunks_mut(image.width)
        .enumerate()
        .for_each(|(row, values)| {
            for (column, value) in values.iter_mut().enumerate() {
                if let Some([i, j, k]) = g.nearest_voxel(image.pixel_center(column, row)) {
                    *value = volume.value(i, j, k) as f32;
                }
            }
        });
    out
}

/// The overlay's values on `image`'s pixels, interpolated as its kind needs.
pub fn reslice_overlay(volume: &Volume, kind: &OverlayKind, image: &SliceImage) -> SliceImage {
    match kind {
        OverlayKind::Labels { .. } => reslice_nearest(volume, image),
        // The base image's plane is whole pixels already: the same pixels come back.
        OverlayKind::Dose { .. } => reslice(volume, &image.plane, image.pixel_mm),
    }
}

/// The sRGB colour an overlay value shows in, `None` where it shows nothing.
pub fn overlay_color(kind: &OverlayKind, value: f32) -> Option<[f32; 3]> {
    if value.is_nan() {
        return None;
    }
    match kind {
        OverlayKind::Labels { colors, .. } => {
            let label = value.round() as i64;
            if label == 0 {
                return None;
            }
            let named = colors.iter().find(|(v, _)| *v == label).map(|(_, c)| *c);
            Some(named.unwrap_or(
                LABEL_PALETTE[(label.unsigned_abs() as usize - 1) % LABEL_PALETTE.len()],
            ))
        }
        OverlayKind::Dose { max_gy } => {
            let f = value as f64 / max_gy;
            (f >= DOSE_FLOOR).then(|| {
                // Blue through green and yellow to red over the floor..max range.
                let t = ((f - DOSE_FLOOR) / (1.0 - DOSE_FLOOR)).clamp(0.0, 1.0) as f32;
                let ramp = |a: f32, b: f32, x: f32| ((x - a) / (b - a)).clamp(0.0, 1.0);
                let third = 1.0 / 3.0;
                [
                    ramp(third, 2.0 * third, t),
                    ramp(0.0, third, t).min(1.0 - ramp(2.0 * third, 1.0, t)),
                    1.0 - ramp(0.0, third, t),
                ]
            })
        }
    }
}

/// Blend the overlay's colours over a grey RGBA8 image at `opacity` (sRGB, as 2D overlays are
/// usually drawn), leaving pixels where it shows nothing as they were.
pub fn blend_overlay(rgba: &mut [u8], overlay: &SliceImage, kind: &OverlayKind, opacity: f32) {
    let scale = |value: f32| match kind {
        OverlayKind::Labels { opacity, .. } => opacity
            .iter()
            .find(|(v, _)| *v == value.round() as i64)
            .map_or(1.0, |(_, o)| *o),
        OverlayKind::Dose { .. } => 1.0,
    };
    for (pixel, &value) in rgba.chunks_mut(4).zip(&overlay.values) {
        if let Some(color) = overlay_color(kind, value) {
            let opacity = opacity * scale(value);
            for c in 0..3 {
                pixel[c] =
                    ((1.0 - opacity) * pixel[c] as f32 + opacity * color[c] * 255.0).round() as u8;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::reslice::{Orientation, SlicePlane};
    use glam::DVec3;
    use medxr_volume::{Geometry, Modality, Rescale, Voxels};

    fn labels() -> Volume {
        // 4x4x1 labels: 0 left half, 1 and 2 in the right half's top and bottom rows.
        let g = Geometry::axis_aligned([4, 4, 1], DVec3::new(2.0, 2.0, 2.0), DVec3::ZERO).unwrap();
        let v = vec![0, 0, 1, 1, 0, 0, 1, 1, 0, 0, 2, 2, 0, 0, 2, 2];
        Volume::new(
            g,
            Voxels::U8(v),
            Rescale::IDENTITY,
            Modality::Other,
            "labels",
        )
        .unwrap()
    }

    #[test]
    fn nearest_neighbour_keeps_labels_whole_between_voxel_centres() {
        let vol = labels();
        let plane = SlicePlane::standard(&vol.geometry, Orientation::Axial, 0.0);
        // Half-voxel pixels: trilinear would invent 0.5 and 1.5 between labels.
        let base = reslice(&vol, &plane, (1.0, 1.0));
        let nearest = reslice_nearest(&vol, &base);
        assert_eq!((nearest.width, nearest.height), (8, 8));
        assert!(
            nearest.values.iter().all(|v| [0.0, 1.0, 2.0].contains(v)),
            "{:?}",
            nearest.values
        );
        assert!(base.values.iter().any(|v| v.fract() != 0.0));
    }

    #[test]
    fn labels_blend_in_their_colour_and_background_stays_grey() {
        let kind = OverlayKind::Labels {
            colors: vec![(2, [1.0, 0.0, 0.0])],
            opacity: Vec::new(),
        };
        let overlay = SliceImage {
            values: vec![0.0, 1.0, 2.0, f32::NAN],
            colour: None,
            ..reslice(
                &labels(),
                &SlicePlane::standard(&labels().geometry, Orientation::Axial, 0.0),
                (4.0, 4.0),
            )
        };
        let mut rgba = [100u8, 100, 100, 255].repeat(4);
        blend_overlay(&mut rgba, &overlay, &kind, 0.5);
        assert_eq!(rgba[0..4], [100, 100, 100, 255]);
        let palette = LABEL_PALETTE[0].map(|c| (50.0 + 0.5 * c * 255.0).round() as u8);
        assert_eq!(rgba[4..7], palette);
        assert_eq!(rgba[8..11], [178, 50, 50]);
        assert_eq!(rgba[12..16], [100, 100, 100, 255]);
        // Label 2 at half its opacity: a quarter of the colour over the grey.
        let faded = OverlayKind::Labels {
            colors: vec![(2, [1.0, 0.0, 0.0])],
            opacity: vec![(2, 0.5)],
        };
        let mut rgba = [100u8, 100, 100, 255].repeat(4);
        blend_overlay(&mut rgba, &overlay, &faded, 0.5);
        assert_eq!(rgba[8..11], [139, 75, 75]);
        assert_eq!(
            rgba[4..7],
            palette,
            "other labels keep the overlay's opacity"
        );
    }

    #[test]
    fn dose_shows_from_a_tenth_of_the_maximum_blue_to_red() {
        let kind = OverlayKind::Dose { max_gy: 60.0 };
        assert_eq!(overlay_color(&kind, 5.0), None);
        assert_eq!(overlay_color(&kind, 6.0), Some([0.0, 0.0, 1.0]));
        assert_eq!(overlay_color(&kind, 60.0), Some([1.0, 0.0, 0.0]));
        let mid = overlay_color(&kind, 33.0).unwrap();
        assert!(mid[1] > 0.9, "{mid:?}");
    }
}
