//! The per-pose simulation loop: scan -> stems -> localization -> result.
//!
//! 1. A [`ScanSource`] gives the robot-frame scan of a pose: ray casting in a synthetic
//!    world ([`super::scan`]), or a 35 m box cut from a big real cloud ([`super::cloudbox`]).
//! 2. A [`StemDetector`] turns it into a stem map. [`TruthStems`] is the fast stand-in:
//!    truth stems within range, with occlusion, misses, noise and saplings as false stems;
//!    it needs no scan at all.
//! 3. A [`PoseLocalizer`] (built once per map, stateful for tracking) gets the stems, the
//!    prior (dead-reckoned pose) and the odometry step and returns a [`PoseEstimate`].
//! 4. [`run_path`] times steps 2-3 per pose and returns [`PoseResult`]s for
//!    [`crate::eval::metrics`].
//!
//! The real stem detector and matcher implement the two traits; the baselines here are
//! [`OdometryOnly`] (dead reckoning, the no-map yardstick) and [`Oracle`] (truth plus known
//! noise, for checking the evaluation exactly).

use web_time::Instant;

use serde::{Deserialize, Serialize};

use super::index::{Bbox, GridIndex};
use super::noise::{gauss, hash64, unit};
use super::path::{dead_reckon, odometry, OdometryParams, OdometryStep, RobotPath};
use super::scan::{ScanParams, ScanPoints, Scene};
use super::species::BREAST_HEIGHT_M;
use super::world::World;
use crate::error::Result;
use crate::eval::metrics::{PoseResult, Status};

/// Smallest prior position sigma, metres.
const MIN_PRIOR_SIGMA_M: f64 = 1.0;
/// Smallest prior heading sigma, degrees.
const MIN_HEADING_SIGMA_DEG: f64 = 2.0;
use crate::io::cloud::Cloud;
use crate::lidar::StemStages;
use crate::map::{Stem, StemMap};
use crate::matching::geom::Pose2;
use crate::matching::{Fix, Prior};

/// Cell of the stem index used by [`TruthStems`], metres.
const STEM_CELL_M: f64 = 4.0;

/// What a stem detector gets for one pose.
pub struct ScanInput<'a> {
    /// The robot-frame scan (`None` when the detector said it needs none).
    pub cloud: Option<&'a Cloud>,
    /// Sensor height in the robot frame, metres.
    pub sensor_z_m: f64,
    /// Pose number along the path (seeds per-pose randomness).
    pub pose_index: usize,
    /// The true pose: for truth-based stand-ins only; real detectors must ignore it.
    pub true_pose: Pose2,
}

/// Stage 2: scan -> stem map in the robot frame.
pub trait StemDetector: Sync {
    /// Whether [`ScanInput::cloud`] must be provided (ray casting is skipped otherwise).
    fn needs_cloud(&self) -> bool {
        true
    }
    /// Detects stems.
    fn detect(&self, input: &ScanInput) -> StemMap;
    /// Detects stems and keeps the pipeline's intermediates when it has them (the stem
    /// pipeline's [`StemStages`]; default: none). [`run_path_observed`] calls this one.
    fn detect_stages(&self, input: &ScanInput) -> (StemMap, Option<StemStages>) {
        (self.detect(input), None)
    }
    /// Name for reports.
    fn name(&self) -> String;
}

/// What a localizer gets for one pose.
pub struct LocalizeInput<'a> {
    /// Pose number along the path.
    pub pose_index: usize,
    /// Detected stems in the robot frame.
    pub stems: &'a StemMap,
    /// Dead-reckoned prior (`None` in global mode).
    pub prior: Option<Prior>,
    /// Odometry since the previous pose (zero at the first pose).
    pub odometry: OdometryStep,
}

/// A simulated localizer's answer for one pose: the matcher's [`Fix`] reduced to what the
/// error tables score, or a tracking filter's pose, or dead reckoning.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseEstimate {
    /// Outcome of the localization.
    pub status: Status,
    /// The estimated pose in the map frame (`None` without an estimate).
    pub pose: Option<Pose2>,
    /// Number of detected stems matched to map trees.
    pub n_matched: usize,
    /// The localizer's own time, ms (the loop records its measured time separately).
    pub ms: f64,
}

