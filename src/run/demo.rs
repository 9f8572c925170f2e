//! The demo run: a robot drives a long loop through a synthetic forest and localizes against
//! maps made from the overhead images, with the run pipeline.
//!
//! 1. **World**: the default synthetic world, its orthophoto with the default georeferencing
//!    error (2.1 m RMS, smooth), written into the demo folder.
//! 2. **Run**: one closed path driven `DemoParams::laps` times or more, to at least
//!    [`DemoParams::length_m`], a frame every [`DemoParams::spacing_m`]; each frame a
//!    ray-cast OS1-64 scan and its stems ([`super::simulated`]); odometry from the true
//!    path with the seeded 2 % drift model ([`super::odometry`]).
//! 3. **Maps**: the crowns of the orthophoto, and the crowns of a CHM of the same world
//!    rendered with a 0.3 m georeferencing error (a good map), both written as CSV maps.
//! 4. **Tracks**: the run pipeline ([`super::pipeline`], submaps on) from the true start with
//!    a 2 m prior, with the consensus matcher on both maps and the thesis matcher on the
//!    orthophoto map; dead reckoning from the same start.
//! 5. **Map floor**: the map's own georeferencing error at the true positions (RMS), the
//!    error a perfect matcher still has against that map.

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::odometry::{dead_reckon, drifted, DriftParams};
use super::pipeline::{localize_run, FrameResult, RunParams};
use super::report::{summarize, Summary};
use super::simulated::{ray_cast_run, SimRunParams};
use super::Run;
use crate::error::{Error, Result};
use crate::map::Constellation;
use crate::matching::geom::Pose2;
use crate::matching::{Localizer, MatchParams, Mode, Prior};
use crate::overhead::{tiles, CrownParams, Source};
use crate::sim::output::{synthesize, SynthParams, ORTHO_TIF};
use crate::sim::path::RobotPath;
use crate::sim::warp::GeorefError;
use crate::sim::world::World;

/// File name of the good map's CHM in the demo's world folder.
pub const GOOD_CHM_TIF: &str = "chm_good.tif";
/// File name of the orthophoto's crown map.
pub const ORTHO_MAP_CSV: &str = "map_ortho.csv";
/// File name of the good CHM's crown map.
pub const GOOD_MAP_CSV: &str = "map_chm_good.csv";

/// Demo parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DemoParams {
    /// World seed (default 1).
    pub seed: u64,
    /// Path length at least, metres (default 1000).
    pub length_m: f64,
    /// Distance between frames, metres (default 1.5).
    pub spacing_m: f64,
    /// Georeferencing error of the good map's CHM, RMS metres (default 0.3).
    pub good_map_error_m: f64,
    /// The robot's prior at the start: its sigma, metres (default 2).
    pub start_sigma_m: f64,
    /// The odometry's drift.
    pub drift: DriftParams,
    /// The simulated scans and stems.
    pub sim: SimRunParams,
    /// The run pipeline (submaps, filter).
    pub run: RunParams,
    /// The matcher.
    pub matching: MatchParams,
    /// The crown pipeline for both maps.
    pub crowns: CrownParams,
}

impl Default for DemoParams {
    fn default() -> Self {
        DemoParams {
            seed: 1,
            length_m: 1000.0,
            spacing_m: 1.5,
            good_map_error_m: 0.3,
            start_sigma_m: 2.0,
            drift: DriftParams::default(),
            sim: SimRunParams::default(),
            run: RunParams::default(),
            matching: MatchParams::default(),
            crowns: CrownParams::default(),
        }
    }
}

/// One track of the demo.
pub struct DemoTrack {
    /// What it is.
    pub name: String,
    /// Trees in its map.
    pub map_trees: usize,
    /// The map's georeferencing error at the true positions, RMS metres.
    pub map_floor_m: f64,
    /// Per-frame results.
    pub frames: Vec<FrameResult>,
    /// Its summary.
    pub summary: Summary,
}

/// Everything the demo made.
pub struct Demo {
    /// The world.
    pub world: World,
    /// The driven path.
    pub path: RobotPath,
    /// The run (frames of stems, truth).
    pub run: Run,
    /// Dead reckoning from the true start.
    pub dead_reckoning: Vec<Pose2>,
    /// Its RMS error, metres.
    pub dead_reckoning_rmse_m: f64,
    /// The path length, metres.
    pub length_m: f64,
    /// The tracks: consensus on the orthophoto map, thesis on it, consensus on the CHM map.
    pub tracks: Vec<DemoTrack>,
    /// Wall time of each step, seconds.
    pub timings: Vec<(String, f64)>,
}

