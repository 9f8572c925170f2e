//! Odometry for a run: the motion between consecutive frames, given or derived from the true
//! trajectory with a seeded drift model (for evaluation).
//!
//! Drift model ([`DriftParams`]), per step of true motion `(dx, dy, dheading)` over a distance
//! `d`:
//! - translation: `(dx, dy) * (1 + scale)` plus white noise of `noise_frac * d` per axis; `scale`
//!   is drawn once per run, `+-drift_frac` (sign from the seed): a wheel-radius or IMU-scale
//!   error, the part of odometry error that grows with distance;
//! - heading: `dheading + bias * d` plus white noise of `heading_noise_deg_per_m * d`; `bias`
//!   is drawn once per run, `+-heading_drift_deg_per_m` (a gyro bias).

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::matching::geom::{wrap_angle, Pose2};
use crate::tracking::Odometry;

/// The drift model of the module docs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DriftParams {
    /// Scale error of the translation, fraction of distance (default 0.02 = 2 %).
    pub drift_frac: f64,
    /// White translation noise per axis, fraction of the step's distance (default 0.01).
    pub noise_frac: f64,
    /// Heading bias, degrees per metre travelled (default 0.05).
    pub heading_drift_deg_per_m: f64,
    /// White heading noise, degrees per metre of the step (default 0.05).
    pub heading_noise_deg_per_m: f64,
    /// Seed of the drift's draws (default 1).
    pub seed: u64,
}

impl Default for DriftParams {
    fn default() -> Self {
        DriftParams {
            drift_frac: 0.02,
            noise_frac: 0.01,
            heading_drift_deg_per_m: 0.05,
            heading_noise_deg_per_m: 0.05,
            seed: 1,
        }
    }
}

impl DriftParams {
    /// Checks ranges; the error names the field.
    pub fn validate(&self) -> Result<()> {
        let fields = [
            ("drift_frac", self.drift_frac),
            ("noise_frac", self.noise_frac),
            ("heading_drift_deg_per_m", self.heading_drift_deg_per_m),
            ("heading_noise_deg_per_m", self.heading_noise_deg_per_m),
        ];
        for (name, v) in fields {
            if !(v.is_finite() && v >= 0.0) {
                return Err(Error::param(None, format!("drift.{name} must be >= 0, got {v}")));
            }
        }
        Ok(())
    }
}

/// The true motion from `a` to `b` in `a`'s frame: (dx, dy, dheading radians).
pub fn relative(a: &Pose2, b: &Pose2) -> (f64, f64, f64) {
    let l = a.inverse_apply([b.e, b.n]);
    (l[0], l[1], wrap_angle(b.theta - a.theta))
}

/// Odometry of consecutive poses with the drift of `p` (module docs); row 0 is no motion.
pub fn drifted(truth: &[Pose2], times: &[f64], p: &DriftParams) -> Result<Vec<Odometry>> {
    p.validate()?;
    let mut rng = ChaCha8Rng::seed_from_u64(p.seed);
    let sign = |r: &mut ChaCha8Rng| if r.gen_bool(0.5) { 1.0 } else { -1.0 };
    let scale = sign(&mut rng) * p.drift_frac;
    let bias = sign(&mut rng) * p.heading_drift_deg_per_m;
    let unit = Normal::new(0.0, 1.0).expect("unit normal");
    let mut out = Vec::with_capacity(truth.len());
    for k in 0..truth.len() {
        let t = times.get(k).copied().unwrap_or(k as f64);
        if k == 0 {
            out.push(Odometry { t, dx: 0.0, dy: 0.0, dheading_deg: 0.0 });
            continue;
        }
        let (dx, dy, dh) = relative(&truth[k - 1], &truth[k]);
        let d = dx.hypot(dy);
        let mut n = || unit.sample(&mut rng);
        out.push(Odometry {
            t,
            dx: dx * (1.0 + scale) + p.noise_frac * d * n(),
            dy: dy * (1.0 + scale) + p.noise_frac * d * n(),
            dheading_deg: dh.to_degrees() + bias * d + p.heading_noise_deg_per_m * d * n(),
        });
    }
    Ok(out)
}

/// Dead reckoning: `start` moved by every odometry row after the first.
pub fn dead_reckon(start: Pose2, odom: &[Odometry]) -> Vec<Pose2> {
    let mut pose = start;
    let mut out = Vec::with_capacity(odom.len());
    for (k, o) in odom.iter().enumerate() {
        if k > 0 {
            let w = pose.apply([o.dx, o.dy]);
            pose = Pose2::new(w[0], w[1], pose.theta + o.dheading_deg.to_radians());
        }
        out.push(pose);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square_path() -> Vec<Pose2> {
        (0..200).map(|k| Pose2::new(k as f64, (k as f64 * 0.05).sin() * 5.0, (k as f64 * 0.01).sin())).collect()
    }

    #[test]
    fn no_drift_reckons_the_truth_and_drift_grows_with_distance() {
        let truth = square_path();
        let zero = DriftParams {
            drift_frac: 0.0,
            noise_frac: 0.0,
            heading_drift_deg_per_m: 0.0,
            heading_noise_deg_per_m: 0.0,
            seed: 3,
        };
        let exact = dead_reckon(truth[0], &drifted(&truth, &[], &zero).unwrap());
        assert!(exact.iter().zip(&truth).all(|(a, b)| a.distance(b) < 1e-9 && a.heading_diff(b) < 1e-9));
        let dr = dead_reckon(truth[0], &drifted(&truth, &[], &DriftParams::default()).unwrap());
        let err = |k: usize| dr[k].distance(&truth[k]);
        assert!(err(199) > err(20) && err(199) > 1.0, "{} {}", err(20), err(199));
        assert_eq!(
            drifted(&truth, &[], &DriftParams::default()).unwrap(),
            drifted(&truth, &[], &DriftParams::default()).unwrap()
        );
        assert!(drifted(&truth, &[], &DriftParams { drift_frac: -1.0, ..DriftParams::default() }).is_err());
    }
}
