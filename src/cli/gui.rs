//! `canopus gui [--ortho X.tif [--height CHM.tif]] [--cloud Y.laz] [--map S.csv]
//! [--stems M.csv] [--labels L.csv] [--world DIR] [--params P.json] [--run DIR] [--view V]
//! [--screenshot OUT.png]`: the inspection tool.

use std::path::PathBuf;

use clap::{Args, ValueEnum};

use canopus::app::state::{Files, View};
use canopus::app::Launch;
use canopus::{Error, Result};

/// Arguments of `canopus gui`.
#[derive(Debug, Args)]
pub struct GuiArgs {
    /// Orthophoto (RGB) or canopy height model GeoTIFF.
    #[arg(long)]
    pub ortho: Option<PathBuf>,
    /// A canopy height model on the orthophoto's grid, read beside it for the canopy
    /// classifier (as `crowns --height`).
    #[arg(long, requires = "ortho")]
    pub height: Option<PathBuf>,
    /// Ground LiDAR scan (LAS/LAZ).
    #[arg(long)]
    pub cloud: Option<PathBuf>,
    /// Constellation map S (csv, geojson, gpkg).
    #[arg(long)]
    pub map: Option<PathBuf>,
    /// Stem map M (csv from `canopus stems`).
    #[arg(long)]
    pub stems: Option<PathBuf>,
    /// Hand labels (CSV; created on first save, autosaved; a .geojson is written next to it).
    #[arg(long)]
    pub labels: Option<PathBuf>,
    /// World folder of `canopus synth` (default: a small demo world generated in memory).
    #[arg(long)]
    pub world: Option<PathBuf>,
    /// Parameter preset: {"crowns":..,"stems":..,"matching":..} or a CrownParams file.
    #[arg(long)]
    pub params: Option<PathBuf>,
    /// A run to play in the Simulation view: the output folder of `canopus run` or of one of
    /// `canopus demo`'s tracks (`track.csv`, `submaps.csv`).
    #[arg(long)]
    pub run: Option<PathBuf>,
    /// View to open.
    #[arg(long, value_enum)]
    pub view: Option<ViewArg>,
    /// Run the view's stages to completion, write a PNG of the window, exit.
    #[arg(long)]
    pub screenshot: Option<PathBuf>,
}

/// The views, as command-line values.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum ViewArg {
    Overhead,
    Lidar,
    Matching,
    Simulation,
}

/// Opens the window (or takes the screenshot).
pub fn run(a: GuiArgs) -> Result<()> {
    for p in [&a.ortho, &a.height, &a.cloud, &a.map, &a.stems, &a.world, &a.params, &a.run].into_iter().flatten() {
        if !p.exists() {
            return Err(Error::param(None, format!("{}: no such file or folder", p.display())));
        }
    }
    let view = a.view.or(a.run.as_ref().map(|_| ViewArg::Simulation)).map(|v| match v {
        ViewArg::Overhead => View::Overhead,
        ViewArg::Lidar => View::Lidar,
        ViewArg::Matching => View::Matching,
        ViewArg::Simulation => View::Simulation,
    });
    let files = Files {
        ortho: a.ortho,
        height: a.height,
        cloud: a.cloud,
        map: a.map,
        stems: a.stems,
        labels: a.labels,
        world: a.world,
        params: a.params,
        run: a.run,
    };
    let launch = Launch { files, view, screenshot: a.screenshot };
    canopus::app::native::run_native(launch).map_err(Error::Invalid)
}
