//! Robot paths: polygonal paths, poses every 0.5 m, and odometry with drift.
//!
//! 1. A path is a closed polygon of random vertices inside the world (kept `margin_m` from
//!    the edges), like the thesis's 10 polygonal paths.
//! 2. It is sampled every `spacing_m`; the heading follows the current segment.
//! 3. Poses that would put the robot inside a stem are pushed sideways (perpendicular to
//!    the path) until they clear every stem by `clearance_m`.
//! 4. Odometry: the true increments between poses in the previous robot frame, with noise
//!    proportional to the distance travelled plus a heading drift; integrating them from the
//!    true start gives the dead-reckoned track a robot would have without fixes.
//!
//! Headings are counter-clockwise from east in degrees (the robot's x axis); CSV files hold
//! world easting/northing.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

use super::noise::hash64;
use super::world::World;
use crate::error::{Error, Result};
use crate::io::csv_table::CsvTable;
use crate::io::maps::write_atomic;
use crate::matching::geom::Pose2;

/// Sideways nudge step when a pose collides with a stem, metres.
const NUDGE_STEP_M: f64 = 0.25;
/// Largest sideways nudge tried, metres.
const MAX_NUDGE_M: f64 = 4.0;
/// Header of a path CSV.
pub const PATH_CSV_HEADER: &str = "path,pose,easting,northing,heading_deg";

/// A named sequence of poses.
#[derive(Debug, Clone, PartialEq)]
pub struct RobotPath {
    /// Path name (`path01`, `path02`, ... for generated paths).
    pub name: String,
    /// Poses in travel order.
    pub poses: Vec<Pose2>,
}

/// Path generation parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PathParams {
    /// Seed (default 11; combined with the world seed).
    pub seed: u64,
    /// Number of paths (default 1).
    pub count: usize,
    /// Polygon vertices per path (default 5).
    pub vertices: usize,
    /// Poses per path, 0 = one full loop (default 60 poses = 30 m).
    pub poses: usize,
    /// Distance between poses (default 0.5 m).
    pub spacing_m: f64,
    /// Distance kept from the world's edges (default 30 m, about the scanner's useful range).
    pub margin_m: f64,
    /// Minimum distance from the robot to a stem surface (default 0.4 m).
    pub clearance_m: f64,
}

impl Default for PathParams {
    fn default() -> Self {
        PathParams { seed: 11, count: 1, vertices: 5, poses: 60, spacing_m: 0.5, margin_m: 30.0, clearance_m: 0.4 }
    }
}

/// Odometry noise parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OdometryParams {
    /// Translation noise per metre travelled, 1 sigma, as a fraction (default 0.02).
    pub trans_noise_frac: f64,
    /// Heading noise per metre travelled, 1 sigma, degrees (default 0.5).
    pub heading_noise_deg_per_m: f64,
    /// Constant heading drift, degrees per metre (default 0.1).
    pub heading_bias_deg_per_m: f64,
    /// Seed (default 3).
    pub seed: u64,
}

impl Default for OdometryParams {
    fn default() -> Self {
        OdometryParams { trans_noise_frac: 0.02, heading_noise_deg_per_m: 0.5, heading_bias_deg_per_m: 0.1, seed: 3 }
    }
}

/// One odometry increment: motion since the previous pose, in the previous robot frame.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct OdometryStep {
    /// Forward motion, metres.
    pub dx_m: f64,
    /// Leftward motion, metres.
    pub dy_m: f64,
    /// Heading change, degrees.
    pub dheading_deg: f64,
}

