//! Tracking: a Kalman filter over position fixes and odometry, then an RTS smoother.
//!
//! 1. Nodes are the odometry rows; row `k` is the motion `(dx, dy, dheading)` in the robot
//!    frame of node `k - 1` (the first row's motion is ignored).
//! 2. Each fix is attached to the node nearest in time (within `time_tolerance_s`).
//! 3. Forward extended Kalman filter over `(easting, northing, heading)`: start at the
//!    first node with a fix (state and covariance of that fix); predict with odometry
//!    (noise grows with the distance moved); update with each fix using the fix's own
//!    covariance plus floors (`fix_sigma_floor_m`, `fix_heading_floor_deg`), unless its
//!    Mahalanobis distance squared exceeds `gate_chi2` (gated).
//! 4. Rauch-Tung-Striebel smoother backwards over the filtered states. The smoother uses
//!    future fixes too, so it has no lag: the along-track error has zero mean (the thesis's
//!    DKF lagged, section 6.5).
//!
//! File formats (CSV with a header; extra columns ignored):
//! - odometry: `t,dx,dy,dheading_deg` (seconds, metres, metres, degrees CCW).
//! - fixes: `t,easting,northing,heading_deg,cov_ee,cov_en,cov_eh,cov_nn,cov_nh,cov_hh`
//!   and optional `status` (rows other than `fix` are skipped); covariance in m², m·deg, deg².
//! - track: `t,easting,northing,heading_deg,cov_ee,cov_en,cov_eh,cov_nn,cov_nh,cov_hh,fix`
//!   where `fix` is `used`, `gated` or `none`.

use std::path::Path;

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::io::csv_table::CsvTable;
use crate::matching::geom::{wrap_angle, Pose2};
use crate::matching::{Fix, Status};

/// Degrees per radian.
const DEG: f64 = 180.0 / std::f64::consts::PI;
/// Header of the track CSV.
pub const TRACK_CSV_HEADER: &str = "t,easting,northing,heading_deg,cov_ee,cov_en,cov_eh,cov_nn,cov_nh,cov_hh,fix";
/// Covariance column names, row-major upper triangle.
const COV_COLS: [&str; 6] = ["cov_ee", "cov_en", "cov_eh", "cov_nn", "cov_nh", "cov_hh"];

/// Tracking parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrackParams {
    /// Odometry translation noise per metre moved (1 sigma fraction, default 0.03).
    pub odo_sigma_frac: f64,
    /// Odometry translation noise per step, metres (default 0.02).
    pub odo_sigma_floor_m: f64,
    /// Odometry heading noise per metre moved, degrees (default 0.5).
    pub odo_heading_deg_per_m: f64,
    /// Odometry heading noise per step, degrees (default 0.1).
    pub odo_heading_floor_deg: f64,
    /// Reject fixes whose Mahalanobis distance squared exceeds this (default 16.27 =
    /// chi-square, 3 dof, 99.9 %).
    pub gate_chi2: f64,
    /// A fix belongs to the node nearest in time within this, seconds (default 0.5).
    pub time_tolerance_s: f64,
    /// Added in quadrature to each fix's position sigma, metres (default 0.5): a fix's
    /// covariance comes from its residuals and misses the map's own local error.
    pub fix_sigma_floor_m: f64,
    /// Added in quadrature to each fix's heading sigma, degrees (default 1).
    pub fix_heading_floor_deg: f64,
    /// Online tracking only: after this many fixes gated in a row, restart the filter at
    /// the latest fix (the filter, not the matcher, is then the one that is lost; default 5).
    pub reset_after_gated: usize,
}

impl Default for TrackParams {
    fn default() -> Self {
        TrackParams {
            odo_sigma_frac: 0.03,
            odo_sigma_floor_m: 0.02,
            odo_heading_deg_per_m: 0.5,
            odo_heading_floor_deg: 0.1,
            gate_chi2: 16.27,
            time_tolerance_s: 0.5,
            fix_sigma_floor_m: 0.5,
            fix_heading_floor_deg: 1.0,
            reset_after_gated: 5,
        }
    }
}

/// One odometry increment.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Odometry {
    /// Time of the node, seconds.
    pub t: f64,
    /// Forward motion since the previous node, robot frame of that node, metres.
    pub dx: f64,
    /// Leftward motion, metres.
    pub dy: f64,
    /// Heading change, degrees counter-clockwise.
    pub dheading_deg: f64,
}

