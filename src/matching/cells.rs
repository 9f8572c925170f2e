//! An exact nearest-tree look-up raster: each cell of a regular grid lists the trees that can
//! be nearest to some point of the cell, so a query is one cell look-up and a few distances.
//!
//! 1. Extent: the trees' bounding box grown by [`MARGIN_M`]; cell side
//!    `CELL_PER_SPACING` times the mean tree spacing `sqrt(box area / trees)` (at most
//!    `MAX_CELLS` cells).
//! 2. Candidates of a cell (a superset of every point's nearest tree): with `U` the smallest
//!    distance from any tree to the cell's farthest corner (no point of the cell is farther
//!    than `U` from its nearest tree), every tree whose distance to the cell is at most `U`.
//!    The cell is grown by `SLACK_M` first, against rounding in the cell index.
//! 3. Query: the candidates in ascending tree order, squared distances exactly as the k-d
//!    tree computes them, the first strict minimum wins; a point outside the raster returns
//!    `None` (the caller asks the k-d tree).
//! 4. Storage: per cell, its first `SLOTS` candidates inline (positions and ids, unused
//!    slots at infinity), so most queries read one cell and compare a fixed number of
//!    distances without branches; the rest of a longer list goes to a shared overflow run.

use kiddo::{ImmutableKdTree, SquaredEuclidean};

/// The raster reaches this far beyond the outermost trees, metres.
pub const MARGIN_M: f64 = 25.0;
/// Cell side as a fraction of the mean tree spacing `sqrt(area / trees)`.
const CELL_PER_SPACING: f64 = 0.4;
/// Smallest cell side, metres.
const MIN_CELL_M: f64 = 0.25;
/// The cell grows by this before its candidates are chosen, metres.
const SLACK_M: f64 = 1e-6;
/// At most this many cells (the side grows to fit).
const MAX_CELLS: f64 = 4.0e6;

/// Candidates stored inline in a cell (97 % of the thesis test's queries need no more).
const SLOTS: usize = 4;

mod first_min;
use first_min::sq_dist;

/// One candidate tree of a cell.
#[derive(Debug, Clone, Copy)]
struct Cand {
    x: f64,
    y: f64,
    id: u32,
}

/// One raster cell: its first [`SLOTS`] candidates in ascending id (unused slots at infinity,
/// which never win), and the range of the rest in the overflow run.
#[derive(Debug, Clone, Copy)]
struct Cell {
    x: [f64; SLOTS],
    y: [f64; SLOTS],
    id: [u32; SLOTS],
    more: [u32; 2],
}

impl Cell {
    /// A cell of the candidates `c` (ascending id); those beyond [`SLOTS`] are appended to `more`.
    fn new(c: &[Cand], more: &mut Vec<Cand>) -> Cell {
        let mut cell =
            Cell { x: [f64::INFINITY; SLOTS], y: [f64::INFINITY; SLOTS], id: [u32::MAX; SLOTS], more: [0; 2] };
        for (k, cand) in c.iter().take(SLOTS).enumerate() {
            (cell.x[k], cell.y[k], cell.id[k]) = (cand.x, cand.y, cand.id);
        }
        let rest = c.get(SLOTS..).unwrap_or(&[]);
        if !rest.is_empty() {
            cell.more = [more.len() as u32, (more.len() + rest.len()) as u32];
            more.extend_from_slice(rest);
        }
        cell
    }
}

/// The look-up raster; see the module docs.
#[derive(Debug, Clone)]
pub struct NearestCells {
    origin: [f64; 2],
    cell_m: f64,
    inv_cell: f64,
    nx: usize,
    ny: usize,
    cells: Vec<Cell>,
    /// The candidates beyond [`SLOTS`] of every cell.
    more: Vec<Cand>,
    /// Total number of candidates.
    n_cands: usize,
}

