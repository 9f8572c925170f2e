//! The 0.5 m ground grid: the lowest point of every cell (thesis 4.2).
//!
//! 1. The grid covers the xy bounding box of the cloud (origin-relative coordinates).
//! 2. One pass over the points keeps, per cell, the lowest z, the index of that point and the
//!    number of points.
//! 3. Empty cells hold `f32::INFINITY` and [`NO_POINT`].

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

/// Index value of an empty cell.
pub const NO_POINT: u32 = u32::MAX;
/// Largest number of grid cells accepted (keeps a mistaken cell size from exhausting memory).
pub const MAX_CELLS: usize = 400_000_000;

/// A regular xy grid over a cloud, with the lowest point of each cell.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Grid {
    /// x of the grid's lower-left corner (origin-relative metres).
    pub x0: f64,
    /// y of the grid's lower-left corner (origin-relative metres).
    pub y0: f64,
    /// Cell size, metres.
    pub cell_m: f64,
    /// Columns (x direction).
    pub nx: usize,
    /// Rows (y direction).
    pub ny: usize,
    /// Lowest z per cell (`INFINITY` when empty), row-major `iy * nx + ix`.
    pub min_z: Vec<f32>,
    /// Index of the lowest point per cell ([`NO_POINT`] when empty).
    pub min_idx: Vec<u32>,
    /// Number of points per cell.
    pub count: Vec<u32>,
}

impl Grid {
    /// An empty grid of `nx * ny` cells.
    pub fn new(x0: f64, y0: f64, cell_m: f64, nx: usize, ny: usize) -> Grid {
        let n = nx * ny;
        Grid { x0, y0, cell_m, nx, ny, min_z: vec![f32::INFINITY; n], min_idx: vec![NO_POINT; n], count: vec![0; n] }
    }
    /// Number of cells.
    pub fn len(&self) -> usize {
        self.nx * self.ny
    }
    /// True when the grid has no cell.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// True when cell `i` holds at least one point.
    pub fn occupied(&self, i: usize) -> bool {
        self.min_idx[i] != NO_POINT
    }
    /// Cell index of a point, clamped into the grid.
    #[inline]
    pub fn cell_of(&self, x: f32, y: f32) -> usize {
        let inv = (1.0 / self.cell_m) as f32;
        let fx = (x - self.x0 as f32) * inv;
        let fy = (y - self.y0 as f32) * inv;
        // `as i32` truncates towards zero and saturates (NaN -> 0), then the clamp: the same
        // cell as clamping in f32 first, with a cheaper conversion than to usize
        let ix = (fx as i32).clamp(0, self.nx as i32 - 1) as usize;
        let iy = (fy as i32).clamp(0, self.ny as i32 - 1) as usize;
        iy * self.nx + ix
    }
    /// Centre (x, y) of cell `(ix, iy)`.
    pub fn centre(&self, ix: usize, iy: usize) -> (f64, f64) {
        (self.x0 + (ix as f64 + 0.5) * self.cell_m, self.y0 + (iy as f64 + 0.5) * self.cell_m)
    }
    /// Number of occupied cells.
    pub fn n_occupied(&self) -> usize {
        self.min_idx.iter().filter(|&&i| i != NO_POINT).count()
    }
}

/// The xy bounding box `(xmin, ymin, xmax, ymax)` of points, or `None` when there are none.
///
/// The coordinates are read as one flat slice, [`BBOX_LANES`] points (x, y, z interleaved) at
/// a time into as many running extrema, which the compiler keeps in vector registers; the z
/// lanes are computed and ignored. The coordinates are finite (readers drop NaN/inf points).
pub fn bbox(xyz: &[[f32; 3]]) -> Option<(f32, f32, f32, f32)> {
    let first = xyz.first()?;
    const W: usize = 3 * BBOX_LANES;
    let init: [f32; W] = std::array::from_fn(|j| first[j % 3]);
    let (mut lo, mut hi) = (init, init);
    let flat = xyz.as_flattened();
    let chunks = flat.chunks_exact(W);
    let rest = chunks.remainder();
    for c in chunks {
        for j in 0..W {
            lo[j] = if c[j] < lo[j] { c[j] } else { lo[j] };
            hi[j] = if c[j] > hi[j] { c[j] } else { hi[j] };
        }
    }
    for (j, &v) in rest.iter().enumerate() {
        lo[j] = lo[j].min(v);
        hi[j] = hi[j].max(v);
    }
    let ext = |d: usize, v: &[f32; W], pick: fn(f32, f32) -> f32| (d..W).step_by(3).map(|j| v[j]).fold(v[d], pick);
    Some((ext(0, &lo, f32::min), ext(1, &lo, f32::min), ext(0, &hi, f32::max), ext(1, &hi, f32::max)))
}

