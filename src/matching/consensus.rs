//! Consensus mode: the pose in the search box that puts the most stems within the gate of a
//! map tree, found exhaustively, then least squares on those inliers.
//!
//! 1. Anchor: every stem `i` paired with every map tree `a` that the stem can reach while the
//!    robot stays in the box (`dist(a, box) <= |s_i| + gate`). An anchor fixes the
//!    translation as a function of the heading: `t(theta) = a - R(theta) s_i`.
//! 2. For each other stem `j` and each tree `b` whose distance from `a` matches `|s_j - s_i|`
//!    within the gate, the headings at which `j` lands within the gate of `b` form one arc
//!    (law of cosines). A sweep over the sorted arc ends gives, exactly, the heading that
//!    puts the most *distinct* stems on a tree, subject to the box (and the optional
//!    heading window around the prior heading).
//! 3. The best anchors (highest counts, one per distinct solution) are refined by iterated
//!    least squares on their inliers ([`super::verify::refine`]); the winner has the most
//!    inliers, ties broken by the smaller RMSE. The order of the stems, and the prior
//!    inside the box, do not matter. The winner's final fit down-weights the chance pairs
//!    inside the gate ([`super::polish`]).
//! 4. The winner is accepted when it has enough inliers and the binomial false-alarm
//!    probability (given 2 pairs, over all arcs tried) is below the threshold.

use std::f64::consts::TAU;

use serde::{Deserialize, Serialize};

use super::geom::{wrap_angle, Pose2};
use super::kd::TreeIndex;
use super::verify::{select_best, Selection};

/// Stems closer than this to the anchor stem give no heading information, metres.
const MIN_PAIR_DISTANCE_M: f64 = 0.5;

/// Consensus-mode parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ConsensusParams {
    /// A stem is an inlier when within this distance of a map tree, metres (default 1.0).
    pub gate_m: f64,
    /// With a prior heading, search only within +- this of it, degrees (default 180 = all).
    pub max_heading_dev_deg: f64,
    /// Fewest inliers for a fix (default 4).
    pub min_inliers: usize,
    /// Accept when the false-alarm probability is below this (default 0.01); 1 accepts all.
    pub max_false_alarm: f64,
    /// Distinct candidate solutions refined by least squares (default 12).
    pub refine_candidates: usize,
    /// With a prior of known sigma, search +- this many sigmas around it (position and
    /// heading), never more than `search_box_m` / `max_heading_dev_deg` (default 3).
    pub sigma_box_k: f64,
    /// Smallest half side of a sigma-sized search box, metres (default 3).
    pub min_half_box_m: f64,
    /// Smallest half width of a sigma-sized heading window, degrees (default 5).
    pub min_heading_dev_deg: f64,
    /// EM rounds of the final fit that down-weights chance pairs in the gate
    /// ([`super::polish`]); 0 keeps plain least squares (default 10).
    pub polish_rounds: usize,
    /// The search uses the stems nearest the robot, at most this many (default 40; 0 = all):
    /// its cost grows with the stem count, and a few dozen stems around the robot find the
    /// pose as well as 200. The winner and the runner-up are then refined and tested on every
    /// stem ([`super::verify::reselect`]).
    pub max_stems: usize,
}

impl Default for ConsensusParams {
    fn default() -> Self {
        ConsensusParams {
            gate_m: 1.0,
            max_heading_dev_deg: 180.0,
            min_inliers: 4,
            max_false_alarm: 0.01,
            refine_candidates: 12,
            sigma_box_k: 3.0,
            min_half_box_m: 3.0,
            min_heading_dev_deg: 5.0,
            polish_rounds: 10,
            max_stems: 40,
        }
    }
}

/// The search region: box centre, half side and heading window.
#[derive(Debug, Clone, Copy)]
pub struct Region {
    /// Centre of the box (the prior position).
    pub centre: [f64; 2],
    /// Half the side of the box, metres.
    pub half_m: f64,
    /// Prior heading (radians) and allowed deviation (radians), if restricted.
    pub heading: Option<(f64, f64)>,
}

impl Region {
    /// Is the pose inside the box (with `slack` metres) and the heading window?
    pub fn contains(&self, p: &Pose2, slack: f64) -> bool {
        let h = self.half_m + slack;
        let inside = (p.e - self.centre[0]).abs() <= h && (p.n - self.centre[1]).abs() <= h;
        let heading_ok = self.heading.is_none_or(|(h0, dev)| wrap_angle(p.theta - h0).abs() <= dev + 1e-12);
        inside && heading_ok
    }
    /// Distance from `p` to the box (0 inside).
    fn distance_to_box(&self, p: [f64; 2]) -> f64 {
        let dx = ((p[0] - self.centre[0]).abs() - self.half_m).max(0.0);
        let dy = ((p[1] - self.centre[1]).abs() - self.half_m).max(0.0);
        dx.hypot(dy)
    }
}