/// A fix with a time stamp (heading and covariance as in [`crate::matching::Fix`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TimedFix {
    /// Time, seconds.
    pub t: f64,
    /// Easting, metres.
    pub easting: f64,
    /// Northing, metres.
    pub northing: f64,
    /// Heading, degrees CCW from east.
    pub heading_deg: f64,
    /// Covariance over (e m, n m, heading deg).
    pub covariance: [[f64; 3]; 3],
}

impl TimedFix {
    /// A matcher's fix at time `t`, when it is a fix whose pose and covariance are all finite
    /// (what a filter can take).
    pub fn of(fix: &Fix, t: f64) -> Option<TimedFix> {
        let covariance = fix.covariance.filter(|c| c.iter().flatten().all(|v| v.is_finite()))?;
        let (easting, northing, heading_deg) = (fix.easting?, fix.northing?, fix.heading_deg?);
        (fix.status == Status::Fix).then_some(TimedFix { t, easting, northing, heading_deg, covariance })
    }
    /// The fix's pose.
    pub fn pose(&self) -> Pose2 {
        Pose2::from_deg(self.easting, self.northing, self.heading_deg)
    }
}

/// How a node used its fix.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FixUse {
    /// No fix at this node.
    None,
    /// A fix was applied.
    Used,
    /// A fix was rejected by the gate.
    Gated,
}

/// One node of a track.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackPoint {
    /// Time, seconds.
    pub t: f64,
    /// Easting, metres.
    pub easting: f64,
    /// Northing, metres.
    pub northing: f64,
    /// Heading, degrees CCW from east, [0, 360).
    pub heading_deg: f64,
    /// Covariance over (e m, n m, heading deg).
    pub covariance: [[f64; 3]; 3],
    /// What happened to this node's fix.
    pub fix: FixUse,
}

/// Filter and smoother output.
#[derive(Debug, Clone, PartialEq)]
pub struct Track {
    /// Forward-filtered nodes (from the first node with a fix).
    pub filtered: Vec<TrackPoint>,
    /// Smoothed nodes (same nodes).
    pub smoothed: Vec<TrackPoint>,
    /// Fixes applied.
    pub used: usize,
    /// Fixes rejected by the gate.
    pub gated: usize,
    /// Fixes not attached to any node (time too far from every node).
    pub unattached: usize,
}

type M3 = Matrix3<f64>;
type V3 = Vector3<f64>;

/// Degrees <-> radians scaling of a covariance over (e, n, heading).
fn cov_scale(c: &M3, heading_factor: f64) -> M3 {
    let s = M3::from_diagonal(&V3::new(1.0, 1.0, heading_factor));
    s * c * s
}

fn to_m3(c: &[[f64; 3]; 3]) -> M3 {
    M3::from_fn(|i, j| c[i][j])
}

fn to_arr(c: &M3) -> [[f64; 3]; 3] {
    [0, 1, 2].map(|i| [0, 1, 2].map(|j| c[(i, j)]))
}

/// State transition and its Jacobian for one odometry step.
fn motion(x: &V3, o: &Odometry) -> (V3, M3) {
    let (s, c) = x[2].sin_cos();
    let nx =
        V3::new(x[0] + c * o.dx - s * o.dy, x[1] + s * o.dx + c * o.dy, wrap_angle(x[2] + o.dheading_deg.to_radians()));
    let mut f = M3::identity();
    f[(0, 2)] = -s * o.dx - c * o.dy;
    f[(1, 2)] = c * o.dx - s * o.dy;
    (nx, f)
}

fn process_noise(o: &Odometry, p: &TrackParams) -> M3 {
    let d = o.dx.hypot(o.dy);
    let st = p.odo_sigma_frac * d + p.odo_sigma_floor_m;
    let sh = (p.odo_heading_deg_per_m * d + p.odo_heading_floor_deg).to_radians();
    M3::from_diagonal(&V3::new(st * st, st * st, sh * sh))
}

/// Fix attached to each node.
fn attach(odom: &[Odometry], fixes: &[TimedFix], tol: f64) -> (Vec<Option<TimedFix>>, usize) {
    let mut at: Vec<Option<TimedFix>> = vec![None; odom.len()];
    let mut unattached = 0;
    for f in fixes {
        let k = odom.partition_point(|o| o.t < f.t);
        let cand = [k.checked_sub(1), (k < odom.len()).then_some(k)];
        let best =
            cand.into_iter().flatten().min_by(|&a, &b| (odom[a].t - f.t).abs().total_cmp(&(odom[b].t - f.t).abs()));
        match best {
            Some(b) if (odom[b].t - f.t).abs() <= tol => at[b] = Some(*f),
            _ => unattached += 1,
        }
    }
    (at, unattached)
}

