//! `canopus params STAGE`: print a stage's default parameters as JSON.

use clap::{Args, ValueEnum};

use canopus::params::to_json;
use canopus::Result;

/// Arguments of `canopus params`.
#[derive(Debug, Args)]
pub struct ParamsArgs {
    /// Which stage's parameters to print.
    pub stage: Stage,
}

/// The stages that have parameters.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum Stage {
    /// Overhead crown pipeline (`CrownParams`).
    Crowns,
    /// Ground LiDAR stem pipeline (`StemParams`).
    Stems,
    /// Matching / localization (`MatchParams`).
    Matching,
    /// Canopy height model of a cloud (`CanopyParams`, for `canopus chm`).
    Canopy,
    /// A localized run (`canopus run --params`: matching and the run pipeline).
    Run,
    /// The demo (`DemoParams`, for `canopus demo --params`).
    Demo,
}

/// Prints the defaults.
pub fn run(a: ParamsArgs) -> Result<()> {
    let json = match a.stage {
        Stage::Crowns => to_json(&canopus::overhead::CrownParams::default()),
        Stage::Stems => to_json(&canopus::lidar::StemParams::default()),
        Stage::Matching => to_json(&canopus::matching::MatchParams::default()),
        Stage::Canopy => to_json(&canopus::lidar::canopy::CanopyParams::default()),
        Stage::Run => to_json(&super::run::RunFileParams::default()),
        Stage::Demo => to_json(&canopus::run::demo::DemoParams::default()),
    };
    println!("{json}");
    Ok(())
}
