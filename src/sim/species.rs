//! Species and the crown model (the thesis's crown height, radius, curvature and base height).
//!
//! 1. A species gives the stem-diameter distribution and the allometry: height from DBH
//!    (Chapman-Richards), crown radius from DBH, crown length ratio, crown curvature.
//! 2. A crown is a solid of revolution about a vertical axis, the generalised ellipsoid of
//!    Pollock (1996) used by the thesis:
//!    - **conifer**: `((h - base) / L)^n + (r / R)^n = 1` for `h` in `[base, top]`, widest
//!      at the base; `n = 1` is a cone, `n = 2` an ellipsoid half ("ellipsoid-to-cone");
//!    - **deciduous**: the same about the crown's mid-height, `n` 2..3: a broad, flat-sided
//!      crown.
//! 3. [`Crown::top_at`] is the crown's upper surface at a horizontal distance from its axis
//!    (for the canopy height model and the orthophoto), [`Crown::radius_at`] its horizontal
//!    section at a height (for the ray caster).

use rand::Rng;
use rand_distr::{Distribution, LogNormal};
use serde::{Deserialize, Serialize};

/// Breast height, metres.
pub const BREAST_HEIGHT_M: f64 = 1.3;
/// Smallest and largest DBH drawn, metres.
const DBH_RANGE_M: (f64, f64) = (0.08, 0.9);
/// Steepest crown surface slope used for shading (avoids the infinite slope at the rim).
const MAX_SLOPE: f64 = 8.0;

/// The two crown families.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CrownKind {
    /// Ellipsoid-to-cone crown, widest at its base (pines, spruces).
    Conifer,
    /// Broad crown, widest at mid-height (oaks, maples).
    Deciduous,
}

/// A crown: vertical axis, base and top heights above ground, radius and curvature.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Crown {
    /// Crown family (profile shape).
    pub kind: CrownKind,
    /// Largest horizontal radius, metres.
    pub radius_m: f64,
    /// Height of the crown base above the ground at the stem, metres.
    pub base_m: f64,
    /// Height of the crown top (the tree height), metres.
    pub top_m: f64,
    /// Generalised-ellipsoid exponent `n` (1 cone .. 2 ellipsoid .. 3 boxy).
    pub curvature: f64,
}

impl Crown {
    /// Crown length (top - base), metres.
    pub fn length_m(&self) -> f64 {
        self.top_m - self.base_m
    }
    /// Height of the widest section and the half-length of the profile.
    fn centre_and_half(&self) -> (f64, f64) {
        match self.kind {
            CrownKind::Conifer => (self.base_m, self.length_m()),
            CrownKind::Deciduous => (0.5 * (self.base_m + self.top_m), 0.5 * self.length_m()),
        }
    }
    /// Horizontal radius of the crown at height `h` above ground (0 outside the crown).
    #[inline]
    pub fn radius_at(&self, h: f64) -> f64 {
        if h <= self.base_m || h >= self.top_m {
            return 0.0;
        }
        let (c, a) = self.centre_and_half();
        let u = ((h - c).abs() / a).min(1.0);
        self.radius_m * (1.0 - u.powf(self.curvature)).max(0.0).powf(1.0 / self.curvature)
    }
    /// Height of the upper crown surface at horizontal distance `r` from the axis, and its
    /// slope `dh/dr` (negative); `None` outside the crown's footprint.
    #[inline]
    pub fn top_at(&self, r: f64) -> Option<(f64, f64)> {
        if r >= self.radius_m {
            return None;
        }
        let (c, a) = self.centre_and_half();
        let n = self.curvature;
        let u = r / self.radius_m;
        let w = (1.0 - u.powf(n)).max(1e-12);
        let h = c + a * w.powf(1.0 / n);
        let slope = -a / self.radius_m * u.powf(n - 1.0) * w.powf(1.0 / n - 1.0);
        Some((h, slope.max(-MAX_SLOPE)))
    }
}

/// One species: stem size distribution and allometry.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Species {
    /// Species name (written to the truth table).
    pub name: String,
    /// Crown family (default conifer).
    pub kind: CrownKind,
    /// Median DBH, metres (log-normal).
    pub dbh_median_m: f64,
    /// Log-normal sigma of DBH.
    pub dbh_sigma_log: f64,
    /// Asymptotic height, metres (Chapman-Richards).
    pub height_max_m: f64,
    /// Chapman-Richards rate per metre of DBH.
    pub height_rate: f64,
    /// Crown radius intercept, metres.
    pub crown_radius_a_m: f64,
    /// Crown radius per metre of DBH.
    pub crown_radius_b: f64,
    /// Mean crown length / tree height.
    pub crown_ratio: f64,
    /// Range of the crown curvature exponent.
    pub curvature_range: [f64; 2],
    /// Relative noise (1 sigma) on height and crown radius.
    pub allometry_noise: f64,
}