impl PoseEstimate {
    /// A status without an estimate.
    pub fn without(status: Status) -> PoseEstimate {
        PoseEstimate { status, pose: None, n_matched: 0, ms: 0.0 }
    }
    /// A pose estimate (status `fix`).
    pub fn at(pose: Pose2, n_matched: usize, ms: f64) -> PoseEstimate {
        PoseEstimate { status: Status::Fix, pose: Some(pose), n_matched, ms }
    }
}

impl From<&Fix> for PoseEstimate {
    /// The fix's pose when its status is `fix`.
    fn from(f: &Fix) -> PoseEstimate {
        let pose = f.pose().filter(|_| f.status == Status::Fix);
        PoseEstimate { status: f.status, pose, n_matched: f.matched, ms: f.ms }
    }
}

/// Stage 3: stems (+ prior, odometry) -> pose. `&mut self` so trackers keep state.
pub trait PoseLocalizer {
    /// Localizes one pose.
    fn localize(&mut self, input: &LocalizeInput) -> PoseEstimate;
    /// Called before each path (reset tracking state).
    fn start_path(&mut self, _path: &RobotPath) {}
    /// The matcher's full [`Fix`] of the last [`localize`](Self::localize) call, when the
    /// localizer is the matcher (default: none).
    fn last_fix(&self) -> Option<&Fix> {
        None
    }
    /// Name for reports.
    fn name(&self) -> String;
}

/// Where the prior comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum PriorMode {
    /// Dead reckoning from the true first pose (default).
    #[default]
    Odometry,
    /// No prior (global localization).
    None,
}

/// Parameters of the per-pose loop.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RunParams {
    /// Scanner parameters (default [`ScanParams::default`]).
    pub scan: ScanParams,
    /// Odometry noise (default [`OdometryParams::default`]).
    pub odometry: OdometryParams,
    /// Source of the prior (default odometry).
    pub prior: PriorMode,
    /// Prior 1-sigma reported to the localizer, metres (default 0 = from the odometry model and
    /// `map_sigma_m`, see [`prior_sigma`]).
    pub prior_sigma_m: f64,
    /// Expected georeferencing error of the map, 1 sigma, metres (default 2, the thesis's image
    /// had 2.1 m): the odometry prior is in the true frame, fixes are in the map's.
    pub map_sigma_m: f64,
}

impl Default for RunParams {
    fn default() -> Self {
        RunParams {
            scan: ScanParams::default(),
            odometry: OdometryParams::default(),
            prior: PriorMode::default(),
            prior_sigma_m: 0.0,
            map_sigma_m: 2.0,
        }
    }
}

/// The 1-sigma (position m, heading deg) of a dead-reckoned prior after `travelled_m`: the
/// odometry model's translation and heading noise, the position drift that heading error
/// causes, and the map's own error, in quadrature; `p.prior_sigma_m > 0` overrides the position.
pub fn prior_sigma(travelled_m: f64, p: &RunParams) -> (f64, f64) {
    let o = &p.odometry;
    let d = travelled_m.max(0.0);
    let heading_deg = (o.heading_bias_deg_per_m * d + o.heading_noise_deg_per_m * d.sqrt()).max(MIN_HEADING_SIGMA_DEG);
    let lateral = 0.5 * d * heading_deg.to_radians();
    let odo = (o.trans_noise_frac * d).hypot(lateral);
    let pos = if p.prior_sigma_m > 0.0 { p.prior_sigma_m } else { odo.hypot(p.map_sigma_m).max(MIN_PRIOR_SIGMA_M) };
    (pos, heading_deg)
}

/// Stage 1: where robot-frame scans come from.
pub enum ScanSource<'a> {
    /// Ray casting in a synthetic world.
    RayCast(Scene<'a>),
    /// Boxes cut from a big cloud.
    Boxes(&'a super::cloudbox::CloudBoxes),
}

impl ScanSource<'_> {
    /// The scan at a world pose, and the sensor height in its frame.
    pub fn scan(&self, world: Option<&World>, pose: &Pose2, key: u64, p: &ScanParams) -> Result<(Cloud, f64)> {
        match self {
            ScanSource::RayCast(scene) => {
                let w = world.unwrap_or(scene.world);
                let (x, y) = w.to_local(pose.e, pose.n);
                let lp = Pose2::new(x, y, pose.theta);
                let pts = scene.scan(lp, key, p);
                Ok((scan_to_cloud(&pts), pts.sensor_z_m))
            }
            ScanSource::Boxes(b) => Ok((b.cut(pose), p.mast_m)),
        }
    }
}