/// What the consensus search found.
#[derive(Debug, Clone, Default)]
pub struct Outcome {
    /// Best and runner-up solutions.
    pub selection: Selection,
    /// Number of heading arcs swept.
    pub hypotheses: usize,
}

/// The number of distinct poses in the region at the resolution of the gate: box area over
/// the gate disk, times the heading span over `gate / rms stem range`. This is the
/// multiplicity of the false-alarm test (a random pose has `B(n, p0)` inliers).
pub fn effective_hypotheses(region: &Region, stems: &[[f64; 2]], gate: f64) -> usize {
    let side = 2.0 * region.half_m;
    let positions = (side * side / (std::f64::consts::PI * gate * gate)).max(1.0);
    let n = stems.len().max(1) as f64;
    let r_rms = (stems.iter().map(|s| s[0] * s[0] + s[1] * s[1]).sum::<f64>() / n).sqrt();
    let span = region.heading.map_or(TAU, |(_, dev)| 2.0 * dev);
    let headings = (span * r_rms / gate).max(1.0);
    (positions * headings).ceil() as usize
}

/// One tree's neighbours: (distance, direction angle, tree index) sorted by distance.
type Neighbours = Vec<(f64, f64, usize)>;

fn neighbours(index: &TreeIndex, a: usize, reach: f64) -> Neighbours {
    let pa = index.point(a);
    let mut v: Neighbours = index
        .within(pa, reach)
        .into_iter()
        .filter(|&(b, _)| b != a)
        .map(|(b, d)| {
            let pb = index.point(b);
            (d, (pb[1] - pa[1]).atan2(pb[0] - pa[0]), b)
        })
        .collect();
    v.sort_by(|x, y| x.0.total_cmp(&y.0));
    v
}

/// A heading arc for stem `j`: start angle in [0, 2pi) and length.
struct Arc {
    start: f64,
    len: f64,
    j: usize,
}

/// Arcs of headings at which stem `j` (relative to anchor stem `i`) hits a neighbour of `a`.
fn arcs_for_anchor(rel: &[(usize, f64, f64)], nb: &Neighbours, gate: f64, out: &mut Vec<Arc>) {
    out.clear();
    for &(j, dij, phij) in rel {
        let lo = nb.partition_point(|x| x.0 < dij - gate);
        for &(dab, phib, _) in nb[lo..].iter().take_while(|x| x.0 <= dij + gate) {
            let c = (dij * dij + dab * dab - gate * gate) / (2.0 * dij * dab);
            let w = c.clamp(-1.0, 1.0).acos();
            let centre = (phib - phij).rem_euclid(TAU);
            out.push(Arc { start: (centre - w).rem_euclid(TAU), len: 2.0 * w, j });
        }
    }
}

/// Buffers of [`sweep`], reused between anchors.
#[derive(Default)]
struct SweepBuf {
    /// Events: (bits of the angle, stem * 2 + 1 for a start or stem * 2 for an end). Angles
    /// are >= +0 (a -0 is made +0), so their bits sort as the angles do.
    ev: Vec<(u64, u32)>,
    /// Active arcs per stem. It may dip below zero while the events of one angle are taken
    /// in any order; it is exact again once all of them are.
    cnt: Vec<i32>,
}

impl SweepBuf {
    fn push(&mut self, angle: f64, j: usize, start: bool) {
        self.ev.push(((angle + 0.0).to_bits(), (j as u32) << 1 | u32::from(start)));
    }
}

