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
    /// Points (and stems) farther than this from the base, horizontally or vertically, are
    /// dropped, metres (default 200: beyond any forest LiDAR's useful range).
    pub max_range_m: f64,
}

impl Default for BagParams {
    fn default() -> Self {
        BagParams {
            topics: BagTopics::default(),
            stems: StemParams::default(),
            max_odometry_gap_s: 0.5,
            max_range_m: 200.0,
        }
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
    /// Clouds left out because no odometry lies within `max_odometry_gap_s` of their stamp
    /// (before the odometry starts, after it ends, or in a gap of it).
    pub skipped: usize,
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

/// A chunk may declare at most this many uncompressed bytes per compressed byte, plus
/// [`CHUNK_SLACK_BYTES`]: a corrupt size is refused before anything is allocated for it.
pub const MAX_CHUNK_RATIO: u64 = 1000;
/// See [`MAX_CHUNK_RATIO`].
pub const CHUNK_SLACK_BYTES: u64 = 64 << 20;

const MAGIC: &[u8] = b"\x89MCAP0\r\n";
const OP_FOOTER: u8 = 0x02;
const OP_SCHEMA: u8 = 0x03;
const OP_CHANNEL: u8 = 0x04;
const OP_MESSAGE: u8 = 0x05;
const OP_CHUNK: u8 = 0x06;

/// Why a record stream stops: the message, the byte where it stops.
type Damage = (String, usize);

/// The records of `bytes` from `at` on: `(opcode, body, offset)`, each length checked against
/// the bytes there; stops at the footer.
fn walk(bytes: &[u8], mut at: usize) -> impl Iterator<Item = std::result::Result<(u8, &[u8], usize), Damage>> + '_ {
    std::iter::from_fn(move || {
        if at >= bytes.len() {
            return None;
        }
        let Some(len) = bytes.get(at + 1..at + 9).map(|b| u64::from_le_bytes(b.try_into().expect("8 bytes"))) else {
            at = usize::MAX;
            return Some(Err(("the file ends inside a record's header".into(), bytes.len())));
        };
        let (op, body) = (bytes[at], at + 9);
        let end = usize::try_from(len).ok().and_then(|l| body.checked_add(l)).filter(|&e| e <= bytes.len());
        let Some(end) = end else {
            let rec = at;
            at = usize::MAX;
            return Some(Err((
                format!("the record at byte {rec} declares {len} bytes, past the end of the data"),
                rec,
            )));
        };
        let rec = at;
        at = if op == OP_FOOTER { usize::MAX } else { end };
        Some(Ok((op, &bytes[body..end], rec)))
    })
}

/// The decompressed records of a chunk's body, its CRC checked.
fn chunk_records(body: &[u8], at: usize) -> std::result::Result<Vec<u8>, Damage> {
    let damaged = |why: String| (format!("the chunk at byte {at}: {why}"), at);
    let (header, start) = binread_header(body).ok_or_else(|| damaged("its header does not parse".into()))?;
    let data = &body[start..start + header.compressed_size as usize];
    let (declared, compressed) = (header.uncompressed_size, data.len() as u64);
    if declared > compressed.saturating_mul(MAX_CHUNK_RATIO).saturating_add(CHUNK_SLACK_BYTES) {
        return Err(damaged(format!("declares {declared} bytes from {compressed} compressed")));
    }
    let out = match header.compression.as_str() {
        "" => data.to_vec(),
        "zstd" => zstd::bulk::decompress(data, declared as usize).map_err(|e| damaged(format!("zstd: {e}")))?,
        "lz4" => lz4_decompress(data, declared).map_err(|e| damaged(format!("lz4: {e}")))?,
        other => return Err(damaged(format!("unknown compression '{other}'"))),
    };
    if out.len() as u64 != declared {
        return Err(damaged(format!("holds {} bytes, its header says {declared}", out.len())));
    }
    let crc = crc32fast::hash(&out);
    if header.uncompressed_crc != 0 && crc != header.uncompressed_crc {
        return Err(damaged(format!("CRC failed (expected {:08X}, got {crc:08X})", header.uncompressed_crc)));
    }
    Ok(out)
}

/// A chunk's header and where its compressed records start, when they fit in the body.
fn binread_header(body: &[u8]) -> Option<(mcap::records::ChunkHeader, usize)> {
    use binrw::BinReaderExt;
    let mut c = std::io::Cursor::new(body);
    let h: mcap::records::ChunkHeader = c.read_le().ok()?;
    let start = c.position() as usize;
    (h.compressed_size <= (body.len() - start) as u64).then_some((h, start))
}

fn lz4_decompress(data: &[u8], declared: u64) -> std::io::Result<Vec<u8>> {
    use std::io::Read;
    let mut out = Vec::new();
    lz4::Decoder::new(data)?.take(declared + 1).read_to_end(&mut out)?;
    Ok(out)
}

/// What one record adds to the channels and messages.
fn take_record(
    op: u8,
    body: &[u8],
    c: &mut Contents,
    schemas: &mut HashMap<u16, String>,
    ids: &mut HashMap<u16, String>,
) -> std::result::Result<(), String> {
    use mcap::records::Record;
    if !matches!(op, OP_SCHEMA | OP_CHANNEL | OP_MESSAGE) {
        return Ok(()); // the rest (indexes, statistics, attachments, metadata) is not read
    }
    match mcap::read::parse_record(op, body).map_err(|e| format!("a record does not parse: {e}"))? {
        Record::Schema { header, .. } => {
            schemas.insert(header.id, header.name);
        }
        Record::Channel(ch) => {
            c.channels.insert(ch.topic.clone(), schemas.get(&ch.schema_id).cloned().unwrap_or_default());
            ids.insert(ch.id, ch.topic);
        }
        Record::Message { header, data } => {
            let topic = ids
                .get(&header.channel_id)
                .ok_or_else(|| format!("a message names channel {}, which no record declared", header.channel_id))?;
            c.messages.push(Msg { topic: topic.clone(), log_time: header.log_time, data: data.into_owned() });
        }
        _ => {}
    }
    Ok(())
}

fn read_contents(path: &Path, bytes: &[u8]) -> Result<Contents> {
    if !bytes.starts_with(MAGIC) {
        return Err(Error::format(path, "not an MCAP file (no MCAP magic at its start)"));
    }
    let mut c = Contents { channels: BTreeMap::new(), messages: Vec::new(), damage: None };
    let (mut schemas, mut ids) = (HashMap::new(), HashMap::new());
    let mut stop = None;
    'file: for rec in walk(bytes, MAGIC.len()) {
        let (op, body, at) = match rec {
            Ok(r) => r,
            Err(d) => {
                stop = Some(d);
                break;
            }
        };
        if op != OP_CHUNK {
            if let Err(why) = take_record(op, body, &mut c, &mut schemas, &mut ids) {
                stop = Some((why, at));
                break;
            }
            continue;
        }
        let inner = match chunk_records(body, at) {
            Ok(inner) => inner,
            Err(d) => {
                stop = Some(d);
                break;
            }
        };
        for r in walk(&inner, 0) {
            let step =
                r.map_err(|(why, _)| why).and_then(|(op, b, _)| take_record(op, b, &mut c, &mut schemas, &mut ids));
            if let Err(why) = step {
                stop = Some((format!("inside the chunk at byte {at}: {why}"), at));
                break 'file;
            }
        }
    }
    if let Some((why, _)) = stop {
        c.damage = Some(Error::format(path, format!("damaged after {} messages: {why}", c.messages.len())));
    }
    c.messages.sort_by_key(|m| m.log_time);
    Ok(c)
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
    max_range_m: f64,
    payload: &'a [u8],
    mount: Pose3,
    level: Pose3,
}

