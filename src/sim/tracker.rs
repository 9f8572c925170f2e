//! Track mode: the matcher inside an online Kalman filter (thesis section 6.5, run live).
//!
//! Per pose:
//! 1. Predict the filter with the odometry step (the first pose starts the filter at the
//!    odometry prior with its sigma, or at a global fix when there is no prior).
//! 2. Ask the matcher with the filter's pose and sigma as the prior, so consensus searches a
//!    box of a few sigmas instead of the whole 35 m box (fewer hypotheses: fixes that would
//!    not pass the false-alarm test in a 35 m box pass in a 6 m one).
//! 3. Update the filter with the fix (chi-square gated); after `reset_after_gated` gated fixes
//!    in a row, restart the filter at the latest fix.
//! 4. Report the filtered pose: a track always has an estimate once started.

use crate::matching::geom::Pose2;
use crate::matching::{Fix, Prior};
use crate::sim::matcher::MatcherLocalizer;
use crate::sim::path::RobotPath;
use crate::sim::run::{LocalizeInput, PoseEstimate, PoseLocalizer};
use crate::tracking::{Filter, FixUse, Odometry, TimedFix, TrackParams};

/// The matcher plus an online EKF.
pub struct TrackingLocalizer {
    matcher: MatcherLocalizer,
    params: TrackParams,
    filter: Option<Filter>,
    /// Fixes applied over all paths.
    pub used: usize,
    /// Fixes rejected by the filter's gate.
    pub gated: usize,
    /// Restarts after `reset_after_gated` gated fixes in a row.
    pub restarts: usize,
    gated_in_row: usize,
    /// The matcher's fix of the last pose (for the Rerun log).
    last: Option<Fix>,
}

impl TrackingLocalizer {
    /// Wraps `matcher` (its mode is used with the filter's prior).
    pub fn new(matcher: MatcherLocalizer, params: TrackParams) -> TrackingLocalizer {
        TrackingLocalizer { matcher, params, filter: None, used: 0, gated: 0, restarts: 0, gated_in_row: 0, last: None }
    }

    /// Step 1: the filter's prior for this pose, starting the filter if needed.
    fn predict(&mut self, input: &LocalizeInput) -> Option<Prior> {
        match (&mut self.filter, input.prior) {
            (Some(f), _) => {
                let o = input.odometry;
                f.predict(&Odometry { t: 0.0, dx: o.dx_m, dy: o.dy_m, dheading_deg: o.dheading_deg }, &self.params);
            }
            (None, Some(p)) => self.filter = Some(Filter::from_fix(&prior_as_fix(&p)?, &self.params)),
            (None, None) => return None,
        }
        let f = self.filter.as_ref()?;
        let pt = f.point(0.0, FixUse::None);
        let prior = Prior::new(pt.easting, pt.northing, Some(pt.heading_deg));
        Some(prior.with_sigma(Some(f.sigma_m()), Some(f.heading_sigma_deg())))
    }

    /// Step 3: feed a fix to the filter (or start it from a global fix).
    fn correct(&mut self, fix: &Fix) -> bool {
        let Some(tf) = TimedFix::of(fix, 0.0) else {
            return false;
        };
        let restart = self.gated_in_row >= self.params.reset_after_gated.max(1);
        match &mut self.filter {
            Some(f) if !restart => {
                let used = f.update(&tf, &self.params) == FixUse::Used;
                if used {
                    self.used += 1;
                    self.gated_in_row = 0;
                } else {
                    self.gated += 1;
                    self.gated_in_row += 1;
                }
                used
            }
            _ => {
                self.filter = Some(Filter::from_fix(&tf, &self.params));
                self.used += 1;
                self.restarts += usize::from(restart);
                self.gated_in_row = 0;
                true
            }
        }
    }
}

/// A prior pose as a fix with a diagonal covariance (`None` without a heading and both
/// sigmas: the filter needs all three to start).
fn prior_as_fix(p: &Prior) -> Option<TimedFix> {
    let (heading_deg, sigma_m, heading_sigma_deg) = (p.heading_deg?, p.sigma_m?, p.heading_sigma_deg?);
    let (s, h) = (sigma_m * sigma_m, heading_sigma_deg * heading_sigma_deg);
    Some(TimedFix {
        t: 0.0,
        easting: p.easting,
        northing: p.northing,
        heading_deg,
        covariance: [[s, 0.0, 0.0], [0.0, s, 0.0], [0.0, 0.0, h]],
    })
}

impl PoseLocalizer for TrackingLocalizer {
    fn localize(&mut self, input: &LocalizeInput) -> PoseEstimate {
        let prior = self.predict(input);
        let fix = self.matcher.fix(input.stems, prior.as_ref());
        let used = self.correct(&fix);
        let (matched, ms) = (fix.matched, fix.ms);
        let status = fix.status;
        self.last = Some(fix);
        let Some(f) = &self.filter else {
            return PoseEstimate { n_matched: matched, ms, ..PoseEstimate::without(status) };
        };
        let pt = f.point(0.0, FixUse::None);
        PoseEstimate::at(Pose2::from_deg(pt.easting, pt.northing, pt.heading_deg), if used { matched } else { 0 }, ms)
    }
    fn last_fix(&self) -> Option<&Fix> {
        self.last.as_ref()
    }
    fn start_path(&mut self, _path: &RobotPath) {
        self.filter = None;
        self.gated_in_row = 0;
    }
    fn name(&self) -> String {
        format!("track+{:?}", self.matcher.mode()).to_lowercase()
    }
}
