//! Localizing a run, frame by frame, as a robot does it live:
//!
//! 0. **Calibrate**: the frame's odometry loses the scale and heading drift learnt from the
//!    fixes so far (`super::calibration`).
//! 1. **Predict**: the filter (an EKF over easting, northing, heading,
//!    [`crate::tracking::Filter`]) moves by the frame's odometry.
//! 2. **Submap**: the frame's stems join those of the last metres of travel, carried into
//!    the current frame by odometry (`super::submap`); the matcher sees the submap.
//! 3. **Fix**: with a running filter, the matcher searches around the filter's pose (the
//!    prior, with the filter's sigma: consensus in a box of a few sigmas); without one (at the
//!    start without a prior, or lost), the global mode searches the whole map.
//! 4. **Filter**: a fix enters the filter unless its innovation fails the chi-square gate.
//! 5. **Loss and re-localization**: after `global_after_misses` frames in a row without a
//!    usable fix (no fix, or gated), each later frame also asks the global mode; a global fix
//!    that the filter's gate rejects restarts the filter there (a kidnapped robot recovers).
//!    The global mode then sees only the submap's last `lost_submap_m` of travel: after a
//!    kidnap the older frames belong to another place; and a restart at a global fix also
//!    restarts the submap. A global fix is trusted this far because the global mode says
//!    no fix rather than guess (its calibrated test, [`crate::matching`]).
//!
//! Each frame reports its state: `tracking` (a fix entered the filter), `coasting` (the
//! filter predicted on odometry alone), `relocalized` (restarted at a global fix) or `lost`
//! (no filter yet).

use serde::{Deserialize, Serialize};

use super::calibration::{Calibration, CalibrationParams};
use super::submap::{Submap, SubmapParams};
use super::{Frame, Run};
use crate::error::{Error, Result};
use crate::map::StemMap;
use crate::matching::geom::Pose2;
use crate::matching::{Fix, Localizer, Mode, Prior, Status};
use crate::tracking::{Filter, FixUse, Odometry, TimedFix, TrackParams};

/// The sigma of a start prior given without one, metres: a GNSS fix at the forest's edge,
/// inside `max_local_sigma_m` so that the first frames search locally.
pub const DEFAULT_PRIOR_SIGMA_M: f64 = 3.0;

/// Run-pipeline parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RunParams {
    /// The filter.
    pub track: TrackParams,
    /// Frames in a row without a usable fix before each frame also asks the global mode
    /// (default 3).
    pub global_after_misses: usize,
    /// The prior's sigma passed to the matcher is at least this, metres (default 1): the
    /// filter's own sigma after a few fixes is a few centimetres, narrower than the map's
    /// local error.
    pub min_prior_sigma_m: f64,
    /// The prior's heading sigma is at least this, degrees (default 3).
    pub min_prior_heading_sigma_deg: f64,
    /// The local fix (step 3 with a filter) sees the stems nearest the robot, at most this
    /// many (default 0 = all). The consensus search itself uses the nearest
    /// `consensus.max_stems` and tests its answer on every stem it is given, so more stems
    /// here make a better-tested, more accurate fix (BENCHMARKS.md, "Localizing a run").
    pub max_local_stems: usize,
    /// The stem submap (step 2).
    pub submap: SubmapParams,
    /// The odometry's scale and heading drift, learnt from the fixes and taken out of the
    /// odometry before steps 1 and 2 (`super::calibration`).
    pub calibration: CalibrationParams,
    /// Consecutive fixes of a submap share most of its stems, and so most of their errors. A
    /// fix's covariance is multiplied by `fix_overlap_weight` x (the travel its submap spans
    /// over the travel since the last fix that entered the filter), at least 1 and at most
    /// `max_fix_inflation` (defaults 0.5 and 16; weight 0 = each fix independent).
    pub fix_overlap_weight: f64,
    /// See `fix_overlap_weight`.
    pub max_fix_inflation: f64,
    /// The local fix's false-alarm bound while the filter runs (default 0.03, against the
    /// matcher's own 0.01): the filter's innovation gate tests each fix again (the demo
    /// run's figures are in BENCHMARKS.md).
    pub tracking_max_false_alarm: f64,
    /// The local fix (step 3) runs only while the filter's position sigma is at most this,
    /// metres (default 5): after a long coast the prediction is no prior worth the name, and a
    /// box of many sigmas over a dense map collects chance inliers; the global mode, with its
    /// calibrated test, takes over.
    pub max_local_sigma_m: f64,
    /// While lost (step 5), the global mode matches the submap's frames of the last this many
    /// metres of travel (default 5).
    pub lost_submap_m: f64,
}

