//! Structure-set ROIs of any shape as masks and closed surfaces.
//!
//! Each closed planar contour stands for a slab one contour spacing thick, centred on its plane
//! (as planning systems and dicompyler-core count volume). Within a plane the even-odd rule over
//! all of the plane's contours decides what is inside, so several contours in one plane are
//! islands, contours inside contours are holes, and keyhole contours need no special case.
//! Branching and merging between planes need no correspondence either: the surface is the 0.5
//! isosurface of a stack of sub-pixel coverage rasters (one per contour plane, exact along rows,
//! supersampled across them), so whatever the contours do from plane to plane the surface is
//! closed and encloses the slab-stack volume. Contour planes need not lie on any image's slices,
//! nor be axial.

use glam::{DMat3, DVec2, DVec3};
use medxr_mesh::Mesh;
use medxr_volume::rt::StructureSet;
use medxr_volume::rt::{ContourKind, Roi};
use medxr_volume::{Geometry, Modality, Rescale, Volume, Voxels};
use rayon::prelude::*;
use std::sync::{Arc, OnceLock};

/// Why an ROI gives no structure at all (per-contour problems are [`ContourIssue`]s instead).
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum StructureError {
    #[error("ROI {roi:?} has no contours")]
    Empty { roi: String },
    #[error("ROI {roi:?} has no usable closed planar contours")]
    NoContours { roi: String },
    #[error("ROI {roi:?} has contours in one plane only, so no spacing to give it a thickness")]
    OnePlane { roi: String },
    #[error(
        "ROI {roi:?}: its contour planes span {steps} steps of {thickness} mm (at most {MAX_STEPS})"
    )]
    TooManySteps {
        roi: String,
        steps: f64,
        thickness: f64,
    },
}

medxr_volume::error_messages!(StructureError);

/// A contour that was skipped or repaired; the rest of the ROI still works.
#[derive(Clone, Debug, PartialEq)]
pub struct ContourIssue {
    /// Index of the contour in the ROI's contour sequence.
    pub contour: usize,
    pub problem: String,
}

impl std::fmt::Display for ContourIssue {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "contour {}: {}", self.contour + 1, self.problem)
    }
}

/// The contours in one plane, in the structure's in-plane (u, v) millimetres.
#[derive(Clone, Debug, PartialEq)]
pub struct Plane {
    /// Position along the normal (mm).
    pub offset: f64,
    /// Which slab of the regular stack the plane stands for (0 for the first).
    pub step: usize,
    pub rings: Vec<Vec<DVec2>>,
}

/// An ROI's closed contours grouped into parallel planes.
#[derive(Clone, Debug, PartialEq)]
pub struct PlanarStructure {
    pub name: String,
    pub color: [u8; 3],
    /// In-plane axes and the planes' normal, a right-handed orthonormal frame in LPS.
    pub u: DVec3,
    pub v: DVec3,
    pub normal: DVec3,
    /// The smallest distance between neighbouring planes: the slab each plane stands for.
    pub thickness: f64,
    /// Sorted along the normal.
    pub planes: Vec<Plane>,
    pub issues: Vec<ContourIssue>,
}

/// How far (mm) a contour's points may stray from its plane.
const PLANARITY_MM: f64 = 0.05;
/// Contours whose offsets differ by less than this (mm) share a plane.
const SAME_PLANE_MM: f64 = 0.05;
/// Sub-rows per raster row for the coverage across rows.
const SUB_ROWS: usize = 8;
/// The coverage stack's limit, so a huge ROI gets coarser pixels rather than exhausting memory.
const MAX_RASTER_VOXELS: f64 = 64e6;
/// How far (mm) from the origin a contour point may be: a patient is within a few metres.
const MAX_COORDINATE_MM: f64 = 1e5;
/// The most contour spacings an ROI may span (4 m of 1 mm slices).
pub const MAX_STEPS: f64 = 4096.0;

fn newell(points: &[DVec3]) -> DVec3 {
    (0..points.len())
        .map(|i| points[i].cross(points[(i + 1) % points.len()]))
        .sum()
}

