//! Isodose lines on a resliced dose image: marching squares at each level (saddles resolved by
//! the cell's mean), the segments chained into polylines, drawn into the slice's RGBA pixels.

use crate::overlay::{OverlayKind, overlay_color};
use crate::reslice::SliceImage;
use glam::{DVec2, DVec3};
use std::collections::HashMap;

/// One level's lines, in image coordinates: x along columns, y down rows, pixel (c, r) spanning
/// [c, c + 1) x [r, r + 1) so its centre is (c + 0.5, r + 0.5).
#[derive(Clone, Debug, PartialEq)]
pub struct Isoline {
    pub level_gy: f64,
    pub lines: Vec<Vec<DVec2>>,
}

/// A level given in Gy or as a percentage of the prescription.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum IsodoseLevel {
    Gy(f64),
    Percent(f64),
}

impl IsodoseLevel {
    /// "12.5" (Gy) or "95%".
    pub fn parse(text: &str) -> Result<Self, IsodoseError> {
        let t = text.trim();
        let (number, percent) = match t.strip_suffix('%') {
            Some(n) => (n.trim(), true),
            None => (t.strip_suffix("Gy").unwrap_or(t).trim(), false),
        };
        match number.parse::<f64>() {
            Ok(v) if v > 0.0 && v.is_finite() => Ok(if percent {
                Self::Percent(v)
            } else {
                Self::Gy(v)
            }),
            _ => Err(IsodoseError::NotALevel(text.to_string())),
        }
    }

    /// The level in Gy; percentages need the prescription.
    pub fn gy(self, prescription_gy: Option<f64>) -> Result<f64, IsodoseError> {
        match (self, prescription_gy) {
            (Self::Gy(g), _) => Ok(g),
            (Self::Percent(p), Some(rx)) => Ok(p / 100.0 * rx),
            (Self::Percent(p), None) => Err(IsodoseError::NoPrescription(p)),
        }
    }
}

/// An isodose level that cannot be used.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum IsodoseError {
    #[error("isodose level {0:?} is neither a positive dose in Gy nor a percentage like 95%")]
    NotALevel(String),
    #[error("isodose level {0}% needs a prescription: give the plan or a prescription dose")]
    NoPrescription(f64),
}

medxr_volume::error_messages!(IsodoseError);

/// Levels as planning systems show them by default, in % of the prescription.
pub const DEFAULT_PERCENTS: [f64; 6] = [30.0, 50.0, 70.0, 90.0, 95.0, 105.0];

/// The lines where `image` crosses each level (`NaN` pixels count as below every level).
pub fn isolines(image: &SliceImage, levels_gy: &[f64]) -> Vec<Isoline> {
    levels_gy
        .iter()
        .map(|&level| Isoline {
            level_gy: level,
            lines: march(image, level as f32),
        })
        .collect()
}

/// A grid edge: the horizontal one right of pixel (c, r) or the vertical one below it.
type Edge = (usize, usize, bool);

