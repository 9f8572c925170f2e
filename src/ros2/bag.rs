//! A run read from a ROS 2 bag (MCAP): each cloud becomes a [`Frame`], its odometry comes from
//! the odometry topic, its true pose (when the bag has one) from a ground-truth topic.
//!
//! 1. The messages are read in file order up to the first damage (a truncated file, a chunk
//!    whose CRC fails, an undecodable message); what came before it is kept, and the damage is
//!    returned beside the run ([`BagRun::damage`]).
//! 2. Topics are chosen by [`BagTopics`] or, when not given, by message type: the one
//!    `sensor_msgs/msg/PointCloud2` topic; the `nav_msgs/msg/Odometry` topic whose name does not
//!    say `truth` (odometry) and the one whose name does (ground truth); every
//!    `tf2_msgs/msg/TFMessage` topic (`/tf`, `/tf_static`) for the sensor's mount.
//! 3. The robot's base frame is the odometry's `child_frame_id` (else `base_link`). Each cloud
//!    is moved into it through the transforms of its `frame_id` up to the base (the latest of
//!    each at or before the cloud's stamp), then levelled with the odometry's roll and pitch at
//!    the cloud's stamp (interpolated between the two nearest odometry messages).
//! 4. A cloud with a `radius` field holds stem detections, one point per stem (a tree
//!    detector's output); any other cloud is raw LiDAR points, whose stems the stem pipeline
//!    finds ([`crate::lidar`]), with the sensor at the mount's height above the base.
//!    Point fields may be any PointCloud2 numeric type; `x`, `y`, `z` must be float32 or
//!    float64.

use std::collections::{BTreeMap, HashMap};
use std::path::Path;

use rayon::prelude::*;

use super::msgs::{self, OdometryMsg, PointCloud2, StampNs, Transform};
use crate::error::{Error, Result};
use crate::io::cloud::Cloud;
use crate::lidar::StemParams;
use crate::map::{Stem, StemMap};
use crate::matching::geom::{wrap_angle, Pose2};
use crate::run::treeloc::Pose3;
use crate::run::{Frame, Run};
use crate::sim::lidar_stems::LidarStems;
use crate::tracking::Odometry;

/// The message types canopus reads.
pub const POINT_CLOUD2: &str = "sensor_msgs/msg/PointCloud2";
/// Odometry and ground truth.
pub const ODOMETRY: &str = "nav_msgs/msg/Odometry";
/// Transforms.
pub const TF_MESSAGE: &str = "tf2_msgs/msg/TFMessage";

/// Topics chosen on the command line; `None` picks by message type (module docs).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct BagTopics {
    /// The PointCloud2 topic.
    pub cloud: Option<String>,
    /// The odometry topic.
    pub odom: Option<String>,
    /// The ground-truth topic (evaluation).
    pub truth: Option<String>,
}

/// Parameters of [`read_bag`].
#[derive(Debug, Clone, PartialEq)]
pub struct BagParams {
    /// Topic choice.
    pub topics: BagTopics,
    /// The stem pipeline for raw clouds.
    pub stems: StemParams,
    /// Largest gap between a cloud's stamp and the odometry around it, seconds (default 0.5).
    pub max_odometry_gap_s: f64,
}

impl Default for BagParams {
    fn default() -> Self {
        BagParams { topics: BagTopics::default(), stems: StemParams::default(), max_odometry_gap_s: 0.5 }
    }
}

/// The topics a run was read from.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ChosenTopics {
    /// The PointCloud2 topic.
    pub cloud: String,
    /// The odometry topic.
    pub odom: Option<String>,
    /// The ground-truth topic.
    pub truth: Option<String>,
}

/// A run read from a bag.
#[derive(Debug)]
pub struct BagRun {
    /// The frames, one per cloud, in stamp order.
    pub run: Run,
    /// Odometry into each frame, when the bag has an odometry topic.
    pub odometry: Option<Vec<Odometry>>,
    /// Each frame's cloud stamp, nanoseconds (the stamps of the output messages).
    pub stamps: Vec<StampNs>,
    /// The topics used.
    pub topics: ChosenTopics,
    /// Points in the clouds read.
    pub points: usize,
    /// What stopped the reading early: the frames before it are in `run`.
    pub damage: Option<Error>,
}

