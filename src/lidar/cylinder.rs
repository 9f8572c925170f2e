//! Cylinder fit over a vertical stack of slices, for leaning stems (thesis 4.5, "optionally").
//!
//! 1. For every accepted circle, the cloud points with height above ground in
//!    `[min_height_m, max_height_m]` and within `r + search_margin_m + |h - breast height| *
//!    tan(max_lean_deg)` of the circle's centre are gathered, in one pass over the cloud (the
//!    ground grid tells which stems a point's cell can belong to).
//! 2. They are cut into `slice_m` slices by height above ground. Starting at the slice of the
//!    breast height and walking up, then down, each slice's points near the centre predicted
//!    from the slices accepted so far get a circle fit refined on a narrowing band; a slice is accepted when its
//!    fit has `min_slice_points`, a radius within `max_radius_ratio` of the breast-height
//!    radius and a residual below `max_rmse_ratio * r`.
//! 3. A line `x = a + b z`, `y = c + d z` through the accepted slice centres (least squares)
//!    starts the fit (z is the cloud's vertical, origin-relative).
//! 4. Levenberg-Marquardt (5 x 5 normal equations, `nalgebra`) over the points within
//!    `inlier_band_m` of their slice circle minimises `distance to the axis - R`; the axis is
//!    parametrised by its point at the breast-height plane `(px, py)` and its slopes `(tx, ty)`
//!    (direction `(tx, ty, 1)`, any lean below 90 degrees).
//! 5. Lean = `atan(|(tx, ty)|)`, azimuth = `atan2(ty, tx)` (counter-clockwise from +x). A stack is
//!    rejected, with a named [`CylinderReason`], when it has too few points or slices, the fit
//!    does not converge, the lean exceeds `max_lean_deg`, or `R` disagrees with the circle's
//!    radius by more than `max_radius_ratio`; the stem then keeps its circle.

use nalgebra::{SMatrix, SVector};
use serde::{Deserialize, Serialize};

use super::circle::{dist, fit_circle, Circle};
use super::dtm::Dtm;
use super::grid::Grid;
use super::reject::Candidate;

/// Levenberg-Marquardt iterations.
const LM_MAX_ITER: usize = 100;
/// Relative decrease of the cost below which LM stops.
const LM_TOL: f64 = 1e-14;
/// Band refits of a slice circle (one wide, then at `inlier_band_m`).
const REFINE_STEPS: usize = 3;
/// Fewest slices a line (and so a lean) can be fitted through.
pub const MIN_SLICES: usize = 2;

type M5 = SMatrix<f64, 5, 5>;
type V5 = SVector<f64, 5>;

/// How stems are fitted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum StemFit {
    /// A circle in the breast-height slice (default: the thesis method, and as accurate on
    /// the real plots; BENCHMARKS.md).
    #[default]
    Circle,
    /// A cylinder over a stack of slices: lean and the axis at breast height.
    Cylinder,
}

/// Parameters of the cylinder fit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CylinderParams {
    /// Bottom of the stack above ground, metres (default 1.0).
    pub min_height_m: f64,
    /// Top of the stack above ground, metres (default 3.0).
    pub max_height_m: f64,
    /// Slice thickness, metres (default 0.3).
    pub slice_m: f64,
    /// Fewest points in a slice for its circle fit (default 8).
    pub min_slice_points: usize,
    /// Fewest accepted slices for a cylinder (default 3).
    pub min_slices: usize,
    /// Fewest points on the cylinder (default 30).
    pub min_points: usize,
    /// Search distance beyond the radius around the predicted centre, metres (default 0.1).
    pub search_margin_m: f64,
    /// Largest lean accepted, degrees (default 30).
    pub max_lean_deg: f64,
    /// Largest ratio between a slice's (or the cylinder's) radius and the breast-height
    /// circle's, larger over smaller (default 1.5).
    pub max_radius_ratio: f64,
    /// Largest slice-fit residual relative to its radius (default 0.25).
    pub max_rmse_ratio: f64,
    /// Points within this distance of their slice circle enter the cylinder fit, metres
    /// (default 0.03).
    pub inlier_band_m: f64,
}

