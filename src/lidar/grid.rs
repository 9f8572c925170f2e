//! The 0.5 m ground grid: the lowest point of every cell (thesis 4.2).
//!
//! 1. The grid covers the xy bounding box of the cloud (origin-relative coordinates).
//! 2. One pass over the points keeps, per cell, the lowest z, the index of that point and the
//!    number of points.
//! 3. Empty cells hold `f32::INFINITY` and [`NO_POINT`].

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

mod scan;
use scan::scan;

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
/// The coordinates are read as one flat slice, `BBOX_LANES` points (x, y, z interleaved) at
/// a time into as many running extrema, which the compiler keeps in vector registers; the z
/// lanes are computed and ignored. The coordinates are finite (readers drop NaN/inf points).
pub fn bbox(xyz: &[[f32; 3]]) -> Option<(f32, f32, f32, f32)> {
    bbox_body(xyz)
}

/// The body of [`bbox`], inlined into the grid pass too (where it is compiled with AVX2).
#[inline(always)]
fn bbox_body(xyz: &[[f32; 3]]) -> Option<(f32, f32, f32, f32)> {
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

/// Points per block of the two-phase passes of [`lowest_points`] (and of the slice): a
/// vectorisable phase computes the cell of every point of the block, then a scalar phase
/// does the lookups.
pub(crate) const BLOCK: usize = 512;

/// A z value as a key whose unsigned order is the order of the floats, or `u32::MAX` for
/// `+inf` and NaN (never a minimum). `-0.0` is first made `+0.0`, the two being equal.
#[inline(always)]
fn z_key(z: f32) -> u32 {
    let b = (z + 0.0).to_bits();
    let flip = (((b as i32) >> 31) as u32) | 0x8000_0000;
    if z < f32::INFINITY {
        b ^ flip
    } else {
        u32::MAX
    }
}

/// The float of a [`z_key`] (not `u32::MAX`).
fn z_of_key(k: u32) -> f32 {
    f32::from_bits(if k & 0x8000_0000 != 0 { k & 0x7fff_ffff } else { !k })
}

/// Where [`scan`] accumulates: per cell, `z_key << 32 | point index` of the lowest point (the
/// smallest key: the lowest z, the first point among equals) and the point count.
struct Acc {
    key: Vec<u64>,
    count: Vec<u32>,
}

/// Largest column or row index `CellMap` handles exactly (2^24, exact in f32).
pub const MAX_SIDE_CELLS: usize = 1 << 24;

/// The cell geometry of a grid pass: corner, inverse cell size, largest indices, in f32 as
/// [`Grid::cell_of`] computes them.
#[derive(Clone, Copy)]
pub(crate) struct CellMap {
    pub(crate) x0: f32,
    pub(crate) y0: f32,
    pub(crate) inv: f32,
    pub(crate) nx: i32,
    pub(crate) mx: i32,
    pub(crate) my: i32,
}

/// `(v as i32).clamp(0, m)` without the saturating conversion, which does not vectorise: the
/// clamp is done in f32 first (NaN -> 0, as the saturating conversion), then the exact
/// truncation of a value known to be in range.
#[inline(always)]
fn clamped_index(v: f32, m: i32) -> i32 {
    let top = m.min(MAX_SIDE_CELLS as i32) as f32;
    let c = v.max(0.0).min(top);
    // SAFETY: `c` is in [0, 2^24] (`f32::max` returns 0.0 for a NaN `v`), so it fits an i32.
    unsafe { c.to_int_unchecked::<i32>() }.min(m)
}

impl CellMap {
    /// The cells of `grid` (the same arithmetic as [`Grid::cell_of`] for grids of at most
    /// [`MAX_SIDE_CELLS`] per side, as [`lowest_points`] makes them).
    pub(crate) fn of(grid: &Grid) -> CellMap {
        let (nx, ny) = (grid.nx as i32, grid.ny as i32);
        CellMap { x0: grid.x0 as f32, y0: grid.y0 as f32, inv: (1.0 / grid.cell_m) as f32, nx, mx: nx - 1, my: ny - 1 }
    }
    /// Cell index of a point, clamped into the grid (as [`Grid::cell_of`]).
    #[inline(always)]
    pub(crate) fn cell(&self, x: f32, y: f32) -> u32 {
        let ix = clamped_index((x - self.x0) * self.inv, self.mx);
        let iy = clamped_index((y - self.y0) * self.inv, self.my);
        (iy * self.nx + ix) as u32
    }
}

/// An xy bounding box `(xmin, ymin, xmax, ymax)`.
type Bounds = (f32, f32, f32, f32);

/// The box holding both boxes.
fn union(a: Option<Bounds>, b: Option<Bounds>) -> Option<Bounds> {
    match (a, b) {
        (Some(a), Some(b)) => Some((a.0.min(b.0), a.1.min(b.1), a.2.max(b.2), a.3.max(b.3))),
        (a, b) => a.or(b),
    }
}

/// Builds the grid of lowest points with cells of `cell_m` metres.
///
/// The lowest point of a cell is found as the smallest `z_key << 32 | index` (one `min` per
/// point, no branch), which is the first of the lowest points, as a strict `<` scan finds it.
pub fn lowest_points(xyz: &[[f32; 3]], cell_m: f64) -> Result<Grid> {
    lowest_points_within(xyz, cell_m, None)
}

/// [`lowest_points`] given the xy bounds `[xmin, ymin, xmax, ymax]` of `xyz` when they are
/// known (a reader computed them while decoding): the pass over the points then checks them
/// instead of a separate [`bbox`] pass. Wrong bounds cost a second pass, never a wrong grid
/// or an error.
pub fn lowest_points_within(xyz: &[[f32; 3]], cell_m: f64, bounds: Option<[f32; 4]>) -> Result<Grid> {
    if !(cell_m.is_finite() && cell_m > 0.0) {
        return Err(Error::param(None, format!("grid cell_m must be > 0, got {cell_m}")));
    }
    if let Some(b) = bounds.filter(|_| !xyz.is_empty()) {
        let hint = (b[0], b[1], b[2], b[3]);
        // bounds that make no grid (NaN, too many cells) are as wrong as stale ones
        if let Ok((g, Some(seen))) = grid_over(xyz, cell_m, hint, true) {
            if seen == hint {
                return Ok(g);
            }
        }
    }
    let Some(b) = bbox(xyz) else {
        return Ok(Grid::new(0.0, 0.0, cell_m, 0, 0));
    };
    Ok(grid_over(xyz, cell_m, b, false)?.0)
}

/// The grid over the box `b` and one pass over the points (returning their bounds with `check`).
fn grid_over(xyz: &[[f32; 3]], cell_m: f64, b: Bounds, check: bool) -> Result<(Grid, Option<Bounds>)> {
    let (xmin, ymin, xmax, ymax) = b;
    if !(xmin <= xmax && ymin <= ymax) {
        return Err(Error::param(
            None,
            format!("grid bounds ({xmin}, {ymin}, {xmax}, {ymax}) are empty or not finite"),
        ));
    }
    let nx = ((xmax - xmin) as f64 / cell_m).floor() as usize + 1;
    let ny = ((ymax - ymin) as f64 / cell_m).floor() as usize + 1;
    if nx.saturating_mul(ny) > MAX_CELLS || nx.max(ny) > MAX_SIDE_CELLS || xyz.len() > u32::MAX as usize {
        return Err(Error::param(
            None,
            format!("a {cell_m} m grid over {:.0} x {:.0} m has more than {MAX_CELLS} cells", xmax - xmin, ymax - ymin),
        ));
    }
    let mut g = Grid::new(xmin as f64, ymin as f64, cell_m, 0, 0);
    (g.nx, g.ny) = (nx, ny);
    let mut acc = Acc { key: vec![u64::MAX; nx * ny], count: vec![0; nx * ny] };
    let seen = scan(xyz, CellMap::of(&g), &mut acc, check);
    let empty = |k: u64| (k >> 32) as u32 == u32::MAX;
    g.min_z = acc.key.iter().map(|&k| if empty(k) { f32::INFINITY } else { z_of_key((k >> 32) as u32) }).collect();
    g.min_idx = acc.key.iter().map(|&k| if empty(k) { NO_POINT } else { k as u32 }).collect();
    g.count = acc.count;
    Ok((g, seen))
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
    fn full_blocks_match_a_plain_scan() {
        // runs of points in one cell, equal z values, several full blocks and a partial one
        let n = 5 * BLOCK + 77;
        let pts: Vec<[f32; 3]> = (0..n)
            .map(|i| {
                let c = (i / 7) % 23;
                [(c % 5) as f32 * 0.5 + 0.1, (c / 5) as f32 * 0.5 + 0.2, ((i * 37) % 11) as f32 * 0.25]
            })
            .collect();
        let g = lowest_points(&pts, 0.5).unwrap();
        for cell in 0..g.len() {
            let mine: Vec<usize> = (0..n).filter(|&i| g.cell_of(pts[i][0], pts[i][1]) == cell).collect();
            let low = mine.iter().copied().min_by(|&a, &b| pts[a][2].total_cmp(&pts[b][2]).then(a.cmp(&b)));
            assert_eq!(g.count[cell] as usize, mine.len(), "cell {cell}");
            assert_eq!(g.min_idx[cell], low.map_or(NO_POINT, |i| i as u32), "cell {cell}");
        }
    }

    #[test]
    fn known_bounds_give_the_same_grid_and_wrong_ones_are_caught() {
        let pts: Vec<[f32; 3]> =
            (0..3 * BLOCK + 5).map(|i| [(i % 37) as f32 * 0.3 + 1.0, (i % 29) as f32 * 0.4 - 2.0, i as f32]).collect();
        let plain = lowest_points(&pts, 0.5).unwrap();
        let b = bbox(&pts).unwrap();
        let exact = [b.0, b.1, b.2, b.3];
        let wrong = [[b.0, b.1, b.2 - 1.0, b.3], [b.0 - 1.0, b.1, b.2, b.3], [0.0; 4], [f32::NAN; 4]];
        assert_eq!(lowest_points_within(&pts, 0.5, Some(exact)).unwrap(), plain);
        for w in wrong {
            assert_eq!(lowest_points_within(&pts, 0.5, Some(w)).unwrap(), plain, "{w:?}");
        }
        assert!(lowest_points_within(&[], 0.5, Some(exact)).unwrap().is_empty());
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
