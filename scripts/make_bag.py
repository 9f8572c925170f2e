#!/usr/bin/env python3
"""Writes ROS 2 bags (MCAP, as rosbag2 writes them) for canopus to replay: profile "ros2",
message encoding "cdr" (little-endian, encapsulation header 00 01 00 00), schema encoding
"ros2msg" with the full .msg text of each type and its dependencies (each dependency after
an 80 '=' line and a "MSG: pkg/Name" line, depth first, in rosbag2's order). Chunks are
zstd-compressed; the chunk, data-section and summary CRCs are written. One metadata record,
"canopus", holds the command and its parameters. Channels carry no QoS metadata.

    python3 scripts/make_bag.py sim WORLD_DIR OUT.mcap --odometry-csv ODOM.csv \\
        [--drift 0.02] [--heading-drift-deg-per-m 0.05] [--seed 1] [--speed 1.0] \\
        [--t0 1700000000] [--float32] [--unknown-layout-from K]
    python3 scripts/make_bag.py wildplaces V04_DIR OUT.mcap --odometry-csv ODOM.csv \\
        [--drift 0.02] [--heading-drift-deg-per-m 0.05] [--seed 1] [--frames A..B]

For example, with a Python that has numpy, laspy[lazrs] and mcap:

    target/release/canopus synth -o /tmp/bagworld --poses 40
    /tmp/canopus-ci-venv/bin/python scripts/make_bag.py sim /tmp/bagworld \\
        /tmp/bag_sim.mcap --odometry-csv /tmp/bag_sim_odom.csv
    /tmp/canopus-ci-venv/bin/python scripts/make_bag.py wildplaces \\
        ../shared/data/WildPlaces/V04 /tmp/bag_v04.mcap --odometry-csv /tmp/bag_v04_odom.csv

It prints one line: frames, points (trees for wildplaces), bytes, duration of the bag.

sim reads a world written by `canopus synth` (scans/<path>_<pose:04>.laz and .json; the
first path by name, its poses in order). Topics:
- /tf_static (tf2_msgs/msg/TFMessage), once at the first stamp: base_link -> os_sensor,
  translation (0, 0, sensor_z_m), identity rotation;
- /os_cloud (sensor_msgs/msg/PointCloud2), frame os_sensor (z = 0 at the sensor): x, y, z
  FLOAT64 at 0, 8, 16, intensity FLOAT32 at 24, ring UINT16 at 28, t UINT32 at 30 (ns since
  the scan start), point_step 34; with --float32 x, y, z FLOAT32 at 0, 4, 8, intensity 12,
  ring 16, t 18, point_step 22;
- /odom (nav_msgs/msg/Odometry), frame odom, child base_link: the drifted odometry, z = 0;
- /ground_truth (nav_msgs/msg/Odometry), frame map, child base_link: (easting, northing, 0)
  and the heading as a yaw quaternion.
Stamps: t_0 = t0, t_k = t_(k-1) + (2-D step length)/speed.

wildplaces reads Wild-Places V-04 (trajectory.txt and TreeManagerState_<i>.csv; frames
A..B is half-open, all frames by default). Topics:
- /tf_static: base_link -> sensor, identity;
- /trees (sensor_msgs/msg/PointCloud2), frame sensor, stamp = the trajectory timestamp: one
  point per tree, x, y, z, radius (dbh / 2), score, all FLOAT32 at 0, 4, 8, 12, 16,
  point_step 20;
- /odom: frame odom, child base_link: the trajectory pose drifted in the horizontal plane
  (true z, roll and pitch);
- /ground_truth: frame map, child base_link: the trajectory pose as in the file.

Drift (both): each true 2-D step, in the previous robot frame, is scaled by (1 + s) with
s = +-drift, gets normal noise of 0.01 * d per axis (d = step length), and its heading
change gets b * d plus normal noise of 0.05 deg * d, b = +-heading_drift_deg_per_m. The
signs of s and b, then the noise, come from numpy default_rng(seed) in that order. The
drifted steps are integrated from the first true pose.

ODOM.csv: `t,dx,dy,dheading_deg`, one row per frame, differenced from the odom poses as
written (row 0: zeros), t = stamp - first stamp in seconds, floats written with repr().
"""
import argparse
import json
import math
import re
import sys
from pathlib import Path

