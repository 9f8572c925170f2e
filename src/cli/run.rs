//! `canopus run`: localize a run (frames of stems + odometry) against a map, frame by frame.

use std::path::PathBuf;

use clap::Args;

use canopus::matching::Localizer;
use canopus::matching::{MatchParams, Prior};
use canopus::ros2::bag::{read_bag, BagParams, BagRun, BagTopics};
use canopus::ros2::bag_out::{write_run_bag, OutputFrame};
use canopus::run::odometry::{dead_reckon, drifted, DriftParams};
use canopus::run::pipeline::{localize_run, FrameResult, RunParams};
use canopus::run::{merge, report, simulated, stem_folder, treeloc};
use canopus::{Error, Result};

use super::localize::load_localizer;
use super::rerun_args::RerunArgs;

/// Arguments of `canopus run`.
#[derive(Debug, Args)]
pub struct RunArgs {
    /// Map: .csv, .geojson, .gpkg or .idx. Without it, `--map-frames` builds one from the run.
    #[arg(long)]
    pub map: Option<PathBuf>,
    /// Build the map from these frames of the run itself, A..B (their stems moved by their true
    /// poses and merged): a map from one traversal, for evaluation.
    #[arg(long)]
    pub map_frames: Option<String>,
    /// The run folder, one of: `trajectory.txt` + `TreeManagerState_<i>.csv` (RealtimeTrees /
    /// TreeLoc++); `odometry.csv` + `stems/*.csv` [+ `truth.csv`] (stem maps with their
    /// odometry); a `canopus synth` world folder with `scans/` (its first path's scans, stems
    /// by the stem pipeline).
    #[arg(long, required_unless_present = "bag", conflicts_with = "bag")]
    pub run: Option<PathBuf>,
    /// A ROS 2 bag (MCAP) instead of a run folder: its PointCloud2 frames (raw points through
    /// the stem pipeline, or stem detections when the cloud has a `radius` field), odometry,
    /// TF mount and ground truth (README "On the robot"). Also writes OUT/canopus.mcap.
    #[arg(long)]
    pub bag: Option<PathBuf>,
    /// The bag's PointCloud2 topic (default: its only one).
    #[arg(long, requires = "bag")]
    pub cloud_topic: Option<String>,
    /// The bag's odometry topic (default: its nav_msgs/Odometry topic not named *truth*).
    #[arg(long, requires = "bag")]
    pub odom_topic: Option<String>,
    /// The bag's ground-truth topic (default: its nav_msgs/Odometry topic named *truth*).
    #[arg(long, requires = "bag")]
    pub truth_topic: Option<String>,
    /// The frame id of the output bag's headers.
    #[arg(long, default_value = "map", requires = "bag")]
    pub frame_id: String,
    /// Odometry CSV `t,dx,dy,dheading_deg` (one row per frame, the motion into it in the
    /// previous frame's robot frame), instead of the run's own or the drift model's.
    #[arg(long)]
    pub odometry: Option<PathBuf>,
    /// Frames to localize, A..B (default: all).
    #[arg(long)]
    pub frames: Option<String>,
    /// Prior pose of the first frame E,N[,HEADING]; without it the run starts lost (global mode).
    #[arg(long, allow_hyphen_values = true)]
    pub prior: Option<Prior>,
    /// The prior's 1-sigma position error, metres (default 3; at most the run params'
    /// `max_local_sigma_m`, 5, for the first frames to search around it).
    #[arg(long)]
    pub prior_sigma: Option<f64>,
    /// Odometry from the true trajectory with this scale drift, percent of distance (default
    /// 2); a stem folder's own `odometry.csv` is used as given.
    #[arg(long, default_value_t = 2.0)]
    pub drift: f64,
    /// Seed of the drift model.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Parameters JSON: `{"matching": {..}, "run": {..}}` (`canopus params matching`,
    /// `canopus params run`); absent fields keep their defaults.
    #[arg(long)]
    pub params: Option<PathBuf>,
    /// With --map-frames: a frame counts as covered by the map when its true pose lies
    /// within this of a map frame's, metres (the covered figures of summary.json).
    #[arg(long, default_value_t = 5.0)]
    pub covered_radius: f64,
    /// The map's own position error, 1 sigma, metres: the filter adds it to each fix's
    /// sigma (`run.track.fix_sigma_floor_m`). Default: 0.05 for a map merged from the run's
    /// own frames (--map-frames: LiDAR trees, centimetres apart from the frames' own),
    /// else the params' value (0.5 m, for maps from overhead images).
    #[arg(long)]
    pub map_sigma: Option<f64>,
    /// Rerun sink: the paths, then per frame the poses, the submap and the error.
    #[command(flatten)]
    pub viz: RerunArgs,
    /// Output folder: track.csv, summary.json.
    #[arg(short, long)]
    pub output: PathBuf,
}