fn point(t: f64, x: &V3, p: &M3, fix: FixUse) -> TrackPoint {
    TrackPoint {
        t,
        easting: x[0],
        northing: x[1],
        heading_deg: (x[2] * DEG).rem_euclid(360.0),
        covariance: to_arr(&cov_scale(p, DEG)),
        fix,
    }
}

/// A fix's covariance (radians) with the floors of `p` added.
fn fix_cov(f: &TimedFix, p: &TrackParams) -> M3 {
    let (s, h) = (p.fix_sigma_floor_m.powi(2), p.fix_heading_floor_deg.to_radians().powi(2));
    cov_scale(&to_m3(&f.covariance), 1.0 / DEG) + M3::from_diagonal(&V3::new(s, s, h))
}

/// One Kalman update with a fix; `None` if gated or singular.
fn update(x: &V3, p: &M3, f: &TimedFix, tp: &TrackParams, inflation: f64) -> Option<(V3, M3)> {
    let r = fix_cov(f, tp) * inflation.max(1.0);
    let gate = tp.gate_chi2;
    let z = V3::new(f.easting, f.northing, f.heading_deg.to_radians());
    let y = V3::new(z[0] - x[0], z[1] - x[1], wrap_angle(z[2] - x[2]));
    let s_inv = (p + r).try_inverse()?;
    if (y.transpose() * s_inv * y)[0] > gate {
        return None;
    }
    let k = p * s_inv;
    let nx = x + k * y;
    let np = (M3::identity() - k) * p;
    Some((V3::new(nx[0], nx[1], wrap_angle(nx[2])), 0.5 * (np + np.transpose())))
}

/// The online extended Kalman filter of step 3, over (easting, northing, heading) in the map
/// frame: what a robot runs live (and [`track`] runs before smoothing).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Filter {
    x: V3,
    p: M3,
}

impl Filter {
    /// Starts at a fix (or any pose with a covariance in m², m·deg, deg²), with the floors of `p`.
    pub fn from_fix(f: &TimedFix, p: &TrackParams) -> Filter {
        Filter { x: V3::new(f.easting, f.northing, wrap_angle(f.heading_deg.to_radians())), p: fix_cov(f, p) }
    }
    /// Predicts one odometry step; returns the motion Jacobian (for the smoother).
    pub fn predict(&mut self, o: &Odometry, p: &TrackParams) -> Matrix3<f64> {
        let (nx, f) = motion(&self.x, o);
        self.p = f * self.p * f.transpose() + process_noise(o, p);
        self.x = nx;
        f
    }
    /// Updates with a fix unless it fails the chi-square gate; says which.
    pub fn update(&mut self, f: &TimedFix, p: &TrackParams) -> FixUse {
        self.update_inflated(f, p, 1.0)
    }
    /// [`Filter::update`] with the fix's covariance (floors included) times `inflation`
    /// (at least 1): a fix whose errors it shares with the fixes before it.
    pub fn update_inflated(&mut self, f: &TimedFix, p: &TrackParams, inflation: f64) -> FixUse {
        match update(&self.x, &self.p, f, p, inflation) {
            Some((x, p)) => {
                (self.x, self.p) = (x, p);
                FixUse::Used
            }
            None => FixUse::Gated,
        }
    }
    /// The state as a track node at time `t`.
    pub fn point(&self, t: f64, fix: FixUse) -> TrackPoint {
        point(t, &self.x, &self.p, fix)
    }
    /// 1-sigma position uncertainty (square root of the larger eigenvalue), metres.
    pub fn sigma_m(&self) -> f64 {
        let (a, b, c) = (self.p[(0, 0)], self.p[(0, 1)], self.p[(1, 1)]);
        (0.5 * (a + c) + (0.25 * (a - c).powi(2) + b * b).sqrt()).max(0.0).sqrt()
    }
    /// 1-sigma heading uncertainty, degrees.
    pub fn heading_sigma_deg(&self) -> f64 {
        self.p[(2, 2)].max(0.0).sqrt() * DEG
    }
}

