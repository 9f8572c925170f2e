//! Thesis mode, step 1 (section 5.3): a grid of ICP starts over the search box.
//!
//! 1. Positions: `floor(box / step) + 1` offsets per axis, centred on the prior (35 m box,
//!    3 m steps: 12 per axis, +-16.5 m).
//! 2. Headings: the prior heading +- `heading_range_deg` in `heading_step_deg` steps (9 for
//!    +-40 deg by 10); without a prior heading the whole circle in the same steps.
//! 3. ICP from every start (sharing one [`IcpCache`], whose buffers a thread keeps for its
//!    next search); the best start has the lowest mean nearest-neighbour error E.

use serde::{Deserialize, Serialize};

use super::geom::Pose2;
use std::cell::RefCell;

#[cfg(test)]
use super::icp::icp_cached;
use super::icp::{icp_run, IcpCache, IcpParams, IcpResult};
use super::kd::TreeIndex;

/// Slack against floating-point error in the grid counts.
const GRID_EPS: f64 = 1e-9;
/// A thread keeps the buffers of its last search's cache up to this size, bytes.
const KEEP_CACHE_BYTES: usize = 16 << 20;

thread_local! {
    /// The cache of [`best_start`], kept between searches so its buffers are reused.
    static CACHE: RefCell<IcpCache> = RefCell::default();
}

/// Thesis-mode parameters (section 5.3 and Table 6).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ThesisParams {
    /// Spacing of the start positions, metres (default 3).
    pub step_m: f64,
    /// Spacing of the start headings, degrees (default 10).
    pub heading_step_deg: f64,
    /// Start headings within +- this of the prior heading, degrees (default 40).
    pub heading_range_deg: f64,
    /// Table 6: stop removing stems once E is below this, metres (default 2).
    pub outlier_stop_error_m: f64,
    /// Table 6: at most this many removal rounds (default 100).
    pub outlier_max_iterations: usize,
    /// Stems with a final residual within this count as matched, metres (default 2).
    pub match_distance_m: f64,
    /// Fewest matched stems for a fix (default 4).
    pub min_inliers: usize,
    /// Accept when the false-alarm probability of the matched stems (the density model of
    /// [`super::verify`], over the poses of the box and heading range at the match distance)
    /// is below this (default 0.01, as consensus; on the 2.1 m map-error world of
    /// `tests/matching_world.rs` 1 of its 973 fixes is 28 m off, none at 0.001, which also
    /// refuses the right fix of the spanner plot's ALS CHM at 1.5e-3). 1 accepts every
    /// estimate, as the thesis does.
    pub max_false_alarm: f64,
}

impl Default for ThesisParams {
    fn default() -> Self {
        ThesisParams {
            step_m: 3.0,
            heading_step_deg: 10.0,
            heading_range_deg: 40.0,
            outlier_stop_error_m: 2.0,
            outlier_max_iterations: 100,
            match_distance_m: 2.0,
            min_inliers: 4,
            max_false_alarm: 0.01,
        }
    }
}

/// Offsets `-(n-1)/2 .. (n-1)/2` times `step` with `n = floor(span / step) + 1`.
fn centred_offsets(span: f64, step: f64) -> Vec<f64> {
    if step <= 0.0 || span <= 0.0 {
        return vec![0.0];
    }
    let n = (span / step + GRID_EPS).floor() as usize + 1;
    (0..n).map(|k| (k as f64 - (n - 1) as f64 / 2.0) * step).collect()
}

/// Start headings in radians; see the module docs.
fn start_headings(prior_deg: Option<f64>, p: &ThesisParams) -> Vec<f64> {
    match prior_deg {
        Some(h) => centred_offsets(2.0 * p.heading_range_deg, p.heading_step_deg)
            .into_iter()
            .map(|o| (h + o).to_radians())
            .collect(),
        None => {
            let n = (360.0 / p.heading_step_deg.max(GRID_EPS)).round().max(1.0) as usize;
            (0..n).map(|k| (k as f64 * 360.0 / n as f64).to_radians()).collect()
        }
    }
}