/// Reads the run of the bag at `path`; see the module docs. Errors that leave no frame (not
/// an MCAP file, no cloud topic, a missing mount) are errors; later damage is kept in
/// [`BagRun::damage`].
pub fn read_bag(path: &Path, p: &BagParams) -> Result<BagRun> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    read_bag_bytes(path, &bytes, p)
}

/// [`read_bag`] on the bytes of a bag; `path` names it in errors.
pub fn read_bag_bytes(path: &Path, bytes: &[u8], p: &BagParams) -> Result<BagRun> {
    let contents = read_contents(path, bytes)?;
    let topics = choose_topics(path, &contents, &p.topics)?;
    let odom = topics.odom.as_ref().map(|t| odometry_of(path, &contents, t)).transpose()?;
    let truth = topics.truth.as_ref().map(|t| odometry_of(path, &contents, t)).transpose()?;
    let base = odom.as_ref().and_then(|o| o.first()).map_or("base_link".to_string(), |o| o.child_frame_id.clone());
    let tree = tf_tree(path, &contents)?;
    let gap = (p.max_odometry_gap_s * 1e9) as u64;
    let mut damage = contents.damage;
    let mut jobs = Vec::new();
    let mut skipped = 0;
    for m in contents.messages.iter().filter(|m| m.topic == topics.cloud) {
        match cloud_job(m, odom.as_deref(), &tree, &base, gap, p.max_range_m) {
            Ok(Some(j)) => jobs.push(j),
            Ok(None) => skipped += 1,
            Err(why) => {
                let e = Error::format(path, format!("{} message at {} ns: {why}", m.topic, m.log_time));
                damage = Some(e);
                break;
            }
        }
    }
    jobs.sort_by_key(|j| j.stamp);
    if jobs.is_empty() && skipped > 0 {
        let why = format!("none of its {skipped} clouds has odometry within {} s of its stamp", p.max_odometry_gap_s);
        return Err(Error::format(path, format!("{}: {why}", topics.cloud)));
    }
    if jobs.is_empty() {
        return Err(no_frame(path, &topics.cloud, damage));
    }
    let detector = LidarStems::new(&p.stems)?;
    let stems: Vec<std::result::Result<(StemMap, usize), String>> =
        jobs.par_iter().map(|j| stems_of(j, &detector)).collect();
    let good = stems.iter().take_while(|s| s.is_ok()).count();
    if let Some(Err(why)) = stems.get(good) {
        let e = Error::format(path, format!("{} message at {} ns: {why}", topics.cloud, jobs[good].stamp));
        damage = Some(e);
    }
    if good == 0 {
        return Err(no_frame(path, &topics.cloud, damage));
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
    Ok(BagRun { run: Run { frames }, odometry, stamps, topics, points, skipped, damage })
}

fn no_frame(path: &Path, topic: &str, damage: Option<Error>) -> Error {
    let why = damage.map_or_else(|| "the topic has no message".to_string(), |d| d.to_string());
    Error::format(path, format!("{topic}: no frame before the damage ({why})"))
}

fn cloud_job<'a>(
    m: &'a Msg,
    odom: Option<&[OdometryMsg]>,
    tree: &TfTree,
    base: &str,
    gap: u64,
    max_range_m: f64,
) -> std::result::Result<Option<CloudJob<'a>>, String> {
    let header = msgs::point_cloud2(&m.data).map_err(|e| e.0)?.header;
    let mount = mount(tree, &header.frame_id, base, header.stamp).ok_or_else(|| {
        format!("no transform from {base} to the cloud's frame '{}' in the TF topics", header.frame_id)
    })?;
    let level = match odom.map(|o| pose_at(o, header.stamp, gap)) {
        Some(Some(pose)) => pose,
        Some(None) => return Ok(None),
        None => Pose3 { time: header.stamp as f64 * 1e-9, t: [0.0; 3], r: IDENTITY },
    };
    Ok(Some(CloudJob { stamp: header.stamp, max_range_m, payload: &m.data, mount, level }))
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
    let to_level = |p: [f64; 3]| match j.level.level(apply(&j.mount, p)) {
        q if q[0].hypot(q[1]) <= j.max_range_m && q[2].abs() <= j.max_range_m => q,
        _ => [f64::NAN; 3], // beyond the sensor's range: dropped as non-finite points are
    };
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