import numpy as np
from mcap.writer import CompressionType, Writer
from mcap.writer import __version__ as MCAP_VERSION

# The .msg definitions (fields, constants and defaults as in ROS 2 Humble and Jazzy).
MSGS = {
    "builtin_interfaces/Time": "# A point in time: whole seconds and nanoseconds.\n"
    "int32 sec\nuint32 nanosec\n",
    "std_msgs/Header": "# Stamp and coordinate frame of stamped data.\n"
    "builtin_interfaces/Time stamp\nstring frame_id\n",
    "geometry_msgs/Point": "float64 x\nfloat64 y\nfloat64 z\n",
    "geometry_msgs/Vector3": "float64 x\nfloat64 y\nfloat64 z\n",
    "geometry_msgs/Quaternion": "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n",
    "geometry_msgs/Pose": "Point position\nQuaternion orientation\n",
    "geometry_msgs/PoseWithCovariance": "Pose pose\n\n"
    "# Row-major 6x6 covariance of (x, y, z, roll, pitch, yaw).\nfloat64[36] covariance\n",
    "geometry_msgs/Twist": "Vector3 linear\nVector3 angular\n",
    "geometry_msgs/TwistWithCovariance": "Twist twist\nfloat64[36] covariance\n",
    "geometry_msgs/Transform": "Vector3 translation\nQuaternion rotation\n",
    "geometry_msgs/TransformStamped": "std_msgs/Header header\n"
    "string child_frame_id # the frame this transform leads to\nTransform transform\n",
    "tf2_msgs/TFMessage": "geometry_msgs/TransformStamped[] transforms\n",
    "nav_msgs/Odometry": "# Pose in header.frame_id, twist in child_frame_id.\n"
    "std_msgs/Header header\nstring child_frame_id\n"
    "geometry_msgs/PoseWithCovariance pose\ngeometry_msgs/TwistWithCovariance twist\n",
    "sensor_msgs/PointField": "uint8 INT8    = 1\nuint8 UINT8   = 2\nuint8 INT16   = 3\n"
    "uint8 UINT16  = 4\nuint8 INT32   = 5\nuint8 UINT32  = 6\nuint8 FLOAT32 = 7\n"
    "uint8 FLOAT64 = 8\n\nstring name      # field name\nuint32 offset    # bytes from the "
    "point start\nuint8  datatype  # one of the constants above\nuint32 count\n",
    "sensor_msgs/PointCloud2": "# Points as a binary blob laid out by fields.\n"
    "std_msgs/Header header\n\nuint32 height\nuint32 width\n\nPointField[] fields\n\n"
    "bool    is_bigendian\nuint32  point_step   # bytes per point\n"
    "uint32  row_step     # bytes per row\nuint8[] data         # row_step * height bytes\n"
    "\nbool is_dense        # no invalid points\n",
}
PRIMITIVES = {"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16",
              "uint16", "int32", "uint32", "int64", "uint64", "string", "wstring"}
SEPARATOR = "=" * 80 + "\n"
FLOAT32, FLOAT64, UINT16, UINT32 = 7, 8, 4, 6
NUMPY_TYPE = {FLOAT32: "<f4", FLOAT64: "<f8", UINT16: "<u2", UINT32: "<u4"}


def dependencies(name):
    """The sorted types that the fields of `name` use, package-qualified."""
    package = name.split("/")[0]
    found = set()
    for line in MSGS[name].splitlines():
        words = line.split("#")[0].split()
        kind = words[0].split("[")[0] if words else ""
        if kind and kind not in PRIMITIVES:
            found.add(kind if "/" in kind else f"{package}/{kind}")
    return sorted(found)


