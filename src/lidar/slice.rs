//! Breast-height slice and clustering of the slice points into candidate stems (thesis 4.4).
//!
//! 1. For every point, the height above ground `h` comes from the DTM.
//! 2. Points with `|h - breast_height_m| <= outer_half_window_m` (+-0.3 m) are kept, each
//!    flagged when it lies in the first window `inner_half_window_m` (+-0.2 m).
//! 3. Per 0.5 m column (a ground-grid cell): when the first window holds at least
//!    `min_column_points` points, only those are used; otherwise the column falls back to the
//!    wider second window.
//! 4. The used points are clustered: occupied cells of a fine `cluster_cell_m` grid are joined
//!    to their 8 neighbours (union-find over the sorted cell keys, no dense raster), and each
//!    connected set of cells is one candidate stem.

use serde::{Deserialize, Serialize};

use super::dtm::Dtm;
use super::grid::{CellMap, Grid, BLOCK};

/// Parameters of the breast-height slice and the clustering.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SliceParams {
    /// Slice centre above ground, metres (default 2.0 as in the thesis; 1.3 is the forestry
    /// breast height).
    pub breast_height_m: f64,
    /// Half-height of the first window, metres (default 0.2).
    pub inner_half_window_m: f64,
    /// Half-height of the second, wider window, metres (default 0.3).
    pub outer_half_window_m: f64,
    /// A column keeps the first window when it holds at least this many points (default 3).
    pub min_column_points: usize,
    /// Cell size of the clustering grid, metres (default 0.1: gaps up to ~0.2 m are bridged,
    /// which joins the sparse rings of mobile scans).
    pub cluster_cell_m: f64,
}

impl Default for SliceParams {
    fn default() -> Self {
        SliceParams {
            breast_height_m: 2.0,
            inner_half_window_m: 0.2,
            outer_half_window_m: 0.3,
            min_column_points: 3,
            cluster_cell_m: 0.1,
        }
    }
}

/// One slice point (origin-relative metres).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SlicePoint {
    /// x, metres.
    pub x: f32,
    /// y, metres.
    pub y: f32,
    /// Height above ground, metres.
    pub hag: f32,
    /// Index of the point in the cloud.
    pub index: u32,
    /// True when the point lies in the first (narrow) window.
    pub inner: bool,
}

/// The slice: points used (after the per-column window choice) and their clusters.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Slice {
    /// Points used for the stems.
    pub points: Vec<SlicePoint>,
    /// Cluster id of each point (same order as `points`).
    pub cluster: Vec<u32>,
    /// Number of clusters.
    pub n_clusters: usize,
    /// Columns that fell back to the second window.
    pub widened_columns: usize,
}

/// Per grid cell, the lowest and highest DTM value the bilinear interpolation can return for
/// a point in that cell (the 3 x 3 cell centres around it): a cheap test that rejects most
/// points before the exact interpolation. Separable: the extremes over each cell and its row
/// neighbours, then over three of those rows (the same values as over the 3 x 3 block; as
/// `f32::min`/`max` there, NaN heights are ignored).
fn dtm_bounds(grid: &Grid, dtm: &Dtm) -> Vec<(f32, f32)> {
    let (nx, ny) = (grid.nx, grid.ny);
    fn extremes(s: impl Iterator<Item = (f32, f32)>) -> (f32, f32) {
        s.fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), (a, b)| (lo.min(a), hi.max(b)))
    }
    let mut rows = Vec::with_capacity(nx * ny);
    for r in dtm.z[..nx * ny].chunks_exact(nx.max(1)) {
        rows.extend((0..nx).map(|ix| extremes(r[ix.saturating_sub(1)..(ix + 2).min(nx)].iter().map(|&z| (z, z)))));
    }
    let mut out = Vec::with_capacity(nx * ny);
    for iy in 0..ny {
        let (j0, j1) = (iy.saturating_sub(1), (iy + 1).min(ny - 1));
        out.extend((0..nx).map(|ix| extremes((j0..=j1).map(|jy| rows[jy * nx + ix]))));
    }
    out
}

