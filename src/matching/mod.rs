//! Matching (thesis ch. 5 and the lost-in-space extension): stem map M + constellation S
//! (+ prior) -> a [`Fix`] with its uncertainty.
//!
//! 1. Build a [`Localizer`] once per map: the map k-d tree, and (lazily, or loaded from a
//!    file) the global pattern index.
//! 2. Check the input: fewer than `min_stems` finite stems -> `too_few`; an empty map, or a
//!    prior whose search box reaches no map tree -> `no_fix`.
//! 3. Match in one of three modes:
//!    - [`Mode::Thesis`]: grid of ICP starts over the box, best by mean error E, then the
//!      outlier loop of Table 6 (`search`, `robust`). The thesis always answers;
//!      here the estimate passes the density test of step 4 (`thesis.max_false_alarm` 1
//!      gives the thesis's rule).
//!    - [`Mode::Consensus`] (default with a prior): the pose in the box that puts the most
//!      stems within the gate of a tree, exhaustively, then least squares ([`consensus`]).
//!    - [`Mode::Global`] (default without a prior): quads of the scan looked up in the
//!      pattern index, votes, verification (`constellation`).
//! 4. Accept a solution (of any mode) only if its inliers are unlikely to be chance on
//!    this map at this place: a binomial false-alarm test on a density model, then (global
//!    mode) the same test on an empirical null of rotated copies of the scan refined at the
//!    same place, and a margin over the best copy ([`verify`]); otherwise `no_fix`, with the
//!    reason.
//! 5. Report the pose, its covariance from the inlier residuals, inlier pairs, quality and
//!    the runner-up ratio.
//!
//! # Conventions
//! - Robot frame: x forward, y left, metres; the robot is the origin of the stem map.
//! - World: easting, northing in metres in the map CRS (UTM).
//! - Heading: degrees counter-clockwise from east (the direction of the robot's x axis),
//!   reported in [0, 360). `world = R(heading) * [x, y] + [easting, northing]`.
//! - Covariance: 3x3 over (easting m, northing m, heading deg).
//! - `runner_up_ratio` (0..1, near 1 = ambiguous): consensus and global, inliers of the best
//!   *different* solution over the winner's; thesis, E of the winner over E of the best
//!   different solution.

pub mod cells;
pub mod consensus;
pub(crate) mod constellation;
pub mod geom;
pub(crate) mod grid_frame;
pub(crate) mod icp;
pub mod kd;
pub(crate) mod polish;
pub(crate) mod radius;
pub(crate) mod robust;
pub(crate) mod search;
pub mod synth;
pub mod trace;
pub mod verify;

use std::cell::RefCell;
use std::sync::OnceLock;
use web_time::Instant;

use serde::{Deserialize, Deserializer, Serialize};

use crate::error::{Error, Result};
use crate::map::{Constellation, StemMap};
pub use consensus::ConsensusParams;
pub use constellation::{GlobalIndex, GlobalParams, IndexParams};
use geom::{pose_covariance, Pose2, DEG};
use grid_frame::GridFrame;
pub use icp::IcpParams;
use kd::TreeIndex;
use radius::MapRadii;
pub use radius::RadiusParams;
pub use search::ThesisParams;
use verify::{
    chance_probability, false_alarm_with, pair_points, widen, Hypothesis, NullCache, Selection, REFINE_FREEDOM,
};

/// What a hypothesis must pass to be a fix.
#[derive(Debug, Clone, Copy)]
struct Limits {
    /// A stem within this of a tree is an inlier, metres.
    gate_m: f64,
    /// Fewest inliers.
    min_inliers: usize,
    /// The false-alarm probability must be below this (1 accepts all).
    max_false_alarm: f64,
    /// Pairs that are inliers by construction of the hypothesis.
    given: usize,
}

/// Thesis-mode stems contribute a covariance only with at least this many pairs.
const MIN_COV_PAIRS: usize = 3;

/// Which matcher runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Mode {
    /// The thesis's grid of ICP starts + Table 6 outlier loop (baseline).
    Thesis,
    /// Exhaustive consensus in the search box (default local mode).
    #[default]
    Consensus,
    /// Lost in space: no prior, the pattern index.
    Global,
}

/// Matching parameters (`canopus params matching`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MatchParams {
    /// Matcher used when a prior is given (default consensus). Without a prior: global.
    pub mode: Mode,
    /// Side of the square search box centred on the prior, metres (default 35).
    pub search_box_m: f64,
    /// Fewer finite stems than this -> `too_few` (default 4). Stems closer together than
    /// [`SAME_STEM_M`] count once; a map with fewer distinct trees gives `no_fix`.
    pub min_stems: usize,
    /// Narrowest spread of the stems across their main line, metres (default 0.5): the
    /// standard deviation along the minor principal axis of the distinct stems. A narrower
    /// scan (stems in one row, or all within a metre) gives `no_fix` in every mode: it
    /// fixes a pose at best along the row's pattern, and a plantation's rows repeat.
    pub min_spread_m: f64,
    /// Floor of the per-axis residual sigma used for the covariance, metres (default 0.05).
    pub min_sigma_m: f64,
    /// ICP settings (thesis mode).
    pub icp: IcpParams,
    /// Thesis-mode settings.
    pub thesis: ThesisParams,
    /// Consensus-mode settings.
    pub consensus: ConsensusParams,
    /// Global-mode settings.
    pub global: GlobalParams,
    /// Stem radii as evidence, in every mode (`radius`).
    pub stem_radius: RadiusParams,
}

impl Default for MatchParams {
    fn default() -> Self {
        MatchParams {
            mode: Mode::Consensus,
            search_box_m: 35.0,
            min_stems: 4,
            min_spread_m: 0.5,
            min_sigma_m: 0.05,
            icp: IcpParams::default(),
            thesis: ThesisParams::default(),
            consensus: ConsensusParams::default(),
            global: GlobalParams::default(),
            stem_radius: RadiusParams::default(),
        }
    }
}

