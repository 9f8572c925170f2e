//! Stem radius as evidence: do the matched stems and trees have the same girth?
//!
//! When both the scan's stems and the map's trees carry a stem radius (a LiDAR circle fit on
//! one side; a tree inventory's DBH or the radii of a mapping run on the other), a true pose
//! pairs stems with trees of about their girth, while a chance pose pairs them with any tree.
//! A pair *agrees* when the larger radius is at most [`RadiusParams::max_ratio`] times the
//! smaller. For a hypothesis with `m` pairs that both carry a radius, `c` of them agreeing:
//!
//! - Under chance, stem `j` lands on a tree drawn from the map, so it agrees with probability
//!   `q_j`, the fraction of the map's trees whose radius agrees with the stem's (the map's
//!   radii sorted once; two binary searches per stem). `P(C >= c)` is the binomial tail at
//!   the mean `q` of the paired stems.
//! - The position test's per-pose tail `P(K >= k)` and this tail are independent under chance
//!   (where a stem lands says nothing of the girth of the tree there), and are joined by
//!   Fisher's method for two p-values, `t (1 - ln t)` with `t` their product. The joined value
//!   is a p-value under chance whatever the radii are worth: radii that do not discriminate
//!   (noisy fits) cost the test a factor `1 - ln t` (about 20-50 for the tails a fix has);
//!   radii that do repay it many times over, and a chance pose whose girths do not agree
//!   loses that factor.
//!
//! Assumed: the map's trees have no spatial pattern of girth at the scale of the error of a
//! wrong pose (a wrong pose's trees are a sample of the map's). With fewer than
//! [`RadiusParams::min_pairs`] pairs carrying radii, or a map with fewer than
//! [`MIN_MAP_RADII`] radii, the evidence is not used and the position test stands alone.

use serde::{Deserialize, Serialize};

use super::verify::ln_binomial_tail;

/// A map with fewer trees carrying a radius gives no distribution to compare with.
pub const MIN_MAP_RADII: usize = 20;

/// How stem radii enter the test.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RadiusParams {
    /// Use the radii when both sides carry them (default true).
    pub enabled: bool,
    /// A stem and a tree agree when the larger radius is at most this times the smaller
    /// (default 1.5, unitless). On Wild-Places V-04 (the mean radii of the first half's
    /// detections against a later pass's), 66 % of true pairs agree at 1.5 and 34 % of chance
    /// pairs.
    pub max_ratio: f64,
    /// Fewest pairs carrying radii for the evidence to count (default 5).
    pub min_pairs: usize,
}

impl Default for RadiusParams {
    fn default() -> Self {
        RadiusParams { enabled: true, max_ratio: 1.5, min_pairs: 5 }
    }
}

/// The map's radii, for the chance an arbitrary tree agrees with a stem.
#[derive(Debug, Clone)]
pub struct MapRadii {
    /// `ln r` of each tree (internal index), `None` when unknown.
    by_tree: Vec<Option<f64>>,
    /// The known `ln r`, sorted.
    sorted: Vec<f64>,
    /// `ln max_ratio`.
    tolerance: f64,
    min_pairs: usize,
}

/// `ln r` of a usable radius (finite, > 0).
pub fn ln_radius(r: Option<f64>) -> Option<f64> {
    r.filter(|r| r.is_finite() && *r > 0.0).map(f64::ln)
}

impl MapRadii {
    /// The radii of the trees (internal order); `None` when the evidence cannot be used (off,
    /// or fewer than [`MIN_MAP_RADII`] trees carry one).
    pub fn new(radii: impl IntoIterator<Item = Option<f64>>, p: &RadiusParams) -> Option<MapRadii> {
        let by_tree: Vec<Option<f64>> = radii.into_iter().map(ln_radius).collect();
        let mut sorted: Vec<f64> = by_tree.iter().flatten().copied().collect();
        if !p.enabled || sorted.len() < MIN_MAP_RADII || p.max_ratio.is_nan() || p.max_ratio <= 1.0 {
            return None;
        }
        sorted.sort_by(f64::total_cmp);
        Some(MapRadii { by_tree, sorted, tolerance: p.max_ratio.ln(), min_pairs: p.min_pairs })
    }

