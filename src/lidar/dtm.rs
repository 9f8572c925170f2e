//! Digital terrain model: Delaunay triangulation of the ground cells, linear interpolation.
//!
//! 1. The lowest point of every ground cell is a vertex of a Delaunay triangulation (`spade`).
//! 2. The terrain is evaluated at every cell centre of the grid by barycentric (linear)
//!    interpolation: each triangle is rasterised over the cell centres it covers (one pass over
//!    the triangles, no point location); outside the convex hull (or when the ground points
//!    are collinear) the nearest ground vertex gives the height.
//! 3. The height of any point is then a bilinear interpolation between the four nearest cell
//!    centres, so height above ground costs a few operations per point.

use std::cmp::Ordering;

use serde::{Deserialize, Serialize};
use spade::{DelaunayTriangulation, HasPosition, Point2, Triangulation};

use super::grid::Grid;

/// A terrain raster at the grid's cell centres (origin-relative metres).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Dtm {
    /// x of the grid's lower-left corner.
    pub x0: f64,
    /// y of the grid's lower-left corner.
    pub y0: f64,
    /// Cell size, metres.
    pub cell_m: f64,
    /// Columns.
    pub nx: usize,
    /// Rows.
    pub ny: usize,
    /// Terrain height at each cell centre, row-major.
    pub z: Vec<f32>,
    /// Number of ground vertices triangulated.
    pub n_ground: usize,
}

/// A triangulation vertex: a ground cell's lowest point.
#[derive(Debug, Clone, Copy, PartialEq)]
struct GroundVertex {
    x: f64,
    y: f64,
    z: f64,
}

impl HasPosition for GroundVertex {
    type Scalar = f64;
    fn position(&self) -> Point2<f64> {
        Point2::new(self.x, self.y)
    }
}

/// Triangles gathered from the triangulation before they are rasterised: reading a face's
/// vertices is a few scattered loads, so gathering a batch first lets those loads overlap
/// instead of waiting behind the rasteriser's branches.
const FACE_BATCH: usize = 4096;

/// Smallest |twice the signed area| of a triangle that is rasterised, m².
const MIN_DET: f64 = 1e-12;

/// Barycentric tolerance: a cell centre this close outside a triangle still takes its value.
const EDGE_TOL: f64 = -1e-9;

/// The DTM from the ground cells of `grid`; `None` when no cell is ground.
pub fn build_dtm(grid: &Grid, xyz: &[[f32; 3]], ground: &[bool]) -> Option<Dtm> {
    let verts = ground_vertices(grid, xyz, ground);
    if verts.is_empty() {
        return None;
    }
    let n_ground = verts.len();
    let tin: DelaunayTriangulation<GroundVertex> = DelaunayTriangulation::bulk_load(in_bulk_load_order(verts)).ok()?;
    let mut z = vec![f32::NAN; grid.len()];
    rasterize_faces(grid, &tin, &mut z);
    fill_from_nearest_vertex(grid, &tin, &mut z);
    Some(Dtm { x0: grid.x0, y0: grid.y0, cell_m: grid.cell_m, nx: grid.nx, ny: grid.ny, z, n_ground })
}

/// The lowest point of every occupied ground cell, in cell order.
fn ground_vertices(grid: &Grid, xyz: &[[f32; 3]], ground: &[bool]) -> Vec<GroundVertex> {
    (0..grid.len())
        .filter(|&i| ground[i] && grid.occupied(i))
        .map(|i| {
            let p = xyz[grid.min_idx[i] as usize];
            GroundVertex { x: p[0] as f64, y: p[1] as f64, z: p[2] as f64 }
        })
        .collect()
}

