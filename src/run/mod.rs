//! Runs: ordered frames of stems with the motion between them.
//!
//! 1. A [`Run`] holds [`Frame`]s in time order. Each frame's stems are in the levelled robot
//!    frame (x forward, y left, metres; roll and pitch removed), and a frame may carry its true
//!    pose (evaluation data) as a [`Pose2`] in the map frame.
//! 2. Readers: [`treeloc::read_run`] for the RealtimeTrees / TreeLoc++ layout
//!    (`trajectory.txt` + `TreeManagerState_<i>.csv`); [`stem_folder::read_stem_folder`] for
//!    a folder of stem CSVs with their odometry; [`simulated::ray_cast_run`] for a path
//!    through a synthetic world, [`simulated::read_scan_run`] for the scans `canopus synth`
//!    wrote.
//! 3. [`merge::merge_frames`] builds a tree map from the frames of one traversal (each
//!    frame's stems moved by its pose, repeated detections of one tree merged).
//! 4. [`odometry`]: the motion between frames, with a seeded drift model for evaluation.
//! 5. `submap`: the stems of the last metres of travel, carried into the current frame.
//! 6. `calibration`: the odometry's scale and heading drift, learnt from the fixes;
//!    [`pipeline`]: frames -> submap -> fix -> filter, with loss detection and global
//!    re-localization; [`report`]: track.csv and summary.json; [`picture`]: the tracks on the
//!    orthophoto and their errors; [`playback`]: a localized run frame by frame, from the
//!    pipeline or read back from track.csv and submaps.csv.
//! 7. [`simulated`]: runs ray-cast through a synthetic world; [`demo`]: the demo run.

pub(crate) mod calibration;
pub use calibration::CalibrationParams;
pub use submap::SubmapParams;
pub mod demo;
pub mod live;
pub mod merge;
pub mod odometry;
pub mod picture;
pub mod pipeline;
pub mod playback;
pub mod report;
pub mod simulated;
pub mod stem_folder;
pub(crate) mod submap;
pub mod treeloc;

use crate::map::StemMap;
use crate::matching::geom::Pose2;

/// One frame of a run.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// Time stamp, seconds (as given by the source).
    pub time: f64,
    /// Stems in the levelled robot frame.
    pub stems: StemMap,
    /// True 2-D pose in the map frame (easting, northing, heading), when known.
    pub truth: Option<Pose2>,
}

/// An ordered sequence of frames.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Run {
    /// The frames, in time order.
    pub frames: Vec<Frame>,
}

impl Run {
    /// Indices of the frames in `range` whose true pose lies within `radius_m` of the true pose
    /// of some frame in `reference` (revisits); frames without a true pose are never listed.
    pub fn revisits(
        &self,
        range: std::ops::Range<usize>,
        reference: std::ops::Range<usize>,
        radius_m: f64,
    ) -> Vec<usize> {
        let refs: Vec<Pose2> = self.frames[reference].iter().filter_map(|f| f.truth).collect();
        let kd = crate::matching::kd::TreeIndex::new(refs.iter().map(|p| [p.e, p.n]).collect());
        range
            .filter(|&i| {
                let t = self.frames[i].truth;
                t.and_then(|t| kd.nearest([t.e, t.n])).is_some_and(|(_, d)| d <= radius_m)
            })
            .collect()
    }
}
