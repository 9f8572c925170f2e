//! Verifying a pose hypothesis: inliers, least squares on them, and the chance of a fluke.
//!
//! 1. [`refine`]: pair each moved stem with its nearest tree within the gate (one stem per
//!    tree, the closer wins), fit the rigid transform of those pairs, repeat until the set
//!    of pairs stops changing.
//! 2. [`chance_probability`]: the probability `p0` that a stem at a random place lands within
//!    the gate of some map tree, `1 - exp(-rho * pi * gate^2)`, with `rho` the map density
//!    around the hypothesis.
//! 3. [`false_alarm`]: the binomial tail `P(X >= k - given)` for `X ~ B(n - given, p0)`
//!    (`given` pairs are inliers by construction of the hypothesis), times the number of
//!    hypotheses tried (a Bonferroni bound) — the star trackers' acceptance test. When the
//!    stems and the trees carry radii, the tail is first joined with the chance that the
//!    pairs' girths agree as well as they do (`super::radius`). Global mode
//!    multiplies the hypotheses by [`REFINE_FREEDOM`]: a refined pose has been moved to
//!    collect inliers, so its tail is optimistic by about that factor.
//! 4. [`null_inliers`]: the empirical null of *this* map at *this* place. The disc-average
//!    density of step 2 assumes trees spread evenly around the hypothesis; a real map is
//!    uneven (a corridor of trees along the mapping run, dense where it was seen often, empty
//!    beside it), and a scan laid over a dense patch and refined collects many inliers by
//!    chance. So the scan is also laid at the hypothesis's place turned by [`NULL_ROTATIONS`]
//!    headings every 45 deg about its inliers' centroid (a hypothesis resting on one clump of
//!    trees is tested against chance at that clump), and shifted by the map's neighbour steps
//!    ([`NULL_SHIFTS`]), each copy refined exactly as a hypothesis is (a copy that refines
//!    back to the hypothesis is the hypothesis, and does not count).
//!    Their inlier counts are what chance and refinement give here: the hypothesis must beat
//!    every copy by [`NULL_MARGIN`], and with `global.null_tail` the binomial test is run
//!    again with their mean inlier fraction as `p0`. A search picks its best among many
//!    places, so the hypothesis must also beat by the margin every copy of every other place
//!    the scan's search tested, the runner-up's place included
//!    ([`NullCache::beaten_everywhere_by`]); copies that refine to the hypothesis itself do
//!    not count. Assumed: a wrong heading at the right place is as
//!    likely to collect chance inliers as a wrong place (true where the map has no rotational
//!    symmetry at the scan's scale, as forests do not). Nulls are cached per place
//!    ([`NullCache`]), and a scan gets at most [`NULL_BUDGET`] places.
//!
//! Which mode runs what: global mode, which searches the whole map, runs steps 1-4.
//! Consensus and thesis mode search only the prior's box and heading window and run steps
//! 1-3, with the number of distinct poses of that region as the multiplicity (consensus with
//! its gate, thesis with its match distance): a rotated copy of step 4 is a pose they could
//! not have chosen, and the box is small enough that its density is the density where the
//! stems land. The run pipeline's local fixes are consensus (or thesis) fixes, tested again
//! by the filter's innovation gate; its relocalization is a global fix.

use super::geom::{rigid_fit, Pose2};
use super::kd::TreeIndex;