/// A point that passed [`prefilter`]: its index in the cloud and its coordinates (copied while
/// they are in cache, so the exact test does not read the cloud again at random).
type Passed = (u32, [f32; 3]);

/// The points (from index `first` of the cloud) whose z lies in their cell's `window` (lower,
/// upper bound): a superset of the slice, checked exactly afterwards. Per block of [`BLOCK`]
/// points, a vectorisable phase finds each point's cell, then a branch-free phase keeps the
/// indices that pass (whether a point passes is unpredictable in scan order, so a branch there
/// mispredicts). The straightforward version, and the reference of the AVX-512 pass.
#[inline(always)]
fn prefilter_body(xyz: &[[f32; 3]], first: u32, m: CellMap, window: &[(f32, f32)], out: &mut Vec<Passed>) {
    let (mut cell, mut kept) = ([0u32; BLOCK], [0u32; BLOCK]);
    for (b, block) in xyz.chunks(BLOCK).enumerate() {
        for (c, q) in cell.iter_mut().zip(block) {
            *c = m.cell(q[0], q[1]);
        }
        let mut k = 0;
        for (j, (q, &c)) in block.iter().zip(&cell).enumerate() {
            let (lo, hi) = window[c as usize];
            kept[k] = (b * BLOCK + j) as u32;
            k += (q[2] >= lo && q[2] <= hi) as usize;
        }
        out.extend(kept[..k].iter().map(|&j| (first + j, xyz[j as usize])));
    }
}

/// [`prefilter_body`] compiled with AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn prefilter_avx2(xyz: &[[f32; 3]], m: CellMap, window: &[(f32, f32)], out: &mut Vec<Passed>) {
    prefilter_body(xyz, 0, m, window, out)
}

