//! Stage 7a: the grey-weighted distance transform (GWDT), the relief flooded by default.
//!
//! The Euclidean distance transform sees only the outline of the binary image: two touching
//! crowns whose union is round give one maximum. Weighting each step by the brightness of the
//! crown under it makes the shaded seam between them a cheap channel to the background, so
//! each sunlit crown gets its own maximum and a real saddle between them.
//!
//! Relief = the cheapest 8-connected path from a pixel to the background, a step from `i` to
//! a neighbour `j` costing `pixel_m * L * (w_i + w_j) / 2` (L = 1 or sqrt 2), with the weight
//! `w = (b / mean b)^gamma` of the grey `b` blurred by `sigma_m` (mean over the mask). Pixels
//! beyond the image are not background, as in the EDT. The path costs are found by raster
//! sweeps (down, then up; each row relaxed from the row before, then left to right and right
//! to left) repeated until a round changes nothing: the same fixed point as Dijkstra on the
//! same graph, in a few passes of sequential memory. A row is relaxed only when a row it
//! reads has fallen since (`RowBook`), so the rounds after the first touch few rows.

use crate::overhead::blur::{blur, BlurParams};
use crate::raster::Grid;

/// The weight `(b / mean)^gamma` of every mask pixel (0 off the mask), `b` the grey blurred
/// by `sigma_m` and `mean` its mean over the whole image (`None`: over `mask`).
pub fn weights_about(
    grey: &Grid<f32>,
    mask: &Grid<bool>,
    mean: Option<f64>,
    (gamma, sigma_m): (f64, f64),
    pixel_m: f64,
) -> Grid<f32> {
    let b = blur(grey, &BlurParams { sigma_m }, pixel_m);
    let mean = crate::overhead::scene::mean_scale(mean, || b.mean_on(mask));
    let g = gamma as f32;
    let data =
        b.data.iter().zip(&mask.data).map(|(&v, &m)| if m { (v.max(0.0) / mean).powf(g) } else { 0.0 }).collect();
    Grid::from_vec(b.width, b.height, data)
}

/// The grey-weighted distance of every mask pixel to the nearest background pixel, metres of
/// weighted path (0 off the mask; `f32::MAX` where a component touches no background).
pub fn weighted_distance(weight: &Grid<f32>, mask: &Grid<bool>, pixel_m: f64) -> Grid<f32> {
    sweep_to_fixed_point(weight, mask, pixel_m, true)
}

/// [`weighted_distance`]; `skip` = false relaxes every row in every round (for the tests).
fn sweep_to_fixed_point(weight: &Grid<f32>, mask: &Grid<bool>, pixel_m: f64, skip: bool) -> Grid<f32> {
    let (w, h) = (mask.width, mask.height);
    let half: Vec<f32> = weight.data.iter().map(|&v| 0.5 * pixel_m as f32 * v.max(0.0)).collect();
    let mut d: Vec<f32> = mask.data.iter().map(|&m| if m { f32::INFINITY } else { 0.0 }).collect();
    if w == 0 || h == 0 {
        return Grid::from_vec(w, h, d);
    }
    let sweep = Sweep { w, h, half: &half };
    let mut book = RowBook::new(h, skip);
    loop {
        let down = sweep.rows(&mut d, false, &mut book);
        let up = sweep.rows(&mut d, true, &mut book);
        if !(down || up) {
            break;
        }
    }
    d.iter_mut().filter(|v| v.is_infinite()).for_each(|v| *v = f32::MAX);
    Grid::from_vec(w, h, d)
}

/// One image's sweep inputs: size and half step weights (`pixel_m * w / 2`, never negative).
struct Sweep<'a> {
    w: usize,
    h: usize,
    half: &'a [f32],
}

/// Which row relaxations can still change anything. A relaxation of row `y` from row `py`
/// can lower a value only if `py` fell since `y` was last relaxed from it, and a relaxation
/// of a row along itself only if the row fell since (left-right-left reaches the row's own
/// fixed point). Skipping the others changes no value: the sweeps give the same result,
/// bit for bit, and the last round, which only confirms the fixed point, costs next to
/// nothing.
struct RowBook {
    /// A counter of events; each row records when it last fell and when it was last relaxed.
    clock: u64,
    /// False: nothing is skipped.
    skip: bool,
    fell_at: Vec<u64>,
    /// `[from the row above, from the row below]`.
    relaxed_at: [Vec<u64>; 2],
    along_pending: Vec<bool>,
}