/// Runs steps 1-4 of the module docs. Odometry must be sorted by time.
pub fn track(odom: &[Odometry], fixes: &[TimedFix], p: &TrackParams) -> Result<Track> {
    if odom.windows(2).any(|w| w[1].t < w[0].t) {
        return Err(Error::Invalid("odometry rows are not sorted by time".into()));
    }
    let valid: Vec<TimedFix> = fixes
        .iter()
        .filter(|f| f.easting.is_finite() && f.northing.is_finite() && f.heading_deg.is_finite())
        .filter(|f| f.covariance.iter().flatten().all(|v| v.is_finite()))
        .copied()
        .collect();
    let (at, unattached) = attach(odom, &valid, p.time_tolerance_s);
    let Some(start) = at.iter().position(|f| f.is_some()) else {
        return Ok(Track { filtered: vec![], smoothed: vec![], used: 0, gated: 0, unattached });
    };
    let mut filt = Filter::from_fix(&at[start].expect("start has a fix"), p);
    let (mut xs_f, mut ps_f) = (vec![filt.x], vec![filt.p]);
    let (mut xs_p, mut ps_p, mut fs) = (vec![filt.x], vec![filt.p], vec![M3::identity()]);
    let mut uses = vec![FixUse::Used];
    for k in start + 1..odom.len() {
        fs.push(filt.predict(&odom[k], p));
        xs_p.push(filt.x);
        ps_p.push(filt.p);
        uses.push(at[k].as_ref().map_or(FixUse::None, |fx| filt.update(fx, p)));
        xs_f.push(filt.x);
        ps_f.push(filt.p);
    }
    let used = uses.iter().filter(|u| **u == FixUse::Used).count();
    let gated = uses.iter().filter(|u| **u == FixUse::Gated).count();
    let (xs_s, ps_s) = smooth(&xs_f, &ps_f, &xs_p, &ps_p, &fs);
    let ts: Vec<f64> = odom[start..].iter().map(|o| o.t).collect();
    let mk = |xs: &[V3], ps: &[M3]| -> Vec<TrackPoint> {
        (0..xs.len()).map(|i| point(ts[i], &xs[i], &ps[i], uses[i])).collect()
    };
    Ok(Track { filtered: mk(&xs_f, &ps_f), smoothed: mk(&xs_s, &ps_s), used, gated, unattached })
}

/// Rauch-Tung-Striebel backward pass.
fn smooth(xf: &[V3], pf: &[M3], xp: &[V3], pp: &[M3], fs: &[M3]) -> (Vec<V3>, Vec<M3>) {
    let n = xf.len();
    let mut xs = xf.to_vec();
    let mut ps = pf.to_vec();
    for k in (0..n.saturating_sub(1)).rev() {
        let Some(pinv) = pp[k + 1].try_inverse() else { continue };
        let c = pf[k] * fs[k + 1].transpose() * pinv;
        let mut d = xs[k + 1] - xp[k + 1];
        d[2] = wrap_angle(d[2]);
        let nx = xf[k] + c * d;
        xs[k] = V3::new(nx[0], nx[1], wrap_angle(nx[2]));
        let np = pf[k] + c * (ps[k + 1] - pp[k + 1]) * c.transpose();
        ps[k] = 0.5 * (np + np.transpose());
    }
    (xs, ps)
}

/// Reads an odometry CSV (see the module docs).
pub fn read_odometry(path: &Path) -> Result<Vec<Odometry>> {
    let t = CsvTable::read(path)?;
    let c = [
        t.require(&["t", "time"])?,
        t.require(&["dx"])?,
        t.require(&["dy"])?,
        t.require(&["dheading_deg", "dheading"])?,
    ];
    let mut v = Vec::with_capacity(t.len());
    for r in 0..t.len() {
        v.push(Odometry {
            t: t.number(r, c[0])?,
            dx: t.number(r, c[1])?,
            dy: t.number(r, c[2])?,
            dheading_deg: t.number(r, c[3])?,
        });
    }
    if v.windows(2).any(|w| w[1].t < w[0].t) {
        return Err(Error::format(path, "rows are not sorted by column 't'"));
    }
    Ok(v)
}

