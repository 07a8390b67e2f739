#!/usr/bin/env python3
"""Re-writes the poses of an MCAP recording with Foxglove's own SDK (`foxglove-sdk`).

An independent writer for the replay tests: every `geometry_msgs/msg/PoseStamped` of IN whose
header stamp lies in [FROM_S, TO_S) seconds after the first pose is written again by
`foxglove.open_mcap` in one of Foxglove's pose schemas, same stamps and log times. KIND:

- `frame-transforms`: one `foxglove.FrameTransforms` on `/tf` per capture time, holding every
  drone's transform of that time (child frame = the drone, parent `world`); the SDK's usual
  `/tf`.
- `pose-in-frame`: `foxglove.PoseInFrame` on each drone's own topic (`/uav1/pose`).
- `poses-in-frame`: `foxglove.PosesInFrame` of the one pose on `/uav1/poses` …: a per-drone
  topic whose poses have no name of their own.

- `pose-in-frame+unknown`: `pose-in-frame`, and on `/x` one message of a schema the twin does
  not know (`foxglove.Foo`, JSON) per capture time.
- `unknown-only`: only the `/x` messages.

ENCODING: `protobuf` (the SDK's typed channels) or `json` (an SDK `Channel` with the
schema's name, a `jsonschema` schema and `json` messages, logged as dicts).

Prints the number of poses written.

Usage: write_foxglove_sdk.py IN.mcap OUT.mcap KIND ENCODING FROM_S TO_S
"""

import json
import sys

import foxglove
from foxglove.channels import FrameTransformsChannel, PoseInFrameChannel, PosesInFrameChannel
from foxglove.messages import (
    FrameTransform,
    FrameTransforms,
    Pose,
    PoseInFrame,
    PosesInFrame,
    Quaternion,
    Timestamp,
    Vector3,
)
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from write_foxglove_fixture import json_pose

POSE_STAMPED = "geometry_msgs/msg/PoseStamped"
JSON_SCHEMA = json.dumps({"type": "object"}).encode()
SCHEMA_NAMES = {
    "frame-transforms": "foxglove.FrameTransforms",
    "pose-in-frame": "foxglove.PoseInFrame",
    "poses-in-frame": "foxglove.PosesInFrame",
}


def read_poses(source, from_s, to_s):
    """(drone, topic, log_time, stamp_ns, position xyz, orientation xyzw), in file order."""
    decoders = DecoderFactory()
    poses = []
    first = None
    with open(source, "rb") as inp:
        for schema, channel, message in make_reader(inp).iter_messages():
            if schema is None or schema.name != POSE_STAMPED:
                continue
            msg = decoders.decoder_for(channel.message_encoding, schema)(message.data)
            stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
            first = stamp if first is None else first
            if not from_s * 1e9 <= stamp - first < to_s * 1e9:
                continue
            p, q = msg.pose.position, msg.pose.orientation
            drone = channel.topic.strip("/").split("/")[0]
            poses.append(
                (drone, channel.topic, message.log_time, stamp, (p.x, p.y, p.z), (q.x, q.y, q.z, q.w))
            )
    return poses


def sdk_pose(position, orientation):
    x, y, z = position
    qx, qy, qz, qw = orientation
    return Pose(position=Vector3(x=x, y=y, z=z), orientation=Quaternion(x=qx, y=qy, z=qz, w=qw))


def json_stamp(stamp):
    sec, nsec = divmod(stamp, 1_000_000_000)
    return {"sec": sec, "nsec": nsec}


def sdk_stamp(stamp):
    sec, nsec = divmod(stamp, 1_000_000_000)
    return Timestamp(sec, nsec)