/// Generates `p.count` paths in `world`.
pub fn generate_paths(world: &World, p: &PathParams) -> Result<Vec<RobotPath>> {
    let s = world.size_m();
    if 2.0 * p.margin_m >= s {
        return Err(Error::param(None, format!("path.margin_m {} leaves no room in a {s} m world", p.margin_m)));
    }
    if p.spacing_m.is_nan() || p.spacing_m <= 0.01 || p.vertices < 3 {
        return Err(Error::param(None, "path.spacing_m must be > 0.01 and path.vertices >= 3"));
    }
    let mut rng = ChaCha8Rng::seed_from_u64(hash64(world.params.seed, p.seed, 0xA7, 0));
    let stems = StemGrid::new(world);
    Ok((0..p.count)
        .map(|k| {
            let poly = random_polygon(&mut rng, p.vertices, p.margin_m, s - p.margin_m);
            let poses = sample_polygon(&poly, p.spacing_m, p.poses)
                .into_iter()
                .map(|(x, y, h)| {
                    let (x, y) = stems.clear(x, y, h, p.clearance_m);
                    let (e, n) = world.to_world(x, y);
                    Pose2::new(e, n, h)
                })
                .collect();
            RobotPath { name: format!("path{:02}", k + 1), poses }
        })
        .collect())
}

/// A star-shaped polygon around the centre of the allowed square (no self-crossings).
fn random_polygon(rng: &mut ChaCha8Rng, n: usize, lo: f64, hi: f64) -> Vec<(f64, f64)> {
    let (c, half) = (0.5 * (lo + hi), 0.5 * (hi - lo));
    let mut angles: Vec<f64> = (0..n).map(|_| rng.gen_range(0.0..std::f64::consts::TAU)).collect();
    angles.sort_by(f64::total_cmp);
    angles
        .into_iter()
        .map(|a| {
            let r = half * rng.gen_range(0.3..0.95);
            let (x, y) = (c + r * a.cos(), c + r * a.sin());
            (x.clamp(lo, hi), y.clamp(lo, hi))
        })
        .collect()
}

/// Samples a closed polygon every `spacing` metres: `(x, y, heading_rad)`; `max_poses`
/// 0 = one loop, otherwise exactly that many (looping again if needed).
pub fn sample_polygon(poly: &[(f64, f64)], spacing: f64, max_poses: usize) -> Vec<(f64, f64, f64)> {
    let n = poly.len();
    let seg_len: Vec<f64> = (0..n).map(|i| dist(poly[i], poly[(i + 1) % n])).collect();
    let perimeter: f64 = seg_len.iter().sum();
    if perimeter <= 0.0 {
        return Vec::new();
    }
    let count = if max_poses == 0 { (perimeter / spacing).floor() as usize } else { max_poses };
    let mut out = Vec::with_capacity(count);
    let (mut seg, mut start) = (0usize, 0.0);
    for k in 0..count {
        let s = (k as f64 * spacing) % perimeter;
        if s < start {
            (seg, start) = (0, 0.0);
        }
        while s >= start + seg_len[seg] && seg + 1 < n {
            start += seg_len[seg];
            seg += 1;
        }
        let (a, b) = (poly[seg], poly[(seg + 1) % n]);
        let f = if seg_len[seg] > 0.0 { (s - start) / seg_len[seg] } else { 0.0 };
        out.push((a.0 + f * (b.0 - a.0), a.1 + f * (b.1 - a.1), (b.1 - a.1).atan2(b.0 - a.0)));
    }
    out
}

fn dist(a: (f64, f64), b: (f64, f64)) -> f64 {
    (a.0 - b.0).hypot(a.1 - b.1)
}

/// Stems `(x, y, radius)` per coarse grid cell.
type StemCells = std::collections::HashMap<(i64, i64), Vec<(f64, f64, f64)>>;

/// Stems on a coarse grid for collision checks.
struct StemGrid {
    cell: f64,
    cells: StemCells,
}