impl MatchParams {
    /// Checks ranges; the error names the field.
    pub fn validate(&self) -> Result<()> {
        let pos = [
            ("search_box_m", self.search_box_m),
            ("thesis.step_m", self.thesis.step_m),
            ("thesis.heading_step_deg", self.thesis.heading_step_deg),
            ("thesis.match_distance_m", self.thesis.match_distance_m),
            ("consensus.gate_m", self.consensus.gate_m),
            ("consensus.sigma_box_k", self.consensus.sigma_box_k),
            ("consensus.min_half_box_m", self.consensus.min_half_box_m),
            ("global.gate_m", self.global.gate_m),
            ("global.index.max_side_m", self.global.index.max_side_m),
            ("global.index.quantum_m", self.global.index.quantum_m),
            ("global.index.max_quads_per_tree", self.global.index.max_quads_per_tree),
            ("global.vote_cell_m", self.global.vote_cell_m),
            ("global.vote_cell_deg", self.global.vote_cell_deg),
        ];
        for (name, v) in pos {
            if !(v.is_finite() && v > 0.0) {
                return Err(Error::param(None, format!("matching.{name} must be > 0, got {v}")));
            }
        }
        if !(self.min_spread_m.is_finite() && self.min_spread_m >= 0.0) {
            return Err(Error::param(None, format!("matching.min_spread_m must be >= 0, got {}", self.min_spread_m)));
        }
        if self.global.index.max_side_m / self.global.index.quantum_m > 255.0 {
            return Err(Error::param(None, "matching.global.index: max_side_m / quantum_m must be <= 255"));
        }
        let g = &self.global;
        if !((0.0..=1.0).contains(&g.deep_probe_fraction)
            && g.deep_probe_sigmas.is_finite()
            && g.deep_probe_sigmas >= 0.0)
        {
            return Err(Error::param(
                None,
                format!(
                    "matching.global: deep_probe_fraction must be in 0-1 and deep_probe_sigmas >= 0, got {} and {}",
                    g.deep_probe_fraction, g.deep_probe_sigmas
                ),
            ));
        }
        let c = &self.consensus;
        if c.max_stems != 0 && c.max_stems < c.min_inliers.max(self.min_stems) {
            return Err(Error::param(
                None,
                format!("matching.consensus.max_stems must be 0 or >= min_inliers and min_stems, got {}", c.max_stems),
            ));
        }
        if !(0.0..=1.0).contains(&self.icp.trim_fraction) {
            return Err(Error::param(None, "matching.icp.trim_fraction must be in 0..1"));
        }
        let r = self.stem_radius.max_ratio;
        if !(r.is_finite() && r > 1.0) {
            return Err(Error::param(None, format!("matching.stem_radius.max_ratio must be > 1, got {r}")));
        }
        Ok(())
    }
}

/// A prior pose: position, and heading if known (degrees, counter-clockwise from east).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Prior {
    /// Easting, metres.
    pub easting: f64,
    /// Northing, metres.
    pub northing: f64,
    /// Heading, degrees counter-clockwise from east.
    pub heading_deg: Option<f64>,
    /// 1-sigma uncertainty of the position relative to the map, metres, if known: consensus
    /// mode then searches a box of `consensus.sigma_box_k` sigmas instead of `search_box_m`.
    #[serde(default)]
    pub sigma_m: Option<f64>,
    /// 1-sigma uncertainty of the heading, degrees, if known: narrows consensus's heading window.
    #[serde(default)]
    pub heading_sigma_deg: Option<f64>,
}

impl Prior {
    /// A prior position (and heading) of unknown uncertainty.
    pub fn new(easting: f64, northing: f64, heading_deg: Option<f64>) -> Prior {
        Prior { easting, northing, heading_deg, sigma_m: None, heading_sigma_deg: None }
    }
    /// The same prior with 1-sigma uncertainties (metres, degrees).
    pub fn with_sigma(self, sigma_m: Option<f64>, heading_sigma_deg: Option<f64>) -> Prior {
        Prior { sigma_m, heading_sigma_deg, ..self }
    }
}

impl std::str::FromStr for Prior {
    type Err = String;
    /// Parses `E,N` or `E,N,HEADING`.
    fn from_str(s: &str) -> std::result::Result<Prior, String> {
        let parts: Vec<&str> = s.split(',').map(str::trim).collect();
        let num = |i: usize, what: &str| -> std::result::Result<f64, String> {
            let v: f64 = parts[i]
                .parse()
                .map_err(|_| format!("--prior: {what} '{}' is not a number (expected E,N[,HEADING])", parts[i]))?;
            v.is_finite().then_some(v).ok_or(format!("--prior: {what} must be finite"))
        };
        if !(2..=3).contains(&parts.len()) {
            return Err(format!("--prior '{s}': expected E,N or E,N,HEADING (metres, metres, degrees)"));
        }
        let heading = if parts.len() == 3 { Some(num(2, "heading")?) } else { None };
        Ok(Prior::new(num(0, "easting")?, num(1, "northing")?, heading))
    }
}

/// The outcome class of a fix.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Status {
    /// A pose was found (and, in consensus/global mode, passed the false-alarm test).
    Fix,
    /// No trustworthy pose; position fields are null.
    NoFix,
    /// Fewer stems than `min_stems`.
    TooFew,
}

impl Status {
    /// The CSV / JSON spelling: `fix`, `no_fix`, `too_few`.
    pub fn as_str(&self) -> &'static str {
        match self {
            Status::Fix => "fix",
            Status::NoFix => "no_fix",
            Status::TooFew => "too_few",
        }
    }
}

/// Writes a missing covariance as a 3x3 matrix of nulls (the shape a reader expects).
fn null_cov<S: serde::Serializer>(c: &Option<[[f64; 3]; 3]>, s: S) -> std::result::Result<S::Ok, S::Error> {
    c.unwrap_or([[f64::NAN; 3]; 3]).map(|r| r.map(|x| x.is_finite().then_some(x))).serialize(s)
}

/// Reads a covariance written as a matrix (a matrix with a null cell or `null` is none).
fn opt_cov<'de, D: Deserializer<'de>>(d: D) -> std::result::Result<Option<[[f64; 3]; 3]>, D::Error> {
    let v = Option::<[[Option<f64>; 3]; 3]>::deserialize(d)?;
    Ok(v.and_then(|m| m.iter().flatten().all(Option::is_some).then(|| m.map(|r| r.map(|x| x.unwrap_or(f64::NAN))))))
}

/// A position fix. The pose, its covariance and the fit figures are `None` (`null` in JSON)
/// without a pose.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Fix {
    /// fix | no_fix | too_few.
    pub status: Status,
    /// The matcher that produced it.
    pub mode: Mode,
    /// Robot (stem-map origin) easting, metres.
    pub easting: Option<f64>,
    /// Robot northing, metres.
    pub northing: Option<f64>,
    /// Heading, degrees counter-clockwise from east, [0, 360).
    pub heading_deg: Option<f64>,
    /// Covariance over (easting m, northing m, heading deg) from the inlier residuals.
    #[serde(serialize_with = "null_cov", deserialize_with = "opt_cov")]
    pub covariance: Option<[[f64; 3]; 3]>,
    /// RMS distance of the matched stems to their trees, metres.
    pub rmse_m: Option<f64>,
    /// Number of matched stems.
    pub matched: usize,
    /// Number of finite stems in the scan.
    pub n_stems: usize,
    /// `[stem index, tree index]` of the matched pairs (indices into the inputs).
    pub inliers: Vec<[usize; 2]>,
    /// 0..1: matched fraction times (1 - false-alarm probability); 0 without a fix.
    pub quality: f64,
    /// 0..1, near 1 = ambiguous; see the module docs.
    pub runner_up_ratio: f64,
    /// Binomial false-alarm probability of the solution (consensus, global); `None` in thesis
    /// mode.
    pub false_alarm: Option<f64>,
    /// Time spent, milliseconds.
    pub ms: f64,
    /// Why there is no fix (empty with a fix): `too few stems`, `empty map`, `no prior`, `no
    /// map tree near the prior`, `no candidate`, `too few inliers`, `chance (density)`,
    /// `chance (null)`, `search budget`; from the run pipeline, `prior too uncertain`.
    #[serde(default)]
    pub reason: String,
}

