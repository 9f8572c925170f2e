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
use super::grid::Grid;
use super::prefilter::prefilter;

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
    use crate::lidar::grid::CellMap;
    #[cfg(target_arch = "x86_64")]
    use crate::lidar::prefilter::prefilter_avx2;
    use crate::lidar::prefilter::prefilter_body;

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