/// All grid starts around `centre` for a box of side `box_m`.
pub fn grid_starts(centre: [f64; 2], prior_heading_deg: Option<f64>, box_m: f64, p: &ThesisParams) -> Vec<Pose2> {
    let offs = centred_offsets(box_m, p.step_m);
    let heads = start_headings(prior_heading_deg, p);
    let mut v = Vec::with_capacity(offs.len() * offs.len() * heads.len());
    for &dx in &offs {
        for &dy in &offs {
            for &h in &heads {
                v.push(Pose2::new(centre[0] + dx, centre[1] + dy, h));
            }
        }
    }
    v
}

/// ICP from every start; the best (lowest E) and the number of ICP iterations done.
#[cfg(test)]
pub fn best_of_starts(
    index: &TreeIndex,
    stems: &[[f64; 2]],
    starts: &[Pose2],
    p: &IcpParams,
) -> (Option<IcpResult>, Vec<IcpResult>) {
    let mut cache = IcpCache::default();
    let mut all: Vec<IcpResult> = Vec::with_capacity(starts.len());
    let mut best: Option<IcpResult> = None;
    for s in starts {
        let r = icp_cached(index, stems, *s, p, Some(&mut cache));
        if best.as_ref().is_none_or(|b| r.mean_error < b.mean_error) {
            best = Some(r.clone());
        }
        all.push(r);
    }
    (best, all)
}

/// What the thesis search keeps of every start: where its ICP ended and its E.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StartEnd {
    /// Final pose of the run.
    pub pose: Pose2,
    /// Its mean nearest-neighbour error E, metres.
    pub mean_error: f64,
}

