//! Digitally reconstructed radiographs: perspective rays from a point source through the CT onto
//! a flat detector, summing the linear attenuation along each ray (the optical length of the
//! paper's Eq 5.2-5.4), with tissue-class weights and the two-energy beam-hardening model
//! (Eq 5.9-5.12) folded into one attenuation volume.
//!
//! Two integrators: `Sampled` (Joseph's method: a sample per voxel plane crossed, interpolated
//! within the plane; the GPU node's math) and `Siddon` (exact path length through each voxel,
//! nearest values), for checks.

use crate::beam::BeamFrame;
use glam::{DMat3, DVec3};
use medxr_volume::{Geometry, Volume};
use rayon::prelude::*;

/// Linear attenuation of water (mm^-1) near diagnostic/kV energies, the default of the issue.
pub const MU_WATER: f64 = 0.02;

/// Tissue classes of the transfer function and the HU each is anchored at; weights interpolate
/// linearly between anchors and hold beyond the ends.
pub const TISSUE_ANCHORS_HU: [(&str, f64); 4] = [
    ("air", -1000.0),
    ("fat", -100.0),
    ("soft tissue", 40.0),
    ("bone", 1000.0),
];

/// HU to attenuation: `mu = mu_water * max(0, 1 + HU/1000)`, scaled by the tissue weights.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Attenuation {
    pub mu_water: f64,
    /// Weights of air, fat, soft tissue and bone (1 = physical).
    pub weights: [f64; 4],
}

impl Default for Attenuation {
    fn default() -> Self {
        Self {
            mu_water: MU_WATER,
            weights: [1.0; 4],
        }
    }
}

impl Attenuation {
    pub fn mu(&self, hu: f64) -> f64 {
        let physical = self.mu_water * (1.0 + hu / 1000.0).max(0.0);
        physical * self.weight(hu)
    }

    fn weight(&self, hu: f64) -> f64 {
        let a = TISSUE_ANCHORS_HU;
        if hu <= a[0].1 {
            return self.weights[0];
        }
        for n in 1..a.len() {
            if hu <= a[n].1 {
                let t = (hu - a[n - 1].1) / (a[n].1 - a[n - 1].1);
                return self.weights[n - 1] + (self.weights[n] - self.weights[n - 1]) * t;
            }
        }
        self.weights[3]
    }
}

/// The two-energy beam-hardening model inside a mask: `mu_eff = S(E0) mu + (1 - S(E0)) w mu`.
#[derive(Clone, Debug, PartialEq)]
pub struct BeamHardening {
    /// Attenuation weight `w` in [0, 2].
    pub weight: f64,
    /// Share of the low energy, S(E0) (0.5 by default).
    pub low_energy_share: f64,
    /// One flag per voxel of the CT grid.
    pub mask: Vec<bool>,
}

impl BeamHardening {
    pub fn factor(&self) -> f64 {
        self.low_energy_share + (1.0 - self.low_energy_share) * self.weight
    }
}

/// Attenuation per voxel (mm^-1) on the CT's grid, ready to integrate.
pub struct MuVolume {
    pub geometry: Geometry,
    pub mu: Vec<f32>,
    /// Index-space box (voxel edges) of the voxels that attenuate at all; rays are clipped to it.
    occupied: Option<([f64; 3], [f64; 3])>,
}

/// A DRR that cannot be computed as asked.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum DrrError {
    #[error("the beam-hardening mask has {mask} voxels but the CT has {ct}")]
    MaskSize { mask: usize, ct: usize },
    #[error(
        "beam hardening needs a weight in [0, 2] and S(E0) in [0, 1], not {weight} and {low_energy_share}"
    )]
    Hardening { weight: f64, low_energy_share: f64 },
    #[error("a DRR of {}x{} pixels is outside 1..8192 per side", .0[0], .0[1])]
    Pixels([usize; 2]),
    #[error(
        "the detector needs a positive SID and size, not SID {sid} and {}x{} mm",
        size_mm[0],
        size_mm[1]
    )]
    Detector { sid: f64, size_mm: [f64; 2] },
}

medxr_volume::error_messages!(DrrError);

impl MuVolume {
    pub fn new(
        ct: &Volume,
        attenuation: &Attenuation,
        hardening: Option<&BeamHardening>,
    ) -> Result<Self, DrrError> {
        let g = &ct.geometry;
        if let Some(h) = hardening {
            if h.mask.len() != g.voxel_count() {
                return Err(DrrError::MaskSize {
                    mask: h.mask.len(),
                    ct: g.voxel_count(),
                });
            }
            if !(0.0..=2.0).contains(&h.weight) || !(0.0..=1.0).contains(&h.low_energy_share) {
                return Err(DrrError::Hardening {
                    weight: h.weight,
                    low_energy_share: h.low_energy_share,
                });
            }
        }
        let factor = hardening.map_or(1.0, BeamHardening::factor);
        let [nx, ny, _] = g.size;
        let mu: Vec<f32> = (0..g.voxel_count())
            .into_par_iter()
            .map(|n| {
                let (i, j, k) = (n % nx, (n / nx) % ny, n / (nx * ny));
                let mut m = attenuation.mu(ct.value(i, j, k));
                if hardening.is_some_and(|h| h.mask[n]) {
                    m *= factor;
                }
                m as f32
            })
            .collect();
        Ok(Self::from_mu(g.clone(), mu))
    }