/// A robot-frame [`Cloud`] (origin 0) from simulated points, with truth classes and times.
pub fn scan_to_cloud(p: &ScanPoints) -> Cloud {
    let n = p.xyz.len();
    Cloud {
        origin: [0.0; 3],
        xyz: p.xyz.clone(),
        classification: p.class.clone(),
        return_number: vec![1; n],
        number_of_returns: vec![1; n],
        gps_time: Some(p.time_s.clone()),
        crs: None,
        dropped_non_finite: 0,
        xy_bounds: None,
    }
}

/// Everything one pose produced, for sinks that show more than a [`PoseResult`] (Rerun).
pub struct PoseDetail<'a> {
    /// Index of the path in the run.
    pub path_index: usize,
    /// The evaluation record of the pose.
    pub result: &'a PoseResult,
    /// The robot-frame scan, when the detector used one.
    pub scan: Option<&'a Cloud>,
    /// The detected stems, robot frame.
    pub stems: &'a StemMap,
    /// The stem pipeline's intermediates (`--detector lidar`).
    pub stages: Option<&'a StemStages>,
    /// The matcher's fix (matcher localizers).
    pub fix: Option<&'a Fix>,
    /// The prior the localizer got.
    pub prior: Option<Prior>,
}

/// A sink called once per pose by [`run_path_observed`].
pub trait PoseObserver {
    /// Shows or stores one pose.
    fn observe(&mut self, pose: &PoseDetail) -> Result<()>;
}

/// Runs one path; `path_index` seeds its odometry and scan noise.
pub fn run_path(
    world: Option<&World>,
    source: Option<&ScanSource>,
    path: &RobotPath,
    path_index: usize,
    detector: &dyn StemDetector,
    localizer: &mut dyn PoseLocalizer,
    p: &RunParams,
) -> Result<Vec<PoseResult>> {
    run_path_observed(world, source, path, path_index, detector, localizer, p, None)
}

/// [`run_path`] that also hands every pose's scan, stages and fix to `observer`.
#[allow(clippy::too_many_arguments)]
pub fn run_path_observed(
    world: Option<&World>,
    source: Option<&ScanSource>,
    path: &RobotPath,
    path_index: usize,
    detector: &dyn StemDetector,
    localizer: &mut dyn PoseLocalizer,
    p: &RunParams,
    mut observer: Option<&mut dyn PoseObserver>,
) -> Result<Vec<PoseResult>> {
    let steps = odometry(path, &p.odometry, path_index as u64);
    let reckoned = dead_reckon(path, &steps);
    localizer.start_path(path);
    let mut out = Vec::with_capacity(path.poses.len());
    let mut travelled = 0.0;
    for (k, truth) in path.poses.iter().enumerate() {
        travelled += steps[k].dx_m.hypot(steps[k].dy_m);
        let key = hash64(path_index as u64, k as u64, 0x5CA, 0);
        let scan = match (detector.needs_cloud(), source) {
            (true, Some(src)) => Some(src.scan(world, truth, key, &p.scan)?),
            (true, None) => {
                return Err(crate::Error::Invalid(format!(
                    "detector '{}' needs scans but no scan source was given",
                    detector.name()
                )))
            }
            (false, _) => None,
        };
        let t0 = Instant::now();
        let input = ScanInput {
            cloud: scan.as_ref().map(|s| &s.0),
            sensor_z_m: scan.as_ref().map_or(p.scan.mast_m, |s| s.1),
            pose_index: k,
            true_pose: *truth,
        };
        let (stems, stages) = match observer {
            Some(_) => detector.detect_stages(&input),
            None => (detector.detect(&input), None),
        };
        let stems_ms = t0.elapsed().as_secs_f64() * 1e3;
        let (sigma_m, heading_sigma_deg) = prior_sigma(travelled, p);
        let prior = (p.prior == PriorMode::Odometry).then(|| {
            let r = reckoned[k];
            Prior::new(r.e, r.n, Some(r.heading_deg())).with_sigma(Some(sigma_m), Some(heading_sigma_deg))
        });
        let t1 = Instant::now();
        let est = localizer.localize(&LocalizeInput { pose_index: k, stems: &stems, prior, odometry: steps[k] });
        let loc_ms = t1.elapsed().as_secs_f64() * 1e3;
        let est_pose = est.pose.filter(|p| est.status == Status::Fix && p.e.is_finite() && p.n.is_finite());
        let result = PoseResult {
            path: path.name.clone(),
            pose: k,
            true_e: truth.e,
            true_n: truth.n,
            true_heading_deg: truth.heading_deg(),
            est: est_pose.map(|p| [p.e, p.n, p.heading_deg()]),
            status: est.status,
            n_stems: stems.stems.len(),
            n_matched: est.n_matched,
            ms: stems_ms + loc_ms,
            stems_ms,
            loc_ms,
        };
        if let Some(obs) = observer.as_deref_mut() {
            let scan = scan.as_ref().map(|s| &s.0);
            let fix = localizer.last_fix();
            let stages = stages.as_ref();
            obs.observe(&PoseDetail { path_index, result: &result, scan, stems: &stems, stages, fix, prior })?;
        }
        out.push(result);
    }
    Ok(out)
}