impl Default for RunParams {
    fn default() -> Self {
        RunParams {
            track: TrackParams::default(),
            global_after_misses: 3,
            min_prior_sigma_m: 1.0,
            min_prior_heading_sigma_deg: 3.0,
            max_local_stems: 0,
            submap: SubmapParams::default(),
            calibration: CalibrationParams::default(),
            tracking_max_false_alarm: 0.03,
            fix_overlap_weight: 0.5,
            max_fix_inflation: 16.0,
            lost_submap_m: 5.0,
            max_local_sigma_m: 5.0,
        }
    }
}

impl RunParams {
    /// Checks ranges; the error names the field.
    pub fn validate(&self) -> Result<()> {
        for (name, v) in [
            ("lost_submap_m", self.lost_submap_m),
            ("max_local_sigma_m", self.max_local_sigma_m),
            ("min_prior_sigma_m", self.min_prior_sigma_m),
            ("min_prior_heading_sigma_deg", self.min_prior_heading_sigma_deg),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(Error::param(None, format!("run.{name} must be > 0, got {v}")));
            }
        }
        let w = self.fix_overlap_weight;
        if !(w.is_finite() && w >= 0.0) {
            return Err(Error::param(None, format!("run.fix_overlap_weight must be >= 0, got {w}")));
        }
        let m = self.max_fix_inflation;
        if !(m.is_finite() && m >= 1.0) {
            return Err(Error::param(None, format!("run.max_fix_inflation must be >= 1, got {m}")));
        }
        if (1..4).contains(&self.max_local_stems) {
            return Err(Error::param(
                None,
                format!("run.max_local_stems must be 0 (all) or >= 4, got {}", self.max_local_stems),
            ));
        }
        let floor = self.track.fix_sigma_floor_m;
        if !(floor.is_finite() && floor >= 0.0) {
            return Err(Error::param(None, format!("run.track.fix_sigma_floor_m must be >= 0, got {floor}")));
        }
        let fa = self.tracking_max_false_alarm;
        if !(fa > 0.0 && fa <= 1.0) {
            return Err(Error::param(None, format!("run.tracking_max_false_alarm must be in (0, 1], got {fa}")));
        }
        self.submap.validate()?;
        self.calibration.validate()
    }
}

/// What the pipeline did at a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FrameState {
    /// A fix entered the filter.
    Tracking,
    /// The filter predicted on odometry alone.
    Coasting,
    /// The filter (re)started at a global fix.
    Relocalized,
    /// No filter yet: no pose.
    Lost,
}

impl FrameState {
    /// The CSV spelling.
    pub fn as_str(&self) -> &'static str {
        match self {
            FrameState::Tracking => "tracking",
            FrameState::Coasting => "coasting",
            FrameState::Relocalized => "relocalized",
            FrameState::Lost => "lost",
        }
    }
    /// Reads the CSV spelling.
    pub fn parse(s: &str) -> Option<FrameState> {
        [FrameState::Tracking, FrameState::Coasting, FrameState::Relocalized, FrameState::Lost]
            .into_iter()
            .find(|f| f.as_str() == s)
    }
}

/// One frame's result.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameResult {
    /// Frame index in the run.
    pub frame: usize,
    /// Time stamp, seconds.
    pub time: f64,
    /// The pipeline's state after this frame.
    pub state: FrameState,
    /// The filtered pose (none while lost).
    pub pose: Option<Pose2>,
    /// Its covariance over (easting m, northing m, heading deg).
    pub covariance: [[f64; 3]; 3],
    /// The matcher's answer at this frame (the global one when it was asked and fixed).
    pub fix: Fix,
    /// Stems in the frame.
    pub n_stems: usize,
    /// Stems in the submap the matcher saw.
    pub n_submap: usize,
    /// The submap itself, in the robot frame (with the submap off: the frame's stems).
    pub submap: StemMap,
    /// Time spent on the frame, milliseconds.
    pub ms: f64,
    /// The frame's true pose, when known.
    pub truth: Option<Pose2>,
    /// The odometry calibration applied at this frame: true distance per odometry metre, and
    /// the odometry's heading excess in degrees per metre (`super::calibration`).
    pub odometry_calibration: (f64, f64),
}

impl FrameResult {
    /// Distance of the filtered pose from the truth, metres (none without either).
    pub fn error_m(&self) -> Option<f64> {
        Some(self.pose?.distance(&self.truth?))
    }
}

/// The `k` stems nearest the robot, in their original order.
pub fn nearest_stems(stems: &StemMap, k: usize) -> StemMap {
    if stems.stems.len() <= k {
        return stems.clone();
    }
    let d = |s: &crate::map::Stem| if s.x.is_finite() && s.y.is_finite() { s.x.hypot(s.y) } else { f64::INFINITY };
    let mut order: Vec<usize> = (0..stems.stems.len()).collect();
    order.sort_by(|&a, &b| d(&stems.stems[a]).total_cmp(&d(&stems.stems[b])).then(a.cmp(&b)));
    order.truncate(k);
    order.sort_unstable();
    StemMap { stems: order.into_iter().map(|i| stems.stems[i]).collect() }
}

