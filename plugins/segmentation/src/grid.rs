//! Voxel neighbourhoods on a grid, shared by region growing, components and hole filling.

use glam::DVec3;
use medxr_volume::Geometry;

/// Which voxels touch: across faces (6) or across faces, edges and corners (26).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Connectivity {
    Six,
    TwentySix,
}

impl Connectivity {
    fn offsets(self) -> &'static [[i8; 3]] {
        const SIX: [[i8; 3]; 6] = [
            [-1, 0, 0],
            [1, 0, 0],
            [0, -1, 0],
            [0, 1, 0],
            [0, 0, -1],
            [0, 0, 1],
        ];
        const TWENTY_SIX: [[i8; 3]; 26] = {
            let mut out = [[0i8; 3]; 26];
            let mut n = 0;
            let mut c = 0;
            while c < 27 {
                let o = [
                    (c % 3) as i8 - 1,
                    ((c / 3) % 3) as i8 - 1,
                    (c / 9) as i8 - 1,
                ];
                if o[0] != 0 || o[1] != 0 || o[2] != 0 {
                    out[n] = o;
                    n += 1;
                }
                c += 1;
            }
            out
        };
        match self {
            Self::Six => &SIX,
            Self::TwentySix => &TWENTY_SIX,
        }
    }
}

/// Calls `visit` with the linear index of each neighbour of `(i, j, k)` inside a grid of `size`.
#[inline]
pub fn for_each_neighbour(
    size: [usize; 3],
    [i, j, k]: [usize; 3],
    connectivity: Connectivity,
    mut visit: impl FnMut(usize),
) {
    for o in connectivity.offsets() {
        let (x, y, z) = (
            i as isize + o[0] as isize,
            j as isize + o[1] as isize,
            k as isize + o[2] as isize,
        );
        if x >= 0
            && y >= 0
            && z >= 0
            && (x as usize) < size[0]
            && (y as usize) < size[1]
            && (z as usize) < size[2]
        {
            visit(x as usize + size[0] * (y as usize + size[1] * z as usize));
        }
    }
}

/// (i, j, k) of a linear index.
#[inline]
pub fn ijk(size: [usize; 3], n: usize) -> [usize; 3] {
    [
        n % size[0],
        (n / size[0]) % size[1],
        n / (size[0] * size[1]),
    ]
}

/// Inclusive voxel-index box.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct IndexBox {
    pub min: [usize; 3],
    pub max: [usize; 3],
}

impl IndexBox {
    pub fn contains(&self, p: [usize; 3]) -> bool {
        (0..3).all(|a| p[a] >= self.min[a] && p[a] <= self.max[a])
    }

    /// This box's grid on `g` with one voxel more on every side (where a surface extracted
    /// over the box closes), and that margin's index offset: sub-grid voxel (i, j, k) is
    /// `g`'s voxel `min - 1 + (i, j, k)`.
    pub fn padded_grid(&self, g: &Geometry) -> Geometry {
        let size = [0, 1, 2].map(|a| self.max[a] - self.min[a] + 3);
        let start = DVec3::new(
            self.min[0] as f64 - 1.0,
            self.min[1] as f64 - 1.0,
            self.min[2] as f64 - 1.0,
        );
        Geometry::new(size, g.spacing, g.index_to_lps(start), g.direction)
            .expect("a sub-grid of a valid grid is valid")
    }

    /// The smallest box holding every `true` voxel of `mask`, `None` when there is none.
    pub fn of_mask(size: [usize; 3], mask: impl Fn(usize) -> bool) -> Option<Self> {
        let mut out: Option<Self> = None;
        for k in 0..size[2] {
            for j in 0..size[1] {
                let row = size[0] * (j + size[1] * k);
                for i in 0..size[0] {
                    if mask(row + i) {
                        let b = out.get_or_insert(Self {
                            min: [i, j, k],
                            max: [i, j, k],
                        });
                        for (a, v) in [i, j, k].into_iter().enumerate() {
                            b.min[a] = b.min[a].min(v);
                            b.max[a] = b.max[a].max(v);
                        }
                    }
                }
            }
        }
        out
    }
}