/// [`prefilter_body`] with AVX-512, in two stages per block of [`BLOCK`] points.
///
/// 1. 16 points per step: the z of the points (de-interleaved by two permutations) against the
///    range of all the windows, `[min lo, max hi]`, a necessary condition that needs no lookup
///    (on the tiled TLS cloud 2.6 % of the points are in range); the points in range are
///    compressed into a small buffer (x, y, z and index).
/// 2. 16 buffered points per step: the cell as [`CellMap::cell`], the `(lo, hi)` pairs
///    gathered (8 bytes a cell), the exact window test; the few that pass are appended.
///
/// The cloud is read once, at close to memory speed. The last `len % 16` points go through
/// [`prefilter_body`]. Needs `window.len() == nx * ny < 2^31` (checked by the caller).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
fn prefilter_avx512(xyz: &[[f32; 3]], m: CellMap, window: &[(f32, f32)], out: &mut Vec<Passed>) {
    use std::arch::x86_64::*;
    const { assert!(BLOCK.is_multiple_of(16)) };
    // x, y, z of 16 points from the 48 floats a | b | c: first from a | b, then the rest from c
    let x_ab = _mm512_setr_epi32(0, 3, 6, 9, 12, 15, 18, 21, 24, 27, 30, 0, 0, 0, 0, 0);
    let x_c = _mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 17, 20, 23, 26, 29);
    let y_ab = _mm512_setr_epi32(1, 4, 7, 10, 13, 16, 19, 22, 25, 28, 31, 0, 0, 0, 0, 0);
    let y_c = _mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 18, 21, 24, 27, 30);
    let z_ab = _mm512_setr_epi32(2, 5, 8, 11, 14, 17, 20, 23, 26, 29, 0, 0, 0, 0, 0, 0);
    let z_c = _mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 16, 19, 22, 25, 28, 31);
    let iota = _mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15);
    let z_lo = _mm512_set1_ps(window.iter().map(|w| w.0).fold(f32::INFINITY, f32::min));
    let z_hi = _mm512_set1_ps(window.iter().map(|w| w.1).fold(f32::NEG_INFINITY, f32::max));
    let (x0, y0, inv) = (_mm512_set1_ps(m.x0), _mm512_set1_ps(m.y0), _mm512_set1_ps(m.inv));
    let side = super::grid::MAX_SIDE_CELLS as i32;
    let (top_x, top_y) = (_mm512_set1_ps(m.mx.min(side) as f32), _mm512_set1_ps(m.my.min(side) as f32));
    let (mx, my, nx) = (_mm512_set1_epi32(m.mx), _mm512_set1_epi32(m.my), _mm512_set1_epi32(m.nx));
    let zero = _mm512_setzero_ps();
    let pair_base: *const f64 = window.as_ptr().cast();
    let even = _mm512_setr_epi32(0, 2, 4, 6, 8, 10, 12, 14, 16, 18, 20, 22, 24, 26, 28, 30);
    let odd = _mm512_setr_epi32(1, 3, 5, 7, 9, 11, 13, 15, 17, 19, 21, 23, 25, 27, 29, 31);
    let (mut bx, mut by, mut bz, mut bi) = ([0f32; BLOCK], [0f32; BLOCK], [0f32; BLOCK], [0u32; BLOCK]);
    let flat = xyz.as_flattened();
    let full = xyz.len() / 16 * 16;
    for start in (0..full).step_by(BLOCK) {
        // stage 1. SAFETY: the loads read the 48 floats of points i..i+16 < full of `xyz`; the
        // stores write 16 lanes at k <= i - start <= BLOCK - 16 of the buffers.
        let mut k = 0usize;
        for i in (start..(start + BLOCK).min(full)).step_by(16) {
            let p = flat[3 * i..3 * i + 48].as_ptr();
            // SAFETY: the 48 floats of points i..i+16 (stage 1 above).
            let (a, b, c) = unsafe { (_mm512_loadu_ps(p), _mm512_loadu_ps(p.add(16)), _mm512_loadu_ps(p.add(32))) };
            let z = _mm512_permutex2var_ps(_mm512_permutex2var_ps(a, z_ab, b), z_c, c);
            let live = _mm512_cmp_ps_mask::<_CMP_GE_OQ>(z, z_lo) & _mm512_cmp_ps_mask::<_CMP_LE_OQ>(z, z_hi);
            if live != 0 {
                let x = _mm512_permutex2var_ps(_mm512_permutex2var_ps(a, x_ab, b), x_c, c);
                let y = _mm512_permutex2var_ps(_mm512_permutex2var_ps(a, y_ab, b), y_c, c);
                let idx = _mm512_add_epi32(_mm512_set1_epi32(i as i32), iota);
                // SAFETY: 16 lanes at k <= BLOCK - 16 of each buffer (stage 1 above).
                unsafe {
                    _mm512_storeu_ps(bx.as_mut_ptr().add(k), _mm512_maskz_compress_ps(live, x));
                    _mm512_storeu_ps(by.as_mut_ptr().add(k), _mm512_maskz_compress_ps(live, y));
                    _mm512_storeu_ps(bz.as_mut_ptr().add(k), _mm512_maskz_compress_ps(live, z));
                    _mm512_storeu_si512(bi.as_mut_ptr().add(k).cast(), _mm512_maskz_compress_epi32(live, idx));
                }
                k += live.count_ones() as usize;
            }
        }
        // stage 2. SAFETY: the loads read 16 lanes at j <= BLOCK - 16 of the buffers (lanes at
        // k and after hold stale values: masked off below, and their cells are clamped); the
        // gathers read at cell indices clamped to [0, mx] x [0, my], below
        // `nx * ny == window.len()`, 8 bytes (one `(lo, hi)` pair) each from its start.
        for j in (0..k).step_by(16) {
            let live: u16 = if k - j >= 16 { u16::MAX } else { (1u16 << (k - j)) - 1 };
            // SAFETY: 16 lanes at j <= BLOCK - 16 of each buffer (stage 2 above).
            let (x, y, z) = unsafe {
                (
                    _mm512_loadu_ps(bx.as_ptr().add(j)),
                    _mm512_loadu_ps(by.as_ptr().add(j)),
                    _mm512_loadu_ps(bz.as_ptr().add(j)),
                )
            };
            // `v.max(0.0)`: `max_ps` returns its second operand (0) when `v` is NaN, as f32::max
            let fx = _mm512_min_ps(_mm512_max_ps(_mm512_mul_ps(_mm512_sub_ps(x, x0), inv), zero), top_x);
            let fy = _mm512_min_ps(_mm512_max_ps(_mm512_mul_ps(_mm512_sub_ps(y, y0), inv), zero), top_y);
            let ix = _mm512_min_epi32(_mm512_cvttps_epi32(fx), mx);
            let iy = _mm512_min_epi32(_mm512_cvttps_epi32(fy), my);
            let cell = _mm512_add_epi32(_mm512_mullo_epi32(iy, nx), ix);
            // one 8-byte gather per 8 cells fetches both bounds, then even floats are lo, odd hi
            // SAFETY: cells clamped inside `window` (stage 2 above).
            let (w0, w1) = unsafe {
                (
                    _mm512_i32gather_pd::<8>(_mm512_castsi512_si256(cell), pair_base),
                    _mm512_i32gather_pd::<8>(_mm512_extracti64x4_epi64::<1>(cell), pair_base),
                )
            };
            let (w0, w1) = (_mm512_castpd_ps(w0), _mm512_castpd_ps(w1));
            let (lo, hi) = (_mm512_permutex2var_ps(w0, even, w1), _mm512_permutex2var_ps(w0, odd, w1));
            let mut pass = live & _mm512_cmp_ps_mask::<_CMP_GE_OQ>(z, lo) & _mm512_cmp_ps_mask::<_CMP_LE_OQ>(z, hi);
            while pass != 0 {
                let l = j + pass.trailing_zeros() as usize;
                out.push((bi[l], [bx[l], by[l], bz[l]]));
                pass &= pass - 1;
            }
        }
    }
    prefilter_body(&xyz[full..], full as u32, m, window, out);
}

