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
//!    heading window around the prior heading). Headings are pseudo-angles (a monotone map
//!    of the angle onto [0, 4) computed without trigonometry), so an arc costs a square
//!    root and three divisions.
//! 3. Pruning, which keeps the winner exact: an anchor's arcs binned by heading bound the
//!    count any of its headings can reach; an anchor whose bound is below
//!    [`CANDIDATE_FLOOR`] of the best count so far is not swept (and its arcs stop being built once the bound plus the
//!    stems left is below it). The stem loop ends once the best count is at least the
//!    number of stems not yet used as anchors.
//! 4. The best anchors (highest counts, one per distinct solution) are refined by iterated
//!    least squares on their inliers ([`super::verify::refine`]); the winner has the most
//!    inliers, ties broken by the smaller RMSE. The order of the stems, and the prior
//!    inside the box, do not matter. The winner's final fit down-weights the chance pairs
//!    inside the gate (`super::polish`).
//! 5. The winner is accepted when it has enough inliers and the binomial false-alarm
//!    probability (given 2 pairs, over the distinct poses of the region,
//!    [`effective_hypotheses`], joined with the stem radii's evidence when both sides carry
//!    radii, `super::radius`) is below the threshold.

use std::f64::consts::TAU;

use serde::{Deserialize, Serialize};

use super::geom::{wrap_angle, Pose2};
use super::kd::TreeIndex;
use super::verify::{select_best, Selection};

/// Stems closer than this to the anchor stem give no heading information, metres.
const MIN_PAIR_DISTANCE_M: f64 = 0.5;

/// An anchor whose best heading cannot reach this fraction of the best count so far is not
/// swept: its candidate would need 1.4 times its inliers in refinement to win, and would rank
/// below the refined candidates. A runner-up below it is not found (its ratio reads 0).
/// BENCHMARKS.md gives its effect on the search time.
pub const CANDIDATE_FLOOR: f64 = 0.7;

/// Consensus-mode parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ConsensusParams {
    /// A stem is an inlier when within this distance of a map tree, metres (default 1.0;
    /// on a map denser than the gate, see [`super::CONSENSUS_GATE_SPACINGS`]).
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
    /// (`super::polish`); 0 keeps plain least squares (default 10).
    pub polish_rounds: usize,
    /// The search uses the stems nearest the robot, at most this many (default 30, as
    /// TreeLoc++; 0 = all): its cost grows with the square of the stem count, and a few dozen
    /// stems around the robot find the pose as well as 200. The winner and the runner-up are
    /// then refined and tested on every stem ([`super::verify::reselect`]).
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
            max_stems: 30,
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
    /// Number of heading arcs built.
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

/// One tree's neighbours: (distance, unit direction, tree index) sorted by distance.
type Neighbours = Vec<(f64, [f64; 2], usize)>;

fn neighbours(index: &TreeIndex, a: usize, reach: f64) -> Neighbours {
    let pa = index.point(a);
    let mut v: Neighbours = index
        .within(pa, reach)
        .into_iter()
        .filter(|&(b, d)| b != a && d > 0.0)
        .map(|(b, d)| {
            let pb = index.point(b);
            (d, [(pb[0] - pa[0]) / d, (pb[1] - pa[1]) / d], b)
        })
        .collect();
    v.sort_unstable_by(|x, y| x.0.total_cmp(&y.0));
    v
}

/// Length of the pseudo-angle circle: [`pseudo_angle`] maps headings onto [0, 4).
const PSEUDO_TURN: f32 = 4.0;

/// A monotone stand-in for the angle of the unit vector `u` (the "diamond angle"): 0 at
/// +x, 1 at +y, 2 at -x, 3 at -y, in [0, 4). Arcs sort and sweep on it without trigonometry.
fn pseudo_angle(u: [f64; 2]) -> f32 {
    let [x, y] = u;
    // r runs from -1 to 1 over each half plane x >= 0 / x < 0.
    let r = y / (x.abs() + y.abs());
    let p = if x < 0.0 {
        2.0 - r
    } else if y < 0.0 {
        4.0 + r
    } else {
        r
    };
    (p as f32).clamp(0.0, PSEUDO_TURN - f32::EPSILON * 4.0)
}

