//! A simulation's set-up, from its inputs to its results: the world, its paths and an
//! optional big cloud ([`load`]); the stem detector ([`make_detector`]: the truth stand-in or
//! the stem pipeline); the map ([`load_map`]: given, or the crowns of the world's
//! orthophoto); the localizer ([`make_localizer`]: the matcher's modes, optionally inside
//! the Kalman filter, or the baselines); and the run over every path ([`simulate`]).
//! `canopus simulate`, `canopus doe` and the benches are faces over it.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use crate::eval::metrics::{summarise, PoseResult, Summary};
use crate::lidar::StemParams;
use crate::sim::cloudbox::{CloudBoxes, DEFAULT_BOX_M};
use crate::sim::output::{read_world, PATH_CSV};
use crate::sim::path::{read_paths, RobotPath};
use crate::sim::run::{
    run_path_observed, OdometryOnly, Oracle, PoseLocalizer, PoseObserver, PriorMode, RunParams, ScanSource,
    StemDetector, TruthStems, TruthStemsParams,
};
use crate::sim::scan::Scene;
use crate::sim::world::World;
use crate::viz::Recorder;
use crate::{Error, Result};

/// The inputs of a simulation (the command line's `--world`, `--path`, ...).
#[derive(Debug, Clone, PartialEq)]
pub struct SimInputs {
    /// World folder written by `canopus synth` (world.json, path.csv).
    pub world: Option<PathBuf>,
    /// Path CSV; default: the world's path.csv.
    pub path: Option<PathBuf>,
    /// Localization mode.
    pub mode: Mode,
    /// Stem detector.
    pub detector: DetectorKind,
    /// Localizer.
    pub localizer: LocalizerKind,
    /// Constellation map S; default: the crowns of the world's orthophoto.
    pub map: Option<PathBuf>,
    /// Cut scans from this big cloud (35 m boxes) instead of ray casting.
    pub cloud: Option<PathBuf>,
}

/// Localization modes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(all(feature = "cli", not(target_arch = "wasm32")), derive(clap::ValueEnum))]
#[serde(rename_all = "snake_case")]
pub enum Mode {
    /// The odometry prior.
    Local,
    /// No prior.
    Global,
    /// The matcher inside an online Kalman filter whose prediction is the prior.
    Track,
}

/// Stem detectors.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(all(feature = "cli", not(target_arch = "wasm32")), derive(clap::ValueEnum))]
#[serde(rename_all = "snake_case")]
pub enum DetectorKind {
    /// Truth stems within range, with occlusion, misses and noise (no ray casting).
    Truth,
    /// The stem pipeline (`canopus::lidar`) on ray-cast scans or cloud boxes.
    Lidar,
}

/// Localizers.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(all(feature = "cli", not(target_arch = "wasm32")), derive(clap::ValueEnum))]
#[serde(rename_all = "snake_case")]
pub enum LocalizerKind {
    /// The matcher's consensus mode (global mode with `--mode global`).
    Consensus,
    /// The matcher's thesis mode: grid of ICP starts + outlier loop (the baseline).
    Thesis,
    /// Dead reckoning only (the no-map baseline).
    Odometry,
    /// Truth plus known noise (cheats; checks the evaluation).
    Oracle,
}

/// Parameters of the oracle baseline.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OracleParams {
    /// Position noise per axis, metres (default 0.5).
    pub sigma_m: f64,
    /// Heading noise, degrees (default 1).
    pub sigma_heading_deg: f64,
    /// Fewer stems -> too_few (default 4).
    pub min_stems: usize,
    /// Seed (default 1).
    pub seed: u64,
}

impl Default for OracleParams {
    fn default() -> Self {
        OracleParams { sigma_m: 0.5, sigma_heading_deg: 1.0, min_stems: 4, seed: 1 }
    }
}