/// The output bag's name in the output folder.
pub const OUTPUT_BAG: &str = "canopus.mcap";

/// Parses `A..B` within `0..n`.
fn range(s: &str, n: usize, what: &str) -> Result<std::ops::Range<usize>> {
    let bad = || Error::param(None, format!("--{what} '{s}': expected A..B with A < B <= {n}"));
    let (a, b) = s.split_once("..").ok_or_else(bad)?;
    let (a, b): (usize, usize) = (a.trim().parse().map_err(|_| bad())?, b.trim().parse().map_err(|_| bad())?);
    (a < b && b <= n).then_some(a..b).ok_or_else(bad)
}

/// What `--params` holds.
#[derive(Debug, Clone, Default, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RunFileParams {
    /// The matcher.
    pub matching: MatchParams,
    /// The run pipeline (submap, filter).
    pub run: RunParams,
}

/// Reads a run in any of the `--run` layouts, with its own odometry when the layout has one.
fn read_any_run(dir: &std::path::Path) -> Result<(canopus::run::Run, Option<Vec<canopus::tracking::Odometry>>)> {
    if stem_folder::is_stem_folder(dir) {
        let (run, odom) = stem_folder::read_stem_folder(dir)?;
        return Ok((run, Some(odom)));
    }
    if simulated::has_scans(dir) {
        return Ok((simulated::read_scan_run(dir, None, &simulated::SimRunParams::default())?, None));
    }
    Ok((treeloc::read_run(dir)?, None))
}

/// The run of `--run` or `--bag`, its odometry, and the bag's own parts.
fn read_input(a: &RunArgs) -> Result<(canopus::run::Run, Option<Vec<canopus::tracking::Odometry>>, Option<BagRun>)> {
    let (run, odom, bag) = match (&a.run, &a.bag) {
        (Some(dir), _) => {
            let (run, odom) = read_any_run(dir)?;
            (run, odom, None)
        }
        (None, Some(path)) => {
            let topics =
                BagTopics { cloud: a.cloud_topic.clone(), odom: a.odom_topic.clone(), truth: a.truth_topic.clone() };
            let mut b = read_bag(path, &BagParams { topics, ..BagParams::default() })?;
            let (run, odom) = (std::mem::take(&mut b.run), b.odometry.take());
            (run, odom, Some(b))
        }
        (None, None) => return Err(Error::param(None, "give --run DIR or --bag FILE")),
    };
    let odom = match &a.odometry {
        Some(f) => Some(read_odometry_for(f, run.frames.len())?),
        None => odom,
    };
    Ok((run, odom, bag))
}

fn read_odometry_for(path: &std::path::Path, frames: usize) -> Result<Vec<canopus::tracking::Odometry>> {
    let o = canopus::tracking::read_odometry(path)?;
    if o.len() != frames {
        return Err(Error::format(path, format!("{} odometry rows for {frames} frames", o.len())));
    }
    Ok(o)
}