/// Reads a fixes CSV (see the module docs); rows with a `status` other than `fix` or with
/// empty cells are skipped.
pub fn read_fixes(path: &Path) -> Result<Vec<TimedFix>> {
    let t = CsvTable::read(path)?;
    let base =
        [t.require(&["t", "time"])?, t.require(&["easting"])?, t.require(&["northing"])?, t.require(&["heading_deg"])?];
    let cov: Vec<usize> = COV_COLS.iter().map(|n| t.require(&[n])).collect::<Result<_>>()?;
    let status = t.find(&["status"]);
    let mut v = Vec::new();
    for r in 0..t.len() {
        if status.is_some_and(|c| t.text(r, c) != "fix") || base.iter().chain(&cov).any(|&c| t.text(r, c).is_empty()) {
            continue;
        }
        let g = |c: usize| t.number(r, c);
        let u = [g(cov[0])?, g(cov[1])?, g(cov[2])?, g(cov[3])?, g(cov[4])?, g(cov[5])?];
        v.push(TimedFix {
            t: g(base[0])?,
            easting: g(base[1])?,
            northing: g(base[2])?,
            heading_deg: g(base[3])?,
            covariance: [[u[0], u[1], u[2]], [u[1], u[3], u[4]], [u[2], u[4], u[5]]],
        });
    }
    Ok(v)
}