/// `verts` in the order spade's bulk load sorts them into (farthest from their mean first, ties
/// by x then y), so that its sort finds them sorted. The mean spade computes depends on the
/// order of the sum; when the mean of the sorted order is not bit-identical to the mean of the
/// given order (or a coordinate is not finite), `verts` is returned unchanged, so the
/// triangulation is always the one the given order gives.
fn in_bulk_load_order(verts: Vec<GroundVertex>) -> Vec<GroundVertex> {
    let centre = mean_position(&verts);
    if !(centre.x.is_finite() && centre.y.is_finite()) {
        return verts;
    }
    // !bits of a non-negative f64 sorts it descending
    let mut keys: Vec<(u64, u32)> =
        verts.iter().enumerate().map(|(i, v)| (!centre.distance_2(v.position()).to_bits(), i as u32)).collect();
    keys.sort_unstable();
    let by_xy = |a: &(u64, u32), b: &(u64, u32)| {
        let (p, q) = (&verts[a.1 as usize], &verts[b.1 as usize]);
        // as spade compares them (-0 == 0); every coordinate is finite since the mean is
        p.x.partial_cmp(&q.x).unwrap_or(Ordering::Equal).then(p.y.partial_cmp(&q.y).unwrap_or(Ordering::Equal))
    };
    for run in keys.chunk_by_mut(|a, b| a.0 == b.0) {
        run.sort_unstable_by(by_xy);
    }
    let sorted: Vec<GroundVertex> = keys.iter().map(|k| verts[k.1 as usize]).collect();
    let again = mean_position(&sorted);
    if again.x.to_bits() == centre.x.to_bits() && again.y.to_bits() == centre.y.to_bits() {
        sorted
    } else {
        verts
    }
}

/// Mean position, summed in slice order as spade's bulk load sums it.
fn mean_position(verts: &[GroundVertex]) -> Point2<f64> {
    let (mut x, mut y) = (0.0f64, 0.0f64);
    for v in verts {
        x += v.x;
        y += v.y;
    }
    let k = 1.0 / verts.len() as f64;
    Point2::new(x * k, y * k)
}

/// Rasterises every inner face, in the triangulation's face order (a cell centre on an edge
/// shared by two faces takes the value of the later one).
fn rasterize_faces(grid: &Grid, tin: &DelaunayTriangulation<GroundVertex>, z: &mut [f32]) {
    let centres = CellCentres::of(grid);
    let mut batch: Vec<[GroundVertex; 3]> = Vec::with_capacity(FACE_BATCH);
    let mut faces = tin.inner_faces();
    loop {
        batch.clear();
        batch.extend(faces.by_ref().take(FACE_BATCH).map(|f| f.vertices().map(|v| *v.data())));
        if batch.is_empty() {
            return;
        }
        for tri in &batch {
            rasterize_triangle(&centres, tri, z);
        }
    }
}

/// Outside the convex hull (no face covers the cell centre), the nearest ground vertex.
fn fill_from_nearest_vertex(grid: &Grid, tin: &DelaunayTriangulation<GroundVertex>, z: &mut [f32]) {
    for iy in 0..grid.ny {
        for ix in 0..grid.nx {
            let i = iy * grid.nx + ix;
            if z[i].is_nan() {
                let (cx, cy) = grid.centre(ix, iy);
                z[i] = tin.nearest_neighbor(Point2::new(cx, cy)).map_or(0.0, |v| v.data().z as f32);
            }
        }
    }
}

/// The grid's cell-centre coordinates per column and per row (as [`Grid::centre`] gives them),
/// and the grid geometry the rasteriser needs.
struct CellCentres {
    x0: f64,
    y0: f64,
    cell_m: f64,
    nx: usize,
    cx: Vec<f64>,
    cy: Vec<f64>,
}

impl CellCentres {
    fn of(grid: &Grid) -> Self {
        CellCentres {
            x0: grid.x0,
            y0: grid.y0,
            cell_m: grid.cell_m,
            nx: grid.nx,
            cx: (0..grid.nx).map(|ix| grid.centre(ix, 0).0).collect(),
            cy: (0..grid.ny).map(|iy| grid.centre(0, iy).1).collect(),
        }
    }

    /// Columns `[lo, hi)` whose centres lie in `[xmin, xmax]`.
    fn columns(&self, xmin: f64, xmax: f64) -> (usize, usize) {
        span(|x| (x - self.x0) / self.cell_m - 0.5, xmin, xmax, self.cx.len())
    }

    /// Rows `[lo, hi)` whose centres lie in `[ymin, ymax]`.
    fn rows(&self, ymin: f64, ymax: f64) -> (usize, usize) {
        span(|y| (y - self.y0) / self.cell_m - 0.5, ymin, ymax, self.cy.len())
    }
}