/// Parameters of the truth-stem detector.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TruthStemsParams {
    /// Detection range, metres (default 15).
    pub range_m: f64,
    /// Position noise 1 sigma per axis, metres (default 0.05).
    pub noise_m: f64,
    /// Probability that a visible stem is detected (default 0.9).
    pub detect_rate: f64,
    /// Hide stems whose centre is behind a nearer stem (default true).
    pub occlusion: bool,
    /// Smallest DBH detected, metres (default 0.1).
    pub min_dbh_m: f64,
    /// Report saplings of at least this radius as (false) stems (default 0.04 m; 0 = never).
    pub sapling_min_radius_m: f64,
    /// Seed (default 9).
    pub seed: u64,
}

impl Default for TruthStemsParams {
    fn default() -> Self {
        TruthStemsParams {
            range_m: 15.0,
            noise_m: 0.05,
            detect_rate: 0.9,
            occlusion: true,
            min_dbh_m: 0.1,
            sapling_min_radius_m: 0.04,
            seed: 9,
        }
    }
}

/// A stem at breast height in local world metres, with its radius.
#[derive(Debug, Clone, Copy)]
struct WorldStem {
    x: f64,
    y: f64,
    r: f64,
    sapling: bool,
}

/// Stand-in detector: the world's true stems seen from the pose.
pub struct TruthStems {
    origin: (f64, f64),
    stems: Vec<WorldStem>,
    index: GridIndex,
    /// Detection parameters.
    pub params: TruthStemsParams,
}

impl TruthStems {
    /// Indexes the stems of `world` at breast height.
    pub fn new(world: &World, params: TruthStemsParams) -> TruthStems {
        let mut stems: Vec<WorldStem> = world
            .trees
            .iter()
            .map(|t| {
                let (x, y) = t.stem_at(BREAST_HEIGHT_M);
                WorldStem { x, y, r: 0.5 * t.dbh_m, sapling: false }
            })
            .collect();
        stems.extend(world.saplings.iter().map(|s| WorldStem { x: s.x, y: s.y, r: s.radius_m, sapling: true }));
        let boxes: Vec<(u32, Bbox)> =
            stems.iter().enumerate().map(|(i, s)| (i as u32, [s.x - s.r, s.y - s.r, s.x + s.r, s.y + s.r])).collect();
        let size = world.size_m();
        TruthStems {
            origin: world.origin(),
            index: GridIndex::build(0.0, 0.0, size, size, STEM_CELL_M, &boxes),
            stems,
            params,
        }
    }

    fn reportable(&self, s: &WorldStem) -> bool {
        if s.sapling {
            self.params.sapling_min_radius_m > 0.0 && s.r >= self.params.sapling_min_radius_m
        } else {
            2.0 * s.r >= self.params.min_dbh_m
        }
    }

    fn occluded(&self, near: &[u32], ox: f64, oy: f64, j: usize) -> bool {
        let t = &self.stems[j];
        let (dx, dy) = (t.x - ox, t.y - oy);
        let d = dx.hypot(dy);
        if d < 1e-9 {
            return false;
        }
        let (ux, uy) = (dx / d, dy / d);
        near.iter().any(|&k| {
            let s = &self.stems[k as usize];
            if k as usize == j {
                return false;
            }
            let (sx, sy) = (s.x - ox, s.y - oy);
            let along = sx * ux + sy * uy;
            along > 0.0 && along < d - t.r && (sx * uy - sy * ux).abs() < s.r
        })
    }
}

