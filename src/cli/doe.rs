//! `canopus doe --world DIR AXIS...`: sweep simulation parameters; CSV + Pareto front.
//!
//! Each AXIS is `name=a..b:step`, `name=v1,v2,...` or `name=v`, where `name` is a dotted path
//! into `SimulateParams` (`truth_stems.range_m`) or a field name found once in it
//! (`range_m`). Every setting runs the whole simulation (all paths).

use std::path::PathBuf;

use clap::Args;

use canopus::eval::doe::{apply, grid, pareto_front, parse_axis, Setting};
use canopus::eval::metrics::PathSummary;
use canopus::io::maps::write_atomic;
use canopus::{Error, Result};

use canopus::sim::setup::{load, simulate, SimulateParams};

use super::simulate::SimSetup;

/// Arguments of `canopus doe`.
#[derive(Debug, Args)]
pub struct DoeArgs {
    #[command(flatten)]
    pub setup: SimSetup,
    /// Output folder (doe.csv, pareto.csv).
    #[arg(short, long)]
    pub out: PathBuf,
    /// Sweep axes, e.g. `truth_stems.range_m=5..25:5 min_stems=2..8:2`.
    #[arg(required = true)]
    pub axes: Vec<String>,
}

fn row(setting: &Setting, s: &PathSummary, pareto: bool) -> String {
    let mut cells: Vec<String> = setting.iter().map(|(_, v)| format!("{v}")).collect();
    let f = |v: f64| if v.is_finite() { format!("{v:.4}") } else { String::new() };
    cells.extend([
        s.poses.to_string(),
        s.fixes.to_string(),
        f(s.fix_rate),
        f(s.mean_m),
        f(s.std_m),
        f(s.rmse_m),
        f(s.p95_m),
        f(s.median_ms),
        u8::from(pareto).to_string(),
    ]);
    cells.join(",")
}

/// Runs `canopus doe`.
pub fn run(a: DoeArgs) -> Result<()> {
    let axes = a.axes.iter().map(|s| parse_axis(s)).collect::<Result<Vec<_>>>()?;
    let settings = grid(&axes)?;
    let base: SimulateParams = canopus::params::load(a.setup.params.as_deref())?;
    // Check every setting applies before running any.
    let params = settings.iter().map(|s| apply(&base, s)).collect::<Result<Vec<_>>>()?;
    let inputs = a.setup.inputs();
    let loaded = load(&inputs)?;
    let mut sums = Vec::with_capacity(settings.len());
    for (i, p) in params.iter().enumerate() {
        let (_, summary) = simulate(&inputs, &loaded, p)?;
        eprintln!(
            "doe {}/{}: {:?} -> rmse {:.3} m, fix rate {:.3}",
            i + 1,
            settings.len(),
            settings[i],
            summary.all.rmse_m,
            summary.all.fix_rate
        );
        sums.push(summary.all);
    }
    let front = pareto_front(&sums.iter().map(|s| (s.rmse_m, s.fix_rate)).collect::<Vec<_>>());
    let names: Vec<&str> = axes.iter().map(|a| a.name.as_str()).collect();
    let header = format!("{},poses,fixes,fix_rate,mean_m,std_m,rmse_m,p95_m,median_ms,pareto\n", names.join(","));
    let (mut all, mut par) = (header.clone(), header);
    for (i, (s, sum)) in settings.iter().zip(&sums).enumerate() {
        let line = row(s, sum, front.contains(&i));
        all.push_str(&line);
        all.push('\n');
        if front.contains(&i) {
            par.push_str(&line);
            par.push('\n');
        }
    }
    std::fs::create_dir_all(&a.out).map_err(|e| Error::io(&a.out, e))?;
    write_atomic(&a.out.join("doe.csv"), all.as_bytes())?;
    write_atomic(&a.out.join("pareto.csv"), par.as_bytes())?;
    print!("{par}");
    println!(
        "{} settings, {} on the Pareto front (rmse vs fix rate); wrote {}",
        settings.len(),
        front.len(),
        a.out.display()
    );
    Ok(())
}