/// Writes a track CSV with [`TRACK_CSV_HEADER`].
pub fn write_track(path: &Path, pts: &[TrackPoint]) -> Result<()> {
    let mut s = String::from(TRACK_CSV_HEADER);
    s.push('\n');
    for q in pts {
        let c = &q.covariance;
        let fix = match q.fix {
            FixUse::None => "none",
            FixUse::Used => "used",
            FixUse::Gated => "gated",
        };
        s.push_str(&format!(
            "{},{:.4},{:.4},{:.4},{:.6e},{:.6e},{:.6e},{:.6e},{:.6e},{:.6e},{fix}\n",
            q.t, q.easting, q.northing, q.heading_deg, c[0][0], c[0][1], c[0][2], c[1][1], c[1][2], c[2][2]
        ));
    }
    crate::io::maps::write_atomic(path, s.as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, Normal};

    /// A curving path: nodes every 1 s at 1 m/s, heading turning slowly.
    fn truth(n: usize) -> Vec<V3> {
        let mut v = vec![V3::new(500_000.0, 5_000_000.0, 0.3)];
        for k in 1..n {
            let (nx, _) =
                motion(&v[k - 1], &Odometry { t: 0.0, dx: 1.0, dy: 0.0, dheading_deg: 2.0 * (k as f64 * 0.05).sin() });
            v.push(nx);
        }
        v
    }

    fn simulate(seed: u64, n: usize, fix_every: usize, sigma_fix: f64) -> (Vec<V3>, Vec<Odometry>, Vec<TimedFix>) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let tr = truth(n);
        let (on, hn) = (Normal::new(0.0, 0.02).unwrap(), Normal::new(0.0, 0.3).unwrap());
        let fnoise = Normal::new(0.0, sigma_fix).unwrap();
        let mut odom = vec![Odometry { t: 0.0, dx: 0.0, dy: 0.0, dheading_deg: 0.0 }];
        for k in 1..n {
            let (a, b) = (tr[k - 1], tr[k]);
            let (s, c) = a[2].sin_cos();
            let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
            odom.push(Odometry {
                t: k as f64,
                dx: c * dx + s * dy + on.sample(&mut rng),
                dy: -s * dx + c * dy + on.sample(&mut rng),
                dheading_deg: wrap_angle(b[2] - a[2]).to_degrees() + hn.sample(&mut rng),
            });
        }
        let v = sigma_fix * sigma_fix;
        let fixes = (0..n)
            .step_by(fix_every)
            .map(|k| TimedFix {
                t: k as f64,
                easting: tr[k][0] + fnoise.sample(&mut rng),
                northing: tr[k][1] + fnoise.sample(&mut rng),
                heading_deg: tr[k][2].to_degrees() + Normal::new(0.0, 2.0).unwrap().sample(&mut rng),
                covariance: [[v, 0.0, 0.0], [0.0, v, 0.0], [0.0, 0.0, 4.0]],
            })
            .collect();
        (tr, odom, fixes)
    }

    /// (mean along, mean across, rmse) of track vs truth.
    fn errors(tr: &[V3], pts: &[TrackPoint]) -> (f64, f64, f64) {
        let (mut al, mut ac, mut ss) = (0.0, 0.0, 0.0);
        for (t, q) in tr.iter().zip(pts) {
            let (s, c) = t[2].sin_cos();
            let (dx, dy) = (q.easting - t[0], q.northing - t[1]);
            al += c * dx + s * dy;
            ac += -s * dx + c * dy;
            ss += dx * dx + dy * dy;
        }
        let n = pts.len() as f64;
        (al / n, ac / n, (ss / n).sqrt())
    }

    #[test]
    fn smoothed_track_has_no_bias_and_beats_raw_fixes() {
        let (mut sum_al, mut sum_ac, mut rs, mut rf) = (0.0, 0.0, 0.0, 0.0);
        let runs = 20;
        for seed in 0..runs {
            let (tr, odom, fixes) = simulate(seed, 300, 5, 1.0);
            let t = track(&odom, &fixes, &TrackParams::default()).unwrap();
            assert_eq!(t.smoothed.len(), 300);
            let (al, ac, r) = errors(&tr, &t.smoothed);
            sum_al += al;
            sum_ac += ac;
            rs += r;
            rf += (fixes
                .iter()
                .map(|f| {
                    let k = f.t as usize;
                    (f.easting - tr[k][0]).powi(2) + (f.northing - tr[k][1]).powi(2)
                })
                .sum::<f64>()
                / fixes.len() as f64)
                .sqrt();
        }
        let (al, ac) = (sum_al / runs as f64, sum_ac / runs as f64);
        eprintln!(
            "mean along {al:.4} m, across {ac:.4} m, smoothed rmse {:.3}, fix rmse {:.3}",
            rs / runs as f64,
            rf / runs as f64
        );
        assert!(al.abs() < 0.05 && ac.abs() < 0.05, "bias along {al} across {ac}");
        assert!(rs < 0.6 * rf);
    }

    #[test]
    fn a_wild_fix_is_gated() {
        let (_, odom, mut fixes) = simulate(3, 100, 5, 0.5);
        fixes[10].easting += 40.0;
        let t = track(&odom, &fixes, &TrackParams::default()).unwrap();
        assert_eq!(t.gated, 1);
        assert_eq!(t.smoothed[50].fix, FixUse::Gated);
    }

    #[test]
    fn no_fixes_gives_an_empty_track_and_unsorted_odometry_is_an_error() {
        let (_, odom, _) = simulate(1, 10, 5, 0.5);
        let t = track(&odom, &[], &TrackParams::default()).unwrap();
        assert!(t.smoothed.is_empty());
        let mut bad = odom.clone();
        bad.swap(2, 5);
        assert!(track(&bad, &[], &TrackParams::default()).is_err());
    }

    #[test]
    fn csv_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let (_, odom, fixes) = simulate(2, 30, 5, 0.5);
        let po = dir.path().join("o.csv");
        let mut s = String::from("t,dx,dy,dheading_deg\n");
        for o in &odom {
            s.push_str(&format!("{},{},{},{}\n", o.t, o.dx, o.dy, o.dheading_deg));
        }
        std::fs::write(&po, s).unwrap();
        let pf = dir.path().join("f.csv");
        let mut s = String::from("t,easting,northing,heading_deg,cov_ee,cov_en,cov_eh,cov_nn,cov_nh,cov_hh,status\n");
        for f in &fixes {
            let c = f.covariance;
            s.push_str(&format!(
                "{},{},{},{},{},{},{},{},{},{},fix\n",
                f.t, f.easting, f.northing, f.heading_deg, c[0][0], c[0][1], c[0][2], c[1][1], c[1][2], c[2][2]
            ));
        }
        s.push_str("99,,,,,,,,,,no_fix\n");
        std::fs::write(&pf, s).unwrap();
        assert_eq!(read_odometry(&po).unwrap().len(), 30);
        assert_eq!(read_fixes(&pf).unwrap().len(), fixes.len());
        let t = track(&read_odometry(&po).unwrap(), &read_fixes(&pf).unwrap(), &TrackParams::default()).unwrap();
        let pt = dir.path().join("t.csv");
        write_track(&pt, &t.smoothed).unwrap();
        assert_eq!(std::fs::read_to_string(&pt).unwrap().lines().count(), 31);
        std::fs::write(&pf, "t,easting\n1,2\n").unwrap();
        let e = read_fixes(&pf).unwrap_err().to_string();
        assert!(e.contains("f.csv") && e.contains("northing"), "{e}");
    }
}