/// Coarse refinement passes before the final pass at the gate: (multiple of the gate, at
/// most this many metres above the gate).
pub const GATE_SCHEDULE: [(f64, f64); 2] = [(2.5, 1.5), (1.5, 0.75)];
/// Headings tried by [`widen`] about the inliers' centroid, degrees.
pub const WIDEN_DEG: [f64; 6] = [-4.5, -3.0, -1.5, 1.5, 3.0, 4.5];
/// A hypothesis holding this fraction of the stems or more is not widened: its far stems
/// are paired already.
pub const WIDE_ENOUGH: f64 = 0.5;
/// Distinguishable poses a refinement from one hypothesis can settle on, a factor on the
/// multiplicity of the global test. Measured on the 1 km2 bench world (350 trees/ha, 0.3 m
/// map noise, 15 m scans, 67 000 refined wrong hypotheses): the binomial tail of a refined
/// wrong pose fell below x about 7-10 times as often as x, for x from 1e-2 to 1e-5; 30 covers
/// that with a margin.
pub const REFINE_FREEDOM: usize = 30;
/// Rotated copies of the scan in the empirical null ([`null_inliers`]): every 45 deg, so
/// the quarter and half turns under which planted rows repeat are among them.
pub const NULL_ROTATIONS: usize = 7;
/// Shifted copies of the scan in the empirical null, at the hypothesis's heading
/// (`neighbour_shifts`).
pub const NULL_SHIFTS: usize = 4;
/// The shifted copies move at most this far, metres.
pub const NULL_SHIFT_REACH_M: f64 = 15.0;
/// A hypothesis must have more inliers than the best null copy times this.
pub const NULL_MARGIN: f64 = 1.5;
/// Refinement passes at most.
const REFINE_ITERATIONS: usize = 8;
/// The density is measured within the scan radius plus this margin, metres.
const DENSITY_MARGIN_M: f64 = 5.0;
/// Smallest radius for the density estimate, metres.
const MIN_DENSITY_RADIUS_M: f64 = 15.0;
/// Clamp of `p0` away from 0 and 1.
const P0_EPS: f64 = 1e-9;

/// A verified hypothesis.
#[derive(Debug, Clone, PartialEq)]
pub struct Hypothesis {
    /// The least-squares pose on the inliers.
    pub pose: Pose2,
    /// `[stem index, tree index]` pairs within the gate.
    pub inliers: Vec<[usize; 2]>,
    /// RMS distance of the inlier pairs, metres.
    pub rmse_m: f64,
}

impl Hypothesis {
    /// Is `self` better than `o`: more inliers, then smaller RMSE.
    pub fn better_than(&self, o: &Hypothesis) -> bool {
        self.inliers.len() > o.inliers.len() || (self.inliers.len() == o.inliers.len() && self.rmse_m < o.rmse_m)
    }
}

/// One-to-one pairs within `gate` at `pose`, with the sum of squared distances.
pub fn inliers_at(index: &TreeIndex, stems: &[[f64; 2]], pose: &Pose2, gate: f64) -> (Vec<[usize; 2]>, f64) {
    let mut best: Vec<(usize, usize, f64)> = Vec::with_capacity(stems.len());
    for (i, s) in stems.iter().enumerate() {
        if let Some((t, d)) = index.nearest(pose.apply(*s)) {
            if d <= gate {
                best.push((i, t, d));
            }
        }
    }
    best.sort_by(|a, b| a.1.cmp(&b.1).then(a.2.total_cmp(&b.2)));
    best.dedup_by_key(|x| x.1);
    best.sort_by_key(|x| x.0);
    let ss = best.iter().map(|x| x.2 * x.2).sum();
    (best.iter().map(|x| [x.0, x.1]).collect(), ss)
}

/// Source and destination points of `pairs`.
pub fn pair_points(index: &TreeIndex, stems: &[[f64; 2]], pairs: &[[usize; 2]]) -> (Vec<[f64; 2]>, Vec<[f64; 2]>) {
    pairs.iter().map(|p| (stems[p[0]], index.point(p[1]))).unzip()
}

/// Iterated least squares on the inliers from `start`; see the module docs. The gate
/// starts wider ([`GATE_SCHEDULE`]) and shrinks to `gate`, so a start that is off by more
/// than the gate at the far stems still pulls them in.
pub fn refine(index: &TreeIndex, stems: &[[f64; 2]], start: Pose2, gate: f64) -> Hypothesis {
    let mut pose = start;
    for (factor, cap) in GATE_SCHEDULE {
        pose = refine_at(index, stems, pose, (gate * factor).min(gate + cap)).0;
    }
    let (pose, inl, ss) = refine_at(index, stems, pose, gate);
    let rmse_m = if inl.is_empty() { 0.0 } else { (ss / inl.len() as f64).sqrt() };
    Hypothesis { pose, inliers: inl, rmse_m }
}