impl Fix {
    /// A fix with no pose.
    pub fn empty(status: Status, mode: Mode, n_stems: usize) -> Fix {
        Fix {
            status,
            mode,
            easting: None,
            northing: None,
            heading_deg: None,
            covariance: None,
            rmse_m: None,
            matched: 0,
            n_stems,
            inliers: Vec::new(),
            quality: 0.0,
            runner_up_ratio: 0.0,
            false_alarm: None,
            ms: 0.0,
            reason: String::new(),
        }
    }
    /// A fix with no pose and the reason why.
    pub fn refused(status: Status, mode: Mode, n_stems: usize, reason: &str) -> Fix {
        Fix { reason: reason.to_string(), ..Fix::empty(status, mode, n_stems) }
    }
    /// The pose, when the fix has one.
    pub fn pose(&self) -> Option<Pose2> {
        Some(Pose2::from_deg(self.easting?, self.northing?, self.heading_deg?))
    }
    /// The fix as one JSON line.
    pub fn to_json(&self) -> String {
        serde_json::to_string(self).expect("fix serialises")
    }
}

/// `Some(x)` when `x` is finite.
pub(crate) fn finite(x: f64) -> Option<f64> {
    x.is_finite().then_some(x)
}

/// One line: `fix at E 403829.12 N 3287412.55, heading 93.1 deg, 12 of 30 stems matched`, or
/// the status and the reason (`no_fix: too few inliers`).
impl std::fmt::Display for Fix {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match (self.status, self.pose()) {
            (Status::Fix, Some(p)) => write!(
                f,
                "fix at E {:.2} N {:.2}, heading {:.1} deg, {} of {} stems matched",
                p.e,
                p.n,
                self.heading_deg.unwrap_or(f64::NAN),
                self.matched,
                self.n_stems
            ),
            (s, _) => write!(f, "{}: {}", s.as_str(), self.reason),
        }
    }
}

/// Input stems after dropping non-finite ones: points and their original indices.
#[derive(Clone)]
struct Scan {
    pts: Vec<[f64; 2]>,
    ids: Vec<usize>,
    /// `ln` of each stem's radius, when it has one.
    ln_radius: Vec<Option<f64>>,
}

/// The map's trees with finite coordinates, as (easting, northing), and their indices in `map`.
pub(crate) fn finite_trees(map: &Constellation) -> (Vec<[f64; 2]>, Vec<usize>) {
    let finite = map.trees.iter().enumerate().filter(|(_, t)| t.easting.is_finite() && t.northing.is_finite());
    finite.map(|(i, t)| ([t.easting, t.northing], i)).unzip()
}

/// The stems with finite coordinates, as (x, y) in the robot frame, and their indices.
pub(crate) fn finite_stems(stems: &StemMap) -> (Vec<[f64; 2]>, Vec<usize>) {
    let finite = stems.stems.iter().enumerate().filter(|(_, s)| s.x.is_finite() && s.y.is_finite());
    finite.map(|(i, s)| ([s.x, s.y], i)).unzip()
}

/// How a scan's stems spread: the count of distinct stems and their spread across the main
/// line.
struct Spread {
    distinct: usize,
    /// Standard deviation along the minor principal axis of the distinct stems, m.
    minor_sd_m: f64,
}

impl Scan {
    /// The distinct stems (apart by at least [`SAME_STEM_M`]) and their minor principal
    /// spread.
    fn spread(&self) -> Spread {
        let kept = distinct_up_to(&self.pts, SAME_STEM_M, usize::MAX);
        let n = kept.len().max(1) as f64;
        let (mx, my) = (kept.iter().map(|p| p[0]).sum::<f64>() / n, kept.iter().map(|p| p[1]).sum::<f64>() / n);
        let (mut sxx, mut syy, mut sxy) = (0.0, 0.0, 0.0);
        for p in &kept {
            let (dx, dy) = (p[0] - mx, p[1] - my);
            (sxx, syy, sxy) = (sxx + dx * dx / n, syy + dy * dy / n, sxy + dx * dy / n);
        }
        // The smaller eigenvalue of the 2x2 covariance.
        let minor = 0.5 * (sxx + syy) - (0.25 * (sxx - syy).powi(2) + sxy * sxy).sqrt();
        Spread { distinct: kept.len(), minor_sd_m: minor.max(0.0).sqrt() }
    }

    fn new(stems: &StemMap) -> Scan {
        let (pts, ids) = finite_stems(stems);
        let ln_radius = ids.iter().map(|&i| radius::ln_radius(Some(stems.stems[i].radius_m))).collect();
        Scan { pts, ids, ln_radius }
    }
    fn reach(&self) -> f64 {
        self.pts.iter().map(|p| p[0].hypot(p[1])).fold(0.0, f64::max)
    }
    /// The `k` stems nearest the robot (all when `k` is 0 or at least their count), in their
    /// input order, with their input indices.
    fn nearest(&self, k: usize) -> Scan {
        if k == 0 || self.pts.len() <= k {
            return self.clone();
        }
        let mut order: Vec<usize> = (0..self.pts.len()).collect();
        let range = |i: &usize| self.pts[*i][0].hypot(self.pts[*i][1]);
        order.select_nth_unstable_by(k - 1, |a, b| range(a).total_cmp(&range(b)));
        order.truncate(k);
        order.sort_unstable();
        Scan {
            pts: order.iter().map(|&i| self.pts[i]).collect(),
            ids: order.iter().map(|&i| self.ids[i]).collect(),
            ln_radius: order.iter().map(|&i| self.ln_radius[i]).collect(),
        }
    }
}

/// Matches stem maps against one constellation; build once, reuse across poses.
pub struct Localizer {
    trees: TreeIndex,
    /// Constellation index of each internal tree (non-finite trees are dropped).
    tree_ids: Vec<usize>,
    epsg: u32,
    params: MatchParams,
    global: OnceLock<GlobalIndex>,
    /// The trees' stem radii, when the map carries enough of them.
    radii: Option<MapRadii>,
    /// Distinct trees of the map (apart by at least [`SAME_STEM_M`]), counted up to 64.
    distinct_trees: usize,
    /// The map's ground frame: the trees above are held in it, fixes go back onto the grid.
    frame: GridFrame,
}

