//! The fast per-point stages (grid of lowest points, breast-height slice) against plain
//! reference loops on real scans: the same cells and the same slice points, so the stems that
//! follow from them are those of the plain loops.

mod common;

use canopus::io::cloud::{read_cloud, Cloud};
use canopus::lidar::{self, dtm::Dtm, grid, grid::Grid, slice, StemParams};

/// The grid of lowest points, one obvious loop (f64 cell arithmetic, branchy minimum).
fn reference_grid(xyz: &[[f32; 3]], cell_m: f64) -> (Vec<f32>, Vec<u32>, Vec<u32>, usize, usize) {
    let xmin = xyz.iter().map(|p| p[0]).fold(f32::INFINITY, f32::min);
    let ymin = xyz.iter().map(|p| p[1]).fold(f32::INFINITY, f32::min);
    let xmax = xyz.iter().map(|p| p[0]).fold(f32::NEG_INFINITY, f32::max);
    let ymax = xyz.iter().map(|p| p[1]).fold(f32::NEG_INFINITY, f32::max);
    let nx = ((xmax - xmin) as f64 / cell_m).floor() as usize + 1;
    let ny = ((ymax - ymin) as f64 / cell_m).floor() as usize + 1;
    let (mut z, mut idx, mut n) = (vec![f32::INFINITY; nx * ny], vec![u32::MAX; nx * ny], vec![0u32; nx * ny]);
    let inv = (1.0 / cell_m) as f32;
    for (i, p) in xyz.iter().enumerate() {
        let ix = (((p[0] - xmin) * inv) as usize).min(nx - 1);
        let iy = (((p[1] - ymin) * inv) as usize).min(ny - 1);
        let c = iy * nx + ix;
        n[c] += 1;
        if p[2] < z[c] {
            z[c] = p[2];
            idx[c] = i as u32;
        }
    }
    (z, idx, n, nx, ny)
}

/// The slice points, every point through the exact height (no pre-filter), then the
/// per-column window choice: `(index, inner)` in cloud order.
fn reference_slice(xyz: &[[f32; 3]], g: &Grid, dtm: &Dtm, p: &slice::SliceParams) -> Vec<(u32, bool)> {
    let bh = p.breast_height_m as f32;
    let (inner, outer) = (p.inner_half_window_m as f32, p.outer_half_window_m as f32);
    let mut kept = Vec::new();
    let mut inner_count = vec![0u32; g.len()];
    for (i, q) in xyz.iter().enumerate() {
        let d = q[2] - dtm.height(q[0], q[1]) - bh;
        if d.abs() <= outer {
            if d.abs() <= inner {
                inner_count[g.cell_of(q[0], q[1])] += 1;
            }
            kept.push((i as u32, d.abs() <= inner));
        }
    }
    kept.retain(|&(i, is_inner)| {
        let q = xyz[i as usize];
        is_inner || inner_count[g.cell_of(q[0], q[1])] < p.min_column_points as u32
    });
    kept
}

fn check(rel: &str) -> Option<()> {
    let path = common::data_file(rel)?;
    let cloud: Cloud = read_cloud(&path).unwrap();
    let p = StemParams::default();
    let g = grid::lowest_points(&cloud.xyz, p.ground.cell_m).unwrap();
    let (z, idx, n, nx, ny) = reference_grid(&cloud.xyz, p.ground.cell_m);
    assert_eq!((g.nx, g.ny), (nx, ny), "{rel}");
    assert!(g.min_z == z && g.min_idx == idx && g.count == n, "{rel}: grid differs from the reference");
    let st = lidar::run(&cloud, &p).unwrap();
    let dtm = st.ground.dtm.as_ref().unwrap();
    let want = reference_slice(&cloud.xyz, &st.ground.grid, dtm, &p.slice);
    let got: Vec<(u32, bool)> = st.slice.points.iter().map(|s| (s.index, s.inner)).collect();
    assert!(!want.is_empty(), "{rel}: empty slice");
    assert_eq!(got, want, "{rel}: slice differs from the reference");
    println!("{rel}: {} grid cells, {} slice points match the reference", g.len(), got.len());
    Some(())
}

#[test]
fn pine_plot_fast_stages_match_the_reference() {
    check("TreeLS/pine_plot.laz");
}

#[test]
fn tls_clip_fast_stages_match_the_reference() {
    check("spanner/TLS_Clip.laz");
}