impl Default for CylinderParams {
    fn default() -> Self {
        CylinderParams {
            min_height_m: 1.0,
            max_height_m: 3.0,
            slice_m: 0.3,
            min_slice_points: 8,
            min_slices: 3,
            min_points: 30,
            search_margin_m: 0.1,
            max_lean_deg: 30.0,
            max_radius_ratio: 1.5,
            max_rmse_ratio: 0.25,
            inlier_band_m: 0.03,
        }
    }
}

/// Why a stack gave no cylinder.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum CylinderReason {
    /// Fewer points than `min_points` in the stack (or on the accepted slices).
    TooFewPoints,
    /// Fewer accepted slices than `min_slices`.
    TooFewSlices,
    /// The least-squares fit did not give a finite cylinder.
    NoFit,
    /// Lean above `max_lean_deg`.
    TooLeaning,
    /// The cylinder's radius disagrees with the breast-height circle's.
    RadiusMismatch,
}

/// One point of a stack (origin-relative metres).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StackPoint {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z (the cloud's vertical).
    pub z: f64,
    /// Height above ground.
    pub hag: f64,
}

/// The circle of one slice of a stack.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SliceCircle {
    /// Mean z of the slice's inliers.
    pub z: f64,
    /// The fit.
    pub circle: Circle,
}

/// A fitted cylinder (origin-relative metres).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Cylinder {
    /// Axis x at the breast-height plane.
    pub x: f64,
    /// Axis y at the breast-height plane.
    pub y: f64,
    /// z of the breast-height plane (DTM at the circle's centre + breast height).
    pub z: f64,
    /// Unit axis direction (upwards).
    pub axis: [f64; 3],
    /// Radius, metres.
    pub r: f64,
    /// RMS of the residuals, metres.
    pub rmse: f64,
    /// Points fitted.
    pub n: usize,
    /// Angle of the axis from the vertical, degrees.
    pub lean_deg: f64,
    /// Direction of the lean, degrees counter-clockwise from +x.
    pub azimuth_deg: f64,
}

/// The cylinder stage of one stem.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StemCylinder {
    /// Index of the stem's candidate in `StemStages::candidates`.
    pub candidate: usize,
    /// Points gathered in the stack.
    pub n_points: usize,
    /// The accepted slice circles, by height.
    pub slices: Vec<SliceCircle>,
    /// The cylinder, when the stack gave one.
    pub cylinder: Option<Cylinder>,
    /// `None` when the cylinder was fitted.
    pub reason: Option<CylinderReason>,
}

/// Checks parameters the stage cannot work with.
pub fn validate(p: &CylinderParams) -> std::result::Result<(), String> {
    if !(p.slice_m.is_finite() && p.slice_m > 0.0) {
        return Err(format!("cylinder.slice_m must be > 0, got {}", p.slice_m));
    }
    if p.max_height_m.partial_cmp(&p.min_height_m) != Some(std::cmp::Ordering::Greater) {
        return Err("cylinder.max_height_m must be > min_height_m".into());
    }
    if !(0.0..90.0).contains(&p.max_lean_deg) {
        return Err(format!("cylinder.max_lean_deg must be in [0, 90), got {}", p.max_lean_deg));
    }
    if p.max_radius_ratio.is_nan() || p.max_radius_ratio < 1.0 {
        return Err(format!("cylinder.max_radius_ratio must be >= 1, got {}", p.max_radius_ratio));
    }
    Ok(())
}

/// Widest search radius of a seed circle over the stack's height range.
fn reach(c: &Circle, bh: f64, p: &CylinderParams) -> f64 {
    let dh = (bh - p.min_height_m).abs().max((p.max_height_m - bh).abs());
    c.r + p.search_margin_m + dh * p.max_lean_deg.to_radians().tan()
}

/// Per grid cell, the seeds whose search disc reaches it (compressed rows: `start`, `ids`).
fn seeds_by_cell(grid: &Grid, seeds: &[Circle], bh: f64, p: &CylinderParams) -> (Vec<u32>, Vec<u32>) {
    let mut pairs: Vec<(u32, u32)> = Vec::new();
    let clamp = |v: f64, n: usize| (v.floor().max(0.0) as usize).min(n - 1);
    for (k, c) in seeds.iter().enumerate() {
        let d = reach(c, bh, p);
        let (ix0, ix1) =
            (clamp((c.cx - d - grid.x0) / grid.cell_m, grid.nx), clamp((c.cx + d - grid.x0) / grid.cell_m, grid.nx));
        let (iy0, iy1) =
            (clamp((c.cy - d - grid.y0) / grid.cell_m, grid.ny), clamp((c.cy + d - grid.y0) / grid.cell_m, grid.ny));
        for iy in iy0..=iy1 {
            for ix in ix0..=ix1 {
                pairs.push(((iy * grid.nx + ix) as u32, k as u32));
            }
        }
    }
    pairs.sort_unstable();
    let mut start = vec![0u32; grid.len() + 1];
    for &(c, _) in &pairs {
        start[c as usize + 1] += 1;
    }
    for i in 0..grid.len() {
        start[i + 1] += start[i];
    }
    (start, pairs.into_iter().map(|(_, k)| k).collect())
}

