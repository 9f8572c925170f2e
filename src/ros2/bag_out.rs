//! The output bag of a localized run, as rosbag2 writes MCAP (profile `ros2`, CDR messages,
//! `ros2msg` schemas), every message stamped with its input cloud's stamp (header and log time):
//!
//! - `/canopus/fix` (`geometry_msgs/msg/PoseWithCovarianceStamped`): each fix the filter could
//!   take (a fix with a finite pose and covariance);
//! - `/canopus/pose` (the same type): the filtered pose of every frame that has one;
//! - `/canopus/markers` (`visualization_msgs/msg/MarkerArray`): per frame with a pose, the
//!   submap's stems at that pose (namespace `stems`) and the map trees the fix matched
//!   (`matched`), after a DELETEALL.
//!
//! Positions are in the map's CRS: x = easting, y = northing, yaw counter-clockwise from east;
//! covariances over (x, y, z, roll, pitch, yaw) with the unobserved z, roll and pitch at
//! [`msgs::UNOBSERVED_VARIANCE`]. The frame id is in each header; the frame id and the EPSG
//! code are in each channel's metadata and in a `canopus` metadata record.

use std::collections::BTreeMap;
use std::io::Cursor;
use std::path::Path;

use super::msgs::{self, Cylinder, MarkerSet, PlanarPose, StampNs};
use crate::error::{Error, Result};
use crate::matching::geom::Pose2;
use crate::matching::Localizer;
use crate::run::pipeline::FrameResult;
use crate::tracking::TimedFix;

/// The output topics.
pub const FIX_TOPIC: &str = "/canopus/fix";
/// The filtered pose.
pub const POSE_TOPIC: &str = "/canopus/pose";
/// Stems and matched trees.
pub const MARKERS_TOPIC: &str = "/canopus/markers";
const POSE_TYPE: &str = "geometry_msgs/msg/PoseWithCovarianceStamped";
const MARKERS_TYPE: &str = "visualization_msgs/msg/MarkerArray";

/// What the output bag says about its frame.
#[derive(Debug, Clone, PartialEq)]
pub struct OutputFrame {
    /// The frame id of every header (default `map`).
    pub frame_id: String,
    /// The map's EPSG code, when it has one.
    pub epsg: Option<u32>,
}

/// Counts of the messages written.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Written {
    /// `/canopus/fix` messages.
    pub fixes: usize,
    /// `/canopus/pose` messages.
    pub poses: usize,
    /// `/canopus/markers` messages.
    pub markers: usize,
}

type McapWriter = mcap::Writer<Cursor<Vec<u8>>>;

fn mcap_err(path: &Path) -> impl Fn(mcap::McapError) -> Error + '_ {
    move |e| Error::format(path, format!("writing MCAP: {e}"))
}

/// Writes the output bag of `frames` (stamps: one per run frame) to `path`, atomically.
pub fn write_run_bag(
    path: &Path,
    frames: &[FrameResult],
    stamps: &[StampNs],
    loc: &Localizer,
    out: &OutputFrame,
) -> Result<Written> {
    let err = mcap_err(path);
    // One compression thread: the same run writes the same bytes on any machine.
    let opts = mcap::WriteOptions::new().profile("ros2").library(concat!("canopus ", env!("CARGO_PKG_VERSION")));
    let opts = opts.compression_threads(0);
    let mut w = opts.create(Cursor::new(Vec::new())).map_err(&err)?;
    let mut meta = BTreeMap::from([("frame_id".to_string(), out.frame_id.clone())]);
    if let Some(e) = out.epsg {
        meta.insert("epsg".into(), e.to_string());
    }
    let pose_schema =
        w.add_schema(POSE_TYPE, "ros2msg", msgs::pose_with_covariance_stamped_schema().as_bytes()).map_err(&err)?;
    let marker_schema = w.add_schema(MARKERS_TYPE, "ros2msg", msgs::marker_array_schema().as_bytes()).map_err(&err)?;
    let ids = [
        w.add_channel(pose_schema, FIX_TOPIC, "cdr", &meta).map_err(&err)?,
        w.add_channel(pose_schema, POSE_TOPIC, "cdr", &meta).map_err(&err)?,
        w.add_channel(marker_schema, MARKERS_TOPIC, "cdr", &meta).map_err(&err)?,
    ];
    let mut n = Written::default();
    for f in frames {
        let stamp = *stamps.get(f.frame).ok_or_else(|| Error::Invalid(format!("no stamp for frame {}", f.frame)))?;
        write_frame(&mut w, ids, f, stamp, loc, &out.frame_id, &mut n).map_err(&err)?;
    }
    w.write_metadata(&mcap::records::Metadata { name: "canopus".into(), metadata: meta }).map_err(&err)?;
    w.finish().map_err(&err)?;
    let bytes = w.into_inner().into_inner();
    crate::io::maps::write_atomic(path, &bytes)?;
    Ok(n)
}

fn write_frame(
    w: &mut McapWriter,
    ids: [u16; 3],
    f: &FrameResult,
    stamp: StampNs,
    loc: &Localizer,
    frame_id: &str,
    n: &mut Written,
) -> mcap::McapResult<()> {
    let put = |w: &mut McapWriter, id: u16, seq: usize, data: Vec<u8>| {
        let h =
            mcap::records::MessageHeader { channel_id: id, sequence: seq as u32, log_time: stamp, publish_time: stamp };
        w.write_to_known_channel(&h, &data)
    };
    if let Some(t) = TimedFix::of(&f.fix, f.time) {
        let p = PlanarPose { x: t.easting, y: t.northing, yaw: t.heading_deg.to_radians(), covariance: t.covariance };
        put(w, ids[0], n.fixes, msgs::pose_with_covariance_stamped(stamp, frame_id, &p))?;
        n.fixes += 1;
    }
    let Some(pose) = f.pose else { return Ok(()) };
    let p = PlanarPose { x: pose.e, y: pose.n, yaw: pose.theta, covariance: f.covariance };
    put(w, ids[1], n.poses, msgs::pose_with_covariance_stamped(stamp, frame_id, &p))?;
    n.poses += 1;
    let (stems, matched) = markers(f, pose, loc);
    let sets = [
        MarkerSet { ns: "stems", cylinders: &stems, rgba: [0.95, 0.55, 0.1, 1.0] },
        MarkerSet { ns: "matched", cylinders: &matched, rgba: [0.1, 0.8, 0.3, 0.6] },
    ];
    put(w, ids[2], n.markers, msgs::marker_array(stamp, frame_id, &sets))?;
    n.markers += 1;
    Ok(())
}

/// The submap's stems at `pose` and the trees the fix matched.
fn markers(f: &FrameResult, pose: Pose2, loc: &Localizer) -> (Vec<Cylinder>, Vec<Cylinder>) {
    let stems = (f.submap.stems.iter().filter(|s| s.x.is_finite() && s.y.is_finite()))
        .map(|s| {
            let [x, y] = pose.apply([s.x, s.y]);
            Cylinder { x, y, radius_m: s.radius_m }
        })
        .collect();
    let matched = (f.fix.inliers.iter().filter_map(|&[_, tree]| loc.tree_position(tree)))
        .map(|[x, y]| Cylinder { x, y, radius_m: 0.3 })
        .collect();
    (stems, matched)
}