/// Points per step of [`bbox`].
const BBOX_LANES: usize = 8;

/// One cell while the grid is built: the three columns side by side, so a point touches one
/// cache line.
#[derive(Clone, Copy)]
struct CellAcc {
    min_z: f32,
    min_idx: u32,
    count: u32,
}

/// Builds the grid of lowest points with cells of `cell_m` metres.
pub fn lowest_points(xyz: &[[f32; 3]], cell_m: f64) -> Result<Grid> {
    if !(cell_m.is_finite() && cell_m > 0.0) {
        return Err(Error::param(None, format!("grid cell_m must be > 0, got {cell_m}")));
    }
    let Some((xmin, ymin, xmax, ymax)) = bbox(xyz) else {
        return Ok(Grid::new(0.0, 0.0, cell_m, 0, 0));
    };
    let nx = ((xmax - xmin) as f64 / cell_m).floor() as usize + 1;
    let ny = ((ymax - ymin) as f64 / cell_m).floor() as usize + 1;
    if nx.saturating_mul(ny) > MAX_CELLS || nx.max(ny) > i32::MAX as usize {
        return Err(Error::param(
            None,
            format!("a {cell_m} m grid over {:.0} x {:.0} m has more than {MAX_CELLS} cells", xmax - xmin, ymax - ymin),
        ));
    }
    let mut acc = vec![CellAcc { min_z: f32::INFINITY, min_idx: NO_POINT, count: 0 }; nx * ny];
    let (inv, x0, y0) = ((1.0 / cell_m) as f32, xmin, ymin);
    let (mx, my) = (nx as i32 - 1, ny as i32 - 1);
    for (i, p) in xyz.iter().enumerate() {
        // the offsets are >= 0 (bounding box), so `as i32` only truncates
        let ix = (((p[0] - x0) * inv) as i32).min(mx) as usize;
        let iy = (((p[1] - y0) * inv) as i32).min(my) as usize;
        let a = &mut acc[iy * nx + ix];
        a.count += 1;
        // branch-free: whether a point is a new minimum is unpredictable in scan order
        let lower = p[2] < a.min_z;
        a.min_z = if lower { p[2] } else { a.min_z };
        a.min_idx = if lower { i as u32 } else { a.min_idx };
    }
    let mut g = Grid::new(xmin as f64, ymin as f64, cell_m, 0, 0);
    (g.nx, g.ny) = (nx, ny);
    g.min_z = acc.iter().map(|a| a.min_z).collect();
    g.min_idx = acc.iter().map(|a| a.min_idx).collect();
    g.count = acc.iter().map(|a| a.count).collect();
    Ok(g)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lowest_point_per_cell() {
        let pts = [[0.1, 0.1, 5.0], [0.2, 0.3, 4.0], [0.7, 0.1, 9.0], [1.2, 1.2, 1.0]];
        let g = lowest_points(&pts, 0.5).unwrap();
        assert_eq!((g.nx, g.ny), (3, 3));
        assert_eq!(g.min_z[0], 4.0);
        assert_eq!(g.min_idx[0], 1);
        assert_eq!(g.count[0], 2);
        assert_eq!(g.min_z[1], 9.0);
        assert_eq!(g.min_idx[8], 3);
        assert_eq!(g.n_occupied(), 3);
    }

    #[test]
    fn bbox_of_any_length() {
        for n in [1usize, 7, 8, 9, 31, 100] {
            let pts: Vec<[f32; 3]> = (0..n).map(|i| [(i * 7 % 13) as f32, -((i * 5 % 11) as f32), 3.0]).collect();
            let want = pts.iter().fold((f32::MAX, f32::MAX, f32::MIN, f32::MIN), |b, p| {
                (b.0.min(p[0]), b.1.min(p[1]), b.2.max(p[0]), b.3.max(p[1]))
            });
            assert_eq!(bbox(&pts), Some(want), "{n}");
        }
        assert_eq!(bbox(&[]), None);
    }

    #[test]
    fn empty_and_single_cell_clouds() {
        assert!(lowest_points(&[], 0.5).unwrap().is_empty());
        let g = lowest_points(&[[1.0, 1.0, 1.0]; 10], 0.5).unwrap();
        assert_eq!((g.nx, g.ny, g.count[0]), (1, 1, 10));
        assert!(lowest_points(&[[0.0; 3]], 0.0).is_err());
    }
}