/// One message, owned.
struct Msg {
    topic: String,
    log_time: u64,
    data: Vec<u8>,
}

/// The channels (topic -> schema name) and messages before the first damage.
struct Contents {
    channels: BTreeMap<String, String>,
    messages: Vec<Msg>,
    damage: Option<Error>,
}

fn read_contents(path: &Path, bytes: &[u8]) -> Result<Contents> {
    let options = mcap::read::Options::IgnoreEndMagic.into();
    let stream = mcap::MessageStream::new_with_options(bytes, options)
        .map_err(|e| Error::format(path, format!("not an MCAP file: {e}")))?;
    let (mut channels, mut messages, mut damage) = (BTreeMap::new(), Vec::new(), None);
    for m in stream {
        match m {
            Ok(m) => {
                let schema = m.channel.schema.as_ref().map_or(String::new(), |s| s.name.clone());
                channels.entry(m.channel.topic.clone()).or_insert(schema);
                messages.push(Msg { topic: m.channel.topic.clone(), log_time: m.log_time, data: m.data.into_owned() });
            }
            Err(e) => {
                let at = format!("after {} messages", messages.len());
                damage = Some(Error::format(path, format!("damaged {at}: {e}")));
                break;
            }
        }
    }
    messages.sort_by_key(|m| m.log_time);
    Ok(Contents { channels, messages, damage })
}

fn of_type<'a>(c: &'a Contents, ty: &str) -> Vec<&'a str> {
    c.channels.iter().filter(|(_, s)| s.as_str() == ty).map(|(t, _)| t.as_str()).collect()
}

fn listing(c: &Contents) -> String {
    let all: Vec<String> = c.channels.iter().map(|(t, s)| format!("{t} ({s})")).collect();
    if all.is_empty() {
        "none".into()
    } else {
        all.join(", ")
    }
}

fn choose(
    path: &Path,
    c: &Contents,
    given: &Option<String>,
    ty: &str,
    candidates: Vec<&str>,
    what: &str,
) -> Result<Option<String>> {
    if let Some(t) = given {
        return match c.channels.get(t) {
            Some(s) if s == ty => Ok(Some(t.clone())),
            Some(s) => Err(Error::format(path, format!("{what} topic {t} carries {s}, not {ty}"))),
            None => Err(Error::format(path, format!("no topic {t}; topics: {}", listing(c)))),
        };
    }
    match candidates.as_slice() {
        [] => Ok(None),
        [one] => Ok(Some(one.to_string())),
        many => {
            Err(Error::format(path, format!("several {what} topics ({}): choose one with its flag", many.join(", "))))
        }
    }
}

fn choose_topics(path: &Path, c: &Contents, t: &BagTopics) -> Result<ChosenTopics> {
    let clouds = of_type(c, POINT_CLOUD2);
    let cloud = choose(path, c, &t.cloud, POINT_CLOUD2, clouds, "PointCloud2")?
        .ok_or_else(|| Error::format(path, format!("no {POINT_CLOUD2} topic; topics: {}", listing(c))))?;
    let (truths, odoms): (Vec<&str>, Vec<&str>) = of_type(c, ODOMETRY).into_iter().partition(|t| t.contains("truth"));
    let odom = choose(path, c, &t.odom, ODOMETRY, odoms, "odometry")?;
    let truth = choose(path, c, &t.truth, ODOMETRY, truths, "ground-truth")?;
    Ok(ChosenTopics { cloud, odom, truth })
}

