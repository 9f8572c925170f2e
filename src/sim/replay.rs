//! A detector that records another detector's stems on the first run and replays them on
//! later runs, so several localizers can be compared on the same scans without ray casting
//! and detecting again (`canopus demo`).

use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Mutex;

use crate::map::StemMap;
use crate::sim::run::{ScanInput, StemDetector};

/// Records, then replays, the stems of `inner`, keyed by pose number and true position.
pub struct Replay<'a> {
    inner: &'a dyn StemDetector,
    stems: Mutex<HashMap<(usize, u64, u64), StemMap>>,
    replaying: AtomicBool,
}

impl<'a> Replay<'a> {
    /// Records `inner` until [`Replay::replay`] is called.
    pub fn new(inner: &'a dyn StemDetector) -> Replay<'a> {
        Replay { inner, stems: Mutex::new(HashMap::new()), replaying: AtomicBool::new(false) }
    }
    /// From now on, answer from the recording (no scans needed).
    pub fn replay(&self) {
        self.replaying.store(true, Ordering::Relaxed);
    }
    fn key(input: &ScanInput) -> (usize, u64, u64) {
        (input.pose_index, input.true_pose.e.to_bits(), input.true_pose.n.to_bits())
    }
}

impl StemDetector for Replay<'_> {
    fn needs_cloud(&self) -> bool {
        !self.replaying.load(Ordering::Relaxed) && self.inner.needs_cloud()
    }
    fn detect(&self, input: &ScanInput) -> StemMap {
        let key = Replay::key(input);
        if self.replaying.load(Ordering::Relaxed) {
            if let Some(s) = self.stems.lock().expect("replay lock").get(&key) {
                return s.clone();
            }
        }
        let s = self.inner.detect(input);
        self.stems.lock().expect("replay lock").insert(key, s.clone());
        s
    }
    fn name(&self) -> String {
        self.inner.name()
    }
}
