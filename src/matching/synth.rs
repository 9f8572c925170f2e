//! Small synthetic point worlds for the matching tests and benchmarks: trees as points, scans as
//! noisy subsets (independent of `sim`, whose [`crate::sim::world::World`] is a 3-D forest).
//!
//! 1. Forest: a Poisson number of trees (density per hectare) in a rectangle whose
//!    lower-left corner is at UTM-like coordinates, laid out ([`Layout`]) uniformly, in
//!    clumps (a Thomas process: Poisson parents, [`CLUMP_TREES`] trees per clump on average,
//!    Gaussian around the parent with [`CLUMP_SIGMA_M`]) or in planted rows (a random
//!    direction, rows [`ROW_SPACING_M`] apart or wider, even spacing along a row for the
//!    density, each tree jittered by [`ROW_JITTER_M`], [`ROW_GAP_FRACTION`] of the places
//!    empty).
//! 2. Map: each tree moved by N(0, sigma) per axis (the overhead detection error);
//!    [`with_map_errors`] then drops a fraction of the map trees (crowns the overhead image
//!    does not show) and adds false map trees uniform over the world.
//! 3. Scan: the true trees within `radius_m` of a pose, each missed with probability
//!    `miss_fraction`, moved by N(0, stem_sigma), plus false stems (a `false_fraction` of the
//!    reported stems) uniform in the disk, all rotated into the robot frame.

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal, Poisson};

use super::geom::Pose2;
use crate::map::{Constellation, MapTree, Stem, StemMap};

/// Lower-left corner of synthetic worlds (metres, UTM-like).
pub const ORIGIN: [f64; 2] = [500_000.0, 5_000_000.0];
/// Square metres per hectare.
const M2_PER_HA: f64 = 10_000.0;

/// A synthetic world: the true trees and the noisy overhead map of them.
#[derive(Debug, Clone)]
pub struct PointWorld {
    /// True tree positions (index = map tree index).
    pub truth: Vec<[f64; 2]>,
    /// The overhead map (in `truth`'s order until [`with_map_errors`] drops and adds trees).
    pub map: Constellation,
    /// Width and height, metres.
    pub size_m: [f64; 2],
}

/// How a scan is made.
#[derive(Debug, Clone, PartialEq)]
pub struct PointScanParams {
    /// Trees within this range of the robot are seen, metres.
    pub radius_m: f64,
    /// Probability that a tree in range is missed.
    pub miss_fraction: f64,
    /// Fraction of the reported stems that are false.
    pub false_fraction: f64,
    /// Stem position noise per axis, metres.
    pub stem_sigma_m: f64,
}

impl Default for PointScanParams {
    fn default() -> Self {
        PointScanParams { radius_m: 15.0, miss_fraction: 0.3, false_fraction: 0.3, stem_sigma_m: 0.03 }
    }
}

/// A scan with its truth.
#[derive(Debug, Clone)]
pub struct PointScan {
    /// Stems in the robot frame.
    pub stems: StemMap,
    /// The true pose.
    pub pose: Pose2,
    /// The map tree of each stem (`None` for false stems).
    pub tree: Vec<Option<usize>>,
}

/// How the trees of a synthetic forest are laid out (module docs, step 1).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Layout {
    /// Uniform (a Poisson process).
    Uniform,
    /// Clumps of trees (a Thomas process).
    Clumped,
    /// Planted rows.
    Rows,
}

impl Layout {
    /// Its name in tables.
    pub fn as_str(self) -> &'static str {
        match self {
            Layout::Uniform => "uniform",
            Layout::Clumped => "clumped",
            Layout::Rows => "rows",
        }
    }
}

/// Mean trees per clump of [`Layout::Clumped`].
pub const CLUMP_TREES: f64 = 12.0;
/// Spread of a clump around its parent, metres per axis.
pub const CLUMP_SIGMA_M: f64 = 2.0;
/// Narrowest row spacing of [`Layout::Rows`], metres (denser stands plant closer in the row).
pub const ROW_SPACING_M: f64 = 3.0;
/// Planting error of a row tree, metres per axis.
pub const ROW_JITTER_M: f64 = 0.25;
/// Planting places left empty in rows.
pub const ROW_GAP_FRACTION: f64 = 0.1;

/// Step 1-2 of the module docs, uniform trees.
pub fn world(size_m: [f64; 2], density_per_ha: f64, map_sigma_m: f64, rng: &mut ChaCha8Rng) -> PointWorld {
    world_laid_out(Layout::Uniform, size_m, density_per_ha, map_sigma_m, rng)
}

