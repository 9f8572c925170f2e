//! The [`Recorder`] API of a build without the feature `rerun` (or on wasm32): every
//! constructor returns an error, so the log methods are never reached.

use std::path::Path;

use serde::Serialize;

use crate::error::{Error, Result};
use crate::eval::metrics::{PoseResult, Summary};
use crate::io::cloud::Cloud;
use crate::io::geotiff::Raster;
use crate::lidar::StemStages;
use crate::map::{Constellation, StemMap};
use crate::matching::Fix;
use crate::overhead::CrownStages;
use crate::sim::path::RobotPath;
use crate::sim::run::{PoseDetail, PoseObserver};

/// Application id of every canopus recording.
pub const RECORDING_ID_APP: &str = "canopus";

/// Stand-in for the Rerun recorder; cannot be constructed.
pub struct Recorder {
    never: std::convert::Infallible,
}

fn disabled() -> Error {
    Error::Invalid(
        "this canopus was built without Rerun support: rebuild with `--features rerun` (native only) to use --rerun/--rrd"
            .into(),
    )
}

#[allow(missing_docs, clippy::missing_errors_doc)]
impl Recorder {
    pub fn spawn() -> Result<Recorder> {
        Err(disabled())
    }
    pub fn connect(_url: Option<&str>) -> Result<Recorder> {
        Err(disabled())
    }
    pub fn save(_path: &Path) -> Result<Recorder> {
        Err(disabled())
    }
    pub fn spawn_and_save(_path: &Path) -> Result<Recorder> {
        Err(disabled())
    }
    pub fn flush(&self) -> Result<()> {
        match self.never {}
    }
    pub fn finish(self) -> Result<()> {
        match self.never {}
    }
    pub fn log_params(&self, _name: &str, _params: &impl Serialize) -> Result<()> {
        match self.never {}
    }
    pub fn log_ortho(&mut self, _r: &Raster) -> Result<()> {
        match self.never {}
    }
    pub fn log_constellation(&mut self, _c: &Constellation) -> Result<()> {
        match self.never {}
    }
    pub fn log_crowns(&mut self, _r: &Raster, _s: &CrownStages) -> Result<()> {
        match self.never {}
    }
    pub fn log_stems(&self, _cloud: &Cloud, _s: &StemStages) -> Result<()> {
        match self.never {}
    }
    pub fn log_fix(&mut self, _map: &Constellation, _stems: &StemMap, _fix: &Fix) -> Result<()> {
        match self.never {}
    }
    pub fn log_simulation(&mut self, _paths: &[RobotPath], _results: &[PoseResult], _summary: &Summary) -> Result<()> {
        match self.never {}
    }
    pub fn log_run(
        &mut self,
        _frames: &[crate::run::pipeline::FrameResult],
        _dr: &[crate::matching::geom::Pose2],
    ) -> Result<()> {
        match self.never {}
    }
}

impl PoseObserver for Recorder {
    fn observe(&mut self, _pose: &PoseDetail) -> Result<()> {
        match self.never {}
    }
}