/// Steps 1-5 of the module docs, writing the world into `dir`.
pub fn run_demo(dir: &Path, p: &DemoParams) -> Result<Demo> {
    p.matching.validate()?;
    p.run.validate()?;
    let mut timings = Vec::new();
    let mut lap = |name: &str, t: &mut web_time::Instant| {
        timings.push((name.to_string(), t.elapsed().as_secs_f64()));
        *t = web_time::Instant::now();
    };
    let mut t = web_time::Instant::now();
    let (world, path) = make_world(dir, p)?;
    lap("world, orthophoto, CHM", &mut t);
    let run = ray_cast_run(&world, &path, &p.sim)?;
    lap("ray-cast scans and their stems", &mut t);
    let truth: Vec<Pose2> = run.frames.iter().filter_map(|f| f.truth).collect();
    let times: Vec<f64> = run.frames.iter().map(|f| f.time).collect();
    let odom = drifted(&truth, &times, &p.drift)?;
    let dead_reckoning = dead_reckon(truth[0], &odom);
    let dead_reckoning_rmse_m = rms(truth.iter().zip(&dead_reckoning).map(|(t, d)| t.distance(d)));
    let ortho_map = crowns_of(&dir.join(ORTHO_TIF), &p.crowns)?;
    let good_map = good_chm_map(dir, &world, p)?;
    crate::io::maps::write_constellation(&dir.join(ORTHO_MAP_CSV), &ortho_map)?;
    crate::io::maps::write_constellation(&dir.join(GOOD_MAP_CSV), &good_map)?;
    lap("crowns of both maps", &mut t);
    let floor = |w: &GeorefError| rms(truth.iter().map(|t| displacement_at(&world, w, t)));
    let ortho_floor = floor(&world.georef_error);
    let good_floor = floor(&scaled(&world.georef_error, p.good_map_error_m / world.georef_error.rms(world.size_m())));
    let start = Prior::new(truth[0].e, truth[0].n, Some(truth[0].theta.to_degrees()))
        .with_sigma(Some(p.start_sigma_m), Some(5.0));
    let mut tracks = Vec::new();
    let jobs = [
        ("consensus, orthophoto crowns", &ortho_map, Mode::Consensus, ortho_floor),
        ("thesis matcher, orthophoto crowns", &ortho_map, Mode::Thesis, ortho_floor),
        ("consensus, CHM crowns (good map)", &good_map, Mode::Consensus, good_floor),
    ];
    for (name, map, mode, map_floor_m) in jobs {
        let loc = Localizer::new(map, &MatchParams { mode, ..p.matching.clone() })?;
        let frames = localize_run(&loc, &run, &odom, 0..run.frames.len(), Some(&start), &p.run)?;
        let summary = summarize(&frames, Some(&dead_reckoning));
        tracks.push(DemoTrack { name: name.into(), map_trees: map.trees.len(), map_floor_m, frames, summary });
        lap(name, &mut t);
    }
    let length_m = truth.windows(2).map(|w| w[0].distance(&w[1])).sum();
    Ok(Demo { world, path, run, dead_reckoning, dead_reckoning_rmse_m, length_m, tracks, timings })
}

/// Step 1: the world and the driven path (one polygon, looped to the demo's length).
fn make_world(dir: &Path, p: &DemoParams) -> Result<(World, RobotPath)> {
    if !(p.spacing_m.is_finite() && p.spacing_m >= 0.1 && p.length_m.is_finite() && p.length_m > p.spacing_m) {
        return Err(Error::param(None, "demo: spacing_m must be >= 0.1 and length_m larger than it"));
    }
    let mut sp = SynthParams::default();
    sp.world.seed = p.seed;
    sp.scans = false;
    sp.path.spacing_m = p.spacing_m;
    sp.path.poses = (p.length_m / p.spacing_m).ceil() as usize + 1;
    let (world, mut paths, _) = synthesize(dir, &sp)?;
    let path = paths.pop().ok_or_else(|| Error::Invalid("demo: the world has no path".into()))?;
    Ok((world, path))
}

/// The crowns of an overhead image file as a map.
fn crowns_of(image: &Path, p: &CrownParams) -> Result<Constellation> {
    Ok(tiles::run_tiled(image, p, tiles::DEFAULT_TILE_PX, false)?.constellation)
}

/// Step 3's good map: the world's CHM rendered with the georeferencing error scaled to
/// `good_map_error_m`, written as [`GOOD_CHM_TIF`], and its crowns.
fn good_chm_map(dir: &Path, world: &World, p: &DemoParams) -> Result<Constellation> {
    let mut good = world.clone();
    let factor = p.good_map_error_m / world.georef_error.rms(world.size_m()).max(1e-9);
    good.georef_error = scaled(&world.georef_error, factor);
    let over = crate::sim::render::render(&good, &SynthParams::default().render)?;
    let file = dir.join(GOOD_CHM_TIF);
    crate::io::geotiff_write::write_f32(&file, &over.chm, &over.georef, None)?;
    crowns_of(&file, &CrownParams { source: Source::Chm, ..p.crowns.clone() })
}

/// `e` with every displacement multiplied by `factor`.
fn scaled(e: &GeorefError, factor: f64) -> GeorefError {
    let mut s = e.clone();
    s.offset_m = [e.offset_m[0] * factor, e.offset_m[1] * factor];
    for w in &mut s.waves {
        (w.ax, w.ay) = (w.ax * factor, w.ay * factor);
    }
    s
}

/// How far the map shows the point under the robot from where it is, metres.
fn displacement_at(world: &World, e: &GeorefError, t: &Pose2) -> f64 {
    let (x, y) = world.to_local(t.e, t.n);
    let (dx, dy) = e.displacement(x, y);
    dx.hypot(dy)
}

fn rms(v: impl Iterator<Item = f64>) -> f64 {
    let (s, n) = v.fold((0.0, 0usize), |(s, n), x| (s + x * x, n + 1));
    if n == 0 {
        f64::NAN
    } else {
        (s / n as f64).sqrt()
    }
}