/// Runs the command.
pub fn run(a: RunArgs) -> Result<()> {
    let all: RunFileParams = canopus::params::load(a.params.as_deref())?;
    let (p, mut rp) = (all.matching, all.run);
    if let Some(s) = a.map_sigma.or(a.map_frames.as_ref().map(|_| merge::LIDAR_MAP_SIGMA_M)) {
        rp.track.fix_sigma_floor_m = s;
    }
    p.validate()?;
    rp.validate()?;
    let t_read = std::time::Instant::now();
    let (run, given_odom, bag) = read_input(&a)?;
    let read_s = t_read.elapsed().as_secs_f64();
    let input = a.run.as_ref().or(a.bag.as_ref()).expect("clap requires one");
    let n = run.frames.len();
    if n == 0 {
        return Err(Error::format(input, "the run has no frames"));
    }
    let map_frames = a.map_frames.as_deref().map(|r| range(r, n, "map-frames")).transpose()?;
    let loc = match (&a.map, &map_frames) {
        (Some(m), None) => load_localizer(m, &p)?,
        (None, Some(r)) => {
            let map = merge::merge_frames(&run.frames[r.clone()], &merge::MergeParams::default())?;
            canopus::matching::Localizer::new(&map, &p)?
        }
        _ => return Err(Error::param(None, "give exactly one of --map FILE or --map-frames A..B")),
    };
    let frames = a.frames.as_deref().map_or(Ok(0..n), |r| range(r, n, "frames"))?;
    let covered = map_frames.map(|m| run.revisits(frames.clone(), m, a.covered_radius));
    let truth: Option<Vec<_>> = run.frames.iter().map(|f| f.truth).collect();
    let odom = match given_odom {
        Some(o) => o,
        None => {
            let truth = truth.as_ref().ok_or_else(|| {
                Error::format(input, "odometry comes from the true trajectory, and a frame has no pose")
            })?;
            let times: Vec<f64> = run.frames.iter().map(|f| f.time).collect();
            drifted(
                truth,
                &times,
                &DriftParams { drift_frac: a.drift / 100.0, seed: a.seed, ..DriftParams::default() },
            )?
        }
    };
    let t0 = std::time::Instant::now();
    if let Some(s) = a.prior_sigma.filter(|s| !(s.is_finite() && *s > 0.0)) {
        return Err(Error::param(None, format!("--prior-sigma must be > 0, got {s}")));
    }
    let prior = a.prior.map(|p| Prior { sigma_m: a.prior_sigma.or(p.sigma_m), ..p });
    let out = localize_run(&loc, &run, &odom, frames.clone(), prior.as_ref(), &rp)?;
    let secs = t0.elapsed().as_secs_f64();
    let dr = truth.map(|t| {
        let mut dr = vec![t[frames.start]; n];
        dr[frames.clone()].copy_from_slice(&dead_reckon(t[frames.start], &odom[frames.clone()]));
        dr
    });
    let s = match &covered {
        Some(c) => report::summarize_covered(&out, dr.as_deref(), c),
        None => report::summarize(&out, dr.as_deref()),
    };
    let s = report::write_summary(&a.output, &out, dr.as_deref(), s)?;
    let mut rec = a.viz.open()?;
    if let Some(r) = rec.as_mut() {
        r.log_run(&out, dr.as_ref().map_or(&[][..], |d| &d[frames.clone()]))?;
    }
    super::rerun_args::finish(rec, &a.viz)?;
    let f2 = |v: Option<f64>| v.map_or("-".to_string(), |x| format!("{x:.3}"));
    eprintln!(
        "canopus run: {} frames in {secs:.1} s ({} tracking, {} coasting, {} relocalized, {} lost); RMSE {} m (max {}), dead reckoning {} m; {} fixes > 3 m off; {:.1} ms median, {}x real time -> {}",
        s.frames, s.tracking, s.coasting, s.relocalized, s.lost, f2(s.rmse_m), f2(s.max_error_m), f2(s.dead_reckoning_rmse_m), s.fixes_over_3m, s.median_ms,
        s.realtime_factor.map_or("-".into(), |r| format!("{r:.0}")),
        a.output.display()
    );
    if let Some(b) = &bag {
        report_bag(&a, b, &out, &loc, read_s + secs)?;
    }
    if let Some(c) = &s.covered {
        eprintln!(
            "covered by the map: {} frames, {} fixed; RMSE {} m (max {}); {} fixes > 3 m off",
            c.frames,
            c.fixed,
            f2(c.rmse_m),
            f2(c.max_error_m),
            c.fixes_over_3m
        );
    }
    match bag.and_then(|b| b.damage) {
        Some(d) => Err(Error::Invalid(format!("{d} (the {n} frames before it were localized)"))),
        None => Ok(()),
    }
}

/// Writes OUT/canopus.mcap and prints the bag's throughput.
fn report_bag(a: &RunArgs, b: &BagRun, out: &[FrameResult], loc: &Localizer, secs: f64) -> Result<()> {
    let frame = OutputFrame { frame_id: a.frame_id.clone(), epsg: loc.epsg() };
    let path = a.output.join(OUTPUT_BAG);
    let w = write_run_bag(&path, out, &b.stamps, loc, &frame)?;
    let span_s = match (b.stamps.first(), b.stamps.last()) {
        (Some(f), Some(l)) => (l - f) as f64 * 1e-9,
        _ => 0.0,
    };
    let n = b.stamps.len();
    eprintln!(
        "bag: {n} frames of {} ({} points, {:.0} points/s, {:.1} ms per frame, {:.0}x the bag's {span_s:.0} s; {} clouds without odometry left out) -> {} ({} fixes, {} poses)",
        b.topics.cloud,
        b.points,
        b.points as f64 / secs,
        1e3 * secs / n as f64,
        span_s / secs,
        b.skipped,
        path.display(),
        w.fixes,
        w.poses
    );
    Ok(())
}
