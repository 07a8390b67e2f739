#!/usr/bin/env python3
"""Rewrites the pose channels of an MCAP recording with the official ROS 2 writer.

An independent writer for the replay tests: every `geometry_msgs/msg/PoseStamped` message of
IN is decoded with `mcap_ros2` and written again, same topics, stamps and log times, by
`mcap_ros2.writer.Writer` into OUT (ground-truth and other channels are left out). With FROM_S
and TO_S, only the poses whose header stamp lies in [FROM_S, TO_S) seconds after the first
pose's.

Usage: rewrite_poses_ros2.py IN.mcap OUT.mcap [FROM_S TO_S]
"""

import sys

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from mcap_ros2.writer import Writer

POSE_STAMPED = "geometry_msgs/msg/PoseStamped"


def main(argv):
    source, target = argv[1], argv[2]
    window = (float(argv[3]) * 1e9, float(argv[4]) * 1e9) if len(argv) == 5 else None
    first = None
    decoders = DecoderFactory()
    with open(source, "rb") as inp, open(target, "wb") as out:
        reader = make_reader(inp)
        writer = Writer(out)
        schema = None
        count = 0
        for sch, channel, message in reader.iter_messages():
            if sch is None or sch.name != POSE_STAMPED:
                continue
            if schema is None:
                schema = writer.register_msgdef(POSE_STAMPED, sch.data.decode())
            decoded = decoders.decoder_for(channel.message_encoding, sch)(message.data)
            stamp = decoded.header.stamp.sec * 1_000_000_000 + decoded.header.stamp.nanosec
            first = stamp if first is None else first
            if window is not None and not window[0] <= stamp - first < window[1]:
                continue
            writer.write_message(
                topic=channel.topic,
                schema=schema,
                message={
                    "header": {
                        "stamp": {"sec": decoded.header.stamp.sec, "nanosec": decoded.header.stamp.nanosec},
                        "frame_id": decoded.header.frame_id,
                    },
                    "pose": {
                        "position": {"x": decoded.pose.position.x, "y": decoded.pose.position.y, "z": decoded.pose.position.z},
                        "orientation": {
                            "x": decoded.pose.orientation.x,
                            "y": decoded.pose.orientation.y,
                            "z": decoded.pose.orientation.z,
                            "w": decoded.pose.orientation.w,
                        },
                    },
                },
                log_time=message.log_time,
                publish_time=message.publish_time,
            )
            count += 1
        writer.finish()
    print(count)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