def full_definition(type_name):
    """The ros2msg schema text of e.g. "nav_msgs/msg/Odometry", as rosbag2 composes it."""
    seen = set()

    def expand(name):
        text = MSGS[name]
        for dep in dependencies(name):
            if dep not in seen:
                seen.add(dep)
                text += "\n" + SEPARATOR + f"MSG: {dep}\n" + expand(dep)
        return text

    package, _, short = type_name.split("/")
    return expand(f"{package}/{short}")


class Cdr:
    """A little-endian CDR (XCDR1) buffer; alignment counts from after the 4-byte header."""

    def __init__(self):
        self.buf = bytearray(b"\x00\x01\x00\x00")

    def pack(self, kind, *values):
        """Values of one struct kind ("B", "I", "i", "d"), aligned to their size."""
        dtype = np.dtype("<" + kind)
        self.buf += b"\x00" * (-(len(self.buf) - 4) % dtype.itemsize)
        self.buf += np.array(values, dtype=dtype).tobytes()

    def string(self, text):
        """A UTF-8 string: its length with the NUL, the bytes, the NUL."""
        raw = text.encode()
        self.pack("I", len(raw) + 1)
        self.buf += raw + b"\x00"

    def header(self, stamp, frame_id):
        """A std_msgs/Header: stamp (sec, nanosec) and frame_id."""
        self.pack("i", stamp[0])
        self.pack("I", stamp[1])
        self.string(frame_id)


def point_cloud2(stamp, frame_id, fields, step, data, width, dense=True):
    """The CDR of a sensor_msgs/msg/PointCloud2 of one row."""
    c = Cdr()
    c.header(stamp, frame_id)
    c.pack("I", 1, width)
    c.pack("I", len(fields))
    for name, offset, datatype in fields:
        c.string(name)
        c.pack("I", offset)
        c.pack("B", datatype)
        c.pack("I", 1)
    c.pack("B", 0)
    c.pack("I", step, step * width)
    c.pack("I", len(data))
    c.buf += data
    c.pack("B", int(dense))
    return bytes(c.buf)


def odometry(stamp, frame_id, child, position, quat):
    """The CDR of a nav_msgs/msg/Odometry with zero covariances and twist."""
    c = Cdr()
    c.header(stamp, frame_id)
    c.string(child)
    c.pack("d", *position, *quat)
    c.pack("d", *([0.0] * (36 + 6 + 36)))
    return bytes(c.buf)


def tf_message(stamp, parent, child, translation):
    """The CDR of a tf2_msgs/msg/TFMessage of one identity-rotation transform."""
    c = Cdr()
    c.pack("I", 1)
    c.header(stamp, parent)
    c.string(child)
    c.pack("d", *translation, 0.0, 0.0, 0.0, 1.0)
    return bytes(c.buf)


class Bag:
    """An MCAP writer with one channel per topic and time-ordered writes."""

    def __init__(self, path):
        self.writer = Writer(str(path), compression=CompressionType.ZSTD,
                             enable_crcs=True, enable_data_crcs=True)
        self.writer.start(profile="ros2",
                          library=f"mcap-python/{MCAP_VERSION}; canopus scripts/make_bag.py")
        self.schemas, self.channels, self.counts = {}, {}, {}

    def topic(self, topic, type_name):
        """Registers a channel "cdr" of type_name, its schema once per type."""
        if type_name not in self.schemas:
            data = full_definition(type_name).encode()
            self.schemas[type_name] = self.writer.register_schema(type_name, "ros2msg", data)
        self.channels[topic] = self.writer.register_channel(topic, "cdr",
                                                            self.schemas[type_name])
        self.counts[topic] = 0

    def write(self, topic, stamp, data):
        """One message, log and publish time = stamp, sequence = its index on the topic."""
        t_ns = stamp[0] * 1_000_000_000 + stamp[1]
        self.writer.add_message(self.channels[topic], log_time=t_ns, data=data,
                                publish_time=t_ns, sequence=self.counts[topic])
        self.counts[topic] += 1

    def close(self, metadata):
        """Writes the "canopus" metadata record, the summary and the footer."""
        self.writer.add_metadata("canopus", {k: str(v) for k, v in metadata.items()})
        self.writer.finish()


