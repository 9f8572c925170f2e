#![warn(missing_docs)]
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
//!
//! ## The front door
//!
//! A map from an orthophoto, and a robot's stems localized against it without a prior:
//!
//! ```no_run
//! use canopus::{crowns, read_stems, Localizer, Overhead};
//! let map = crowns(Overhead::File("OSBS_029.tif".as_ref()), &Default::default(), &Default::default())?;
//! let stems = read_stems("stems.csv".as_ref())?;
//! let fix = Localizer::new(&map.constellation, &Default::default())?.localize(&stems, None);
//! println!("{fix}");
//! # Ok::<(), canopus::Error>(())
//! ```
//!
//! The same matching on a synthetic map (350 trees/ha, 0.3 m map error) and one scan of it,
//! 20 m of range, 30 % of the trees missed and 30 % false stems:
//!
//! ```
//! use canopus::matching::synth::{self, PointScanParams};
//! use canopus::{Localizer, MatchParams, Status};
//! use rand::SeedableRng;
//!
//! let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
//! let world = synth::world([300.0, 300.0], 350.0, 0.3, &mut rng);
//! let truth = synth::random_pose(&world, 30.0, &mut rng);
//! let scan = synth::scan(&world, truth, &PointScanParams { radius_m: 20.0, ..Default::default() }, &mut rng);
//! let fix = Localizer::new(&world.map, &MatchParams::default())?.localize(&scan.stems, None);
//! assert_eq!(fix.status, Status::Fix);
//! assert!(fix.pose().is_some_and(|p| p.distance(&truth) < 0.5));
//! # Ok::<(), canopus::Error>(())
//! ```
//!
//! `examples/quickstart.rs` runs the whole chain in memory (world -> crowns -> stems -> fix);
//! `examples/map_and_fix.rs` is the program above.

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
#[cfg(all(feature = "ros2", not(target_arch = "wasm32")))]
pub mod ros2;
pub mod run;
pub mod sim;
pub mod tracking;
pub mod viz;
// The web build's entry (wasm32): a face over the inspection tool.
#[cfg(all(feature = "gui", target_arch = "wasm32"))]
#[doc(hidden)]
#[allow(missing_docs)]
pub mod web;

pub use error::{Error, Result};
pub use io::cloud::{read_cloud, Cloud};
pub use io::geotiff::{read_raster, read_raster_with_height, Raster};
pub use io::maps::{read_constellation, read_stems, write_constellation, write_stems};
pub use lidar::{run as stems, StemParams, StemStages};
pub use map::{Constellation, MapTree, Stem, StemMap};
pub use matching::geom::Pose2;
pub use matching::{Fix, Localizer, MatchParams, Mode, Prior, Status};
pub use overhead::tiles::CrownMap;
pub use overhead::{crowns, CrownOptions, CrownParams, Overhead};

/// The README's code blocks, compiled as doctests so its library program stays true.
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
pub struct ReadmeDoctests;
// The inspection tool (egui/eframe): a face over the library for the `canopus gui` binary
// and the web build, not part of the library's API.
#[cfg(feature = "gui")]
#[doc(hidden)]
#[allow(missing_docs)]
pub mod app;
