//! Per-pose errors and their summaries: the thesis's Table 9 and the error histograms.
//!
//! 1. A [`PoseResult`] is one pose of a simulated path: truth, estimate, status, counts, time.
//! 2. [`summarise`] groups results by path: poses, fixes, fix rate, and over the poses with
//!    status `fix`: mean, sample standard deviation (n - 1, as MATLAB's `std` in the
//!    thesis), RMSE, 95th percentile (nearest rank), maximum, mean absolute heading error,
//!    median processing time, and a histogram of the position errors.
//! 3. [`table9`] prints the summaries as a plain-text table; [`write_poses_csv`] and
//!    [`write_summary_json`] write the files of `canopus simulate`.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::Result;
use crate::io::maps::write_atomic;

/// Default histogram bin width, metres.
pub const HIST_BIN_M: f64 = 0.25;
/// Default histogram upper edge, metres (larger errors go to the overflow bin).
pub const HIST_MAX_M: f64 = 5.0;
/// Header of `poses.csv` (the first twelve columns are the documented ones).
pub const POSES_CSV_HEADER: &str = "pose,true_e,true_n,true_heading_deg,est_e,est_n,est_heading_deg,error_m,status,\
n_stems,n_matched,ms,path,heading_error_deg,stems_ms,loc_ms";

/// Outcome of localizing one pose: the matcher's own status.
pub use crate::matching::Status;

/// One pose of a simulated path.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PoseResult {
    /// Name of the path the pose belongs to.
    pub path: String,
    /// Index of the pose within its path (from 0).
    pub pose: usize,
    /// True easting, metres (map CRS).
    pub true_e: f64,
    /// True northing, metres (map CRS).
    pub true_n: f64,
    /// True heading, degrees counter-clockwise from east.
    pub true_heading_deg: f64,
    /// Estimate (present when the localizer gave one; errors count only `fix` poses).
    pub est: Option<[f64; 3]>,
    /// The localizer's status for this pose.
    pub status: Status,
    /// Number of stems the detector reported.
    pub n_stems: usize,
    /// Number of stems the localizer matched to map trees.
    pub n_matched: usize,
    /// Stem detection plus localization time, milliseconds.
    pub ms: f64,
    /// Stem detection time, milliseconds.
    pub stems_ms: f64,
    /// Localization time, milliseconds.
    pub loc_ms: f64,
}

impl PoseResult {
    /// Horizontal position error, metres (`None` without an estimate).
    pub fn error_m(&self) -> Option<f64> {
        self.est.map(|e| (e[0] - self.true_e).hypot(e[1] - self.true_n))
    }
    /// Absolute heading error, degrees.
    pub fn heading_error_deg(&self) -> Option<f64> {
        self.est.map(|e| crate::sim::path::wrap_deg(e[2] - self.true_heading_deg).abs())
    }
}

/// Counts of errors in fixed-width bins from 0.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Histogram {
    /// Width of each bin, metres.
    pub bin_width_m: f64,
    /// Bin edges, metres (`counts.len() + 1` values).
    pub edges_m: Vec<f64>,
    /// Number of errors in each bin `[edges_m[i], edges_m[i + 1])`.
    pub counts: Vec<usize>,
    /// Errors at or above the last edge.
    pub overflow: usize,
}

impl Histogram {
    /// Histogram of `errors` with `bin_m` bins up to `max_m`.
    pub fn of(errors: &[f64], bin_m: f64, max_m: f64) -> Histogram {
        let n = ((max_m / bin_m).round() as usize).max(1);
        let mut counts = vec![0; n];
        let mut overflow = 0;
        for &e in errors {
            let b = (e / bin_m).floor();
            if b >= n as f64 {
                overflow += 1;
            } else {
                counts[b.max(0.0) as usize] += 1;
            }
        }
        let edges_m = (0..=n).map(|i| i as f64 * bin_m).collect();
        Histogram { bin_width_m: bin_m, edges_m, counts, overflow }
    }
}

