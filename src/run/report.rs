//! What a localized run writes: `track.csv` (one row per frame: state, filtered pose and its
//! covariance, the fix, stem counts, time, truth and dead reckoning when known),
//! `submaps.csv` (the submap's stems in the map frame, [`super::playback`]) and
//! `summary.json`.

use std::fmt::Write as _;
use std::path::Path;

use serde::Serialize;

use super::pipeline::{FrameResult, FrameState};
use super::playback::{submaps_csv, SUBMAPS_CSV, TRACK_CSV};
use crate::error::Result;
use crate::io::maps::write_atomic;
use crate::matching::geom::Pose2;

/// Header of `track.csv`.
/// `cov_*` is the filtered pose's covariance (easting, northing in m, heading in deg);
/// `sigma_m` the RMS of its two position sigmas.
pub const TRACK_HEADER: &str = "frame,t,state,easting,northing,heading_deg,sigma_m,cov_ee,cov_en,cov_nn,cov_eh,cov_nh,cov_hh,fix_status,fix_reason,fix_easting,fix_northing,fix_heading_deg,matched,n_stems,n_submap,ms,true_easting,true_northing,true_heading_deg,error_m,dr_easting,dr_northing,dr_heading_deg,dr_error_m";

/// Figures of a localized run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Summary {
    /// Frames processed.
    pub frames: usize,
    /// Frames per state: tracking, coasting, relocalized, lost.
    pub tracking: usize,
    /// Frames that predicted on odometry alone.
    pub coasting: usize,
    /// Frames where the filter (re)started at a global fix.
    pub relocalized: usize,
    /// Frames without a pose.
    pub lost: usize,
    /// RMS error of the filtered pose over the frames with a pose and a truth, metres.
    pub rmse_m: Option<f64>,
    /// Largest such error, metres.
    pub max_error_m: Option<f64>,
    /// Fixes the filter took (tracking + relocalized frames) more than 3 m from the truth.
    pub fixes_over_3m: usize,
    /// RMS error of dead reckoning from the first frame's true pose, metres (with truth).
    pub dead_reckoning_rmse_m: Option<f64>,
    /// Median processing time per frame, milliseconds.
    pub median_ms: f64,
    /// 95th percentile, milliseconds.
    pub p95_ms: f64,
    /// The run's duration over the processing time (> 1: faster than real time).
    pub realtime_factor: Option<f64>,
    /// The odometry's scale learnt from the fixes by the last frame: true distance per
    /// odometry metre (1 until learnt; `super::calibration`).
    pub odometry_scale: Option<f64>,
    /// The odometry's heading excess learnt by the last frame, degrees per metre.
    pub odometry_heading_drift_deg_per_m: Option<f64>,
    /// The same figures over the frames the map covers, when known ([`summarize_covered`]).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub covered: Option<Covered>,
}

/// Figures over the frames whose true pose the map covers.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Covered {
    /// Covered frames.
    pub frames: usize,
    /// Of them, frames where a fix entered the filter (tracking or relocalized).
    pub fixed: usize,
    /// RMS error of the filtered pose there, metres.
    pub rmse_m: Option<f64>,
    /// Largest error there, metres.
    pub max_error_m: Option<f64>,
    /// Fixes taken there more than 3 m from the truth.
    pub fixes_over_3m: usize,
}

