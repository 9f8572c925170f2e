//! `canopus simulate --world DIR [--path P.csv] [--mode local|global|track] -o OUT`.
//!
//! All the wiring of detectors and localizers lives here ([`make_detector`],
//! [`make_localizer`]), so new modes are added in one place; `canopus doe` reuses it.

use std::path::{Path, PathBuf};

use clap::{Args, ValueEnum};
use serde::{Deserialize, Serialize};

use canopus::eval::metrics::{summarise, table9, write_poses_csv, write_summary_json, PoseResult, Summary};
use canopus::lidar::StemParams;
use canopus::sim::cloudbox::{CloudBoxes, DEFAULT_BOX_M};
use canopus::sim::output::{read_world, PATH_CSV};
use canopus::sim::path::{read_paths, RobotPath};
use canopus::sim::run::{
    run_path_observed, OdometryOnly, Oracle, PoseLocalizer, PoseObserver, PriorMode, RunParams, ScanSource,
    StemDetector, TruthStems, TruthStemsParams,
};
use canopus::sim::scan::Scene;
use canopus::sim::world::World;
use canopus::viz::Recorder;
use canopus::{Error, Result};

use super::rerun_args::RerunArgs;

/// Arguments shared by `simulate` and `doe`.
#[derive(Debug, Args, Clone)]
pub struct SimSetup {
    /// World folder written by `canopus synth` (world.json, path.csv).
    #[arg(long)]
    pub world: Option<PathBuf>,
    /// Path CSV (easting,northing[,heading_deg][,path]); default: the world's path.csv.
    #[arg(long)]
    pub path: Option<PathBuf>,
    /// Localization mode: local (the odometry prior), global (no prior), track (the matcher
    /// inside an online Kalman filter whose prediction is the prior).
    #[arg(long, value_enum, default_value_t = Mode::Local)]
    pub mode: Mode,
    /// Stem detector.
    #[arg(long, value_enum, default_value_t = DetectorKind::Truth)]
    pub detector: DetectorKind,
    /// Localizer.
    #[arg(long, value_enum, default_value_t = LocalizerKind::Consensus)]
    pub localizer: LocalizerKind,
    /// Constellation map S (csv, geojson, gpkg); default: the crowns of the world's ortho.tif
    /// found by the overhead pipeline with the `crowns` params.
    #[arg(long)]
    pub map: Option<PathBuf>,
    /// Cut scans from this big cloud (35 m boxes) instead of ray casting.
    #[arg(long)]
    pub cloud: Option<PathBuf>,
    /// JSON file of `SimulateParams`.
    #[arg(long)]
    pub params: Option<PathBuf>,
}

/// Arguments of `canopus simulate`.
#[derive(Debug, Args)]
pub struct SimulateArgs {
    #[command(flatten)]
    pub setup: SimSetup,
    /// Output folder (poses.csv, summary.json).
    #[arg(short, long)]
    pub out: PathBuf,
    #[command(flatten)]
    pub viz: RerunArgs,
}

/// Localization modes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Mode {
    Local,
    Global,
    Track,
}

/// Stem detectors.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum DetectorKind {
    /// Truth stems within range, with occlusion, misses and noise (no ray casting).
    Truth,
    /// The stem pipeline (`canopus::lidar`) on ray-cast scans or cloud boxes.
    Lidar,
}

/// Localizers.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum, Serialize)]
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
    pub run: RunParams,
    /// Stem pipeline parameters (`--detector lidar`).
    pub stems: StemParams,
    pub truth_stems: TruthStemsParams,
    pub oracle: OracleParams,
    /// Overhead pipeline parameters (the map from the world's orthophoto).
    pub crowns: canopus::overhead::CrownParams,
    /// Matcher parameters.
    pub matching: canopus::matching::MatchParams,
    /// Kalman filter parameters (`--mode track`).
    pub track: canopus::tracking::TrackParams,
}

/// A loaded world, its paths and (optionally) a big cloud.
pub struct Loaded {
    pub world: Option<World>,
    pub paths: Vec<RobotPath>,
    pub boxes: Option<CloudBoxes>,
}

/// Loads the world, the paths and the big cloud named by `s`.
pub fn load(s: &SimSetup) -> Result<Loaded> {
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
        .map(|c| canopus::io::cloud::read_cloud(c).map(|cl| CloudBoxes::new(cl, DEFAULT_BOX_M)))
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
        DetectorKind::Lidar => Ok(Box::new(canopus::sim::lidar_stems::LidarStems::new(&p.stems)?)),
    }
}

