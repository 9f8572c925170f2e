//! Odometry calibration from the fixes: the scale and the heading drift of the odometry,
//! estimated while the robot tracks, and taken out of every later odometry increment.
//!
//! Wheel odometry measures distance with a scale error (a worn tyre, a slipping track), and a
//! gyro's bias bends the heading a little with every metre. A submap built with such odometry is
//! stretched and bent: over a 25 m submap, 2 % of scale moves its oldest stems 0.5 m along the
//! track, and 0.05 deg/m of heading drift 0.27 m across it. The fixes see the stretch as a
//! bias along the track and the bend as a heading error.
//!
//! The calibration cuts the run into segments of at least [`CalibrationParams::segment_m`] of
//! odometry travel between two tracked fixes. In each segment it compares
//! - the straight distance between the two fixes `a` with the straight distance between the
//!   same two frames by the raw odometry `b` (scale `a / b`; a segment that turns back on
//!   itself, `b` under a quarter of the travel, is skipped);
//! - the heading change between the fixes with the raw odometry's (drift: the odometry's
//!   excess over the travel, degrees per metre).
//!
//! The estimates are the medians over the segments (one segment between two wrong fixes does
//! not move them). They apply once [`CalibrationParams::min_segments`] segments are in, clamped to
//! [`CalibrationParams::max_scale_error`] and [`CalibrationParams::max_heading_drift_deg_per_m`].
//! Segments are disjoint, so one fix's error enters two of them at most. A restart of the
//! filter (a kidnap, a global re-localization) ends the segment under way; the estimates stay:
//! they belong to the odometry, not to the place.

use std::collections::VecDeque;

use serde::{Deserialize, Serialize};

use super::submap::finite_or_zero;
use crate::error::{Error, Result};
use crate::matching::geom::Pose2;
use crate::tracking::Odometry;

/// Odometry-calibration parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CalibrationParams {
    /// Estimate and correct the odometry's scale and heading drift (default true).
    pub enabled: bool,
    /// Odometry travel between the two fixes of a segment, metres at least (default 40).
    pub segment_m: f64,
    /// Segments before the estimates apply (default 3).
    pub min_segments: usize,
    /// The scale's estimate is clamped to 1 +- this (default 0.1).
    pub max_scale_error: f64,
    /// The heading drift's estimate is clamped to +- this, degrees per metre (default 0.5).
    pub max_heading_drift_deg_per_m: f64,
}

impl Default for CalibrationParams {
    fn default() -> Self {
        CalibrationParams {
            enabled: true,
            segment_m: 40.0,
            min_segments: 3,
            max_scale_error: 0.1,
            max_heading_drift_deg_per_m: 0.5,
        }
    }
}

impl CalibrationParams {
    /// Checks ranges; the error names the field.
    pub fn validate(&self) -> Result<()> {
        for (name, v) in [
            ("segment_m", self.segment_m),
            ("max_scale_error", self.max_scale_error),
            ("max_heading_drift_deg_per_m", self.max_heading_drift_deg_per_m),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(Error::param(None, format!("run.calibration.{name} must be > 0, got {v}")));
            }
        }
        if self.max_scale_error >= 1.0 {
            return Err(Error::param(
                None,
                format!("run.calibration.max_scale_error must be < 1, got {}", self.max_scale_error),
            ));
        }
        Ok(())
    }
}

/// The start of a segment: the fix, the raw odometry pose and the travel there.
#[derive(Debug, Clone, Copy)]
struct Anchor {
    fix: Pose2,
    odometry: Pose2,
    travelled_m: f64,
}

/// The running estimate; see the module docs.
#[derive(Debug, Clone)]
pub struct Calibration {
    p: CalibrationParams,
    /// Dead reckoning by the raw odometry.
    odometry: Pose2,
    travelled_m: f64,
    anchor: Option<Anchor>,
    /// Per segment, the latest [`MAX_SEGMENTS`]: the true over the odometry's distance, and
    /// the odometry's heading excess per metre.
    ratios: VecDeque<(f64, f64)>,
    segments: usize,
}

