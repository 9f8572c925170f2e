//! Default ground filter, no training: a progressive morphological filter (Zhang et al. 2003)
//! on the grid of lowest points.
//!
//! 1. Start from the lowest point of every occupied cell (empty cells are ignored, not filled).
//! 2. For growing square windows (1, 3, 5, 9, 17, 33 ... cells up to `max_window_m`), apply a
//!    morphological opening (min filter, then max filter) to the surface.
//! 3. A cell whose lowest point rises more than the window's height threshold
//!    `dh = min(initial_dh_m + slope * (w_k - w_{k-1}) * cell, max_dh_m)` above the opened
//!    surface is an object (tree, shrub, building), not ground.
//! 4. The surface for the next window is the opened one; ground = occupied cells never flagged.

use serde::{Deserialize, Serialize};

use super::grid::Grid;

/// Parameters of the progressive morphological filter.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PmfParams {
    /// Largest opening window, metres (default 16: wider than any crown or building expected).
    pub max_window_m: f64,
    /// Terrain slope tolerated, rise over run (default 0.5 = 27 degrees).
    pub slope: f64,
    /// Height threshold of the smallest window, metres (default 0.3).
    pub initial_dh_m: f64,
    /// Cap of the height threshold, metres (default 2.5).
    pub max_dh_m: f64,
}

impl Default for PmfParams {
    fn default() -> Self {
        PmfParams { max_window_m: 16.0, slope: 0.5, initial_dh_m: 0.3, max_dh_m: 2.5 }
    }
}

/// Window half-widths in cells: 0, 1, 2, 4, 8, 16 ... (windows 1, 3, 5, 9, 17, 33 cells).
fn half_widths(cell_m: f64, max_window_m: f64) -> Vec<usize> {
    let max_half = (max_window_m / cell_m / 2.0).round().max(1.0) as usize;
    let mut out = vec![1usize];
    while out.last().is_some_and(|&h| h * 2 <= max_half) {
        let h = *out.last().unwrap_or(&1) * 2;
        out.push(h);
    }
    out.retain(|&h| h <= max_half.max(1));
    out
}

/// 1D running min (or max, by `pick`) of `v` over windows of half-width `h`; `none` marks
/// missing values (INFINITY for min, NEG_INFINITY for max), and missing values stay missing.
/// `pre` and `suf` are scratch buffers.
fn running_with(
    v: &[f32],
    h: usize,
    pick: impl Fn(f32, f32) -> f32,
    none: f32,
    (pre, suf): (&mut Vec<f32>, &mut Vec<f32>),
    out: &mut Vec<f32>,
) {
    out.clear();
    let n = v.len();
    let w = 2 * h + 1;
    // van Herk / Gil-Werman: prefix and suffix extrema within blocks of width w.
    let padded = n + 2 * h;
    let at = |i: usize| if i < h || i >= h + n { none } else { v[i - h] };
    pre.clear();
    pre.resize(padded, none);
    suf.clear();
    suf.resize(padded, none);
    for i in 0..padded {
        pre[i] = if i % w == 0 { at(i) } else { pick(pre[i - 1], at(i)) };
    }
    for i in (0..padded).rev() {
        suf[i] = if i % w == w - 1 || i == padded - 1 { at(i) } else { pick(suf[i + 1], at(i)) };
    }
    // window [i, i + 2h] in padded coordinates
    out.extend((0..n).map(|i| pick(suf[i], pre[i + 2 * h])));
}

/// 1D running min (or max) of `v` over windows of half-width `h` (see [`running_with`]).
#[cfg(test)]
fn running(v: &[f32], h: usize, take_min: bool, out: &mut Vec<f32>) {
    let (mut pre, mut suf) = (Vec::new(), Vec::new());
    if take_min {
        running_with(v, h, f32::min, f32::INFINITY, (&mut pre, &mut suf), out)
    } else {
        running_with(v, h, f32::max, f32::NEG_INFINITY, (&mut pre, &mut suf), out)
    }
}

