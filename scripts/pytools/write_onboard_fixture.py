#!/usr/bin/env python3
"""Write an MCAP with onboard attitude channels, with an encoder independent of quadtwin's.

The CDR is produced by the official `mcap_ros2.writer.Writer`. Per step, with known values:
`/uav1/pose` (geometry_msgs/PoseStamped), `/uav1/onboard/attitude`
(geometry_msgs/QuaternionStamped, the estimate), `/uav1/onboard/attitude_setpoint`
(geometry_msgs/Vector3Stamped: roll, pitch, yaw in rad), `/uav2/onboard/attitude`
(sensor_msgs/Imu) and `/cf9/est` (QuaternionStamped, found only through an explicit mapping).
Then the bad messages a reader must count and skip: a QuaternionStamped with a NaN, one of norm
2, a Vector3Stamped with an infinity, and a message cut to 10 bytes (written raw).

Prints a JSON manifest: {"onboard": [{"topic", "drone", "kind", "stamp_ns", "rpy"}],
"bad": {"decode_error": n, "nan": n, "non_unit": n}}, the samples in file order.

With `--poses-of-all-drones`, also `/uav2/pose` … `/uav4/pose` each step, so that every drone of
a four-drone formation config has poses (a configured drone without any is an input error of
the replay).

Usage: write_onboard_fixture.py OUT.mcap [--poses-of-all-drones]   (needs scripts/setup-test-tools.sh)
"""

import json
import math
import sys

from mcap_ros2.writer import Writer

from write_ros2_fixture import DEFINITIONS, HEADER, SEP, START_NS, VECTOR3, quaternion, stamp

QUATERNION = f"""{SEP}
MSG: geometry_msgs/Quaternion
float64 x 0
float64 y 0
float64 z 0
float64 w 1"""

ONBOARD_DEFINITIONS = {
    "geometry_msgs/msg/QuaternionStamped": (
        f"std_msgs/Header header\nQuaternion quaternion\n{HEADER}\n{QUATERNION}\n"
    ),
    "geometry_msgs/msg/Vector3Stamped": f"std_msgs/Header header\nVector3 vector\n{HEADER}\n{VECTOR3}\n",
    "sensor_msgs/msg/Imu": (
        "std_msgs/Header header\n"
        "geometry_msgs/Quaternion orientation\nfloat64[9] orientation_covariance\n"
        "geometry_msgs/Vector3 angular_velocity\nfloat64[9] angular_velocity_covariance\n"
        "geometry_msgs/Vector3 linear_acceleration\nfloat64[9] linear_acceleration_covariance\n"
        f"{HEADER}\n{QUATERNION}\n{VECTOR3}\n"
    ),
}

STEPS = 5
STEP_NS = 10_000_000


def xyzw(q):
    x, y, z, w = q
    return {"x": x, "y": y, "z": z, "w": w}