impl Default for Species {
    fn default() -> Self {
        Species::pine()
    }
}

impl Species {
    /// A pine-like conifer (about 19 m at 0.28 m DBH, crown radius ~2 m).
    pub fn pine() -> Species {
        Species {
            name: "pine".into(),
            kind: CrownKind::Conifer,
            dbh_median_m: 0.28,
            dbh_sigma_log: 0.35,
            height_max_m: 30.0,
            height_rate: 4.0,
            crown_radius_a_m: 0.6,
            crown_radius_b: 5.0,
            crown_ratio: 0.45,
            curvature_range: [1.0, 2.0],
            allometry_noise: 0.1,
        }
    }
    /// A broad-crowned deciduous tree (about 16 m at 0.28 m DBH, crown radius ~3 m).
    pub fn oak() -> Species {
        Species {
            name: "oak".into(),
            kind: CrownKind::Deciduous,
            dbh_median_m: 0.28,
            dbh_sigma_log: 0.35,
            height_max_m: 24.0,
            height_rate: 4.0,
            crown_radius_a_m: 0.8,
            crown_radius_b: 8.0,
            crown_ratio: 0.55,
            curvature_range: [1.8, 3.0],
            allometry_noise: 0.1,
        }
    }
    /// Draws a DBH (metres) from the species distribution.
    pub fn draw_dbh(&self, rng: &mut impl Rng) -> f64 {
        let median = self.dbh_median_m.max(1e-3);
        let d = LogNormal::new(median.ln(), self.dbh_sigma_log.max(1e-6)).map(|ln| ln.sample(rng)).unwrap_or(median);
        d.clamp(DBH_RANGE_M.0, DBH_RANGE_M.1)
    }
    /// Draws the crown of a tree of DBH `dbh_m` (height included).
    pub fn draw_crown(&self, rng: &mut impl Rng, dbh_m: f64) -> Crown {
        let noise = |rng: &mut dyn rand::RngCore| {
            (1.0 + self.allometry_noise
                * <rand_distr::StandardNormal as Distribution<f64>>::sample(&rand_distr::StandardNormal, rng))
            .clamp(0.6, 1.4)
        };
        let rel = (1.0 - (-self.height_rate * dbh_m).exp()).powf(1.2);
        let height = (BREAST_HEIGHT_M + (self.height_max_m - BREAST_HEIGHT_M) * rel) * noise(rng);
        let height = height.max(BREAST_HEIGHT_M + 2.0);
        let radius = ((self.crown_radius_a_m + self.crown_radius_b * dbh_m) * noise(rng)).max(0.5);
        let ratio = (self.crown_ratio * noise(rng)).clamp(0.15, 0.85);
        let [c0, c1] = self.curvature_range;
        let curvature = if c1 > c0 { rng.gen_range(c0..c1) } else { c0 }.max(0.5);
        Crown { kind: self.kind, radius_m: radius, base_m: height * (1.0 - ratio), top_m: height, curvature }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn crown(kind: CrownKind, n: f64) -> Crown {
        Crown { kind, radius_m: 2.0, base_m: 10.0, top_m: 20.0, curvature: n }
    }

    #[test]
    fn cone_profile_is_linear() {
        let c = crown(CrownKind::Conifer, 1.0);
        assert!((c.radius_at(15.0) - 1.0).abs() < 1e-9);
        let (h, s) = c.top_at(1.0).unwrap();
        assert!((h - 15.0).abs() < 1e-9 && (s + 5.0).abs() < 1e-9);
        assert!(c.top_at(2.0).is_none());
        assert_eq!(c.radius_at(9.0), 0.0);
    }

    #[test]
    fn deciduous_is_widest_at_mid_height() {
        let c = crown(CrownKind::Deciduous, 2.0);
        assert!((c.radius_at(15.0) - 2.0).abs() < 1e-9);
        assert!(c.radius_at(12.0) < 2.0 && c.radius_at(18.0) < 2.0);
        assert!((c.top_at(0.0).unwrap().0 - 20.0).abs() < 1e-9);
    }
}