/// The running extremum of [`running_with`] down the columns of an `nx`-wide raster `z`, all
/// columns at once: the same prefix and suffix recurrences, one contiguous row at a time.
fn running_columns(z: &[f32], nx: usize, h: usize, pick: impl Fn(f32, f32) -> f32 + Copy, none: f32) -> Vec<f32> {
    let ny = z.len() / nx;
    let w = 2 * h + 1;
    let padded = ny + 2 * h;
    let row = |i: usize| (i >= h && i < h + ny).then(|| &z[(i - h) * nx..(i - h + 1) * nx]);
    let combine = |dst: &mut [f32], prev: Option<&[f32]>, src: Option<&[f32]>| match (prev, src) {
        (None, Some(s)) => dst.copy_from_slice(s),
        (None, None) => dst.fill(none),
        (Some(p), Some(s)) => dst.iter_mut().zip(p.iter().zip(s)).for_each(|(d, (&a, &b))| *d = pick(a, b)),
        (Some(p), None) => dst.iter_mut().zip(p).for_each(|(d, &a)| *d = pick(a, none)),
    };
    let mut pre = vec![none; padded * nx];
    for i in 0..padded {
        let (done, rest) = pre.split_at_mut(i * nx);
        let prev = (i % w != 0).then(|| &done[(i - 1) * nx..]);
        combine(&mut rest[..nx], prev, row(i));
    }
    let mut suf = vec![none; padded * nx];
    for i in (0..padded).rev() {
        let (head, done) = suf.split_at_mut((i + 1) * nx);
        let prev = (i % w != w - 1 && i != padded - 1).then(|| &done[..nx]);
        combine(&mut head[i * nx..], prev, row(i));
    }
    let mut out = vec![0f32; z.len()];
    for (iy, o) in out.chunks_exact_mut(nx).enumerate() {
        let (s, p) = (&suf[iy * nx..(iy + 1) * nx], &pre[(iy + 2 * h) * nx..(iy + 2 * h + 1) * nx]);
        o.iter_mut().zip(s.iter().zip(p)).for_each(|(d, (&a, &b))| *d = pick(a, b));
    }
    out
}

/// 2D separable min or max filter with half-width `h` over an `nx x ny` raster.
fn filter2d(z: &[f32], nx: usize, ny: usize, h: usize, take_min: bool) -> Vec<f32> {
    if take_min {
        filter2d_with(z, nx, ny, h, f32::min, f32::INFINITY)
    } else {
        filter2d_with(z, nx, ny, h, f32::max, f32::NEG_INFINITY)
    }
}

/// [`filter2d`] with the extremum `pick` and its missing value `none`.
fn filter2d_with(
    z: &[f32],
    nx: usize,
    ny: usize,
    h: usize,
    pick: impl Fn(f32, f32) -> f32 + Copy,
    none: f32,
) -> Vec<f32> {
    let mut rows = vec![0f32; z.len()];
    let (mut buf, mut pre, mut suf) = (Vec::with_capacity(nx), Vec::new(), Vec::new());
    for iy in 0..ny {
        running_with(&z[iy * nx..(iy + 1) * nx], h, pick, none, (&mut pre, &mut suf), &mut buf);
        rows[iy * nx..(iy + 1) * nx].copy_from_slice(&buf);
    }
    running_columns(&rows, nx, h, pick, none)
}

/// Opening of a surface with missing values (INFINITY): erosion then dilation.
fn opening(z: &[f32], nx: usize, ny: usize, h: usize) -> Vec<f32> {
    let eroded = filter2d(z, nx, ny, h, true);
    let for_max: Vec<f32> = eroded.iter().map(|&v| if v.is_finite() { v } else { f32::NEG_INFINITY }).collect();
    filter2d(&for_max, nx, ny, h, false).into_iter().map(|v| if v.is_finite() { v } else { f32::INFINITY }).collect()
}