fn rms(v: &[f64]) -> Option<f64> {
    (!v.is_empty()).then(|| (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt())
}

/// The summary of `frames`; `dead_reckoning` is the dead-reckoned pose of each frame, if any.
pub fn summarize(frames: &[FrameResult], dead_reckoning: Option<&[Pose2]>) -> Summary {
    let count = |s: FrameState| frames.iter().filter(|f| f.state == s).count();
    let errors: Vec<f64> = frames.iter().filter_map(FrameResult::error_m).collect();
    let took_fix = |f: &&FrameResult| matches!(f.state, FrameState::Tracking | FrameState::Relocalized);
    let fixes_over_3m = frames
        .iter()
        .filter(took_fix)
        .filter(|f| f.truth.zip(f.fix.pose()).is_some_and(|(t, p)| p.distance(&t) > 3.0))
        .count();
    let dr: Vec<f64> = match dead_reckoning {
        Some(d) => frames.iter().filter_map(|f| Some(d.get(f.frame)?.distance(&f.truth?))).collect(),
        None => Vec::new(),
    };
    let mut ms: Vec<f64> = frames.iter().map(|f| f.ms).collect();
    ms.sort_by(f64::total_cmp);
    let pick = |q: f64| ms.get(((ms.len() as f64 - 1.0) * q).round() as usize).copied().unwrap_or(0.0);
    let span = match (frames.first(), frames.last()) {
        (Some(a), Some(b)) => b.time - a.time,
        _ => 0.0,
    };
    let busy: f64 = ms.iter().sum::<f64>() / 1e3;
    Summary {
        frames: frames.len(),
        tracking: count(FrameState::Tracking),
        coasting: count(FrameState::Coasting),
        relocalized: count(FrameState::Relocalized),
        lost: count(FrameState::Lost),
        rmse_m: rms(&errors),
        max_error_m: errors.iter().copied().reduce(f64::max),
        fixes_over_3m,
        dead_reckoning_rmse_m: rms(&dr),
        median_ms: pick(0.5),
        p95_ms: pick(0.95),
        realtime_factor: (span > 0.0 && busy > 0.0).then(|| span / busy),
        odometry_scale: frames.last().map(|f| f.odometry_calibration.0),
        odometry_heading_drift_deg_per_m: frames.last().map(|f| f.odometry_calibration.1),
        covered: None,
    }
}

/// [`summarize`], with the figures over the frames listed in `covered` (frame numbers).
pub fn summarize_covered(frames: &[FrameResult], dead_reckoning: Option<&[Pose2]>, covered: &[usize]) -> Summary {
    let mut s = summarize(frames, dead_reckoning);
    let set: std::collections::HashSet<usize> = covered.iter().copied().collect();
    let inside: Vec<FrameResult> = frames.iter().filter(|f| set.contains(&f.frame)).cloned().collect();
    let c = summarize(&inside, None);
    s.covered = Some(Covered {
        frames: c.frames,
        fixed: c.tracking + c.relocalized,
        rmse_m: c.rmse_m,
        max_error_m: c.max_error_m,
        fixes_over_3m: c.fixes_over_3m,
    });
    s
}

fn num(v: Option<f64>) -> String {
    v.filter(|x| x.is_finite()).map_or(String::new(), |x| format!("{x:.4}"))
}

fn deg(p: Option<Pose2>) -> String {
    num(p.map(|p| p.theta.to_degrees().rem_euclid(360.0)))
}

/// `track.csv` text of `frames` (empty cells where a value is unknown); `dead_reckoning[k]`
/// is frame `k`'s dead-reckoned pose, if known.
pub fn track_csv(frames: &[FrameResult], dead_reckoning: Option<&[Pose2]>) -> String {
    let mut s = String::from(TRACK_HEADER);
    s.push('\n');
    for f in frames {
        let p = f.pose;
        let c = &f.covariance;
        let sigma = (0.5 * (c[0][0] + c[1][1])).sqrt();
        let cov = [c[0][0], c[0][1], c[1][1], c[0][2], c[1][2], c[2][2]].map(|v| num(Some(v))).join(",");
        let fixed = f.fix.pose().filter(|_| f.fix.status == crate::matching::Status::Fix);
        let dr = dead_reckoning.and_then(|d| d.get(f.frame).copied());
        let dr_error = dr.zip(f.truth).map(|(d, t)| d.distance(&t));
        let _ = writeln!(
            s,
            "{},{},{},{},{},{},{},{cov},{},{},{},{},{},{},{},{},{:.2},{},{},{},{},{},{},{},{}",
            f.frame,
            f.time,
            f.state.as_str(),
            num(p.map(|p| p.e)),
            num(p.map(|p| p.n)),
            deg(p),
            num(Some(sigma)),
            f.fix.status.as_str(),
            f.fix.reason,
            num(fixed.map(|p| p.e)),
            num(fixed.map(|p| p.n)),
            deg(fixed),
            f.fix.matched,
            f.n_stems,
            f.n_submap,
            f.ms,
            num(f.truth.map(|t| t.e)),
            num(f.truth.map(|t| t.n)),
            deg(f.truth),
            num(f.error_m()),
            num(dr.map(|d| d.e)),
            num(dr.map(|d| d.n)),
            deg(dr),
            num(dr_error),
        );
    }
    s
}

/// Writes `dir/track.csv`, `dir/submaps.csv` and `dir/summary.json` (each atomically);
/// returns the summary.
pub fn write(dir: &Path, frames: &[FrameResult], dead_reckoning: Option<&[Pose2]>) -> Result<Summary> {
    write_summary(dir, frames, dead_reckoning, summarize(frames, dead_reckoning))
}

/// Writes `dir/track.csv`, `dir/submaps.csv` and `summary` as `dir/summary.json` (each
/// atomically).
pub fn write_summary(
    dir: &Path,
    frames: &[FrameResult],
    dead_reckoning: Option<&[Pose2]>,
    summary: Summary,
) -> Result<Summary> {
    std::fs::create_dir_all(dir).map_err(|e| crate::error::Error::io(dir, e))?;
    write_atomic(&dir.join(TRACK_CSV), track_csv(frames, dead_reckoning).as_bytes())?;
    write_atomic(&dir.join(SUBMAPS_CSV), submaps_csv(frames).as_bytes())?;
    let json = serde_json::to_string_pretty(&summary).expect("summary serialises");
    write_atomic(&dir.join("summary.json"), json.as_bytes())?;
    Ok(summary)
}