/// Squared distance from `p` to the axis-aligned box `[lo, hi]` (0 inside) and to its
/// farthest corner.
fn box_dists(p: [f64; 2], lo: [f64; 2], hi: [f64; 2]) -> (f64, f64) {
    let near = |v: f64, a: f64, b: f64| {
        if v < a {
            a - v
        } else if v > b {
            v - b
        } else {
            0.0
        }
    };
    let far = |v: f64, a: f64, b: f64| (v - a).abs().max((b - v).abs());
    let (nx, ny) = (near(p[0], lo[0], hi[0]), near(p[1], lo[1], hi[1]));
    let (fx, fy) = (far(p[0], lo[0], hi[0]), far(p[1], lo[1], hi[1]));
    (nx * nx + ny * ny, fx * fx + fy * fy)
}

impl NearestCells {
    /// Builds the raster over `pts` with the k-d tree `kd` over the same points; `None` for
    /// an empty map.
    pub fn build(pts: &[[f64; 2]], kd: &ImmutableKdTree<f64, 2>) -> Option<NearestCells> {
        if pts.is_empty() {
            return None;
        }
        let mut lo = [f64::INFINITY; 2];
        let mut hi = [f64::NEG_INFINITY; 2];
        for p in pts {
            for d in 0..2 {
                lo[d] = lo[d].min(p[d]);
                hi[d] = hi[d].max(p[d]);
            }
        }
        let origin = [lo[0] - MARGIN_M, lo[1] - MARGIN_M];
        let span = [hi[0] - lo[0] + 2.0 * MARGIN_M, hi[1] - lo[1] + 2.0 * MARGIN_M];
        let spacing = ((hi[0] - lo[0]).max(1.0) * (hi[1] - lo[1]).max(1.0) / pts.len() as f64).sqrt();
        let mut cell_m = (CELL_PER_SPACING * spacing).max(MIN_CELL_M);
        cell_m = cell_m.max((span[0] * span[1] / MAX_CELLS).sqrt());
        let nx = (span[0] / cell_m).ceil().max(1.0) as usize;
        let ny = (span[1] / cell_m).ceil().max(1.0) as usize;
        let mut cells = Vec::with_capacity(nx * ny);
        let (mut more, mut cands, mut n_cands) = (Vec::new(), Vec::new(), 0);
        for iy in 0..ny {
            for ix in 0..nx {
                let clo = [origin[0] + ix as f64 * cell_m - SLACK_M, origin[1] + iy as f64 * cell_m - SLACK_M];
                let chi = [clo[0] + cell_m + 2.0 * SLACK_M, clo[1] + cell_m + 2.0 * SLACK_M];
                cands.clear();
                cell_candidates(pts, kd, clo, chi, &mut cands);
                n_cands += cands.len();
                cells.push(Cell::new(&cands, &mut more));
            }
        }
        Some(NearestCells { origin, cell_m, inv_cell: 1.0 / cell_m, nx, ny, cells, more, n_cands })
    }

    /// The nearest tree of `p` as `(index, squared distance)`, or `None` outside the raster.
    #[inline(always)]
    pub fn nearest_sq(&self, p: [f64; 2]) -> Option<(usize, f64)> {
        self.view().nearest_sq(p)
    }

    /// The raster's fields for many queries (copied into locals, so a loop keeps them in registers).
    #[inline(always)]
    pub fn view(&self) -> CellsView<'_> {
        CellsView {
            origin: self.origin,
            inv_cell: self.inv_cell,
            extent: [self.nx as f64, self.ny as f64],
            nx: self.nx,
            cells: &self.cells,
            more: &self.more,
        }
    }

    /// Cell side, metres.
    pub fn cell_m(&self) -> f64 {
        self.cell_m
    }

    /// Number of cells and of stored candidates.
    pub fn sizes(&self) -> (usize, usize) {
        (self.nx * self.ny, self.n_cands)
    }
}