/// Odometry messages of one topic, in stamp order.
fn odometry_of(path: &Path, c: &Contents, topic: &str) -> Result<Vec<OdometryMsg>> {
    let mut out = Vec::new();
    for m in c.messages.iter().filter(|m| m.topic == topic) {
        match msgs::odometry(&m.data) {
            Ok(o) => out.push(o),
            Err(e) => return Err(Error::format(path, format!("{topic} message at {} ns: {e}", m.log_time))),
        }
    }
    out.sort_by_key(|o| o.header.stamp);
    Ok(out)
}

/// The pose of `track` at `stamp`, interpolated between the two messages around it (position
/// linearly, rotation by normalised linear interpolation); none beyond `max_gap_ns` of it.
fn pose_at(track: &[OdometryMsg], stamp: StampNs, max_gap_ns: u64) -> Option<Pose3> {
    let k = track.partition_point(|o| o.header.stamp <= stamp);
    let (a, b) = (track.get(k.checked_sub(1)?), track.get(k));
    let a = a?;
    let time = stamp as f64 * 1e-9;
    let Some(b) = b.filter(|b| b.header.stamp > a.header.stamp) else {
        return (stamp - a.header.stamp <= max_gap_ns).then(|| pose3(time, &a.pose)).flatten();
    };
    if b.header.stamp - a.header.stamp > 2 * max_gap_ns && stamp - a.header.stamp > max_gap_ns {
        return None;
    }
    let f = (stamp - a.header.stamp) as f64 / (b.header.stamp - a.header.stamp) as f64;
    pose3(time, &lerp(&a.pose, &b.pose, f))
}

fn lerp(a: &Transform, b: &Transform, f: f64) -> Transform {
    if f == 0.0 {
        return *a;
    }
    let dot: f64 = (0..4).map(|i| a.q[i] * b.q[i]).sum();
    let sign = if dot < 0.0 { -1.0 } else { 1.0 };
    Transform {
        t: [0, 1, 2].map(|i| a.t[i] + f * (b.t[i] - a.t[i])),
        q: [0, 1, 2, 3].map(|i| a.q[i] + f * (sign * b.q[i] - a.q[i])),
    }
}

fn pose3(time: f64, t: &Transform) -> Option<Pose3> {
    Pose3::from_quaternion(time, t.t, t.q)
}

/// The transforms of every TFMessage topic, per child frame: `(stamp, parent, transform)` in
/// stamp order.
type TfTree = HashMap<String, Vec<(StampNs, String, Transform)>>;

fn tf_tree(path: &Path, c: &Contents) -> Result<TfTree> {
    let topics = of_type(c, TF_MESSAGE);
    let mut tree = TfTree::new();
    for m in c.messages.iter().filter(|m| topics.contains(&m.topic.as_str())) {
        let tfs = msgs::tf_message(&m.data)
            .map_err(|e| Error::format(path, format!("{} message at {} ns: {e}", m.topic, m.log_time)))?;
        for t in tfs {
            let stamp = if m.topic.ends_with("_static") { 0 } else { t.header.stamp };
            tree.entry(t.child_frame_id).or_default().push((stamp, t.header.frame_id, t.transform));
        }
    }
    tree.values_mut().for_each(|v| v.sort_by_key(|e| e.0));
    Ok(tree)
}

/// The transform from `frame` into `base` at `stamp`: the chain of parents up to the base.
fn mount(tree: &TfTree, frame: &str, base: &str, stamp: StampNs) -> Option<Pose3> {
    let mut chain = Pose3 { time: 0.0, t: [0.0; 3], r: IDENTITY };
    let mut at = frame.to_string();
    for _ in 0..32 {
        if at == base {
            return Some(chain);
        }
        let edges = tree.get(&at)?;
        let k = edges.partition_point(|e| e.0 <= stamp).max(1) - 1;
        let (_, parent, t) = &edges[k];
        chain = compose(&pose3(0.0, t)?, &chain);
        at = parent.clone();
    }
    None
}

/// `a * b`: `b`'s frame into `a`'s parent.
fn compose(a: &Pose3, b: &Pose3) -> Pose3 {
    let r = [0, 1, 2].map(|i| [0, 1, 2].map(|j| (0..3).map(|k| a.r[i][k] * b.r[k][j]).sum()));
    Pose3 { time: b.time, t: apply(a, b.t), r }
}