/// Every parameter of a simulation run (what `doe` sweeps).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct SimulateParams {
    /// The per-pose loop (priors, odometry noise).
    pub run: RunParams,
    /// Stem pipeline parameters (`--detector lidar`).
    pub stems: StemParams,
    /// The truth-stem stand-in (`--detector truth`).
    pub truth_stems: TruthStemsParams,
    /// The oracle baseline.
    pub oracle: OracleParams,
    /// Overhead pipeline parameters (the map from the world's orthophoto).
    pub crowns: crate::overhead::CrownParams,
    /// Matcher parameters.
    pub matching: crate::matching::MatchParams,
    /// Kalman filter parameters (`--mode track`).
    pub track: crate::tracking::TrackParams,
}

/// A loaded world, its paths and (optionally) a big cloud.
pub struct Loaded {
    /// The world, when given.
    pub world: Option<World>,
    /// The paths to drive.
    pub paths: Vec<RobotPath>,
    /// The big cloud's boxes, when given.
    pub boxes: Option<CloudBoxes>,
}

/// Loads the world, the paths and the big cloud named by `s`.
pub fn load(s: &SimInputs) -> Result<Loaded> {
    let world = s.world.as_deref().map(read_world).transpose()?;
    let path_file = match (&s.path, &s.world) {
        (Some(p), _) => p.clone(),
        (None, Some(w)) => w.join(PATH_CSV),
        (None, None) => return Err(Error::param(None, "simulate: give --world DIR or --path P.csv")),
    };
    let paths = read_paths(&path_file)?;
    let boxes = s
        .cloud
        .as_deref()
        .map(|c| crate::io::cloud::read_cloud(c).map(|cl| CloudBoxes::new(cl, DEFAULT_BOX_M)))
        .transpose()?;
    Ok(Loaded { world, paths, boxes })
}

/// The stem detector of `kind`.
pub fn make_detector(kind: DetectorKind, l: &Loaded, p: &SimulateParams) -> Result<Box<dyn StemDetector>> {
    match kind {
        DetectorKind::Truth => {
            let w = l.world.as_ref().ok_or_else(|| Error::param(None, "--detector truth needs --world DIR"))?;
            Ok(Box::new(TruthStems::new(w, p.truth_stems.clone())))
        }
        DetectorKind::Lidar => Ok(Box::new(crate::sim::lidar_stems::LidarStems::new(&p.stems)?)),
    }
}

/// The constellation map: `--map`, else the crowns of the world's orthophoto.
pub fn load_map(s: &SimInputs, p: &SimulateParams) -> Result<crate::Constellation> {
    if let Some(m) = &s.map {
        return crate::io::maps::read_constellation(m);
    }
    let dir = s
        .world
        .as_ref()
        .ok_or_else(|| Error::param(None, "the matcher needs --map S.csv or --world DIR (with ortho.tif)"))?;
    let ortho = dir.join(crate::sim::output::ORTHO_TIF);
    Ok(crate::overhead::tiles::run_tiled(&ortho, &p.crowns, crate::overhead::tiles::DEFAULT_TILE_PX, false)?
        .constellation)
}

/// Whether the localizer of `s` matches against a constellation map.
pub fn uses_map(s: &SimInputs) -> bool {
    matches!(s.localizer, LocalizerKind::Consensus | LocalizerKind::Thesis)
}