def to_stamp(t):
    """(sec, nanosec) of a time in seconds, nanosec rounded, carried at 1e9."""
    sec = math.floor(t)
    nsec = round((t - sec) * 1e9)
    return (sec + 1, 0) if nsec >= 1_000_000_000 else (sec, nsec)


def stamp_seconds(stamp, first):
    """Seconds from the stamp `first` to `stamp`, from the integer nanoseconds."""
    return ((stamp[0] - first[0]) * 1_000_000_000 + stamp[1] - first[1]) / 1e9


def yaw_quaternion(yaw):
    """(x, y, z, w) of a rotation by `yaw` radians about z, w >= 0."""
    yaw = math.remainder(yaw, 2 * math.pi)
    return (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))


def quaternion_yaw(q):
    """The heading of the x axis of the rotation q = (x, y, z, w): atan2(R10, R00)."""
    x, y, z, w = q
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def quaternion_multiply(a, b):
    """The Hamilton product a * b of (x, y, z, w) quaternions."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw, aw * bw - ax * bx - ay * by - az * bz)


def wrap(angle):
    """An angle in radians wrapped to [-pi, pi]."""
    return np.arctan2(np.sin(angle), np.cos(angle))


def relative_steps(x, y, yaw):
    """Each step k-1 -> k in frame k-1: arrays dx, dy, dyaw (radians)."""
    ex, ey = np.diff(x), np.diff(y)
    c, s = np.cos(yaw[:-1]), np.sin(yaw[:-1])
    return c * ex + s * ey, -s * ex + c * ey, wrap(np.diff(yaw))


def drift_steps(dx, dy, dyaw, drift, heading_drift_deg_per_m, seed):
    """The steps with the scale, heading drift and noise of the module docstring."""
    rng = np.random.default_rng(seed)
    s_sign, b_sign = rng.choice([-1.0, 1.0], size=2)
    noise = rng.standard_normal((len(dx), 3))
    d = np.hypot(dx, dy)
    scale = 1.0 + s_sign * drift
    b = b_sign * heading_drift_deg_per_m
    heading = dyaw + np.radians(b * d + 0.05 * d * noise[:, 2])
    return dx * scale + 0.01 * d * noise[:, 0], dy * scale + 0.01 * d * noise[:, 1], heading


def integrate(x0, y0, yaw0, dx, dy, dyaw):
    """Poses x, y, yaw from (x0, y0, yaw0) through the relative steps."""
    x, y, yaw = [x0], [y0], [yaw0]
    for sx, sy, sh in zip(dx, dy, dyaw):
        c, s = math.cos(yaw[-1]), math.sin(yaw[-1])
        x.append(x[-1] + c * sx - s * sy)
        y.append(y[-1] + s * sx + c * sy)
        yaw.append(yaw[-1] + sh)
    return np.array(x), np.array(y), np.array(yaw)


def drifted_track(x, y, yaw, args):
    """The drifted odometry poses x, y, yaw of the true poses."""
    steps = drift_steps(*relative_steps(x, y, yaw), args.drift,
                        args.heading_drift_deg_per_m, args.seed)
    return integrate(x[0], y[0], yaw[0], *steps)


def write_odometry_csv(path, stamps, xs, ys, quats):
    """ODOM.csv from the odom poses as written: one row per frame."""
    yaws = np.array([quaternion_yaw(q) for q in quats])
    dx, dy, dyaw = relative_steps(np.asarray(xs, float), np.asarray(ys, float), yaws)
    rows = ["t,dx,dy,dheading_deg", "0.0,0.0,0.0,0.0"]
    for k in range(1, len(stamps)):
        t = stamp_seconds(stamps[k], stamps[0])
        rows.append(f"{t!r},{float(dx[k - 1])!r},{float(dy[k - 1])!r},"
                    f"{float(np.degrees(dyaw[k - 1]))!r}")
    Path(path).write_text("\n".join(rows) + "\n")


def pack_points(columns, fields, step):
    """The point bytes: one record of `step` bytes per point, the columns at their offsets."""
    names = [f[0] for f in fields]
    dtype = np.dtype({"names": names, "formats": [NUMPY_TYPE[f[2]] for f in fields],
                      "offsets": [f[1] for f in fields], "itemsize": step})
    points = np.zeros(len(columns[names[0]]), dtype=dtype)
    for name in names:
        points[name] = columns[name]
    return points.tobytes()


def cloud_layout(float32):
    """(fields, point_step) of /os_cloud: [(name, offset, datatype)]."""
    if float32:
        return [("x", 0, FLOAT32), ("y", 4, FLOAT32), ("z", 8, FLOAT32),
                ("intensity", 12, FLOAT32), ("ring", 16, UINT16), ("t", 18, UINT32)], 22
    return [("x", 0, FLOAT64), ("y", 8, FLOAT64), ("z", 16, FLOAT64),
            ("intensity", 24, FLOAT32), ("ring", 28, UINT16), ("t", 30, UINT32)], 34


def unknown_layout(fields):
    """The same fields with x, y, z renamed (a layout no reader can place), for error tests."""
    return [("p" + name if name in "xyz" else name, offset, kind) for name, offset, kind in fields]


def scan_columns(laz_path, sensor_z):
    """The columns of one scan in the sensor frame (z = 0 at the sensor)."""
    import laspy

    las = laspy.read(str(laz_path))
    names = set(las.point_format.dimension_names)
    n = len(las.points)
    t = np.zeros(n)
    if "gps_time" in names and n and np.any(las.gps_time != las.gps_time[0]):
        t = np.round((las.gps_time - las.gps_time.min()) * 1e9)
    ring = las.scanner_channel if "scanner_channel" in names else np.zeros(n)
    return {"x": np.asarray(las.x), "y": np.asarray(las.y),
            "z": np.asarray(las.z) - sensor_z, "intensity": np.asarray(las.intensity),
            "ring": np.asarray(ring), "t": np.clip(t, 0, 2**32 - 1)}


def load_world(world_dir):
    """The sidecars of the first path by name, in pose order."""
    sidecars = [json.loads(p.read_text()) | {"laz": p.with_suffix(".laz")}
                for p in sorted(Path(world_dir, "scans").glob("*.json"))]
    if not sidecars:
        sys.exit(f"make_bag.py: no scans/*.json in {world_dir}")
    first = min(s["path"] for s in sidecars)
    scans = sorted((s for s in sidecars if s["path"] == first), key=lambda s: s["pose"])
    heights = {s["sensor_z_m"] for s in scans}
    if len(heights) != 1:
        sys.exit(f"make_bag.py: the sidecars of {first} differ in sensor_z_m: {sorted(heights)}")
    return scans


def sim_stamps(x, y, t0, speed):
    """Stamps at t0 plus the cumulative 2-D path length over speed."""
    t = [float(t0)]
    for k in range(1, len(x)):
        t.append(t[-1] + math.hypot(x[k] - x[k - 1], y[k] - y[k - 1]) / speed)
    return [to_stamp(v) for v in t]


def open_bag(path, cloud_topic):
    """A bag with the four topics: /tf_static, the cloud, /odom and /ground_truth."""
    bag = Bag(path)
    bag.topic("/tf_static", "tf2_msgs/msg/TFMessage")
    bag.topic(cloud_topic, "sensor_msgs/msg/PointCloud2")
    bag.topic("/odom", "nav_msgs/msg/Odometry")
    bag.topic("/ground_truth", "nav_msgs/msg/Odometry")
    return bag


def write_poses(bag, stamp, odom, truth):
    """/odom and /ground_truth at one stamp; odom and truth are (position, quaternion)."""
    bag.write("/odom", stamp, odometry(stamp, "odom", "base_link", *odom))
    bag.write("/ground_truth", stamp, odometry(stamp, "map", "base_link", *truth))


def run_sim(args):
    """The sim subcommand: (frames, points, stamps)."""
    scans = load_world(args.input)
    x = np.array([s["easting"] for s in scans])
    y = np.array([s["northing"] for s in scans])
    yaw = np.radians([s["heading_deg"] for s in scans])
    sensor_z = scans[0]["sensor_z_m"]
    stamps = sim_stamps(x, y, args.t0, args.speed)
    ox, oy, oyaw = drifted_track(x, y, yaw, args)
    odom_q = [yaw_quaternion(v) for v in oyaw]
    fields, step = cloud_layout(args.float32)
    bag = open_bag(args.output, "/os_cloud")
    bag.write("/tf_static", stamps[0], tf_message(stamps[0], "base_link", "os_sensor",
                                                  (0.0, 0.0, sensor_z)))
    points = 0
    for k, scan in enumerate(scans):
        data = pack_points(scan_columns(scan["laz"], sensor_z), fields, step)
        points += len(data) // step
        layout = fields if k < args.unknown_layout_from else unknown_layout(fields)
        bag.write("/os_cloud", stamps[k], point_cloud2(stamps[k], "os_sensor", layout, step,
                                                       data, len(data) // step))
        write_poses(bag, stamps[k], ((ox[k], oy[k], 0.0), odom_q[k]),
                    ((x[k], y[k], 0.0), yaw_quaternion(yaw[k])))
    bag.close(run_metadata(args, "sim", path=scans[0]["path"], frame_count=len(scans)))
    write_odometry_csv(args.odometry_csv, stamps, ox, oy, odom_q)
    return len(scans), points, stamps


def run_metadata(args, command, **extra):
    """The key-value pairs of the "canopus" metadata record."""
    keys = [k for k in vars(args) if k not in ("func", "output", "odometry_csv")]
    return {"generator": "scripts/make_bag.py", "command": command,
            **{k: getattr(args, k) for k in keys}, **extra}


def load_trajectory(v04_dir, frames_text):
    """The chosen frames' range, timestamps, positions (n, 3) and quaternions (n, 4)."""
    rows = np.loadtxt(Path(v04_dir, "trajectory.txt"), comments="#", ndmin=2)
    frames = parse_frames(frames_text, len(rows))
    rows = rows[frames.start:frames.stop]
    return frames, rows[:, 0], rows[:, 1:4], rows[:, 4:8]


