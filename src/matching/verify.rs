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
//!    hypotheses tried (a Bonferroni bound) — the star trackers' acceptance test. Global mode
//!    multiplies the hypotheses by [`REFINE_FREEDOM`]: a refined pose has been moved to
//!    collect inliers, so its tail is optimistic by about that factor.

use super::geom::{rigid_fit, Pose2};
use super::kd::TreeIndex;

/// Coarse refinement passes before the final pass at the gate: (multiple of the gate, at
/// most this many metres above the gate).
pub const GATE_SCHEDULE: [(f64, f64); 2] = [(2.5, 1.5), (1.5, 0.75)];
/// Distinguishable poses a refinement from one hypothesis can settle on, a factor on the
/// multiplicity of the global test. Measured on the 1 km2 bench world (350 trees/ha, 0.3 m
/// map noise, 15 m scans, 67 000 refined wrong hypotheses): the binomial tail of a refined
/// wrong pose fell below x about 7-10 times as often as x, for x from 1e-2 to 1e-5; 30 covers
/// that with a margin.
pub const REFINE_FREEDOM: usize = 30;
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
    let g = given.min(k);
    let ln = ln_binomial_tail(n.saturating_sub(g), k - g, p0) + (hypotheses.max(1) as f64).ln();
    ln.exp().min(1.0)
}

#[cfg(test)]
mod tests {
    use super::*;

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