/// The localizer of `kind` (the matcher's modes plug in here), over `map` (`None` for localizers without a map).
pub fn make_localizer(
    s: &SimInputs,
    p: &SimulateParams,
    map: Option<&crate::Constellation>,
) -> Result<Box<dyn PoseLocalizer>> {
    use crate::matching::Mode as M;
    use crate::sim::matcher::MatcherLocalizer;
    use crate::sim::tracker::TrackingLocalizer;
    let matcher = |mode: M| -> Result<Box<dyn PoseLocalizer>> {
        let mode = if s.mode == Mode::Global { M::Global } else { mode };
        let loaded;
        let map = match map {
            Some(m) => m,
            None => {
                loaded = load_map(s, p)?;
                &loaded
            }
        };
        let m = MatcherLocalizer::new(map, &p.matching, mode)?;
        Ok(match s.mode {
            Mode::Track => Box::new(TrackingLocalizer::new(m, p.track.clone())),
            _ => Box::new(m),
        })
    };
    match s.localizer {
        LocalizerKind::Consensus => matcher(M::Consensus),
        LocalizerKind::Thesis => matcher(M::Thesis),
        LocalizerKind::Odometry => Ok(Box::new(OdometryOnly)),
        LocalizerKind::Oracle => {
            let o = &p.oracle;
            Ok(Box::new(Oracle::new(o.sigma_m, o.sigma_heading_deg, o.min_stems, o.seed)))
        }
    }
}

/// Runs every path once with `p`; returns the per-pose results and the summary.
pub fn simulate(s: &SimInputs, l: &Loaded, p: &SimulateParams) -> Result<(Vec<PoseResult>, Summary)> {
    simulate_observed(s, l, p, None)
}

/// [`simulate`] that also logs the map, every pose and the results to a Rerun recorder.
pub fn simulate_observed(
    s: &SimInputs,
    l: &Loaded,
    p: &SimulateParams,
    rec: Option<&mut Recorder>,
) -> Result<(Vec<PoseResult>, Summary)> {
    simulate_logged(s, l, p, make_detector(s.detector, l, p)?.as_ref(), rec)
}

/// [`simulate`] with a given stem detector and, with `rec`, a Rerun log of the map, every pose and the results.
pub fn simulate_logged(
    s: &SimInputs,
    l: &Loaded,
    p: &SimulateParams,
    detector: &dyn StemDetector,
    mut rec: Option<&mut Recorder>,
) -> Result<(Vec<PoseResult>, Summary)> {
    p.matching.validate()?;
    let map = if uses_map(s) { Some(load_map(s, p)?) } else { None };
    if let Some(r) = rec.as_deref_mut() {
        log_inputs(r, s, p, map.as_ref())?;
    }
    let mut localizer = make_localizer(s, p, map.as_ref())?;
    let mut rp: RunParams = p.run.clone();
    if s.mode == Mode::Global {
        rp.prior = PriorMode::None;
    }
    let source = match (&l.boxes, &l.world) {
        (Some(b), _) => Some(ScanSource::Boxes(b)),
        (None, Some(w)) => Some(ScanSource::RayCast(Scene::new(w))),
        (None, None) => None,
    };
    let mut results = Vec::new();
    for (i, path) in l.paths.iter().enumerate() {
        let obs = rec.as_deref_mut().map(|r| r as &mut dyn PoseObserver);
        let (w, src) = (l.world.as_ref(), source.as_ref());
        results.extend(run_path_observed(w, src, path, i, detector, localizer.as_mut(), &rp, obs)?);
    }
    let run = serde_json::json!({
        "mode": s.mode, "detector": detector.name(), "localizer": localizer.name(),
        "world": s.world.as_ref().map(|p| p.display().to_string()),
    });
    let summary = summarise(&results, run);
    if let Some(r) = rec {
        r.log_simulation(&l.paths, &results, &summary)?;
    }
    Ok((results, summary))
}

/// Logs what a simulation starts from: the params, the world's orthophoto, the map.
fn log_inputs(r: &mut Recorder, s: &SimInputs, p: &SimulateParams, map: Option<&crate::Constellation>) -> Result<()> {
    r.log_params("simulate", p)?;
    let ortho = s.world.as_ref().map(|w| w.join(crate::sim::output::ORTHO_TIF)).filter(|o| o.exists());
    if let Some(o) = ortho {
        r.log_ortho(&crate::io::geotiff::read_raster(&o)?)?;
    }
    match map {
        Some(m) => r.log_constellation(m),
        None => Ok(()),
    }
}
