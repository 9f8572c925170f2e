//! The ROS 2 messages canopus reads (`sensor_msgs/msg/PointCloud2`, `nav_msgs/msg/Odometry`,
//! `tf2_msgs/msg/TFMessage`) and writes (`geometry_msgs/msg/PoseWithCovarianceStamped`,
//! `visualization_msgs/msg/MarkerArray`), in plain CDR ([`super::cdr`]), with the `ros2msg`
//! schema texts of the written types.

use super::cdr::{CdrError, Reader, Writer};

/// `builtin_interfaces/Time` as nanoseconds since the epoch (negative times clamp to 0).
pub type StampNs = u64;

/// A stamp from `sec` and `nanosec`.
pub fn stamp_ns(sec: i32, nanosec: u32) -> StampNs {
    (i64::from(sec) * 1_000_000_000 + i64::from(nanosec)).max(0) as u64
}

/// `std_msgs/Header`.
#[derive(Debug, Clone, PartialEq)]
pub struct Header {
    /// The stamp, nanoseconds.
    pub stamp: StampNs,
    /// The frame id.
    pub frame_id: String,
}

fn header(r: &mut Reader) -> Result<Header, CdrError> {
    let (sec, nanosec) = (r.i32()?, r.u32()?);
    Ok(Header { stamp: stamp_ns(sec, nanosec), frame_id: r.string()? })
}

fn write_header(w: &mut Writer, stamp: StampNs, frame_id: &str) {
    w.i32((stamp / 1_000_000_000) as i32);
    w.u32((stamp % 1_000_000_000) as u32);
    w.string(frame_id);
}

/// A rigid transform: translation and unit quaternion `[x, y, z, w]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Transform {
    /// Translation, metres.
    pub t: [f64; 3],
    /// Rotation quaternion `[x, y, z, w]`.
    pub q: [f64; 4],
}

/// `nav_msgs/msg/Odometry`, the parts canopus uses.
#[derive(Debug, Clone, PartialEq)]
pub struct OdometryMsg {
    /// Header (frame: the odometry's fixed frame).
    pub header: Header,
    /// The moving frame (the robot's base).
    pub child_frame_id: String,
    /// The base's pose in the header's frame.
    pub pose: Transform,
}

/// Decodes an Odometry payload.
pub fn odometry(payload: &[u8]) -> Result<OdometryMsg, CdrError> {
    let mut r = Reader::new(payload)?;
    let header = header(&mut r)?;
    let child_frame_id = r.string()?;
    let (t, q) = (r.f64s::<3>()?, r.f64s::<4>()?);
    Ok(OdometryMsg { header, child_frame_id, pose: Transform { t, q } })
}

/// One `geometry_msgs/TransformStamped` of a TFMessage.
#[derive(Debug, Clone, PartialEq)]
pub struct TransformStamped {
    /// Header: stamp and parent frame.
    pub header: Header,
    /// The child frame.
    pub child_frame_id: String,
    /// The child's pose in the parent frame.
    pub transform: Transform,
}

/// Decodes a TFMessage payload.
pub fn tf_message(payload: &[u8]) -> Result<Vec<TransformStamped>, CdrError> {
    let mut r = Reader::new(payload)?;
    let n = r.count(80)?;
    (0..n)
        .map(|_| {
            let header = header(&mut r)?;
            let child_frame_id = r.string()?;
            let (t, q) = (r.f64s::<3>()?, r.f64s::<4>()?);
            Ok(TransformStamped { header, child_frame_id, transform: Transform { t, q } })
        })
        .collect()
}

/// One `sensor_msgs/PointField`.
#[derive(Debug, Clone, PartialEq)]
pub struct PointField {
    /// Field name.
    pub name: String,
    /// Byte offset in a point.
    pub offset: u32,
    /// Datatype code (1 int8 .. 8 float64).
    pub datatype: u8,
    /// Element count.
    pub count: u32,
}

