#!/usr/bin/env python3
"""Write an MCAP of ROS 2 pose messages with an encoder independent of quadtwin's.

The CDR is produced by the official `mcap_ros2.writer.Writer` from the message definitions
below, so the Rust decoders are checked against bytes they did not make. The file holds, with
known values: geometry_msgs/PoseStamped, geometry_msgs/TransformStamped, tf2_msgs/TFMessage
(two transforms per message), nav_msgs/Odometry (with non-zero covariances and twist) and
motion_capture_tracking_interfaces/NamedPoseArray in both NamedPose layouts (with and without
`velocity`).

Prints a JSON manifest of every pose written, in file order, with the body name quadtwin's
discovery rule gives it (ingest/src/discovery.rs):
{"poses": [{"topic", "body", "log_time_ns", "stamp_ns", "frame_id", "position", "orientation_xyzw"}]}

Usage: write_ros2_fixture.py OUT.mcap   (needs scripts/setup-test-tools.sh)
"""

import json
import math
import sys

from mcap_ros2.writer import Writer

SEP = "=" * 80

HEADER = f"""{SEP}
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
{SEP}
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec"""

POSE = f"""{SEP}
MSG: geometry_msgs/Pose
Point position
Quaternion orientation
{SEP}
MSG: geometry_msgs/Point
float64 x
float64 y
float64 z
{SEP}
MSG: geometry_msgs/Quaternion
float64 x 0
float64 y 0
float64 z 0
float64 w 1"""

VECTOR3 = f"""{SEP}
MSG: geometry_msgs/Vector3
float64 x
float64 y
float64 z"""

TWIST = f"""{SEP}
MSG: geometry_msgs/Twist
Vector3 linear
Vector3 angular
{VECTOR3}"""

TRANSFORM_STAMPED_DEPS = f"""{HEADER}
{SEP}
MSG: geometry_msgs/Transform
Vector3 translation
Quaternion rotation
{VECTOR3}
{SEP}
MSG: geometry_msgs/Quaternion
float64 x 0
float64 y 0
float64 z 0
float64 w 1"""

DEFINITIONS = {
    "geometry_msgs/msg/PoseStamped": f"std_msgs/Header header\nPose pose\n{HEADER}\n{POSE}\n",
    "geometry_msgs/msg/TransformStamped": (
        "std_msgs/Header header\nstring child_frame_id\nTransform transform\n"
        f"{TRANSFORM_STAMPED_DEPS}\n"
    ),
    "tf2_msgs/msg/TFMessage": (
        "geometry_msgs/TransformStamped[] transforms\n"
        f"{SEP}\nMSG: geometry_msgs/TransformStamped\n"
        "std_msgs/Header header\nstring child_frame_id\nTransform transform\n"
        f"{TRANSFORM_STAMPED_DEPS}\n"
    ),
    "nav_msgs/msg/Odometry": (
        "std_msgs/Header header\nstring child_frame_id\n"
        "geometry_msgs/PoseWithCovariance pose\ngeometry_msgs/TwistWithCovariance twist\n"
        f"{HEADER}\n{SEP}\nMSG: geometry_msgs/PoseWithCovariance\n"
        "Pose pose\nfloat64[36] covariance\n"
        f"{POSE}\n{SEP}\nMSG: geometry_msgs/TwistWithCovariance\n"
        "Twist twist\nfloat64[36] covariance\n"
        f"{TWIST}\n"
    ),
}

NAMED_POSE_ARRAY = "motion_capture_tracking_interfaces/msg/NamedPoseArray"
NAMED_POSE_V1 = (
    "std_msgs/Header header\nNamedPose[] poses\n"
    f"{HEADER}\n{SEP}\nMSG: motion_capture_tracking_interfaces/NamedPose\n"
    "string name\ngeometry_msgs/Pose pose\n"
    f"{POSE}\n"
)
NAMED_POSE_V2 = (
    "std_msgs/Header header\nNamedPose[] poses\n"
    f"{HEADER}\n{SEP}\nMSG: motion_capture_tracking_interfaces/NamedPose\n"
    "string name\ngeometry_msgs/Pose pose\ngeometry_msgs/Twist velocity\n"
    f"{POSE}\n{TWIST}\n"
)

START_NS = 1_767_225_600 * 1_000_000_000  # 2026-01-01T00:00:00Z
STEPS = 6
STEP_NS = 10_000_000


