//! The synthetic forest world and the robot simulator (thesis ch. 6).
//!
//! 1. [`world`]: a seeded forest (terrain, trees with crowns, shrubs, saplings) and the
//!    georeferencing error of its overhead image.
//! 2. [`render`]: the orthophoto and canopy height model on a UTM grid.
//! 3. [`path`]: polygonal robot paths, poses every 0.5 m, odometry with drift.
//! 4. [`scan`]: ray-cast LiDAR scans (VLP-16, OS1-64, panoramic) in the robot frame.
//! 5. [`run`]: the per-pose loop: scan -> stems -> localization, against the
//!    [`run::StemDetector`] and [`run::PoseLocalizer`] traits.
//!    `lidar_stems::LidarStems` is the stem pipeline as a detector.
//! 6. [`output`]: the files `canopus synth` writes.
//! 7. [`setup`]: a simulation from its inputs: detector, map, localizer, every path.

pub mod cloudbox;
pub mod index;
pub(crate) mod lidar_stems;
pub mod matcher;
pub mod noise;
pub mod output;
pub mod path;
pub mod render;
pub mod run;
pub mod scan;
pub mod setup;
pub mod species;
pub(crate) mod surface;
pub mod terrain;
pub mod tracker;
pub mod warp;
pub mod world;
