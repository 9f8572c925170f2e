//! Thesis mode step by step (for the inspection tool): the grid of ICP starts with the final
//! error E of each, and, on demand for one start, every ICP iterate.
//!
//! 1. [`StartGrid::new`] lays the grid of `search::grid_starts` around the prior, as
//!    [`super::Localizer`] does in thesis mode, and runs `icp::icp` from every start, keeping
//!    only the final E and pose of each (bounded memory: no iterates are stored).
//! 2. [`trace_icp`] re-runs ICP from one start with the same steps as `icp::icp_cached`
//!    (pair, select, rigid fit, the same stopping rules) and returns every iterate: the pose,
//!    the nearest tree of each stem, the pairs used by the next fit, and E. Its last iterate is
//!    the result of `icp::icp` from that start.
//! 3. [`StartGrid::order`] lists the starts in grid order or by final E (best first).

use crate::map::{Constellation, StemMap};

use super::geom::Pose2;
use super::icp::{self, IcpParams, UNPAIRED};
use super::kd::TreeIndex;
use super::search;
use super::{MatchParams, Prior};

/// One ICP iterate: the pose and the pairing at that pose.
#[derive(Debug, Clone, PartialEq)]
pub struct Iterate {
    /// The pose after this many fits (iterate 0 is the start).
    pub pose: Pose2,
    /// Nearest map tree of each stem at `pose` (internal tree index, `u32::MAX` if none).
    pub nearest: Vec<u32>,
    /// Distance of each stem to that tree, metres.
    pub dist: Vec<f64>,
    /// Whether each pair enters the next fit (trimming and `max_pair_distance_m`).
    pub used: Vec<bool>,
    /// Mean of `dist` (the thesis's error E), metres.
    pub mean_error: f64,
}

/// How the starts are listed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum StartOrder {
    /// Lowest final E first (ties in grid order).
    #[default]
    ByError,
    /// As laid out: easting offset, northing offset, heading.
    Grid,
}

/// Final state of the ICP run from one start.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StartOutcome {
    /// The start pose.
    pub start: Pose2,
    /// The converged pose.
    pub pose: Pose2,
    /// Final E, metres.
    pub mean_error: f64,
}

/// The thesis-mode start grid of one scan against one map, with every start's final E.
pub struct StartGrid {
    trees: TreeIndex,
    /// Constellation index of each internal tree (non-finite trees are dropped).
    pub tree_ids: Vec<usize>,
    /// Finite stems in the robot frame, and their indices in the stem map.
    pub stems: Vec<[f64; 2]>,
    /// Index in the stem map of each entry of `stems`.
    pub stem_ids: Vec<usize>,
    /// One entry per grid start, in grid order.
    pub outcomes: Vec<StartOutcome>,
    icp: IcpParams,
}

impl std::fmt::Debug for StartGrid {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "StartGrid({} starts, {} stems, {} trees)", self.outcomes.len(), self.stems.len(), self.trees.len())
    }
}

impl StartGrid {
    /// The grid around `prior` and ICP from every start; `None` when thesis mode would not
    /// search (fewer than `min_stems` finite stems, an empty map, a non-finite prior).
    pub fn new(map: &Constellation, stems: &StemMap, prior: &Prior, p: &MatchParams) -> Option<StartGrid> {
        let (pts, tree_ids) = super::finite_trees(map);
        let (scan, stem_ids) = super::finite_stems(stems);
        let prior_ok = prior.easting.is_finite() && prior.northing.is_finite();
        if pts.is_empty() || scan.len() < p.min_stems.max(1) || !prior_ok {
            return None;
        }
        let trees = TreeIndex::new(pts);
        let centre = [prior.easting, prior.northing];
        let starts = search::grid_starts(centre, prior.heading_deg, p.search_box_m, &p.thesis);
        let outcomes = starts
            .iter()
            .map(|s| {
                let r = icp::icp(&trees, &scan, *s, &p.icp);
                StartOutcome { start: *s, pose: r.pose, mean_error: r.mean_error }
            })
            .collect();
        Some(StartGrid { trees, tree_ids, stems: scan, stem_ids, outcomes, icp: p.icp.clone() })
    }

    /// Number of starts.
    pub fn len(&self) -> usize {
        self.outcomes.len()
    }

    /// True when the grid has no start.
    pub fn is_empty(&self) -> bool {
        self.outcomes.is_empty()
    }

    /// Start indices in the asked order.
    pub fn order(&self, by: StartOrder) -> Vec<usize> {
        let mut idx: Vec<usize> = (0..self.outcomes.len()).collect();
        if by == StartOrder::ByError {
            idx.sort_by(|&a, &b| self.outcomes[a].mean_error.total_cmp(&self.outcomes[b].mean_error));
        }
        idx
    }

    /// Every ICP iterate from start `k` (computed now; `None` for an index out of range).
    pub fn trace(&self, k: usize) -> Option<Vec<Iterate>> {
        let s = self.outcomes.get(k)?;
        Some(trace_icp(&self.trees, &self.stems, s.start, &self.icp))
    }

    /// World position of map tree `i` (an internal index, as in [`Iterate::nearest`]).
    pub fn tree(&self, i: u32) -> Option<[f64; 2]> {
        (i != UNPAIRED && (i as usize) < self.trees.len()).then(|| self.trees.point(i as usize))
    }
}

/// Mean of the distances (E); 0 for no stems, as in [`icp::icp`].
fn mean(d: &[f64]) -> f64 {
    if d.is_empty() {
        0.0
    } else {
        d.iter().sum::<f64>() / d.len() as f64
    }
}