impl RowBook {
    fn new(h: usize, skip: bool) -> Self {
        RowBook {
            clock: 1,
            skip,
            fell_at: vec![1; h],
            relaxed_at: [vec![0; h], vec![0; h]],
            along_pending: vec![true; h],
        }
    }

    /// Whether relaxing row `y` from row `py` (below it when `up`) can change anything.
    fn relax_pending(&self, y: usize, py: usize, up: bool) -> bool {
        !self.skip || self.fell_at[py] > self.relaxed_at[up as usize][y]
    }

    fn tick(&mut self) -> u64 {
        self.clock += 1;
        self.clock
    }

    fn fell(&mut self, y: usize) {
        self.fell_at[y] = self.tick();
        self.along_pending[y] = true;
    }
}

impl Sweep<'_> {
    /// Relaxes every row from the top down (`up`: from the bottom up), each from the row
    /// before it in that order, then along itself both ways, skipping what `book` shows
    /// cannot change. True when a value fell.
    fn rows(&self, d: &mut [f32], up: bool, book: &mut RowBook) -> bool {
        let mut changed = false;
        for k in 0..self.h {
            let y = if up { self.h - 1 - k } else { k };
            let prev = if up { (y + 1 < self.h).then_some(y + 1) } else { y.checked_sub(1) };
            if let Some(py) = prev.filter(|&py| book.relax_pending(y, py, up)) {
                book.relaxed_at[up as usize][y] = book.tick();
                if self.relax_from_row(d, y, py) {
                    book.fell(y);
                    changed = true;
                }
            }
            if (std::mem::take(&mut book.along_pending[y]) || !book.skip) && self.along_row(d, y) {
                book.fell(y);
                book.along_pending[y] = false;
                changed = true;
            }
        }
        changed
    }

    /// Relaxes row `y` from the three neighbours of each pixel in row `py`. No mask test is
    /// needed: a background pixel holds 0 and every candidate is >= 0 (weights are never
    /// negative), so the loop has no branch and vectorises.
    fn relax_from_row(&self, d: &mut [f32], y: usize, py: usize) -> bool {
        let w = self.w;
        let (cur, prev) = if py < y {
            let (a, b) = d.split_at_mut(y * w);
            (&mut b[..w], &a[py * w..py * w + w])
        } else {
            let (a, b) = d.split_at_mut(py * w);
            (&mut a[y * w..y * w + w], &b[..w])
        };
        let (hc, hp) = (&self.half[y * w..y * w + w], &self.half[py * w..py * w + w]);
        const S: f32 = std::f32::consts::SQRT_2;
        let mut changed = false;
        let mut relax = |x: usize, best: f32| {
            changed |= best < cur[x];
            cur[x] = cur[x].min(best);
        };
        relax(0, prev[0] + (hc[0] + hp[0]));
        if w > 1 {
            relax(0, prev[1] + S * (hc[0] + hp[1]));
            for x in 1..w - 1 {
                let up = prev[x] + (hc[x] + hp[x]);
                let left = prev[x - 1] + S * (hc[x] + hp[x - 1]);
                let right = prev[x + 1] + S * (hc[x] + hp[x + 1]);
                relax(x, up.min(left).min(right));
            }
            let x = w - 1;
            relax(x, (prev[x] + (hc[x] + hp[x])).min(prev[x - 1] + S * (hc[x] + hp[x - 1])));
        }
        changed
    }

    /// Relaxes row `y` along itself, left to right and then right to left (background pixels
    /// stay 0, as in [`Self::relax_from_row`]).
    fn along_row(&self, d: &mut [f32], y: usize) -> bool {
        let w = self.w;
        let (row, half) = (&mut d[y * w..y * w + w], &self.half[y * w..y * w + w]);
        let mut changed = false;
        let mut relax = |i: usize, j: usize| {
            let c = row[j] + (half[i] + half[j]);
            if c < row[i] {
                row[i] = c;
                changed = true;
            }
        };
        for x in 1..w {
            relax(x, x - 1);
        }
        for x in (0..w - 1).rev() {
            relax(x, x + 1);
        }
        changed
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use std::cmp::Reverse;
    use std::collections::BinaryHeap;

    /// Slow reference: Dijkstra from every background pixel with the same step costs, in f64.
    fn dijkstra(weight: &Grid<f32>, mask: &Grid<bool>, px: f64) -> Vec<f64> {
        let (w, h) = (mask.width as i64, mask.height as i64);
        let mut d: Vec<f64> = mask.data.iter().map(|&m| if m { f64::INFINITY } else { 0.0 }).collect();
        let mut heap: BinaryHeap<Reverse<(u64, usize)>> =
            (0..d.len()).filter(|&i| !mask.data[i]).map(|i| Reverse((0, i))).collect();
        while let Some(Reverse((c, i))) = heap.pop() {
            if f64::from_bits(c) > d[i] {
                continue;
            }
            let (x, y) = (i as i64 % w, i as i64 / w);
            for (dx, dy) in [(-1, -1), (0, -1), (1, -1), (-1, 0), (1, 0), (-1, 1), (0, 1), (1, 1)] {
                let (nx, ny) = (x + dx, y + dy);
                if nx < 0 || ny < 0 || nx >= w || ny >= h {
                    continue;
                }
                let j = (ny * w + nx) as usize;
                if !mask.data[j] {
                    continue;
                }
                let len = if dx != 0 && dy != 0 { std::f64::consts::SQRT_2 } else { 1.0 };
                let nd = d[i] + px * len * 0.5 * (weight.data[i] as f64 + weight.data[j] as f64);
                if nd < d[j] {
                    d[j] = nd;
                    heap.push(Reverse((nd.to_bits(), j)));
                }
            }
        }
        d
    }

    #[test]
    fn unit_weights_give_the_chamfer_distance() {
        // A 5 x 5 square of foreground inside a 7 x 7 image: the centre is 3 steps from the
        // background around it.
        let m = Grid::from_vec(7, 7, (0..49).map(|i| (1..6).contains(&(i % 7)) && (1..6).contains(&(i / 7))).collect());
        let wt = Grid::filled(7, 7, 1.0f32);
        let d = weighted_distance(&wt, &m, 0.5);
        assert_eq!(*d.get(3, 3), 1.5);
        assert_eq!(*d.get(1, 1), 0.5);
        assert_eq!(*d.get(0, 0), 0.0);
    }

    #[test]
    fn a_dark_seam_makes_a_saddle_between_two_bright_halves() {
        // A 21 x 9 bar of foreground; column 10 is dark (weight 0.1), the rest bright (2).
        let (w, h) = (23, 11);
        let m = Grid::from_vec(
            w,
            h,
            (0..w * h).map(|i| (1..22).contains(&(i % w)) && (1..10).contains(&(i / w))).collect(),
        );
        let wt = Grid::from_vec(w, h, (0..w * h).map(|i| if i % w == 11 { 0.1 } else { 2.0 }).collect());
        let d = weighted_distance(&wt, &m, 1.0);
        let row: Vec<f32> = (0..w).map(|x| *d.get(x, 5)).collect();
        assert!(row[11] < row[6] && row[11] < row[16], "{row:?}");
    }

    #[test]
    fn no_background_gives_max() {
        let m = Grid::filled(4, 3, true);
        let d = weighted_distance(&Grid::filled(4, 3, 1.0f32), &m, 1.0);
        assert!(d.data.iter().all(|&v| v == f32::MAX));
    }

    proptest! {
        #[test]
        fn sweeps_equal_dijkstra(
            (w, h, bits, wts) in (1usize..14, 1usize..14).prop_flat_map(|(w, h)| {
                (Just(w), Just(h), proptest::collection::vec(0u8..4, w * h), proptest::collection::vec(0.0f32..4.0, w * h))
            })
        ) {
            // Foreground 3 times in 4: winding paths through background specks.
            let m = Grid::from_vec(w, h, bits.iter().map(|&b| b != 0).collect());
            let wt = Grid::from_vec(w, h, wts);
            let fast = weighted_distance(&wt, &m, 0.1);
            let every_row = sweep_to_fixed_point(&wt, &m, 0.1, false);
            prop_assert!(fast.data.iter().zip(&every_row.data).all(|(a, b)| a.to_bits() == b.to_bits()));
            let slow = dijkstra(&wt, &m, 0.1);
            for (i, (&a, &b)) in fast.data.iter().zip(&slow).enumerate() {
                if b.is_infinite() {
                    prop_assert_eq!(a, f32::MAX);
                } else {
                    prop_assert!((a as f64 - b).abs() <= 1e-4 * b.max(1.0), "pixel {}: {} vs {}", i, a, b);
                }
            }
        }
    }
}
