//! `canopus simulate --world DIR [--path P.csv] [--mode local|global|track] -o OUT`: the
//! command line over [`canopus::sim::setup`] (the detectors, maps and localizers).

use std::path::{Path, PathBuf};

use clap::Args;

use canopus::eval::metrics::{table9, write_poses_csv, write_summary_json, PoseResult, Summary};
use canopus::sim::setup::{load, simulate_observed, DetectorKind, LocalizerKind, Mode, SimInputs, SimulateParams};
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

impl SimSetup {
    /// The library's inputs.
    pub fn inputs(&self) -> SimInputs {
        SimInputs {
            world: self.world.clone(),
            path: self.path.clone(),
            mode: self.mode,
            detector: self.detector,
            localizer: self.localizer,
            map: self.map.clone(),
            cloud: self.cloud.clone(),
        }
    }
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

/// Runs `canopus simulate`.
pub fn run(a: SimulateArgs) -> Result<()> {
    let p: SimulateParams = canopus::params::load(a.setup.params.as_deref())?;
    let inputs = a.setup.inputs();
    let l = load(&inputs)?;
    let mut rec = a.viz.open()?;
    let (results, summary) = simulate_observed(&inputs, &l, &p, rec.as_mut())?;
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