/// [`prefilter_body`] with the best instruction set this CPU has (the same results either way).
fn prefilter(xyz: &[[f32; 3]], grid: &Grid, window: &[(f32, f32)]) -> Vec<Passed> {
    let mut out = Vec::new();
    let m = CellMap::of(grid);
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx512f") && !window.is_empty() && window.len() < i32::MAX as usize {
            // SAFETY: the CPU has AVX-512F (checked just above), the grid is not empty and its
            // cell indices fit an i32.
            unsafe { prefilter_avx512(xyz, m, window, &mut out) };
            return out;
        }
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2 (checked just above).
            unsafe { prefilter_avx2(xyz, m, window, &mut out) };
            return out;
        }
    }
    prefilter_body(xyz, 0, m, window, &mut out);
    out
}

/// Points of the outer window, and the per-column count of first-window points.
///
/// Only the points of [`prefilter`] (z within their cell's [`dtm_bounds`] widened by the outer
/// window) get the exact bilinear height.
fn collect(xyz: &[[f32; 3]], grid: &Grid, dtm: &Dtm, p: &SliceParams) -> (Vec<SlicePoint>, Vec<u32>) {
    let bh = p.breast_height_m as f32;
    let (inner, outer) = (p.inner_half_window_m as f32, p.outer_half_window_m.max(p.inner_half_window_m) as f32);
    let window: Vec<(f32, f32)> =
        dtm_bounds(grid, dtm).iter().map(|&(lo, hi)| (lo + bh - outer, hi + bh + outer)).collect();
    let mut pts = Vec::new();
    let mut inner_count = vec![0u32; grid.len()];
    for (i, q) in prefilter(xyz, grid, &window) {
        let d = q[2] - dtm.height(q[0], q[1]) - bh;
        if d.abs() <= outer {
            let is_inner = d.abs() <= inner;
            if is_inner {
                inner_count[grid.cell_of(q[0], q[1])] += 1;
            }
            pts.push(SlicePoint { x: q[0], y: q[1], hag: d + bh, index: i, inner: is_inner });
        }
    }
    (pts, inner_count)
}

