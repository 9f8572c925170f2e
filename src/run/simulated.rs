//! Runs from the simulator: a path through a synthetic world, one ray-cast LiDAR scan per
//! pose, its stems found by the stem pipeline ([`ray_cast_run`]); or the scans `canopus
//! synth` wrote into a world folder, `scans/<path>_<pose>.laz` with their `.json` sidecars
//! (the true pose, the sensor height) ([`read_scan_run`]).
//!
//! Each pose of the path becomes a [`Frame`]: the stems of its scan in the robot frame (the
//! world is level at the sensor: the scan's frame has z = 0 at the ground under the robot) and
//! its true pose. Time stamps are the distance travelled over [`SimRunParams::speed_m_s`].
//! Scans are cast and their stems detected in parallel; the result does not depend on the
//! thread count (each scan's noise is seeded by its pose).

use std::path::{Path, PathBuf};

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::{Frame, Run};
use crate::error::{Error, Result};
use crate::lidar::StemParams;
use crate::matching::geom::Pose2;
use crate::sim::lidar_stems::LidarStems;
use crate::sim::noise::hash64;
use crate::sim::output::{ScanSidecar, SCANS_DIR};
use crate::sim::path::RobotPath;
use crate::sim::run::{scan_to_cloud, ScanInput, StemDetector, TruthStems, TruthStemsParams};
use crate::sim::scan::{ScanParams, ScanPattern, Scene};
use crate::sim::world::World;

/// Parameters of a simulated run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimRunParams {
    /// The scanner (default an Ouster OS1-64 on a 1 m mast, range cut at 30 m: the stem
    /// pipeline finds its stems well inside that, 7.3 per scan on the demo run at 30 m as at
    /// the sensor's 120 m, and the longer rays take half the casting time).
    pub scan: ScanParams,
    /// The stem pipeline.
    pub stems: StemParams,
    /// Robot speed for the time stamps, metres per second (default 1).
    pub speed_m_s: f64,
}

impl Default for SimRunParams {
    fn default() -> Self {
        SimRunParams {
            scan: ScanParams { pattern: ScanPattern::Os1_64, max_range_m: 30.0, ..ScanParams::default() },
            stems: StemParams::default(),
            speed_m_s: 1.0,
        }
    }
}

/// The run of `path` through `world`; see the module docs.
pub fn ray_cast_run(world: &World, path: &RobotPath, p: &SimRunParams) -> Result<Run> {
    let detector = LidarStems::new(&p.stems)?;
    let scene = Scene::new(world);
    let times = times_of(&path.poses, p.speed_m_s)?;
    let frames = path
        .poses
        .par_iter()
        .enumerate()
        .map(|(k, pose)| {
            let (x, y) = world.to_local(pose.e, pose.n);
            let lp = Pose2::new(x, y, pose.theta);
            let pts = scene.scan(lp, hash64(0x5CA, k as u64, 0, 0), &p.scan);
            let (stems, _) = detector.stems_of(&scan_to_cloud(&pts), pts.sensor_z_m);
            Frame { time: times[k], stems, truth: Some(*pose) }
        })
        .collect();
    Ok(Run { frames })
}

/// The run of `path` with the truth detector's stems ([`TruthStems`]: the world's stems in its
/// range, with its noise and misses) instead of ray-cast scans: a quick run for a first look
/// (the GUI's Simulation view, in the browser too).
pub fn truth_stem_run(world: &World, path: &RobotPath, p: &TruthStemsParams, speed_m_s: f64) -> Result<Run> {
    let det = TruthStems::new(world, p.clone());
    let times = times_of(&path.poses, speed_m_s)?;
    let frames = (path.poses.iter().enumerate())
        .map(|(k, pose)| {
            let input = ScanInput { cloud: None, sensor_z_m: 0.0, pose_index: k, true_pose: *pose };
            Frame { time: times[k], stems: det.detect(&input), truth: Some(*pose) }
        })
        .collect();
    Ok(Run { frames })
}

/// Whether `dir` is a world folder with scans (`scans/*.json` sidecars).
pub fn has_scans(dir: &Path) -> bool {
    sidecars(dir, None).is_ok_and(|v| !v.is_empty())
}

/// The sidecars of `path_name` (default: the first path by name) in `dir/scans`, by pose.
fn sidecars(dir: &Path, path_name: Option<&str>) -> Result<Vec<(ScanSidecar, PathBuf)>> {
    let scans = dir.join(SCANS_DIR);
    let mut all = Vec::new();
    for e in std::fs::read_dir(&scans).map_err(|e| Error::io(&scans, e))? {
        let f = e.map_err(|e| Error::io(&scans, e))?.path();
        if f.extension().is_some_and(|x| x == "json") {
            let text = std::fs::read_to_string(&f).map_err(|e| Error::io(&f, e))?;
            let side: ScanSidecar =
                serde_json::from_str(&text).map_err(|e| Error::format(&f, format!("sidecar: {e}")))?;
            all.push((side, f.with_extension("laz")));
        }
    }
    let name = match path_name {
        Some(n) => n.to_string(),
        None => all.iter().map(|s| s.0.path.clone()).min().unwrap_or_default(),
    };
    all.retain(|s| s.0.path == name);
    all.sort_by_key(|s| s.0.pose);
    Ok(all)
}

/// The run of the scans of `path_name` (default: the first path) in the world folder `dir`:
/// each scan's stems by the stem pipeline, its true pose from its sidecar.
pub fn read_scan_run(dir: &Path, path_name: Option<&str>, p: &SimRunParams) -> Result<Run> {
    let scans = sidecars(dir, path_name)?;
    if scans.is_empty() {
        return Err(Error::format(dir.join(SCANS_DIR), "no scans (scans/<path>_<pose>.json and .laz)"));
    }
    let detector = LidarStems::new(&p.stems)?;
    let truth: Vec<Pose2> =
        scans.iter().map(|(s, _)| Pose2::new(s.easting, s.northing, s.heading_deg.to_radians())).collect();
    let times = times_of(&truth, p.speed_m_s)?;
    let frames = scans
        .par_iter()
        .enumerate()
        .map(|(k, (side, laz))| {
            let cloud = crate::io::cloud::read_cloud(laz)?;
            let (stems, _) = detector.stems_of(&cloud, side.sensor_z_m);
            Ok(Frame { time: times[k], stems, truth: Some(truth[k]) })
        })
        .collect::<Result<Vec<_>>>()?;
    Ok(Run { frames })
}

/// Time stamps of poses driven at `speed` metres per second.
fn times_of(poses: &[Pose2], speed: f64) -> Result<Vec<f64>> {
    if !(speed.is_finite() && speed > 0.0) {
        return Err(Error::param(None, format!("sim_run.speed_m_s must be > 0, got {speed}")));
    }
    let mut t = vec![0.0; poses.len()];
    for k in 1..poses.len() {
        t[k] = t[k - 1] + poses[k].distance(&poses[k - 1]) / speed;
    }
    Ok(t)
}
