//! The final fit of a consensus pose, robust to chance pairs inside the gate.
//!
//! The pairs within the gate are a mixture: true pairs, whose residuals are 2D Gaussian with
//! an unknown per-axis sigma, and chance pairs (a false stem or a wrong tree that happens to
//! lie within the gate), spread uniformly over the gate disk. In plain least squares a chance
//! pair at 0.9 m pulls as hard as three true pairs at 0.3 m. [`polish`] runs EM on that
//! mixture instead:
//!
//! 1. E step: each pair's weight is its posterior probability of being true,
//!    `f N(d; sigma) / (f N(d; sigma) + (1 - f) / (pi gate^2))`.
//! 2. M step: the weighted rigid fit ([`rigid_fit_weighted`]), then the true fraction `f`
//!    from the mean weight. Sigma stays the robust estimate of the start (from the median
//!    residual): re-estimated by EM it shrinks onto the closest pairs, and on the 300 m test
//!    world the fixes came out 3 % worse than with it fixed.
//!
//! The pairs stay those of the consensus solution: the pose moves by a fraction of the gate,
//! and the count of inliers, the acceptance test and the covariance keep their meaning. On the
//! 300 m test world (0.3 m map noise, 1 m gate) the consensus RMSE went from 1.35x to 1.18x
//! the averaging bound; least squares on the true pairs alone would be 1.08x.

use super::geom::{rigid_fit_weighted, Pose2};

/// Smallest per-axis sigma of the true pairs, metres (keeps the weights finite on exact data).
const MIN_SIGMA_M: f64 = 0.01;
/// The true fraction stays in this range (at least half of a consensus solution is true).
const FRACTION_RANGE: (f64, f64) = (0.5, 0.999);
/// The true fraction EM starts from (a start at 1 would be a fixed point of EM).
const START_FRACTION: f64 = 0.8;
/// Stop when the pose moves less than this between rounds, metres.
const CONVERGED_M: f64 = 1e-6;

/// Squared distances of the moved `src` to `dst`.
fn squared_residuals(pose: &Pose2, src: &[[f64; 2]], dst: &[[f64; 2]]) -> Vec<f64> {
    src.iter()
        .zip(dst)
        .map(|(s, d)| {
            let w = pose.apply(*s);
            (w[0] - d[0]).powi(2) + (w[1] - d[1]).powi(2)
        })
        .collect()
}

/// Step 1 of the module docs: the weights for residuals `d2` at `sigma2` and fraction `f`.
fn weights(d2: &[f64], sigma2: f64, f: f64, gate: f64) -> Vec<f64> {
    let chance = (1.0 - f) / (std::f64::consts::PI * gate * gate);
    d2.iter()
        .map(|&d| {
            let g = f * (-d / (2.0 * sigma2)).exp() / (std::f64::consts::TAU * sigma2);
            g / (g + chance)
        })
        .collect()
}

/// Step 2's true fraction: the mean weight.
fn true_fraction(w: &[f64]) -> f64 {
    (w.iter().sum::<f64>() / w.len().max(1) as f64).clamp(FRACTION_RANGE.0, FRACTION_RANGE.1)
}

/// Per-axis sigma^2 of the true pairs from the median squared residual of the start (for a
/// 2D Gaussian, `median d^2 = 2 ln 2 sigma^2`), which the few chance pairs barely move.
fn robust_sigma2(d2: &[f64]) -> f64 {
    let mut v = d2.to_vec();
    v.sort_by(f64::total_cmp);
    (v[v.len() / 2] / (2.0 * std::f64::consts::LN_2)).max(MIN_SIGMA_M * MIN_SIGMA_M)
}