/// The unit vector at pseudo-angle `p` (the inverse of [`pseudo_angle`], up to scale).
fn from_pseudo(p: f32) -> [f64; 2] {
    let q = (p as f64).rem_euclid(PSEUDO_TURN as f64);
    let f = q.fract();
    let v = match q as u32 {
        0 => [1.0 - f, f],
        1 => [-f, 1.0 - f],
        2 => [f - 1.0, -f],
        _ => [f, f - 1.0],
    };
    let n = (v[0] * v[0] + v[1] * v[1]).sqrt();
    [v[0] / n, v[1] / n]
}

/// A heading arc for stem `j`, in pseudo-angles: from `start` to `end`, through the wrap at
/// 4 when `end < start`; `full` covers every heading.
struct Arc {
    start: f32,
    end: f32,
    full: bool,
    j: usize,
}

/// Complex product `a * b` of 2-vectors.
fn cmul(a: [f64; 2], b: [f64; 2]) -> [f64; 2] {
    [a[0] * b[0] - a[1] * b[1], a[0] * b[1] + a[1] * b[0]]
}

/// Coarse heading bins over the pseudo-angle circle, for a cheap bound on an anchor's count.
const HEADING_BINS: usize = 128;

/// Per bin, the distinct stems with an arc touching it (arcs arrive grouped by stem). Reused
/// between anchors: a bin last touched in an earlier generation counts from zero.
struct Bins {
    count: [u32; HEADING_BINS],
    /// Generation (high 32 bits) and stem (low 32 bits) of the bin's last arc.
    last: [u64; HEADING_BINS],
    generation: u64,
    max: u32,
    full: u32,
    last_full: u32,
}

impl Bins {
    fn new() -> Bins {
        Bins { count: [0; HEADING_BINS], last: [0; HEADING_BINS], generation: 0, max: 0, full: 0, last_full: u32::MAX }
    }
    /// Empties the bins for the next anchor.
    fn reset(&mut self) {
        self.generation += 1;
        (self.max, self.full, self.last_full) = (0, 0, u32::MAX);
    }
    fn bin(p: f32) -> usize {
        ((p * (HEADING_BINS as f32 / PSEUDO_TURN)) as usize).min(HEADING_BINS - 1)
    }
    fn add(&mut self, a: &Arc) {
        let j = a.j as u32;
        if a.full {
            self.full += u32::from(self.last_full != j);
            self.last_full = j;
            return;
        }
        let key = self.generation << 32 | u64::from(j);
        let (lo, hi) = (Bins::bin(a.start), Bins::bin(a.end));
        let span = if hi >= lo && a.end >= a.start { hi - lo } else { hi + HEADING_BINS - lo };
        for k in 0..=span.min(HEADING_BINS - 1) {
            let b = (lo + k) % HEADING_BINS;
            let last = self.last[b];
            if last == key {
                continue;
            }
            if last >> 32 != self.generation {
                self.count[b] = 0;
            }
            self.count[b] += 1;
            self.last[b] = key;
            self.max = self.max.max(self.count[b]);
        }
    }
    /// The most stems any one heading can hold, the anchor included.
    fn bound(&self) -> usize {
        (self.max + self.full) as usize + 1
    }
}

/// The arc of headings at which stem `j`, `dij` from the anchor stem in the direction
/// whose conjugate is `conj_j`, lands within `gate` of the tree `dab` from the anchor tree
/// in the direction `ub`. Its centre turns `j`'s direction onto `b`'s; its half width `w`
/// has `cos w` from the law of cosines.
#[inline]
fn arc_of(j: usize, dij: f64, conj_j: [f64; 2], dab: f64, ub: [f64; 2], gate: f64) -> Arc {
    let c = (dij * dij + dab * dab - gate * gate) / (2.0 * dij * dab);
    if c <= -1.0 {
        return Arc { start: 0.0, end: 0.0, full: true, j };
    }
    let c = c.min(1.0);
    let sn = (1.0 - c * c).sqrt();
    let centre = cmul(ub, conj_j);
    Arc { start: pseudo_angle(cmul(centre, [c, -sn])), end: pseudo_angle(cmul(centre, [c, sn])), full: false, j }
}

/// The arcs of one stem `j` of the anchor: against each neighbour of the anchor tree at a
/// matching distance.
#[inline]
fn stem_arcs(j: usize, dij: f64, uj: [f64; 2], nb: &Neighbours, gate: f64, f: &mut impl FnMut(Arc)) {
    let lo = nb.partition_point(|x| x.0 < dij - gate);
    let conj_j = [uj[0], -uj[1]];
    for &(dab, ub, _) in nb[lo..].iter().take_while(|x| x.0 <= dij + gate) {
        f(arc_of(j, dij, conj_j, dab, ub, gate));
    }
}