/// Ground flag per grid cell (occupied cells only can be ground).
pub fn pmf_ground(grid: &Grid, p: &PmfParams) -> Vec<bool> {
    let (nx, ny) = (grid.nx, grid.ny);
    let mut ground: Vec<bool> = (0..grid.len()).map(|i| grid.occupied(i)).collect();
    if grid.is_empty() {
        return ground;
    }
    let mut surface = grid.min_z.clone();
    let mut prev_w = 1usize;
    for h in half_widths(grid.cell_m, p.max_window_m) {
        let w = 2 * h + 1;
        let opened = opening(&surface, nx, ny, h);
        let dh = (p.initial_dh_m + p.slope * (w - prev_w) as f64 * grid.cell_m).min(p.max_dh_m) as f32;
        for i in 0..grid.len() {
            if ground[i] && opened[i].is_finite() && grid.min_z[i] - opened[i] > dh {
                ground[i] = false;
            }
        }
        surface = opened;
        prev_w = w;
    }
    ground
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lidar::grid::lowest_points;

    #[test]
    fn running_min_matches_naive() {
        let v = [3.0, 1.0, f32::INFINITY, 4.0, 0.5, 6.0, 2.0];
        let mut out = Vec::new();
        for h in 0..4 {
            running(&v, h, true, &mut out);
            for (i, &got) in out.iter().enumerate() {
                let lo = i.saturating_sub(h);
                let hi = (i + h).min(v.len() - 1);
                let naive = v[lo..=hi].iter().cloned().fold(f32::INFINITY, f32::min);
                assert_eq!(got, naive, "h={h} i={i}");
            }
        }
    }

    #[test]
    fn column_pass_matches_the_1d_filter_per_column() {
        let (nx, ny) = (7, 11);
        let z: Vec<f32> =
            (0..nx * ny).map(|i| if i % 5 == 3 { f32::INFINITY } else { ((i * 37) % 23) as f32 - 9.0 }).collect();
        let mut col_out = Vec::new();
        for h in 0..6 {
            for take_min in [true, false] {
                let got = filter2d(&z, 1, z.len(), 0, take_min);
                assert_eq!(got, z);
                let cols = if take_min {
                    running_columns(&z, nx, h, f32::min, f32::INFINITY)
                } else {
                    running_columns(&z, nx, h, f32::max, f32::NEG_INFINITY)
                };
                for ix in 0..nx {
                    let col: Vec<f32> = (0..ny).map(|iy| z[iy * nx + ix]).collect();
                    running(&col, h, take_min, &mut col_out);
                    let got: Vec<f32> = (0..ny).map(|iy| cols[iy * nx + ix]).collect();
                    assert_eq!(got, col_out, "h={h} min={take_min} column {ix}");
                }
            }
        }
    }

    #[test]
    fn flat_ground_with_a_box_keeps_ground_only() {
        let mut pts = Vec::new();
        for i in 0..40 {
            for j in 0..40 {
                let (x, y) = (i as f32 * 0.5 + 0.25, j as f32 * 0.5 + 0.25);
                let z = if (15..20).contains(&i) && (15..20).contains(&j) { 3.0 } else { 0.02 * x };
                pts.push([x, y, z]);
            }
        }
        let g = lowest_points(&pts, 0.5).unwrap();
        let ground = pmf_ground(&g, &PmfParams::default());
        for i in 0..40 {
            for j in 0..40 {
                let box_cell = (15..20).contains(&i) && (15..20).contains(&j);
                assert_eq!(ground[j * 40 + i], !box_cell, "cell {i},{j}");
            }
        }
    }

    #[test]
    fn windows_grow_to_the_maximum() {
        assert_eq!(half_widths(0.5, 16.0), vec![1, 2, 4, 8, 16]);
        assert_eq!(half_widths(0.5, 8.0), vec![1, 2, 4, 8]);
        assert_eq!(half_widths(0.5, 1.0), vec![1]);
    }
}