/// The best of `h` and its refinements from `h` turned by [`WIDEN_DEG`] about the world
/// centroid of its inliers. A pose from a small pattern is right near the pattern and off
/// by a few degrees of heading, which moves the far stems by a metre or more: on a dense map
/// the refinement then pairs them with neighbouring trees and stays in that basin. Turning
/// about the inliers keeps the near pairs and sweeps the far ones.
pub fn widen(index: &TreeIndex, stems: &[[f64; 2]], h: &Hypothesis, gate: f64) -> Hypothesis {
    if h.inliers.is_empty() || h.inliers.len() as f64 >= WIDE_ENOUGH * stems.len() as f64 {
        return h.clone();
    }
    let c = inlier_centroid(stems, h);
    let mut best = h.clone();
    for d in WIDEN_DEG {
        let cand = refine(index, stems, turned_about(&h.pose, c, d.to_radians()), gate);
        if cand.better_than(&best) {
            best = cand;
        }
    }
    best
}

/// Iterated least squares at one gate: (pose, inliers, sum of squares).
fn refine_at(index: &TreeIndex, stems: &[[f64; 2]], start: Pose2, gate: f64) -> (Pose2, Vec<[usize; 2]>, f64) {
    let mut pose = start;
    let (mut inl, mut ss) = inliers_at(index, stems, &pose, gate);
    for _ in 0..REFINE_ITERATIONS {
        let (src, dst) = pair_points(index, stems, &inl);
        let Some(next) = rigid_fit(&src, &dst) else {
            break;
        };
        let (inl2, ss2) = inliers_at(index, stems, &next, gate);
        if inl2.len() < inl.len() {
            break;
        }
        let same = inl2 == inl;
        (pose, inl, ss) = (next, inl2, ss2);
        if same {
            break;
        }
    }
    (pose, inl, ss)
}

/// `p0` of the module docs around `pose`, for stems reaching `reach_m` from the robot.
pub fn chance_probability(index: &TreeIndex, pose: &Pose2, reach_m: f64, gate: f64) -> f64 {
    let r = (reach_m + DENSITY_MARGIN_M).max(MIN_DENSITY_RADIUS_M);
    let n = index.count_within([pose.e, pose.n], r) as f64;
    let rho = n / (std::f64::consts::PI * r * r);
    (1.0 - (-rho * std::f64::consts::PI * gate * gate).exp()).clamp(P0_EPS, 1.0 - P0_EPS)
}

/// Inlier counts of the empirical null (module docs, step 4).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NullStats {
    /// Mean inliers of the rotated copies.
    pub mean: f64,
    /// Most inliers of one copy.
    pub max: usize,
}

impl NullStats {
    /// The chance of a stem being an inlier here, from the copies' mean inlier fraction.
    pub fn p0(&self, n_stems: usize) -> f64 {
        (self.mean / n_stems.max(1) as f64).clamp(P0_EPS, 1.0 - P0_EPS)
    }
    /// Does `k` inliers beat every copy by the margin?
    pub fn beaten_by(&self, k: usize) -> bool {
        k as f64 > self.max as f64 * NULL_MARGIN
    }
}

/// Refines copies of the scan under `h` turned about its inliers' centroid by 45, 90, ...
/// 315 deg and shifted by the map's neighbour steps (`neighbour_shifts`), and counts their
/// inliers within `gate`. A copy whose refinement comes back to `h` (the same solution) is
/// the hypothesis itself, not chance, and does not count.
pub fn null_inliers(index: &TreeIndex, stems: &[[f64; 2]], h: &Hypothesis, gate: f64) -> NullStats {
    null_copies(index, stems, h, gate).0
}