impl StemDetector for TruthStems {
    fn needs_cloud(&self) -> bool {
        false
    }
    fn name(&self) -> String {
        "truth".into()
    }
    fn detect(&self, input: &ScanInput) -> StemMap {
        let p = &self.params;
        let (ox, oy) = (input.true_pose.e - self.origin.0, input.true_pose.n - self.origin.1);
        let near = self.index.in_box([ox - p.range_m, oy - p.range_m, ox + p.range_m, oy + p.range_m]);
        let (s, c) = input.true_pose.theta.sin_cos();
        let key = hash64(p.seed, input.true_pose.e.to_bits(), input.true_pose.n.to_bits(), input.pose_index as u64);
        let mut out = StemMap::default();
        for &j in &near {
            let st = &self.stems[j as usize];
            let (dx, dy) = (st.x - ox, st.y - oy);
            let h = hash64(key, j as u64, 0, 0);
            if dx.hypot(dy) > p.range_m || !self.reportable(st) || unit(h) > p.detect_rate {
                continue;
            }
            if p.occlusion && self.occluded(&near, ox, oy, j as usize) {
                continue;
            }
            let (nx, ny) = (p.noise_m * gauss(hash64(h, 1, 0, 0)), p.noise_m * gauss(hash64(h, 2, 0, 0)));
            let mut stem = Stem::at(c * dx + s * dy + nx, -s * dx + c * dy + ny);
            stem.radius_m = st.r;
            stem.z_m = BREAST_HEIGHT_M;
            out.stems.push(stem);
        }
        out
    }
}

/// Baseline localizer: returns the dead-reckoned prior (the error of having no map).
#[derive(Debug, Default)]
pub struct OdometryOnly;

impl PoseLocalizer for OdometryOnly {
    fn name(&self) -> String {
        "odometry".into()
    }
    fn localize(&mut self, input: &LocalizeInput) -> PoseEstimate {
        match input.prior {
            Some(p) => {
                PoseEstimate::at(Pose2::from_deg(p.easting, p.northing, p.heading_deg.unwrap_or(f64::NAN)), 0, 0.0)
            }
            None => PoseEstimate::without(Status::NoFix),
        }
    }
}

/// Cheating localizer for tests: the true pose plus Gaussian noise of known sigma;
/// `too_few` below `min_stems` stems.
pub struct Oracle {
    truth: Vec<Pose2>,
    /// Position noise 1 sigma per axis, metres.
    pub sigma_m: f64,
    /// Heading noise 1 sigma, degrees.
    pub sigma_heading_deg: f64,
    /// Fewer detected stems than this give [`Status::TooFew`].
    pub min_stems: usize,
    /// Seed of the noise.
    pub seed: u64,
}

impl Oracle {
    /// An oracle that knows the poses of the path it will be run on.
    pub fn new(sigma_m: f64, sigma_heading_deg: f64, min_stems: usize, seed: u64) -> Oracle {
        Oracle { truth: Vec::new(), sigma_m, sigma_heading_deg, min_stems, seed }
    }
    /// The noise the oracle adds at pose `k`: `(de, dn, dheading)`.
    pub fn noise(&self, k: usize) -> (f64, f64, f64) {
        let h = hash64(self.seed, k as u64, 0, 0);
        (
            self.sigma_m * gauss(hash64(h, 1, 0, 0)),
            self.sigma_m * gauss(hash64(h, 2, 0, 0)),
            self.sigma_heading_deg * gauss(hash64(h, 3, 0, 0)),
        )
    }
}

impl PoseLocalizer for Oracle {
    fn name(&self) -> String {
        "oracle".into()
    }
    fn start_path(&mut self, path: &RobotPath) {
        self.truth = path.poses.clone();
    }
    fn localize(&mut self, input: &LocalizeInput) -> PoseEstimate {
        if input.stems.stems.len() < self.min_stems {
            return PoseEstimate::without(Status::TooFew);
        }
        let Some(t) = self.truth.get(input.pose_index) else {
            return PoseEstimate::without(Status::NoFix);
        };
        let (de, dn, dh) = self.noise(input.pose_index);
        PoseEstimate::at(Pose2::from_deg(t.e + de, t.n + dn, t.heading_deg() + dh), input.stems.stems.len(), 0.0)
    }
}