impl StemGrid {
    const CELL_M: f64 = 5.0;
    fn new(world: &World) -> StemGrid {
        let mut cells: StemCells = Default::default();
        let mut add = |x: f64, y: f64, r: f64| {
            let k = ((x / Self::CELL_M).floor() as i64, (y / Self::CELL_M).floor() as i64);
            cells.entry(k).or_default().push((x, y, r));
        };
        for t in &world.trees {
            add(t.x, t.y, 0.5 * t.dbh_m);
        }
        for s in &world.saplings {
            add(s.x, s.y, s.radius_m);
        }
        StemGrid { cell: Self::CELL_M, cells }
    }
    fn collides(&self, x: f64, y: f64, clearance: f64) -> bool {
        let (ci, cj) = ((x / self.cell).floor() as i64, (y / self.cell).floor() as i64);
        (-1..=1).any(|a| {
            (-1..=1).any(|b| {
                self.cells
                    .get(&(ci + a, cj + b))
                    .is_some_and(|v| v.iter().any(|&(sx, sy, r)| (sx - x).hypot(sy - y) < r + clearance))
            })
        })
    }
    /// The nearest sideways offset of `(x, y)` that clears every stem.
    fn clear(&self, x: f64, y: f64, heading: f64, clearance: f64) -> (f64, f64) {
        let (nx, ny) = (-heading.sin(), heading.cos());
        let steps = (MAX_NUDGE_M / NUDGE_STEP_M) as i32;
        for k in 0..=steps {
            for sign in [1.0, -1.0] {
                let o = sign * k as f64 * NUDGE_STEP_M;
                if !self.collides(x + o * nx, y + o * ny, clearance) {
                    return (x + o * nx, y + o * ny);
                }
            }
        }
        (x, y)
    }
}

/// Wraps an angle in degrees into (-180, 180].
pub fn wrap_deg(a: f64) -> f64 {
    let w = a.rem_euclid(360.0);
    if w > 180.0 {
        w - 360.0
    } else {
        w
    }
}

/// The true increment from pose `a` to pose `b`, in `a`'s robot frame.
pub fn true_step(a: &Pose2, b: &Pose2) -> OdometryStep {
    let [dx_m, dy_m] = a.inverse_apply([b.e, b.n]);
    OdometryStep { dx_m, dy_m, dheading_deg: wrap_deg(b.heading_deg() - a.heading_deg()) }
}

/// Pose `a` moved by `step`.
pub fn apply_step(a: &Pose2, step: &OdometryStep) -> Pose2 {
    let (s, c) = a.theta.sin_cos();
    let (e, n) = (a.e + c * step.dx_m - s * step.dy_m, a.n + s * step.dx_m + c * step.dy_m);
    Pose2::from_deg(e, n, wrap_deg(a.heading_deg() + step.dheading_deg))
}

/// Noisy odometry along a path: one step per pose (the first is zero).
pub fn odometry(path: &RobotPath, p: &OdometryParams, path_index: u64) -> Vec<OdometryStep> {
    let mut rng = ChaCha8Rng::seed_from_u64(hash64(p.seed, path_index, 0x0D0, 0));
    let unit = Normal::new(0.0, 1.0).expect("unit normal");
    let mut out = vec![OdometryStep::default(); path.poses.len().min(1)];
    for w in path.poses.windows(2) {
        let t = true_step(&w[0], &w[1]);
        let d = t.dx_m.hypot(t.dy_m);
        let sig = p.trans_noise_frac * d;
        out.push(OdometryStep {
            dx_m: t.dx_m + sig * unit.sample(&mut rng),
            dy_m: t.dy_m + sig * unit.sample(&mut rng),
            dheading_deg: t.dheading_deg
                + p.heading_noise_deg_per_m * d.sqrt() * unit.sample(&mut rng)
                + p.heading_bias_deg_per_m * d,
        });
    }
    out
}

/// The dead-reckoned track: odometry integrated from the path's true first pose.
pub fn dead_reckon(path: &RobotPath, steps: &[OdometryStep]) -> Vec<Pose2> {
    let mut out: Vec<Pose2> = Vec::with_capacity(steps.len());
    for (k, s) in steps.iter().enumerate() {
        let p = if k == 0 { path.poses[0] } else { apply_step(&out[k - 1], s) };
        out.push(p);
    }
    out
}