#[cfg(test)]
mod tests {
    use super::*;

    /// A bag of one odometry channel and `n` messages, in one chunk.
    fn odometry_bag(n: u64) -> Vec<u8> {
        let mut w = mcap::Writer::new(std::io::Cursor::new(Vec::new())).unwrap();
        let schema = w.add_schema(ODOMETRY, "ros2msg", b"").unwrap();
        let ch = w.add_channel(schema, "/odom", "cdr", &BTreeMap::new()).unwrap();
        for k in 0..n {
            let h = mcap::records::MessageHeader { channel_id: ch, sequence: k as u32, log_time: k, publish_time: k };
            w.write_to_known_channel(&h, &[0, 1, 0, 0]).unwrap();
        }
        w.finish().unwrap();
        w.into_inner().into_inner()
    }

    #[test]
    fn a_chunk_declaring_an_impossible_size_is_damage_not_an_allocation() {
        let mut bytes = odometry_bag(3);
        let path = Path::new("bag.mcap");
        let contents = read_contents(path, &bytes).unwrap();
        assert_eq!((contents.messages.len(), contents.damage.is_none()), (3, true));
        let chunk = (8..bytes.len()).find(|&i| bytes[i] == OP_CHUNK && bytes[i + 9..i + 17] == [0; 8]).unwrap();
        bytes[chunk + 9 + 16..chunk + 9 + 24].copy_from_slice(&(1u64 << 62).to_le_bytes());
        let contents = read_contents(path, &bytes).unwrap();
        let e = contents.damage.unwrap().to_string();
        assert!(e.contains("bag.mcap") && e.contains(&format!("declares {}", 1u64 << 62)), "{e}");
        assert!(contents.messages.is_empty());
        let e = read_bag_bytes(path, &bytes, &BagParams::default()).unwrap_err().to_string();
        assert!(e.contains("no sensor_msgs/msg/PointCloud2 topic"), "{e}");
    }