/// Whether segments ab and cd cross at a point inside both (touching and overlapping collinear
/// segments, as keyhole contours have, do not count).
fn segments_cross(a: DVec2, b: DVec2, c: DVec2, d: DVec2) -> bool {
    let side = |p: DVec2, q: DVec2, r: DVec2| (q - p).perp_dot(r - p);
    let (d1, d2) = (side(a, b, c), side(a, b, d));
    let (d3, d4) = (side(c, d, a), side(c, d, b));
    d1 * d2 < 0.0 && d3 * d4 < 0.0
}

fn crosses_itself(ring: &[DVec2]) -> bool {
    let n = ring.len();
    let edge = |i: usize| (ring[i], ring[(i + 1) % n]);
    let boxes: Vec<(DVec2, DVec2)> = (0..n)
        .map(|i| {
            let (a, b) = edge(i);
            (a.min(b), a.max(b))
        })
        .collect();
    (0..n).any(|i| {
        (i + 2..n).any(|j| {
            if i == 0 && j == n - 1 {
                return false; // neighbours through the closing edge
            }
            let (lo, hi) = (boxes[i].0.max(boxes[j].0), boxes[i].1.min(boxes[j].1));
            if lo.x > hi.x || lo.y > hi.y {
                return false;
            }
            let ((a, b), (c, d)) = (edge(i), edge(j));
            segments_cross(a, b, c, d)
        })
    })
}

/// Twice the signed area of a ring (counter-clockwise positive).
fn signed_area(ring: &[DVec2]) -> f64 {
    (0..ring.len())
        .map(|i| ring[i].perp_dot(ring[(i + 1) % ring.len()]))
        .sum::<f64>()
        / 2.0
}

fn inside_ring(ring: &[DVec2], p: DVec2) -> bool {
    let mut inside = false;
    let mut j = ring.len() - 1;
    for i in 0..ring.len() {
        let (a, b) = (ring[i], ring[j]);
        if (a.y > p.y) != (b.y > p.y) && p.x < (b.x - a.x) * (p.y - a.y) / (b.y - a.y) + a.x {
            inside = !inside;
        }
        j = i;
    }
    inside
}

/// The indices in `0..count` inside the even-odd spans of sorted line `crossings` (the inside
/// is between crossings 0 and 1, 2 and 3, ...): the lattice points along a line that the
/// crossings were measured in units of.
pub(crate) fn inside_indices(crossings: &[f64], count: usize) -> impl Iterator<Item = usize> + '_ {
    crossings.chunks_exact(2).flat_map(move |span| {
        let first = span[0].ceil().max(0.0);
        // One past the last index inside, never before the first (an empty span).
        let end = (span[1].floor() + 1.0).min(count as f64).max(first);
        first as usize..end as usize
    })
}

impl Plane {
    /// Area (mm²) inside by the even-odd rule: each ring's area, negative for rings nested in an
    /// odd number of others (holes).
    pub fn area(&self) -> f64 {
        self.rings
            .iter()
            .enumerate()
            .map(|(k, ring)| {
                let depth = self
                    .rings
                    .iter()
                    .enumerate()
                    .filter(|&(m, other)| m != k && inside_ring(other, ring[0]))
                    .count();
                let a = signed_area(ring).abs();
                if depth % 2 == 0 { a } else { -a }
            })
            .sum()
    }

    /// Where the in-plane line `s + t·d` crosses the plane's edges, as sorted parameters t in
    /// `out`: by the even-odd rule the inside is between crossings 0 and 1, 2 and 3, and so on.
    /// An edge counts half-open across the line, so a vertex on the line is crossed once.
    pub(crate) fn line_crossings(&self, s: DVec2, d: DVec2, out: &mut Vec<f64>) {
        out.clear();
        let normal = d.perp();
        for ring in &self.rings {
            let mut j = ring.len() - 1;
            for i in 0..ring.len() {
                let (a, b) = (ring[j], ring[i]);
                let (ha, hb) = ((a - s).dot(normal), (b - s).dot(normal));
                if (ha > 0.0) != (hb > 0.0) {
                    let x = a + (b - a) * (ha / (ha - hb));
                    out.push((x - s).dot(d) / d.length_squared());
                }
                j = i;
            }
        }
        out.sort_by(f64::total_cmp);
    }