/// The stack points of every seed, in one pass over the cloud.
pub fn gather(
    xyz: &[[f32; 3]],
    grid: &Grid,
    dtm: &Dtm,
    seeds: &[Circle],
    bh: f64,
    p: &CylinderParams,
) -> Vec<Vec<StackPoint>> {
    let mut out = vec![Vec::new(); seeds.len()];
    if seeds.is_empty() || grid.is_empty() {
        return out;
    }
    let (start, ids) = seeds_by_cell(grid, seeds, bh, p);
    let reach2: Vec<f64> = seeds.iter().map(|c| reach(c, bh, p).powi(2)).collect();
    let (lo, hi) = (p.min_height_m as f32, p.max_height_m as f32);
    for q in xyz {
        let cell = grid.cell_of(q[0], q[1]);
        let (a, b) = (start[cell] as usize, start[cell + 1] as usize);
        if a == b {
            continue;
        }
        let hag = q[2] - dtm.height(q[0], q[1]);
        if hag < lo || hag >= hi {
            continue;
        }
        let (x, y) = (q[0] as f64, q[1] as f64);
        for &k in &ids[a..b] {
            let c = &seeds[k as usize];
            if (x - c.cx).powi(2) + (y - c.cy).powi(2) <= reach2[k as usize] {
                out[k as usize].push(StackPoint { x, y, z: q[2] as f64, hag: hag as f64 });
            }
        }
    }
    out
}

/// Least-squares line `x = a + b (z - z0)`, `y = c + d (z - z0)` through slice centres;
/// returns `(a, c, b, d)` (axis at `z0` and slopes).
pub fn line_through(slices: &[SliceCircle], z0: f64) -> Option<[f64; 4]> {
    let n = slices.len() as f64;
    if slices.len() < MIN_SLICES {
        return None;
    }
    let mz = slices.iter().map(|s| s.z - z0).sum::<f64>() / n;
    let mx = slices.iter().map(|s| s.circle.cx).sum::<f64>() / n;
    let my = slices.iter().map(|s| s.circle.cy).sum::<f64>() / n;
    let (mut szz, mut szx, mut szy) = (0.0, 0.0, 0.0);
    for s in slices {
        let dz = s.z - z0 - mz;
        szz += dz * dz;
        szx += dz * (s.circle.cx - mx);
        szy += dz * (s.circle.cy - my);
    }
    if szz < 1e-12 {
        return None;
    }
    let (b, d) = (szx / szz, szy / szz);
    Some([mx - b * mz, my - d * mz, b, d])
}

/// Normal equations of the cylinder residuals at `x = (px, py, tx, ty, R)`, axis through
/// `(px, py, z0)` with direction `(tx, ty, 1)`.
fn normal_equations(pts: &[[f64; 3]], z0: f64, x: &V5) -> (M5, V5, f64) {
    let (px, py, tx, ty, r) = (x[0], x[1], x[2], x[3], x[4]);
    let s2 = 1.0 + tx * tx + ty * ty;
    let mut jtj = M5::zeros();
    let mut jtr = V5::zeros();
    let mut cost = 0.0;
    for q in pts {
        let w = [q[0] - px, q[1] - py, q[2] - z0];
        let wv = w[0] * tx + w[1] * ty + w[2];
        let d2 = (w[0] * w[0] + w[1] * w[1] + w[2] * w[2] - wv * wv / s2).max(0.0);
        let d = d2.sqrt().max(1e-12);
        let res = d - r;
        let j = V5::new(
            (-w[0] + wv * tx / s2) / d,
            (-w[1] + wv * ty / s2) / d,
            -wv * (w[0] * s2 - wv * tx) / (s2 * s2 * d),
            -wv * (w[1] * s2 - wv * ty) / (s2 * s2 * d),
            -1.0,
        );
        jtj += j * j.transpose();
        jtr += j * res;
        cost += res * res;
    }
    (jtj, jtr, cost)
}

