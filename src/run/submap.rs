//! Stem submaps: the stems of the last metres of travel, carried into the current frame.
//!
//! One scan of a mobile LiDAR sees a handful of stems, too few to match. A [`Submap`] keeps
//! the frames of the last [`SubmapParams::length_m`] metres of travel, each at its pose in
//! the odometry frame (dead reckoning from the submap's first frame). Asked for its stems,
//! it moves every kept detection into the current frame by odometry and merges the repeated
//! detections of one stem ([`super::merge::merge_points`]): a merged stem carries its mean
//! position and radius, its detection count and a score (the count over the frames kept).
//! Over a few tens of metres odometry drifts by centimetres, so the merged stems keep the
//! geometry the matcher needs.

use std::collections::VecDeque;

use serde::{Deserialize, Serialize};

use super::merge::{merge_points, MergeParams};
use crate::error::{Error, Result};
use crate::map::{Stem, StemMap};
use crate::matching::geom::Pose2;
use crate::tracking::Odometry;

/// Submap parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SubmapParams {
    /// Travel kept in the submap, metres (default 25; 0 = the frame's own stems only). A
    /// longer submap holds more stems, and odometry drift bends it more (the figures of the
    /// demo run are in BENCHMARKS.md).
    pub length_m: f64,
    /// Detections of two frames closer than this in the current frame are one stem, metres
    /// (default 0.5).
    pub merge_radius_m: f64,
    /// Frames kept at most, whatever the distance (default 60: a robot standing still
    /// does not grow its submap without bound).
    pub max_frames: usize,
    /// A frame with at least this many stems is matched alone (default 30): it already is a
    /// submap. RealtimeTrees' tree-manager frames hold the trees of the last tens of metres
    /// (~150 each on Wild-Places V-04), and topping them up with 25 m of drifting odometry
    /// raised the track error over the revisits from 0.21 m to 0.41 m.
    pub min_frame_stems: usize,
}

impl Default for SubmapParams {
    fn default() -> Self {
        SubmapParams { length_m: 25.0, merge_radius_m: 0.5, max_frames: 60, min_frame_stems: 30 }
    }
}

impl SubmapParams {
    /// Checks ranges; the error names the field.
    pub fn validate(&self) -> Result<()> {
        if !(self.length_m.is_finite() && self.length_m >= 0.0) {
            return Err(Error::param(None, format!("submap.length_m must be >= 0, got {}", self.length_m)));
        }
        if !(self.merge_radius_m.is_finite() && self.merge_radius_m > 0.0) {
            return Err(Error::param(None, format!("submap.merge_radius_m must be > 0, got {}", self.merge_radius_m)));
        }
        if self.max_frames == 0 {
            return Err(Error::param(None, "submap.max_frames must be >= 1"));
        }
        Ok(())
    }
}

/// One merged stem of a submap.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SubmapStem {
    /// The stem in the current frame (mean position, mean radius).
    pub stem: Stem,
    /// Detections merged into it.
    pub count: usize,
    /// `count` over the frames kept, in (0, 1].
    pub score: f64,
}

/// The frames of the last metres of travel; see the module docs.
#[derive(Debug, Clone)]
pub struct Submap {
    p: SubmapParams,
    /// Kept frames: their pose in the odometry frame, the distance travelled when they were
    /// added, and their stems.
    frames: VecDeque<(Pose2, f64, StemMap)>,
    pose: Pose2,
    travelled_m: f64,
}

impl Submap {
    /// An empty submap.
    pub fn new(p: &SubmapParams) -> Result<Submap> {
        p.validate()?;
        Ok(Submap { p: p.clone(), frames: VecDeque::new(), pose: Pose2::new(0.0, 0.0, 0.0), travelled_m: 0.0 })
    }

    /// Moves by `odom` (the motion into this frame) and adds the frame's `stems`; frames
    /// older than the submap's length leave.
    pub fn push(&mut self, odom: &Odometry, stems: &StemMap) {
        let (dx, dy) = (finite_or_zero(odom.dx), finite_or_zero(odom.dy));
        let w = self.pose.apply([dx, dy]);
        self.pose = Pose2::new(w[0], w[1], self.pose.theta + finite_or_zero(odom.dheading_deg).to_radians());
        self.travelled_m += dx.hypot(dy);
        self.frames.push_back((self.pose, self.travelled_m, stems.clone()));
        while self.frames.len() > self.p.max_frames
            || self.frames.front().is_some_and(|f| self.frames.len() > 1 && self.travelled_m - f.1 > self.p.length_m)
        {
            self.frames.pop_front();
        }
    }

    /// Frames kept.
    #[cfg(test)]
    pub fn frames(&self) -> usize {
        self.frames.len()
    }

    /// Forgets every frame but the latest (after a kidnap, the older frames belong elsewhere).
    pub fn restart(&mut self) {
        while self.frames.len() > 1 {
            self.frames.pop_front();
        }
    }

    /// The merged stems in the current frame.
    #[cfg(test)]
    pub fn merged(&self) -> Vec<SubmapStem> {
        self.merged_since(f64::INFINITY)
    }