/// Indices `[lo, hi)` within `0..n` from `ceil(to_index(min))` to `floor(to_index(max))`.
#[inline]
fn span(to_index: impl Fn(f64) -> f64, min: f64, max: f64, n: usize) -> (usize, usize) {
    let lo = ceil_i64(to_index(min)).max(0);
    let hi = floor_i64(to_index(max)).saturating_add(1).clamp(0, n as i64);
    (lo.min(hi) as usize, hi as usize)
}

/// `t.ceil() as i64` without a libm call (NaN gives 0).
#[inline]
fn ceil_i64(t: f64) -> i64 {
    let k = t as i64;
    if (k as f64) < t {
        k.saturating_add(1)
    } else {
        k
    }
}

/// `t.floor() as i64` without a libm call (NaN gives 0).
#[inline]
fn floor_i64(t: f64) -> i64 {
    let k = t as i64;
    if (k as f64) > t {
        k.saturating_sub(1)
    } else {
        k
    }
}

/// Writes the linear interpolant of one triangle at the cell centres it covers (barycentrics
/// within [`EDGE_TOL`]); skips triangles with |det| below [`MIN_DET`].
fn rasterize_triangle(g: &CellCentres, v: &[GroundVertex; 3], z: &mut [f32]) {
    let [a, b, c] = v;
    let det = (b.y - c.y) * (a.x - c.x) + (c.x - b.x) * (a.y - c.y);
    if det.abs() < MIN_DET {
        return;
    }
    let (ix0, ix1) = g.columns(a.x.min(b.x).min(c.x), a.x.max(b.x).max(c.x));
    let (iy0, iy1) = g.rows(a.y.min(b.y).min(c.y), a.y.max(b.y).max(c.y));
    let (e1, e2, e3, e4) = (b.y - c.y, c.x - b.x, c.y - a.y, a.x - c.x);
    for iy in iy0..iy1 {
        let dy = g.cy[iy] - c.y;
        let (t1, t2) = (e2 * dy, e4 * dy);
        let row = &mut z[iy * g.nx + ix0..iy * g.nx + ix1];
        for (cell, &px) in row.iter_mut().zip(&g.cx[ix0..ix1]) {
            let dx = px - c.x;
            let l1 = (e1 * dx + t1) / det;
            let l2 = (e3 * dx + t2) / det;
            let l3 = 1.0 - l1 - l2;
            let value = (l1 * a.z + l2 * b.z + l3 * c.z) as f32;
            if l1 >= EDGE_TOL && l2 >= EDGE_TOL && l3 >= EDGE_TOL {
                *cell = value;
            }
        }
    }
}

impl Dtm {
    /// Terrain height at `(x, y)` (origin-relative), bilinear between cell centres.
    #[inline]
    pub fn height(&self, x: f32, y: f32) -> f32 {
        let inv = 1.0 / self.cell_m as f32;
        let fx = ((x - self.x0 as f32) * inv - 0.5).clamp(0.0, (self.nx - 1) as f32);
        let fy = ((y - self.y0 as f32) * inv - 0.5).clamp(0.0, (self.ny - 1) as f32);
        let (ix, iy) = (fx as usize, fy as usize);
        let (ix1, iy1) = ((ix + 1).min(self.nx - 1), (iy + 1).min(self.ny - 1));
        let (tx, ty) = (fx - ix as f32, fy - iy as f32);
        let z = |i: usize, j: usize| self.z[j * self.nx + i];
        let a = z(ix, iy) + (z(ix1, iy) - z(ix, iy)) * tx;
        let b = z(ix, iy1) + (z(ix1, iy1) - z(ix, iy1)) * tx;
        a + (b - a) * ty
    }
}

/// Height above ground of every point.
pub fn height_above_ground(xyz: &[[f32; 3]], dtm: &Dtm) -> Vec<f32> {
    xyz.iter().map(|p| p[2] - dtm.height(p[0], p[1])).collect()
}