/// The live state of the pipeline; [`RunState::step`] takes one frame.
pub struct RunState<'a> {
    loc: &'a Localizer,
    p: RunParams,
    filter: Option<Filter>,
    misses: usize,
    submap: Submap,
    calibration: Calibration,
    /// The submap's travel at the last fix that entered the filter.
    last_fix_m: f64,
}

impl<'a> RunState<'a> {
    /// A pipeline over `loc`'s map, started at `prior` (with its sigma, default
    /// [`DEFAULT_PRIOR_SIGMA_M`] and 10 deg
    /// when not given) or, without one, lost (the first frames search globally).
    pub fn new(loc: &'a Localizer, prior: Option<&Prior>, p: &RunParams) -> Result<RunState<'a>> {
        p.validate()?;
        let filter = prior.map(|pr| {
            let (s, h) = (pr.sigma_m.unwrap_or(DEFAULT_PRIOR_SIGMA_M), pr.heading_sigma_deg.unwrap_or(10.0));
            let cov = [[s * s, 0.0, 0.0], [0.0, s * s, 0.0], [0.0, 0.0, h * h]];
            let tf = TimedFix {
                t: 0.0,
                easting: pr.easting,
                northing: pr.northing,
                heading_deg: pr.heading_deg.unwrap_or(0.0),
                covariance: cov,
            };
            Filter::from_fix(&tf, &p.track)
        });
        Ok(RunState {
            loc,
            p: p.clone(),
            filter,
            misses: 0,
            submap: Submap::new(&p.submap)?,
            calibration: Calibration::new(&p.calibration)?,
            last_fix_m: f64::NEG_INFINITY,
        })
    }

    /// Steps 1-5 of the module docs for one frame with its odometry from the previous frame.
    pub fn step(&mut self, frame: usize, run: &Run, odom: &Odometry) -> FrameResult {
        self.step_frame(frame, &run.frames[frame], odom)
    }

    /// [`RunState::step`] on a frame given by itself (a live source), numbered `frame`.
    pub fn step_frame(&mut self, frame: usize, f: &Frame, odom: &Odometry) -> FrameResult {
        let t0 = web_time::Instant::now();
        let odom = self.calibration.correct(odom);
        let grid_odom = self.on_grid(&odom);
        if let Some(filter) = self.filter.as_mut() {
            filter.predict(&grid_odom, &self.p.track);
        }
        self.submap.push(&odom, &f.stems);
        let stems = self.submap.stems();
        let (state, fix) = match self.filter {
            None => self.start(f.time, &stems),
            Some(_) => self.track(f.time, &stems),
        };
        let (pose, covariance) = match &self.filter {
            Some(filter) => {
                let pt = filter.point(f.time, FixUse::None);
                (Some(Pose2::new(pt.easting, pt.northing, pt.heading_deg.to_radians())), pt.covariance)
            }
            None => (None, [[f64::NAN; 3]; 3]),
        };
        let ms = t0.elapsed().as_secs_f64() * 1e3;
        FrameResult {
            frame,
            time: f.time,
            state,
            pose,
            covariance,
            fix,
            n_stems: f.stems.stems.len(),
            n_submap: stems.stems.len(),
            submap: stems,
            ms,
            truth: f.truth,
            odometry_calibration: (self.calibration.scale(), self.calibration.heading_drift_deg_per_m()),
        }
    }

    /// The motion `o` (ground metres) in the map's grid units: the filter's pose is on the grid
    /// of the map's CRS, whose scale (`Localizer::grid_scale`, 1 for UTM and no CRS) turns
    /// ground metres into grid metres.
    fn on_grid(&self, o: &Odometry) -> Odometry {
        let k = self.loc.grid_scale();
        Odometry { dx: o.dx * k, dy: o.dy * k, ..*o }
    }

    /// A pose on the grid with its position in ground metres (about the grid's origin), for
    /// the odometry calibration, which compares distances between fixes with the odometry's.
    fn ground(&self, p: Pose2) -> Pose2 {
        let k = self.loc.grid_scale();
        Pose2 { e: p.e / k, n: p.n / k, ..p }
    }

    /// No filter: a global fix starts one.
    fn start(&mut self, time: f64, stems: &StemMap) -> (FrameState, Fix) {
        let fix = self.loc.localize_with(stems, None, Mode::Global);
        let Some(tf) = TimedFix::of(&fix, time) else {
            return (FrameState::Lost, fix);
        };
        self.filter = Some(Filter::from_fix(&tf, &self.p.track));
        self.misses = 0;
        self.calibration.interrupt();
        self.calibration.observe(self.ground(tf.pose()));
        self.last_fix_m = self.submap.travelled_m();
        (FrameState::Relocalized, fix)
    }

    /// A running filter: a local fix around it, and the global mode after repeated misses.
    fn track(&mut self, time: f64, stems: &StemMap) -> (FrameState, Fix) {
        // The filter's sigma is in grid metres; a prior's, and these parameters, in ground metres.
        let k = self.loc.grid_scale();
        let filter = self.filter.as_mut().expect("a running filter");
        let pt = filter.point(time, FixUse::None);
        let prior = Prior::new(pt.easting, pt.northing, Some(pt.heading_deg)).with_sigma(
            Some((filter.sigma_m() / k).max(self.p.min_prior_sigma_m)),
            Some(filter.heading_sigma_deg().max(self.p.min_prior_heading_sigma_deg)),
        );
        let near = match self.p.max_local_stems {
            0 => stems.clone(),
            k => nearest_stems(stems, k),
        };
        let fa = Some(self.p.tracking_max_false_alarm);
        let mode = self.loc.params().mode;
        let fix = if filter.sigma_m() / k <= self.p.max_local_sigma_m {
            self.loc.localize_tracked(&near, Some(&prior), mode, fa)
        } else {
            Fix::refused(Status::NoFix, mode, near.stems.len(), "prior too uncertain")
        };
        let inflation = self.inflation();
        let filter = self.filter.as_mut().expect("a running filter");
        if let Some(tf) = TimedFix::of(&fix, time) {
            if filter.update_inflated(&tf, &self.p.track, inflation) == FixUse::Used {
                self.misses = 0;
                self.last_fix_m = self.submap.travelled_m();
                self.calibration.observe(self.ground(tf.pose()));
                return (FrameState::Tracking, fix);
            }
        }
        self.misses += 1;
        if self.misses < self.p.global_after_misses.max(1) {
            return (FrameState::Coasting, fix);
        }
        let recent = self.submap.stems_since(self.p.lost_submap_m);
        let global = self.loc.localize_with(&recent, None, Mode::Global);
        match TimedFix::of(&global, time) {
            Some(tf) => self.take(tf, global),
            None => (FrameState::Coasting, fix),
        }
    }

    /// The factor on the next fix's covariance (see [`RunParams::fix_overlap_weight`]).
    fn inflation(&self) -> f64 {
        let since = (self.submap.travelled_m() - self.last_fix_m).max(1e-3);
        (self.p.fix_overlap_weight * self.submap.span_m() / since).clamp(1.0, self.p.max_fix_inflation.max(1.0))
    }

    /// A global fix found while lost: it enters the filter if the gate lets it, else the
    /// filter and the submap restart there (the submap's older frames may belong to the place
    /// the robot was taken from).
    fn take(&mut self, tf: TimedFix, fix: Fix) -> (FrameState, Fix) {
        let filter = self.filter.as_mut().expect("a running filter");
        self.misses = 0;
        self.last_fix_m = self.submap.travelled_m();
        if filter.update(&tf, &self.p.track) == FixUse::Used {
            self.calibration.observe(self.ground(tf.pose()));
            return (FrameState::Tracking, fix);
        }
        *filter = Filter::from_fix(&tf, &self.p.track);
        self.submap.restart();
        self.calibration.interrupt();
        self.calibration.observe(self.ground(tf.pose()));
        (FrameState::Relocalized, fix)
    }
}

/// Runs the pipeline over `frames` of `run`, with `odom[k]` the motion into frame `k`.
pub fn localize_run(
    loc: &Localizer,
    run: &Run,
    odom: &[Odometry],
    frames: std::ops::Range<usize>,
    prior: Option<&Prior>,
    p: &RunParams,
) -> Result<Vec<FrameResult>> {
    if odom.len() != run.frames.len() {
        return Err(Error::Invalid(format!("{} odometry rows for {} frames", odom.len(), run.frames.len())));
    }
    if frames.end > run.frames.len() {
        return Err(Error::Invalid(format!(
            "frames {}..{} of a run of {}",
            frames.start,
            frames.end,
            run.frames.len()
        )));
    }
    let mut st = RunState::new(loc, prior, p)?;
    let mut out = Vec::with_capacity(frames.len());
    let first = frames.start;
    for k in frames {
        // The first frame's motion is not applied: the prior (or the first fix) is its pose.
        let o = if k == first { Odometry { t: odom[k].t, dx: 0.0, dy: 0.0, dheading_deg: 0.0 } } else { odom[k] };
        out.push(st.step(k, run, &o));
    }
    Ok(out)
}