/// Sweeps the arcs; returns the best (count incl. the anchor, heading) with `valid(theta)`.
fn sweep(arcs: &[Arc], n_stems: usize, buf: &mut SweepBuf, valid: impl Fn(f64) -> bool) -> Option<(usize, f64)> {
    buf.ev.clear();
    buf.cnt.clear();
    buf.cnt.resize(n_stems, 0);
    let mut distinct = 0usize;
    for a in arcs {
        let end = a.start + a.len;
        buf.push(a.start, a.j, true);
        if end >= TAU {
            // Wraps past 2pi: active at 0, ends at end - 2pi.
            buf.push(end - TAU, a.j, false);
            if buf.cnt[a.j] == 0 {
                distinct += 1;
            }
            buf.cnt[a.j] += 1;
        } else {
            buf.push(end, a.j, false);
        }
    }
    let SweepBuf { ev, cnt } = buf;
    // Counts are read only between distinct angles, so the order within an angle is free.
    ev.sort_unstable_by_key(|e| e.0);
    let mut best: Option<(usize, f64)> = None;
    let mut k = 0;
    let mut prev = 0.0;
    while k <= ev.len() {
        let next = ev.get(k).map_or(TAU, |e| f64::from_bits(e.0));
        let count = distinct + 1;
        if next > prev && best.is_none_or(|b| count > b.0) {
            let mid = 0.5 * (prev + next);
            if valid(mid) {
                best = Some((count, mid));
            }
        }
        let Some(&(bits, _)) = ev.get(k) else { break };
        while k < ev.len() && ev[k].0 == bits {
            let (j, start) = ((ev[k].1 >> 1) as usize, ev[k].1 & 1 == 1);
            let before = cnt[j];
            cnt[j] += if start { 1 } else { -1 };
            if start && before == 0 {
                distinct += 1;
            } else if !start && cnt[j] == 0 {
                distinct -= 1;
            }
            k += 1;
        }
        prev = f64::from_bits(bits);
    }
    best
}

/// Runs the consensus search; see the module docs.
pub fn consensus(index: &TreeIndex, stems: &[[f64; 2]], region: &Region, p: &ConsensusParams) -> Outcome {
    let gate = p.gate_m;
    let ranges: Vec<f64> = stems.iter().map(|s| s[0].hypot(s[1])).collect();
    let r_max = ranges.iter().cloned().fold(0.0, f64::max);
    let max_pair =
        stems.iter().flat_map(|a| stems.iter().map(move |b| (a[0] - b[0]).hypot(a[1] - b[1]))).fold(0.0, f64::max);
    let reach = region.half_m * std::f64::consts::SQRT_2 + r_max + gate;
    let mut anchors: Vec<usize> = index.within(region.centre, reach).into_iter().map(|x| x.0).collect();
    anchors.sort_unstable();
    let nbs: Vec<Neighbours> = anchors.iter().map(|&a| neighbours(index, a, max_pair + gate)).collect();
    let mut candidates: Vec<(usize, Pose2)> = Vec::new();
    let mut arcs = Vec::new();
    let mut buf = SweepBuf::default();
    let mut hypotheses = 0usize;
    let mut best_count = 0usize;
    for (i, s) in stems.iter().enumerate() {
        // Bound: a solution not found yet has all its inliers among the stems not yet used
        // as anchors, so it cannot beat `best_count` once that is >= their number.
        if best_count >= stems.len() - i {
            break;
        }
        let rel: Vec<(usize, f64, f64)> = stems
            .iter()
            .enumerate()
            .filter(|&(j, _)| j != i)
            .map(|(j, q)| (j, (q[0] - s[0]).hypot(q[1] - s[1]), (q[1] - s[1]).atan2(q[0] - s[0])))
            .filter(|x| x.1 >= MIN_PAIR_DISTANCE_M)
            .collect();
        for (ai, &a) in anchors.iter().enumerate() {
            let pa = index.point(a);
            if region.distance_to_box(pa) > ranges[i] + gate {
                continue;
            }
            arcs_for_anchor(&rel, &nbs[ai], gate, &mut arcs);
            hypotheses += arcs.len();
            let pose_at = |th: f64| {
                let (sn, c) = th.sin_cos();
                Pose2::new(pa[0] - (c * s[0] - sn * s[1]), pa[1] - (sn * s[0] + c * s[1]), wrap_angle(th))
            };
            if let Some((count, th)) = sweep(&arcs, stems.len(), &mut buf, |th| region.contains(&pose_at(th), 0.0)) {
                best_count = best_count.max(count);
                candidates.push((count, pose_at(th)));
            }
        }
    }
    let selection = select_best(index, stems, candidates, gate, p.refine_candidates, |q| region.contains(q, gate));
    Outcome { selection, hypotheses: hypotheses.max(1) }
}