/// `sensor_msgs/msg/PointCloud2`, its data borrowed from the payload.
#[derive(Debug, Clone, PartialEq)]
pub struct PointCloud2<'a> {
    /// Header (frame: the sensor's).
    pub header: Header,
    /// Rows (1 for an unorganised cloud).
    pub height: u32,
    /// Points per row.
    pub width: u32,
    /// The point layout.
    pub fields: Vec<PointField>,
    /// Whether the data is big-endian.
    pub is_bigendian: bool,
    /// Bytes per point.
    pub point_step: u32,
    /// Bytes per row.
    pub row_step: u32,
    /// The points.
    pub data: &'a [u8],
}

/// Decodes a PointCloud2 payload (the layout is checked by [`PointCloud2::column`]).
pub fn point_cloud2(payload: &[u8]) -> Result<PointCloud2<'_>, CdrError> {
    let mut r = Reader::new(payload)?;
    let header = header(&mut r)?;
    let (height, width) = (r.u32()?, r.u32()?);
    let n = r.count(13)?;
    let fields = (0..n)
        .map(|_| Ok(PointField { name: r.string()?, offset: r.u32()?, datatype: r.u8()?, count: r.u32()? }))
        .collect::<Result<Vec<_>, CdrError>>()?;
    let is_bigendian = r.u8()? != 0;
    let (point_step, row_step) = (r.u32()?, r.u32()?);
    let data = r.bytes()?;
    Ok(PointCloud2 { header, height, width, fields, is_bigendian, point_step, row_step, data })
}

/// Size in bytes of a PointField datatype.
fn datatype_size(datatype: u8) -> Option<usize> {
    match datatype {
        1 | 2 => Some(1),
        3 | 4 => Some(2),
        5..=7 => Some(4),
        8 => Some(8),
        _ => None,
    }
}

impl PointCloud2<'_> {
    /// Number of points.
    pub fn len(&self) -> usize {
        self.height as usize * self.width as usize
    }
    /// Whether the cloud has no points.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Checks that the data holds `height` rows of `width` points.
    pub fn check_layout(&self) -> Result<(), CdrError> {
        if self.is_bigendian {
            return Err(CdrError("big-endian point data; canopus reads little-endian clouds".into()));
        }
        if self.point_step == 0 && !self.is_empty() {
            return Err(CdrError(format!("{} points of 0 bytes", self.len())));
        }
        let row = (self.width as usize).checked_mul(self.point_step as usize);
        let rows_fit = row.is_some_and(|row| row <= self.row_step as usize || self.height <= 1);
        let need = (self.height as usize)
            .saturating_sub(1)
            .saturating_mul(self.row_step as usize)
            .saturating_add(row.unwrap_or(usize::MAX));
        if !rows_fit || (!self.is_empty() && need > self.data.len()) {
            return Err(CdrError(format!(
                "{} x {} points of {} bytes (rows of {}) do not fit in {} bytes of data",
                self.height,
                self.width,
                self.point_step,
                self.row_step,
                self.data.len()
            )));
        }
        Ok(())
    }
    /// The values of field `name` as f64, one per point, or `None` when the cloud has no such
    /// field; an error when its type or offset does not fit the point.
    pub fn column(&self, name: &str) -> Result<Option<Vec<f64>>, CdrError> {
        let Some(f) = self.fields.iter().find(|f| f.name == name) else { return Ok(None) };
        let size = datatype_size(f.datatype)
            .ok_or_else(|| CdrError(format!("field '{name}' has an unknown datatype {}", f.datatype)))?;
        if f.offset as usize + size > self.point_step as usize {
            let (o, s) = (f.offset, self.point_step);
            return Err(CdrError(format!("field '{name}' at offset {o} ({size} bytes) overruns the {s}-byte point")));
        }
        let mut out = Vec::with_capacity(self.len());
        for row in 0..self.height as usize {
            for col in 0..self.width as usize {
                let at = row * self.row_step as usize + col * self.point_step as usize + f.offset as usize;
                out.push(value(&self.data[at..at + size], f.datatype));
            }
        }
        Ok(Some(out))
    }
}

