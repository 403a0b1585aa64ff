//! 1D transfer functions over physical values (HU for CT): colour and opacity control points, the
//! named presets, and the lookup table both renderers sample.

use half::f16;

/// One control point: at `value` (physical units) the colour is `color` (sRGB, as a user picks
/// it) and the opacity is `opacity` per millimetre of ray.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ControlPoint {
    pub value: f64,
    pub color: [f32; 3],
    pub opacity: f32,
}

/// Piecewise-linear colour and opacity between control points (sorted by value); constant beyond
/// the first and last.
#[derive(Clone, Debug, PartialEq)]
pub struct TransferFunction {
    pub points: Vec<ControlPoint>,
}

/// Entries of the lookup table: 1024 over a CT's 4096 HU is 4 HU an entry.
pub const TABLE_SIZE: usize = 1024;

/// Opacity is capped below 1 so `1 - alpha` stays positive for the step correction.
pub const MAX_OPACITY: f32 = 0.999;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Preset {
    CtBone,
    /// Bone as a solid surface: no semi-transparent values (the opaque case of the gradients paper).
    CtBoneSolid,
    CtSoftTissue,
    CtLung,
    CtAngiography,
    MrDefault,
}

impl Preset {
    pub const ALL: [Preset; 6] = [
        Self::CtBone,
        Self::CtBoneSolid,
        Self::CtSoftTissue,
        Self::CtLung,
        Self::CtAngiography,
        Self::MrDefault,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Self::CtBone => "ct-bone",
            Self::CtBoneSolid => "ct-bone-solid",
            Self::CtSoftTissue => "ct-soft-tissue",
            Self::CtLung => "ct-lung",
            Self::CtAngiography => "ct-angiography",
            Self::MrDefault => "mr-default",
        }
    }

    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|p| p.name() == name)
    }

    /// The preset's control points. CT presets are in HU; the MR preset ramps over `window`
    /// (low, high physical values), since MR intensities have no fixed scale.
    pub fn transfer_function(self, window: (f64, f64)) -> TransferFunction {
        let p = |value: f64, color: [f32; 3], opacity: f32| ControlPoint {
            value,
            color,
            opacity,
        };
        let bone = [0.93, 0.88, 0.78];
        let points = match self {
            Self::CtBone => vec![
                p(150.0, [0.55, 0.25, 0.15], 0.0),
                p(300.0, [0.85, 0.72, 0.55], 0.15),
                p(700.0, bone, 0.5),
                p(1500.0, [1.0, 1.0, 0.96], 0.8),
            ],
            Self::CtBoneSolid => vec![p(249.0, bone, 0.0), p(250.0, bone, MAX_OPACITY)],
            Self::CtSoftTissue => vec![
                p(-700.0, [0.6, 0.45, 0.35], 0.0),
                p(-100.0, [0.9, 0.75, 0.5], 0.015),
                p(20.0, [0.75, 0.3, 0.25], 0.04),
                p(80.0, [0.8, 0.35, 0.3], 0.08),
                p(250.0, [0.95, 0.9, 0.8], 0.3),
                p(1000.0, [1.0, 1.0, 0.96], 0.7),
            ],
            Self::CtLung => vec![
                p(-1000.0, [0.3, 0.4, 0.6], 0.0),
                p(-950.0, [0.4, 0.55, 0.8], 0.0),
                p(-800.0, [0.85, 0.55, 0.55], 0.02),
                p(-550.0, [0.9, 0.6, 0.6], 0.0),
                p(150.0, [0.9, 0.85, 0.8], 0.0),
                p(400.0, [1.0, 1.0, 0.95], 0.1),
            ],
            Self::CtAngiography => vec![
                p(120.0, [0.6, 0.05, 0.05], 0.0),
                p(200.0, [0.85, 0.15, 0.1], 0.3),
                p(400.0, [1.0, 0.7, 0.6], 0.6),
                p(1000.0, [1.0, 1.0, 0.95], 0.8),
            ],
            Self::MrDefault => {
                let (lo, hi) = window;
                vec![
                    p(lo, [0.0, 0.0, 0.0], 0.0),
                    p(lo + 0.25 * (hi - lo), [0.5, 0.45, 0.4], 0.02),
                    p(hi, [1.0, 1.0, 1.0], 0.3),
                ]
            }
        };
        TransferFunction { points }
    }
}