/// Table 9 of one path (or of all paths).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PathSummary {
    /// Path name (`all` for the summary over all paths).
    pub path: String,
    /// Number of poses.
    pub poses: usize,
    /// Number of poses with status `fix` and an estimate.
    pub fixes: usize,
    /// `fixes / poses` (NaN without poses).
    pub fix_rate: f64,
    /// Mean position error over the fixes, metres.
    pub mean_m: f64,
    /// Sample standard deviation (n - 1) of the position error over the fixes, metres.
    pub std_m: f64,
    /// Root mean square position error over the fixes, metres.
    pub rmse_m: f64,
    /// 95th percentile (nearest rank) of the position error over the fixes, metres.
    pub p95_m: f64,
    /// Largest position error over the fixes, metres.
    pub max_m: f64,
    /// Mean absolute heading error over the fixes, degrees.
    pub mean_abs_heading_deg: f64,
    /// Median processing time ([`PoseResult::ms`]) over all poses, milliseconds.
    pub median_ms: f64,
    /// Histogram of the position errors over the fixes ([`HIST_BIN_M`] bins up to [`HIST_MAX_M`]).
    pub histogram: Histogram,
}

/// The whole run: per path and over all poses.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// Free-form description of the run (mode, detector, localizer).
    pub run: serde_json::Value,
    /// One summary per path, in order of first appearance.
    pub paths: Vec<PathSummary>,
    /// The summary over all poses of all paths.
    pub all: PathSummary,
}

/// Mean of `v` (NaN when empty).
pub fn mean(v: &[f64]) -> f64 {
    if v.is_empty() {
        f64::NAN
    } else {
        v.iter().sum::<f64>() / v.len() as f64
    }
}

/// Sample standard deviation (n - 1; NaN below two values).
pub fn std_sample(v: &[f64]) -> f64 {
    if v.len() < 2 {
        return f64::NAN;
    }
    let m = mean(v);
    (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (v.len() - 1) as f64).sqrt()
}