/// Writes paths as CSV ([`PATH_CSV_HEADER`]).
pub fn write_paths(path: &std::path::Path, paths: &[RobotPath]) -> Result<()> {
    let mut s = format!("{PATH_CSV_HEADER}\n");
    for p in paths {
        for (i, q) in p.poses.iter().enumerate() {
            s.push_str(&format!("{},{i},{:.3},{:.3},{:.3}\n", p.name, q.e, q.n, q.heading_deg()));
        }
    }
    write_atomic(path, s.as_bytes())
}

/// Reads a path CSV: `easting,northing` required; `path` (name, default "path") and
/// `heading_deg` optional (missing headings follow the direction to the next pose).
pub fn read_paths(file: &std::path::Path) -> Result<Vec<RobotPath>> {
    let t = CsvTable::read(file)?;
    let (ce, cn) = (t.require(&["easting", "e"])?, t.require(&["northing", "n"])?);
    let ch = t.find(&["heading_deg", "heading"]);
    let cp = t.find(&["path"]);
    let mut paths: Vec<RobotPath> = Vec::new();
    for r in 0..t.len() {
        let name = cp.map(|c| t.text(r, c).to_string()).unwrap_or_else(|| "path".into());
        let h = t.number_or(r, ch, f64::NAN)?;
        let pose = Pose2::from_deg(t.number(r, ce)?, t.number(r, cn)?, h);
        match paths.last_mut() {
            Some(p) if p.name == name => p.poses.push(pose),
            _ => paths.push(RobotPath { name, poses: vec![pose] }),
        }
    }
    if paths.is_empty() {
        return Err(Error::format(file, "no poses (expected rows of easting,northing)"));
    }
    for p in &mut paths {
        fill_headings(&mut p.poses);
    }
    Ok(paths)
}

fn fill_headings(poses: &mut [Pose2]) {
    let n = poses.len();
    for i in 0..n {
        if poses[i].theta.is_finite() {
            continue;
        }
        let (a, b) = if i + 1 < n {
            (i, i + 1)
        } else if i > 0 {
            (i - 1, i)
        } else {
            (i, i)
        };
        let (de, dn) = (poses[b].e - poses[a].e, poses[b].n - poses[a].n);
        poses[i].theta = if de == 0.0 && dn == 0.0 { 0.0 } else { dn.atan2(de) };
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn polygon_sampling_spacing_and_heading() {
        let sq = [(0.0, 0.0), (10.0, 0.0), (10.0, 10.0), (0.0, 10.0)];
        let s = sample_polygon(&sq, 0.5, 0);
        assert_eq!(s.len(), 80);
        assert!((s[21].0 - 10.0).abs() < 1e-9 && (s[21].1 - 0.5).abs() < 1e-9);
        assert!((s[21].2 - std::f64::consts::FRAC_PI_2).abs() < 1e-9);
    }

    #[test]
    fn odometry_without_noise_reproduces_the_path() {
        let poses = sample_polygon(&[(0.0, 0.0), (10.0, 0.0), (5.0, 8.0)], 0.5, 0)
            .into_iter()
            .map(|(x, y, h)| Pose2::new(x, y, h))
            .collect();
        let path = RobotPath { name: "a".into(), poses };
        let p = OdometryParams {
            trans_noise_frac: 0.0,
            heading_noise_deg_per_m: 0.0,
            heading_bias_deg_per_m: 0.0,
            seed: 1,
        };
        let dr = dead_reckon(&path, &odometry(&path, &p, 0));
        for (a, b) in dr.iter().zip(&path.poses) {
            assert!((a.e - b.e).abs() < 1e-9 && (a.n - b.n).abs() < 1e-9);
        }
    }

    #[test]
    fn read_paths_fills_headings_and_names_bad_cells() {
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("p.csv");
        std::fs::write(&f, "easting,northing\n0,0\n0,1\n").unwrap();
        let p = read_paths(&f).unwrap();
        assert!((p[0].poses[0].heading_deg() - 90.0).abs() < 1e-9);
        std::fs::write(&f, "easting,northing\n0,x\n").unwrap();
        let e = read_paths(&f).unwrap_err().to_string();
        assert!(e.contains("p.csv") && e.contains("northing"), "{e}");
    }
}