fn value(b: &[u8], datatype: u8) -> f64 {
    match datatype {
        1 => f64::from(b[0] as i8),
        2 => f64::from(b[0]),
        3 => f64::from(i16::from_le_bytes([b[0], b[1]])),
        4 => f64::from(u16::from_le_bytes([b[0], b[1]])),
        5 => f64::from(i32::from_le_bytes([b[0], b[1], b[2], b[3]])),
        6 => f64::from(u32::from_le_bytes([b[0], b[1], b[2], b[3]])),
        7 => f64::from(f32::from_le_bytes([b[0], b[1], b[2], b[3]])),
        _ => f64::from_le_bytes(b[..8].try_into().expect("8 bytes")),
    }
}

/// A 2-D pose with its covariance, for PoseWithCovarianceStamped.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlanarPose {
    /// Easting (x), metres.
    pub x: f64,
    /// Northing (y), metres.
    pub y: f64,
    /// Heading, radians counter-clockwise from east.
    pub yaw: f64,
    /// Covariance over (x m, y m, heading deg).
    pub covariance: [[f64; 3]; 3],
}

/// The variance written for z, roll and pitch, which a 2-D fix does not observe (m², rad²).
pub const UNOBSERVED_VARIANCE: f64 = 1e6;

/// The 6x6 row-major covariance over (x, y, z, roll, pitch, yaw) of a planar pose.
pub fn covariance_6x6(c: &[[f64; 3]; 3]) -> [f64; 36] {
    let mut out = [0.0; 36];
    let (idx, scale) = ([0usize, 1, 5], [1.0, 1.0, 1f64.to_radians()]);
    for i in 0..3 {
        for j in 0..3 {
            out[idx[i] * 6 + idx[j]] = c[i][j] * scale[i] * scale[j];
        }
    }
    for k in [2, 3, 4] {
        out[k * 6 + k] = UNOBSERVED_VARIANCE;
    }
    out
}

fn write_pose(w: &mut Writer, x: f64, y: f64, z: f64, yaw: f64) {
    let (s, c) = (yaw / 2.0).sin_cos();
    w.f64s(&[x, y, z, 0.0, 0.0, s, c]);
}

/// Encodes a PoseWithCovarianceStamped.
pub fn pose_with_covariance_stamped(stamp: StampNs, frame_id: &str, p: &PlanarPose) -> Vec<u8> {
    let mut w = Writer::default();
    write_header(&mut w, stamp, frame_id);
    write_pose(&mut w, p.x, p.y, 0.0, p.yaw);
    w.f64s(&covariance_6x6(&p.covariance));
    w.finish()
}

/// One cylinder of a MarkerArray: a stem or a tree.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cylinder {
    /// Centre, map frame, metres.
    pub x: f64,
    /// Centre, map frame, metres.
    pub y: f64,
    /// Radius, metres.
    pub radius_m: f64,
}

/// A namespace of markers: its cylinders and their colour (RGBA, 0..1).
pub struct MarkerSet<'a> {
    /// Marker namespace.
    pub ns: &'a str,
    /// The cylinders.
    pub cylinders: &'a [Cylinder],
    /// Their colour.
    pub rgba: [f32; 4],
}

/// Marker type CYLINDER, actions ADD and DELETEALL.
const CYLINDER: i32 = 3;
const ADD: i32 = 0;
const DELETE_ALL: i32 = 3;
/// Height of a stem marker, metres.
const MARKER_HEIGHT_M: f64 = 2.0;

/// Encodes a MarkerArray: a DELETEALL marker (the previous frame's markers go), then one
/// CYLINDER per cylinder of each set, ids counted per namespace.
pub fn marker_array(stamp: StampNs, frame_id: &str, sets: &[MarkerSet]) -> Vec<u8> {
    let mut w = Writer::default();
    w.u32(1 + sets.iter().map(|s| s.cylinders.len() as u32).sum::<u32>());
    let clear = Cylinder { x: 0.0, y: 0.0, radius_m: 0.0 };
    marker(&mut w, stamp, frame_id, ("", 0), DELETE_ALL, &clear, [0.0; 4]);
    for s in sets {
        for (id, c) in s.cylinders.iter().enumerate() {
            marker(&mut w, stamp, frame_id, (s.ns, id as i32), ADD, c, s.rgba);
        }
    }
    w.finish()
}

