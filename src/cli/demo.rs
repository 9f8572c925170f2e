//! `canopus demo`: the main job on generated default data.
//!
//! 1. Generate the default synthetic world (orthophoto with a 2.1 m georeferencing error,
//!    CHM, truth, one path) into a temporary folder.
//! 2. Detect the crowns of the orthophoto -> the constellation map S.
//! 3. Along the path: ray-cast a LiDAR scan per pose (an Ouster OS1-64 on a 1 m mast),
//!    detect the stems once (replayed for every matcher), localize with the thesis
//!    matcher, with the consensus matcher, and with consensus inside the Kalman filter (track).
//! 4. Print the Table-9 summary of each, and dead reckoning's for reference.

use std::path::PathBuf;

use clap::Args;

use canopus::eval::metrics::table9;
use canopus::sim::output::{synthesize, SynthParams};
use canopus::sim::scan::ScanPattern;
use canopus::{Error, Result};

use super::rerun_args::{finish, RerunArgs};
use super::simulate::{
    load, make_detector, simulate_logged, write_outputs, DetectorKind, LocalizerKind, Mode, SimSetup, SimulateParams,
};
use canopus::sim::replay::Replay;

/// Arguments of `canopus demo`.
#[derive(Debug, Args)]
pub struct DemoArgs {
    /// Keep the generated world and results here (default: a temporary folder, removed).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// World seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Poses along the path, 0.5 m apart.
    #[arg(long, default_value_t = 200)]
    pub poses: usize,
    /// Rerun sink: the track run (map, scans, stems, fixes, errors) is logged.
    #[command(flatten)]
    pub viz: RerunArgs,
}

/// Runs the demo and prints its tables.
pub fn run(a: DemoArgs) -> Result<()> {
    let keep = a.out.is_some();
    let mut rec = a.viz.open()?;
    let dir =
        a.out.clone().unwrap_or_else(|| std::env::temp_dir().join(format!("canopus-demo-{}", std::process::id())));
    std::fs::create_dir_all(&dir).map_err(|e| Error::io(&dir, e))?;
    let world_dir = dir.join("world");
    let mut sp = SynthParams::default();
    sp.world.seed = a.seed;
    sp.scans = false;
    sp.path.poses = a.poses;
    let (world, paths, _) = synthesize(&world_dir, &sp)?;
    let poses: usize = paths.iter().map(|p| p.poses.len()).sum();
    println!(
        "demo world: {0:.0} m x {0:.0} m, {1} trees, {poses} poses, map error RMS {2:.2} m ({3})",
        world.size_m(),
        world.trees.len(),
        world.georef_error.rms(world.size_m()),
        world_dir.display()
    );
    let mut p = SimulateParams::default();
    p.run.scan.pattern = ScanPattern::Os1_64;
    let map = super::simulate::load_map(&setup(&world_dir, LocalizerKind::Consensus, Mode::Local), &p)?;
    println!("crowns: {} trees in the constellation map from ortho.tif", map.trees.len());
    let runs = [
        (LocalizerKind::Thesis, Mode::Local, "thesis matcher (35 m box, grid of ICP starts)"),
        (LocalizerKind::Consensus, Mode::Local, "consensus matcher (odometry prior and its sigma)"),
        (LocalizerKind::Consensus, Mode::Track, "track: consensus inside the Kalman filter"),
        (LocalizerKind::Odometry, Mode::Local, "dead reckoning only (no map), for reference"),
    ];
    let first = setup(&world_dir, LocalizerKind::Consensus, Mode::Local);
    let loaded = load(&first)?;
    let lidar = make_detector(DetectorKind::Lidar, &loaded, &p)?;
    let replay = Replay::new(lidar.as_ref());
    for (i, (kind, mode, what)) in runs.into_iter().enumerate() {
        if i > 0 {
            replay.replay();
        }
        let r = if mode == Mode::Track { rec.as_mut() } else { None };
        let (results, summary) = simulate_logged(&setup(&world_dir, kind, mode), &loaded, &p, &replay, r)?;
        let name = if mode == Mode::Track { "track".to_string() } else { format!("{kind:?}").to_lowercase() };
        write_outputs(&dir.join(name), &results, &summary)?;
        println!("\n{what}; stems from ray-cast OS1-64 scans:");
        print!("{}", table9(&summary));
    }
    println!("\n(stems are detected once and replayed: after the first table, median_ms is matching time only)");
    finish(rec, &a.viz)?;
    if keep {
        println!("\nwrote {}", dir.display());
    } else {
        let _ = std::fs::remove_dir_all(&dir);
    }
    Ok(())
}

fn setup(world: &std::path::Path, localizer: LocalizerKind, mode: Mode) -> SimSetup {
    SimSetup {
        world: Some(world.to_path_buf()),
        path: None,
        mode,
        detector: DetectorKind::Lidar,
        localizer,
        map: None,
        cloud: None,
        params: None,
    }
}