/// Step 1-2 of the module docs.
pub fn world_laid_out(
    layout: Layout,
    size_m: [f64; 2],
    density_per_ha: f64,
    map_sigma_m: f64,
    rng: &mut ChaCha8Rng,
) -> PointWorld {
    let truth = match layout {
        Layout::Uniform => uniform_trees(size_m, density_per_ha, rng),
        Layout::Clumped => clumped_trees(size_m, density_per_ha, rng),
        Layout::Rows => row_trees(size_m, density_per_ha, rng),
    };
    let noise = Normal::new(0.0, map_sigma_m.max(0.0)).expect("sigma >= 0");
    let trees = truth.iter().map(|t| MapTree::at(t[0] + noise.sample(rng), t[1] + noise.sample(rng))).collect();
    PointWorld { truth, map: Constellation { crs: None, trees }, size_m }
}

/// `w` with each map tree dropped with probability `missing_fraction` and false map trees,
/// `false_fraction` of the true count, added uniform over the world (module docs, step 2).
/// The map's order no longer follows `truth`; scans still name the true tree of each stem.
pub fn with_map_errors(w: PointWorld, missing_fraction: f64, false_fraction: f64, rng: &mut ChaCha8Rng) -> PointWorld {
    let mut trees: Vec<MapTree> = w.map.trees.into_iter().filter(|_| rng.gen::<f64>() >= missing_fraction).collect();
    let n_false = (false_fraction.max(0.0) * w.truth.len() as f64).round() as usize;
    for _ in 0..n_false {
        trees.push(MapTree::at(ORIGIN[0] + rng.gen::<f64>() * w.size_m[0], ORIGIN[1] + rng.gen::<f64>() * w.size_m[1]));
    }
    PointWorld { map: Constellation { crs: w.map.crs, trees }, ..w }
}

fn poisson(lambda: f64, rng: &mut ChaCha8Rng) -> usize {
    Poisson::new(lambda.max(1e-9)).map(|d| d.sample(rng) as usize).unwrap_or(0)
}

fn uniform_trees(size_m: [f64; 2], density_per_ha: f64, rng: &mut ChaCha8Rng) -> Vec<[f64; 2]> {
    let n = poisson(density_per_ha * size_m[0] * size_m[1] / M2_PER_HA, rng);
    (0..n).map(|_| [ORIGIN[0] + rng.gen::<f64>() * size_m[0], ORIGIN[1] + rng.gen::<f64>() * size_m[1]]).collect()
}

/// Thomas process; children outside the rectangle are dropped, parents reach a clump's
/// spread beyond it so the edges are as dense as the middle.
fn clumped_trees(size_m: [f64; 2], density_per_ha: f64, rng: &mut ChaCha8Rng) -> Vec<[f64; 2]> {
    let pad = 3.0 * CLUMP_SIGMA_M;
    let outer = [size_m[0] + 2.0 * pad, size_m[1] + 2.0 * pad];
    let parents = poisson(density_per_ha / CLUMP_TREES * outer[0] * outer[1] / M2_PER_HA, rng);
    let spread = Normal::new(0.0, CLUMP_SIGMA_M).expect("sigma > 0");
    let mut out = Vec::new();
    for _ in 0..parents {
        let c = [rng.gen::<f64>() * outer[0] - pad, rng.gen::<f64>() * outer[1] - pad];
        for _ in 0..poisson(CLUMP_TREES, rng) {
            let p = [c[0] + spread.sample(rng), c[1] + spread.sample(rng)];
            if (0.0..size_m[0]).contains(&p[0]) && (0.0..size_m[1]).contains(&p[1]) {
                out.push([ORIGIN[0] + p[0], ORIGIN[1] + p[1]]);
            }
        }
    }
    out
}

/// Planted rows in a random direction over the rectangle.
fn row_trees(size_m: [f64; 2], density_per_ha: f64, rng: &mut ChaCha8Rng) -> Vec<[f64; 2]> {
    let per_place = M2_PER_HA / (density_per_ha.max(1e-6) / (1.0 - ROW_GAP_FRACTION));
    let row = per_place.sqrt().max(ROW_SPACING_M);
    let along = per_place / row;
    let (s, c) = (rng.gen::<f64>() * std::f64::consts::PI).sin_cos();
    let jitter = Normal::new(0.0, ROW_JITTER_M).expect("sigma > 0");
    let half = 0.5 * size_m[0].hypot(size_m[1]);
    let centre = [0.5 * size_m[0], 0.5 * size_m[1]];
    let (rows, places) = ((2.0 * half / row).ceil() as i64, (2.0 * half / along).ceil() as i64);
    let mut out = Vec::new();
    for i in 0..=rows {
        let v = -half + i as f64 * row;
        for j in 0..=places {
            let u = -half + j as f64 * along;
            let p = [centre[0] + u * c - v * s + jitter.sample(rng), centre[1] + u * s + v * c + jitter.sample(rng)];
            let inside = (0.0..size_m[0]).contains(&p[0]) && (0.0..size_m[1]).contains(&p[1]);
            if inside && rng.gen::<f64>() >= ROW_GAP_FRACTION {
                out.push([ORIGIN[0] + p[0], ORIGIN[1] + p[1]]);
            }
        }
    }
    out
}

