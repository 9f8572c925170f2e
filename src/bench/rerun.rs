//! `canopus-bench rerun --world DIR`: what `--rrd` adds to the simulator's run time.
//!
//! Runs the same simulation `--repeat` times without and with a Rerun recording to a
//! temporary `.rrd` (alternating, so drifting machine load hits both alike), in one process,
//! and prints the mean wall and CPU time of each and the overhead in percent. The recorded
//! runs include the final flush of the file.

use std::path::PathBuf;
use std::time::Instant;

use clap::Args;

use canopus::viz::Recorder;
use canopus::{Error, Result};

use super::usage::process_cpu_secs;
use canopus::sim::setup::{load, simulate_observed, DetectorKind, LocalizerKind, Mode, SimInputs, SimulateParams};

/// Arguments of `canopus-bench rerun`.
#[derive(Debug, Args)]
pub struct BenchRerunArgs {
    /// World folder written by `canopus synth`.
    #[arg(long)]
    pub world: PathBuf,
    /// Runs of each kind.
    #[arg(long, default_value_t = 5)]
    pub repeat: usize,
    /// Stem detector (lidar: ray-cast scans, logged as point clouds).
    #[arg(long, value_enum, default_value_t = DetectorKind::Lidar)]
    pub detector: DetectorKind,
}

/// Wall and CPU seconds of one run, and the recording size.
struct Timing {
    wall_s: f64,
    cpu_s: f64,
    rrd_mb: f64,
}

/// Runs the benchmark and prints a table.
pub fn run(a: BenchRerunArgs) -> Result<()> {
    let s = SimInputs {
        world: Some(a.world.clone()),
        path: None,
        mode: Mode::Local,
        detector: a.detector,
        localizer: LocalizerKind::Consensus,
        map: None,
        cloud: None,
    };
    let p = SimulateParams::default();
    let l = load(&s)?;
    let rrd = std::env::temp_dir().join(format!("canopus-bench-rerun-{}.rrd", std::process::id()));
    let (mut off, mut on) = (Vec::new(), Vec::new());
    for k in 0..a.repeat.max(1) {
        off.push(timed(|| simulate_observed(&s, &l, &p, None).map(|_| 0.0))?);
        on.push(timed(|| {
            let mut rec = Recorder::save(&rrd)?;
            simulate_observed(&s, &l, &p, Some(&mut rec))?;
            rec.finish()?;
            let bytes = std::fs::metadata(&rrd).map_err(|e| Error::io(&rrd, e))?.len();
            Ok(bytes as f64 / 1e6)
        })?);
        eprintln!("bench rerun: round {}: {:.2} s without, {:.2} s with --rrd", k + 1, off[k].wall_s, on[k].wall_s);
    }
    let _ = std::fs::remove_file(&rrd);
    print_table(&a, &off, &on);
    Ok(())
}

fn timed(f: impl FnOnce() -> Result<f64>) -> Result<Timing> {
    let (t, c) = (Instant::now(), process_cpu_secs());
    let rrd_mb = f()?;
    let cpu_s = match (c, process_cpu_secs()) {
        (Some(a), Some(b)) => b - a,
        _ => f64::NAN,
    };
    Ok(Timing { wall_s: t.elapsed().as_secs_f64(), cpu_s, rrd_mb })
}

fn mean(v: impl Iterator<Item = f64>) -> f64 {
    let v: Vec<f64> = v.collect();
    v.iter().sum::<f64>() / v.len().max(1) as f64
}

fn print_table(a: &BenchRerunArgs, off: &[Timing], on: &[Timing]) {
    let (w0, w1) = (mean(off.iter().map(|t| t.wall_s)), mean(on.iter().map(|t| t.wall_s)));
    let (c0, c1) = (mean(off.iter().map(|t| t.cpu_s)), mean(on.iter().map(|t| t.cpu_s)));
    let pct = |a: f64, b: f64| 100.0 * (b - a) / a;
    println!("world {} ({:?} detector), {} runs each", a.world.display(), a.detector, off.len());
    println!("{:<14} {:>10} {:>10} {:>10}", "", "wall s", "cpu s", "rrd MB");
    println!("{:<14} {:>10.3} {:>10.3} {:>10}", "simulate", w0, c0, "-");
    println!("{:<14} {:>10.3} {:>10.3} {:>10.1}", "simulate --rrd", w1, c1, mean(on.iter().map(|t| t.rrd_mb)));
    println!("overhead: wall {:+.1} %, cpu {:+.1} %", pct(w0, w1), pct(c0, c1));
}
