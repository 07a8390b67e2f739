#!/usr/bin/env python3
"""Re-writes the poses of an MCAP recording as a rosbag2 bag with the `rosbags` writer.

An independent writer for the replay tests: rosbags' rosbag2 writer (version 9, storage mcap)
is what `ros2 bag record -s mcap` produces. Every `geometry_msgs/msg/PoseStamped` of IN whose
header stamp lies in [FROM_S, TO_S) seconds after the first pose is deserialised and serialised
again with rosbags' own CDR (same topics, stamps, log times). MODE:

- `single`: one bag, also holding a `/tf_static` TFMessage that places a frame named `uav1`
  far off (static transforms must never be taken as motion).
- `split`: the flight as `ros2 bag record --max-bag-duration` leaves it: three files in one
  directory under one metadata.yaml. rosbags' writer writes no split bags, so each third is
  written as a bag of its own by it and the three files are put under one metadata.yaml made
  from their three (files, counts and times added up); rosbags' reader then reads the result
  back, which the script checks (every message, in order).
- `file-zstd`: `compression_mode: file`, `compression_format: zstd` (`rosbag2_0.mcap.zstd`).
- `message-zstd`: `compression_mode: message` (each message's data zstd-compressed).
- `covariance`: the poses as `geometry_msgs/msg/PoseWithCovarianceStamped`.

Prints the number of poses written.

Usage: write_rosbag2.py IN.mcap OUT_DIR MODE FROM_S TO_S   (OUT_DIR must not exist)
"""

import shutil

import numpy
import sys
from pathlib import Path

from mcap.reader import make_reader
from rosbags.rosbag2 import CompressionFormat, CompressionMode, Reader, StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore
from ruamel.yaml import YAML

POSE_STAMPED = "geometry_msgs/msg/PoseStamped"
WITH_COVARIANCE = "geometry_msgs/msg/PoseWithCovarianceStamped"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"
VERSION = 9

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)


def read_poses(source, from_s, to_s):
    """(topic, log_time, PoseStamped) of IN in the window, in file order."""
    poses = []
    first = None
    with open(source, "rb") as inp:
        for schema, channel, message in make_reader(inp).iter_messages():
            if schema is None or schema.name != POSE_STAMPED:
                continue
            msg = TYPESTORE.deserialize_cdr(message.data, POSE_STAMPED)
            stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
            first = stamp if first is None else first
            if from_s * 1e9 <= stamp - first < to_s * 1e9:
                poses.append((channel.topic, message.log_time, msg))
    return poses


def covariance_message(msg):
    types = TYPESTORE.types
    covariance = numpy.zeros(36)
    covariance[::7] = 1e-6  # the diagonal
    pose = types["geometry_msgs/msg/PoseWithCovariance"](pose=msg.pose, covariance=covariance)
    return types[WITH_COVARIANCE](header=msg.header, pose=pose)


def write_bag(path, poses, mode):
    """One bag at `path` of `poses` (written by rosbags)."""
    writer = Writer(path, version=VERSION, storage_plugin=StoragePlugin.MCAP)
    if mode == "file-zstd":
        writer.set_compression(CompressionMode.FILE, CompressionFormat.ZSTD)
    elif mode == "message-zstd":
        writer.set_compression(CompressionMode.MESSAGE, CompressionFormat.ZSTD)
    with writer:
        msgtype = WITH_COVARIANCE if mode == "covariance" else POSE_STAMPED
        connections = {}
        for topic, _, _ in poses:
            if topic not in connections:
                connections[topic] = writer.add_connection(topic, msgtype, typestore=TYPESTORE)
        if mode == "single":
            write_static_transform(writer, poses[0][1])
        for topic, log_time, msg in poses:
            out = covariance_message(msg) if mode == "covariance" else msg
            data = TYPESTORE.serialize_cdr(out, msgtype)
            writer.write(connections[topic], log_time, data)