/// Two stems, or two trees, closer than this (m) are one seen twice.
pub const SAME_STEM_M: f64 = 0.25;

/// The points at least `apart` from every earlier kept one, at most `cap` of them.
fn distinct_up_to(pts: &[[f64; 2]], apart: f64, cap: usize) -> Vec<[f64; 2]> {
    let mut kept: Vec<[f64; 2]> = Vec::new();
    for p in pts {
        if kept.len() == cap {
            break;
        }
        if !kept.iter().any(|q| (p[0] - q[0]).hypot(p[1] - q[1]) < apart) {
            kept.push(*p);
        }
    }
    kept
}

/// A gate wider than this fraction of the map's median tree spacing cannot tell a tree from
/// its neighbour: the global gate is capped there. Where the cap binds the map is dense for
/// the gate: chance hits are common, so the global mode also runs the null tail and bounds
/// its refinement work ([`Localizer::global_params`]). The consensus gate is the user's, set
/// for the map's error, up to [`CONSENSUS_GATE_SPACINGS`].
pub const GATE_PER_SPACING: f64 = 0.4;
/// A consensus gate of at least this many tree spacings is capped as the global gate is: on
/// a map of that density about half of all stems hold a tree at any pose (a uniform map's
/// median neighbour distance is where chance reaches 1/2), so counting cannot rank poses and
/// the search sweeps several times the arcs (Wild-Places V-04 with the 1 m default:
/// uncapped 286/288 right and 1.5x the time; capped 288/288). A gate below it is kept: on a
/// map with a 2 m error a 3 m gate is what finds the pose.
pub const CONSENSUS_GATE_SPACINGS: f64 = 1.0;
/// The refinement work bound on a map dense for the gate (`global.max_refine_work`): about
/// 0.1 s for a 150-200-stem frame that matches nowhere (Wild-Places V-04).
pub const DENSE_REFINE_WORK: usize = 60_000;

impl std::fmt::Debug for Localizer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Localizer({} trees, index built: {})", self.trees.len(), self.global.get().is_some())
    }
}

impl Localizer {
    /// Builds the map k-d tree (trees with non-finite coordinates are ignored) after
    /// checking `params` ([`MatchParams::validate`]; the error names the field).
    pub fn new(map: &Constellation, params: &MatchParams) -> Result<Localizer> {
        params.validate()?;
        let (grid, tree_ids) = finite_trees(map);
        let epsg = map.crs.map(|c| c.epsg()).unwrap_or(0);
        let frame = GridFrame::of(epsg, &grid);
        let pts: Vec<[f64; 2]> = grid.into_iter().map(|p| frame.to_ground(p)).collect();
        let distinct_trees = distinct_up_to(&pts, SAME_STEM_M, 64).len();
        let trees = TreeIndex::new(pts);
        let radii = MapRadii::new(tree_ids.iter().map(|&i| map.trees[i].stem_radius_m), &params.stem_radius);
        Ok(Localizer {
            trees,
            tree_ids,
            epsg,
            params: params.clone(),
            global: OnceLock::new(),
            radii,
            distinct_trees,
            frame,
        })
    }

    /// A localizer over the trees of a loaded global index (no rebuild), after checking
    /// `params` as [`Localizer::new`] does.
    pub fn from_index(index: GlobalIndex, params: &MatchParams) -> Result<Localizer> {
        params.validate()?;
        let pts = index.trees.clone();
        let global = OnceLock::new();
        let epsg = index.epsg;
        let radii = MapRadii::new(index.radii.iter().map(|&r| Some(f64::from(r))), &params.stem_radius);
        let _ = global.set(index);
        let trees = TreeIndex::new(pts.clone());
        let (tree_ids, distinct_trees) = ((0..pts.len()).collect(), distinct_up_to(&pts, SAME_STEM_M, 64).len());
        let frame = GridFrame::of(epsg, &pts);
        Ok(Localizer { tree_ids, trees, epsg, params: params.clone(), global, radii, distinct_trees, frame })
    }

    /// The parameters in use.
    pub fn params(&self) -> &MatchParams {
        &self.params
    }

    /// Median distance between neighbouring map trees, metres.
    pub fn spacing_m(&self) -> f64 {
        self.trees.spacing()
    }

    /// `gate` capped at [`GATE_PER_SPACING`] of the map's tree spacing.
    pub fn gate_for(&self, gate: f64) -> f64 {
        gate.min(GATE_PER_SPACING * self.trees.spacing())
    }

    /// The consensus gate for this map: the user's (set for the map's error), unless it is
    /// at least the tree spacing ([`CONSENSUS_GATE_SPACINGS`]); then the global cap.
    pub fn consensus_gate(&self) -> f64 {
        let g = self.params.consensus.gate_m;
        if g >= CONSENSUS_GATE_SPACINGS * self.trees.spacing() {
            self.gate_for(g)
        } else {
            g
        }
    }

    /// Number of map trees used.
    pub fn n_trees(&self) -> usize {
        self.trees.len()
    }

    /// Grid metres per ground metre at the map's centre (1 for UTM and maps without a CRS).
    pub fn grid_scale(&self) -> f64 {
        self.frame.k()
    }

    /// The EPSG code of the map's CRS, when it has one.
    pub fn epsg(&self) -> Option<u32> {
        (self.epsg != 0).then_some(self.epsg)
    }

    /// Easting and northing of the map's tree `index` (the index a fix's `inliers` give);
    /// none for a tree the matcher does not use (non-finite coordinates) or out of range.
    pub fn tree_position(&self, index: usize) -> Option<[f64; 2]> {
        let k = self.tree_ids.binary_search(&index).ok()?;
        self.trees.points().get(k).map(|&p| self.frame.to_grid(p))
    }

    /// The global index, built on first use.
    pub fn global_index(&self) -> &GlobalIndex {
        self.global.get_or_init(|| GlobalIndex::build(self.trees.points(), self.epsg, &self.params.global.index))
    }

    /// Localizes with the configured mode (global when `prior` is `None`).
    pub fn localize(&self, stems: &StemMap, prior: Option<&Prior>) -> Fix {
        let mode = if prior.is_none() { Mode::Global } else { self.params.mode };
        self.localize_with(stems, prior, mode)
    }

    /// Localizes with an explicit mode; a local mode without a prior gives `no_fix`.
    pub fn localize_with(&self, stems: &StemMap, prior: Option<&Prior>, mode: Mode) -> Fix {
        self.localize_tracked(stems, prior, mode, None)
    }