/// [`best_of_starts`] without the full per-start results: the best run (lowest E, the first
/// on ties) and the end pose and E of every start, in start order.
pub fn best_start(
    index: &TreeIndex,
    stems: &[[f64; 2]],
    starts: &[Pose2],
    p: &IcpParams,
) -> (Option<IcpResult>, Vec<StartEnd>) {
    let mut cache = CACHE.with_borrow_mut(std::mem::take);
    cache.clear();
    let mut ends = Vec::with_capacity(starts.len());
    let mut best: Option<(usize, f64)> = None;
    for s in starts {
        let i = icp_run(index, stems, *s, p, &mut cache, true);
        let (pose, mean_error) = cache.end(i);
        if best.is_none_or(|b| mean_error < b.1) {
            best = Some((i, mean_error));
        }
        ends.push(StartEnd { pose, mean_error });
    }
    let best = best.map(|b| cache.result(b.0));
    if cache.capacity_bytes() <= KEEP_CACHE_BYTES {
        CACHE.with_borrow_mut(|c| *c = cache);
    }
    (best, ends)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The straightforward thesis search: plain ICP (k-d tree nearest neighbours, no cache,
    /// no raster) from every start, the first lowest E.
    fn reference_search(index: &TreeIndex, stems: &[[f64; 2]], starts: &[Pose2], p: &IcpParams) -> (Pose2, f64) {
        let pair = |pose: &Pose2| -> (Vec<usize>, Vec<f64>) {
            stems.iter().map(|s| index.nearest_kd(pose.apply(*s)).map(|(i, d2)| (i, d2.sqrt())).unwrap()).unzip()
        };
        let mut best = (Pose2::new(0.0, 0.0, 0.0), f64::INFINITY);
        for s in starts {
            let mut pose = *s;
            let (mut nn, mut d) = pair(&pose);
            let mut last: Option<Vec<usize>> = None;
            for _ in 0..p.max_iterations {
                if last.as_ref() == Some(&nn) {
                    break;
                }
                let dst: Vec<[f64; 2]> = nn.iter().map(|&i| index.point(i)).collect();
                let Some(next) = crate::matching::geom::rigid_fit(stems, &dst) else { break };
                let small =
                    next.distance(&pose) < p.tolerance_m && next.heading_diff(&pose).to_degrees() < p.tolerance_deg;
                last = Some(nn);
                pose = next;
                (nn, d) = pair(&pose);
                if small {
                    break;
                }
            }
            let e = d.iter().sum::<f64>() / d.len() as f64;
            if e < best.1 {
                best = (pose, e);
            }
        }
        best
    }

    #[test]
    fn fast_search_equals_the_straightforward_one() {
        let mut x = 3u64;
        let mut next = || {
            x = x.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (x >> 11) as f64 / (1u64 << 53) as f64
        };
        let trees: Vec<[f64; 2]> = (0..70).map(|_| [404_200.0 + next() * 45.0, 3_285_100.0 + next() * 45.0]).collect();
        let index = TreeIndex::new(trees.clone());
        for case in 0..3 {
            let truth = Pose2::new(404_222.0 + case as f64, 3_285_121.0 - case as f64, 0.4 + 0.3 * case as f64);
            let mut stems: Vec<[f64; 2]> = Vec::new();
            for t in &trees {
                if (t[0] - truth.e).hypot(t[1] - truth.n) < 15.0 && next() < 0.8 {
                    let l = truth.inverse_apply(*t);
                    stems.push([l[0] + (next() - 0.5) * 0.6, l[1] + (next() - 0.5) * 0.6]);
                }
            }
            stems.push([next() * 10.0, -next() * 10.0]);
            let starts =
                grid_starts([truth.e + 6.0, truth.n - 4.0], Some(0.4_f64.to_degrees()), 35.0, &ThesisParams::default());
            let p = IcpParams::default();
            let (want_pose, want_e) = reference_search(&index, &stems, &starts, &p);
            let (fast, ends) = best_start(&index, &stems, &starts, &p);
            let fast = fast.unwrap();
            assert_eq!(fast.pose, want_pose, "case {case}");
            assert_eq!(fast.mean_error, want_e);
            let (old, all) = best_of_starts(&index, &stems, &starts, &p);
            assert_eq!(old.unwrap(), fast);
            assert!(all.iter().zip(&ends).all(|(a, e)| a.pose == e.pose && a.mean_error == e.mean_error));
        }
    }

    #[test]
    fn thesis_grid_has_1296_starts_like_the_peer() {
        let s = grid_starts([0.0, 0.0], Some(0.0), 35.0, &ThesisParams::default());
        assert_eq!(s.len(), 12 * 12 * 9);
        let max = s.iter().map(|p| p.e.abs()).fold(0.0, f64::max);
        assert!((max - 16.5).abs() < 1e-12);
        let hmax = s.iter().map(|p| p.theta.to_degrees()).fold(f64::MIN, f64::max);
        assert!((hmax - 40.0).abs() < 1e-9);
        let free = grid_starts([0.0, 0.0], None, 35.0, &ThesisParams::default());
        assert_eq!(free.len(), 12 * 12 * 36);
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(6))]
        /// The search (its cache kept between searches on one thread) equals the plain one on
        /// random forests and scans, searched twice in a row.
        #[test]
        fn reused_search_cache_equals_the_straightforward_search(
            trees in proptest::collection::vec((0.0f64..50.0, 0.0f64..50.0), 30..80),
            truth in (15.0f64..35.0, 15.0f64..35.0, -3.1f64..3.1),
            keep in proptest::collection::vec(0.0f64..1.0, 80),
            jitter in proptest::collection::vec((-0.3f64..0.3, -0.3f64..0.3), 80),
        ) {
            let trees: Vec<[f64; 2]> = trees.into_iter().map(|(x, y)| [404_200.0 + x, 3_285_100.0 + y]).collect();
            let index = TreeIndex::new(trees.clone());
            let truth = Pose2::new(404_200.0 + truth.0, 3_285_100.0 + truth.1, truth.2);
            let stems: Vec<[f64; 2]> = trees
                .iter()
                .zip(keep.iter().zip(&jitter))
                .filter(|(t, (k, _))| (t[0] - truth.e).hypot(t[1] - truth.n) < 14.0 && **k < 0.8)
                .map(|(t, (_, j))| { let l = truth.inverse_apply(*t); [l[0] + j.0, l[1] + j.1] })
                .collect();
            proptest::prop_assume!(stems.len() >= 3);
            let starts = grid_starts([truth.e + 4.0, truth.n - 3.0], Some(truth.theta.to_degrees()), 20.0, &ThesisParams::default());
            let p = IcpParams::default();
            let want = reference_search(&index, &stems, &starts, &p);
            for _ in 0..2 {
                let (best, ends) = best_start(&index, &stems, &starts, &p);
                let best = best.unwrap();
                proptest::prop_assert_eq!((best.pose, best.mean_error), want);
                let (old, all) = best_of_starts(&index, &stems, &starts, &p);
                proptest::prop_assert_eq!(old.unwrap(), best);
                proptest::prop_assert!(all.iter().zip(&ends).all(|(a, e)| a.pose == e.pose && a.mean_error == e.mean_error));
            }
        }
    }
}