/// [`null_inliers`], and every copy's refined pose and inlier count.
fn null_copies(index: &TreeIndex, stems: &[[f64; 2]], h: &Hypothesis, gate: f64) -> (NullStats, Vec<(Pose2, usize)>) {
    let pose = &h.pose;
    let (mut sum, mut max, mut n) = (0usize, 0usize, 0usize);
    let mut copies = Vec::with_capacity(NULL_ROTATIONS + NULL_SHIFTS);
    let c = inlier_centroid(stems, h);
    let turns = (1..=NULL_ROTATIONS).map(|j| std::f64::consts::TAU * j as f64 / (NULL_ROTATIONS + 1) as f64);
    let mut starts: Vec<Pose2> = turns.map(|phi| turned_about(pose, c, phi)).collect();
    for v in neighbour_shifts(index, [pose.e, pose.n]) {
        starts.push(Pose2::new(pose.e + v[0], pose.n + v[1], pose.theta));
    }
    for start in starts {
        let copy = refine(index, stems, start, gate);
        let k = copy.inliers.len();
        copies.push((copy.pose, k));
        if same_solution(&copy.pose, pose) {
            continue;
        }
        (sum, max, n) = (sum + k, max.max(k), n + 1);
    }
    (NullStats { mean: if n > 0 { sum as f64 / n as f64 } else { 0.0 }, max }, copies)
}

/// The world centroid of `h`'s inliers (its position when it has none).
fn inlier_centroid(stems: &[[f64; 2]], h: &Hypothesis) -> [f64; 2] {
    if h.inliers.is_empty() {
        return [h.pose.e, h.pose.n];
    }
    let inv = 1.0 / h.inliers.len() as f64;
    h.inliers.iter().fold([0.0, 0.0], |a, p| {
        let w = h.pose.apply(stems[p[0]]);
        [a[0] + w[0] * inv, a[1] + w[1] * inv]
    })
}

/// `pose` turned by `phi` radians about the world point `c`.
fn turned_about(pose: &Pose2, c: [f64; 2], phi: f64) -> Pose2 {
    let (s, co) = phi.sin_cos();
    let (dx, dy) = (pose.e - c[0], pose.n - c[1]);
    Pose2::new(c[0] + co * dx - s * dy, c[1] + s * dx + co * dy, pose.theta + phi)
}

/// The shifts of the null's shifted copies: from the map tree nearest `at` to its
/// [`NULL_SHIFTS`] nearest neighbours at least [`SAME_SOLUTION_M`] away (within
/// [`NULL_SHIFT_REACH_M`]). Where the map repeats (planted rows) these are the steps of its
/// lattice, and the copy fits as well as the hypothesis; elsewhere they are chance shifts of
/// a few tree spacings.
fn neighbour_shifts(index: &TreeIndex, at: [f64; 2]) -> Vec<[f64; 2]> {
    let Some((t, _)) = index.nearest(at) else { return Vec::new() };
    let c = index.point(t);
    let mut near: Vec<(usize, f64)> =
        index.within(c, NULL_SHIFT_REACH_M).into_iter().filter(|x| x.1 >= SAME_SOLUTION_M).collect();
    near.sort_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)));
    near.iter()
        .take(NULL_SHIFTS)
        .map(|x| {
            let p = index.point(x.0);
            [p[0] - c[0], p[1] - c[1]]
        })
        .collect()
}

/// Null statistics cached per cell of this size (metres) of the hypothesis's position: the
/// copies span all headings, so hypotheses at one place share them.
pub const NULL_CELL_M: f64 = 4.0;
/// At most this many places get an empirical null (and a widening) per scan; a hypothesis at
/// a further place is refused. A scan that matches nowhere on a dense map has thousands of
/// hypotheses that pass the density model, and this bounds its cost.
pub const NULL_BUDGET: usize = 32;

/// The empirical nulls of one scan, by place, within [`NULL_BUDGET`].
#[derive(Debug, Default)]
pub struct NullCache {
    cells: std::collections::HashMap<(i64, i64), NullStats>,
    /// Every copy refined so far, at every place: (pose, inliers).
    copies: Vec<(Pose2, usize)>,
    /// Run the binomial test again with the null's inlier rate (`global.null_tail`).
    pub tail: bool,
}