/// The search region of a prior: a box of `search_box_m`, or of `sigma_box_k` sigmas when the
/// prior's sigma is known and smaller; the heading window likewise.
pub fn region(prior: &super::Prior, search_box_m: f64, p: &ConsensusParams) -> Region {
    let full = search_box_m / 2.0;
    let half_m = match prior.sigma_m.filter(|s| s.is_finite() && *s > 0.0) {
        Some(s) => (p.sigma_box_k * s).max(p.min_half_box_m).min(full),
        None => full,
    };
    let dev_deg = match prior.heading_sigma_deg.filter(|s| s.is_finite() && *s > 0.0) {
        Some(s) => (p.sigma_box_k * s).max(p.min_heading_dev_deg).min(p.max_heading_dev_deg),
        None => p.max_heading_dev_deg,
    };
    let heading = prior.heading_deg.filter(|_| dev_deg < 180.0).map(|h| (h.to_radians(), dev_deg.to_radians()));
    Region { centre: [prior.easting, prior.northing], half_m, heading }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn trees() -> Vec<[f64; 2]> {
        let mut v = Vec::new();
        let mut x = 12345u64;
        for _ in 0..150 {
            x = x.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            let a = (x >> 11) as f64 / (1u64 << 53) as f64;
            x = x.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            let b = (x >> 11) as f64 / (1u64 << 53) as f64;
            v.push([1000.0 + a * 70.0, 2000.0 + b * 70.0]);
        }
        v
    }

    #[test]
    fn finds_exact_pose_with_outliers_anywhere_in_heading() {
        let t = trees();
        let idx = TreeIndex::new(t.clone());
        let truth = Pose2::new(1033.0, 2036.0, 2.7);
        let mut stems: Vec<_> = t
            .iter()
            .filter(|p| (p[0] - truth.e).hypot(p[1] - truth.n) < 14.0)
            .map(|p| truth.inverse_apply(*p))
            .collect();
        stems.push([3.3, -7.1]);
        stems.push([-9.0, 2.2]);
        let region = Region { centre: [1040.0, 2030.0], half_m: 17.5, heading: None };
        let o = consensus(&idx, &stems, &region, &ConsensusParams::default());
        let b = o.selection.best.unwrap();
        assert!(b.pose.distance(&truth) < 1e-6 && b.pose.heading_diff(&truth) < 1e-9, "{:?}", b.pose);
        assert!(b.inliers.len() >= stems.len() - 2);
    }

    #[test]
    fn sweep_counts_distinct_stems_and_wraps() {
        let arcs = vec![
            Arc { start: 6.0, len: 1.0, j: 1 },
            Arc { start: 0.2, len: 0.3, j: 2 },
            Arc { start: 0.25, len: 0.1, j: 1 },
        ];
        let (count, th) = sweep(&arcs, 3, &mut SweepBuf::default(), |_| true).unwrap();
        assert_eq!(count, 3);
        assert!(th > 0.2 && th < 0.5 - TAU + 6.0 + 1.0);
        let none = sweep(&arcs, 3, &mut SweepBuf::default(), |_| false);
        assert!(none.is_none());
    }

    /// The plain sweep: every interval between consecutive arc ends (computed as [`sweep`]
    /// does), in angle order, counted from scratch; the first with the most distinct stems.
    fn reference_sweep(arcs: &[Arc]) -> Option<(usize, f64)> {
        let spans: Vec<(f64, f64, bool, usize)> = arcs
            .iter()
            .map(|a| {
                let end = a.start + a.len;
                if end >= TAU {
                    (a.start, end - TAU, true, a.j)
                } else {
                    (a.start, end, false, a.j)
                }
            })
            .collect();
        let mut ends: Vec<f64> = vec![0.0, TAU];
        ends.extend(spans.iter().flat_map(|s| [s.0, s.1]));
        ends.sort_by(f64::total_cmp);
        ends.dedup();
        let mut best: Option<(usize, f64)> = None;
        for w in ends.windows(2) {
            let (a, b) = (w[0], w[1]);
            let covers = |&(s, e, wraps, _): &(f64, f64, bool, usize)| {
                if wraps {
                    b <= e || a >= s
                } else {
                    s <= a && b <= e
                }
            };
            let mut js: Vec<usize> = spans.iter().filter(|s| covers(s)).map(|s| s.3).collect();
            js.sort_unstable();
            js.dedup();
            if best.is_none_or(|x| js.len() + 1 > x.0) {
                best = Some((js.len() + 1, 0.5 * (a + b)));
            }
        }
        best
    }

    proptest::proptest! {
        #[test]
        fn sweep_equals_the_plain_sweep_with_shared_arc_ends(
            arcs in proptest::collection::vec((0u32..16, 0u32..9, 0usize..6), 0..14)
        ) {
            // Ends on a coarse grid of angles, so many arcs start and end at the same angle.
            let step = TAU / 16.0;
            let arcs: Vec<Arc> =
                arcs.into_iter().map(|(s, l, j)| Arc { start: s as f64 * step, len: l as f64 * step, j }).collect();
            let mut buf = SweepBuf::default();
            proptest::prop_assert_eq!(sweep(&arcs, 6, &mut buf, |_| true), reference_sweep(&arcs));
        }
    }
}