    pub fn from_mu(geometry: Geometry, mu: Vec<f32>) -> Self {
        let [nx, ny, _] = geometry.size;
        let mut lo = [usize::MAX; 3];
        let mut hi = [0usize; 3];
        for (n, _) in mu.iter().enumerate().filter(|(_, m)| **m > 0.0) {
            let p = [n % nx, (n / nx) % ny, n / (nx * ny)];
            for a in 0..3 {
                lo[a] = lo[a].min(p[a]);
                hi[a] = hi[a].max(p[a]);
            }
        }
        // One voxel beyond the occupied ones, so trilinear ramps at their faces are kept whole.
        let occupied = (lo[0] != usize::MAX).then(|| {
            (
                lo.map(|v| v as f64 - 1.5),
                [0, 1, 2].map(|a| hi[a] as f64 + 1.5),
            )
        });
        Self {
            geometry,
            mu,
            occupied,
        }
    }
}

/// A flat detector perpendicular to the beam axis, centred on it, `sid` mm from the source.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Detector {
    pub sid: f64,
    /// Width (along the beam's X) and height (along Y), mm.
    pub size_mm: [f64; 2],
    pub pixels: [usize; 2],
}

impl Detector {
    pub fn validate(&self) -> Result<(), DrrError> {
        let [w, h] = self.pixels;
        if w == 0 || h == 0 || w > 8192 || h > 8192 {
            return Err(DrrError::Pixels(self.pixels));
        }
        if !(self.sid > 0.0 && self.size_mm.iter().all(|s| *s > 0.0 && s.is_finite())) {
            return Err(DrrError::Detector {
                sid: self.sid,
                size_mm: self.size_mm,
            });
        }
        Ok(())
    }

    /// LPS centre of pixel (column, row); row 0 is the top (the beam's +Y side).
    pub fn pixel_lps(&self, frame: &BeamFrame, column: usize, row: usize) -> DVec3 {
        let u = ((column as f64 + 0.5) / self.pixels[0] as f64 - 0.5) * self.size_mm[0];
        let v = (0.5 - (row as f64 + 0.5) / self.pixels[1] as f64) * self.size_mm[1];
        frame.source - frame.towards_source * self.sid + frame.x * u + frame.y * v
    }

    /// Continuous pixel coordinates (column, row; centres at +0.5) where the ray from the source
    /// through LPS point `p` meets the detector.
    pub fn project(&self, frame: &BeamFrame, p: DVec3) -> Option<[f64; 2]> {
        let at_iso = frame.project_to_isocenter_plane(p)?;
        let on_detector = at_iso * (self.sid / frame.sad);
        Some([
            (on_detector.x / self.size_mm[0] + 0.5) * self.pixels[0] as f64,
            (0.5 - on_detector.y / self.size_mm[1]) * self.pixels[1] as f64,
        ])
    }