/// sRGB to linear light, per channel (the GPU blends and the screen decodes in linear).
pub fn srgb_to_linear(c: f32) -> f32 {
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

pub fn linear_to_srgb(c: f32) -> f32 {
    if c <= 0.003_130_8 {
        c * 12.92
    } else {
        1.055 * c.powf(1.0 / 2.4) - 0.055
    }
}

impl TransferFunction {
    /// Linear colour and opacity per mm at a physical value.
    pub fn evaluate(&self, value: f64) -> [f32; 4] {
        let linear = |p: &ControlPoint| {
            [
                srgb_to_linear(p.color[0]),
                srgb_to_linear(p.color[1]),
                srgb_to_linear(p.color[2]),
                p.opacity,
            ]
        };
        let Some(first) = self.points.first() else {
            return [0.0; 4];
        };
        if value <= first.value {
            return linear(first);
        }
        for pair in self.points.windows(2) {
            let (a, b) = (&pair[0], &pair[1]);
            if value <= b.value {
                let t = if b.value > a.value {
                    ((value - a.value) / (b.value - a.value)) as f32
                } else {
                    1.0
                };
                let (ca, cb) = (linear(a), linear(b));
                return std::array::from_fn(|n| ca[n] + (cb[n] - ca[n]) * t);
            }
        }
        linear(self.points.last().expect("non-empty"))
    }

    /// The lookup table over normalised intensity u in [0, 1], which spans physical values
    /// `lo..hi`: entry n holds the value at the texel centre (n + 0.5) / TABLE_SIZE, rounded to
    /// half floats as the GPU stores it.
    pub fn table(&self, lo: f64, hi: f64) -> Vec<[f16; 4]> {
        (0..TABLE_SIZE)
            .map(|n| {
                let value = lo + (n as f64 + 0.5) / TABLE_SIZE as f64 * (hi - lo);
                let mut rgba = self.evaluate(value);
                rgba[3] = rgba[3].clamp(0.0, MAX_OPACITY);
                rgba.map(f16::from_f32)
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn control_points_interpolate_in_linear_light_and_hold_beyond_the_ends() {
        let tf = TransferFunction {
            points: vec![
                ControlPoint {
                    value: 0.0,
                    color: [0.0, 0.0, 0.0],
                    opacity: 0.0,
                },
                ControlPoint {
                    value: 100.0,
                    color: [1.0, 1.0, 1.0],
                    opacity: 0.5,
                },
            ],
        };
        assert_eq!(tf.evaluate(-50.0), [0.0; 4]);
        assert_eq!(tf.evaluate(150.0), [1.0, 1.0, 1.0, 0.5]);
        let mid = tf.evaluate(50.0);
        assert!(
            (mid[0] - 0.5).abs() < 1e-6 && (mid[3] - 0.25).abs() < 1e-6,
            "{mid:?}"
        );
    }

    #[test]
    fn table_entries_sit_at_texel_centres_of_the_volume_range() {
        let tf = Preset::CtBoneSolid.transfer_function((0.0, 1.0));
        // Over -1024..3072 HU an entry is 4 HU: entry 317 is at 246 HU, entry 318 at 250 HU.
        let table = tf.table(-1024.0, 3072.0);
        assert_eq!(table.len(), TABLE_SIZE);
        assert_eq!(table[317][3].to_f32(), 0.0);
        assert!((table[318][3].to_f32() - MAX_OPACITY).abs() < 1e-3);
        assert_eq!(table[0][3].to_f32(), 0.0);
    }

    #[test]
    fn srgb_round_trips() {
        for c in [0.0f32, 0.02, 0.2, 0.5, 1.0] {
            assert!((linear_to_srgb(srgb_to_linear(c)) - c).abs() < 1e-6);
        }
    }
}