/// Cuts the breast-height slice and clusters it.
pub fn slice_and_cluster(xyz: &[[f32; 3]], grid: &Grid, dtm: &Dtm, p: &SliceParams) -> Slice {
    let (mut pts, inner_count) = collect(xyz, grid, dtm, p);
    let min_col = p.min_column_points as u32;
    let mut widened = vec![false; grid.len()];
    pts.retain(|s| {
        let c = grid.cell_of(s.x, s.y);
        let narrow = inner_count[c] >= min_col;
        widened[c] |= !narrow;
        s.inner || !narrow
    });
    let widened_columns = widened.iter().filter(|&&w| w).count();
    let (cluster, n_clusters) = cluster_points(&pts, p.cluster_cell_m);
    Slice { points: pts, cluster, n_clusters, widened_columns }
}

/// Union-find root with path halving.
fn find(parent: &mut [u32], mut i: u32) -> u32 {
    while parent[i as usize] != i {
        let g = parent[parent[i as usize] as usize];
        parent[i as usize] = g;
        i = g;
    }
    i
}

fn key(ix: i64, iy: i64) -> u64 {
    (((iy + (1 << 31)) as u64) << 32) | (ix + (1 << 31)) as u64
}

/// Connected components of the occupied `cell_m` cells (8-connected); returns the cluster id
/// per point and the number of clusters, ids numbered 0.. in order of first appearance.
pub fn cluster_points(pts: &[SlicePoint], cell_m: f64) -> (Vec<u32>, usize) {
    if pts.is_empty() {
        return (Vec::new(), 0);
    }
    let inv = 1.0 / cell_m;
    let cell = |s: &SlicePoint| ((s.x as f64 * inv).floor() as i64, (s.y as f64 * inv).floor() as i64);
    // (cell key, point) sorted: the distinct keys, and each point's position among them,
    // without a search per point
    let mut by_key: Vec<(u64, u32)> = pts
        .iter()
        .enumerate()
        .map(|(i, s)| {
            let (ix, iy) = cell(s);
            (key(ix, iy), i as u32)
        })
        .collect();
    by_key.sort_unstable();
    let mut keys: Vec<u64> = Vec::new();
    let mut cell_of = vec![0u32; pts.len()];
    for &(k, i) in &by_key {
        if keys.last() != Some(&k) {
            keys.push(k);
        }
        cell_of[i as usize] = keys.len() as u32 - 1;
    }
    let mut parent: Vec<u32> = (0..keys.len() as u32).collect();
    let mut join = |a: usize, b: usize| {
        let (a, b) = (find(&mut parent, a as u32), find(&mut parent, b as u32));
        if a != b {
            parent[a.max(b) as usize] = a.min(b);
        }
    };
    // the keys are sorted by row, then column: the right neighbour can only be the next key,
    // and the three neighbours in the row above are found by a cursor that only moves forward
    // (the key `(ix - 1, iy + 1)` grows with the cell's key)
    let mut up = 0;
    for (ci, &k) in keys.iter().enumerate() {
        let (ix, iy) = ((k & 0xffff_ffff) as i64 - (1 << 31), (k >> 32) as i64 - (1 << 31));
        if keys.get(ci + 1) == Some(&key(ix + 1, iy)) {
            join(ci, ci + 1);
        }
        let first = key(ix - 1, iy + 1);
        while up < keys.len() && keys[up] < first {
            up += 1;
        }
        for (cj, &kj) in keys.iter().enumerate().skip(up).take(3) {
            if (kj >> 32) == first >> 32 && kj <= key(ix + 1, iy + 1) {
                join(ci, cj);
            }
        }
    }
    labels_of(&mut parent, cell_of)
}