    /// The fraction of the map's radii that agree with `ln_r`.
    fn chance_agree(&self, ln_r: f64) -> f64 {
        let lo = self.sorted.partition_point(|x| *x < ln_r - self.tolerance);
        let hi = self.sorted.partition_point(|x| *x <= ln_r + self.tolerance);
        (hi - lo) as f64 / self.sorted.len() as f64
    }

    /// `(m, c, ln P(C >= c))` of `pairs` ([stem, tree]) under chance, `ln_stem` the stems'
    /// `ln r`; `None` with fewer than `min_pairs` pairs carrying radii.
    pub fn evidence(&self, ln_stem: &[Option<f64>], pairs: &[[usize; 2]]) -> Option<(usize, usize, f64)> {
        let (mut m, mut c, mut q) = (0usize, 0usize, 0.0);
        for &[s, t] in pairs {
            let (Some(a), Some(b)) = (ln_stem.get(s).copied().flatten(), self.by_tree.get(t).copied().flatten()) else {
                continue;
            };
            m += 1;
            c += usize::from((a - b).abs() <= self.tolerance);
            q += self.chance_agree(a);
        }
        if m < self.min_pairs.max(1) {
            return None;
        }
        let q = (q / m as f64).clamp(1e-6, 1.0 - 1e-9);
        Some((m, c, ln_binomial_tail(m, c, q)))
    }
}

/// Fisher's combination of two independent p-values given as logs: `ln (t (1 - ln t))`,
/// `t = a b`.
pub fn ln_fisher2(ln_a: f64, ln_b: f64) -> f64 {
    let t = ln_a + ln_b;
    (t + (1.0 - t).ln()).min(0.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn radii() -> MapRadii {
        let r = (0..100).map(|i| Some(0.05 + 0.005 * i as f64));
        MapRadii::new(r, &RadiusParams::default()).expect("enough radii")
    }

    #[test]
    fn agreeing_girths_are_evidence_and_chance_girths_are_not() {
        let m = radii();
        let pairs: Vec<[usize; 2]> = (0..20).map(|i| [i, i * 5]).collect();
        // Each stem has its tree's radius: all agree.
        let same: Vec<Option<f64>> = (0..20).map(|i| Some((0.05 + 0.005 * (i * 5) as f64).ln())).collect();
        let (mm, c, ln_p) = m.evidence(&same, &pairs).expect("20 pairs");
        assert_eq!((mm, c), (20, 20));
        assert!(ln_p < (1e-4f64).ln(), "ln p {ln_p}");
        // Stems far thinner than every tree: none agree, no evidence of a true pose.
        let thin: Vec<Option<f64>> = (0..20).map(|_| Some((0.001f64).ln())).collect();
        let (_, c, ln_p) = m.evidence(&thin, &pairs).expect("20 pairs");
        assert_eq!(c, 0);
        assert_eq!(ln_p, 0.0);
    }

    #[test]
    fn too_few_radii_give_no_evidence() {
        let m = radii();
        let ln: Vec<Option<f64>> = vec![Some(0.1f64.ln()), None, None, None, None, None];
        let pairs: Vec<[usize; 2]> = (0..6).map(|i| [i, i]).collect();
        assert!(m.evidence(&ln, &pairs).is_none());
        assert!(MapRadii::new((0..10).map(|_| Some(0.1)), &RadiusParams::default()).is_none());
        assert!(MapRadii::new((0..100).map(|_| Some(0.1)), &RadiusParams { enabled: false, ..Default::default() })
            .is_none());
    }

    #[test]
    fn fisher_of_two_is_a_p_value() {
        // P(a b <= t) = t (1 - ln t) for independent uniforms: check by counting on a grid.
        let n = 400;
        let t: f64 = 0.01;
        let below = (0..n)
            .flat_map(|i| (0..n).map(move |j| ((i as f64 + 0.5) / n as f64) * ((j as f64 + 0.5) / n as f64)))
            .filter(|x| *x <= t)
            .count();
        let frac = below as f64 / (n * n) as f64;
        let joined = ln_fisher2(t.ln(), 0.0).exp();
        assert!((frac - joined).abs() < 0.002, "grid {frac}, formula {joined}");
        assert_eq!(ln_fisher2(0.0, 0.0), 0.0);
    }
}