class Channels:
    """One channel per topic, typed (protobuf) or JSON, made on first use."""

    def __init__(self, kind, encoding):
        self.kind, self.encoding, self.channels = kind, encoding, {}

    def get(self, topic):
        if topic not in self.channels:
            if self.encoding == "json":
                schema = foxglove.Schema(
                    name=SCHEMA_NAMES[self.kind], encoding="jsonschema", data=JSON_SCHEMA
                )
                channel = foxglove.Channel(topic, schema=schema, message_encoding="json")
            else:
                typed = {
                    "frame-transforms": FrameTransformsChannel,
                    "pose-in-frame": PoseInFrameChannel,
                    "poses-in-frame": PosesInFrameChannel,
                }[self.kind]
                channel = typed(topic)
            self.channels[topic] = channel
        return self.channels[topic]


def write_transforms(channels, poses, encoding):
    """One FrameTransforms per capture time, at the log time of its last pose."""
    by_stamp = {}
    for pose in poses:
        by_stamp.setdefault(pose[3], []).append(pose)
    for stamp, group in sorted(by_stamp.items()):
        log_time = max(p[2] for p in group)
        if encoding == "json":
            transforms = [
                {
                    "timestamp": json_stamp(stamp),
                    "parent_frame_id": "world",
                    "child_frame_id": drone,
                    "translation": dict(zip("xyz", position)),
                    "rotation": dict(zip("xyzw", orientation)),
                }
                for drone, _, _, _, position, orientation in group
            ]
            channels.get("/tf").log({"transforms": transforms}, log_time=log_time)
        else:
            transforms = [
                FrameTransform(
                    timestamp=sdk_stamp(stamp),
                    parent_frame_id="world",
                    child_frame_id=drone,
                    translation=Vector3(x=position[0], y=position[1], z=position[2]),
                    rotation=Quaternion(
                        x=orientation[0], y=orientation[1], z=orientation[2], w=orientation[3]
                    ),
                )
                for drone, _, _, _, position, orientation in group
            ]
            channels.get("/tf").log(FrameTransforms(transforms=transforms), log_time=log_time)


def write_per_drone(channels, poses, kind, encoding):
    for drone, topic, log_time, stamp, position, orientation in poses:
        if kind == "pose-in-frame":
            target = topic
            if encoding == "json":
                body = {"timestamp": json_stamp(stamp), "frame_id": "world",
                        "pose": json_pose(position, orientation)}
            else:
                body = PoseInFrame(timestamp=sdk_stamp(stamp), frame_id="world",
                                   pose=sdk_pose(position, orientation))
        else:
            target = f"/{drone}/poses"
            if encoding == "json":
                body = {"timestamp": json_stamp(stamp), "frame_id": "world",
                        "poses": [json_pose(position, orientation)]}
            else:
                body = PosesInFrame(timestamp=sdk_stamp(stamp), frame_id="world",
                                    poses=[sdk_pose(position, orientation)])
        channels.get(target).log(body, log_time=log_time)


def write_unknown(poses):
    """One `foxglove.Foo` JSON message on /x per capture time."""
    schema = foxglove.Schema(name="foxglove.Foo", encoding="jsonschema", data=JSON_SCHEMA)
    channel = foxglove.Channel("/x", schema=schema, message_encoding="json")
    for stamp in sorted({p[3] for p in poses}):
        channel.log({"foo": stamp % 1000}, log_time=stamp)


def main(argv):
    source, target, kind, encoding = argv[1], argv[2], argv[3], argv[4]
    from_s, to_s = float(argv[5]), float(argv[6])
    poses_kind = kind.removesuffix("+unknown")
    known = poses_kind in SCHEMA_NAMES or kind == "unknown-only"
    if not known or encoding not in ("protobuf", "json"):
        sys.exit(__doc__)
    poses = read_poses(source, from_s, to_s)
    with foxglove.open_mcap(target):
        channels = Channels(poses_kind, encoding)
        if kind.endswith("+unknown") or kind == "unknown-only":
            write_unknown(poses)
        if kind == "unknown-only":
            pass
        elif poses_kind == "frame-transforms":
            write_transforms(channels, poses, encoding)
        else:
            write_per_drone(channels, poses, poses_kind, encoding)
    print(len(poses))
    return 0


if __name__ == "__main__":
    if len(sys.argv) != 7:
        sys.exit(__doc__)
    sys.exit(main(sys.argv))