/// Geometric least-squares cylinder from a start `(px, py, tx, ty, R)`; returns the
/// parameters and the residual RMS, `None` when they are not finite.
pub fn fit_cylinder(pts: &[[f64; 3]], z0: f64, start: [f64; 5]) -> Option<([f64; 5], f64)> {
    if pts.len() < 5 {
        return None;
    }
    let x = V5::from_column_slice(&start);
    let (x, cost) = super::lm::minimise(x, LM_MAX_ITER, LM_TOL, |x| normal_equations(pts, z0, x));
    let out = [x[0], x[1], x[2], x[3], x[4].abs()];
    out.iter().all(|v| v.is_finite()).then_some((out, (cost / pts.len() as f64).sqrt()))
}

/// Centre predicted at height `z` from the accepted slices (the seed alone: vertical).
fn predict(seed: &Circle, z_bh: f64, slices: &[SliceCircle], z: f64) -> (f64, f64) {
    match line_through(slices, z_bh) {
        Some([a, c, b, d]) => (a + b * (z - z_bh), c + d * (z - z_bh)),
        None => {
            let near = slices.iter().min_by(|s, t| (s.z - z).abs().total_cmp(&(t.z - z).abs()));
            near.map_or((seed.cx, seed.cy), |s| (s.circle.cx, s.circle.cy))
        }
    }
}

/// A slice's circle: the plain fit of the points near the predicted centre, then refits on
/// the points within a band around the last fit, the band narrowing to `inlier_band_m`. (The
/// breast-height circle already located the stem, so no RANSAC search is needed: that keeps
/// the stage linear in the points.)
fn refine_circle(xy: &[[f64; 2]], p: &CylinderParams) -> Option<Circle> {
    let mut c = fit_circle(xy)?;
    let min = p.min_slice_points.max(3);
    for k in 0..REFINE_STEPS {
        let band = if k == 0 { (0.5 * c.r).max(2.0 * p.inlier_band_m) } else { p.inlier_band_m };
        let sel: Vec<[f64; 2]> =
            xy.iter().copied().filter(|q| (dist(q[0] - c.cx, q[1] - c.cy) - c.r).abs() <= band).collect();
        if sel.len() < min {
            return None;
        }
        c = fit_circle(&sel)?;
    }
    Some(c)
}

/// Fits the circle of one slice near `(px, py)` and judges it; returns it with its inliers.
fn slice_circle(
    pts: &[StackPoint],
    seed: &Circle,
    centre: (f64, f64),
    search: f64,
    p: &CylinderParams,
) -> Option<(SliceCircle, Vec<[f64; 3]>)> {
    let near: Vec<&StackPoint> = pts.iter().filter(|q| dist(q.x - centre.0, q.y - centre.1) <= search).collect();
    if near.len() < p.min_slice_points.max(3) {
        return None;
    }
    let xy: Vec<[f64; 2]> = near.iter().map(|q| [q.x, q.y]).collect();
    let c = refine_circle(&xy, p)?;
    let ratio = c.r.max(seed.r) / c.r.min(seed.r).max(1e-12);
    if ratio > p.max_radius_ratio || c.rmse > p.max_rmse_ratio * c.r {
        return None;
    }
    let inl: Vec<[f64; 3]> = near
        .iter()
        .filter(|q| (dist(q.x - c.cx, q.y - c.cy) - c.r).abs() <= p.inlier_band_m)
        .map(|q| [q.x, q.y, q.z])
        .collect();
    if inl.len() < p.min_slice_points.max(3) {
        return None;
    }
    let z = inl.iter().map(|q| q[2]).sum::<f64>() / inl.len() as f64;
    Some((SliceCircle { z, circle: c }, inl))
}

/// The slice bins of the stack, walked from the breast-height bin up, then down.
fn bin_order(n_bins: usize, bh_bin: usize) -> impl Iterator<Item = usize> {
    (bh_bin..n_bins).chain((0..bh_bin).rev())
}