/// Builds the anchor's arcs into `out` and returns a bound on the count any of its headings
/// reaches ([`Bins::bound`]). The stems are taken in turn and the building stops, the bound
/// still a bound, once the bins' best plus the stems left is below `floor`.
fn anchor_arcs(
    rel: &[(usize, f64, [f64; 2])],
    nb: &Neighbours,
    gate: f64,
    floor: f64,
    (out, bins): (&mut Vec<Arc>, &mut Bins),
) -> usize {
    out.clear();
    bins.reset();
    for (k, &(j, dij, uj)) in rel.iter().enumerate() {
        stem_arcs(j, dij, uj, nb, gate, &mut |arc| {
            bins.add(&arc);
            out.push(arc);
        });
        let bound = bins.bound() + rel.len() - k - 1;
        if (bound as f64) < floor {
            return bound;
        }
    }
    bins.bound()
}

/// Buffers of [`sweep`], reused between anchors.
#[derive(Default)]
struct SweepBuf {
    /// Events: the pseudo-angle's bits above `stem * 2 + 1` for a start or `stem * 2` for an
    /// end. Pseudo-angles are >= +0, so the keys sort as the angles do.
    ev: Vec<u64>,
    /// Active arcs per stem. It may dip below zero while the events of one angle are taken
    /// in any order; it is exact again once all of them are.
    cnt: Vec<i32>,
}

impl SweepBuf {
    fn push(&mut self, angle: f32, j: usize, start: bool) {
        self.ev.push(u64::from((angle + 0.0).to_bits()) << 32 | u64::from((j as u32) << 1 | u32::from(start)));
    }
}

/// Sweeps the arcs; returns the best (count incl. the anchor, pseudo-angle) with `valid(p)`.
fn sweep(arcs: &[Arc], n_stems: usize, buf: &mut SweepBuf, valid: impl Fn(f32) -> bool) -> Option<(usize, f32)> {
    buf.ev.clear();
    buf.cnt.clear();
    buf.cnt.resize(n_stems, 0);
    let mut distinct = 0usize;
    for a in arcs {
        if a.full || a.end < a.start {
            // Active at 0; a full arc never ends, a wrapping one ends at `end`.
            if buf.cnt[a.j] == 0 {
                distinct += 1;
            }
            buf.cnt[a.j] += 1;
            if a.full {
                continue;
            }
        }
        buf.push(a.start, a.j, true);
        buf.push(a.end, a.j, false);
    }
    let SweepBuf { ev, cnt } = buf;
    // Counts are read only between distinct angles, so the order within an angle is free.
    ev.sort_unstable_by_key(|e| e >> 32);
    let mut best: Option<(usize, f32)> = None;
    let mut k = 0;
    let mut prev = 0.0f32;
    while k <= ev.len() {
        let next = ev.get(k).map_or(PSEUDO_TURN, |e| f32::from_bits((e >> 32) as u32));
        let count = distinct + 1;
        if next > prev && best.is_none_or(|b| count > b.0) {
            let mid = 0.5 * (prev + next);
            if valid(mid) {
                best = Some((count, mid));
            }
        }
        let Some(&e) = ev.get(k) else { break };
        let bits = e >> 32;
        while k < ev.len() && ev[k] >> 32 == bits {
            let (j, start) = (((ev[k] as u32) >> 1) as usize, ev[k] & 1 == 1);
            let before = cnt[j];
            cnt[j] += if start { 1 } else { -1 };
            if start && before == 0 {
                distinct += 1;
            } else if !start && cnt[j] == 0 {
                distinct -= 1;
            }
            k += 1;
        }
        prev = f32::from_bits(bits as u32);
    }
    best
}

/// The state of one consensus search.
struct Search<'a> {
    index: &'a TreeIndex,
    stems: &'a [[f64; 2]],
    region: &'a Region,
    gate: f64,
    /// Map trees the stems can reach, and their neighbours (built on first use).
    anchors: Vec<usize>,
    nbs: Vec<Option<Neighbours>>,
    /// Neighbours farther than this from an anchor cannot pair with a stem, metres.
    nb_reach: f64,
    arcs: Vec<Arc>,
    bins: Bins,
    buf: SweepBuf,
    /// (count, anchor stem, anchor tree, pose) of every anchor swept.
    candidates: Vec<(usize, usize, usize, Pose2)>,
    best_count: usize,
    hypotheses: usize,
    /// The anchor stem of the current pass.
    anchor_stem: usize,
}