impl NullCache {
    /// An empty cache; `tail` as [`NullCache::tail`].
    pub fn new(tail: bool) -> NullCache {
        NullCache { cells: Default::default(), copies: Vec::new(), tail }
    }
    /// The null at `pose`'s place: cached, computed within the budget, or `None` past it.
    pub fn get(&mut self, index: &TreeIndex, stems: &[[f64; 2]], h: &Hypothesis, gate: f64) -> Option<NullStats> {
        let pose = &h.pose;
        let key = ((pose.e / NULL_CELL_M).floor() as i64, (pose.n / NULL_CELL_M).floor() as i64);
        if let Some(s) = self.cells.get(&key) {
            return Some(*s);
        }
        if self.cells.len() >= NULL_BUDGET {
            return None;
        }
        let (s, copies) = null_copies(index, stems, h, gate);
        self.cells.insert(key, s);
        self.copies.extend(copies);
        Some(s)
    }
    /// Has every place of the budget been used? A scan that fits the density model at that
    /// many places cannot single one out, and the search gives up.
    pub fn exhausted(&self) -> bool {
        self.cells.len() >= NULL_BUDGET
    }
    /// Does `k` inliers at `pose` beat by [`NULL_MARGIN`] every copy refined so far, at every
    /// place, that is not the same solution as `pose`? The search picks its best among many
    /// places; the copies of all the places it tested sample that maximum better than the
    /// copies of one place do.
    pub fn beaten_everywhere_by(&self, pose: &Pose2, k: usize) -> bool {
        let max = self.copies.iter().filter(|c| !same_solution(&c.0, pose)).map(|c| c.1).max().unwrap_or(0);
        k as f64 > max as f64 * NULL_MARGIN
    }
}

/// `ln P(X >= k)` for `X ~ Binomial(n, p)`.
pub fn ln_binomial_tail(n: usize, k: usize, p: f64) -> f64 {
    if k == 0 {
        return 0.0;
    }
    if k > n {
        return f64::NEG_INFINITY;
    }
    let (lp, lq) = (p.ln(), (1.0 - p).ln());
    // ln pmf(k), then the recursion pmf(x + 1) = pmf(x) * (n - x) / (x + 1) * p / q.
    let ln_choose: f64 = (0..k).map(|i| ((n - i) as f64 / (i + 1) as f64).ln()).sum();
    let mut l = ln_choose + k as f64 * lp + (n - k) as f64 * lq;
    let mut acc = l;
    for x in k..n {
        l += ((n - x) as f64 / (x + 1) as f64).ln() + lp - lq;
        let (hi, lo) = if acc > l { (acc, l) } else { (l, acc) };
        acc = hi + (lo - hi).exp().ln_1p();
    }
    acc.min(0.0)
}

/// `min(1, hypotheses * P(X >= k - given))`, `X ~ B(n - given, p0)`; see the module docs.
pub fn false_alarm(n: usize, k: usize, given: usize, p0: f64, hypotheses: usize) -> f64 {
    false_alarm_with(n, k, given, p0, hypotheses, None)
}

