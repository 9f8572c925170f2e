//! A tree map from the frames of one traversal.
//!
//! Each frame's stems are moved into the map frame by the frame's pose; a detection within
//! `radius_m` of a tree already in the map (the nearest one) joins it and moves it to the mean
//! of its detections, otherwise it starts a new tree. Trees seen in fewer than `min_count`
//! frames are dropped. The result keeps, per tree, the mean position, the mean stem radius
//! (of the detections that have one) and the detection count.

use std::collections::HashMap;

use serde::{Deserialize, Serialize};

use super::Frame;
use crate::error::{Error, Result};
use crate::map::{Constellation, MapTree};
use crate::matching::geom::Pose2;

/// How detections are merged into trees.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MergeParams {
    /// A detection joins the nearest tree within this distance, metres (default 0.5).
    pub radius_m: f64,
    /// Trees detected in fewer frames are dropped (default 1: keep all).
    pub min_count: usize,
}

impl Default for MergeParams {
    fn default() -> Self {
        MergeParams { radius_m: 0.5, min_count: 1 }
    }
}

impl MergeParams {
    /// Checks ranges; the error names the field.
    pub fn validate(&self) -> Result<()> {
        if !(self.radius_m.is_finite() && self.radius_m > 0.0) {
            return Err(Error::param(None, format!("merge.radius_m must be > 0, got {}", self.radius_m)));
        }
        Ok(())
    }
}

/// The position error of a tree map merged from LiDAR frames, 1 sigma, metres: the run
/// pipeline's `track.fix_sigma_floor_m` for such a map (the V-04 run's track error at
/// 0.05, 0.15 and 0.5 is in BENCHMARKS.md).
pub const LIDAR_MAP_SIGMA_M: f64 = 0.05;

/// One merged tree.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MergedTree {
    /// Mean position in the map frame, metres.
    pub pos: [f64; 2],
    /// Mean stem radius of the detections that carry one, metres (0 when none does).
    pub radius_m: f64,
    /// Number of detections merged.
    pub count: usize,
}

#[derive(Default)]
struct Acc {
    sum: [f64; 2],
    n: usize,
    radius_sum: f64,
    radius_n: usize,
}

impl Acc {
    fn mean(&self) -> [f64; 2] {
        [self.sum[0] / self.n as f64, self.sum[1] / self.n as f64]
    }
}

/// Merges detections `(position, radius)` in the map frame; see the module docs.
pub fn merge_points(points: impl IntoIterator<Item = ([f64; 2], f64)>, p: &MergeParams) -> Result<Vec<MergedTree>> {
    p.validate()?;
    let r = p.radius_m;
    let cell = |q: [f64; 2]| ((q[0] / r).floor() as i64, (q[1] / r).floor() as i64);
    let mut accs: Vec<Acc> = Vec::new();
    let mut grid: HashMap<(i64, i64), Vec<usize>> = HashMap::new();
    for (q, radius) in points {
        if !(q[0].is_finite() && q[1].is_finite()) {
            continue;
        }
        let (cx, cy) = cell(q);
        let mut best: Option<(usize, f64)> = None;
        for dx in -1..=1 {
            for dy in -1..=1 {
                for &k in grid.get(&(cx + dx, cy + dy)).into_iter().flatten() {
                    let m = accs[k].mean();
                    let d = (m[0] - q[0]).hypot(m[1] - q[1]);
                    if d <= r && best.is_none_or(|b| d < b.1) {
                        best = Some((k, d));
                    }
                }
            }
        }
        let k = match best {
            Some((k, _)) => {
                let old = cell(accs[k].mean());
                let a = &mut accs[k];
                (a.sum[0], a.sum[1], a.n) = (a.sum[0] + q[0], a.sum[1] + q[1], a.n + 1);
                let new = cell(a.mean());
                if new != old {
                    if let Some(v) = grid.get_mut(&old) {
                        v.retain(|&j| j != k);
                    }
                    grid.entry(new).or_default().push(k);
                }
                k
            }
            None => {
                accs.push(Acc { sum: q, n: 1, ..Acc::default() });
                grid.entry((cx, cy)).or_default().push(accs.len() - 1);
                accs.len() - 1
            }
        };
        if radius > 0.0 && radius.is_finite() {
            accs[k].radius_sum += radius;
            accs[k].radius_n += 1;
        }
    }
    let keep = accs.iter().filter(|a| a.n >= p.min_count.max(1));
    Ok(keep
        .map(|a| MergedTree {
            pos: a.mean(),
            radius_m: if a.radius_n > 0 { a.radius_sum / a.radius_n as f64 } else { 0.0 },
            count: a.n,
        })
        .collect())
}

/// The stems of `frames`, each moved by the frame's true pose (frames without one are
/// skipped), merged into a map (no CRS; `stem_radius_m` is the mean stem radius).
pub fn merge_frames(frames: &[Frame], p: &MergeParams) -> Result<Constellation> {
    let points = frames
        .iter()
        .filter_map(|f| f.truth.map(|t| (f, t)))
        .flat_map(|(f, t): (&Frame, Pose2)| f.stems.stems.iter().map(move |s| (t.apply([s.x, s.y]), s.radius_m)));
    let trees = merge_points(points, p)?
        .into_iter()
        .map(|m| MapTree { stem_radius_m: (m.radius_m > 0.0).then_some(m.radius_m), ..MapTree::at(m.pos[0], m.pos[1]) })
        .collect();
    Ok(Constellation { crs: None, trees })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn repeated_detections_merge_and_far_ones_do_not() {
        let pts = vec![([0.0, 0.0], 0.1), ([0.2, 0.0], 0.3), ([3.0, 0.0], 0.0), ([0.1, 0.1], 0.0)];
        let m = merge_points(pts, &MergeParams::default()).unwrap();
        assert_eq!(m.len(), 2);
        assert_eq!(m[0].count, 3);
        assert!((m[0].pos[0] - 0.1).abs() < 1e-12 && (m[0].radius_m - 0.2).abs() < 1e-12);
        let two = merge_points(vec![([0.0, 0.0], 0.0); 1], &MergeParams { min_count: 2, ..MergeParams::default() });
        assert!(two.unwrap().is_empty());
        assert!(merge_points(vec![], &MergeParams { radius_m: 0.0, min_count: 1 }).is_err());
    }
}
