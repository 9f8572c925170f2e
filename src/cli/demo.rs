//! `canopus demo`: the main job on generated default data.
//!
//! 1. Generate the default synthetic world (orthophoto with a 2.1 m georeferencing error,
//!    CHM, truth, one path) into a temporary folder.
//! 2. Detect the crowns of the orthophoto -> the constellation map S.
//! 3. Along the path: ray-cast a LiDAR scan per pose, detect the stems, localize with the
//!    thesis matcher and with the consensus matcher.
//! 4. Print the Table-9 summary of both, side by side.

use std::path::PathBuf;

use clap::Args;

use canopus::eval::metrics::table9;
use canopus::sim::output::{synthesize, SynthParams};
use canopus::{Error, Result};

use super::rerun_args::{finish, RerunArgs};
use super::simulate::{
    load, simulate_observed, write_outputs, DetectorKind, LocalizerKind, Mode, SimSetup, SimulateParams,
};

/// Arguments of `canopus demo`.
#[derive(Debug, Args)]
pub struct DemoArgs {
    /// Keep the generated world and results here (default: a temporary folder, removed).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// World seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Rerun sink: the consensus run (map, scans, stems, fixes, errors) is logged.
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
    let (world, paths, _) = synthesize(&world_dir, &sp)?;
    let poses: usize = paths.iter().map(|p| p.poses.len()).sum();
    println!(
        "demo world: {0:.0} m x {0:.0} m, {1} trees, {poses} poses, map error RMS {2:.2} m ({3})",
        world.size_m(),
        world.trees.len(),
        world.georef_error.rms(world.size_m()),
        world_dir.display()
    );
    let p = SimulateParams::default();
    let map = super::simulate::load_map(&setup(&world_dir, LocalizerKind::Consensus), &p)?;
    println!("crowns: {} trees in the constellation map from ortho.tif", map.trees.len());
    for kind in [LocalizerKind::Thesis, LocalizerKind::Consensus] {
        let s = setup(&world_dir, kind);
        let r = if kind == LocalizerKind::Consensus { rec.as_mut() } else { None };
        let (results, summary) = simulate_observed(&s, &load(&s)?, &p, r)?;
        write_outputs(&dir.join(format!("{kind:?}").to_lowercase()), &results, &summary)?;
        println!("\n{kind:?} matcher (stems from ray-cast VLP-16 scans):");
        print!("{}", table9(&summary));
    }
    finish(rec, &a.viz)?;
    if keep {
        println!("\nwrote {}", dir.display());
    } else {
        let _ = std::fs::remove_dir_all(&dir);
    }
    Ok(())
}

fn setup(world: &std::path::Path, localizer: LocalizerKind) -> SimSetup {
    SimSetup {
        world: Some(world.to_path_buf()),
        path: None,
        mode: Mode::Local,
        detector: DetectorKind::Lidar,
        localizer,
        map: None,
        cloud: None,
        params: None,
    }
}