def tree_csvs(v04_dir, frames):
    """The TreeManagerState CSV of each frame; exits naming the first one missing."""
    paths = [Path(v04_dir, f"TreeManagerState_{i}.csv") for i in frames]
    for path in paths:
        if not path.is_file():
            sys.exit(f"make_bag.py: missing {path}")
    return paths


def load_trees(csv_path):
    """The trees of one frame as columns x, y, z, radius, score."""
    lines = Path(csv_path).read_text().splitlines()
    head = lines[0].split(",")
    wanted = [head.index(name) for name in ("location_x", "location_y", "location_z",
                                            "dbh", "dbh_approximation", "score")]
    cells = (line.split(",") for line in lines[1:] if line)
    table = np.array([[float(c[j] or "nan") for j in wanted] for c in cells]).reshape(-1, 6)
    x, y, z, dbh, approx, score = table.T
    dbh = np.where(np.isfinite(dbh) & (dbh > 0), dbh, approx)
    return {"x": x, "y": y, "z": z, "radius": dbh / 2, "score": score}


def tree_cloud(stamp, columns):
    """The /trees PointCloud2: x, y, z, radius, score, FLOAT32 at 0, 4, 8, 12, 16."""
    fields = [(n, 4 * i, FLOAT32) for i, n in enumerate(["x", "y", "z", "radius", "score"])]
    dense = all(np.isfinite(v).all() for v in columns.values())
    return point_cloud2(stamp, "sensor", fields, 20, pack_points(columns, fields, 20),
                        len(columns["x"]), dense)