/// The fields of a [`NearestCells`] that a query reads ([`NearestCells::view`]).
#[derive(Debug, Clone, Copy)]
pub struct CellsView<'a> {
    origin: [f64; 2],
    inv_cell: f64,
    /// `nx` and `ny` as floats.
    extent: [f64; 2],
    nx: usize,
    cells: &'a [Cell],
    more: &'a [Cand],
}

impl CellsView<'_> {
    /// [`NearestCells::nearest_sq`].
    #[inline(always)]
    pub fn nearest_sq(&self, p: [f64; 2]) -> Option<(usize, f64)> {
        let fx = (p[0] - self.origin[0]) * self.inv_cell;
        let fy = (p[1] - self.origin[1]) * self.inv_cell;
        if !(fx >= 0.0 && fy >= 0.0 && fx < self.extent[0] && fy < self.extent[1]) {
            return None;
        }
        // SAFETY: 0 <= fx < nx and 0 <= fy < ny (checked above, so neither is NaN), and both
        // counts are below 2^32 (at most MAX_CELLS cells), so the truncations fit a u32.
        let (ix, iy) = unsafe { (fx.to_int_unchecked::<u32>() as usize, fy.to_int_unchecked::<u32>() as usize) };
        let cell = &self.cells[iy * self.nx + ix];
        let (mut best, mut best_d2) = cell.first_min(p);
        if cell.more[1] != 0 {
            for k in &self.more[cell.more[0] as usize..cell.more[1] as usize] {
                let dk = sq_dist(p, k.x, k.y);
                if dk < best_d2 {
                    (best, best_d2) = (k.id, dk);
                }
            }
        }
        Some((best as usize, best_d2))
    }
}

