#!/usr/bin/env python3
"""Write an MCAP of Foxglove pose messages with encoders independent of quadtwin's.

Protobuf: the official `foxglove_schemas_protobuf` classes serialise the messages, and
`mcap_protobuf.schema.register_schema` writes their real FileDescriptorSet as schema data.
JSON: `jsonschema` schemas and `json.dumps` messages. Written with the official `mcap` writer. Schemas: foxglove.PoseInFrame, foxglove.PosesInFrame,
foxglove.FrameTransform, each in both encodings, with known values.

Prints a JSON manifest of every pose written, in file order, with the body name quadtwin's
discovery rule gives it (ingest/src/discovery.rs):
{"poses": [{"topic", "body", "log_time_ns", "stamp_ns", "frame_id", "position", "orientation_xyzw"}]}
(`stamp_ns` is null for a message written without a timestamp).

Usage: write_foxglove_fixture.py OUT.mcap   (needs scripts/setup-test-tools.sh)
"""

import json
import math
import sys

from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
from foxglove_schemas_protobuf.Pose_pb2 import Pose
from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame
from foxglove_schemas_protobuf.PosesInFrame_pb2 import PosesInFrame
from foxglove_schemas_protobuf.Quaternion_pb2 import Quaternion
from foxglove_schemas_protobuf.Vector3_pb2 import Vector3
from google.protobuf.timestamp_pb2 import Timestamp
from mcap.well_known import MessageEncoding
from mcap.writer import Writer
from mcap_protobuf.schema import register_schema

START_NS = 1_767_225_600 * 1_000_000_000  # 2026-01-01T00:00:00Z
STEPS = 5
STEP_NS = 20_000_000

JSON_SCHEMA = json.dumps({"type": "object"}).encode()


def quaternion(yaw, pitch):
    """Unit quaternion (x, y, z, w) of a yaw then a pitch."""
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    return [-sy * sp, cy * sp, sy * cp, cy * cp]


def values(k, i):
    position = [1.5 * k - 0.25 * i, 0.333 * i + 0.1 * k, 0.75 + 0.01 * k * i]
    return position, quaternion(0.2 * k + 0.01 * i, -0.05 * k + 0.02 * i)


def proto_pose(position, orientation):
    x, y, z = position
    qx, qy, qz, qw = orientation
    return Pose(
        position=Vector3(x=x, y=y, z=z), orientation=Quaternion(x=qx, y=qy, z=qz, w=qw)
    )


def json_pose(position, orientation):
    x, y, z = position
    qx, qy, qz, qw = orientation
    return {
        "position": {"x": x, "y": y, "z": z},
        "orientation": {"x": qx, "y": qy, "z": qz, "w": qw},
    }


def main(path):
    manifest = []

    def expect(topic, body, log_time, stamp_ns, frame_id, position, orientation):
        manifest.append(
            {
                "topic": topic,
                "body": body,
                "log_time_ns": log_time,
                "stamp_ns": stamp_ns,
                "frame_id": frame_id,
                "position": position,
                "orientation_xyzw": orientation,
            }
        )

    with open(path, "wb") as out:
        mcap = Writer(out)
        mcap.start(profile="", library="quadtwin write_foxglove_fixture.py")
        channels = {}
        for topic, message_type in (
            ("/cf7/pose", PoseInFrame),
            ("/formation/poses", PosesInFrame),
            ("/tf_proto", FrameTransform),
        ):
            schema_id = register_schema(mcap, message_type)
            channels[topic] = mcap.register_channel(
                topic=topic, message_encoding=MessageEncoding.Protobuf, schema_id=schema_id
            )
        for topic, name in (
            ("/cf9/pose_json", "foxglove.PoseInFrame"),
            ("/json/poses", "foxglove.PosesInFrame"),
            ("/tf_json", "foxglove.FrameTransform"),
        ):
            schema_id = mcap.register_schema(name=name, encoding="jsonschema", data=JSON_SCHEMA)
            channels[topic] = mcap.register_channel(
                topic=topic, message_encoding="json", schema_id=schema_id
            )

        def write_proto(topic, msg, t):
            mcap.add_message(channels[topic], t, msg.SerializeToString(), t)

        log_time = START_NS
        for i in range(STEPS):
            stamp_ns = START_NS + i * STEP_NS
            sec, nsec = divmod(stamp_ns, 1_000_000_000)

            def next_log_time():
                nonlocal log_time
                log_time += 2_000_000
                return log_time

            # protobuf PoseInFrame; the last one without a timestamp.
            p, q = values(0, i)
            t = next_log_time()
            msg = PoseInFrame(frame_id="world", pose=proto_pose(p, q))
            if i < STEPS - 1:
                msg.timestamp.CopyFrom(Timestamp(seconds=sec, nanos=nsec))
            write_proto("/cf7/pose", msg, t)
            expect("/cf7/pose", "cf7", t, stamp_ns if i < STEPS - 1 else None, "world", p, q)

            # protobuf PosesInFrame: three unnamed poses.
            t = next_log_time()
            msg = PosesInFrame(timestamp=Timestamp(seconds=sec, nanos=nsec), frame_id="world")
            for k in range(3):
                p, q = values(1 + k, i)
                msg.poses.append(proto_pose(p, q))
                expect("/formation/poses", f"/formation/poses#{k}", t, stamp_ns, "world", p, q)
            write_proto("/formation/poses", msg, t)

            # protobuf FrameTransform.
            p, q = values(4, i)
            t = next_log_time()
            x, y, z = p
            qx, qy, qz, qw = q
            msg = FrameTransform(
                timestamp=Timestamp(seconds=sec, nanos=nsec),
                parent_frame_id="world",
                child_frame_id="uav8",
                translation=Vector3(x=x, y=y, z=z),
                rotation=Quaternion(x=qx, y=qy, z=qz, w=qw),
            )
            write_proto("/tf_proto", msg, t)
            expect("/tf_proto", "uav8", t, stamp_ns, "world", p, q)

            # JSON versions.
            stamp = {"sec": sec, "nsec": nsec}
            p, q = values(5, i)
            t = next_log_time()
            body = {"timestamp": stamp, "frame_id": "world", "pose": json_pose(p, q)}
            mcap.add_message(channels["/cf9/pose_json"], t, json.dumps(body).encode(), t)
            expect("/cf9/pose_json", "cf9", t, stamp_ns, "world", p, q)

            t = next_log_time()
            poses = []
            for k in range(2):
                p, q = values(6 + k, i)
                poses.append(json_pose(p, q))
                expect("/json/poses", f"/json/poses#{k}", t, stamp_ns, "map", p, q)
            body = {"timestamp": stamp, "frame_id": "map", "poses": poses}
            mcap.add_message(channels["/json/poses"], t, json.dumps(body).encode(), t)

            p, q = values(8, i)
            t = next_log_time()
            x, y, z = p
            qx, qy, qz, qw = q
            body = {
                "timestamp": stamp,
                "parent_frame_id": "world",
                "child_frame_id": "uav10",
                "translation": {"x": x, "y": y, "z": z},
                "rotation": {"x": qx, "y": qy, "z": qz, "w": qw},
            }
            mcap.add_message(channels["/tf_json"], t, json.dumps(body).encode(), t)
            expect("/tf_json", "uav10", t, stamp_ns, "world", p, q)
        mcap.finish()
    json.dump({"poses": manifest}, sys.stdout)


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    main(sys.argv[1])