fn apply(p: &Pose3, x: [f64; 3]) -> [f64; 3] {
    [0, 1, 2].map(|i| p.r[i][0] * x[0] + p.r[i][1] * x[1] + p.r[i][2] * x[2] + p.t[i])
}

/// One cloud to turn into stems: its payload, the transform into the base, the levelling.
struct CloudJob<'a> {
    stamp: StampNs,
    payload: &'a [u8],
    mount: Pose3,
    level: Pose3,
}

/// Reads the run of the bag at `path`; see the module docs. Errors that leave no frame (not
/// an MCAP file, no cloud topic, a missing mount) are errors; later damage is kept in
/// [`BagRun::damage`].
pub fn read_bag(path: &Path, p: &BagParams) -> Result<BagRun> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    let contents = read_contents(path, &bytes)?;
    drop(bytes);
    let topics = choose_topics(path, &contents, &p.topics)?;
    let odom = topics.odom.as_ref().map(|t| odometry_of(path, &contents, t)).transpose()?;
    let truth = topics.truth.as_ref().map(|t| odometry_of(path, &contents, t)).transpose()?;
    let base = odom.as_ref().and_then(|o| o.first()).map_or("base_link".to_string(), |o| o.child_frame_id.clone());
    let tree = tf_tree(path, &contents)?;
    let gap = (p.max_odometry_gap_s * 1e9) as u64;
    let mut damage = contents.damage;
    let mut jobs = Vec::new();
    for m in contents.messages.iter().filter(|m| m.topic == topics.cloud) {
        match cloud_job(m, odom.as_deref(), &tree, &base, gap) {
            Ok(j) => jobs.push(j),
            Err(why) => {
                let e = Error::format(path, format!("{} message at {} ns: {why}", m.topic, m.log_time));
                damage = Some(e);
                break;
            }
        }
    }
    if jobs.is_empty() {
        let why = damage.map_or_else(|| "no cloud could be read".to_string(), |d| d.to_string());
        return Err(Error::format(path, format!("{}: no frame before the damage ({why})", topics.cloud)));
    }
    let detector = LidarStems::new(&p.stems)?;
    let stems: Vec<std::result::Result<(StemMap, usize), String>> =
        jobs.par_iter().map(|j| stems_of(j, &detector)).collect();
    let good = stems.iter().take_while(|s| s.is_ok()).count();
    if let Some(Err(why)) = stems.get(good) {
        let e = Error::format(path, format!("{} message at {} ns: {why}", topics.cloud, jobs[good].stamp));
        damage = Some(e);
    }
    let mut frames = Vec::with_capacity(good);
    let mut points = 0;
    for (j, s) in jobs.iter().zip(stems).take(good) {
        let (stems, n) = s.expect("counted as good");
        points += n;
        let truth = truth.as_deref().and_then(|t| pose_at(t, j.stamp, gap)).map(|t| t.pose2());
        frames.push(Frame { time: j.stamp as f64 * 1e-9, stems, truth });
    }
    let stamps: Vec<StampNs> = jobs[..good].iter().map(|j| j.stamp).collect();
    let odometry = odom.map(|_| odometry_rows(&jobs[..good]));
    Ok(BagRun { run: Run { frames }, odometry, stamps, topics, points, damage })
}

fn cloud_job<'a>(
    m: &'a Msg,
    odom: Option<&[OdometryMsg]>,
    tree: &TfTree,
    base: &str,
    gap: u64,
) -> std::result::Result<CloudJob<'a>, String> {
    let header = msgs::point_cloud2(&m.data).map_err(|e| e.0)?.header;
    let mount = mount(tree, &header.frame_id, base, header.stamp).ok_or_else(|| {
        format!("no transform from {base} to the cloud's frame '{}' in the TF topics", header.frame_id)
    })?;
    let level = match odom {
        Some(o) => pose_at(o, header.stamp, gap)
            .ok_or_else(|| "no odometry within the allowed gap of its stamp".to_string())?,
        None => Pose3 { time: header.stamp as f64 * 1e-9, t: [0.0; 3], r: IDENTITY },
    };
    Ok(CloudJob { stamp: header.stamp, payload: &m.data, mount, level })
}