/// Step 2 of the module docs for the cell `[lo, hi]`, appended to `out` in ascending id.
fn cell_candidates(pts: &[[f64; 2]], kd: &ImmutableKdTree<f64, 2>, lo: [f64; 2], hi: [f64; 2], out: &mut Vec<Cand>) {
    let c = [(lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0];
    let half_diag = ((hi[0] - lo[0]).powi(2) + (hi[1] - lo[1]).powi(2)).sqrt() / 2.0;
    let nn = kd.query(&c).nearest_one::<SquaredEuclidean<f64>>().execute();
    // Every tree that can be nearest somewhere in the cell is within d + 2 * half_diag of c.
    let r = nn.distance.sqrt() + 2.0 * half_diag + SLACK_M;
    let near = kd.query(&c).within::<SquaredEuclidean<f64>>(r * r).unsorted().execute();
    let dists: Vec<(u32, f64, f64)> = near
        .iter()
        .map(|n| {
            let (dn, df) = box_dists(pts[n.item as usize], lo, hi);
            (n.item, dn, df)
        })
        .collect();
    let u = dists.iter().map(|x| x.2).fold(f64::INFINITY, f64::min);
    let mut keep: Vec<u32> = dists.iter().filter(|x| x.1 <= u).map(|x| x.0).collect();
    keep.sort_unstable();
    out.extend(keep.into_iter().map(|id| Cand { x: pts[id as usize][0], y: pts[id as usize][1], id }));
}

#[cfg(test)]
mod tests {
    use super::*;

    fn brute(pts: &[[f64; 2]], q: [f64; 2]) -> (usize, f64) {
        let mut best = (usize::MAX, f64::INFINITY);
        for (i, p) in pts.iter().enumerate() {
            let (dx, dy) = (q[0] - p[0], q[1] - p[1]);
            let d2 = dx * dx + dy * dy;
            if d2 < best.1 {
                best = (i, d2);
            }
        }
        best
    }

    #[test]
    fn raster_equals_brute_force_everywhere_inside() {
        let mut x = 7u64;
        let mut next = || {
            x = x.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (x >> 11) as f64 / (1u64 << 53) as f64
        };
        let pts: Vec<[f64; 2]> = (0..300).map(|_| [500_000.0 + next() * 120.0, 5_000_000.0 + next() * 80.0]).collect();
        let kd = ImmutableKdTree::new_from_slice(&pts).unwrap();
        let g = NearestCells::build(&pts, &kd).unwrap();
        let (cells, cands) = g.sizes();
        assert!(cands < cells * 4, "{cells} cells, {cands} candidates");
        for _ in 0..200_000 {
            let q = [500_000.0 - 30.0 + next() * 180.0, 5_000_000.0 - 30.0 + next() * 140.0];
            match g.nearest_sq(q) {
                Some(got) => assert_eq!(got, brute(&pts, q), "{q:?}"),
                None => assert!(
                    q[0] < 500_000.0 - 20.0
                        || q[1] < 5_000_000.0 - 20.0
                        || q[0] > 500_100.0 + 20.0
                        || q[1] > 5_000_060.0 + 20.0
                ),
            }
        }
    }

    #[test]
    fn cell_borders_and_duplicates_are_exact() {
        let pts = vec![[0.0, 0.0], [3.0, 0.0], [3.0, 0.0], [0.0, 3.0], [10.0, 10.0]];
        let kd = ImmutableKdTree::new_from_slice(&pts).unwrap();
        let g = NearestCells::build(&pts, &kd).unwrap();
        let c = g.cell_m();
        for i in -40..40 {
            for j in -40..40 {
                let q = [i as f64 * c / 2.0, j as f64 * c / 2.0];
                if let Some(got) = g.nearest_sq(q) {
                    let want = brute(&pts, q);
                    assert_eq!(got.1, want.1, "{q:?}");
                    assert_eq!(pts[got.0], pts[want.0]);
                }
            }
        }
    }

    /// A cell holding trees `t` (ids 0, 1, ...), as the raster stores them.
    fn cell_of(t: &[[f64; 2]]) -> (Cell, Vec<Cand>) {
        let cands: Vec<Cand> = t.iter().enumerate().map(|(i, p)| Cand { x: p[0], y: p[1], id: i as u32 }).collect();
        let mut more = Vec::new();
        (Cell::new(&cands, &mut more), more)
    }

    #[test]
    fn slot_minimum_is_the_first_strict_minimum_bit_for_bit() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        for case in 0..20_000 {
            let n = 1 + case % SLOTS;
            // Coarse coordinates make exact ties (equal distances, duplicate trees) common.
            let mut q =
                || [404_200.0 + rng.gen_range(0..8) as f64 * 0.5, 3_285_100.0 + rng.gen_range(0..8) as f64 * 0.5];
            let t: Vec<[f64; 2]> = (0..n).map(|_| q()).collect();
            let p = q();
            let (cell, _) = cell_of(&t);
            let want =
                t.iter().map(|c| sq_dist(p, c[0], c[1])).enumerate().fold((u32::MAX, f64::INFINITY), |b, (i, d)| {
                    if d < b.1 {
                        (i as u32, d)
                    } else {
                        b
                    }
                });
            let (got, scalar) = (cell.first_min(p), cell.first_min_scalar(p));
            assert_eq!((got.0, got.1.to_bits()), (want.0, want.1.to_bits()), "{t:?} {p:?}");
            assert_eq!((scalar.0, scalar.1.to_bits()), (want.0, want.1.to_bits()));
        }
    }

    #[test]
    fn candidates_beyond_the_slots_go_to_the_overflow_run_in_order() {
        let t: Vec<[f64; 2]> = (0..7).map(|i| [i as f64, 0.0]).collect();
        let (cell, more) = cell_of(&t);
        assert_eq!(cell.id, [0, 1, 2, 3]);
        assert_eq!(cell.more, [0, 3]);
        assert_eq!(more.iter().map(|c| c.id).collect::<Vec<_>>(), [4, 5, 6]);
        let (short, none) = cell_of(&t[..2]);
        assert_eq!((short.id, short.more, none.len()), ([0, 1, u32::MAX, u32::MAX], [0, 0], 0));
        assert!(short.x[2].is_infinite() && short.y[3].is_infinite());
    }
}