fn iterate(pose: Pose2, nearest: Vec<u32>, dist: Vec<f64>, p: &IcpParams) -> Iterate {
    let used = icp::select(&nearest, &dist, p).iter().map(|k| *k != UNPAIRED).collect();
    let mean_error = mean(&dist);
    Iterate { pose, nearest, dist, used, mean_error }
}

/// ICP from `start` with every iterate kept; the steps and stopping rules of `icp::icp`.
pub fn trace_icp(index: &TreeIndex, stems: &[[f64; 2]], start: Pose2, p: &IcpParams) -> Vec<Iterate> {
    let mut pose = start;
    let (mut nn, mut d) = icp::pair(index, stems, &pose);
    let mut out = vec![iterate(pose, nn.clone(), d.clone(), p)];
    let mut last: Option<Vec<u32>> = None;
    let mut it = 0;
    loop {
        let key = icp::select(&nn, &d, p);
        if last.as_ref() == Some(&key) || it >= p.max_iterations {
            break;
        }
        let Some(next) = icp::fit(index, stems, &key) else { break };
        last = Some(key);
        it += 1;
        let small = next.distance(&pose) < p.tolerance_m && next.heading_diff(&pose).to_degrees() < p.tolerance_deg;
        pose = next;
        (nn, d) = icp::pair(index, stems, &pose);
        out.push(iterate(pose, nn.clone(), d.clone(), p));
        if small {
            break;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::{MapTree, Stem};

    /// An irregular forest and a scan of it from `truth`.
    fn world(truth: &Pose2) -> (Constellation, StemMap) {
        let mut trees = Vec::new();
        for i in 0..9 {
            for j in 0..9 {
                let jit = ((i * 13 + j * 7) % 11) as f64 * 0.37;
                trees.push(MapTree::at(500.0 + i as f64 * 5.5 + jit, 800.0 + j as f64 * 5.5 - jit * 0.6));
            }
        }
        let stems = trees
            .iter()
            .filter(|t| (t.easting - truth.e).hypot(t.northing - truth.n) < 11.0)
            .map(|t| {
                let l = truth.inverse_apply([t.easting, t.northing]);
                Stem::at(l[0], l[1])
            })
            .collect();
        (Constellation { crs: None, trees }, StemMap { stems })
    }

    #[test]
    fn last_iterate_of_every_start_is_the_icp_result() {
        let truth = Pose2::new(522.0, 821.0, 0.3);
        let (map, stems) = world(&truth);
        let prior = Prior::new(524.0, 819.5, Some(25.0));
        let p = MatchParams { search_box_m: 12.0, ..MatchParams::default() };
        let g = StartGrid::new(&map, &stems, &prior, &p).expect("a grid");
        assert_eq!(g.len(), 5 * 5 * 9);
        let mut moved = 0;
        for k in 0..g.len() {
            let tr = g.trace(k).unwrap();
            let last = tr.last().unwrap();
            let o = &g.outcomes[k];
            assert_eq!(tr[0].pose, o.start);
            assert_eq!(last.pose, o.pose, "start {k}");
            assert_eq!(last.mean_error, o.mean_error, "start {k}");
            assert!(tr.len() <= p.icp.max_iterations + 1);
            moved += usize::from(tr.len() > 1 && tr[0].mean_error != last.mean_error);
        }
        assert!(moved > g.len() / 2, "ICP moved from only {moved} starts");
        // The best start by E has found the true pose.
        let best = &g.outcomes[g.order(StartOrder::ByError)[0]];
        assert!(best.pose.distance(&truth) < 1e-9 && best.mean_error < 1e-9, "{best:?}");
    }

    #[test]
    fn orders_and_out_of_range() {
        let truth = Pose2::new(522.0, 821.0, 0.3);
        let (map, stems) = world(&truth);
        let mut p = MatchParams { search_box_m: 6.0, ..MatchParams::default() };
        let g = StartGrid::new(&map, &stems, &Prior::new(522.0, 821.0, None), &p).unwrap();
        assert_eq!(g.order(StartOrder::Grid), (0..g.len()).collect::<Vec<_>>());
        let by = g.order(StartOrder::ByError);
        assert!(by.windows(2).all(|w| g.outcomes[w[0]].mean_error <= g.outcomes[w[1]].mean_error));
        assert!(g.trace(g.len()).is_none());
        // Trimmed ICP marks the left-out pairs.
        p.icp.trim_fraction = 0.5;
        let g = StartGrid::new(&map, &stems, &Prior::new(522.0, 821.0, Some(17.0)), &p).unwrap();
        let it = &g.trace(0).unwrap()[0];
        let used = it.used.iter().filter(|u| **u).count();
        assert_eq!(used, (it.used.len() as f64 * 0.5).ceil() as usize);
    }

    #[test]
    fn no_grid_without_stems_trees_or_prior() {
        let truth = Pose2::new(522.0, 821.0, 0.3);
        let (map, stems) = world(&truth);
        let p = MatchParams::default();
        let few = StemMap { stems: stems.stems[..2].to_vec() };
        assert!(StartGrid::new(&map, &few, &Prior::new(522.0, 821.0, None), &p).is_none());
        let empty = Constellation { crs: None, trees: vec![] };
        assert!(StartGrid::new(&empty, &stems, &Prior::new(522.0, 821.0, None), &p).is_none());
        assert!(StartGrid::new(&map, &stems, &Prior::new(f64::NAN, 821.0, None), &p).is_none());
    }
}