impl Search<'_> {
    /// Every anchor of stem `i`: its arcs, binned by heading as they are built, and the sweep
    /// unless the bins' bound falls below the floor.
    fn anchor_stem(&mut self, i: usize, range: f64) {
        let s = self.stems[i];
        self.anchor_stem = i;
        let mut rel: Vec<(usize, f64, [f64; 2])> = self
            .stems
            .iter()
            .enumerate()
            .filter(|&(j, _)| j != i)
            .map(|(j, q)| {
                let d = (q[0] - s[0]).hypot(q[1] - s[1]);
                (j, d, [(q[0] - s[0]) / d, (q[1] - s[1]) / d])
            })
            .filter(|x| x.1 >= MIN_PAIR_DISTANCE_M)
            .collect();
        // Near stems first: they have the fewest arcs, so a bound stops early cheaply.
        rel.sort_by(|x, y| x.1.total_cmp(&y.1));
        for ai in 0..self.anchors.len() {
            let a = self.anchors[ai];
            if self.region.distance_to_box(self.index.point(a)) > range + self.gate {
                continue;
            }
            let (index, reach) = (self.index, self.nb_reach);
            let nb = self.nbs[ai].get_or_insert_with(|| neighbours(index, a, reach));
            let floor = CANDIDATE_FLOOR * self.best_count as f64;
            let bound = anchor_arcs(&rel, nb, self.gate, floor, (&mut self.arcs, &mut self.bins));
            self.hypotheses += self.arcs.len();
            if bound as f64 >= floor {
                self.sweep_anchor(ai);
            }
        }
    }

    /// The best heading inside the region of anchor tree `ai` (its arcs built).
    fn sweep_anchor(&mut self, ai: usize) {
        let (s, pa) = (self.stems[self.anchor_stem], self.index.point(self.anchors[ai]));
        let region = self.region;
        let pose_at = |p: f32| {
            let [c, sn] = from_pseudo(p);
            Pose2::new(pa[0] - (c * s[0] - sn * s[1]), pa[1] - (sn * s[0] + c * s[1]), sn.atan2(c))
        };
        let valid = |p: f32| {
            let [c, sn] = from_pseudo(p);
            let t = [pa[0] - (c * s[0] - sn * s[1]), pa[1] - (sn * s[0] + c * s[1])];
            region.distance_to_box(t) == 0.0 && (region.heading.is_none() || region.contains(&pose_at(p), 0.0))
        };
        if let Some((count, p)) = sweep(&self.arcs, self.stems.len(), &mut self.buf, valid) {
            self.best_count = self.best_count.max(count);
            self.candidates.push((count, self.anchor_stem, ai, pose_at(p)));
        }
    }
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
    let mut search = Search {
        index,
        stems,
        region,
        gate,
        nbs: vec![None; anchors.len()],
        anchors,
        nb_reach: max_pair + gate,
        arcs: Vec::new(),
        bins: Bins::new(),
        buf: SweepBuf::default(),
        candidates: Vec::new(),
        best_count: 0,
        hypotheses: 0,
        anchor_stem: 0,
    };
    // The stems anchor in their order. (Nearest the robot first reaches fewer trees, about
    // 1.3x faster on Wild-Places V-04, but on demo seed 4 it met a 7-inlier wrong pose of
    // an early submap that the stem order does not, and the orthophoto track was lost.)
    for (used, i) in (0..stems.len()).enumerate() {
        // Bound: a solution not found yet has all its inliers among the stems not yet used
        // as anchors, so it cannot beat `best_count` once that is >= their number.
        if search.best_count >= stems.len() - used {
            break;
        }
        search.anchor_stem(i, ranges[i]);
    }
    let Search { mut candidates, hypotheses, .. } = search;
    // Ties of count in the order of the stems and the trees, whatever order the bounds swept.
    candidates.sort_by(|a, b| b.0.cmp(&a.0).then(a.1.cmp(&b.1)).then(a.2.cmp(&b.2)));
    let candidates = candidates.into_iter().map(|c| (c.0, c.3)).collect();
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
        let arc = |start: f32, end: f32, j: usize| Arc { start, end, full: false, j };
        let arcs = vec![arc(3.8, 0.6, 1), arc(0.2, 0.5, 2), arc(0.25, 0.35, 1)];
        let (count, p) = sweep(&arcs, 3, &mut SweepBuf::default(), |_| true).unwrap();
        assert_eq!(count, 3);
        assert!(p > 0.2 && p < 0.5, "{p}");
        let none = sweep(&arcs, 3, &mut SweepBuf::default(), |_| false);
        assert!(none.is_none());
        let full = vec![Arc { start: 0.0, end: 0.0, full: true, j: 0 }, arc(1.0, 1.5, 1)];
        assert_eq!(sweep(&full, 2, &mut SweepBuf::default(), |_| true).unwrap().0, 3);
    }

    #[test]
    fn pseudo_angle_is_monotone_and_inverts() {
        let mut last = -1.0f32;
        for k in 0..3600 {
            let th = (k as f64 / 10.0).to_radians();
            let p = pseudo_angle([th.cos(), th.sin()]);
            assert!(p > last && p < PSEUDO_TURN, "{k}: {p} after {last}");
            last = p;
            let [c, sn] = from_pseudo(p);
            assert!((sn.atan2(c) - wrap_angle(th)).abs() < 1e-5 || k == 1800, "{k}");
        }
        // A full turn is no turn.
        let [c, sn] = from_pseudo(PSEUDO_TURN);
        assert!((c - 1.0).abs() < 1e-12 && sn.abs() < 1e-12);
    }

    /// The plain sweep: every interval between consecutive arc ends, in angle order, counted
    /// from scratch; the first with the most distinct stems.
    fn reference_sweep(arcs: &[Arc]) -> Option<(usize, f32)> {
        let mut ends: Vec<f32> = vec![0.0, PSEUDO_TURN];
        ends.extend(arcs.iter().filter(|a| !a.full).flat_map(|a| [a.start, a.end]));
        ends.sort_by(f32::total_cmp);
        ends.dedup();
        let mut best: Option<(usize, f32)> = None;
        for w in ends.windows(2) {
            let (lo, hi) = (w[0], w[1]);
            let covers = |a: &&Arc| {
                if a.full {
                    true
                } else if a.end < a.start {
                    hi <= a.end || lo >= a.start
                } else {
                    a.start <= lo && hi <= a.end
                }
            };
            let mut js: Vec<usize> = arcs.iter().filter(covers).map(|a| a.j).collect();
            js.sort_unstable();
            js.dedup();
            if best.is_none_or(|x| js.len() + 1 > x.0) {
                best = Some((js.len() + 1, 0.5 * (lo + hi)));
            }
        }
        best
    }

    proptest::proptest! {
        #[test]
        fn sweep_equals_the_plain_sweep_with_shared_arc_ends(
            arcs in proptest::collection::vec((0u32..16, 0u32..9, 0usize..6, 0u32..20), 0..14)
        ) {
            // Ends on a coarse grid of angles, so many arcs start and end at the same angle.
            let step = PSEUDO_TURN / 16.0;
            let arcs: Vec<Arc> = arcs
                .into_iter()
                .map(|(s, l, j, f)| Arc {
                    start: s as f32 * step,
                    end: ((s + l) % 16) as f32 * step,
                    full: f == 0,
                    j,
                })
                .collect();
            let mut buf = SweepBuf::default();
            proptest::prop_assert_eq!(sweep(&arcs, 6, &mut buf, |_| true), reference_sweep(&arcs));
        }

        #[test]
        fn heading_bins_bound_the_sweep(
            arcs in proptest::collection::vec((0.0f32..4.0, 0.0f32..2.0, 0usize..8, 0u32..30), 0..40)
        ) {
            let mut arcs: Vec<Arc> = arcs
                .into_iter()
                .map(|(s, l, j, f)| Arc { start: s, end: (s + l) % PSEUDO_TURN, full: f == 0, j })
                .collect();
            arcs.sort_by_key(|a| a.j);
            let mut bins = Bins::new();
            for _ in 0..2 {
                bins.reset();
                arcs.iter().for_each(|a| bins.add(a));
                let count = sweep(&arcs, 8, &mut SweepBuf::default(), |_| true).map_or(1, |b| b.0);
                proptest::prop_assert!(bins.bound() >= count, "bound {} < count {count}", bins.bound());
            }
        }
    }
}
