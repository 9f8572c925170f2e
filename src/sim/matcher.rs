//! The real matcher ([`crate::matching::Localizer`]) as a simulator localizer.

use crate::map::Constellation;
use crate::matching::{Fix, Localizer, MatchParams, Mode, Prior, Status};
use crate::sim::run::{LocalizeInput, PoseEstimate, PoseLocalizer};

/// Localizes every pose against one constellation map with a fixed mode.
pub struct MatcherLocalizer {
    localizer: Localizer,
    mode: Mode,
    /// The fix of the last pose (for [`PoseLocalizer::last_fix`]).
    last: Option<Fix>,
}

impl MatcherLocalizer {
    /// Builds the map index once for all poses.
    pub fn new(map: &Constellation, params: &MatchParams, mode: Mode) -> MatcherLocalizer {
        MatcherLocalizer { localizer: Localizer::new(map, params), mode, last: None }
    }
}

impl PoseLocalizer for MatcherLocalizer {
    fn localize(&mut self, input: &LocalizeInput) -> PoseEstimate {
        let prior =
            input.prior.map(|p| Prior { easting: p.easting, northing: p.northing, heading_deg: Some(p.heading_deg) });
        let mode = if prior.is_none() { Mode::Global } else { self.mode };
        let fix = self.localizer.localize_with(input.stems, prior.as_ref(), mode);
        let est = to_estimate(&fix);
        self.last = Some(fix);
        est
    }
    fn last_fix(&self) -> Option<&Fix> {
        self.last.as_ref()
    }
    fn name(&self) -> String {
        format!("{:?}", self.mode).to_lowercase()
    }
}

/// The simulator's view of a fix.
pub fn to_estimate(f: &Fix) -> PoseEstimate {
    let status = f.status;
    if status != Status::Fix {
        return PoseEstimate { n_matched: f.matched, ms: f.ms, ..PoseEstimate::without(status) };
    }
    PoseEstimate {
        status,
        easting: f.easting,
        northing: f.northing,
        heading_deg: f.heading_deg,
        n_matched: f.matched,
        ms: f.ms,
    }
}