fn march(image: &SliceImage, level: f32) -> Vec<Vec<DVec2>> {
    let (w, h) = (image.width, image.height);
    if w < 2 || h < 2 {
        return Vec::new();
    }
    let value = |c: usize, r: usize| {
        let v = image.values[r * w + c];
        if v.is_nan() { f32::NEG_INFINITY } else { v }
    };
    // Where an edge meets the level, in image coordinates (pixel centres at +0.5).
    let point = |(c, r, horizontal): Edge| {
        let (a, b) = if horizontal {
            (value(c, r), value(c + 1, r))
        } else {
            (value(c, r), value(c, r + 1))
        };
        let t = if a.is_finite() && b.is_finite() {
            ((level - a) / (b - a)).clamp(0.0, 1.0) as f64
        } else {
            // One side outside the image's data: the line runs at the data's edge.
            if a.is_finite() { 1.0 } else { 0.0 }
        };
        let base = DVec2::new(c as f64 + 0.5, r as f64 + 0.5);
        if horizontal {
            base + DVec2::new(t, 0.0)
        } else {
            base + DVec2::new(0.0, t)
        }
    };
    let mut segments: Vec<[Edge; 2]> = Vec::new();
    for r in 0..h - 1 {
        for c in 0..w - 1 {
            let corners = [
                value(c, r),
                value(c + 1, r),
                value(c + 1, r + 1),
                value(c, r + 1),
            ];
            let above = corners.map(|v| v >= level);
            let case = above
                .iter()
                .enumerate()
                .fold(0, |acc, (k, &a)| acc | ((a as u8) << k));
            let (top, right, bottom, left) = (
                (c, r, true),
                (c + 1, r, false),
                (c, r + 1, true),
                (c, r, false),
            );
            let centre_above = || {
                let finite: Vec<f32> = corners.iter().copied().filter(|v| v.is_finite()).collect();
                !finite.is_empty() && finite.iter().sum::<f32>() / finite.len() as f32 >= level
            };
            match case {
                0 | 15 => {}
                1 | 14 => segments.push([left, top]),
                2 | 13 => segments.push([top, right]),
                3 | 12 => segments.push([left, right]),
                4 | 11 => segments.push([right, bottom]),
                6 | 9 => segments.push([top, bottom]),
                7 | 8 => segments.push([left, bottom]),
                5 => {
                    if centre_above() {
                        segments.extend([[left, bottom], [top, right]]);
                    } else {
                        segments.extend([[left, top], [right, bottom]]);
                    }
                }
                10 => {
                    if centre_above() {
                        segments.extend([[left, top], [right, bottom]]);
                    } else {
                        segments.extend([[left, bottom], [top, right]]);
                    }
                }
                _ => unreachable!("four corners"),
            }
        }
    }
    // Chain: every edge is shared by at most two segments.
    let mut at: HashMap<Edge, Vec<usize>> = HashMap::new();
    for (n, s) in segments.iter().enumerate() {
        for e in s {
            at.entry(*e).or_default().push(n);
        }
    }
    let mut used = vec![false; segments.len()];
    let mut lines = Vec::new();
    for start in 0..segments.len() {
        if used[start] {
            continue;
        }
        used[start] = true;
        let mut chain = vec![segments[start][0], segments[start][1]];
        // Grow forwards from the last edge, then backwards from the first.
        for forwards in [true, false] {
            loop {
                let end = if forwards {
                    chain[chain.len() - 1]
                } else {
                    chain[0]
                };
                let Some(&next) = at[&end].iter().find(|&&s| !used[s]) else {
                    break;
                };
                used[next] = true;
                let other = if segments[next][0] == end {
                    segments[next][1]
                } else {
                    segments[next][0]
                };
                if forwards {
                    chain.push(other);
                } else {
                    chain.insert(0, other);
                }
            }
        }
        lines.push(chain.into_iter().map(point).collect());
    }
    lines
}

/// LPS position of an image-coordinate point.
pub fn to_lps(image: &SliceImage, p: DVec2) -> DVec3 {
    image.pixel_center(0, 0)
        + image.plane.u * ((p.x - 0.5) * image.pixel_mm.0)
        + image.plane.v * ((p.y - 0.5) * image.pixel_mm.1)
}

/// The colour a level's line is drawn in: the dose wash's colour at that dose, so lines and wash
/// read against one legend.
pub fn line_color(kind: &OverlayKind, level_gy: f64) -> [u8; 3] {
    overlay_color(kind, level_gy as f32)
        .unwrap_or([0.0, 0.0, 1.0])
        .map(|c| (c * 255.0).round() as u8)
}

