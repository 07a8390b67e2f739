#!/usr/bin/env python3
"""Summarise an MCAP recording with the official Python reader, as one JSON object on stdout.

An independent check of quadtwin's Rust writer: the file is read with `mcap` and its ROS 2
messages are decoded with `mcap_ros2` from the schema text in the file (JSON channels with
`json`). Install the pinned readers with scripts/setup-test-tools.sh.

Usage: mcap_summary.py RECORDING.mcap
"""

import json
import math
import sys

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

POSE_STAMPED = "geometry_msgs/msg/PoseStamped"


def roll_pitch_yaw(x, y, z, w):
    """ZYX Euler angles (roll, pitch, yaw) in radians of a quaternion (normalised here)."""
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    x, y, z, w = x / norm, y / norm, z / norm, w / norm
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2.0 * (w * y - x * z))))
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw


def summarize(path):
    ros2 = DecoderFactory()
    topics = {}
    with open(path, "rb") as stream:
        reader = make_reader(stream, validate_crcs=True)
        header = reader.get_header()
        summary = reader.get_summary()
        for schema, channel, message in reader.iter_messages():
            entry = topics.get(channel.topic)
            if entry is None:
                entry = topics[channel.topic] = {
                    "schema": schema.name if schema else None,
                    "schema_encoding": schema.encoding if schema else None,
                    "message_encoding": channel.message_encoding,
                    "count": 0,
                    "first_log_time_ns": message.log_time,
                    "last_log_time_ns": message.log_time,
                }
            entry["count"] += 1
            entry["first_log_time_ns"] = min(entry["first_log_time_ns"], message.log_time)
            entry["last_log_time_ns"] = max(entry["last_log_time_ns"], message.log_time)

            if channel.message_encoding == "json":
                json.loads(message.data)  # must parse
                continue
            decode = ros2.decoder_for(channel.message_encoding, schema)
            if decode is None:
                continue
            decoded = decode(message.data)
            if schema.name == POSE_STAMPED:
                add_pose(entry, decoded)

    for entry in topics.values():
        span_s = (entry["last_log_time_ns"] - entry["first_log_time_ns"]) / 1e9
        entry["mean_rate_hz"] = (entry["count"] - 1) / span_s if span_s > 0 else None

    return {
        "profile": header.profile,
        "library": header.library,
        "has_summary": summary is not None,
        "chunk_index_count": len(summary.chunk_indexes) if summary else 0,
        "has_chunk_indexes": bool(summary and summary.chunk_indexes),
        "topics": topics,
    }


def add_pose(entry, msg):
    q = msg.pose.orientation
    roll, pitch, _ = roll_pitch_yaw(q.x, q.y, q.z, q.w)
    if "first_position" not in entry:
        p = msg.pose.position
        entry["first_position"] = [p.x, p.y, p.z]
        entry["first_frame_id"] = msg.header.frame_id
        entry["first_stamp_ns"] = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        entry["max_abs_roll_deg"] = 0.0
        entry["max_abs_pitch_deg"] = 0.0
    entry["max_abs_roll_deg"] = max(entry["max_abs_roll_deg"], abs(math.degrees(roll)))
    entry["max_abs_pitch_deg"] = max(entry["max_abs_pitch_deg"], abs(math.degrees(pitch)))


def main(argv):
    if len(argv) != 2:
        print(__doc__.strip().splitlines()[-1], file=sys.stderr)
        return 2
    json.dump(summarize(argv[1]), sys.stdout, indent=2, sort_keys=True)
    print()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
