#!/usr/bin/env python3
"""Reads an MCAP file back with the Python `mcap` reader (chunk CRCs checked) and decodes
every message with mcap_ros2's DecoderFactory; prints one JSON object on stdout:

    {"profile": ..., "channels": [{"topic", "message_encoding", "schema_name",
      "schema_encoding", "metadata", "count"}],
     "messages": {topic: [{"log_time_ns", "stamp_ns", ...summary by type}]},
     "metadata_records": [{"name", "metadata"}]}

stamp_ns is header.stamp in integer nanoseconds (MarkerArray and TFMessage: the first
element's header; null when empty or without a header). The summary by type:
PoseWithCovarianceStamped: frame_id, x, y, yaw, covariance (36); Odometry: frame_id,
child_frame_id, x, y, z, qx, qy, qz, qw; PointCloud2: frame_id, width, height, fields
[name, offset, datatype], point_step; MarkerArray: markers, ns (sorted unique), frame_id
of the first; TFMessage: transforms [[parent, child, tx, ty, tz]].
With --summary it prints profile, channels (counts from the summary's statistics, else
counted) and metadata records only. Channels come from the summary section, else from the
messages. A read or decode error exits 1 with a message naming the file.

    python3 scripts/read_bag.py IN.mcap [--summary]
"""
import argparse
import json
import math
import sys
from collections import Counter

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory


def stamp_ns(header):
    """header.stamp in integer nanoseconds."""
    return header.stamp.sec * 1_000_000_000 + header.stamp.nanosec


def yaw(q):
    """The heading of the x axis of quaternion q."""
    return math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y * q.y + q.z * q.z))


def pose_with_covariance_stamped(m):
    p = m.pose.pose
    return {"frame_id": m.header.frame_id, "x": p.position.x, "y": p.position.y,
            "yaw": yaw(p.orientation), "covariance": list(m.pose.covariance)}


def odometry(m):
    p, q = m.pose.pose.position, m.pose.pose.orientation
    return {"frame_id": m.header.frame_id, "child_frame_id": m.child_frame_id,
            "x": p.x, "y": p.y, "z": p.z, "qx": q.x, "qy": q.y, "qz": q.z, "qw": q.w}


def point_cloud2(m):
    return {"frame_id": m.header.frame_id, "width": m.width, "height": m.height,
            "fields": [[f.name, f.offset, f.datatype] for f in m.fields],
            "point_step": m.point_step}


def marker_array(m):
    first = m.markers[0] if m.markers else None
    return {"stamp_ns": stamp_ns(first.header) if first else None,
            "markers": len(m.markers), "ns": sorted({k.ns for k in m.markers}),
            "frame_id": first.header.frame_id if first else None}


def tf_message(m):
    first = m.transforms[0] if m.transforms else None
    return {"stamp_ns": stamp_ns(first.header) if first else None,
            "transforms": [[t.header.frame_id, t.child_frame_id, t.transform.translation.x,
                            t.transform.translation.y, t.transform.translation.z]
                           for t in m.transforms]}


SUMMARIES = {
    "geometry_msgs/msg/PoseWithCovarianceStamped": pose_with_covariance_stamped,
    "nav_msgs/msg/Odometry": odometry,
    "sensor_msgs/msg/PointCloud2": point_cloud2,
    "visualization_msgs/msg/MarkerArray": marker_array,
    "tf2_msgs/msg/TFMessage": tf_message,
}


def message_entry(schema, message, decoded):
    """The JSON entry of one decoded message."""
    entry = {"log_time_ns": message.log_time, "stamp_ns": None}
    if hasattr(decoded, "header"):
        entry["stamp_ns"] = stamp_ns(decoded.header)
    summarize = SUMMARIES.get(schema.name if schema else "")
    if summarize:
        entry.update(summarize(decoded))
    return entry


def channel_entries(channels, schemas, counts):
    """The channels in id order with their schemas and message counts."""
    entries = []
    for cid, ch in sorted(channels.items()):
        schema = schemas.get(ch.schema_id)
        entries.append({"topic": ch.topic, "message_encoding": ch.message_encoding,
                        "schema_name": schema.name if schema else None,
                        "schema_encoding": schema.encoding if schema else None,
                        "metadata": dict(ch.metadata), "count": counts.get(cid, 0)})
    return entries


def scan(reader, decode):
    """Channels, schemas, counts by channel id and (decode) the message entries by topic."""
    channels, schemas, counts, messages = {}, {}, Counter(), {}
    iterate = reader.iter_decoded_messages if decode else reader.iter_messages
    for schema, channel, message, *decoded in iterate():
        channels[channel.id] = channel
        if schema:
            schemas[schema.id] = schema
        counts[channel.id] += 1
        if decode:
            messages.setdefault(channel.topic, []).append(
                message_entry(schema, message, decoded[0]))
    return channels, schemas, counts, messages


def read(path, summary_only):
    """The JSON object of the file at path."""
    with open(path, "rb") as stream:
        reader = make_reader(stream, validate_crcs=True, decoder_factories=[DecoderFactory()])
        out = {"profile": reader.get_header().profile}
        summary = reader.get_summary()
        if summary_only and summary and summary.statistics:
            counts = summary.statistics.channel_message_counts
            out["channels"] = channel_entries(summary.channels, summary.schemas, counts)
        else:
            channels, schemas, counts, messages = scan(reader, not summary_only)
            if summary:
                channels, schemas = summary.channels | channels, summary.schemas | schemas
            out["channels"] = channel_entries(channels, schemas, counts)
            if not summary_only:
                out["messages"] = messages
        out["metadata_records"] = [{"name": m.name, "metadata": dict(m.metadata)}
                                   for m in reader.iter_metadata()]
    return out


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("input", metavar="IN.mcap")
    parser.add_argument("--summary", action="store_true",
                        help="profile, channels and metadata records only")
    args = parser.parse_args(argv)
    try:
        out = read(args.input, args.summary)
    except Exception as err:  # any read or decode failure names the file
        sys.exit(f"read_bag.py: cannot read {args.input}: {type(err).__name__}: {err}")
    json.dump(out, sys.stdout)
    sys.stdout.write("\n")


if __name__ == "__main__":
    main()
