//! Scoring fixes against the true pose: right, off, wrong, or refused.
//!
//! A fix is *right* within [`RIGHT_M`] and [`RIGHT_DEG`] of the truth, *wrong* (confident and
//! wrong, the outcome a robot must never get) more than [`WRONG_M`] away, and *off* in between;
//! a refusal is *no fix*. [`FixTally`] counts them with the time per fix.

use crate::matching::geom::Pose2;
use crate::matching::{Fix, Status};

/// A fix within this distance of the truth is right (with the heading test), metres.
pub const RIGHT_M: f64 = 0.5;
/// ... and within this heading, degrees.
pub const RIGHT_DEG: f64 = 5.0;
/// A fix farther than this from the truth is wrong, metres.
pub const WRONG_M: f64 = 3.0;

/// The outcome of one fix.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Outcome {
    /// Within [`RIGHT_M`] and [`RIGHT_DEG`].
    Right,
    /// A fix between right and wrong.
    Off,
    /// A fix more than [`WRONG_M`] from the truth.
    Wrong,
    /// No fix.
    NoFix,
}

/// Scores `fix` against `truth`.
pub fn outcome(fix: &Fix, truth: &Pose2) -> Outcome {
    let Some(pose) = fix.pose().filter(|_| fix.status == Status::Fix) else {
        return Outcome::NoFix;
    };
    let d = pose.distance(truth);
    if d <= RIGHT_M && pose.heading_diff(truth).to_degrees() <= RIGHT_DEG {
        Outcome::Right
    } else if d > WRONG_M {
        Outcome::Wrong
    } else {
        Outcome::Off
    }
}

/// Counts of outcomes and the time of each fix.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FixTally {
    /// Right fixes.
    pub right: usize,
    /// Fixes between right and wrong.
    pub off: usize,
    /// Confident wrong fixes.
    pub wrong: usize,
    /// Refusals.
    pub no_fix: usize,
    /// Milliseconds per fix, in the order added.
    pub ms: Vec<f64>,
}

impl FixTally {
    /// Adds one fix.
    pub fn add(&mut self, fix: &Fix, truth: &Pose2) {
        match outcome(fix, truth) {
            Outcome::Right => self.right += 1,
            Outcome::Off => self.off += 1,
            Outcome::Wrong => self.wrong += 1,
            Outcome::NoFix => self.no_fix += 1,
        }
        self.ms.push(fix.ms);
    }
    /// Trials so far.
    pub fn trials(&self) -> usize {
        self.right + self.off + self.wrong + self.no_fix
    }
    /// The `q` quantile (0-1) of the time per fix, milliseconds (NaN when empty).
    pub fn ms_quantile(&self, q: f64) -> f64 {
        let mut v = self.ms.clone();
        if v.is_empty() {
            return f64::NAN;
        }
        v.sort_by(f64::total_cmp);
        v[((v.len() - 1) as f64 * q.clamp(0.0, 1.0)).round() as usize]
    }
    /// Mean time per fix, milliseconds (NaN when empty).
    pub fn ms_mean(&self) -> f64 {
        self.ms.iter().sum::<f64>() / self.ms.len() as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::matching::Mode;

    fn fix_at(e: f64, n: f64, heading_deg: f64) -> Fix {
        let mut f = Fix::empty(Status::Fix, Mode::Global, 10);
        (f.easting, f.northing, f.heading_deg) = (Some(e), Some(n), Some(heading_deg));
        f
    }

    #[test]
    fn outcomes_follow_the_distance_and_heading_bounds() {
        let truth = Pose2::new(100.0, 200.0, 0.0);
        assert_eq!(outcome(&fix_at(100.4, 200.0, 4.0), &truth), Outcome::Right);
        assert_eq!(outcome(&fix_at(100.4, 200.0, 6.0), &truth), Outcome::Off);
        assert_eq!(outcome(&fix_at(102.9, 200.0, 0.0), &truth), Outcome::Off);
        assert_eq!(outcome(&fix_at(103.1, 200.0, 0.0), &truth), Outcome::Wrong);
        let refused = Fix::refused(Status::NoFix, Mode::Global, 10, "chance");
        assert_eq!(outcome(&refused, &truth), Outcome::NoFix);
        let mut t = FixTally::default();
        for f in [fix_at(100.0, 200.0, 359.0), fix_at(150.0, 200.0, 0.0), refused] {
            t.add(&f, &truth);
        }
        assert_eq!((t.right, t.off, t.wrong, t.no_fix, t.trials()), (1, 0, 1, 1, 3));
    }
}