/// Segments the estimates are the medians of, at most: the latest ones (the odometry may
/// change with the ground).
pub const MAX_SEGMENTS: usize = 100;

impl Calibration {
    /// No segment yet: the odometry passes unchanged.
    pub fn new(p: &CalibrationParams) -> Result<Calibration> {
        p.validate()?;
        Ok(Calibration {
            p: p.clone(),
            odometry: Pose2::new(0.0, 0.0, 0.0),
            travelled_m: 0.0,
            anchor: None,
            ratios: VecDeque::new(),
            segments: 0,
        })
    }

    /// Segments measured so far.
    #[cfg(test)]
    pub fn segments(&self) -> usize {
        self.segments
    }

    /// True odometry distance per measured metre (1 until the estimate applies).
    pub fn scale(&self) -> f64 {
        let m = self.p.max_scale_error;
        self.median(|r| r.0).map_or(1.0, |k| k.clamp(1.0 - m, 1.0 + m))
    }

    /// The odometry's heading excess, degrees per metre (0 until the estimate applies).
    pub fn heading_drift_deg_per_m(&self) -> f64 {
        let m = self.p.max_heading_drift_deg_per_m;
        self.median(|r| r.1).map_or(0.0, |d| d.clamp(-m, m))
    }

    fn median(&self, f: impl Fn(&(f64, f64)) -> f64) -> Option<f64> {
        if !self.applies() {
            return None;
        }
        let mut v: Vec<f64> = self.ratios.iter().map(f).collect();
        v.sort_by(f64::total_cmp);
        let h = v.len() / 2;
        Some(if v.len() % 2 == 1 { v[h] } else { 0.5 * (v[h - 1] + v[h]) })
    }

    fn applies(&self) -> bool {
        self.p.enabled && self.segments >= self.p.min_segments.max(1)
    }

    /// Takes the raw increment `o` into the raw dead reckoning and returns it corrected.
    pub fn correct(&mut self, o: &Odometry) -> Odometry {
        let (dx, dy, dh) = (finite_or_zero(o.dx), finite_or_zero(o.dy), finite_or_zero(o.dheading_deg));
        let w = self.odometry.apply([dx, dy]);
        self.odometry = Pose2::new(w[0], w[1], self.odometry.theta + dh.to_radians());
        let d = dx.hypot(dy);
        self.travelled_m += d;
        let k = self.scale();
        Odometry { t: o.t, dx: dx * k, dy: dy * k, dheading_deg: dh - self.heading_drift_deg_per_m() * d }
    }

    /// A fix that entered the filter at the current frame: it ends a segment when the
    /// segment is long enough, and starts the next.
    pub fn observe(&mut self, fix: Pose2) {
        if !(fix.e.is_finite() && fix.n.is_finite() && fix.theta.is_finite()) {
            return;
        }
        let here = Anchor { fix, odometry: self.odometry, travelled_m: self.travelled_m };
        let Some(a) = self.anchor else {
            self.anchor = Some(here);
            return;
        };
        let d = here.travelled_m - a.travelled_m;
        if d < self.p.segment_m {
            return;
        }
        let a_len = a.fix.distance(&here.fix);
        let b_len = a.odometry.distance(&here.odometry);
        let turn_fix = wrap_deg((here.fix.theta - a.fix.theta).to_degrees());
        let turn_odo = wrap_deg((here.odometry.theta - a.odometry.theta).to_degrees());
        if b_len > 0.25 * d {
            if self.ratios.len() == MAX_SEGMENTS {
                self.ratios.pop_front();
            }
            self.ratios.push_back((a_len / b_len, wrap_deg(turn_odo - turn_fix) / d));
            self.segments += 1;
        }
        self.anchor = Some(here);
    }