/// The cylinder of one stem from its stack points (`z_bh`: z of the breast-height plane).
pub fn fit_stack(
    candidate: usize,
    seed: &Circle,
    z_bh: f64,
    bh: f64,
    pts: &[StackPoint],
    p: &CylinderParams,
) -> StemCylinder {
    let mut out = StemCylinder { candidate, n_points: pts.len(), slices: Vec::new(), cylinder: None, reason: None };
    if pts.len() < p.min_points {
        out.reason = Some(CylinderReason::TooFewPoints);
        return out;
    }
    let n_bins = ((p.max_height_m - p.min_height_m) / p.slice_m).ceil().max(1.0) as usize;
    let bin_of = |h: f64| (((h - p.min_height_m) / p.slice_m).floor().max(0.0) as usize).min(n_bins - 1);
    let mut bins: Vec<Vec<StackPoint>> = vec![Vec::new(); n_bins];
    for q in pts {
        bins[bin_of(q.hag)].push(*q);
    }
    let bh_bin = bin_of(bh);
    let tan_lean = p.max_lean_deg.to_radians().tan();
    let mut inliers: Vec<[f64; 3]> = Vec::new();
    for b in bin_order(n_bins, bh_bin) {
        // the bin's mean z stands for its height until it has a fit
        let Some(zb) = mean_z(&bins[b]) else { continue };
        let centre = predict(seed, z_bh, &out.slices, zb);
        let dz = out.slices.iter().map(|s| (s.z - zb).abs()).fold((zb - z_bh).abs(), f64::min);
        let search = seed.r + p.search_margin_m + dz * tan_lean;
        if let Some((sc, inl)) = slice_circle(&bins[b], seed, centre, search, p) {
            out.slices.push(sc);
            inliers.extend(inl);
        }
    }
    out.slices.sort_by(|a, b| a.z.total_cmp(&b.z));
    out.reason = judge_stack(&mut out, seed, z_bh, &inliers, p);
    out
}

fn mean_z(pts: &[StackPoint]) -> Option<f64> {
    (!pts.is_empty()).then(|| pts.iter().map(|q| q.z).sum::<f64>() / pts.len() as f64)
}

/// Line start, cylinder fit and the stack's verdict.
fn judge_stack(
    out: &mut StemCylinder,
    seed: &Circle,
    z_bh: f64,
    inliers: &[[f64; 3]],
    p: &CylinderParams,
) -> Option<CylinderReason> {
    use CylinderReason::*;
    if out.slices.len() < p.min_slices.max(MIN_SLICES) {
        return Some(TooFewSlices);
    }
    if inliers.len() < p.min_points {
        return Some(TooFewPoints);
    }
    let Some([a, c, b, d]) = line_through(&out.slices, z_bh) else {
        return Some(NoFit);
    };
    let r0 = out.slices.iter().map(|s| s.circle.r).sum::<f64>() / out.slices.len() as f64;
    let Some((x, rmse)) = fit_cylinder(inliers, z_bh, [a, c, b, d, r0]) else {
        return Some(NoFit);
    };
    let (tx, ty) = (x[2], x[3]);
    let s = (1.0 + tx * tx + ty * ty).sqrt();
    let cyl = Cylinder {
        x: x[0],
        y: x[1],
        z: z_bh,
        axis: [tx / s, ty / s, 1.0 / s],
        r: x[4],
        rmse,
        n: inliers.len(),
        lean_deg: tx.hypot(ty).atan().to_degrees(),
        azimuth_deg: ty.atan2(tx).to_degrees(),
    };
    out.cylinder = Some(cyl);
    if cyl.lean_deg > p.max_lean_deg {
        return Some(TooLeaning);
    }
    if cyl.r.max(seed.r) > p.max_radius_ratio * cyl.r.min(seed.r) {
        return Some(RadiusMismatch);
    }
    None
}