    /// Whether the in-plane point is inside (even-odd over all rings).
    pub fn contains(&self, p: DVec2) -> bool {
        self.rings.iter().filter(|r| inside_ring(r, p)).count() % 2 == 1
    }

    pub(crate) fn bounds(&self) -> (DVec2, DVec2) {
        self.rings
            .iter()
            .flatten()
            .fold((DVec2::INFINITY, DVec2::NEG_INFINITY), |(lo, hi), p| {
                (lo.min(*p), hi.max(*p))
            })
    }
}

impl PlanarStructure {
    /// Group an ROI's closed planar contours into planes, skipping (and reporting) contours that
    /// are open, points, too short, off their plane or not parallel to the rest.
    pub fn from_roi(roi: &Roi) -> Result<Self, StructureError> {
        if roi.contours.is_empty() {
            return Err(StructureError::Empty {
                roi: roi.name.clone(),
            });
        }
        let mut issues = Vec::new();
        let mut rings3: Vec<(usize, Vec<DVec3>)> = Vec::new();
        for (index, contour) in roi.contours.iter().enumerate() {
            let mut issue = |problem: String| {
                issues.push(ContourIssue {
                    contour: index,
                    problem,
                })
            };
            match contour.kind {
                ContourKind::ClosedPlanar => {}
                ContourKind::OpenPlanar => {
                    issue("an open contour (not an outline): skipped".into());
                    continue;
                }
                ContourKind::Point => {
                    issue("a point, not an outline: skipped".into());
                    continue;
                }
                ContourKind::Other => {
                    issue("of an unknown geometric type: skipped".into());
                    continue;
                }
            }
            let mut ring: Vec<DVec3> = Vec::with_capacity(contour.points.len());
            let mut repeated = 0;
            if contour
                .points
                .iter()
                .any(|p| !p.is_finite() || p.abs().max_element() > MAX_COORDINATE_MM)
            {
                issue(format!(
                    "has points that are not numbers or beyond {} m: skipped",
                    MAX_COORDINATE_MM / 1000.0
                ));
                continue;
            }
            for &p in &contour.points {
                if ring.last().is_some_and(|q: &DVec3| q.distance(p) <= 1e-6) {
                    repeated += 1;
                } else {
                    ring.push(p);
                }
            }
            if ring.len() > 1 && ring[0].distance(ring[ring.len() - 1]) <= 1e-6 {
                ring.pop(); // an explicit closing point is allowed
            }
            if ring.len() < 3 {
                issue(format!(
                    "{} distinct point{}, not an outline: skipped",
                    ring.len(),
                    if ring.len() == 1 { "" } else { "s" }
                ));
                continue;
            }
            if repeated > 0 {
                issue(format!("{repeated} repeated points dropped"));
            }
            rings3.push((index, ring));
        }
        let no_contours = || StructureError::NoContours {
            roi: roi.name.clone(),
        };
        // The normal of the largest contour; the sign so its largest component is positive.
        let mut normal = rings3
            .iter()
            .map(|(_, r)| newell(r))
            .max_by(|a, b| a.length_squared().total_cmp(&b.length_squared()))
            .ok_or_else(no_contours)?;
        if normal.length() < 1e-9 {
            return Err(no_contours());
        }
        normal = normal.normalize();
        let largest = normal.abs().max_element();
        if normal.to_array().iter().any(|c| *c == -largest) {
            normal = -normal;
        }
        let reference = if normal.x.abs() < 0.9 {
            DVec3::X
        } else {
            DVec3::Y
        };
        let u = (reference - normal * reference.dot(normal)).normalize();
        let v = normal.cross(u);
        let mut flat: Vec<(usize, f64, Vec<DVec2>)> = Vec::new();
        for (index, ring) in rings3 {
            let own = newell(&ring);
            let issue = |problem: String| ContourIssue {
                contour: index,
                problem,
            };
            if own.length() < 1e-9 {
                issues.push(issue("encloses no area: skipped".into()));
                continue;
            }
            if own.normalize().cross(normal).length() > 1e-3 {
                issues.push(issue(
                    "is not parallel to the ROI's other contours: skipped".into(),
                ));
                continue;
            }
            let offsets: Vec<f64> = ring.iter().map(|p| p.dot(normal)).collect();
            let (lo, hi) = offsets
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), o| {
                    (a.min(*o), b.max(*o))
                });
            if hi - lo > 2.0 * PLANARITY_MM {
                issues.push(issue(format!(
                    "is not planar ({:.2} mm between its nearest and farthest points along the normal): skipped",
                    hi - lo
                )));
                continue;
            }
            let points: Vec<DVec2> = ring
                .iter()
                .map(|p| DVec2::new(p.dot(u), p.dot(v)))
                .collect();
            if crosses_itself(&points) {
                issues.push(issue("crosses itself; filled by the even-odd rule".into()));
            }
            flat.push((index, (lo + hi) / 2.0, points));
        }
        if flat.is_empty() {
            return Err(no_contours());
        }
        flat.sort_by(|a, b| a.1.total_cmp(&b.1));
        let mut planes: Vec<Plane> = Vec::new();
        for (_, offset, ring) in flat {
            match planes.last_mut() {
                Some(plane) if offset - plane.offset < SAME_PLANE_MM => plane.rings.push(ring),
                _ => planes.push(Plane {
                    offset,
                    step: 0,
                    rings: vec![ring],
                }),
            }
        }
        if planes.len() < 2 {
            return Err(StructureError::OnePlane {
                roi: roi.name.clone(),
            });
        }
        let thickness = planes
            .windows(2)
            .map(|w| w[1].offset - w[0].offset)
            .fold(f64::INFINITY, f64::min);
        let first = planes[0].offset;
        let steps = (planes[planes.len() - 1].offset - first) / thickness;
        if !(steps <= MAX_STEPS) {
            return Err(StructureError::TooManySteps {
                roi: roi.name.clone(),
                steps: steps.round(),
                thickness,
            });
        }
        let mut irregular = 0;
        for plane in &mut planes {
            let step = (plane.offset - first) / thickness;
            plane.step = step.round() as usize;
            if (step - step.round()).abs() * thickness > SAME_PLANE_MM {
                irregular += 1;
            }
        }
        if irregular > 0 {
            issues.push(ContourIssue {
                contour: 0,
                problem: format!(
                    "{irregular} planes are off the regular {thickness:.2} mm step; each stands for the nearest step"
                ),
            });
        }
        issues.sort_by_key(|i| i.contour);
        Ok(Self {
            name: roi.name.clone(),
            color: roi.color,
            u,
            v,
            normal,
            thickness,
            planes,
            issues,
        })
    }

    /// Volume (mm³) of the slab stack: each plane's even-odd area times the thickness.
    pub fn stack_volume(&self) -> f64 {
        self.planes.iter().map(Plane::area).sum::<f64>() * self.thickness
    }

    /// LPS point of in-plane coordinates at an offset along the normal.
    pub fn to_lps(&self, p: DVec2, offset: f64) -> DVec3 {
        self.u * p.x + self.v * p.y + self.normal * offset
    }

    /// The plane whose slab holds `offset` (mm along the normal), if any.
    pub fn plane_at(&self, offset: f64) -> Option<&Plane> {
        let step = (offset - self.planes[0].offset) / self.thickness;
        if step < -0.5 {
            return None;
        }
        let step = step.round() as usize;
        self.planes
            .binary_search_by_key(&step, |p| p.step)
            .ok()
            .map(|i| &self.planes[i])
    }

    fn bounds(&self) -> (DVec2, DVec2) {
        self.planes.iter().map(Plane::bounds).fold(
            (DVec2::INFINITY, DVec2::NEG_INFINITY),
            |(lo, hi), (a, b)| (lo.min(a), hi.max(b)),
        )
    }

    /// A raster pixel fine enough for the ROI's size: an eightieth of the typical plane's width,
    /// between 0.1 and 1 mm, coarser only where the raster would not fit in memory. (Where the
    /// outline changes between planes the surface rounds the step by about a pixel, so small
    /// ROIs need fine pixels to keep their volume within 1 % of the stack's.)
    pub fn default_pixel_mm(&self) -> f64 {
        let mean_area =
            self.planes.iter().map(Plane::area).sum::<f64>().max(0.0) / self.planes.len() as f64;
        let (lo, hi) = self.bounds();
        let extent = hi - lo;
        let steps = (self.planes.last().map_or(0, |p| p.step) + 3) as f64;
        let fit = (extent.x * extent.y * steps / MAX_RASTER_VOXELS).sqrt();
        (mean_area.sqrt() / 80.0).clamp(0.1, 1.0).max(fit)
    }

    /// The coverage stack: per contour plane, the fraction (0..255) of each `pixel_mm` pixel
    /// inside, on a grid in the structure's frame with one empty pixel and one empty plane all
    /// around (so its 127.5 isosurface is closed).
    pub fn coverage(&self, pixel_mm: f64) -> Volume {
        let (lo, hi) = self.bounds();
        let origin = lo - DVec2::splat(pixel_mm);
        let nx = ((hi.x - lo.x) / pixel_mm).ceil() as usize + 3;
        let ny = ((hi.y - lo.y) / pixel_mm).ceil() as usize + 3;
        let nz = self.planes.last().map_or(0, |p| p.step) + 3;
        let mut values = vec![0u8; nx * ny * nz];
        let layer = nx * ny;
        let slots: Vec<(usize, &mut [u8])> = values.chunks_mut(layer).enumerate().collect();
        slots.into_par_iter().for_each(|(k, out)| {
            let Some(plane) = k
                .checked_sub(1)
                .and_then(|step| self.planes.iter().find(|p| p.step == step))
            else {
                return;
            };
            let mut xs = Vec::new();
            let mut row = vec![0f32; nx];
            for j in 0..ny {
                row.fill(0.0);
                let centre = origin.y + j as f64 * pixel_mm;
                for q in 0..SUB_ROWS {
                    let y = centre + ((q as f64 + 0.5) / SUB_ROWS as f64 - 0.5) * pixel_mm;
                    plane.line_crossings(DVec2::new(0.0, y), DVec2::X, &mut xs);
                    for span in xs.chunks_exact(2) {
                        // Pixel i covers [i, i + 1) in these units.
                        let a = (span[0] - origin.x) / pixel_mm + 0.5;
                        let b = (span[1] - origin.x) / pixel_mm + 0.5;
                        for (i, cell) in row
                            .iter_mut()
                            .enumerate()
                            .take(b.floor() as usize + 1)
                            .skip(a.floor() as usize)
                        {
                            let overlap = b.min(i as f64 + 1.0) - a.max(i as f64);
                            *cell += (overlap.max(0.0) / SUB_ROWS as f64) as f32;
                        }
                    }
                }
                for (o, c) in out[j * nx..][..nx].iter_mut().zip(&row) {
                    *o = (c.clamp(0.0, 1.0) * 255.0).round() as u8;
                }
            }
        });
        // Where a plane has no neighbour (the ends, gaps), an empty layer would let the surface
        // close at the isovalue's crossing, which for a pixel of coverage c is (c - ½)/c of a
        // step out: the outline's pixels would round the rim inwards. min(c, 1 - c) there puts
        // every crossing half a step out (a flat cap on a vertical wall, as the slab model has)
        // and stays below the isovalue, so the stack is still closed.
        let occupied: Vec<bool> = (0..nz)
            .map(|k| {
                k.checked_sub(1)
                    .is_some_and(|step| self.planes.iter().any(|p| p.step == step))
            })
            .collect();
        for k in 0..nz {
            if occupied[k] {
                continue;
            }
            for neighbour in [k.wrapping_sub(1), k + 1] {
                if neighbour >= nz || !occupied[neighbour] {
                    continue;
                }
                let (below, above) = values.split_at_mut(k.max(neighbour) * layer);
                let (target, source) = if neighbour < k {
                    (&mut above[..layer], &below[neighbour * layer..][..layer])
                } else {
                    (&mut below[k * layer..][..layer], &above[..layer])
                };
                for (t, &c) in target.iter_mut().zip(source) {
                    *t = (*t).max(c.min(255 - c));
                }
            }
        }
        let geometry = Geometry::new(
            [nx, ny, nz],
            DVec3::new(pixel_mm, pixel_mm, self.thickness),
            self.to_lps(origin, self.planes[0].offset - self.thickness),
            DMat3::from_cols(self.u, self.v, self.normal),
        )
        .expect("a positive pixel and thickness, an orthonormal frame");
        Volume::new(
            geometry,
            Voxels::U8(values),
            Rescale::IDENTITY,
            Modality::Other,
            format!("coverage of ROI {:?}", self.name),
        )
        .expect("one value per voxel")
    }

    /// The closed surface around the slab stack (triangles facing out, LPS mm).
    pub fn surface(&self, pixel_mm: f64) -> Mesh {
        medxr_mesh::marching_cubes::isosurface(&self.coverage(pixel_mm), 127.5)
    }

    /// The ROI on `geometry`'s grid: 1 where a voxel centre is inside its contour plane's slab
    /// and inside that plane's contours (even-odd), 0 elsewhere.
    pub fn mask_on(&self, geometry: &Geometry) -> Vec<u8> {
        let [nx, ny, _] = geometry.size;
        let mut mask = vec![0u8; geometry.voxel_count()];
        let step_i = geometry.index_to_lps(DVec3::X) - geometry.index_to_lps(DVec3::ZERO);
        // Rows along i stay in one plane when i is perpendicular to the normal: one scanline per
        // row. Otherwise each voxel is tested on its own.
        let in_plane_rows = step_i.dot(self.normal).abs() < 1e-9 * step_i.length();
        let along = DVec2::new(step_i.dot(self.u), step_i.dot(self.v));
        mask.par_chunks_mut(nx).enumerate().for_each(|(r, row)| {
            let (j, k) = (r % ny, r / ny);
            let start = geometry.index_to_lps(DVec3::new(0.0, j as f64, k as f64));
            if in_plane_rows {
                let Some(plane) = self.plane_at(start.dot(self.normal)) else {
                    return;
                };
                let s = DVec2::new(start.dot(self.u), start.dot(self.v));
                let mut hits = Vec::new();
                plane.line_crossings(s, along, &mut hits);
                for i in inside_indices(&hits, nx) {
                    row[i] = 1;
                }
            } else {
                for (i, cell) in row.iter_mut().enumerate() {
                    let p = start + step_i * i as f64;
                    if let Some(plane) = self.plane_at(p.dot(self.normal)) {
                        *cell = plane.contains(DVec2::new(p.dot(self.u), p.dot(self.v))) as u8;
                    }
                }
            }
        });
        mask
    }
}