/// A uniformly random pose at least `margin_m` inside the world, any heading.
pub fn random_pose(w: &PointWorld, margin_m: f64, rng: &mut ChaCha8Rng) -> Pose2 {
    let span = |s: f64| (s - 2.0 * margin_m).max(0.0);
    Pose2::new(
        ORIGIN[0] + margin_m + rng.gen::<f64>() * span(w.size_m[0]),
        ORIGIN[1] + margin_m + rng.gen::<f64>() * span(w.size_m[1]),
        rng.gen::<f64>() * std::f64::consts::TAU,
    )
}

/// Step 3 of the module docs (stems shuffled so their order carries no information).
pub fn scan(w: &PointWorld, pose: Pose2, p: &PointScanParams, rng: &mut ChaCha8Rng) -> PointScan {
    let noise = Normal::new(0.0, p.stem_sigma_m.max(0.0)).expect("sigma >= 0");
    let mut items: Vec<([f64; 2], Option<usize>)> = Vec::new();
    for (i, t) in w.truth.iter().enumerate() {
        if (t[0] - pose.e).hypot(t[1] - pose.n) > p.radius_m || rng.gen::<f64>() < p.miss_fraction {
            continue;
        }
        let local = pose.inverse_apply(*t);
        items.push(([local[0] + noise.sample(rng), local[1] + noise.sample(rng)], Some(i)));
    }
    let f = p.false_fraction.clamp(0.0, 0.95);
    let n_false = (items.len() as f64 * f / (1.0 - f)).round() as usize;
    for _ in 0..n_false {
        let r = p.radius_m * rng.gen::<f64>().sqrt();
        let a = rng.gen::<f64>() * std::f64::consts::TAU;
        items.push(([r * a.cos(), r * a.sin()], None));
    }
    for k in (1..items.len()).rev() {
        items.swap(k, rng.gen_range(0..=k));
    }
    PointScan {
        stems: StemMap { stems: items.iter().map(|x| Stem::at(x.0[0], x.0[1])).collect() },
        pose,
        tree: items.iter().map(|x| x.1).collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::matching::kd::TreeIndex;
    use rand::SeedableRng;

    /// Mean nearest-neighbour distance over the expected one of a uniform layout of the same
    /// density (Clark-Evans R: 1 uniform, below 1 clumped, above 1 regular), away from the
    /// edges.
    fn clark_evans(trees: &[[f64; 2]], size: f64) -> f64 {
        let idx = TreeIndex::new(trees.to_vec());
        let inner: Vec<&[f64; 2]> = trees
            .iter()
            .filter(|t| (0..2).all(|k| (t[k] - ORIGIN[k] - size / 2.0).abs() < size / 2.0 - 20.0))
            .collect();
        let nn: f64 = inner
            .iter()
            .map(|t| idx.within(**t, 20.0).into_iter().filter(|x| x.1 > 0.0).map(|x| x.1).fold(f64::INFINITY, f64::min))
            .sum::<f64>()
            / inner.len() as f64;
        let rho = trees.len() as f64 / (size * size);
        nn / (0.5 / rho.sqrt())
    }

    #[test]
    fn layouts_keep_the_density_and_differ_in_spacing() {
        let size = 200.0;
        for (layout, lo, hi) in [(Layout::Uniform, 0.9, 1.1), (Layout::Clumped, 0.0, 0.85), (Layout::Rows, 1.2, 3.0)] {
            for density in [200.0, 1500.0] {
                let mut rng = ChaCha8Rng::seed_from_u64(9);
                let w = world_laid_out(layout, [size, size], density, 0.0, &mut rng);
                let got = w.truth.len() as f64 / (size * size / M2_PER_HA);
                assert!((got / density - 1.0).abs() < 0.1, "{layout:?} at {density}/ha: {got:.0}/ha");
                assert!(w.truth.iter().all(|t| (0..2).all(|k| (0.0..size).contains(&(t[k] - ORIGIN[k])))));
                let r = clark_evans(&w.truth, size);
                assert!((lo..hi).contains(&r), "{layout:?} at {density}/ha: Clark-Evans R {r:.2}");
            }
        }
    }
}