/// Root mean square (NaN when empty).
pub fn rms(v: &[f64]) -> f64 {
    if v.is_empty() {
        f64::NAN
    } else {
        (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt()
    }
}

/// Nearest-rank percentile `q` in 0..100 (NaN when empty).
pub fn percentile(v: &[f64], q: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let rank = ((q / 100.0) * s.len() as f64).ceil().max(1.0) as usize;
    s[rank.min(s.len()) - 1]
}

/// Median (mean of the middle two for even counts; NaN when empty).
pub fn median(v: &[f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let m = s.len() / 2;
    if s.len() % 2 == 1 {
        s[m]
    } else {
        0.5 * (s[m - 1] + s[m])
    }
}

/// Summary of one group of results.
pub fn summarise_group(name: &str, rs: &[&PoseResult]) -> PathSummary {
    let fixes: Vec<&&PoseResult> = rs.iter().filter(|r| r.status == Status::Fix && r.est.is_some()).collect();
    let err: Vec<f64> = fixes.iter().filter_map(|r| r.error_m()).collect();
    let head: Vec<f64> = fixes.iter().filter_map(|r| r.heading_error_deg()).collect();
    let ms: Vec<f64> = rs.iter().map(|r| r.ms).collect();
    PathSummary {
        path: name.to_string(),
        poses: rs.len(),
        fixes: fixes.len(),
        fix_rate: if rs.is_empty() { f64::NAN } else { fixes.len() as f64 / rs.len() as f64 },
        mean_m: mean(&err),
        std_m: std_sample(&err),
        rmse_m: rms(&err),
        p95_m: percentile(&err, 95.0),
        max_m: err.iter().copied().fold(f64::NAN, f64::max),
        mean_abs_heading_deg: mean(&head),
        median_ms: median(&ms),
        histogram: Histogram::of(&err, HIST_BIN_M, HIST_MAX_M),
    }
}

/// Summaries per path (in order of first appearance) and over all results.
pub fn summarise(results: &[PoseResult], run: serde_json::Value) -> Summary {
    let mut names: Vec<&str> = Vec::new();
    for r in results {
        if !names.contains(&r.path.as_str()) {
            names.push(&r.path);
        }
    }
    let paths = names
        .iter()
        .map(|n| summarise_group(n, &results.iter().filter(|r| r.path == *n).collect::<Vec<_>>()))
        .collect();
    let all = summarise_group("all", &results.iter().collect::<Vec<_>>());
    Summary { run, paths, all }
}

fn cell(v: f64, digits: usize) -> String {
    if v.is_finite() {
        format!("{v:.digits$}")
    } else {
        "-".into()
    }
}

/// The Table-9 style plain-text table.
pub fn table9(s: &Summary) -> String {
    let mut out = format!(
        "{:<10} {:>6} {:>6} {:>8} {:>8} {:>8} {:>8} {:>8} {:>9}\n",
        "path", "poses", "fixes", "fix_rate", "mean_m", "std_m", "rmse_m", "p95_m", "median_ms"
    );
    let rows = s.paths.iter().chain(std::iter::once(&s.all));
    for p in rows {
        out.push_str(&format!(
            "{:<10} {:>6} {:>6} {:>8} {:>8} {:>8} {:>8} {:>8} {:>9}\n",
            p.path,
            p.poses,
            p.fixes,
            cell(p.fix_rate, 3),
            cell(p.mean_m, 3),
            cell(p.std_m, 3),
            cell(p.rmse_m, 3),
            cell(p.p95_m, 3),
            cell(p.median_ms, 2)
        ));
    }
    out
}

/// Writes `poses.csv` ([`POSES_CSV_HEADER`]); missing estimates are empty cells.
pub fn write_poses_csv(path: &Path, results: &[PoseResult]) -> Result<()> {
    let mut s = format!("{POSES_CSV_HEADER}\n");
    let opt = |v: Option<f64>, d: usize| v.map(|x| format!("{x:.d$}")).unwrap_or_default();
    for r in results {
        let e = r.est;
        s.push_str(&format!(
            "{},{:.3},{:.3},{:.3},{},{},{},{},{},{},{},{:.3},{},{},{:.3},{:.3}\n",
            r.pose,
            r.true_e,
            r.true_n,
            r.true_heading_deg,
            opt(e.map(|v| v[0]), 3),
            opt(e.map(|v| v[1]), 3),
            opt(e.map(|v| v[2]), 3),
            opt(r.error_m(), 4),
            r.status.as_str(),
            r.n_stems,
            r.n_matched,
            r.ms,
            r.path,
            opt(r.heading_error_deg(), 3),
            r.stems_ms,
            r.loc_ms
        ));
    }
    write_atomic(path, s.as_bytes())
}

/// Writes `summary.json` (NaN statistics become `null`).
pub fn write_summary_json(path: &Path, s: &Summary) -> Result<()> {
    let text = serde_json::to_string_pretty(s).map_err(|e| crate::Error::Invalid(format!("summary JSON: {e}")))?;
    write_atomic(path, format!("{text}\n").as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn res(path: &str, err: Option<f64>, status: Status) -> PoseResult {
        PoseResult {
            path: path.into(),
            pose: 0,
            true_e: 0.0,
            true_n: 0.0,
            true_heading_deg: 0.0,
            est: err.map(|e| [e, 0.0, 1.0]),
            status,
            n_stems: 5,
            n_matched: 4,
            ms: 2.0,
            stems_ms: 1.0,
            loc_ms: 1.0,
        }
    }

    #[test]
    fn statistics_on_literal_errors() {
        let v = [1.0, 2.0, 3.0, 4.0];
        assert_eq!(mean(&v), 2.5);
        assert!((std_sample(&v) - (5.0f64 / 3.0).sqrt()).abs() < 1e-12);
        assert!((rms(&v) - 7.5f64.sqrt()).abs() < 1e-12);
        assert_eq!(percentile(&v, 95.0), 4.0);
        assert_eq!(percentile(&v, 50.0), 2.0);
        assert_eq!(median(&v), 2.5);
    }

    #[test]
    fn summary_counts_only_fixes_and_groups_paths() {
        let rs = vec![
            res("a", Some(1.0), Status::Fix),
            res("a", Some(3.0), Status::Fix),
            res("a", None, Status::TooFew),
            res("b", Some(0.1), Status::Fix),
            res("b", Some(9.0), Status::NoFix),
        ];
        let s = summarise(&rs, serde_json::json!({}));
        assert_eq!(s.paths.len(), 2);
        let a = &s.paths[0];
        assert_eq!((a.poses, a.fixes), (3, 2));
        assert!((a.fix_rate - 2.0 / 3.0).abs() < 1e-12 && a.mean_m == 2.0);
        assert_eq!(s.all.fixes, 3);
        assert_eq!(s.paths[1].histogram.counts[0], 1);
        assert_eq!(a.histogram.counts[4] + a.histogram.counts[12], 2);
        let t = table9(&s);
        assert!(t.contains("all") && t.lines().count() == 4, "{t}");
    }

    #[test]
    fn histogram_overflow() {
        let h = Histogram::of(&[0.1, 0.3, 7.0], 0.25, 5.0);
        assert_eq!(h.counts.len(), 20);
        assert_eq!((h.counts[0], h.counts[1], h.overflow), (1, 1, 1));
    }
}
