//! Region growing from seed voxels (Slicer's "grow from seeds" in its simplest, connected-threshold
//! form, and the magic wand): every voxel connected to a seed through accepted voxels.

use crate::grid::{Connectivity, IndexBox, for_each_neighbour, ijk};
use medxr_volume::Volume;

/// Seeds a region cannot grow from.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum GrowError {
    #[error("region growing needs at least one seed")]
    NoSeed,
    #[error("seed voxel {seed:?} is outside the {}x{}x{} grid", size[0], size[1], size[2])]
    OutsideGrid { seed: [usize; 3], size: [usize; 3] },
    #[error("seed voxel {0:?} is outside the bounding box")]
    OutsideBounds([usize; 3]),
    #[error("seed voxel {seed:?} has value {value} outside the interval [{lo}, {hi}]")]
    SeedValue {
        seed: [usize; 3],
        value: f64,
        lo: f64,
        hi: f64,
    },
}

medxr_volume::error_messages!(GrowError);

/// Which voxels a region may grow into.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Accept {
    /// Physical values in `[lo, hi]`.
    Interval { lo: f64, hi: f64 },
    /// Within `tolerance` of the mean value of the seeds (the magic wand).
    Tolerance(f64),
}

/// The connected region grown from `seeds` (voxel indices), kept inside `bounds` when given.
pub fn region_grow(
    volume: &Volume,
    seeds: &[[usize; 3]],
    accept: Accept,
    connectivity: Connectivity,
    bounds: Option<IndexBox>,
) -> Result<Vec<bool>, GrowError> {
    let g = &volume.geometry;
    let size = g.size;
    if seeds.is_empty() {
        return Err(GrowError::NoSeed);
    }
    let value = |[i, j, k]: [usize; 3]| volume.value(i, j, k);
    for &s in seeds {
        if (0..3).any(|a| s[a] >= size[a]) {
            return Err(GrowError::OutsideGrid { seed: s, size });
        }
        if bounds.is_some_and(|b| !b.contains(s)) {
            return Err(GrowError::OutsideBounds(s));
        }
    }
    let (lo, hi) = match accept {
        Accept::Interval { lo, hi } => (lo, hi),
        Accept::Tolerance(t) => {
            let mean = seeds.iter().map(|&s| value(s)).sum::<f64>() / seeds.len() as f64;
            (mean - t, mean + t)
        }
    };
    if let Some(&s) = seeds.iter().find(|&&s| !(lo..=hi).contains(&value(s))) {
        return Err(GrowError::SeedValue {
            seed: s,
            value: value(s),
            lo,
            hi,
        });
    }
    let mut region = vec![false; g.voxel_count()];
    let mut queue: Vec<usize> = Vec::new();
    for &[i, j, k] in seeds {
        let n = g.linear_index(i, j, k);
        if !std::mem::replace(&mut region[n], true) {
            queue.push(n);
        }
    }
    while let Some(n) = queue.pop() {
        for_each_neighbour(size, ijk(size, n), connectivity, |m| {
            if region[m] {
                return;
            }
            let p = ijk(size, m);
            if bounds.is_some_and(|b| !b.contains(p)) {
                return;
            }
            let v = volume.rescale.apply(volume.voxels.stored(m));
            if v >= lo && v <= hi {
                region[m] = true;
                queue.push(m);
            }
        });
    }
    Ok(region)
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DVec3;
    use medxr_volume::{Geometry, Modality, Rescale, Voxels};

    /// Two bright cubes touching only at an edge, in a dark 8x8x4 grid.
    fn two_cubes() -> Volume {
        let g = Geometry::axis_aligned([8, 8, 4], DVec3::ONE, DVec3::ZERO).unwrap();
        let mut v = vec![0i16; 256];
        for k in 0..4 {
            for j in 0..8 {
                for i in 0..8 {
                    let first = i < 3 && j < 3;
                    let second = (3..6).contains(&i) && (3..6).contains(&j);
                    v[i + 8 * (j + 8 * k)] = if first {
                        100
                    } else if second {
                        110
                    } else {
                        0
                    };
                }
            }
        }
        Volume::new(g, Voxels::I16(v), Rescale::IDENTITY, Modality::Ct, "cubes").unwrap()
    }

    fn count(m: &[bool]) -> usize {
        m.iter().filter(|&&b| b).count()
    }

    #[test]
    fn six_connected_stays_in_one_cube_and_twenty_six_crosses_the_edge() {
        let v = two_cubes();
        let six = region_grow(
            &v,
            &[[0, 0, 0]],
            Accept::Interval {
                lo: 50.0,
                hi: 200.0,
            },
            Connectivity::Six,
            None,
        )
        .unwrap();
        assert_eq!(count(&six), 36);
        let all = region_grow(
            &v,
            &[[0, 0, 0]],
            Accept::Interval {
                lo: 50.0,
                hi: 200.0,
            },
            Connectivity::TwentySix,
            None,
        )
        .unwrap();
        assert_eq!(count(&all), 72);
    }

    #[test]
    fn tolerance_is_around_the_seed_mean_and_bounds_stop_growth() {
        let v = two_cubes();
        let wand = region_grow(
            &v,
            &[[4, 4, 0]],
            Accept::Tolerance(5.0),
            Connectivity::TwentySix,
            None,
        )
        .unwrap();
        assert_eq!(count(&wand), 36, "100 is more than 5 from 110");
        let b = IndexBox {
            min: [0, 0, 0],
            max: [7, 7, 1],
        };
        let boxed = region_grow(
            &v,
            &[[0, 0, 0]],
            Accept::Interval {
                lo: 50.0,
                hi: 200.0,
            },
            Connectivity::Six,
            Some(b),
        )
        .unwrap();
        assert_eq!(count(&boxed), 18);
    }

    #[test]
    fn bad_seeds_are_explained() {
        let v = two_cubes();
        let err = region_grow(
            &v,
            &[[7, 7, 0]],
            Accept::Interval {
                lo: 50.0,
                hi: 200.0,
            },
            Connectivity::Six,
            None,
        )
        .unwrap_err();
        assert_eq!(
            err.to_string(),
            "seed voxel [7, 7, 0] has value 0 outside the interval [50, 200]"
        );
        let err = region_grow(
            &v,
            &[[9, 0, 0]],
            Accept::Tolerance(1.0),
            Connectivity::Six,
            None,
        )
        .unwrap_err();
        assert_eq!(
            err.to_string(),
            "seed voxel [9, 0, 0] is outside the 8x8x4 grid"
        );
    }
}