fn marker(
    w: &mut Writer,
    stamp: StampNs,
    frame_id: &str,
    (ns, id): (&str, i32),
    action: i32,
    c: &Cylinder,
    rgba: [f32; 4],
) {
    write_header(w, stamp, frame_id);
    w.string(ns);
    w.i32(id);
    w.i32(CYLINDER);
    w.i32(action);
    write_pose(w, c.x, c.y, MARKER_HEIGHT_M / 2.0, 0.0);
    let d = (2.0 * c.radius_m).max(0.1);
    w.f64s(&[d, d, MARKER_HEIGHT_M]);
    rgba.iter().for_each(|&v| w.f32(v));
    w.i32(0); // lifetime: forever
    w.u32(0);
    w.u8(0); // frame_locked
    w.u32(0); // points
    w.u32(0); // colors
    w.string(""); // texture_resource
    write_header(w, 0, ""); // texture: sensor_msgs/CompressedImage
    w.string("");
    w.u32(0);
    w.u32(0); // uv_coordinates
    w.string(""); // text
    w.string(""); // mesh_resource
    w.string(""); // mesh_file: filename, data
    w.u32(0);
    w.u8(0); // mesh_use_embedded_materials
}

const SEPARATOR: &str = "================================================================================\n";

/// The `ros2msg` schema text of a type with its dependencies, as rosbag2 writes it.
fn schema(main: &str, deps: &[(&str, &str)]) -> String {
    let mut s = main.to_string();
    for (name, text) in deps {
        s.push_str(SEPARATOR);
        s.push_str(&format!("MSG: {name}\n{text}"));
    }
    s
}

const HEADER: (&str, &str) = ("std_msgs/Header", "builtin_interfaces/Time stamp\nstring frame_id\n");
const TIME: (&str, &str) = ("builtin_interfaces/Time", "int32 sec\nuint32 nanosec\n");
const POSE: (&str, &str) = ("geometry_msgs/Pose", "Point position\nQuaternion orientation\n");
const POINT: (&str, &str) = ("geometry_msgs/Point", "float64 x\nfloat64 y\nfloat64 z\n");
const QUATERNION: (&str, &str) = ("geometry_msgs/Quaternion", "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n");

/// The schema of `geometry_msgs/msg/PoseWithCovarianceStamped`.
pub fn pose_with_covariance_stamped_schema() -> String {
    let pwc = ("geometry_msgs/PoseWithCovariance", "Pose pose\nfloat64[36] covariance\n");
    schema(
        "std_msgs/Header header\ngeometry_msgs/PoseWithCovariance pose\n",
        &[HEADER, TIME, pwc, POSE, POINT, QUATERNION],
    )
}

