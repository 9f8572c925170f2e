//! `canopus-bench`: the benchmarks that print speed and memory figures, with the Python peers
//! run side by side where a peers venv exists. Apart from the `canopus` command line, which
//! holds only what a user runs; the whole-process benchmarks run the `canopus` binary built
//! beside this one.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

use canopus::{Error, Result};

mod crowns;
#[cfg(feature = "gui")]
mod gui;
mod matching;
mod rerun;
mod stems;
mod synth;
#[path = "../cli/usage.rs"]
mod usage;

/// canopus-bench: speed and memory figures of the canopus stages, peers side by side.
#[derive(Debug, Parser)]
#[command(name = "canopus-bench", version, long_about = None)]
struct Bench {
    #[command(subcommand)]
    what: BenchWhat,
}

/// What to benchmark.
#[derive(Debug, Subcommand)]
enum BenchWhat {
    /// The crown pipeline: OSBS_029 and a 5000 x 5000 image (the thesis's size).
    Crowns(crowns::BenchCrownsArgs),
    /// The stem pipeline: points/s per stage, peak memory, the numpy peer side by side.
    Stems(stems::BenchStemsArgs),
    /// Matching: thesis/consensus/global fix times, index build and size, Python peer ratio.
    Matching(matching::BenchArgs),
    /// World generation, orthophoto + CHM rendering, ray casting.
    Synth(synth::BenchSynthArgs),
    /// The simulator with and without a Rerun recording (`--rrd`): time overhead.
    Rerun(rerun::BenchRerunArgs),
    /// The inspection tool, headless: slider-to-view latency, frame time while panning.
    #[cfg(feature = "gui")]
    Gui(gui::BenchGuiArgs),
}

fn main() -> ExitCode {
    let result = match Bench::parse().what {
        BenchWhat::Crowns(a) => crowns::run(a),
        BenchWhat::Stems(a) => stems::run(a),
        BenchWhat::Matching(a) => matching::run(a),
        BenchWhat::Synth(a) => synth::run(a),
        BenchWhat::Rerun(a) => rerun::run(a),
        #[cfg(feature = "gui")]
        BenchWhat::Gui(a) => gui::run(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("canopus-bench: error: {e}");
            ExitCode::FAILURE
        }
    }
}

/// The `canopus` binary beside this one (cargo builds both into the same folder).
fn canopus_exe() -> Result<PathBuf> {
    let me = std::env::current_exe().map_err(|e| Error::io("canopus-bench", e))?;
    let exe = me.with_file_name(format!("canopus{}", std::env::consts::EXE_SUFFIX));
    if exe.is_file() {
        Ok(exe)
    } else {
        Err(Error::Invalid(format!("{} is missing: build it with `cargo build --release`", exe.display())))
    }
}