    /// [`Localizer::localize_with`] where the caller gates the fix again: consensus then
    /// accepts false-alarm probabilities below `max_false_alarm` instead of
    /// `consensus.max_false_alarm` (a tracking filter, whose innovation test rejects a fix
    /// far from its prediction, passes its own).
    pub fn localize_tracked(
        &self,
        stems: &StemMap,
        prior: Option<&Prior>,
        mode: Mode,
        max_false_alarm: Option<f64>,
    ) -> Fix {
        let t0 = Instant::now();
        let scan = Scan::new(stems);
        let mut fix = if self.frame.is_identity() {
            self.dispatch(&scan, prior, mode, max_false_alarm)
        } else {
            let prior = prior.map(|p| self.frame.prior_to_ground(p));
            self.frame.fix_to_grid(self.dispatch(&scan, prior.as_ref(), mode, max_false_alarm))
        };
        fix.ms = t0.elapsed().as_secs_f64() * 1e3;
        fix
    }

    fn dispatch(&self, scan: &Scan, prior: Option<&Prior>, mode: Mode, max_false_alarm: Option<f64>) -> Fix {
        let n = scan.pts.len();
        let spread = scan.spread();
        if n < self.params.min_stems.max(1) || spread.distinct < self.params.min_stems {
            return Fix::refused(Status::TooFew, mode, n, "too few stems");
        }
        if spread.minor_sd_m < self.params.min_spread_m {
            return Fix::refused(Status::NoFix, mode, n, "degenerate stems: in one row or one spot");
        }
        if self.trees.is_empty() {
            return Fix::refused(Status::NoFix, mode, n, "empty map");
        }
        if self.distinct_trees < self.params.min_stems {
            return Fix::refused(Status::NoFix, mode, n, "fewer distinct map trees than min_stems");
        }
        if mode == Mode::Global {
            return self.global_fix(scan);
        }
        let Some(prior) = prior.filter(|p| p.easting.is_finite() && p.northing.is_finite()) else {
            return Fix::refused(Status::NoFix, mode, n, "no prior");
        };
        let half = self.params.search_box_m / 2.0;
        let reach = half * std::f64::consts::SQRT_2 + scan.reach() + self.params.consensus.gate_m;
        if self.trees.count_within([prior.easting, prior.northing], reach) == 0 {
            return Fix::refused(Status::NoFix, mode, n, "no map tree near the prior");
        }
        match mode {
            Mode::Thesis => self.thesis_fix(scan, prior, max_false_alarm),
            _ => self.consensus_fix(scan, prior, max_false_alarm),
        }
    }

    fn thesis_fix(&self, scan: &Scan, prior: &Prior, max_false_alarm: Option<f64>) -> Fix {
        let p = &self.params;
        let starts = search::grid_starts([prior.easting, prior.northing], prior.heading_deg, p.search_box_m, &p.thesis);
        let (best, all) = search::best_start(&self.trees, &scan.pts, &starts, &p.icp);
        let Some(best) = best else {
            return Fix::empty(Status::NoFix, Mode::Thesis, scan.pts.len());
        };
        let rob = robust::outlier_loop(&self.trees, &scan.pts, best.clone(), &p.icp, &p.thesis);
        let r = &rob.result;
        let pairs: Vec<[usize; 2]> = rob
            .kept
            .iter()
            .zip(r.nearest.iter().zip(&r.dist))
            .filter(|(_, (_, d))| **d <= p.thesis.match_distance_m)
            .map(|(&s, (&t, _))| [s, t as usize])
            .collect();
        let kept_pairs: Vec<[usize; 2]> = rob.kept.iter().zip(&r.nearest).map(|(&s, &t)| [s, t as usize]).collect();
        let rmse = (r.dist.iter().map(|d| d * d).sum::<f64>() / r.dist.len().max(1) as f64).sqrt();
        let runner = all
            .iter()
            .filter(|x| x.pose.distance(&best.pose) > verify::SAME_SOLUTION_M)
            .map(|x| x.mean_error)
            .fold(f64::INFINITY, f64::min);
        let ratio = if runner.is_finite() && runner > 0.0 { (best.mean_error / runner).min(1.0) } else { 0.0 };
        let (verdict, fa) = self.thesis_verdict(scan, prior, &r.pose, &pairs, max_false_alarm);
        if let Err(why) = verdict {
            let mut f = Fix::refused(Status::NoFix, Mode::Thesis, scan.pts.len(), why);
            (f.matched, f.false_alarm, f.runner_up_ratio) = (pairs.len(), finite(fa), ratio);
            return f;
        }
        let mut fix = self.make_fix(Status::Fix, Mode::Thesis, scan, &r.pose, &pairs, &kept_pairs, rmse);
        fix.runner_up_ratio = ratio;
        fix.false_alarm = finite(fa);
        fix.quality = (1.0 - fa) * pairs.len() as f64 / scan.pts.len() as f64;
        fix
    }

    /// The thesis estimate's test: its `pairs` within the match distance, against the
    /// density model over the poses of the box and heading range (as consensus), with
    /// `max_false_alarm` in place of `thesis.max_false_alarm` when given.
    fn thesis_verdict(
        &self,
        scan: &Scan,
        prior: &Prior,
        pose: &Pose2,
        pairs: &[[usize; 2]],
        max_false_alarm: Option<f64>,
    ) -> (std::result::Result<(), &'static str>, f64) {
        let t = &self.params.thesis;
        let max_fa = max_false_alarm.unwrap_or(t.max_false_alarm);
        let gate = t.match_distance_m;
        let heading = prior.heading_deg.map(|h| (h.to_radians(), t.heading_range_deg.to_radians()));
        let region = consensus::Region {
            centre: [prior.easting, prior.northing],
            half_m: self.params.search_box_m / 2.0,
            heading,
        };
        let hyps = consensus::effective_hypotheses(&region, &scan.pts, gate);
        let p0 = chance_probability(&self.trees, pose, scan.reach(), gate);
        let fa = false_alarm_with(scan.pts.len(), pairs.len(), 0, p0, hyps, self.radius_evidence(scan, pairs));
        if max_fa >= 1.0 {
            // The thesis's rule: an estimate whatever its chance.
            return (Ok(()), fa);
        }
        (self.cheap_verdict(pairs.len(), t.min_inliers, max_fa, fa), fa)
    }

    /// The log p-value under chance of the girths of `pairs` ([`radius`]), when the map and
    /// enough of the paired stems carry radii.
    fn radius_evidence(&self, scan: &Scan, pairs: &[[usize; 2]]) -> Option<f64> {
        self.radii.as_ref()?.evidence(&scan.ln_radius, pairs).map(|e| e.2)
    }