/// Cluster ids `0, 1, ...` in the order the points first reach each union-find root, from the
/// cell of every point; and the number of clusters.
fn labels_of(parent: &mut [u32], cells: impl IntoIterator<Item = u32>) -> (Vec<u32>, usize) {
    let mut id_of_root = vec![u32::MAX; parent.len()];
    let mut next = 0u32;
    let labels = cells
        .into_iter()
        .map(|ci| {
            let root = find(parent, ci) as usize;
            if id_of_root[root] == u32::MAX {
                id_of_root[root] = next;
                next += 1;
            }
            id_of_root[root]
        })
        .collect();
    (labels, next as usize)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The straightforward [`dtm_bounds`]: the extremes of each 3 x 3 block.
    fn dtm_bounds_3x3(grid: &Grid, dtm: &Dtm) -> Vec<(f32, f32)> {
        let (nx, ny) = (grid.nx, grid.ny);
        let mut out = vec![(f32::INFINITY, f32::NEG_INFINITY); grid.len()];
        for iy in 0..ny {
            for ix in 0..nx {
                let b = &mut out[iy * nx + ix];
                for jy in iy.saturating_sub(1)..=(iy + 1).min(ny - 1) {
                    for jx in ix.saturating_sub(1)..=(ix + 1).min(nx - 1) {
                        let z = dtm.z[jy * nx + jx];
                        *b = (b.0.min(z), b.1.max(z));
                    }
                }
            }
        }
        out
    }

    fn sp(x: f32, y: f32) -> SlicePoint {
        SlicePoint { x, y, hag: 2.0, index: 0, inner: true }
    }

    /// The straightforward [`cluster_points`] neighbour search: a binary search per neighbour.
    fn cluster_points_bsearch(pts: &[SlicePoint], cell_m: f64) -> (Vec<u32>, usize) {
        if pts.is_empty() {
            return (Vec::new(), 0);
        }
        let inv = 1.0 / cell_m;
        let cell = |s: &SlicePoint| ((s.x as f64 * inv).floor() as i64, (s.y as f64 * inv).floor() as i64);
        let point_keys: Vec<u64> = pts.iter().map(|s| key(cell(s).0, cell(s).1)).collect();
        let mut keys = point_keys.clone();
        keys.sort_unstable();
        keys.dedup();
        let mut parent: Vec<u32> = (0..keys.len() as u32).collect();
        for (ci, &k) in keys.iter().enumerate() {
            let (ix, iy) = ((k & 0xffff_ffff) as i64 - (1 << 31), (k >> 32) as i64 - (1 << 31));
            for (dx, dy) in [(1, 0), (-1, 1), (0, 1), (1, 1)] {
                if let Ok(cj) = keys.binary_search(&key(ix + dx, iy + dy)) {
                    let (a, b) = (find(&mut parent, ci as u32), find(&mut parent, cj as u32));
                    if a != b {
                        parent[a.max(b) as usize] = a.min(b);
                    }
                }
            }
        }
        let cells: Vec<u32> = point_keys.iter().map(|k| keys.binary_search(k).unwrap() as u32).collect();
        labels_of(&mut parent, cells)
    }

    /// A grid and a DTM over it (`nx x ny` cells of 0.5 m from (-3, -2)) with heights from
    /// `z` (cycled), every 7th NaN when `holes`.
    fn grid_dtm(nx: usize, ny: usize, z: &[f32], holes: bool) -> (Grid, Dtm) {
        let grid = Grid::new(-3.0, -2.0, 0.5, nx, ny);
        let z = (0..nx * ny).map(|i| if holes && i % 7 == 3 { f32::NAN } else { z[i % z.len()] }).collect();
        (grid, Dtm { x0: -3.0, y0: -2.0, cell_m: 0.5, nx, ny, z, n_ground: 0 })
    }

    use proptest::prelude::*;

    proptest! {
        #[test]
        fn separable_bounds_are_the_3x3_bounds(
            nx in 1usize..9, ny in 1usize..9, z in prop::collection::vec(-5.0f32..5.0, 1..40), holes: bool,
        ) {
            let (grid, dtm) = grid_dtm(nx, ny, &z, holes);
            prop_assert_eq!(dtm_bounds(&grid, &dtm), dtm_bounds_3x3(&grid, &dtm));
        }

        #[test]
        fn fast_prefilters_match_the_plain_one(
            nx in 1usize..12, ny in 1usize..12, z in prop::collection::vec(-1.0f32..1.0, 1..30),
            pts in prop::collection::vec((-5.0f32..5.0, -4.0f32..5.0, -1.0f32..4.0), 0..300),
        ) {
            // points also outside the grid (clamped into its border cells) and a window per
            // cell about 1.5..2.5 m above the ground
            let (grid, dtm) = grid_dtm(nx, ny, &z, false);
            let window: Vec<(f32, f32)> = dtm_bounds(&grid, &dtm).iter().map(|&(lo, hi)| (lo + 1.5, hi + 2.5)).collect();
            let xyz: Vec<[f32; 3]> = pts.iter().map(|&(x, y, z)| [x, y, z]).collect();
            let mut plain = Vec::new();
            prefilter_body(&xyz, 0, CellMap::of(&grid), &window, &mut plain);
            prop_assert_eq!(&prefilter(&xyz, &grid, &window), &plain);
            #[cfg(target_arch = "x86_64")]
            if std::arch::is_x86_feature_detected!("avx2") {
                let mut v = Vec::new();
                // SAFETY: the CPU has AVX2 (checked just above).
                unsafe { prefilter_avx2(&xyz, CellMap::of(&grid), &window, &mut v) };
                prop_assert_eq!(&v, &plain);
            }
        }

        #[test]
        fn cursor_clustering_matches_binary_searches(
            pts in prop::collection::vec((-1.0f32..1.0, -1.0f32..1.0), 0..200), cell in 0.02f64..0.3,
        ) {
            let pts: Vec<SlicePoint> = pts.iter().map(|&(x, y)| sp(x, y)).collect();
            prop_assert_eq!(cluster_points(&pts, cell), cluster_points_bsearch(&pts, cell));
        }
    }

    #[test]
    fn the_avx512_prefilter_runs_here_when_the_cpu_has_it() {
        // the proptest above compares whatever `prefilter` picks; this names the CPU's path
        // and checks it on a cloud of a few blocks with a ragged tail
        let (grid, dtm) = grid_dtm(40, 30, &[0.0, 0.3, -0.2, 0.5], false);
        let window: Vec<(f32, f32)> = dtm_bounds(&grid, &dtm).iter().map(|&(lo, hi)| (lo + 1.7, hi + 2.3)).collect();
        let xyz: Vec<[f32; 3]> = (0..5000)
            .map(|i| {
                let t = i as f32;
                [-3.5 + (t * 0.37) % 21.0, -2.5 + (t * 0.61) % 16.0, (t * 0.013) % 4.0 - 0.5]
            })
            .collect();
        let mut plain = Vec::new();
        prefilter_body(&xyz, 0, CellMap::of(&grid), &window, &mut plain);
        let fast = prefilter(&xyz, &grid, &window);
        assert!(plain.len() > 100 && plain.len() < 4000, "{}", plain.len());
        assert_eq!(fast, plain);
        #[cfg(target_arch = "x86_64")]
        println!("avx512f: {}", std::arch::is_x86_feature_detected!("avx512f"));
    }

    #[test]
    fn two_separate_rings_are_two_clusters() {
        let mut pts = Vec::new();
        for k in 0..60 {
            let t = k as f32 * std::f32::consts::TAU / 60.0;
            pts.push(sp(1.0 + 0.2 * t.cos(), 1.0 + 0.2 * t.sin()));
            pts.push(sp(3.0 + 0.1 * t.cos(), 1.0 + 0.1 * t.sin()));
        }
        let (lab, n) = cluster_points(&pts, 0.05);
        assert_eq!(n, 2);
        assert!(lab.iter().step_by(2).all(|&l| l == lab[0]));
        assert!(lab.iter().skip(1).step_by(2).all(|&l| l == lab[1]));
        assert_ne!(lab[0], lab[1]);
    }

    #[test]
    fn diagonal_neighbours_join_and_gaps_split() {
        let pts = [sp(0.01, 0.01), sp(0.06, 0.06), sp(0.30, 0.30)];
        let (lab, n) = cluster_points(&pts, 0.05);
        assert_eq!(n, 2);
        assert_eq!(lab[0], lab[1]);
        assert_ne!(lab[1], lab[2]);
        assert_eq!(cluster_points(&[], 0.05).1, 0);
    }
}
