//! The five discrete gradient operators of the appendix of the gradients paper
//! (`ar-volume-rendering-gradients.txt`, eqs. 8-12), in voxel (index) units.
//!
//! The 27-point operators share one form: the x derivative is
//! `sum over (b, c) of w[b][c] * (f(+1, b, c) - f(-1, b, c)) / (2 * sum of w)`, with `w` the
//! operator's weights over the cross-section (and likewise for y and z), so a linear ramp of slope
//! 1 per voxel has gradient 1 under every operator.

use glam::Vec3;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum GradientOperator {
    /// Forward differences, 4 samples (eq. 8).
    Intermediate,
    /// Central differences, 6 samples (eq. 9).
    Central,
    /// 26 neighbours, cross-section weights 1-3-1 / 3-6-3 / 1-3-1 (eq. 12).
    Sobel,
    /// 26 neighbours, 2-3-2 / 3-6-3 / 2-3-2 over 52 (eq. 10).
    Neumann,
    /// 26 neighbours weighted by the inverse distance: 1 face, 1/sqrt 2 edge, 1/sqrt 3 corner (eq. 11).
    ZuckerHummel,
}

impl GradientOperator {
    pub const ALL: [GradientOperator; 5] = [
        Self::Intermediate,
        Self::Central,
        Self::Sobel,
        Self::Neumann,
        Self::ZuckerHummel,
    ];

    /// The number the shader switches on.
    pub fn id(self) -> u32 {
        self as u32
    }

    pub fn name(self) -> &'static str {
        match self {
            Self::Intermediate => "intermediate",
            Self::Central => "central",
            Self::Sobel => "sobel",
            Self::Neumann => "neumann",
            Self::ZuckerHummel => "zucker-hummel",
        }
    }

    /// Volume samples per gradient (besides the sample at the point itself).
    pub fn samples(self) -> usize {
        match self {
            Self::Intermediate => 3,
            Self::Central => 6,
            _ => 26,
        }
    }

    /// Cross-section weights of the 26-neighbour operators, indexed [b + 1][c + 1].
    pub fn cross_weights(self) -> Option<[[f32; 3]; 3]> {
        let (corner, edge, face) = match self {
            Self::Intermediate | Self::Central => return None,
            Self::Sobel => (1.0, 3.0, 6.0),
            Self::Neumann => (2.0, 3.0, 6.0),
            Self::ZuckerHummel => (1.0 / 3f32.sqrt(), 1.0 / 2f32.sqrt(), 1.0),
        };
        Some([
            [corner, edge, corner],
            [edge, face, edge],
            [corner, edge, corner],
        ])
    }

    /// The gradient at a point from `f`, the volume sampled at an offset in whole voxels.
    pub fn apply(self, f: impl Fn(i32, i32, i32) -> f32) -> Vec3 {
        match self {
            Self::Intermediate => {
                let c = f(0, 0, 0);
                Vec3::new(f(1, 0, 0) - c, f(0, 1, 0) - c, f(0, 0, 1) - c)
            }
            Self::Central => {
                Vec3::new(
                    f(1, 0, 0) - f(-1, 0, 0),
                    f(0, 1, 0) - f(0, -1, 0),
                    f(0, 0, 1) - f(0, 0, -1),
                ) * 0.5
            }
            _ => {
                let w = self.cross_weights().expect("26-neighbour operator");
                let mut s = [0f32; 27];
                for n in 0..27 {
                    if n != 13 {
                        let (a, b, c) = (n as i32 % 3 - 1, n as i32 / 3 % 3 - 1, n as i32 / 9 - 1);
                        s[n] = f(a, b, c);
                    }
                }
                let at = |a: usize, b: usize, c: usize| s[a + 3 * b + 9 * c];
                let (mut g, mut total) = (Vec3::ZERO, 0.0);
                for p in 0..3 {
                    for q in 0..3 {
                        let weight = w[p][q];
                        total += weight;
                        g.x += weight * (at(2, p, q) - at(0, p, q));
                        g.y += weight * (at(p, 2, q) - at(p, 0, q));
                        g.z += weight * (at(p, q, 2) - at(p, q, 0));
                    }
                }
                g / (2.0 * total)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_operator_gives_the_slope_of_a_linear_ramp() {
        let ramp = |a: i32, b: i32, c: i32| 3.0 * a as f32 - 2.0 * b as f32 + 0.5 * c as f32 + 7.0;
        for op in GradientOperator::ALL {
            let g = op.apply(ramp);
            assert!(
                (g - Vec3::new(3.0, -2.0, 0.5)).length() < 1e-5,
                "{op:?}: {g}"
            );
        }
    }

    #[test]
    fn sobel_weighs_the_centre_of_the_cross_section_six_times_a_corner() {
        // A unit step in x at one corner neighbour only: its weight over 2 * 22.
        let corner = |a: i32, b: i32, c: i32| if (a, b, c) == (1, 1, 1) { 1.0 } else { 0.0 };
        let centre = |a: i32, b: i32, c: i32| if (a, b, c) == (1, 0, 0) { 1.0 } else { 0.0 };
        let (gc, gf) = (
            GradientOperator::Sobel.apply(corner),
            GradientOperator::Sobel.apply(centre),
        );
        assert!(
            (gc.x - 1.0 / 44.0).abs() < 1e-7 && (gf.x - 6.0 / 44.0).abs() < 1e-7,
            "{gc} {gf}"
        );
        // Neumann's normalisation is the paper's 1/52.
        let gn = GradientOperator::Neumann.apply(centre);
        assert!((gn.x - 6.0 / 52.0).abs() < 1e-7, "{gn}");
    }
}