def parse_frames(text, count):
    """The half-open range A..B of frames, checked against the trajectory."""
    match = re.fullmatch(r"(\d+)\.\.(\d+)", text or f"0..{count}")
    if not match or not int(match[1]) < int(match[2]) <= count:
        sys.exit(f"make_bag.py: --frames must be A..B with 0 <= A < B <= {count}: {text}")
    return range(int(match[1]), int(match[2]))


def run_wildplaces(args):
    """The wildplaces subcommand: (frames, trees, stamps)."""
    frames, times, positions, quats = load_trajectory(args.input, args.frames)
    csvs = tree_csvs(args.input, frames)
    stamps = [to_stamp(float(t)) for t in times]
    yaw = np.array([quaternion_yaw(q) for q in quats])
    ox, oy, oyaw = drifted_track(positions[:, 0], positions[:, 1], yaw, args)
    odom_q = [quaternion_multiply(yaw_quaternion(d - t), tuple(q))
              for d, t, q in zip(oyaw, yaw, quats)]
    bag = open_bag(args.output, "/trees")
    bag.write("/tf_static", stamps[0],
              tf_message(stamps[0], "base_link", "sensor", (0.0, 0.0, 0.0)))
    trees = 0
    for k, csv_path in enumerate(csvs):
        columns = load_trees(csv_path)
        trees += len(columns["x"])
        bag.write("/trees", stamps[k], tree_cloud(stamps[k], columns))
        write_poses(bag, stamps[k], ((ox[k], oy[k], positions[k, 2]), odom_q[k]),
                    (tuple(positions[k]), tuple(quats[k])))
    bag.close(run_metadata(args, "wildplaces", frames=f"{frames.start}..{frames.stop}",
                           frame_count=len(stamps)))
    write_odometry_csv(args.odometry_csv, stamps, ox, oy, odom_q)
    return len(stamps), trees, stamps