    fn consensus_fix(&self, all: &Scan, prior: &Prior, max_false_alarm: Option<f64>) -> Fix {
        let p = &ConsensusParams { gate_m: self.consensus_gate(), ..self.params.consensus.clone() };
        let near = &all.nearest(p.max_stems);
        let region = consensus::region(prior, self.params.search_box_m, p);
        let mut out = consensus::consensus(&self.trees, &near.pts, &region, p);
        if near.pts.len() < all.pts.len() {
            // The search ran on the nearest stems; every stem tests its answer. On a dense
            // map a wrong pose can hold nearly all of the nearest stems and far fewer of all.
            out.selection =
                verify::reselect(&self.trees, &all.pts, &out.selection, p.gate_m, |q| region.contains(q, p.gate_m));
            // The far stems were not searched: a heading a little off moves them by a gate.
            if let Some(b) = out.selection.best.as_mut() {
                let w = widen(&self.trees, &all.pts, b, p.gate_m);
                if region.contains(&w.pose, p.gate_m) {
                    *b = w;
                }
            }
        }
        if let Some(best) = out.selection.best.as_mut() {
            self.polish(all, best, p.gate_m, p.polish_rounds);
        }
        let hyps = consensus::effective_hypotheses(&region, &all.pts, p.gate_m);
        let limits = Limits {
            gate_m: p.gate_m,
            min_inliers: p.min_inliers,
            max_false_alarm: max_false_alarm.unwrap_or(p.max_false_alarm),
            given: 0,
        };
        self.accept(all, Mode::Consensus, &out.selection, hyps, limits, None)
    }

    /// The robust final fit of `h` on its own pairs ([`polish::polish`]).
    fn polish(&self, scan: &Scan, h: &mut Hypothesis, gate: f64, rounds: usize) {
        let (src, dst) = pair_points(&self.trees, &scan.pts, &h.inliers);
        h.pose = polish::polish(&h.pose, &src, &dst, gate, rounds);
        h.rmse_m = geom::fit_rmse(&h.pose, &src, &dst);
    }

    /// The global parameters for this map: the gate capped by the tree spacing, and on a map
    /// dense for the gate (the cap binds) the null tail on and the work bound at most
    /// [`DENSE_REFINE_WORK`].
    pub fn global_params(&self) -> GlobalParams {
        let g = &self.params.global;
        let gate_m = self.gate_for(g.gate_m);
        if gate_m >= g.gate_m {
            return GlobalParams { gate_m, ..g.clone() };
        }
        GlobalParams { gate_m, null_tail: true, max_refine_work: g.max_refine_work.min(DENSE_REFINE_WORK), ..g.clone() }
    }

    fn global_fix(&self, scan: &Scan) -> Fix {
        let p = &self.global_params();
        let limits =
            Limits { gate_m: p.gate_m, min_inliers: p.min_inliers, max_false_alarm: p.max_false_alarm, given: 4 };
        // Each pattern match is refined before it is tested: the multiplicity counts the
        // poses the refinement can choose among too.
        let nulls = RefCell::new(NullCache::new(p.null_tail));
        let good = |h: &mut Hypothesis, hyps: usize| {
            self.test(scan, h, hyps.saturating_mul(REFINE_FREEDOM), limits, Some(&nulls)).0.is_ok()
        };
        let give_up = || nulls.borrow().exhausted();
        let out = constellation::solve::solve(self.global_index(), &self.trees, &scan.pts, p, &good, &give_up);
        let hyps = out.hypotheses.saturating_mul(REFINE_FREEDOM);
        self.accept(scan, Mode::Global, &out.selection, hyps, limits, Some(&nulls))
    }

    /// The acceptance test ([`Limits`]) and the fix.
    fn accept(
        &self,
        scan: &Scan,
        mode: Mode,
        sel: &Selection,
        hyps: usize,
        limits: Limits,
        nulls: Option<&RefCell<NullCache>>,
    ) -> Fix {
        let n = scan.pts.len();
        let Some(mut best) = sel.best.clone() else {
            return Fix::refused(Status::NoFix, mode, n, "no candidate");
        };
        // The runner-up's place is where chance did best after the winner: its copies join
        // the null (module docs of `verify`, step 4), unless the runner-up is so far behind
        // that its copies could not matter.
        if let (Some(r), Some(c)) = (sel.runner_up.as_ref(), nulls) {
            if r.inliers.len() as f64 >= RUNNER_UP_NULL_RATIO * best.inliers.len() as f64 {
                let _ = c.borrow_mut().get(&self.trees, &scan.pts, r, limits.gate_m);
            }
        }
        let (verdict, fa) = self.test(scan, &mut best, hyps, limits, nulls);
        let k = best.inliers.len();
        let ratio = sel.runner_up.as_ref().map_or(0.0, |r| r.inliers.len() as f64 / k.max(1) as f64);
        if let Err(why) = verdict {
            let mut f = Fix::refused(Status::NoFix, mode, n, why);
            (f.matched, f.false_alarm, f.runner_up_ratio) = (k, finite(fa), ratio);
            return f;
        }
        let mut f = self.hypothesis_fix(scan, mode, &best);
        f.false_alarm = finite(fa);
        f.runner_up_ratio = ratio;
        f.quality = (1.0 - fa) * k as f64 / n as f64;
        f
    }

    /// The acceptance test of the module docs, step 4: `Ok` or the reason of the refusal, and
    /// the false-alarm probability. The density model runs first; with `nulls` (global mode,
    /// which searches the whole map), a hypothesis that passes it is widened ([`widen`], which
    /// may replace it by a better one) and tested against the empirical null of its place.
    /// Consensus searches only the prior's box and heading window, where the density model
    /// holds (the null's other headings are poses it could not pick).
    fn test(
        &self,
        scan: &Scan,
        h: &mut Hypothesis,
        hyps: usize,
        limits: Limits,
        nulls: Option<&RefCell<NullCache>>,
    ) -> (std::result::Result<(), &'static str>, f64) {
        let with_null = nulls.is_some();
        let Limits { gate_m: gate, min_inliers: min_inl, max_false_alarm: max_fa, given } = limits;
        let n = scan.pts.len();
        let p0 = chance_probability(&self.trees, &h.pose, scan.reach(), gate);
        let fa = false_alarm_with(n, h.inliers.len(), given, p0, hyps, self.radius_evidence(scan, &h.inliers));
        if max_fa >= 1.0 || fa >= max_fa || !with_null {
            return (self.cheap_verdict(h.inliers.len(), min_inl, max_fa, fa), fa);
        }
        let mut nulls = nulls.expect("with_null").borrow_mut();
        let Some(null) = nulls.get(&self.trees, &scan.pts, h, gate) else {
            return (Err("search budget"), fa);
        };
        *h = widen(&self.trees, &scan.pts, h, gate);
        let k = h.inliers.len();
        let ln_radius = self.radius_evidence(scan, &h.inliers);
        let fa = false_alarm_with(n, k, given, p0, hyps, ln_radius);
        if let Err(why) = self.cheap_verdict(k, min_inl, max_fa, fa) {
            return (Err(why), fa);
        }
        let fa = if nulls.tail { fa.max(false_alarm_with(n, k, given, null.p0(n), hyps, ln_radius)) } else { fa };
        if fa >= max_fa || !null.beaten_by(k) || !nulls.beaten_everywhere_by(&h.pose, k) {
            return (Err("chance (null)"), fa);
        }
        (Ok(()), fa)
    }

