//! Runs from the simulator: a path through a synthetic world, one ray-cast LiDAR scan per
//! pose, its stems found by the stem pipeline.
//!
//! Each pose of the path becomes a [`Frame`]: the stems of its scan in the robot frame (the
//! world is level at the sensor: the scan's frame has z = 0 at the ground under the robot) and
//! its true pose. Time stamps are the distance travelled over [`SimRunParams::speed_m_s`].
//! Scans are cast and their stems detected in parallel; the result does not depend on the
//! thread count (each scan's noise is seeded by its pose).

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::{Frame, Run};
use crate::error::{Error, Result};
use crate::lidar::StemParams;
use crate::matching::geom::Pose2;
use crate::sim::lidar_stems::LidarStems;
use crate::sim::noise::hash64;
use crate::sim::path::RobotPath;
use crate::sim::run::scan_to_cloud;
use crate::sim::scan::{LocalPose, ScanParams, ScanPattern, Scene};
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

/// The true pose of a path pose as a [`Pose2`].
pub fn pose2(p: &crate::sim::path::Pose) -> Pose2 {
    Pose2::new(p.easting, p.northing, p.heading_deg.to_radians())
}

/// The run of `path` through `world`; see the module docs.
pub fn ray_cast_run(world: &World, path: &RobotPath, p: &SimRunParams) -> Result<Run> {
    if !(p.speed_m_s.is_finite() && p.speed_m_s > 0.0) {
        return Err(Error::param(None, format!("sim_run.speed_m_s must be > 0, got {}", p.speed_m_s)));
    }
    let detector = LidarStems::new(&p.stems)?;
    let scene = Scene::new(world);
    let mut times = Vec::with_capacity(path.poses.len());
    let mut travelled = 0.0;
    for (k, pose) in path.poses.iter().enumerate() {
        if k > 0 {
            let q = &path.poses[k - 1];
            travelled += (pose.easting - q.easting).hypot(pose.northing - q.northing);
        }
        times.push(travelled / p.speed_m_s);
    }
    let frames = path
        .poses
        .par_iter()
        .enumerate()
        .map(|(k, pose)| {
            let (x, y) = world.to_local(pose.easting, pose.northing);
            let lp = LocalPose { x, y, heading_rad: pose.heading_deg.to_radians() };
            let pts = scene.scan(lp, hash64(0x5CA, k as u64, 0, 0), &p.scan);
            let (stems, _) = detector.stems_of(&scan_to_cloud(&pts), pts.sensor_z_m);
            Frame { time: times[k], stems, truth: Some(pose2(pose)) }
        })
        .collect();
    Ok(Run { frames })
}