/// Cylinders of the accepted candidates, one per stem in candidate order.
pub fn cylinders(
    xyz: &[[f32; 3]],
    grid: &Grid,
    dtm: &Dtm,
    cands: &[Candidate],
    bh: f64,
    p: &CylinderParams,
) -> Vec<StemCylinder> {
    let accepted: Vec<(usize, Circle)> = cands
        .iter()
        .enumerate()
        .filter(|(_, c)| c.reason.is_none())
        .filter_map(|(i, c)| c.circle.map(|f| (i, f)))
        .collect();
    let seeds: Vec<Circle> = accepted.iter().map(|a| a.1).collect();
    let stacks = gather(xyz, grid, dtm, &seeds, bh, p);
    accepted
        .iter()
        .zip(&stacks)
        .map(|(&(i, seed), pts)| {
            let z_bh = dtm.height(seed.cx as f32, seed.cy as f32) as f64 + bh;
            fit_stack(i, &seed, z_bh, bh, pts, p)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// Points on a cylinder through `(cx, cy, 2)` leaning `lean_deg` towards `az_deg`, from
    /// height 1 to 3 (flat ground at z = 0), `rings` rings of `per_ring` points, radial noise.
    fn leaning(cx: f64, cy: f64, r: f64, lean_deg: f64, az_deg: f64, noise: f64) -> Vec<StackPoint> {
        let (l, a) = (lean_deg.to_radians(), az_deg.to_radians());
        let u = [l.sin() * a.cos(), l.sin() * a.sin(), l.cos()];
        // two unit vectors orthogonal to u
        let e1 = {
            let v = [u[2], 0.0, -u[0]];
            let n = (v[0] * v[0] + v[2] * v[2]).sqrt();
            if n < 1e-9 {
                [1.0, 0.0, 0.0]
            } else {
                [v[0] / n, 0.0, v[2] / n]
            }
        };
        let e2 = [u[1] * e1[2] - u[2] * e1[1], u[2] * e1[0] - u[0] * e1[2], u[0] * e1[1] - u[1] * e1[0]];
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let mut out = Vec::new();
        for k in 0..60 {
            let s = -1.05 / u[2] + k as f64 * 2.1 / u[2] / 60.0;
            for j in 0..48 {
                let t = j as f64 * std::f64::consts::TAU / 48.0;
                let rr = r + if noise > 0.0 { rng.gen_range(-noise..noise) } else { 0.0 };
                let q: Vec<f64> =
                    (0..3).map(|i| [cx, cy, 2.0][i] + s * u[i] + rr * (t.cos() * e1[i] + t.sin() * e2[i])).collect();
                if (1.0..3.0).contains(&q[2]) {
                    out.push(StackPoint { x: q[0], y: q[1], z: q[2], hag: q[2] });
                }
            }
        }
        out
    }

    fn seed(cx: f64, cy: f64, r: f64) -> Circle {
        Circle { cx, cy, r, rmse: 0.0, n: 100 }
    }

    fn fit(pts: &[StackPoint], s: &Circle) -> StemCylinder {
        fit_stack(0, s, 2.0, 2.0, pts, &CylinderParams::default())
    }

    #[test]
    fn exact_leaning_cylinder_recovers_lean_azimuth_and_radius() {
        let pts = leaning(4.0, -3.0, 0.2, 12.0, 35.0, 0.0);
        // the breast-height circle of a leaning stem is an ellipse: seed with its rough fit
        let st = fit(&pts, &seed(4.0, -3.0, 0.2));
        let c = st.cylinder.expect("cylinder");
        assert_eq!(st.reason, None, "{st:?}");
        assert!((c.lean_deg - 12.0).abs() < 1e-4, "{c:?}");
        assert!((c.azimuth_deg - 35.0).abs() < 1e-3, "{c:?}");
        assert!((c.r - 0.2).abs() < 1e-6 && c.rmse < 1e-6, "{c:?}");
        assert!((c.x - 4.0).abs() < 1e-6 && (c.y + 3.0).abs() < 1e-6, "{c:?}");
        assert!(st.slices.len() >= 5);
    }

    #[test]
    fn noisy_leaning_cylinder_within_tolerance() {
        let pts = leaning(1.0, 2.0, 0.15, 20.0, -120.0, 0.01);
        let st = fit(&pts, &seed(1.0, 2.0, 0.16));
        let c = st.cylinder.expect("cylinder");
        assert_eq!(st.reason, None, "{st:?}");
        assert!((c.lean_deg - 20.0).abs() < 1.0, "{c:?}");
        assert!((c.azimuth_deg + 120.0).abs() < 3.0, "{c:?}");
        assert!((c.r - 0.15).abs() < 0.005, "{c:?}");
        assert!((c.x - 1.0).hypot(c.y - 2.0) < 0.01, "{c:?}");
    }

    #[test]
    fn vertical_cylinder_has_no_lean() {
        let pts = leaning(0.0, 0.0, 0.3, 0.0, 0.0, 0.005);
        let c = fit(&pts, &seed(0.0, 0.0, 0.3)).cylinder.expect("cylinder");
        assert!(c.lean_deg < 0.3, "{c:?}");
        assert!((c.r - 0.3).abs() < 0.003 && c.x.hypot(c.y) < 0.005, "{c:?}");
        assert!((c.axis[2] - 1.0).abs() < 1e-4);
    }

    #[test]
    fn too_few_points_or_slices_are_rejected_with_a_reason() {
        let pts = leaning(0.0, 0.0, 0.2, 5.0, 0.0, 0.0);
        let st = fit(&pts[..20], &seed(0.0, 0.0, 0.2));
        assert_eq!(st.reason, Some(CylinderReason::TooFewPoints));
        assert!(st.cylinder.is_none());
        // only the breast-height band: a single slice
        let band: Vec<StackPoint> = pts.iter().copied().filter(|q| (1.9..2.1).contains(&q.hag)).collect();
        assert!(band.len() >= 30);
        let st = fit(&band, &seed(0.0, 0.0, 0.2));
        assert_eq!(st.reason, Some(CylinderReason::TooFewSlices), "{st:?}");
    }

    #[test]
    fn a_stem_leaning_past_the_limit_is_rejected() {
        let pts = leaning(0.0, 0.0, 0.2, 25.0, 90.0, 0.0);
        let p = CylinderParams { max_lean_deg: 20.0, ..Default::default() };
        let st = fit_stack(0, &seed(0.0, 0.0, 0.2), 2.0, 2.0, &pts, &p);
        assert_eq!(st.reason, Some(CylinderReason::TooLeaning), "{st:?}");
    }

    #[test]
    fn leaning_stem_through_the_whole_pipeline() {
        use crate::io::cloud::Cloud;
        use crate::lidar::{run, stem_leans, StemParams};
        // flat ground on 10 x 10 m and one stem leaning 10 degrees towards +y, from 0.2 to 3.8 m
        let mut pts: Vec<[f64; 3]> = Vec::new();
        for i in 0..40 {
            for j in 0..40 {
                pts.push([i as f64 * 0.25, j as f64 * 0.25, 0.0]);
            }
        }
        let (l, r) = (10f64.to_radians(), 0.18);
        for k in 0..120 {
            let s = 0.2 / l.cos() + k as f64 * 0.03;
            for j in 0..60 {
                let t = j as f64 * std::f64::consts::TAU / 60.0;
                // axis (5, 5 + tan(l) (z - 2), z); e1 = x, e2 = (0, cos l, -sin l)
                let (x, y, z) = (
                    5.0 + r * t.cos(),
                    5.0 - 2.0 * l.tan() + s * l.sin() + r * t.sin() * l.cos(),
                    s * l.cos() - r * t.sin() * l.sin(),
                );
                if z > 0.1 {
                    pts.push([x, y, z]);
                }
            }
        }
        let cloud = Cloud::from_world(&pts);
        let p = StemParams { fit: StemFit::Cylinder, ..Default::default() };
        let st = run(&cloud, &p).unwrap();
        assert_eq!(st.stems.stems.len(), 1, "{:?}", st.candidates);
        let (lean, az) = stem_leans(&st)[0].expect("a cylinder");
        let s = &st.stems.stems[0];
        assert!((lean - 10.0).abs() < 0.1 && (az - 90.0).abs() < 0.5, "lean {lean} az {az}");
        assert!((s.radius_m - r).abs() < 1e-3 && (s.x - 5.0).abs() < 1e-3 && (s.y - 5.0).abs() < 1e-3, "{s:?}");
        let circle = run(&cloud, &StemParams::default()).unwrap();
        assert!(stem_leans(&circle)[0].is_none() && circle.cylinders.is_empty());
    }

    #[test]
    fn line_through_slice_centres() {
        let sc = |z: f64, x: f64, y: f64| SliceCircle { z, circle: seed(x, y, 0.1) };
        let l = line_through(&[sc(1.0, 0.0, 1.0), sc(2.0, 0.5, 1.0), sc(3.0, 1.0, 1.0)], 2.0).unwrap();
        assert!((l[0] - 0.5).abs() < 1e-12 && (l[1] - 1.0).abs() < 1e-12);
        assert!((l[2] - 0.5).abs() < 1e-12 && l[3].abs() < 1e-12);
        assert!(line_through(&[sc(1.0, 0.0, 0.0)], 0.0).is_none());
    }
}