def parse_args(argv):
    """The command line: two subcommands."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(required=True)
    for name, func, source in [("sim", run_sim, "WORLD_DIR"),
                               ("wildplaces", run_wildplaces, "V04_DIR")]:
        p = sub.add_parser(name)
        p.set_defaults(func=func)
        p.add_argument("input", metavar=source)
        p.add_argument("output", metavar="OUT.mcap")
        p.add_argument("--odometry-csv", required=True, metavar="ODOM.csv")
        p.add_argument("--drift", type=float, default=0.02)
        p.add_argument("--heading-drift-deg-per-m", type=float, default=0.05)
        p.add_argument("--seed", type=int, default=1)
        if name == "sim":
            p.add_argument("--speed", type=float, default=1.0)
            p.add_argument("--t0", type=float, default=1700000000.0)
            p.add_argument("--float32", action="store_true")
            p.add_argument("--unknown-layout-from", type=int, default=1 << 62, metavar="K",
                           help="from frame K on, name the coordinates px, py, pz (error tests)")
        else:
            p.add_argument("--frames", metavar="A..B")
    return parser.parse_args(argv)


def main(argv=None):
    args = parse_args(argv)
    frames, points, stamps = args.func(args)
    size = Path(args.output).stat().st_size
    duration = stamp_seconds(stamps[-1], stamps[0])
    print(f"{args.output}: {frames} frames, {points} points, {size} bytes, "
          f"{duration:.3f} s")


if __name__ == "__main__":
    main()