/// One ROI's structure and closed surface, built once and shared.
pub type BuiltRoi = (Arc<PlanarStructure>, Arc<Mesh>);

/// A structure set whose ROIs are turned into structures and closed surfaces on first use and
/// kept, so the parts of an app that want the same ROI build it once (the viewer's skin and its
/// structure display both take the body outline); a caller asking while another builds that ROI
/// waits for it.
#[derive(Clone, Debug)]
pub struct SharedStructures {
    pub set: Arc<StructureSet>,
    built: Arc<[OnceLock<Result<BuiltRoi, StructureError>>]>,
}

impl SharedStructures {
    pub fn new(set: StructureSet) -> Self {
        let built = set.rois.iter().map(|_| OnceLock::new()).collect();
        Self {
            set: Arc::new(set),
            built,
        }
    }

    /// The structure and surface of the ROI at `index` in the set (panics past the last ROI).
    pub fn roi(&self, index: usize) -> Result<BuiltRoi, StructureError> {
        self.built[index]
            .get_or_init(|| {
                let structure = PlanarStructure::from_roi(&self.set.rois[index])?;
                let mesh = structure.surface(structure.default_pixel_mm());
                Ok((Arc::new(structure), Arc::new(mesh)))
            })
            .clone()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use medxr_mesh::measure::{enclosed_volume, topology};
    use medxr_volume::rt::Contour;

    fn circle(centre: DVec2, z: f64, r: f64, n: usize, clockwise: bool) -> Contour {
        let mut points: Vec<DVec3> = (0..n)
            .map(|k| {
                let a = std::f64::consts::TAU * k as f64 / n as f64;
                DVec3::new(centre.x + r * a.cos(), centre.y + r * a.sin(), z)
            })
            .collect();
        if clockwise {
            points.reverse();
        }
        Contour {
            kind: ContourKind::ClosedPlanar,
            points,
        }
    }

    fn roi(contours: Vec<Contour>) -> Roi {
        Roi {
            number: 1,
            name: "test".into(),
            color: [255, 0, 0],
            contours,
        }
    }

    /// Trousers: one ring at the waist splitting into two legs, with a hole in one leg, as a
    /// body contour splits around the arms.
    fn trousers() -> Roi {
        let mut contours = Vec::new();
        for k in 0..10 {
            let z = k as f64 * 3.0;
            if k < 5 {
                contours.push(circle(DVec2::ZERO, z, 40.0, 96, k % 2 == 0));
            } else {
                contours.push(circle(DVec2::new(-20.0, 0.0), z, 15.0, 64, false));
                contours.push(circle(DVec2::new(20.0, 0.0), z, 15.0, 64, true));
                contours.push(circle(DVec2::new(20.0, 0.0), z, 5.0, 32, false));
            }
        }
        roi(contours)
    }

    #[test]
    fn branching_islands_and_holes_give_one_closed_surface_with_the_stack_volume() {
        let s = PlanarStructure::from_roi(&trousers()).unwrap();
        assert_eq!(s.planes.len(), 10);
        assert!((s.thickness - 3.0).abs() < 1e-12);
        let polygon = |r: f64, n: f64| n / 2.0 * r * r * (std::f64::consts::TAU / n).sin();
        let waist = polygon(40.0, 96.0);
        let leg = 2.0 * polygon(15.0, 64.0) - polygon(5.0, 32.0);
        let expected = 3.0 * (5.0 * waist + 5.0 * leg);
        assert!((s.stack_volume() - expected).abs() < 1e-6 * expected);
        let mesh = s.surface(s.default_pixel_mm());
        assert!(topology(&mesh).is_closed_manifold());
        let v = enclosed_volume(&mesh);
        assert!(
            (v - expected).abs() / expected < 0.01,
            "{v:.0} vs {expected:.0} mm³"
        );
        // Half a slab beyond the end planes, in the contours' extent.
        let (lo, hi) = mesh
            .positions
            .iter()
            .fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), p| {
                (a.min(p[2]), b.max(p[2]))
            });
        assert!(
            (lo + 1.5).abs() < 0.01 && (hi - 28.5).abs() < 0.01,
            "{lo} {hi}"
        );
    }

    #[test]
    fn masks_follow_the_even_odd_rule_on_any_grid() {
        let s = PlanarStructure::from_roi(&trousers()).unwrap();
        // A grid whose slices fall between the contour planes (1 mm, offset 0.75 mm).
        let g = Geometry::axis_aligned(
            [101, 101, 40],
            DVec3::new(1.0, 1.0, 1.0),
            DVec3::new(-50.0, -50.0, -5.25),
        )
        .unwrap();
        let mask = s.mask_on(&g);
        let at = |x: f64, y: f64, z: f64| {
            let [i, j, k] = g.nearest_voxel(DVec3::new(x, y, z)).unwrap();
            mask[g.linear_index(i, j, k)]
        };
        assert_eq!(at(0.0, 0.0, 5.75), 1, "waist");
        assert_eq!(at(0.0, 0.0, 20.75), 0, "between the legs");
        assert_eq!(at(-20.0, 0.0, 20.75), 1, "left leg");
        assert_eq!(at(20.0, 0.0, 20.75), 0, "the hole in the right leg");
        assert_eq!(at(20.0, 10.0, 20.75), 1, "the right leg around its hole");
        assert_eq!(at(0.0, 0.0, -1.25), 1, "half a slab below the first plane");
        assert_eq!(at(0.0, 0.0, -2.25), 0);
        assert_eq!(at(-20.0, 0.0, 27.75), 1, "half a slab above the last");
        assert_eq!(at(-20.0, 0.0, 28.75), 0);
        // The mask's volume is the stack's within what 1 mm voxels resolve.
        let v = mask.iter().map(|&m| m as f64).sum::<f64>();
        let expected = s.stack_volume();
        assert!((v - expected).abs() / expected < 0.02, "{v} vs {expected}");
        // A rotated grid (i not perpendicular to the contours' normal) gives the same voxels.
        let tilted = Geometry::new(
            [60, 60, 60],
            DVec3::ONE,
            DVec3::new(-30.3, -30.2, -2.1),
            DMat3::from_cols(DVec3::Z, DVec3::X, DVec3::Y),
        )
        .unwrap();
        let m = s.mask_on(&tilted);
        for (n, &value) in m.iter().enumerate() {
            let (i, j, k) = (n % 60, (n / 60) % 60, n / 3600);
            let p = tilted.index_to_lps(DVec3::new(i as f64, j as f64, k as f64));
            let expected = s
                .plane_at(p.z)
                .is_some_and(|plane| plane.contains(p.truncate()));
            assert_eq!(value == 1, expected, "{p}");
        }
    }

    #[test]
    fn oblique_contour_planes_give_the_same_volume() {
        // The trousers turned 30 degrees about x: sagittal-ish planes, as some sets have.
        let turn = DMat3::from_rotation_x(30f64.to_radians());
        let mut turned = trousers();
        for c in &mut turned.contours {
            for p in &mut c.points {
                *p = turn * *p;
            }
        }
        let s = PlanarStructure::from_roi(&turned).unwrap();
        assert!((s.normal - turn * DVec3::Z).length() < 1e-9);
        let mesh = s.surface(s.default_pixel_mm());
        assert!(topology(&mesh).is_closed_manifold());
        let (v, expected) = (enclosed_volume(&mesh), s.stack_volume());
        assert!((v - expected).abs() / expected < 0.01, "{v} vs {expected}");
    }

    #[test]
    fn bad_contours_are_reported_and_skipped() {
        let mut r = trousers();
        let square = |z: f64, points: &[[f64; 2]]| Contour {
            kind: ContourKind::ClosedPlanar,
            points: points.iter().map(|p| DVec3::new(p[0], p[1], z)).collect(),
        };
        r.contours.push(Contour {
            kind: ContourKind::Point,
            points: vec![DVec3::ZERO],
        });
        r.contours.push(square(6.0, &[[1.0, 1.0], [1.0, 1.0]]));
        // A bow tie: crosses itself, kept and filled even-odd.
        r.contours.push(square(
            60.0,
            &[[0.0, 0.0], [10.0, 10.0], [10.0, 0.0], [0.0, 20.0]],
        ));
        r.contours.push(square(
            3.0,
            &[
                [50.0, 50.0],
                [60.0, 50.0],
                [60.0, 50.0],
                [60.0, 60.0],
                [50.0, 60.0],
            ],
        ));
        let mut tilted = circle(DVec2::ZERO, 9.0, 5.0, 8, false);
        for p in &mut tilted.points {
            p.z += p.x;
        }
        r.contours.push(tilted);
        let s = PlanarStructure::from_roi(&r).unwrap();
        let text: Vec<String> = s.issues.iter().map(ToString::to_string).collect();
        assert_eq!(
            text,
            [
                "contour 21: a point, not an outline: skipped",
                "contour 22: 1 distinct point, not an outline: skipped",
                "contour 23: crosses itself; filled by the even-odd rule",
                "contour 24: 1 repeated points dropped",
                "contour 25: is not parallel to the ROI's other contours: skipped",
            ]
        );
        assert_eq!(s.planes.len(), 11, "the bow tie's plane is added");
        let none = roi(vec![Contour {
            kind: ContourKind::OpenPlanar,
            points: vec![DVec3::ZERO, DVec3::X, DVec3::Y],
        }]);
        assert_eq!(
            PlanarStructure::from_roi(&none).unwrap_err().to_string(),
            "ROI \"test\" has no usable closed planar contours"
        );
        let mut far = circle(DVec2::ZERO, 3.0, 5.0, 8, false);
        far.points[2].x = 1e9;
        let thin = roi(vec![
            circle(DVec2::ZERO, 0.0, 5.0, 8, false),
            circle(DVec2::ZERO, 0.06, 5.0, 8, false),
            circle(DVec2::ZERO, 300.0, 5.0, 8, false),
            far,
        ]);
        assert_eq!(
            PlanarStructure::from_roi(&thin).unwrap_err().to_string(),
            "ROI \"test\": its contour planes span 5000 steps of 0.06 mm (at most 4096)"
        );
        let flat = roi(vec![circle(DVec2::ZERO, 0.0, 5.0, 8, false)]);
        assert_eq!(
            PlanarStructure::from_roi(&flat).unwrap_err(),
            StructureError::OnePlane { roi: "test".into() }
        );
    }
}