/// Draw the isodose lines of `dose` (a resliced dose image) at each level into the RGBA8 pixels
/// of the same plane, one pixel wide, each in the wash's colour for its dose.
pub fn draw_levels(rgba: &mut [u8], dose: &SliceImage, kind: &OverlayKind, levels_gy: &[f64]) {
    let width = dose.width;
    for isoline in isolines(dose, levels_gy) {
        let color = line_color(kind, isoline.level_gy);
        for line in &isoline.lines {
            for pair in line.windows(2) {
                let (a, b) = (pair[0], pair[1]);
                let steps = ((b - a).length() * 3.0).ceil().max(1.0) as usize;
                for s in 0..=steps {
                    let p = a + (b - a) * (s as f64 / steps as f64);
                    let (x, y) = (p.x.floor(), p.y.floor());
                    if x < 0.0 || y < 0.0 || x >= width as f64 || y >= dose.height as f64 {
                        continue;
                    }
                    let at = (y as usize * width + x as usize) * 4;
                    rgba[at..at + 3].copy_from_slice(&color);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::reslice::{Orientation, SlicePlane, reslice};
    use medxr_volume::{Geometry, Modality, Rescale, Volume, Voxels};

    /// A dose falling off from 20 Gy at the centre of a 1 mm grid, 1 Gy per mm: circles.
    fn cone() -> Volume {
        let g = Geometry::axis_aligned([61, 61, 3], DVec3::ONE, DVec3::new(-30.0, -30.0, -1.0))
            .unwrap();
        let values = (0..g.voxel_count())
            .map(|n| {
                let (i, j) = ((n % 61) as f64 - 30.0, ((n / 61) % 61) as f64 - 30.0);
                (20.0 - i.hypot(j)).max(0.0) as f32
            })
            .collect();
        Volume::new(
            g,
            Voxels::F32(values),
            Rescale::IDENTITY,
            Modality::Dose,
            "cone",
        )
        .unwrap()
    }

    #[test]
    fn isolines_of_a_cone_are_closed_circles_at_the_right_radius() {
        let dose = cone();
        let plane = SlicePlane::standard(&dose.geometry, Orientation::Axial, 0.0);
        let image = reslice(&dose, &plane, (1.0, 1.0));
        let lines = isolines(&image, &[10.0, 15.0]);
        for (isoline, radius) in lines.iter().zip([10.0, 5.0]) {
            assert_eq!(isoline.lines.len(), 1, "one closed ring");
            let ring = &isoline.lines[0];
            assert_eq!(ring.first(), ring.last(), "closed");
            for &p in ring {
                let lps = to_lps(&image, p);
                assert!(lps.z.abs() < 1e-9);
                // Linear interpolation between grid samples of a cone: within 0.1 mm.
                let r = lps.truncate().length();
                assert!((r - radius).abs() < 0.1, "{r} vs {radius}");
                // And the dose there is the level.
                let d = dose.sample_lps(lps).unwrap();
                assert!((d - isoline.level_gy).abs() < 0.1, "{d}");
            }
        }
        let mut rgba = vec![0u8; image.width * image.height * 4];
        let kind = OverlayKind::Dose { max_gy: 20.0 };
        draw_levels(&mut rgba, &image, &kind, &[10.0, 15.0]);
        // The 10 Gy ring passes 10 mm right of the centre: the pixel there has its colour.
        let centre = image.width / 2;
        let at = |x: usize, y: usize| &rgba[(y * image.width + x) * 4..][..3];
        assert_eq!(at(centre + 10, centre), line_color(&kind, 10.0));
        assert_eq!(at(centre, centre), [0, 0, 0], "inside the rings: untouched");
    }

    #[test]
    fn levels_parse_as_gy_or_percent_of_the_prescription() {
        assert_eq!(IsodoseLevel::parse("95%"), Ok(IsodoseLevel::Percent(95.0)));
        assert_eq!(IsodoseLevel::parse("12.5"), Ok(IsodoseLevel::Gy(12.5)));
        assert_eq!(IsodoseLevel::parse(" 20 Gy"), Ok(IsodoseLevel::Gy(20.0)));
        assert_eq!(IsodoseLevel::Percent(50.0).gy(Some(14.0)), Ok(7.0));
        assert_eq!(
            IsodoseLevel::Percent(50.0).gy(None),
            Err(IsodoseError::NoPrescription(50.0))
        );
        assert!(IsodoseLevel::parse("-3").is_err());
        assert!(IsodoseLevel::parse("hot").is_err());
    }
}