def main(path, all_drones=False):
    onboard = []
    with open(path, "wb") as out:
        writer = Writer(out)
        pose_schema = writer.register_msgdef(
            "geometry_msgs/msg/PoseStamped", DEFINITIONS["geometry_msgs/msg/PoseStamped"]
        )
        s = {name: writer.register_msgdef(name, text) for name, text in ONBOARD_DEFINITIONS.items()}
        quat, vec, imu = (
            s["geometry_msgs/msg/QuaternionStamped"],
            s["geometry_msgs/msg/Vector3Stamped"],
            s["sensor_msgs/msg/Imu"],
        )
        log_time = START_NS
        for i in range(STEPS):
            stamp_ns = START_NS + i * STEP_NS
            log_time = stamp_ns + 2_000_000
            header = {"stamp": stamp(stamp_ns), "frame_id": "world"}
            for k in range(1, 5 if all_drones else 2):
                writer.write_message(
                    f"/uav{k}/pose",
                    pose_schema,
                    {
                        "header": header,
                        "pose": {
                            "position": {"x": 0.1 * i, "y": float(k - 1), "z": 1.0},
                            "orientation": xyzw(quaternion(0.0, 0.0, 0.0)),
                        },
                    },
                    log_time=log_time,
                )
            rpy = [0.011 * (i + 1), -0.023 * (i + 1), 0.5 - 0.01 * i]
            writer.write_message(
                "/uav1/onboard/attitude", quat, {"header": header, "quaternion": xyzw(quaternion(*rpy))},
                log_time=log_time,
            )
            onboard.append({"topic": "/uav1/onboard/attitude", "drone": "uav1", "kind": "estimate",
                            "stamp_ns": stamp_ns, "rpy": rpy})
            sp = [0.2 - 0.01 * i, 0.1 + 0.02 * i, -0.3]
            writer.write_message(
                "/uav1/onboard/attitude_setpoint", vec,
                {"header": header, "vector": {"x": sp[0], "y": sp[1], "z": sp[2]}},
                log_time=log_time,
            )
            onboard.append({"topic": "/uav1/onboard/attitude_setpoint", "drone": "uav1",
                            "kind": "setpoint", "stamp_ns": stamp_ns, "rpy": sp})
            rpy2 = [-0.05 * i, 0.04, 1.0]
            writer.write_message(
                "/uav2/onboard/attitude", imu,
                {
                    "header": header,
                    "orientation": xyzw(quaternion(*rpy2)),
                    "orientation_covariance": [0.1 * j for j in range(9)],
                    "angular_velocity": {"x": 1.0, "y": 2.0, "z": 3.0},
                    "angular_velocity_covariance": [0.2] * 9,
                    "linear_acceleration": {"x": 0.0, "y": 0.0, "z": 9.81},
                    "linear_acceleration_covariance": [0.3] * 9,
                },
                log_time=log_time,
            )
            onboard.append({"topic": "/uav2/onboard/attitude", "drone": "uav2", "kind": "estimate",
                            "stamp_ns": stamp_ns, "rpy": rpy2})
            rpy3 = [0.3, -0.2, 0.1 * i]
            writer.write_message(
                "/cf9/est", quat, {"header": header, "quaternion": xyzw(quaternion(*rpy3))},
                log_time=log_time,
            )
            onboard.append({"topic": "/cf9/est", "drone": "uav3", "kind": "setpoint",
                            "stamp_ns": stamp_ns, "rpy": rpy3})

        # Bad messages, after the good ones.
        bad_ns = START_NS + STEPS * STEP_NS
        header = {"stamp": stamp(bad_ns), "frame_id": "world"}
        writer.write_message(
            "/uav1/onboard/attitude", quat,
            {"header": header, "quaternion": {"x": math.nan, "y": 0.0, "z": 0.0, "w": 1.0}},
            log_time=bad_ns,
        )
        writer.write_message(
            "/uav2/onboard/attitude", imu,
            {"header": header, "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 2.0},
             "orientation_covariance": [0.0] * 9, "angular_velocity": {"x": 0.0, "y": 0.0, "z": 0.0},
             "angular_velocity_covariance": [0.0] * 9,
             "linear_acceleration": {"x": 0.0, "y": 0.0, "z": 0.0},
             "linear_acceleration_covariance": [0.0] * 9},
            log_time=bad_ns + 1,
        )
        writer.write_message(
            "/uav1/onboard/attitude_setpoint", vec,
            {"header": header, "vector": {"x": math.inf, "y": 0.0, "z": 0.0}},
            log_time=bad_ns + 2,
        )
        # A message cut short, through the underlying MCAP writer (same channel id).
        channel_id = writer._channel_ids["/uav1/onboard/attitude"]
        writer._writer.add_message(
            channel_id=channel_id, log_time=bad_ns + 3, publish_time=bad_ns + 3,
            data=b"\x00\x01\x00\x00\x05\x00\x00\x00\x00\x00", sequence=0,
        )
        writer.finish()
    json.dump({"onboard": onboard, "bad": {"decode_error": 1, "nan": 2, "non_unit": 1}}, sys.stdout)


if __name__ == "__main__":
    if len(sys.argv) not in (2, 3) or sys.argv[2:] not in ([], ["--poses-of-all-drones"]):
        sys.exit(__doc__)
    main(sys.argv[1], all_drones=len(sys.argv) == 3)
