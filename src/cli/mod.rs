//! Subcommands; each lives in its own file and only parses, calls the library, and prints.

use clap::{Parser, Subcommand};

use canopus::Result;

mod chm;
mod crowns;
mod demo;
mod doe;
mod eval;
mod ground;
#[cfg(feature = "gui")]
mod gui;
mod index;
mod localize;
mod overwrite;
mod params;
mod region;
mod rerun_args;
mod run;
mod serve;
mod simulate;
mod stems;
mod synth;
mod track;
mod train_ground;
mod tune;
#[allow(dead_code)] // the thread clock is for canopus-bench, which includes this file
mod usage;

/// canopus: find a ground robot in a forest by matching LiDAR stems to overhead crowns.
#[derive(Debug, Parser)]
#[command(name = "canopus", version, about, long_about = None)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

/// All subcommands.
// One is parsed per process: the size of the largest variant does not matter.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Canopy height model GeoTIFF of an airborne or drone point cloud.
    Chm(chm::ChmArgs),
    /// Detect tree crowns in an orthophoto or canopy height model -> constellation map.
    Crowns(crowns::CrownsArgs),
    /// Crowns of a region's tiles from a manifest (STAC or CSV), one tile per job.
    Map(region::MapArgs),
    /// Join the parts of `canopus map` into the region's map and global index.
    Merge(region::MergeArgs),
    /// Score detections against truth.
    Eval(eval::EvalArgs),
    /// Print the default parameters of a stage as JSON.
    Params(params::ParamsArgs),
    /// Stem map M of a ground LiDAR scan (CSV x,y,radius_m,rmse_m,n_points,z_m).
    Stems(stems::StemsArgs),
    /// Classify ground points (class 2) and write LAS/LAZ.
    Ground(ground::GroundArgs),
    /// Train the ground SVM on a cloud's class-2 labels.
    TrainGround(train_ground::TrainGroundArgs),
    /// Localize a stem map against a constellation map; prints the fix as JSON.
    Localize(localize::LocalizeArgs),
    /// Build the global pattern index of a map (for `localize --global`).
    Index(index::IndexArgs),
    /// Kalman filter + smoother over fixes and odometry.
    Track(track::TrackArgs),
    /// Localize a run (frames of stems + odometry) frame by frame: track.csv, summary.json.
    Run(run::RunArgs),
    /// Live mode: JSON frames on stdin or a loopback TCP port, one JSON fix per frame back.
    Serve(serve::ServeArgs),
    /// Generate a synthetic forest world: truth, orthophoto, CHM, path, LiDAR scans.
    Synth(synth::SynthArgs),
    /// Drive a simulated robot along paths: stems + localization per pose, Table 9.
    Simulate(simulate::SimulateArgs),
    /// Sweep simulation parameters (grid), CSV and Pareto front of error vs fix rate.
    Doe(doe::DoeArgs),
    /// Fit the crown parameters to hand labels (held-out fold) -> a preset.
    Tune(tune::TuneArgs),
    /// The main job on generated default data: world, crowns, scans, stems, fixes, Table 9.
    Demo(demo::DemoArgs),
    /// The inspection tool: every stage shown and tuned live, hand labels, export.
    #[cfg(feature = "gui")]
    Gui(gui::GuiArgs),
}

/// Runs the chosen subcommand.
pub fn run(cli: Cli) -> Result<()> {
    overwrite::refuse_overwriting_inputs(&cli.command)?;
    match cli.command {
        Command::Chm(a) => chm::run(a),
        Command::Crowns(a) => crowns::run(a),
        Command::Map(a) => region::run_map(a),
        Command::Merge(a) => region::run_merge(a),
        Command::Eval(a) => eval::run(a),
        Command::Params(a) => params::run(a),
        Command::Stems(a) => stems::run(a),
        Command::Ground(a) => ground::run(a),
        Command::TrainGround(a) => train_ground::run(a),
        Command::Localize(a) => localize::run(a),
        Command::Index(a) => index::run(a),
        Command::Track(a) => track::run(a),
        Command::Run(a) => run::run(a),
        Command::Serve(a) => serve::run(a),
        Command::Synth(a) => synth::run(a),
        Command::Simulate(a) => simulate::run(a),
        Command::Doe(a) => doe::run(a),
        Command::Tune(a) => tune::run(a),
        Command::Demo(a) => demo::run(a),
        #[cfg(feature = "gui")]
        Command::Gui(a) => gui::run(a),
    }
}