    /// The detector as a one-slice grid in LPS: i along the beam's X, j down the image rows.
    pub fn geometry(&self, frame: &BeamFrame) -> Geometry {
        let spacing = DVec3::new(
            self.size_mm[0] / self.pixels[0] as f64,
            self.size_mm[1] / self.pixels[1] as f64,
            1.0,
        );
        let direction = DMat3::from_cols(frame.x, -frame.y, -frame.towards_source);
        Geometry::new(
            [self.pixels[0], self.pixels[1], 1],
            spacing,
            self.pixel_lps(frame, 0, 0),
            direction,
        )
        .expect("a beam frame is orthonormal")
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Integrator {
    Sampled,
    Siddon,
}

/// The optical length sum(mu dx) per pixel, row-major from the top row.
pub fn optical_length(
    mu: &MuVolume,
    frame: &BeamFrame,
    detector: &Detector,
    integrator: Integrator,
) -> Result<Vec<f32>, DrrError> {
    detector.validate()?;
    let g = &mu.geometry;
    let to_index = g.index_to_physical_matrix().inverse();
    let source_index = to_index * (frame.source - g.origin);
    let [w, h] = detector.pixels;
    let mut image = vec![0f32; w * h];
    image.par_chunks_mut(w).enumerate().for_each(|(row, out)| {
        let rays = (0..w).map(|column| {
            let target = detector.pixel_lps(frame, column, row);
            let along = target - frame.source;
            let length = along.length();
            // Index-space direction per mm of ray.
            (to_index * (along / length), length)
        });
        match integrator {
            Integrator::Sampled => {
                let plans: Vec<Option<RayPlan>> = rays
                    .map(|(d, length)| ray_plan(mu, source_index, d, length))
                    .collect();
                integrate_row(mu, &plans, out);
            }
            Integrator::Siddon => {
                for ((d, length), pixel) in rays.zip(out.iter_mut()) {
                    *pixel = siddon(mu, source_index, d, length) as f32;
                }
            }
        }
    });
    Ok(image)
}

/// Ray parameters (mm from the source) where the ray is inside the index box `[lo, hi]`.
fn clip(a: DVec3, d: DVec3, lo: [f64; 3], hi: [f64; 3], t_max: f64) -> Option<(f64, f64)> {
    medxr_volume::geometry::ray_box(a, d, DVec3::from(lo), DVec3::from(hi), t_max)
}

fn voxel_box(g: &Geometry) -> ([f64; 3], [f64; 3]) {
    ([-0.5; 3], g.size.map(|n| n as f64 - 0.5))
}

/// Joseph's method for one ray: one sample where the ray crosses each voxel plane of the axis
/// it runs most along (so the step is one voxel of that axis), bilinear within the plane, each
/// weighted by the ray's length per plane. At plane centres a trilinear lookup is this bilinear
/// one, so the GPU's hardware filtering at the same points gives the same sum.
struct RayPlan {
    /// The dominant axis and the planes `first..first + planes` the ray samples, in increasing
    /// index order; the in-plane position (axes `dom + 1`, `dom + 2`) at the first plane and its
    /// change per plane.
    dom: usize,
    first: usize,
    planes: usize,
    pu: f32,
    pv: f32,
    du: f32,
    dv: f32,
    mm_per_plane: f32,
}

fn ray_plan(mu: &MuVolume, a: DVec3, d: DVec3, length: f64) -> Option<RayPlan> {
    let g = &mu.geometry;
    let (elo, ehi) = voxel_box(g);
    let (lo, hi) = mu.occupied.unwrap_or((elo, ehi));
    let lo = [0, 1, 2].map(|n| lo[n].max(elo[n]));
    let hi = [0, 1, 2].map(|n| hi[n].min(ehi[n]));
    let (t0, t1) = clip(a, d, lo, hi, length)?;
    let dom = d.abs().max_position();
    let (u, v) = ((dom + 1) % 3, (dom + 2) % 3);
    let dd = d[dom];
    // Planes of the dominant axis whose centres lie inside the clipped segment.
    let (e0, e1) = (a[dom] + dd * t0, a[dom] + dd * t1);
    let (first, last) = (e0.min(e1).ceil(), e0.max(e1).floor());
    if last < first {
        return None;
    }
    let t_first = (first - a[dom]) / dd;
    Some(RayPlan {
        dom,
        first: first as usize,
        planes: (last - first) as usize + 1,
        pu: (a[u] + d[u] * t_first) as f32,
        pv: (a[v] + d[v] * t_first) as f32,
        du: (d[u] / dd) as f32,
        dv: (d[v] / dd) as f32,
        mm_per_plane: (1.0 / dd.abs()) as f32,
    })
}

/// The rays of a detector row that run along one dominant axis, as flat lanes: in-plane position
/// at plane 0 and per plane, and the planes each samples. Padded to a whole number of SIMD lanes
/// with rays that sample nothing.
struct Lanes {
    pu0: Vec<f32>,
    pv0: Vec<f32>,
    du: Vec<f32>,
    dv: Vec<f32>,
    from: Vec<i32>,
    to: Vec<i32>,
}

/// Rays integrated side by side (an AVX2 register of f32).
const LANES: usize = 8;

/// The in-plane grid of one dominant axis: where positions clamp, the last cell, strides.
#[derive(Clone, Copy)]
struct PlaneGrid {
    max_u: f32,
    max_v: f32,
    cell_u: i32,
    cell_v: i32,
    stride_u: i32,
    stride_v: i32,
    stride_dom: i32,
    /// Offsets of the cell's upper neighbours (0 along an axis of one voxel).
    su: i32,
    sv: i32,
}

impl PlaneGrid {
    /// The grid of the planes across axis `dom` of a volume of `size`: in-plane axes `dom + 1`
    /// and `dom + 2`. Positions clamp to the edge voxels (the GPU sampler's clamp-to-edge); the
    /// cell's lower corner stops one short of the last voxel so its upper neighbour exists.
    fn new(size: [usize; 3], dom: usize) -> Self {
        let stride = [1, size[0], size[0] * size[1]];
        let (u, v) = ((dom + 1) % 3, (dom + 2) % 3);
        Self {
            max_u: (size[u] - 1) as f32,
            max_v: (size[v] - 1) as f32,
            cell_u: size[u].saturating_sub(2) as i32,
            cell_v: size[v].saturating_sub(2) as i32,
            stride_u: stride[u] as i32,
            stride_v: stride[v] as i32,
            stride_dom: stride[dom] as i32,
            su: if size[u] > 1 { stride[u] as i32 } else { 0 },
            sv: if size[v] > 1 { stride[v] as i32 } else { 0 },
        }
    }
}

/// Integrates a detector row's rays plane by plane into `out`: neighbouring rays read
/// neighbouring voxels of the same plane, so the volume streams through the cache once per row.
fn integrate_row(mu: &MuVolume, plans: &[Option<RayPlan>], out: &mut [f32]) {
    out.fill(0.0);
    let size = mu.geometry.size;
    for dom in 0..3 {
        let rays: Vec<(usize, &RayPlan)> = plans
            .iter()
            .enumerate()
            .filter_map(|(r, p)| p.as_ref().filter(|p| p.dom == dom).map(|p| (r, p)))
            .collect();
        let Some(start) = rays.iter().map(|(_, p)| p.first).min() else {
            continue;
        };
        let end = rays
            .iter()
            .map(|(_, p)| p.first + p.planes)
            .max()
            .unwrap_or(0);
        let grid = PlaneGrid::new(size, dom);
        let padded = rays.len().div_ceil(LANES) * LANES;
        let lane = |f: &dyn Fn(&RayPlan) -> f32| -> Vec<f32> {
            let mut v: Vec<f32> = rays.iter().map(|(_, p)| f(p)).collect();
            v.resize(padded, 0.0);
            v
        };
        let mut from: Vec<i32> = rays.iter().map(|(_, p)| p.first as i32).collect();
        let mut to: Vec<i32> = rays
            .iter()
            .map(|(_, p)| (p.first + p.planes) as i32)
            .collect();
        from.resize(padded, i32::MAX);
        to.resize(padded, 0);
        let lanes = Lanes {
            pu0: lane(&|p| p.pu - p.first as f32 * p.du),
            pv0: lane(&|p| p.pv - p.first as f32 * p.dv),
            du: lane(&|p| p.du),
            dv: lane(&|p| p.dv),
            from,
            to,
        };
        let mut sum = vec![0f32; padded];
        integrate_planes(&mu.mu, &grid, &lanes, start..end, &mut sum);
        for (n, (r, p)) in rays.iter().enumerate() {
            out[*r] = sum[n] * p.mm_per_plane;
        }
    }
}

/// Adds each lane's samples on `planes` to `sum`: with AVX2 eight lanes at once (gathers), else
/// one by one, the same arithmetic either way.
fn integrate_planes(
    m: &[f32],
    grid: &PlaneGrid,
    lanes: &Lanes,
    planes: std::ops::Range<usize>,
    sum: &mut [f32],
) {
    // The gathers take 32-bit offsets.
    #[cfg(target_arch = "x86_64")]
    if m.len() < i32::MAX as usize
        && std::arch::is_x86_feature_detected!("avx2")
        && std::arch::is_x86_feature_detected!("fma")
    {
        // SAFETY: AVX2 and FMA are present (checked above); every lane's offset is clamped into the grid
        // (as in `sample_offsets`), so each gather reads inside `m`.
        unsafe { simd::integrate_planes(m, grid, lanes, planes, sum) };
        return;
    }
    integrate_planes_scalar(m, grid, lanes, planes, sum);
}

/// The cell's lower corner (offset in `m`) and the fractions within it of one lane at `plane`.
#[inline]
fn sample_offsets(grid: &PlaneGrid, plane: i32, pu: f32, pv: f32) -> (usize, f32, f32) {
    let (x, y) = (pu.max(0.0).min(grid.max_u), pv.max(0.0).min(grid.max_v));
    let (i, j) = ((x as i32).min(grid.cell_u), (y as i32).min(grid.cell_v));
    let o = plane as usize * grid.stride_dom as usize
        + i as usize * grid.stride_u as usize
        + j as usize * grid.stride_v as usize;
    (o, x - i as f32, y - j as f32)
}

fn integrate_planes_scalar(
    m: &[f32],
    grid: &PlaneGrid,
    lanes: &Lanes,
    planes: std::ops::Range<usize>,
    sum: &mut [f32],
) {
    let (su, sv) = (grid.su as usize, grid.sv as usize);
    for plane in planes {
        let (p, pf) = (plane as i32, plane as f32);
        for l in 0..sum.len() {
            if p < lanes.from[l] || p >= lanes.to[l] {
                continue;
            }
            let pu = lanes.pu0[l] + pf * lanes.du[l];
            let pv = lanes.pv0[l] + pf * lanes.dv[l];
            let (o, tx, ty) = sample_offsets(grid, p, pu, pv);
            let cell = &m[o..=o + su + sv];
            let near = cell[0] + (cell[su] - cell[0]) * tx;
            let far = cell[sv] + (cell[sv + su] - cell[sv]) * tx;
            sum[l] += near + (far - near) * ty;
        }
    }
}

#[cfg(target_arch = "x86_64")]
mod simd {
    use super::{LANES, Lanes, PlaneGrid};
    use std::arch::x86_64::*;

    /// `m[o]` and `m[o + 1]` of each lane, as two registers: where one in-plane axis is the grid's
    /// fastest, a corner and its neighbour are one 64-bit gather element (half the gathered
    /// elements of four separate gathers).
    ///
    /// SAFETY: every `o + 1` must lie inside the slice `base` points into.
    #[target_feature(enable = "avx2,fma")]
    unsafe fn pairs(base: *const f32, o: __m256i) -> (__m256, __m256) {
        let base = base.cast::<f64>();
        // SAFETY: as the caller promises; gathers need no alignment.
        let (low, high) = unsafe {
            (
                _mm256_i32gather_pd::<4>(base, _mm256_castsi256_si128(o)),
                _mm256_i32gather_pd::<4>(base, _mm256_extracti128_si256::<1>(o)),
            )
        };
        let (low, high) = (_mm256_castpd_ps(low), _mm256_castpd_ps(high));
        // [a0 b0 a1 b1 | a2 b2 a3 b3] and [a4 b4 ...] to [a0 .. a7] and [b0 .. b7].
        let firsts = _mm256_shuffle_ps::<0b10_00_10_00>(low, high);
        let seconds = _mm256_shuffle_ps::<0b11_01_11_01>(low, high);
        let order = |v: __m256| {
            _mm256_castpd_ps(_mm256_permute4x64_pd::<0b11_01_10_00>(_mm256_castps_pd(v)))
        };
        (order(firsts), order(seconds))
    }

    /// [`super::integrate_planes_scalar`] eight lanes at a time.
    #[target_feature(enable = "avx2,fma")]
    pub(super) unsafe fn integrate_planes(
        m: &[f32],
        grid: &PlaneGrid,
        lanes: &Lanes,
        planes: std::ops::Range<usize>,
        sum: &mut [f32],
    ) {
        let zero = _mm256_setzero_ps();
        let (max_u, max_v) = (_mm256_set1_ps(grid.max_u), _mm256_set1_ps(grid.max_v));
        let (cell_u, cell_v) = (
            _mm256_set1_epi32(grid.cell_u),
            _mm256_set1_epi32(grid.cell_v),
        );
        let (stride_u, stride_v) = (
            _mm256_set1_epi32(grid.stride_u),
            _mm256_set1_epi32(grid.stride_v),
        );
        let (su, sv) = (_mm256_set1_epi32(grid.su), _mm256_set1_epi32(grid.sv));
        let base = m.as_ptr();
        for plane in planes {
            let (p, pf) = (plane as i32, _mm256_set1_ps(plane as f32));
            let (pi, offset) = (_mm256_set1_epi32(p), _mm256_set1_epi32(p * grid.stride_dom));
            let next = _mm256_set1_epi32(p + 1);
            for l in (0..sum.len()).step_by(LANES) {
                // SAFETY (loads and stores): the lane arrays are padded to whole registers.
                let (pu0, du, pv0, dv, from, to, acc) = unsafe {
                    (
                        _mm256_loadu_ps(lanes.pu0.as_ptr().add(l)),
                        _mm256_loadu_ps(lanes.du.as_ptr().add(l)),
                        _mm256_loadu_ps(lanes.pv0.as_ptr().add(l)),
                        _mm256_loadu_ps(lanes.dv.as_ptr().add(l)),
                        _mm256_loadu_si256(lanes.from.as_ptr().add(l).cast()),
                        _mm256_loadu_si256(lanes.to.as_ptr().add(l).cast()),
                        _mm256_loadu_ps(sum.as_ptr().add(l)),
                    )
                };
                let pu = _mm256_fmadd_ps(pf, du, pu0);
                let pv = _mm256_fmadd_ps(pf, dv, pv0);
                let x = _mm256_min_ps(_mm256_max_ps(pu, zero), max_u);
                let y = _mm256_min_ps(_mm256_max_ps(pv, zero), max_v);
                let i = _mm256_min_epi32(_mm256_cvttps_epi32(x), cell_u);
                let j = _mm256_min_epi32(_mm256_cvttps_epi32(y), cell_v);
                let tx = _mm256_sub_ps(x, _mm256_cvtepi32_ps(i));
                let ty = _mm256_sub_ps(y, _mm256_cvtepi32_ps(j));
                let o = _mm256_add_epi32(
                    offset,
                    _mm256_add_epi32(
                        _mm256_mullo_epi32(i, stride_u),
                        _mm256_mullo_epi32(j, stride_v),
                    ),
                );
                // SAFETY: o, o + su, o + sv and o + su + sv lie inside the grid (clamped above).
                let (a, b, c, d) = unsafe {
                    if grid.sv == 1 {
                        let (a, c) = pairs(base, o);
                        let (b, d) = pairs(base, _mm256_add_epi32(o, su));
                        (a, b, c, d)
                    } else if grid.su == 1 {
                        let (a, b) = pairs(base, o);
                        let (c, d) = pairs(base, _mm256_add_epi32(o, sv));
                        (a, b, c, d)
                    } else {
                        (
                            _mm256_i32gather_ps::<4>(base, o),
                            _mm256_i32gather_ps::<4>(base, _mm256_add_epi32(o, su)),
                            _mm256_i32gather_ps::<4>(base, _mm256_add_epi32(o, sv)),
                            _mm256_i32gather_ps::<4>(
                                base,
                                _mm256_add_epi32(o, _mm256_add_epi32(su, sv)),
                            ),
                        )
                    }
                };
                let near = _mm256_fmadd_ps(_mm256_sub_ps(b, a), tx, a);
                let far = _mm256_fmadd_ps(_mm256_sub_ps(d, c), tx, c);
                let value = _mm256_fmadd_ps(_mm256_sub_ps(far, near), ty, near);
                // Lanes with from <= plane < to.
                let active =
                    _mm256_and_si256(_mm256_cmpgt_epi32(next, from), _mm256_cmpgt_epi32(to, pi));
                let add = _mm256_and_ps(_mm256_castsi256_ps(active), value);
                let total = _mm256_add_ps(acc, add);
                // SAFETY: as the loads.
                unsafe { _mm256_storeu_ps(sum.as_mut_ptr().add(l), total) };
            }
        }
    }
}

/// Exact path length through each voxel (Siddon's algorithm in Jacobs' incremental form), voxel
/// cells `[i - 0.5, i + 0.5]` in index space.
fn siddon(mu: &MuVolume, a: DVec3, d: DVec3, length: f64) -> f64 {
    let g = &mu.geometry;
    let (lo, hi) = voxel_box(g);
    let Some((t0, t1)) = clip(a, d, lo, hi, length) else {
        return 0.0;
    };
    let entry = a + d * (t0 + 1e-9 * (t1 - t0));
    let mut cell = [0usize; 3];
    let mut t_next = [f64::INFINITY; 3];
    let mut t_delta = [f64::INFINITY; 3];
    let mut step = [0isize; 3];
    for axis in 0..3 {
        let n = g.size[axis];
        let c = (entry[axis] + 0.5).floor().clamp(0.0, (n - 1) as f64);
        cell[axis] = c as usize;
        let v = d[axis];
        if v > 1e-12 {
            step[axis] = 1;
            t_delta[axis] = 1.0 / v;
            t_next[axis] = (c + 0.5 - a[axis]) / v;
        } else if v < -1e-12 {
            step[axis] = -1;
            t_delta[axis] = -1.0 / v;
            t_next[axis] = (c - 0.5 - a[axis]) / v;
        }
    }
    let [nx, ny, _] = g.size;
    let mut t = t0;
    let mut sum = 0.0;
    loop {
        let axis = if t_next[0] <= t_next[1] && t_next[0] <= t_next[2] {
            0
        } else if t_next[1] <= t_next[2] {
            1
        } else {
            2
        };
        let t_exit = t_next[axis].min(t1);
        sum += mu.mu[cell[0] + nx * (cell[1] + ny * cell[2])] as f64 * (t_exit - t);
        if t_next[axis] >= t1 {
            break;
        }
        t = t_exit;
        let c = cell[axis] as isize + step[axis];
        if c < 0 || c >= g.size[axis] as isize {
            break;
        }
        cell[axis] = c as usize;
        t_next[axis] += t_delta[axis];
    }
    sum
}

/// Display intensity of an optical length: `I = 1 - exp(-L)`, then `I^(1/gamma)`.
pub fn intensity(optical_length: f32, gamma: f64) -> f64 {
    (1.0 - (-(optical_length as f64)).exp())
        .clamp(0.0, 1.0)
        .powf(1.0 / gamma)
}

/// A surface rendering from the source onto the detector: per pixel, where the ray first meets
/// `surface` (mm from the source) and its headlight shading `|n . d|`, or `None`.
pub fn surface_rendering(
    frame: &BeamFrame,
    detector: &Detector,
    surface: &crate::skin::RayMesh,
) -> Vec<Option<(f64, f64)>> {
    let [w, h] = detector.pixels;
    (0..w * h)
        .into_par_iter()
        .map(|n| {
            let target = detector.pixel_lps(frame, n % w, n / w);
            let dir = (target - frame.source).normalize();
            surface
                .first_hit_normal(frame.source, dir)
                .map(|(t, normal)| (t, normal.dot(dir).abs()))
        })
        .collect()
}

/// A DRR's optical lengths as grey RGBA8 (the [`intensity`] of each, as 8-bit sRGB), top row
/// first.
pub fn grey_rgba(lengths: &[f32], gamma: f64) -> Vec<u8> {
    lengths
        .iter()
        .flat_map(|&l| {
            let v = (intensity(l, gamma) * 255.0).round() as u8;
            [v, v, v, 255]
        })
        .collect()
}

/// Image-level blending of a DRR with a surface rendering (both in [0, 1]): additive with weight
/// `w` (Eq 5.13), or weighted by the surface's depth (Eq 5.14-5.15) when `depth` gives
/// `(z_surface, z_min, z_max, w_d)`.
pub fn blend(drr: f64, surface: f64, w: f64, depth: Option<(f64, f64, f64, f64)>) -> f64 {
    let d_o = depth.map_or(1.0, |(z_s, z_min, z_max, w_d)| {
        (1.0 - (z_min - z_s) / (z_min - z_max) * w_d)
            .max(0.0)
            .sqrt()
    });
    (drr + w * d_o * surface).min(1.0)
}

/// Eq 5.16: mix two renderings by which surface is nearer; `w` goes to the nearer one.
pub fn blend_by_depth(near: (f64, f64), far: (f64, f64), w: f64) -> f64 {
    let ((i_a, d_a), (i_b, d_b)) = (near, far);
    if d_a <= d_b {
        w * i_a + (1.0 - w) * i_b
    } else {
        w * i_b + (1.0 - w) * i_a
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::beam::BeamPose;
    use glam::DVec2;
    use medxr_volume::{Modality, Rescale, Voxels};

    /// A water box (HU 0) of 160x120x80 mm in 1 mm voxels inside air, its faces on voxel edges so
    /// its analytic extent is exact for both integrators.
    fn box_phantom() -> (Volume, DVec3, DVec3) {
        let size = [200, 160, 120];
        let spacing = DVec3::splat(1.0);
        let origin = DVec3::new(-99.5, -79.5, -59.5);
        let g = Geometry::axis_aligned(size, spacing, origin).unwrap();
        let lo = [20, 20, 20];
        let hi = [180, 140, 100];
        let voxels = (0..g.voxel_count())
            .map(|n| {
                let p = [n % 200, (n / 200) % 160, n / (200 * 160)];
                let inside = (0..3).all(|a| p[a] >= lo[a] && p[a] < hi[a]);
                if inside { 0i16 } else { -1000 }
            })
            .collect();
        let v = Volume::new(
            g.clone(),
            Voxels::I16(voxels),
            Rescale::IDENTITY,
            Modality::Ct,
            "box",
        )
        .unwrap();
        let edge =
            |i: [usize; 3]| g.index_to_lps(DVec3::new(i[0] as f64, i[1] as f64, i[2] as f64) - 0.5);
        (v, edge(lo), edge(hi))
    }

    /// The ray's length inside the box [lo, hi], and how near it comes to two faces at once: where
    /// the trilinear ramps of two faces (each half a voxel either side) overlap, the interpolated
    /// box is no longer the box, so the sampled integral is only compared away from there.
    fn slab_length(source: DVec3, target: DVec3, lo: DVec3, hi: DVec3) -> (f64, f64) {
        let d = target - source;
        let inside = |lo: DVec3, hi: DVec3| {
            let (mut t0, mut t1) = (0.0f64, 1.0f64);
            for a in 0..3 {
                let (ta, tb) = ((lo[a] - source[a]) / d[a], (hi[a] - source[a]) / d[a]);
                t0 = t0.max(ta.min(tb));
                t1 = t1.min(ta.max(tb));
            }
            (t0, t1)
        };
        let (t0, t1) = inside(lo, hi);
        if t1 <= t0 {
            return (0.0, 0.0);
        }
        let (r0, r1) = inside(lo - 0.5, hi + 0.5);
        let mut margin = f64::INFINITY;
        let steps = ((r1 - r0) * d.length() / 0.25).ceil() as usize;
        for s in 0..=steps {
            let p = source + d * (r0 + (r1 - r0) * s as f64 / steps as f64);
            let mut f: Vec<f64> = (0..3)
                .map(|a| (p[a] - lo[a]).abs().min((hi[a] - p[a]).abs()))
                .collect();
            f.sort_by(f64::total_cmp);
            margin = margin.min(f[1]);
        }
        ((t1 - t0) * d.length(), margin)
    }

    #[test]
    fn a_water_box_gives_mu_times_the_analytic_path_length() {
        let (ct, lo, hi) = box_phantom();
        let mu = MuVolume::new(&ct, &Attenuation::default(), None).unwrap();
        let detector = Detector {
            sid: 1500.0,
            size_mm: [300.0, 240.0],
            pixels: [64, 48],
        };
        let mut worst: f64 = 0.0;
        for gantry in [0.0, 35.0, 90.0] {
            let pose = BeamPose::head_first_supine(gantry, 10.0, 0.0, DVec3::new(1.0, -2.0, 3.0));
            let frame = pose.frame();
            let sampled = optical_length(&mu, &frame, &detector, Integrator::Sampled).unwrap();
            let exact = optical_length(&mu, &frame, &detector, Integrator::Siddon).unwrap();
            let mut checked = 0;
            for row in 0..48 {
                for column in 0..64 {
                    let target = detector.pixel_lps(&frame, column, row);
                    let (length, margin) = slab_length(frame.source, target, lo, hi);
                    let expected = MU_WATER * length;
                    let n = row * 64 + column;
                    if length == 0.0 {
                        assert_eq!(exact[n], 0.0);
                        continue;
                    }
                    // Siddon is exact wherever the ray goes; samples where no two ramps overlap.
                    assert!(
                        (exact[n] as f64 - expected).abs() <= 1e-4 * expected.max(1e-3),
                        "siddon at gantry {gantry} ({column},{row}): {} vs {expected}",
                        exact[n]
                    );
                    if margin > 0.75 && length > 20.0 {
                        let e = (sampled[n] as f64 - expected).abs() / expected;
                        worst = worst.max(e);
                        assert!(
                            e < 0.005,
                            "sampled at gantry {gantry} ({column},{row}): {e}"
                        );
                        checked += 1;
                    }
                }
            }
            assert!(checked > 200, "{checked} pixels checked at gantry {gantry}");
        }
        eprintln!("worst sampled error {:.3} %", 100.0 * worst);
    }

    #[test]
    fn the_simd_and_scalar_integrators_agree() {
        // A pseudo-random attenuation grid and rays starting, ending and wandering past its edges.
        let size = [37usize, 23, 19];
        let mut state = 12345u32;
        let mut next = || {
            state = state.wrapping_mul(1664525).wrapping_add(1013904223);
            (state >> 8) as f32 / (1u32 << 24) as f32
        };
        let m: Vec<f32> = (0..size.iter().product::<usize>())
            .map(|_| 0.05 * next())
            .collect();
        let rays = 21usize;
        let padded = rays.div_ceil(LANES) * LANES;
        let mut lanes = Lanes {
            pu0: (0..padded).map(|_| 22.0 * next() - 2.0).collect(),
            pv0: (0..padded).map(|_| 40.0 * next() - 2.0).collect(),
            du: (0..padded).map(|_| 0.4 * next() - 0.2).collect(),
            dv: (0..padded).map(|_| 0.6 * next() - 0.3).collect(),
            from: (0..padded).map(|l| (l % 5) as i32).collect(),
            to: (0..padded).map(|l| 23 - (l % 7) as i32).collect(),
        };
        for l in rays..padded {
            (lanes.from[l], lanes.to[l]) = (i32::MAX, 0);
        }
        // Planes across each axis: the fastest axis in the plane second (pairs), first (pairs),
        // or not in the plane (four gathers).
        for dom in [1, 2, 0] {
            let grid = PlaneGrid::new(size, dom);
            let planes = 0..size[dom];
            let (mut fast, mut plain) = (vec![0f32; padded], vec![0f32; padded]);
            integrate_planes(&m, &grid, &lanes, planes.clone(), &mut fast);
            integrate_planes_scalar(&m, &grid, &lanes, planes, &mut plain);
            for l in 0..padded {
                assert!(
                    (fast[l] - plain[l]).abs() <= 1e-6 * plain[l].max(1.0),
                    "planes across {dom}, lane {l}: {} vs {}",
                    fast[l],
                    plain[l]
                );
            }
            assert!(plain[..rays].iter().all(|s| *s > 0.0));
            assert!(plain[rays..].iter().all(|s| *s == 0.0));
        }
    }

    #[test]
    fn tissue_weights_and_beam_hardening_scale_the_attenuation() {
        let a = Attenuation::default();
        assert_eq!(a.mu(-1024.0), 0.0);
        assert!((a.mu(0.0) - 0.02).abs() < 1e-12);
        assert!((a.mu(1000.0) - 0.04).abs() < 1e-12);
        let bone_heavy = Attenuation {
            weights: [1.0, 1.0, 1.0, 3.0],
            ..a
        };
        assert!((bone_heavy.mu(1000.0) - 0.12).abs() < 1e-12);
        // Half-way between soft tissue (40) and bone (1000) the weight is half-way too: 2.
        assert!((bone_heavy.mu(520.0) - 0.02 * 1.52 * 2.0).abs() < 1e-12);
        let (ct, _, _) = box_phantom();
        let mask: Vec<bool> = (0..ct.geometry.voxel_count()).map(|n| n % 2 == 0).collect();
        let h = BeamHardening {
            weight: 2.0,
            low_energy_share: 0.5,
            mask,
        };
        assert_eq!(h.factor(), 1.5);
        let mu = MuVolume::new(&ct, &a, Some(&h)).unwrap();
        let centre = ct.geometry.linear_index(100, 80, 60);
        assert!((mu.mu[centre] - 0.03).abs() < 1e-7 && (mu.mu[centre + 1] - 0.02).abs() < 1e-7);
        let bad = BeamHardening {
            weight: 2.5,
            ..h.clone()
        };
        assert!(
            MuVolume::new(&ct, &a, Some(&bad))
                .err()
                .unwrap()
                .to_string()
                .contains("[0, 2]")
        );
    }

    #[test]
    fn the_detector_grid_puts_the_beam_axis_at_its_centre() {
        let frame = BeamPose::head_first_supine(0.0, 0.0, 0.0, DVec3::ZERO).frame();
        let det = Detector {
            sid: 1500.0,
            size_mm: [400.0, 300.0],
            pixels: [4, 3],
        };
        let g = det.geometry(&frame);
        // Anterior beam: image right is the patient's left, top is superior; detector behind.
        let first = det.pixel_lps(&frame, 0, 0);
        assert!((first - DVec3::new(-150.0, 500.0, 100.0)).length() < 1e-9);
        assert!(
            (g.index_to_lps(DVec3::new(1.5, 1.0, 0.0)) - DVec3::new(0.0, 500.0, 0.0)).length()
                < 1e-9
        );
        assert_eq!(
            frame.project_to_isocenter_plane(det.pixel_lps(&frame, 3, 2)),
            Some(DVec2::new(100.0, -100.0 / 1.5))
        );
        assert!(
            Detector {
                pixels: [0, 3],
                ..det
            }
            .validate()
            .unwrap_err()
            .to_string()
            .contains("0x3")
        );
    }

    #[test]
    fn a_surface_rendering_sees_a_sphere_from_the_source() {
        // A 30 mm sphere at the isocentre, seen from 1000 mm: its disc on a 1500 mm detector has
        // a radius of about 45 mm; the centre faces the source squarely and is nearest.
        let mut sphere = medxr_mesh::Mesh::default();
        let (rings, segments) = (32, 64);
        for r in 0..=rings {
            let theta = std::f64::consts::PI * r as f64 / rings as f64;
            for s in 0..segments {
                let phi = std::f64::consts::TAU * s as f64 / segments as f64;
                let p = DVec3::new(
                    theta.sin() * phi.cos(),
                    theta.sin() * phi.sin(),
                    theta.cos(),
                ) * 30.0;
                sphere.positions.push([p.x as f32, p.y as f32, p.z as f32]);
            }
        }
        for r in 0..rings as u32 {
            for s in 0..segments as u32 {
                let (a, b) = (
                    r * segments as u32 + s,
                    r * segments as u32 + (s + 1) % segments as u32,
                );
                let (c, d) = (a + segments as u32, b + segments as u32);
                sphere.triangles.push([a, c, b]);
                sphere.triangles.push([b, c, d]);
            }
        }
        let surface = crate::skin::RayMesh::new(&sphere);
        let frame = BeamPose::head_first_supine(0.0, 0.0, 0.0, DVec3::ZERO).frame();
        let det = Detector {
            sid: 1500.0,
            size_mm: [200.0, 200.0],
            pixels: [101, 101],
        };
        let view = surface_rendering(&frame, &det, &surface);
        let (t, shade) = view[50 * 101 + 50].unwrap();
        assert!((t - 970.0).abs() < 0.5 && shade > 0.99, "{t} {shade}");
        assert!(view[50 * 101 + 5].is_none(), "outside the disc");
        let disc = view.iter().filter(|v| v.is_some()).count() as f64;
        let expected = std::f64::consts::PI * (45.0f64 / (200.0 / 101.0)).powi(2);
        assert!((disc / expected - 1.0).abs() < 0.05, "{disc} vs {expected}");
    }

    #[test]
    fn blending_follows_eq_5_13_to_5_16() {
        assert_eq!(blend(0.5, 0.4, 0.5, None), 0.7);
        assert_eq!(blend(0.9, 0.4, 1.0, None), 1.0);
        // At the far end of the box with w_d = 1 the surface fades out entirely.
        assert_eq!(blend(0.2, 0.5, 1.0, Some((10.0, 0.0, 10.0, 1.0))), 0.2);
        assert!(
            (blend(0.2, 0.5, 1.0, Some((2.5, 0.0, 10.0, 1.0))) - (0.2 + 0.5 * 0.75f64.sqrt()))
                .abs()
                < 1e-12
        );
        assert_eq!(blend_by_depth((1.0, 5.0), (0.0, 9.0), 0.8), 0.8);
        assert!((blend_by_depth((1.0, 9.0), (0.0, 5.0), 0.8) - 0.2).abs() < 1e-12);
    }
}
