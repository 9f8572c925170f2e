//! # canopus: absolute forest localization without GNSS
//!
//! A ground robot's LiDAR sees tree stems; a georeferenced overhead image shows tree crowns.
//! Conifer crowns sit above their stems, so the handful of stems seen from the ground is a
//! small "constellation" that can be found inside the big one seen from above. Matching the
//! two gives the robot's position in UTM (Hussein, MIT 2014).
//!
//! The data flow, one module per thesis chapter:
//!
//! 1. [`overhead`] (ch. 3): orthophoto or canopy height model -> crowns -> [`map::Constellation`].
//! 2. `lidar` (ch. 4): ground scan -> ground filter -> DTM -> breast-height slice -> circle
//!    fits -> [`map::StemMap`].
//! 3. `matching` (ch. 5): constellation + stem map (+ prior) -> a fix with its uncertainty.
//! 4. `sim` / [`eval`] (ch. 6): simulated robot paths, errors per pose, tables, sweeps.
//!
//! Every stage is a pure function with a `...Params` struct in metres and returns a
//! `...Stages` struct of all intermediates, which the CLI, GUI and Rerun sinks show.

pub mod error;
pub mod eval;
pub mod geo;
pub mod io;
pub mod lidar;
pub mod map;
pub mod matching;
pub mod overhead;
pub mod params;
pub mod raster;
pub mod run;
pub mod sim;
pub mod tracking;
pub mod viz;
#[cfg(all(feature = "gui", target_arch = "wasm32"))]
pub mod web;

pub use error::{Error, Result};
pub use map::{Constellation, MapTree, Stem, StemMap};
#[cfg(feature = "gui")]
pub mod app;