    fn stem_cloud(stamp: u64, stems: &[[f32; 4]]) -> Vec<u8> {
        let mut w = super::super::cdr::Writer::default();
        w.i32((stamp / 1_000_000_000) as i32);
        w.u32((stamp % 1_000_000_000) as u32);
        w.string("base_link");
        w.u32(1);
        w.u32(stems.len() as u32);
        w.u32(4);
        for (k, name) in ["x", "y", "z", "radius"].iter().enumerate() {
            w.string(name);
            w.u32(4 * k as u32);
            w.u8(7);
            w.u32(1);
        }
        w.u8(0);
        w.u32(16);
        w.u32(16 * stems.len() as u32);
        w.u32(16 * stems.len() as u32);
        stems.iter().flatten().flat_map(|v| v.to_le_bytes()).for_each(|b| w.u8(b));
        w.u8(1);
        w.finish()
    }

    fn odometry_msg(stamp: u64, x: f64) -> Vec<u8> {
        let mut w = super::super::cdr::Writer::default();
        w.i32((stamp / 1_000_000_000) as i32);
        w.u32((stamp % 1_000_000_000) as u32);
        w.string("odom");
        w.string("base_link");
        w.f64s(&[x, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]);
        w.f64s(&[0.0; 36 + 6 + 36]);
        w.finish()
    }

    #[test]
    fn clouds_without_odometry_around_them_are_skipped_not_damage() {
        let mut w = mcap::Writer::new(std::io::Cursor::new(Vec::new())).unwrap();
        let (cs, os) =
            (w.add_schema(POINT_CLOUD2, "ros2msg", b"").unwrap(), w.add_schema(ODOMETRY, "ros2msg", b"").unwrap());
        let cloud = w.add_channel(cs, "/trees", "cdr", &BTreeMap::new()).unwrap();
        let odom = w.add_channel(os, "/odom", "cdr", &BTreeMap::new()).unwrap();
        let s = 1_000_000_000u64;
        let mut put = |ch: u16, t: u64, data: Vec<u8>| {
            let h = mcap::records::MessageHeader { channel_id: ch, sequence: 0, log_time: t, publish_time: t };
            w.write_to_known_channel(&h, &data).unwrap();
        };
        put(cloud, 10 * s, stem_cloud(10 * s, &[[3.0, 1.0, 0.0, 0.2]]));
        for k in 0..4 {
            put(odom, 12 * s + k * s / 2, odometry_msg(12 * s + k * s / 2, k as f64));
        }
        put(cloud, 13 * s, stem_cloud(13 * s, &[[3.0, 1.0, 0.0, 0.2], [5.0, -2.0, 0.0, 0.1]]));
        put(cloud, 20 * s, stem_cloud(20 * s, &[]));
        w.finish().unwrap();
        let bytes = w.into_inner().into_inner();
        let b = read_bag_bytes(Path::new("late_odometry.mcap"), &bytes, &BagParams::default()).unwrap();
        assert_eq!((b.run.frames.len(), b.skipped, b.damage.is_none()), (1, 2, true));
        assert_eq!(b.stamps, vec![13 * s]);
        assert_eq!(b.run.frames[0].stems.stems.len(), 2);
        assert_eq!(b.run.frames[0].stems.stems[1].radius_m, 0.1f32 as f64);
    }

    #[test]
    fn a_cut_bag_keeps_the_messages_before_the_cut() {
        let bytes = odometry_bag(200);
        let path = Path::new("cut.mcap");
        let all = read_contents(path, &bytes).unwrap().messages.len();
        assert_eq!(all, 200);
        for cut in [9, 20, bytes.len() / 2, bytes.len() - 30] {
            let c = read_contents(path, &bytes[..cut]).unwrap();
            assert!(c.messages.len() <= all, "{cut}");
            let e = c.damage.map(|d| d.to_string()).unwrap_or_default();
            assert!(cut >= bytes.len() - 30 || e.contains("past the end") || e.contains("ends inside"), "{cut}: {e}");
        }
    }
}