/// The EM fit of the module docs from `start` on the pairs `src -> dst` within `gate`, at most
/// `rounds` rounds; `start` itself for `rounds == 0` or fewer than 3 pairs.
pub fn polish(start: &Pose2, src: &[[f64; 2]], dst: &[[f64; 2]], gate: f64, rounds: usize) -> Pose2 {
    if src.len() < 3 || rounds == 0 {
        return *start;
    }
    let mut pose = *start;
    let s2 = robust_sigma2(&squared_residuals(&pose, src, dst));
    let mut f = START_FRACTION;
    for _ in 0..rounds {
        let d2 = squared_residuals(&pose, src, dst);
        let w = weights(&d2, s2, f, gate);
        let Some(next) = rigid_fit_weighted(src, dst, &w) else {
            break;
        };
        let moved = next.distance(&pose);
        pose = next;
        f = true_fraction(&w);
        if moved < CONVERGED_M {
            break;
        }
    }
    pose
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, Normal};

    /// Pairs of `truth` with Gaussian noise `sigma`, plus `chance` pairs whose tree is off by
    /// `gate * u` in a random direction (`u` uniform over the disk), or along +x at the gate
    /// when `biased`.
    fn pairs(truth: &Pose2, n: usize, sigma: f64, chance: usize, gate: f64, seed: u64, biased: bool) -> Pairs {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let noise = Normal::new(0.0, sigma).unwrap();
        let (mut src, mut dst) = (Vec::new(), Vec::new());
        for k in 0..n + chance {
            let s = [rng.gen_range(-15.0..15.0), rng.gen_range(-15.0..15.0)];
            let w = truth.apply(s);
            let (a, r) = (rng.gen_range(0.0..std::f64::consts::TAU), gate * rng.gen::<f64>().sqrt());
            let off = match (k < n, biased) {
                (true, _) => [noise.sample(&mut rng), noise.sample(&mut rng)],
                (false, false) => [r * a.cos(), r * a.sin()],
                (false, true) => [gate, 0.0],
            };
            src.push(s);
            dst.push([w[0] + off[0], w[1] + off[1]]);
        }
        (src, dst)
    }

    type Pairs = (Vec<[f64; 2]>, Vec<[f64; 2]>);

    /// Mean squared position error over 200 seeds: (least squares, polished).
    fn errors(biased: bool) -> (f64, f64) {
        let truth = Pose2::new(300.0, 200.0, -1.1);
        let (mut ls, mut em) = (0.0, 0.0);
        for seed in 0..200 {
            let (src, dst) = pairs(&truth, 12, 0.3, 3, 1.0, seed, biased);
            let plain = crate::matching::geom::rigid_fit(&src, &dst).unwrap();
            ls += plain.distance(&truth).powi(2) / 200.0;
            em += polish(&plain, &src, &dst, 1.0, 10).distance(&truth).powi(2) / 200.0;
        }
        (ls, em)
    }

    #[test]
    fn exact_pairs_stay_exact() {
        let truth = Pose2::new(500_000.0, 4_000_000.0, 0.7);
        let (src, dst) = pairs(&truth, 12, 0.0, 0, 1.0, 1, false);
        let p = polish(&Pose2::new(500_000.2, 4_000_000.1, 0.71), &src, &dst, 1.0, 20);
        assert!(p.distance(&truth) < 1e-6 && p.heading_diff(&truth) < 1e-9, "{p:?}");
    }

    #[test]
    fn one_sided_chance_pairs_pull_far_less_than_in_least_squares() {
        // Chance pairs spread evenly around the truth only add variance, and little (3 at
        // 0.25 m^2 per axis vs 12 at 0.09): least squares is near the fit on the true pairs
        // alone, and down-weighting true pairs in their tails costs a little (measured +20 %).
        let (ls, em) = errors(false);
        assert!(em < 1.3 * ls, "uniform: polished {em} vs least squares {ls}");
        // Chance pairs on one side at the gate bias least squares by 3 * 1.0 / 15 = 0.2 m;
        // polishing takes off about a fifth of the squared error (measured 0.040 vs 0.051).
        let (ls, em) = errors(true);
        assert!(em < 0.85 * ls, "biased: polished {em} vs least squares {ls}");
    }

    #[test]
    fn no_rounds_or_too_few_pairs_return_the_start() {
        let truth = Pose2::new(1.0, 2.0, 0.3);
        let (src, dst) = pairs(&truth, 12, 0.3, 2, 1.0, 3, false);
        let start = Pose2::new(1.1, 2.0, 0.3);
        assert_eq!(polish(&start, &src, &dst, 1.0, 0), start);
        assert_eq!(polish(&start, &src[..2], &dst[..2], 1.0, 10), start);
    }
}