const IDENTITY: [[f64; 3]; 3] = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];

/// The motion into each frame in the previous frame's robot frame (row 0: none).
fn odometry_rows(jobs: &[CloudJob]) -> Vec<Odometry> {
    let poses: Vec<Pose2> = jobs.iter().map(|j| j.level.pose2()).collect();
    let mut rows = vec![Odometry { t: jobs[0].stamp as f64 * 1e-9, dx: 0.0, dy: 0.0, dheading_deg: 0.0 }];
    for k in 1..poses.len() {
        let (a, b) = (poses[k - 1], poses[k]);
        let (s, c) = a.theta.sin_cos();
        let (de, dn) = (b.e - a.e, b.n - a.n);
        rows.push(Odometry {
            t: jobs[k].stamp as f64 * 1e-9,
            dx: c * de + s * dn,
            dy: -s * de + c * dn,
            dheading_deg: wrap_angle(b.theta - a.theta).to_degrees(),
        });
    }
    rows
}

/// The levelled base-frame coordinates of the cloud's points.
fn levelled_points(c: &PointCloud2, j: &CloudJob) -> std::result::Result<Vec<[f64; 3]>, String> {
    c.check_layout().map_err(|e| e.0)?;
    let col = |name: &str| -> std::result::Result<Vec<f64>, String> {
        let f = c.fields.iter().find(|f| f.name == name).filter(|f| f.datatype == 7 || f.datatype == 8);
        if f.is_none() {
            let have: Vec<String> = c.fields.iter().map(|f| format!("{}:{}", f.name, f.datatype)).collect();
            return Err(format!(
                "unknown field layout: no float32/float64 field '{name}' (fields {})",
                have.join(", ")
            ));
        }
        Ok(c.column(name).map_err(|e| e.0)?.expect("found"))
    };
    let (x, y, z) = (col("x")?, col("y")?, col("z")?);
    let to_level = |p: [f64; 3]| j.level.level(apply(&j.mount, p));
    Ok((0..x.len()).map(|i| to_level([x[i], y[i], z[i]])).collect())
}

/// The stems of one cloud and its point count.
fn stems_of(j: &CloudJob, detector: &LidarStems) -> std::result::Result<(StemMap, usize), String> {
    let c = msgs::point_cloud2(j.payload).map_err(|e| e.0)?;
    let pts = levelled_points(&c, j)?;
    if let Some(radius) = c.column("radius").map_err(|e| e.0)? {
        let stems =
            pts.iter().zip(radius).map(|(p, r)| Stem { radius_m: r.max(0.0), z_m: p[2], ..Stem::at(p[0], p[1]) });
        return Ok((StemMap { stems: stems.collect() }, pts.len()));
    }
    let sensor_z = j.level.level(j.mount.t)[2];
    let cloud = floor_origin_cloud(&pts);
    Ok((detector.stems_of(&cloud, sensor_z).0, pts.len()))
}

/// A cloud with its origin at the floor of the points' minimum corner, as the LAS reader
/// places it.
fn floor_origin_cloud(pts: &[[f64; 3]]) -> Cloud {
    let finite = pts.iter().filter(|p| p.iter().all(|v| v.is_finite()));
    let min = finite.fold([f64::INFINITY; 3], |m, p| [0, 1, 2].map(|i| m[i].min(p[i])));
    let origin = if min.iter().all(|v| v.is_finite()) { min.map(f64::floor) } else { [0.0; 3] };
    let mut cloud = Cloud::empty(origin);
    for p in pts {
        cloud.push_world(*p, 0, 1, 1);
    }
    cloud
}