/// The schema of `visualization_msgs/msg/MarkerArray` (the Marker of ROS 2 Humble and later).
pub fn marker_array_schema() -> String {
    let marker = "std_msgs/Header header\nstring ns\nint32 id\nint32 type\nint32 action\n\
        geometry_msgs/Pose pose\ngeometry_msgs/Vector3 scale\nstd_msgs/ColorRGBA color\n\
        builtin_interfaces/Duration lifetime\nbool frame_locked\ngeometry_msgs/Point[] points\n\
        std_msgs/ColorRGBA[] colors\nstring texture_resource\nsensor_msgs/CompressedImage texture\n\
        UVCoordinate[] uv_coordinates\nstring text\nstring mesh_resource\nMeshFile mesh_file\n\
        bool mesh_use_embedded_materials\n";
    let deps = [
        ("visualization_msgs/Marker", marker),
        HEADER,
        TIME,
        POSE,
        POINT,
        QUATERNION,
        ("geometry_msgs/Vector3", "float64 x\nfloat64 y\nfloat64 z\n"),
        ("std_msgs/ColorRGBA", "float32 r\nfloat32 g\nfloat32 b\nfloat32 a\n"),
        ("builtin_interfaces/Duration", "int32 sec\nuint32 nanosec\n"),
        ("sensor_msgs/CompressedImage", "std_msgs/Header header\nstring format\nuint8[] data\n"),
        ("visualization_msgs/UVCoordinate", "float32 u\nfloat32 v\n"),
        ("visualization_msgs/MeshFile", "string filename\nuint8[] data\n"),
    ];
    schema("visualization_msgs/Marker[] markers\n", &deps)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cloud_payload(fields: &[(&str, u32, u8)], step: u32, points: &[Vec<u8>]) -> Vec<u8> {
        let mut w = Writer::default();
        write_header(&mut w, 1_700_000_000_500_000_000, "os_sensor");
        w.u32(1);
        w.u32(points.len() as u32);
        w.u32(fields.len() as u32);
        for (name, offset, datatype) in fields {
            w.string(name);
            w.u32(*offset);
            w.u8(*datatype);
            w.u32(1);
        }
        w.u8(0);
        w.u32(step);
        w.u32(step * points.len() as u32);
        w.u32((step as usize * points.len()) as u32);
        let mut bytes = w.finish();
        points.iter().for_each(|p| bytes.extend_from_slice(p));
        bytes.push(1); // is_dense
        bytes
    }

    #[test]
    fn a_cloud_reads_its_columns_in_float32_and_float64() {
        let p = |x: f32, y: f64| [x.to_le_bytes().to_vec(), vec![0; 4], y.to_le_bytes().to_vec()].concat();
        let payload = cloud_payload(&[("x", 0, 7), ("y", 8, 8)], 16, &[p(1.5, -2.25), p(3.0, 4.0)]);
        let c = point_cloud2(&payload).unwrap();
        c.check_layout().unwrap();
        assert_eq!((c.header.stamp, c.header.frame_id.as_str()), (1_700_000_000_500_000_000, "os_sensor"));
        assert_eq!(c.column("x").unwrap().unwrap(), vec![1.5, 3.0]);
        assert_eq!(c.column("y").unwrap().unwrap(), vec![-2.25, 4.0]);
        assert_eq!(c.column("z").unwrap(), None);
        let bad = cloud_payload(&[("x", 14, 8)], 16, &[vec![0; 16]]);
        let e = point_cloud2(&bad).unwrap().column("x").unwrap_err().0;
        assert!(e.contains("overruns"), "{e}");
    }

    #[test]
    fn the_written_pose_has_the_fix_covariance_in_radians() {
        let c = [[0.04, 0.01, 0.5], [0.01, 0.09, 0.0], [0.5, 0.0, 4.0]];
        let p = PlanarPose { x: 404_000.5, y: 3_285_000.25, yaw: 0.5, covariance: c };
        let bytes = pose_with_covariance_stamped(1_000_000_123, "map", &p);
        let mut r = Reader::new(&bytes).unwrap();
        let h = header(&mut r).unwrap();
        assert_eq!((h.stamp, h.frame_id.as_str()), (1_000_000_123, "map"));
        let pose = r.f64s::<7>().unwrap();
        assert_eq!((pose[0], pose[1]), (404_000.5, 3_285_000.25));
        assert!((2.0 * pose[5].atan2(pose[6]) - 0.5).abs() < 1e-12);
        let cov = r.f64s::<36>().unwrap();
        assert_eq!((cov[0], cov[1], cov[7]), (0.04, 0.01, 0.09));
        assert!((cov[35] - 4.0 * 1f64.to_radians().powi(2)).abs() < 1e-15);
        assert!((cov[5] - 0.5 * 1f64.to_radians()).abs() < 1e-15);
        assert_eq!(cov[14], UNOBSERVED_VARIANCE);
    }
}
