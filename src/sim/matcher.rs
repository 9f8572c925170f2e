//! The real matcher ([`crate::matching::Localizer`]) as a simulator localizer.

use crate::map::{Constellation, StemMap};
use crate::matching::{Fix, Localizer, MatchParams, Mode, Prior};
use crate::sim::run::{LocalizeInput, PoseEstimate, PoseLocalizer};

/// Localizes every pose against one constellation map with a fixed mode.
pub struct MatcherLocalizer {
    localizer: Localizer,
    mode: Mode,
    /// The fix of the last pose (for [`PoseLocalizer::last_fix`]).
    last: Option<Fix>,
}

impl MatcherLocalizer {
    /// Builds the map index once for all poses (an error when `params` are out of range).
    pub fn new(map: &Constellation, params: &MatchParams, mode: Mode) -> crate::Result<MatcherLocalizer> {
        Ok(MatcherLocalizer { localizer: Localizer::new(map, params)?, mode, last: None })
    }
    /// The full fix for `stems` (global mode without a prior).
    pub fn fix(&self, stems: &StemMap, prior: Option<&Prior>) -> Fix {
        let mode = if prior.is_none() { Mode::Global } else { self.mode };
        self.localizer.localize_with(stems, prior, mode)
    }
    /// The matcher's mode with a prior.
    pub fn mode(&self) -> Mode {
        self.mode
    }
}

impl PoseLocalizer for MatcherLocalizer {
    fn localize(&mut self, input: &LocalizeInput) -> PoseEstimate {
        let fix = self.fix(input.stems, input.prior.as_ref());
        let est = PoseEstimate::from(&fix);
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
