//! The persisted part of the app: open files, parameters, the chosen view and layers.
//! Caches and jobs live in [`super::data`] and are never persisted.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use crate::lidar::StemParams;
use crate::matching::MatchParams;
use crate::overhead::CrownParams;

/// The four views.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum View {
    #[default]
    Overhead,
    Lidar,
    Matching,
    Simulation,
}

impl View {
    /// All views, in tab order.
    pub const ALL: [View; 4] = [View::Overhead, View::Lidar, View::Matching, View::Simulation];
    /// Tab title.
    pub fn title(self) -> &'static str {
        match self {
            View::Overhead => "Overhead",
            View::Lidar => "LiDAR",
            View::Matching => "Matching",
            View::Simulation => "Simulation",
        }
    }
}

/// Files the user opened (the CLI flags of `canopus gui`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(default)]
pub struct Files {
    pub ortho: Option<PathBuf>,
    /// A canopy height model on the orthophoto's grid, read beside it for the canopy
    /// classifier (`crowns --height`).
    pub height: Option<PathBuf>,
    pub cloud: Option<PathBuf>,
    /// Constellation map S.
    pub map: Option<PathBuf>,
    /// Stem map M.
    pub stems: Option<PathBuf>,
    /// Hand labels (CSV); also the autosave target.
    pub labels: Option<PathBuf>,
    /// World folder of `canopus synth`.
    pub world: Option<PathBuf>,
    /// Parameter preset (JSON with `crowns`, `stems`, `matching`).
    pub params: Option<PathBuf>,
    /// A localized run's output folder (`track.csv`, `submaps.csv`).
    pub run: Option<PathBuf>,
}

/// Raster layer shown under the crowns in the overhead view.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum OverheadLayer {
    #[default]
    Image,
    VegetationIndex,
    GreenMask,
    Grey,
    Blurred,
    Binary,
    Cleaned,
    Distance,
    Relief,
    Watershed,
}

impl OverheadLayer {
    pub const ALL: [OverheadLayer; 10] = [
        OverheadLayer::Image,
        OverheadLayer::VegetationIndex,
        OverheadLayer::GreenMask,
        OverheadLayer::Grey,
        OverheadLayer::Blurred,
        OverheadLayer::Binary,
        OverheadLayer::Cleaned,
        OverheadLayer::Distance,
        OverheadLayer::Relief,
        OverheadLayer::Watershed,
    ];
    pub fn title(self) -> &'static str {
        match self {
            OverheadLayer::Image => "image",
            OverheadLayer::VegetationIndex => "vegetation index / canopy probability",
            OverheadLayer::GreenMask => "green mask",
            OverheadLayer::Grey => "grey",
            OverheadLayer::Blurred => "blurred",
            OverheadLayer::Binary => "binary",
            OverheadLayer::Cleaned => "binary (cleaned)",
            OverheadLayer::Distance => "distance transform",
            OverheadLayer::Relief => "flooded relief (grey-weighted)",
            OverheadLayer::Watershed => "watershed labels",
        }
    }
}

/// How the LiDAR top-down view colours points.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum ColourBy {
    #[default]
    Height,
    Class,
    HeightAboveGround,
}

impl ColourBy {
    pub const ALL: [ColourBy; 3] = [ColourBy::Height, ColourBy::Class, ColourBy::HeightAboveGround];
    pub fn title(self) -> &'static str {
        match self {
            ColourBy::Height => "height",
            ColourBy::Class => "class",
            ColourBy::HeightAboveGround => "height above ground",
        }
    }
}

/// Overlay toggles.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Overlays {
    pub valid: bool,
    pub rejected: bool,
    pub centroids: bool,
    pub labels: bool,
    pub dtm: bool,
    pub slice: bool,
}

impl Default for Overlays {
    fn default() -> Self {
        Overlays { valid: true, rejected: true, centroids: true, labels: true, dtm: false, slice: true }
    }
}

/// Everything that persists between runs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(default)]
pub struct AppState {
    pub files: Files,
    pub crowns: CrownParams,
    pub stems: StemParams,
    pub matching: MatchParams,
    pub view: View,
    pub layer: OverheadLayer,
    pub colour: ColourBy,
    pub overlays: Overlays,
    /// Click adds / drag moves labels instead of panning.
    pub label_mode: bool,
    /// Matching view: pose of the demo path to localize.
    pub demo_pose: DemoPose,
    /// Overhead view: most settings a fit of the crown parameters tries.
    pub tune_budget: TuneBudget,
}

/// The budget of "Fit parameters to my labels" (default that of `canopus tune crowns`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(transparent)]
pub struct TuneBudget(pub usize);

impl Default for TuneBudget {
    fn default() -> Self {
        TuneBudget(crate::eval::tune::TuneParams::default().budget)
    }
}

/// The demo pose the Matching view localizes; by default the first whose submap holds the
/// full 25 m of travel (50 poses 0.5 m apart).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(transparent)]
pub struct DemoPose(pub usize);

impl Default for DemoPose {
    fn default() -> Self {
        DemoPose(50)
    }
}