/// [`false_alarm`] with the per-pose tail joined to the log p-value of independent evidence
/// (the stem radii, `super::radius`) by Fisher's method.
pub fn false_alarm_with(n: usize, k: usize, given: usize, p0: f64, hypotheses: usize, ln_other: Option<f64>) -> f64 {
    let g = given.min(k);
    let tail = ln_binomial_tail(n.saturating_sub(g), k - g, p0);
    let tail = ln_other.map_or(tail, |o| super::radius::ln_fisher2(tail, o));
    (tail + (hypotheses.max(1) as f64).ln()).exp().min(1.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_copy_turned_about_the_inliers_keeps_their_centroid_in_place() {
        let stems = [[3.0, 1.0], [5.0, -2.0], [20.0, 4.0]];
        let h = Hypothesis { pose: Pose2::new(100.0, 50.0, 0.4), inliers: vec![[0, 7], [1, 9]], rmse_m: 0.1 };
        let c = inlier_centroid(&stems, &h);
        let mid = h.pose.apply([4.0, -0.5]);
        assert!((c[0] - mid[0]).abs() < 1e-12 && (c[1] - mid[1]).abs() < 1e-12);
        let t = turned_about(&h.pose, c, 1.2);
        // The scan point at the centroid lands on the same world point; the heading turns.
        let back = t.apply([4.0, -0.5]);
        assert!((back[0] - c[0]).abs() < 1e-9 && (back[1] - c[1]).abs() < 1e-9);
        assert!((t.theta - h.pose.theta - 1.2).abs() < 1e-12);
    }

    #[test]
    fn the_null_of_every_place_ignores_copies_of_the_hypothesis_itself() {
        let mut c = NullCache::new(false);
        let here = Pose2::new(10.0, 10.0, 0.3);
        c.copies = vec![(Pose2::new(10.5, 10.0, 0.31), 40), (Pose2::new(200.0, 50.0, 2.0), 12)];
        // The 40-inlier copy is the hypothesis (0.5 m, 0.6 deg away): only the 12 counts.
        assert!(c.beaten_everywhere_by(&here, 19));
        assert!(!c.beaten_everywhere_by(&here, 18));
        // Elsewhere the 40-inlier copy is chance and must be beaten by the margin.
        let there = Pose2::new(-50.0, 0.0, 0.3);
        assert!(!c.beaten_everywhere_by(&there, 59) && c.beaten_everywhere_by(&there, 61));
    }

    #[test]
    fn binomial_tail_matches_direct_sum() {
        let (n, p) = (20usize, 0.15f64);
        for k in [0usize, 1, 5, 12, 20] {
            let mut direct = 0.0;
            for x in k..=n {
                let c: f64 = (0..x).map(|i| (n - i) as f64 / (i + 1) as f64).product();
                direct += c * p.powi(x as i32) * (1.0 - p).powi((n - x) as i32);
            }
            let got = ln_binomial_tail(n, k, p).exp();
            assert!((got - direct).abs() < 1e-12 * direct.max(1e-300) + 1e-15, "{k}: {got} {direct}");
        }
        assert_eq!(ln_binomial_tail(3, 4, 0.5), f64::NEG_INFINITY);
    }

    #[test]
    fn false_alarm_grows_with_hypotheses_and_falls_with_inliers() {
        let a = false_alarm(20, 10, 2, 0.1, 100);
        let b = false_alarm(20, 10, 2, 0.1, 10_000);
        let c = false_alarm(20, 15, 2, 0.1, 100);
        assert!(b > a && c < a && b <= 1.0);
    }

    #[test]
    fn reselect_ranks_by_every_stem() {
        // A 6 m grid of trees; the robot at the origin sees them within 20 m. Shifted by one
        // grid step, the stems near the robot fit as well; the far ones (outside the grid's
        // last row) do not.
        let trees: Vec<[f64; 2]> =
            (-4..=3).flat_map(|i| (-4..=4).map(move |j| [i as f64 * 6.0, j as f64 * 6.0])).collect();
        let idx = TreeIndex::new(trees.clone());
        let stems: Vec<[f64; 2]> = trees.iter().copied().filter(|t| t[0].hypot(t[1]) <= 20.0).collect();
        let truth = Pose2::new(0.0, 0.0, 0.0);
        let shifted = Pose2::new(6.0, 0.0, 0.0);
        let h = |pose| Hypothesis { pose, inliers: vec![], rmse_m: 0.0 };
        let sel = Selection { best: Some(h(shifted)), runner_up: Some(h(truth)), refined: 2 };
        let again = reselect(&idx, &stems, &sel, 1.0, |_| true);
        let (best, runner) = (again.best.unwrap(), again.runner_up.unwrap());
        assert!(best.pose.distance(&truth) < 1e-6, "{:?}", best.pose);
        assert_eq!(best.inliers.len(), stems.len());
        assert!(runner.inliers.len() < stems.len() && runner.pose.distance(&shifted) < 1e-6);
        let boxed = reselect(&idx, &stems, &sel, 1.0, |p| p.e > 3.0);
        assert!(boxed.best.unwrap().pose.distance(&shifted) < 1e-6 && boxed.runner_up.is_none());
    }

    #[test]
    fn refine_keeps_one_stem_per_tree() {
        let idx = TreeIndex::new(vec![[0.0, 0.0], [10.0, 0.0], [0.0, 10.0]]);
        let stems = [[0.0, 0.0], [0.2, 0.0], [10.0, 0.0], [0.0, 10.0]];
        let h = refine(&idx, &stems, Pose2::new(0.0, 0.0, 0.0), 1.0);
        assert_eq!(h.inliers, vec![[0, 0], [2, 1], [3, 2]]);
        assert!(h.rmse_m < 1e-9);
    }
}

/// Two hypotheses closer than this (metres) are the same solution.
pub const SAME_SOLUTION_M: f64 = 3.0;
/// ... or closer than this in heading (degrees) together with the distance test.
pub const SAME_SOLUTION_DEG: f64 = 10.0;

/// The best and the best *different* refined hypotheses.
#[derive(Debug, Clone, Default)]
pub struct Selection {
    /// The winner.
    pub best: Option<Hypothesis>,
    /// The best hypothesis that is a different solution (for `runner_up_ratio`).
    pub runner_up: Option<Hypothesis>,
    /// Number of candidates refined.
    pub refined: usize,
}

fn same_solution(a: &Pose2, b: &Pose2) -> bool {
    a.distance(b) < SAME_SOLUTION_M && a.heading_diff(b).to_degrees() < SAME_SOLUTION_DEG
}

/// Refines candidates in order of falling score, skipping those that repeat a solution
/// already refined, at most `max_refine`; `accept` filters refined poses (e.g. the box).
pub fn select_best(
    index: &TreeIndex,
    stems: &[[f64; 2]],
    mut candidates: Vec<(usize, Pose2)>,
    gate: f64,
    max_refine: usize,
    accept: impl Fn(&Pose2) -> bool,
) -> Selection {
    candidates.sort_by_key(|c| std::cmp::Reverse(c.0));
    let mut done: Vec<Hypothesis> = Vec::new();
    let mut starts: Vec<Pose2> = Vec::new();
    for (_, pose) in candidates {
        if done.len() >= max_refine {
            break;
        }
        if starts.iter().any(|s| same_solution(s, &pose)) {
            continue;
        }
        starts.push(pose);
        let h = refine(index, stems, pose, gate);
        if accept(&h.pose) && !done.iter().any(|d| same_solution(&d.pose, &h.pose)) {
            done.push(h);
        }
    }
    let refined = starts.len();
    done.sort_by(|a, b| {
        if a.better_than(b) {
            std::cmp::Ordering::Less
        } else if b.better_than(a) {
            std::cmp::Ordering::Greater
        } else {
            std::cmp::Ordering::Equal
        }
    });
    let mut it = done.into_iter();
    Selection { best: it.next(), runner_up: it.next(), refined }
}

/// The winner and the runner-up of `sel` (found on a subset of the stems) refined again on
/// every stem of `stems`, re-ranked; two that meet are one solution. `accept` filters as in
/// [`select_best`].
pub fn reselect(
    index: &TreeIndex,
    stems: &[[f64; 2]],
    sel: &Selection,
    gate: f64,
    accept: impl Fn(&Pose2) -> bool,
) -> Selection {
    let mut done: Vec<Hypothesis> = Vec::new();
    for h in sel.best.iter().chain(sel.runner_up.iter()) {
        let r = refine(index, stems, h.pose, gate);
        if accept(&r.pose) && !done.iter().any(|d| same_solution(&d.pose, &r.pose)) {
            done.push(r);
        }
    }
    if done.len() == 2 && done[1].better_than(&done[0]) {
        done.swap(0, 1);
    }
    let mut it = done.into_iter();
    Selection { best: it.next(), runner_up: it.next(), refined: sel.refined }
}