    /// The merged stems of the frames added in the last `travel_m` metres of travel (the
    /// latest frame always), in the current frame; the latest frame alone when it has
    /// `min_frame_stems` stems.
    pub fn merged_since(&self, travel_m: f64) -> Vec<SubmapStem> {
        let Some((_, _, latest)) = self.frames.back() else { return Vec::new() };
        let kept: Vec<&(Pose2, f64, StemMap)> =
            self.frames.iter().filter(|f| self.travelled_m - f.1 <= travel_m).collect();
        if kept.len() <= 1 || latest.stems.len() >= self.p.min_frame_stems {
            return latest.stems.iter().map(|s| SubmapStem { stem: *s, count: 1, score: 1.0 }).collect();
        }
        let here = self.pose;
        let n_kept = kept.len() as f64;
        let points = kept.into_iter().flat_map(|(pose, _, stems)| {
            stems.stems.iter().map(move |s| {
                let w = pose.apply([s.x, s.y]);
                (here.inverse_apply(w), s.radius_m)
            })
        });
        let mp = MergeParams { radius_m: self.p.merge_radius_m, min_count: 1 };
        merge_points(points, &mp)
            .expect("validated merge radius")
            .into_iter()
            .map(|m| SubmapStem {
                stem: Stem { radius_m: m.radius_m, ..Stem::at(m.pos[0], m.pos[1]) },
                count: m.count,
                score: (m.count as f64 / n_kept).min(1.0),
            })
            .collect()
    }

    /// [`Submap::merged`] as a stem map for the matcher.
    pub fn stems(&self) -> StemMap {
        self.stems_since(f64::INFINITY)
    }

    /// Travel the matched stems span, metres: from the oldest kept frame to the current
    /// one (0 when the latest frame is matched alone).
    pub fn span_m(&self) -> f64 {
        match (self.frames.front(), self.frames.back()) {
            (Some(first), Some((_, _, latest))) if latest.stems.len() < self.p.min_frame_stems => {
                self.travelled_m - first.1
            }
            _ => 0.0,
        }
    }

    /// Distance travelled since the submap started, metres.
    pub fn travelled_m(&self) -> f64 {
        self.travelled_m
    }

    /// [`Submap::merged_since`] as a stem map for the matcher.
    pub fn stems_since(&self, travel_m: f64) -> StemMap {
        StemMap { stems: self.merged_since(travel_m).into_iter().map(|m| m.stem).collect() }
    }
}

/// `v`, or 0 when it is not finite (a missing odometry value moves nothing).
pub(crate) fn finite_or_zero(v: f64) -> f64 {
    if v.is_finite() {
        v
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two trees seen from a robot driving along x at 1 m per frame.
    fn frame_at(x: f64, trees: &[[f64; 2]]) -> StemMap {
        StemMap { stems: trees.iter().map(|t| Stem::at(t[0] - x, t[1])).collect() }
    }

    #[test]
    fn repeated_detections_merge_in_the_current_frame_and_old_frames_leave() {
        let trees = [[5.0, 2.0], [8.0, -3.0]];
        let mut sm = Submap::new(&SubmapParams { length_m: 3.0, ..SubmapParams::default() }).unwrap();
        let step = Odometry { t: 0.0, dx: 1.0, dy: 0.0, dheading_deg: 0.0 };
        sm.push(&Odometry { dx: 0.0, ..step }, &frame_at(0.0, &trees[..1]));
        sm.push(&step, &frame_at(1.0, &trees));
        let m = sm.merged();
        assert_eq!(m.len(), 2);
        let first = m.iter().find(|s| s.count == 2).expect("tree 1 seen twice");
        assert!((first.stem.x - 4.0).abs() < 1e-9 && (first.stem.y - 2.0).abs() < 1e-9, "{first:?}");
        assert!((first.score - 1.0).abs() < 1e-12);
        for k in 2..7 {
            sm.push(&step, &frame_at(k as f64, &[]));
        }
        assert!(sm.frames() <= 4, "{} frames after 6 m with a 3 m submap", sm.frames());
        assert!((sm.span_m() - 3.0).abs() < 1e-9 && (sm.travelled_m() - 6.0).abs() < 1e-9, "{}", sm.span_m());
        assert!(sm.merged().is_empty());
        sm.push(&step, &frame_at(7.0, &trees[1..]));
        assert_eq!(sm.stems_since(0.0).stems.len(), 1, "the latest frame alone");
        assert_eq!(sm.stems_since(0.0).stems[0], Stem::at(1.0, -3.0));
        assert!(Submap::new(&SubmapParams { merge_radius_m: 0.0, ..SubmapParams::default() }).is_err());
        let mut rich = Submap::new(&SubmapParams { min_frame_stems: 2, ..SubmapParams::default() }).unwrap();
        rich.push(&Odometry { dx: 0.0, ..step }, &frame_at(0.0, &trees[..1]));
        rich.push(&step, &frame_at(1.0, &trees));
        assert_eq!(rich.stems(), frame_at(1.0, &trees), "a frame of 2 stems is matched alone");
        assert_eq!(rich.span_m(), 0.0, "a frame matched alone spans no travel");
    }
}