def quaternion(roll, pitch, yaw):
    """Unit quaternion (x, y, z, w) of ZYX Euler angles."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return [
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
        cr * cp * cy + sr * sp * sy,
    ]


def values(k, i):
    """A distinct, non-round position and orientation for body k at step i."""
    position = [0.1234567 * (k + 1) + 0.01 * i, -0.7654321 * k + 0.02 * i, 1.0 + 0.001 * i * k]
    orientation = quaternion(0.01 * (k + i), -0.02 * k + 0.003 * i, 0.3 * k - 0.05 * i)
    return position, orientation


def stamp(ns):
    return {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}


def pose_dict(position, orientation):
    x, y, z = position
    qx, qy, qz, qw = orientation
    return {
        "position": {"x": x, "y": y, "z": z},
        "orientation": {"x": qx, "y": qy, "z": qz, "w": qw},
    }


def transform_dict(frame_id, child, stamp_ns, position, orientation):
    x, y, z = position
    qx, qy, qz, qw = orientation
    return {
        "header": {"stamp": stamp(stamp_ns), "frame_id": frame_id},
        "child_frame_id": child,
        "transform": {
            "translation": {"x": x, "y": y, "z": z},
            "rotation": {"x": qx, "y": qy, "z": qz, "w": qw},
        },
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
        writer = Writer(out)
        schemas = {name: writer.register_msgdef(name, text) for name, text in DEFINITIONS.items()}
        named_v1 = writer.register_msgdef(NAMED_POSE_ARRAY, NAMED_POSE_V1)
        named_v2 = writer.register_msgdef(NAMED_POSE_ARRAY, NAMED_POSE_V2)

        log_time = START_NS
        for i in range(STEPS):
            stamp_ns = START_NS + i * STEP_NS  # capture time; log times run 1 ms apart behind it

            def next_log_time():
                nonlocal log_time
                log_time += 1_000_000
                return log_time

            # PoseStamped on a namespaced topic: body from the namespace.
            p, q = values(0, i)
            t = next_log_time()
            writer.write_message(
                "/uav1/pose",
                schemas["geometry_msgs/msg/PoseStamped"],
                {"header": {"stamp": stamp(stamp_ns), "frame_id": "world"}, "pose": pose_dict(p, q)},
                log_time=t,
            )
            expect("/uav1/pose", "uav1", t, stamp_ns, "world", p, q)

            # TransformStamped: body = child_frame_id.
            p, q = values(1, i)
            t = next_log_time()
            writer.write_message(
                "/mocap/transform",
                schemas["geometry_msgs/msg/TransformStamped"],
                transform_dict("world", "uav2", stamp_ns, p, q),
                log_time=t,
            )
            expect("/mocap/transform", "uav2", t, stamp_ns, "world", p, q)

            # TFMessage with two transforms, one stamped 1 ms later.
            t = next_log_time()
            transforms = []
            for k, child, offset in ((2, "uav3", 0), (3, "uav4", 1_000_000)):
                p, q = values(k, i)
                transforms.append(transform_dict("map", child, stamp_ns + offset, p, q))
                expect("/tf", child, t, stamp_ns + offset, "map", p, q)
            writer.write_message(
                "/tf", schemas["tf2_msgs/msg/TFMessage"], {"transforms": transforms}, log_time=t
            )

            # Odometry: body = child_frame_id; covariances and twist must be parsed past.
            p, q = values(4, i)
            t = next_log_time()
            writer.write_message(
                "/uav5/odom",
                schemas["nav_msgs/msg/Odometry"],
                {
                    "header": {"stamp": stamp(stamp_ns), "frame_id": "odom"},
                    "child_frame_id": "uav5",
                    "pose": {
                        "pose": pose_dict(p, q),
                        "covariance": [0.5 + j for j in range(36)],
                    },
                    "twist": {
                        "twist": {
                            "linear": {"x": 1.5, "y": -2.5, "z": 3.5},
                            "angular": {"x": 0.1, "y": 0.2, "z": 0.3},
                        },
                        "covariance": [-1.0 - j for j in range(36)],
                    },
                },
                log_time=t,
            )
            expect("/uav5/odom", "uav5", t, stamp_ns, "odom", p, q)

            # NamedPoseArray (Crazyswarm2 /poses), both layouts.
            for topic, schema, names, with_velocity in (
                ("/poses", named_v1, ("cf1", "cf22"), False),
                ("/poses_v2", named_v2, ("cf3", "cf404"), True),
            ):
                t = next_log_time()
                elements = []
                for j, name in enumerate(names):
                    p, q = values(5 + j + (2 if with_velocity else 0), i)
                    element = {"name": name, "pose": pose_dict(p, q)}
                    if with_velocity:
                        element["velocity"] = {
                            "linear": {"x": 9.0, "y": 8.0, "z": 7.0},
                            "angular": {"x": 6.0, "y": 5.0, "z": 4.0},
                        }
                    elements.append(element)
                    expect(topic, name, t, stamp_ns, "world", p, q)
                writer.write_message(
                    topic,
                    schema,
                    {"header": {"stamp": stamp(stamp_ns), "frame_id": "world"}, "poses": elements},
                    log_time=t,
                )
        writer.finish()
    json.dump({"poses": manifest}, sys.stdout)


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    main(sys.argv[1])