    /// The filter restarted: the segment under way ends unmeasured.
    pub fn interrupt(&mut self) {
        self.anchor = None;
    }
}

fn wrap_deg(d: f64) -> f64 {
    (d + 180.0).rem_euclid(360.0) - 180.0
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::run::odometry::{dead_reckon, drifted, DriftParams};

    /// A 600 m loop with curves, a pose every metre.
    fn loop_path() -> Vec<Pose2> {
        let r = 600.0 / std::f64::consts::TAU;
        (0..600)
            .map(|k| {
                let a = k as f64 / r;
                let wobble = 3.0 * (a * 5.0).sin();
                Pose2::new((r + wobble) * a.cos(), (r + wobble) * a.sin(), a + std::f64::consts::FRAC_PI_2)
            })
            .collect()
    }

    fn calibrated(truth: &[Pose2], odom: &[Odometry], fix_noise: f64) -> (Calibration, Vec<Odometry>) {
        let mut c = Calibration::new(&CalibrationParams::default()).unwrap();
        let mut out = Vec::new();
        for (k, o) in odom.iter().enumerate() {
            out.push(c.correct(o));
            if k % 3 == 0 {
                let t = truth[k];
                let j = (k as f64 * 0.7).sin() * fix_noise;
                c.observe(Pose2::new(t.e + j, t.n - j, t.theta + j.to_radians()));
            }
        }
        (c, out)
    }

    #[test]
    fn it_learns_the_drift_models_scale_and_heading_drift_and_the_corrected_odometry_drifts_less() {
        let truth = loop_path();
        let drift = DriftParams { noise_frac: 0.0, heading_noise_deg_per_m: 0.0, ..DriftParams::default() };
        let odom = drifted(&truth, &[], &drift).unwrap();
        let raw_scale = odom[1].dx.hypot(odom[1].dy) / truth[0].distance(&truth[1]);
        let raw_drift = odom[1].dheading_deg - (truth[1].theta - truth[0].theta).to_degrees();
        let (c, corrected) = calibrated(&truth, &odom, 0.3);
        assert!(c.segments() >= 10, "{}", c.segments());
        assert!((c.scale() * raw_scale - 1.0).abs() < 0.004, "scale {} raw {raw_scale}", c.scale());
        assert!(
            (c.heading_drift_deg_per_m() - raw_drift).abs() < 0.01,
            "{} vs {raw_drift}",
            c.heading_drift_deg_per_m()
        );
        // Dead reckoning over the last 200 m from the true pose: the corrected odometry drifts
        // far less than the raw one.
        let end_err = |o: &[Odometry]| {
            let dr = dead_reckon(truth[400], &o[400..]);
            dr.last().unwrap().distance(&truth[599])
        };
        assert!(end_err(&corrected) < 0.25 * end_err(&odom), "{} vs {}", end_err(&corrected), end_err(&odom));
    }

    #[test]
    fn it_passes_odometry_unchanged_until_enough_segments_and_when_disabled() {
        let truth = loop_path();
        let odom = drifted(&truth, &[], &DriftParams::default()).unwrap();
        let off = CalibrationParams { enabled: false, ..CalibrationParams::default() };
        let mut c = Calibration::new(&off).unwrap();
        for (k, o) in odom.iter().enumerate() {
            assert_eq!(c.correct(o), *o);
            c.observe(truth[k]);
        }
        let mut c = Calibration::new(&CalibrationParams::default()).unwrap();
        for (k, o) in odom.iter().take(100).enumerate() {
            assert_eq!(c.correct(o), *o, "frame {k}");
            c.observe(truth[k]);
            c.interrupt();
        }
        assert_eq!(c.segments(), 0);
        assert!(Calibration::new(&CalibrationParams { segment_m: 0.0, ..CalibrationParams::default() }).is_err());
        assert!(Calibration::new(&CalibrationParams { max_scale_error: 1.0, ..CalibrationParams::default() }).is_err());
    }
}