/// The constellation map: `--map`, else the crowns of the world's orthophoto.
pub fn load_map(s: &SimSetup, p: &SimulateParams) -> Result<canopus::Constellation> {
    if let Some(m) = &s.map {
        return canopus::io::maps::read_constellation(m);
    }
    let dir = s
        .world
        .as_ref()
        .ok_or_else(|| Error::param(None, "the matcher needs --map S.csv or --world DIR (with ortho.tif)"))?;
    let ortho = dir.join(canopus::sim::output::ORTHO_TIF);
    Ok(canopus::overhead::tiles::run_tiled(&ortho, &p.crowns, canopus::overhead::tiles::DEFAULT_TILE_PX, false)?
        .constellation)
}

/// Whether the localizer of `s` matches against a constellation map.
pub fn uses_map(s: &SimSetup) -> bool {
    matches!(s.localizer, LocalizerKind::Consensus | LocalizerKind::Thesis)
}

/// The localizer of `kind` (the matcher's modes plug in here), over `map` (`None` for localizers without a map).
pub fn make_localizer_with(
    s: &SimSetup,
    p: &SimulateParams,
    map: Option<&canopus::Constellation>,
) -> Result<Box<dyn PoseLocalizer>> {
    use canopus::matching::Mode as M;
    use canopus::sim::matcher::MatcherLocalizer;
    use canopus::sim::tracker::TrackingLocalizer;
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
        let m = MatcherLocalizer::new(map, &p.matching, mode);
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
pub fn simulate(s: &SimSetup, l: &Loaded, p: &SimulateParams) -> Result<(Vec<PoseResult>, Summary)> {
    simulate_observed(s, l, p, None)
}

/// [`simulate`] that also logs the map, every pose and the results to a Rerun recorder.
pub fn simulate_observed(
    s: &SimSetup,
    l: &Loaded,
    p: &SimulateParams,
    rec: Option<&mut Recorder>,
) -> Result<(Vec<PoseResult>, Summary)> {
    simulate_logged(s, l, p, make_detector(s.detector, l, p)?.as_ref(), rec)
}

/// [`simulate`] with a given stem detector and, with `rec`, a Rerun log of the map, every pose and the results.
pub fn simulate_logged(
    s: &SimSetup,
    l: &Loaded,
    p: &SimulateParams,
    detector: &dyn StemDetector,
    mut rec: Option<&mut Recorder>,
) -> Result<(Vec<PoseResult>, Summary)> {
    let map = if uses_map(s) { Some(load_map(s, p)?) } else { None };
    if let Some(r) = rec.as_deref_mut() {
        log_inputs(r, s, p, map.as_ref())?;
    }
    let mut localizer = make_localizer_with(s, p, map.as_ref())?;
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
fn log_inputs(r: &mut Recorder, s: &SimSetup, p: &SimulateParams, map: Option<&canopus::Constellation>) -> Result<()> {
    r.log_params("simulate", p)?;
    let ortho = s.world.as_ref().map(|w| w.join(canopus::sim::output::ORTHO_TIF)).filter(|o| o.exists());
    if let Some(o) = ortho {
        r.log_ortho(&canopus::io::geotiff::read_raster(&o)?)?;
    }
    match map {
        Some(m) => r.log_constellation(m),
        None => Ok(()),
    }
}

/// Runs `canopus simulate`.
pub fn run(a: SimulateArgs) -> Result<()> {
    let p: SimulateParams = canopus::params::load(a.setup.params.as_deref())?;
    let l = load(&a.setup)?;
    let mut rec = a.viz.open()?;
    let (results, summary) = simulate_observed(&a.setup, &l, &p, rec.as_mut())?;
    super::rerun_args::finish(rec, &a.viz)?;
    write_outputs(&a.out, &results, &summary)?;
    print!("{}", table9(&summary));
    println!("wrote {}", a.out.display());
    Ok(())
}

/// Writes `poses.csv` and `summary.json` into `out`.
pub fn write_outputs(out: &Path, results: &[PoseResult], summary: &Summary) -> Result<()> {
    std::fs::create_dir_all(out).map_err(|e| Error::io(out, e))?;
    write_poses_csv(&out.join("poses.csv"), results)?;
    write_summary_json(&out.join("summary.json"), summary)
}