    /// The verdict of the inlier count and the density model alone (all a forced answer,
    /// `max_false_alarm >= 1`, asks).
    fn cheap_verdict(&self, k: usize, min_inl: usize, max_fa: f64, fa: f64) -> std::result::Result<(), &'static str> {
        if k < min_inl.max(3) {
            Err("too few inliers")
        } else if max_fa < 1.0 && fa >= max_fa {
            Err("chance (density)")
        } else {
            Ok(())
        }
    }

    fn hypothesis_fix(&self, scan: &Scan, mode: Mode, h: &Hypothesis) -> Fix {
        self.make_fix(Status::Fix, mode, scan, &h.pose, &h.inliers, &h.inliers, h.rmse_m)
    }

    /// Assembles a fix; `cov_pairs` are the pairs the covariance is computed from.
    #[allow(clippy::too_many_arguments)]
    fn make_fix(
        &self,
        status: Status,
        mode: Mode,
        scan: &Scan,
        pose: &Pose2,
        pairs: &[[usize; 2]],
        cov_pairs: &[[usize; 2]],
        rmse_m: f64,
    ) -> Fix {
        let mut f = Fix::empty(status, mode, scan.pts.len());
        f.easting = Some(pose.e);
        f.northing = Some(pose.n);
        f.heading_deg = Some((pose.theta * DEG).rem_euclid(360.0));
        if cov_pairs.len() >= MIN_COV_PAIRS {
            let (src, dst) = pair_points(&self.trees, &scan.pts, cov_pairs);
            if let Some(c) = pose_covariance(pose, &src, &dst, self.params.min_sigma_m) {
                f.covariance = Some(c);
            }
        }
        f.rmse_m = finite(rmse_m);
        f.matched = pairs.len();
        f.inliers = pairs.iter().map(|p| [scan.ids[p[0]], self.tree_ids[p[1]]]).collect();
        f
    }
}

/// Global mode adds the runner-up's place to the empirical null when the runner-up holds at
/// least this fraction of the winner's inliers. Below it a rotated copy there would need
/// twice the runner-up's inliers to refuse the winner ([`verify::NULL_MARGIN`] 1.5), a
/// better hypothesis than any the search found at that place.
pub const RUNNER_UP_NULL_RATIO: f64 = 1.0 / 3.0;