def write_static_transform(writer, log_time):
    """A /tf_static TFMessage that names the frame `uav1`, 100 m away."""
    types = TYPESTORE.types
    first_pose_stamp = types["builtin_interfaces/msg/Time"](
        sec=log_time // 1_000_000_000, nanosec=log_time % 1_000_000_000
    )
    transform = types["geometry_msgs/msg/TransformStamped"](
        header=types["std_msgs/msg/Header"](stamp=first_pose_stamp, frame_id="world"),
        child_frame_id="uav1",
        transform=types["geometry_msgs/msg/Transform"](
            translation=types["geometry_msgs/msg/Vector3"](x=100.0, y=0.0, z=0.0),
            rotation=types["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
        ),
    )
    connection = writer.add_connection("/tf_static", TF_MESSAGE, typestore=TYPESTORE)
    message = types[TF_MESSAGE](transforms=[transform])
    writer.write(connection, log_time, TYPESTORE.serialize_cdr(message, TF_MESSAGE))


def write_split(target, poses, parts=3):
    """`parts` bags of consecutive thirds, joined under one metadata.yaml."""
    size = (len(poses) + parts - 1) // parts
    yaml = YAML(typ="safe")
    infos = []
    target.mkdir()
    for k in range(parts):
        part_dir = target.parent / f"{target.name}.part{k}"
        write_bag(part_dir, poses[k * size : (k + 1) * size], "split")
        info = yaml.load((part_dir / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        name = f"{target.name}_{k}.mcap"
        shutil.move(str(part_dir / info["relative_file_paths"][0]), str(target / name))
        shutil.rmtree(part_dir)
        info["relative_file_paths"] = [name]
        info["files"][0]["path"] = name
        infos.append(info)
    merged = dict(infos[0])
    merged["relative_file_paths"] = [i["relative_file_paths"][0] for i in infos]
    merged["files"] = [i["files"][0] for i in infos]
    merged["message_count"] = sum(i["message_count"] for i in infos)
    start = infos[0]["starting_time"]["nanoseconds_since_epoch"]
    end = max(
        i["starting_time"]["nanoseconds_since_epoch"] + i["duration"]["nanoseconds"] for i in infos
    )
    merged["duration"] = {"nanoseconds": end - start}
    counts = {}
    for info in infos:
        for topic in info["topics_with_message_count"]:
            name = topic["topic_metadata"]["name"]
            if name in counts:
                counts[name]["message_count"] += topic["message_count"]
            else:
                counts[name] = dict(topic)
    merged["topics_with_message_count"] = list(counts.values())
    yaml.default_flow_style = False
    with open(target / "metadata.yaml", "w") as out:
        yaml.dump({"rosbag2_bagfile_information": merged}, out)
    check_with_rosbags_reader(target, poses)


def check_with_rosbags_reader(path, poses):
    """rosbags' own reader reads the joined bag: every message, in time order."""
    with Reader(path) as reader:
        got = [(c.topic, t) for c, t, _ in reader.messages()]
    want = sorted(((topic, log_time) for topic, log_time, _ in poses), key=lambda x: x[1])
    if sorted(got, key=lambda x: x[1]) != want or len(list(path.glob("*.mcap"))) != 3:
        sys.exit(f"rosbags' reader does not read the split bag back: {len(got)} of {len(want)}")


def main(argv):
    source, target, mode = argv[1], Path(argv[2]), argv[3]
    from_s, to_s = float(argv[4]), float(argv[5])
    poses = read_poses(source, from_s, to_s)
    if mode == "split":
        write_split(target, poses)
    elif mode in ("single", "file-zstd", "message-zstd", "covariance"):
        write_bag(target, poses, mode)
    else:
        sys.exit(f"unknown mode {mode!r}")
    print(len(poses))
    return 0


if __name__ == "__main__":
    if len(sys.argv) != 6:
        sys.exit(__doc__)
    sys.exit(main(sys.argv))