/// RMS difference of two DTMs evaluated at `at` (xy of the points; z ignored).
pub fn dtm_rmse(a: &Dtm, b: &Dtm, at: &[[f32; 3]]) -> f64 {
    if at.is_empty() {
        return f64::NAN;
    }
    let s: f64 = at.iter().map(|p| (a.height(p[0], p[1]) as f64 - b.height(p[0], p[1]) as f64).powi(2)).sum();
    (s / at.len() as f64).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lidar::grid::lowest_points;
    use proptest::prelude::*;

    /// The DTM as first written (kept as the reference the faster code must reproduce bit for
    /// bit): vertices in cell order, a bounding-box scan per triangle, f64 `ceil`/`floor`.
    fn reference_build_dtm(grid: &Grid, xyz: &[[f32; 3]], ground: &[bool]) -> Option<Dtm> {
        let verts = ground_vertices(grid, xyz, ground);
        if verts.is_empty() {
            return None;
        }
        let n_ground = verts.len();
        let tin: DelaunayTriangulation<GroundVertex> = DelaunayTriangulation::bulk_load(verts).ok()?;
        let mut z = vec![f32::NAN; grid.len()];
        for face in tin.inner_faces() {
            let v = face.vertices().map(|v| *v.data());
            reference_rasterize_triangle(grid, &v, &mut z);
        }
        fill_from_nearest_vertex(grid, &tin, &mut z);
        Some(Dtm { x0: grid.x0, y0: grid.y0, cell_m: grid.cell_m, nx: grid.nx, ny: grid.ny, z, n_ground })
    }

    fn reference_rasterize_triangle(grid: &Grid, v: &[GroundVertex; 3], z: &mut [f32]) {
        let [a, b, c] = v;
        let det = (b.y - c.y) * (a.x - c.x) + (c.x - b.x) * (a.y - c.y);
        if det.abs() < 1e-12 {
            return;
        }
        let to_ix = |x: f64| (x - grid.x0) / grid.cell_m - 0.5;
        let to_iy = |y: f64| (y - grid.y0) / grid.cell_m - 0.5;
        let (xmin, xmax) = (a.x.min(b.x).min(c.x), a.x.max(b.x).max(c.x));
        let (ymin, ymax) = (a.y.min(b.y).min(c.y), a.y.max(b.y).max(c.y));
        let ix0 = to_ix(xmin).ceil().max(0.0) as usize;
        let iy0 = to_iy(ymin).ceil().max(0.0) as usize;
        let ix1 = (to_ix(xmax).floor() as i64).min(grid.nx as i64 - 1);
        let iy1 = (to_iy(ymax).floor() as i64).min(grid.ny as i64 - 1);
        for iy in iy0 as i64..=iy1 {
            for ix in ix0 as i64..=ix1 {
                let (px, py) = grid.centre(ix as usize, iy as usize);
                let l1 = ((b.y - c.y) * (px - c.x) + (c.x - b.x) * (py - c.y)) / det;
                let l2 = ((c.y - a.y) * (px - c.x) + (a.x - c.x) * (py - c.y)) / det;
                let l3 = 1.0 - l1 - l2;
                if l1 >= -1e-9 && l2 >= -1e-9 && l3 >= -1e-9 {
                    z[iy as usize * grid.nx + ix as usize] = (l1 * a.z + l2 * b.z + l3 * c.z) as f32;
                }
            }
        }
    }

    fn same_bits(a: &[f32], b: &[f32]) -> bool {
        a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
    }

    /// A coordinate in the test grid's frame: a cell centre, a cell corner, or anywhere (also
    /// outside the grid), so that vertices and edges fall exactly on cell centres.
    fn coord(n: usize) -> impl Strategy<Value = f64> {
        let n = n as f64;
        prop_oneof![
            (0..n as i64).prop_map(|i| 0.3 + (i as f64 + 0.5) * 0.5),
            (-1..n as i64 + 1).prop_map(|i| 0.3 + i as f64 * 0.5),
            -1.0..n * 0.5 + 1.5,
        ]
    }

    fn vertex(n: usize) -> impl Strategy<Value = GroundVertex> {
        (coord(n), coord(n), -5.0..5.0f64).prop_map(|(x, y, z)| GroundVertex { x, y, z })
    }

    /// Triangles of three random vertices, or degenerate ones (repeated or collinear vertices).
    fn triangle(n: usize) -> impl Strategy<Value = [GroundVertex; 3]> {
        prop_oneof![
            [vertex(n), vertex(n), vertex(n)],
            (vertex(n), vertex(n)).prop_map(|(a, b)| [a, b, a]),
            (vertex(n), vertex(n), 0.0..1.0f64).prop_map(|(a, b, t)| {
                let c = GroundVertex { x: a.x + t * (b.x - a.x), y: a.y + t * (b.y - a.y), z: b.z };
                [a, b, c]
            }),
        ]
    }

    /// Ground points on a lattice of cell centres (cocircular quadruples), at f32 positions
    /// anywhere in the square, or both.
    fn point_set() -> impl Strategy<Value = Vec<[f32; 3]>> {
        let lattice = prop::collection::vec((0..24u8, 0..24u8, -3.0..3.0f32), 3..200)
            .prop_map(|v| v.into_iter().map(|(i, j, z)| [i as f32 * 0.5 + 0.25, j as f32 * 0.5 + 0.25, z]).collect());
        let free = prop::collection::vec((0.0..12.0f32, 0.0..12.0f32, -3.0..3.0f32), 1..300)
            .prop_map(|v: Vec<(f32, f32, f32)>| v.into_iter().map(|(x, y, z)| [x, y, z]).collect());
        prop_oneof![
            lattice.clone(),
            free.clone(),
            (lattice, free).prop_map(|(mut a, b): (Vec<[f32; 3]>, Vec<[f32; 3]>)| {
                a.extend(b);
                a
            })
        ]
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(2000))]

        #[test]
        fn rasteriser_matches_reference(tris in prop::collection::vec(triangle(12), 1..8), base in -1.0..1.0f32) {
            let grid = Grid::new(0.3, 0.3, 0.5, 12, 12);
            let (mut want, mut got) = (vec![base; grid.len()], vec![base; grid.len()]);
            let centres = CellCentres::of(&grid);
            for t in &tris {
                reference_rasterize_triangle(&grid, t, &mut want);
                rasterize_triangle(&centres, t, &mut got);
            }
            prop_assert!(same_bits(&want, &got), "{want:?}\n{got:?}");
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(300))]

        #[test]
        fn dtm_matches_reference(pts in point_set(), keep in prop::collection::vec(any::<bool>(), 600)) {
            let g = lowest_points(&pts, 0.5).unwrap();
            let ground: Vec<bool> = (0..g.len()).map(|i| g.occupied(i) && keep[i % keep.len()]).collect();
            let (want, got) = (reference_build_dtm(&g, &pts, &ground), build_dtm(&g, &pts, &ground));
            prop_assert_eq!(want.is_some(), got.is_some());
            if let (Some(w), Some(d)) = (want, got) {
                prop_assert_eq!(w.n_ground, d.n_ground);
                prop_assert!(same_bits(&w.z, &d.z));
            }
        }
    }

    /// Each inner face's vertex positions, in face order.
    fn faces(verts: Vec<GroundVertex>) -> Vec<[(u64, u64); 3]> {
        let tin: DelaunayTriangulation<GroundVertex> = DelaunayTriangulation::bulk_load(verts).unwrap();
        tin.inner_faces().map(|f| f.vertices().map(|v| (v.data().x.to_bits(), v.data().y.to_bits()))).collect()
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(300))]

        #[test]
        fn bulk_load_order_keeps_the_triangulation(pts in point_set()) {
            let g = lowest_points(&pts, 0.5).unwrap();
            let ground: Vec<bool> = (0..g.len()).map(|i| g.occupied(i)).collect();
            let verts = ground_vertices(&g, &pts, &ground);
            prop_assert_eq!(faces(in_bulk_load_order(verts.clone())), faces(verts));
        }
    }

    #[test]
    fn order_is_kept_when_the_sorted_mean_differs() {
        // given order: (1e16 + 1) rounds to 1e16, minus 1e16 is 0; sorted (-1e16, 1e16, 1): 1
        let verts: Vec<GroundVertex> = [1e16, 1.0, -1e16].iter().map(|&x| GroundVertex { x, y: 0.0, z: 0.0 }).collect();
        assert_eq!(mean_position(&verts).x, 0.0);
        assert_eq!(in_bulk_load_order(verts.clone()), verts);
        // the same shape with exact sums is sorted: -2 and 2 (farthest from 1/3), then 1
        let exact: Vec<GroundVertex> = [2.0, 1.0, -2.0].iter().map(|&x| GroundVertex { x, y: 0.0, z: 0.0 }).collect();
        let xs: Vec<f64> = in_bulk_load_order(exact).iter().map(|v| v.x).collect();
        assert_eq!(xs, [-2.0, 2.0, 1.0]);
    }

    #[test]
    fn integer_ceil_and_floor_match_f64() {
        let edge = [0.0, -0.0, 0.5, -0.5, 1.0, -1.0, 1.0 - 1e-16, -1.0 + 1e-16, 2.5, -2.5, 1e15 + 0.5, -7.0, f64::NAN];
        for t in edge {
            let want = |r: f64| if r.is_nan() { 0 } else { r as i64 };
            assert_eq!(ceil_i64(t), want(t.ceil()), "ceil {t}");
            assert_eq!(floor_i64(t), want(t.floor()), "floor {t}");
        }
        assert_eq!(ceil_i64(1e300), i64::MAX);
        assert_eq!(floor_i64(-1e300), i64::MIN);
    }

    #[test]
    fn vertices_are_put_in_bulk_load_order() {
        // a 30 x 30 lattice with jitter on a 1/1024 m raster: every sum is exact, so the sort is kept
        let verts: Vec<GroundVertex> = (0..900)
            .map(|i| {
                let j = ((i * 7919) % 61) as f64 / 1024.0;
                GroundVertex { x: (i % 30) as f64 * 0.5 + j, y: (i / 30) as f64 * 0.5 - j, z: 0.0 }
            })
            .collect();
        let c = mean_position(&verts);
        let sorted = in_bulk_load_order(verts.clone());
        assert_ne!(sorted, verts);
        assert!(sorted.windows(2).all(|w| c.distance_2(w[0].position()) >= c.distance_2(w[1].position())));
        let mut a: Vec<(u64, u64)> = sorted.iter().map(|v| (v.x.to_bits(), v.y.to_bits())).collect();
        let mut b: Vec<(u64, u64)> = verts.iter().map(|v| (v.x.to_bits(), v.y.to_bits())).collect();
        a.sort_unstable();
        b.sort_unstable();
        assert_eq!(a, b);
    }

    #[test]
    fn plane_is_reproduced_and_holes_interpolated() {
        // a tilted plane z = 0.1 x + 0.2 y sampled on a 10 x 10 m square, with a hole
        let mut pts = Vec::new();
        for i in 0..40 {
            for j in 0..40 {
                if (15..25).contains(&i) && (15..25).contains(&j) {
                    continue;
                }
                let (x, y) = (i as f32 * 0.25 + 0.1, j as f32 * 0.25 + 0.1);
                pts.push([x, y, 0.1 * x + 0.2 * y]);
            }
        }
        let g = lowest_points(&pts, 0.5).unwrap();
        let ground: Vec<bool> = (0..g.len()).map(|i| g.occupied(i)).collect();
        let d = build_dtm(&g, &pts, &ground).unwrap();
        for (x, y) in [(5.0f32, 5.0f32), (2.0, 7.5), (9.0, 1.0)] {
            assert!((d.height(x, y) - (0.1 * x + 0.2 * y)).abs() < 0.08, "{x},{y}: {}", d.height(x, y));
        }
    }

    #[test]
    fn no_ground_gives_none_and_one_vertex_is_flat() {
        let pts = [[0.0, 0.0, 1.0], [3.0, 3.0, 2.0]];
        let g = lowest_points(&pts, 0.5).unwrap();
        assert!(build_dtm(&g, &pts, &vec![false; g.len()]).is_none());
        let mut one = vec![false; g.len()];
        one[0] = true;
        let d = build_dtm(&g, &pts, &one).unwrap();
        assert_eq!(d.height(2.0, 2.0), 1.0);
    }
}