/// One-shot convenience: builds a [`Localizer`] and localizes one stem map (an error when
/// `params` are out of range).
pub fn localize(map: &Constellation, stems: &StemMap, prior: Option<&Prior>, params: &MatchParams) -> Result<Fix> {
    Ok(Localizer::new(map, params)?.localize(stems, prior))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::{MapTree, Stem};
    use proptest::prelude::*;

    /// A 60 x 60 m jittered forest at UTM-like coordinates.
    fn forest() -> Constellation {
        let mut trees = Vec::new();
        let mut x = 99u64;
        let mut next = || {
            x = x.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (x >> 11) as f64 / (1u64 << 53) as f64
        };
        for _ in 0..130 {
            trees.push(MapTree::at(400_000.0 + next() * 60.0, 3_000_000.0 + next() * 60.0));
        }
        Constellation { crs: None, trees }
    }

    fn scan_of(map: &Constellation, truth: &Pose2, radius: f64) -> StemMap {
        let stems = map
            .trees
            .iter()
            .filter(|t| (t.easting - truth.e).hypot(t.northing - truth.n) < radius)
            .map(|t| {
                let l = truth.inverse_apply([t.easting, t.northing]);
                Stem::at(l[0], l[1])
            })
            .collect();
        StemMap { stems }
    }

    fn prior_of(t: &Pose2, de: f64, dn: f64) -> Prior {
        Prior::new(t.e + de, t.n + dn, Some(t.theta.to_degrees() + 15.0))
    }

    #[test]
    fn every_mode_fixes_an_exact_scan() {
        let map = forest();
        let truth = Pose2::new(400_031.0, 3_000_029.0, 0.7);
        let stems = scan_of(&map, &truth, 14.0);
        let loc = Localizer::new(&map, &MatchParams::default()).unwrap();
        for mode in [Mode::Thesis, Mode::Consensus, Mode::Global] {
            let f = loc.localize_with(&stems, Some(&prior_of(&truth, 6.0, -7.0)), mode);
            assert_eq!(f.status, Status::Fix, "{mode:?}: {} {f:?}", f.reason);
            let pose = f.pose().unwrap();
            assert!(pose.distance(&truth) < 1e-6, "{mode:?} {f:?}");
            assert!(pose.heading_diff(&truth) < 1e-6);
            assert_eq!(f.matched, stems.stems.len());
            assert!(f.covariance.unwrap()[0][0] > 0.0 && f.quality > 0.5);
        }
    }

    #[test]
    fn too_few_stems_is_a_status_in_every_mode() {
        let map = forest();
        let truth = Pose2::new(400_031.0, 3_000_029.0, 0.7);
        let mut stems = scan_of(&map, &truth, 14.0);
        stems.stems.truncate(3);
        let loc = Localizer::new(&map, &MatchParams::default()).unwrap();
        for mode in [Mode::Thesis, Mode::Consensus, Mode::Global] {
            let f = loc.localize_with(&stems, Some(&prior_of(&truth, 0.0, 0.0)), mode);
            assert_eq!(f.status, Status::TooFew);
            assert!(f.easting.is_none() && f.pose().is_none());
        }
        // Non-finite stems do not count.
        stems.stems.push(Stem::at(f64::NAN, 1.0));
        assert_eq!(loc.localize(&stems, None).status, Status::TooFew);
    }

    #[test]
    fn empty_map_and_far_prior_give_no_fix() {
        let truth = Pose2::new(400_031.0, 3_000_029.0, 0.7);
        let stems = scan_of(&forest(), &truth, 14.0);
        let empty = Constellation { crs: None, trees: vec![] };
        let loc = Localizer::new(&empty, &MatchParams::default()).unwrap();
        for mode in [Mode::Thesis, Mode::Consensus, Mode::Global] {
            assert_eq!(loc.localize_with(&stems, Some(&prior_of(&truth, 0.0, 0.0)), mode).status, Status::NoFix);
        }
        let loc = Localizer::new(&forest(), &MatchParams::default()).unwrap();
        for mode in [Mode::Thesis, Mode::Consensus] {
            let f = loc.localize_with(&stems, Some(&prior_of(&truth, 50_000.0, 0.0)), mode);
            assert_eq!(f.status, Status::NoFix);
            // A local mode without a prior.
            assert_eq!(loc.localize_with(&stems, None, mode).status, Status::NoFix);
        }
    }

    #[test]
    fn random_stems_give_no_fix_in_every_mode() {
        let map = forest();
        let stems = StemMap {
            stems: (0..12).map(|k| Stem::at((k as f64 * 7.3) % 20.0 - 10.0, (k as f64 * 3.1) % 17.0 - 8.0)).collect(),
        };
        let loc = Localizer::new(&map, &MatchParams::default()).unwrap();
        let prior = Prior::new(400_030.0, 3_000_030.0, None);
        let c = loc.localize(&stems, Some(&prior));
        assert_eq!(c.status, Status::NoFix, "{c:?}");
        assert_eq!(loc.localize(&stems, None).status, Status::NoFix);
        let t = loc.localize_with(&stems, Some(&prior), Mode::Thesis);
        assert_eq!(t.status, Status::NoFix, "{t:?}");
        assert!(t.reason.starts_with("chance") || t.reason == "too few inliers", "{}", t.reason);
        // The thesis's own rule answers anyway.
        let mut forced = MatchParams::default();
        forced.thesis.max_false_alarm = 1.0;
        let f = Localizer::new(&map, &forced).unwrap().localize_with(&stems, Some(&prior), Mode::Thesis);
        assert_eq!(f.status, Status::Fix);
    }

    #[test]
    fn collinear_and_duplicated_stems_never_panic() {
        let map = forest();
        let loc = Localizer::new(&map, &MatchParams::default()).unwrap();
        let line = StemMap { stems: (0..8).map(|k| Stem::at(k as f64 * 2.0, 0.0)).collect() };
        let dup = StemMap { stems: vec![Stem::at(3.0, 4.0); 10] };
        let prior = Prior::new(400_030.0, 3_000_030.0, Some(0.0));
        // A row of stems is degenerate (no fix); ten copies of one stem are one stem (too few).
        for (stems, want) in [(&line, Status::NoFix), (&dup, Status::TooFew)] {
            for mode in [Mode::Thesis, Mode::Consensus, Mode::Global] {
                let f = loc.localize_with(stems, Some(&prior), mode);
                assert_eq!(f.status, want, "{mode:?}: {f}");
                assert!(f.to_json().contains("\"status\""));
            }
        }
        // Duplicates of a real scan still fix exactly; each tree is matched once.
        let truth = Pose2::new(400_031.0, 3_000_029.0, 0.7);
        let mut stems = scan_of(&map, &truth, 14.0);
        let extra = stems.stems.clone();
        stems.stems.extend(extra);
        let f = loc.localize(&stems, Some(&prior_of(&truth, 3.0, 3.0)));
        assert_eq!(f.status, Status::Fix);
        assert!(f.pose().unwrap().distance(&truth) < 1e-6);
        assert_eq!(f.matched * 2, stems.stems.len());
    }

    #[test]
    fn fix_json_round_trips_with_nulls() {
        let f = Fix::empty(Status::NoFix, Mode::Global, 5);
        let j = f.to_json();
        assert!(j.contains("\"status\":\"no_fix\"") && j.contains("\"easting\":null"), "{j}");
        assert!(j.contains("\"covariance\":[[null,null,null],[null,null,null],[null,null,null]]"), "{j}");
        let back: Fix = serde_json::from_str(&j).unwrap();
        assert_eq!(back, f);
        let mut with = Fix::empty(Status::Fix, Mode::Global, 5);
        (with.easting, with.northing, with.heading_deg) = (Some(1.5), Some(-2.0), Some(90.0));
        with.covariance = Some([[0.01, 0.0, 0.0], [0.0, 0.01, 0.0], [0.0, 0.0, 0.2]]);
        let back: Fix = serde_json::from_str(&with.to_json()).unwrap();
        assert_eq!(back, with);
        assert_eq!(back.pose(), Some(Pose2::from_deg(1.5, -2.0, 90.0)));
        assert_eq!(with.to_string(), "fix at E 1.50 N -2.00, heading 90.0 deg, 0 of 5 stems matched");
        assert_eq!(Fix::refused(Status::NoFix, Mode::Global, 5, "no candidate").to_string(), "no_fix: no candidate");
    }

    #[test]
    fn prior_parsing_and_param_validation() {
        let p: Prior = "400000.5,3000000,45".parse().unwrap();
        assert_eq!(p.heading_deg, Some(45.0));
        assert!("1,2".parse::<Prior>().unwrap().heading_deg.is_none());
        assert!("1".parse::<Prior>().unwrap_err().contains("expected E,N"));
        assert!("1,x".parse::<Prior>().unwrap_err().contains("northing"));
        let bad = MatchParams { search_box_m: -1.0, ..MatchParams::default() };
        assert!(bad.validate().unwrap_err().to_string().contains("search_box_m"));
        let mut deep = MatchParams::default();
        deep.global.deep_probe_fraction = 1.5;
        assert!(deep.validate().unwrap_err().to_string().contains("deep_probe_fraction"));
        let mut r = MatchParams::default();
        r.stem_radius.max_ratio = 0.5;
        assert!(r.validate().unwrap_err().to_string().contains("stem_radius.max_ratio"));
        assert!(MatchParams::default().validate().is_ok());
        let zero_gate =
            MatchParams { global: GlobalParams { gate_m: 0.0, ..Default::default() }, ..Default::default() };
        let e = Localizer::new(&forest(), &zero_gate).unwrap_err().to_string();
        assert!(e.contains("global.gate_m"), "{e}");
        let e = crate::params::from_json::<MatchParams>("{\"serch_box_m\": 3}").unwrap_err();
        assert!(e.contains("serch_box_m"));
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(24))]
        #[test]
        fn icp_and_consensus_recover_random_transforms(
            de in -8.0f64..8.0, dn in -8.0f64..8.0, th in -3.1f64..3.1,
            px in 20.0f64..40.0, py in 20.0f64..40.0,
        ) {
            let map = forest();
            let truth = Pose2::new(400_000.0 + px, 3_000_000.0 + py, th);
            let stems = scan_of(&map, &truth, 13.0);
            prop_assume!(stems.stems.len() >= 6);
            let loc = Localizer::new(&map, &MatchParams::default()).unwrap();
            let prior = Prior::new(truth.e + de, truth.n + dn, None);
            let c = loc.localize_with(&stems, Some(&prior), Mode::Consensus);
            prop_assert_eq!(c.status, Status::Fix);
            prop_assert!(c.pose().unwrap().distance(&truth) < 1e-6);
            // ICP from a start near the truth converges exactly.
            let pts: Vec<[f64; 2]> = stems.stems.iter().map(|s| [s.x, s.y]).collect();
            let start = Pose2::new(truth.e + de * 0.05, truth.n + dn * 0.05, th + 0.02);
            let r = icp::icp(&loc.trees, &pts, start, &IcpParams::default());
            prop_assert!(r.pose.distance(&truth) < 1e-9 && r.pose.heading_diff(&truth) < 1e-9);
        }
    }
}
