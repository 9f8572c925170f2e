//! Sinks that show the stage outputs outside the CLI: the Rerun viewer.
//!
//! 1. [`Recorder`] logs the `...Stages`, [`crate::matching::Fix`] and simulator results to a
//!    Rerun viewer (spawned or already running) or to an `.rrd` file.
//! 2. With the feature `rerun` off (or on wasm32) the same [`Recorder`] API exists but every
//!    constructor returns an error saying so, so callers need no `cfg`.
//!
//! Only `rerun.rs` knows the Rerun SDK: the library stays free of it, and the rest of the crate
//! streams through this module.

#[cfg(all(feature = "rerun", not(target_arch = "wasm32")))]
mod rerun;
#[cfg(all(feature = "rerun", not(target_arch = "wasm32")))]
pub use self::rerun::{Recorder, RECORDING_ID_APP};

#[cfg(not(all(feature = "rerun", not(target_arch = "wasm32"))))]
mod off;
#[cfg(not(all(feature = "rerun", not(target_arch = "wasm32"))))]
pub use self::off::{Recorder, RECORDING_ID_APP};

/// Whether this build can talk to Rerun.
pub const RERUN_ENABLED: bool = cfg!(all(feature = "rerun", not(target_arch = "wasm32")));
