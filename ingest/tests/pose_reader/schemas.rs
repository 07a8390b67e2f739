//! Every supported schema in one file: decoded, named by the discovery rule or the explicit
//! mapping, merged in time order across channels; and the Y-up conversion.

use std::collections::BTreeMap;

use nalgebra::{Point3, UnitQuaternion, Vector3};
use prost::Message;
use quadtwin_ingest::decode::foxglove::{
    ProtoFrameTransform, ProtoPose, ProtoPoseInFrame, ProtoPosesInFrame, ProtoQuaternion,
    ProtoTimestamp, ProtoVector3,
};
use quadtwin_ingest::decode::ros2_msgs::{
    self as ros2_decode, NamedPose, NamedPoseArray, Odometry, TfMessage, Transform,
    TransformStamped, Vector3 as RosVector3,
};
use quadtwin_ingest::ros2::{Header, Point, Pose, Quaternion};
use quadtwin_ingest::{Nanos, PoseMessage, ReaderOptions, UpAxis, y_up_to_z_up};

use crate::common::*;

fn header(t: Nanos, frame_id: &str) -> Header {
    Header {
        stamp: t.to_ros_time().unwrap(),
        frame_id: frame_id.to_owned(),
    }
}

fn ros_pose(p: [f64; 3]) -> Pose {
    Pose {
        position: Point {
            x: p[0],
            y: p[1],
            z: p[2],
        },
        orientation: Quaternion::default(),
    }
}

fn transform(t: Nanos, child: &str, p: [f64; 3]) -> TransformStamped {
    TransformStamped {
        header: header(t, "world"),
        child_frame_id: child.to_owned(),
        transform: Transform {
            translation: RosVector3 {
                x: p[0],
                y: p[1],
                z: p[2],
            },
            rotation: Quaternion::default(),
        },
    }
}

fn proto_pose(p: [f64; 3]) -> ProtoPose {
    ProtoPose {
        position: Some(ProtoVector3 {
            x: p[0],
            y: p[1],
            z: p[2],
        }),
        orientation: Some(ProtoQuaternion {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 1.0,
        }),
    }
}

fn proto_time(t: Nanos) -> Option<ProtoTimestamp> {
    Some(ProtoTimestamp {
        seconds: (t.0 / 1_000_000_000) as i64,
        nanos: (t.0 % 1_000_000_000) as i32,
    })
}

/// One message per schema and step, written in an order that interleaves channels and runs up
/// to 40 ms backwards (within the 100 ms window). Body k sits at x = k + step / 100.
pub fn every_schema_file() -> Vec<u8> {
    let mut w = RawWriter::chunked(Some(mcap::Compression::Zstd), 16 * 1024);
    let ros = |w: &mut RawWriter, name: &str, topic: &str| {
        let schema = w.schema(name, "ros2msg", b"");
        w.channel(topic, schema, "cdr")
    };
    let pose_stamped = w.pose_channel("/uav1/pose");
    let transform_stamped = ros(&mut w, "geometry_msgs/msg/TransformStamped", "/mocap/uav2");
    let tf = ros(&mut w, "tf2_msgs/msg/TFMessage", "/tf");
    let odom = ros(&mut w, "nav_msgs/msg/Odometry", "/uav5/odom");
    let named = ros(
        &mut w,
        "motion_capture_tracking_interfaces/msg/NamedPoseArray",
        "/poses",
    );
    let proto = |w: &mut RawWriter, name: &str, topic: &str| {
        let schema = w.schema(name, "protobuf", b"");
        w.channel(topic, schema, "protobuf")
    };
    let pif = proto(&mut w, "foxglove.PoseInFrame", "/cf10/pose");
    let poses_if = proto(&mut w, "foxglove.PosesInFrame", "/swarm/poses");
    let ft = proto(&mut w, "foxglove.FrameTransform", "/fox_tf");
    let json = |w: &mut RawWriter, name: &str, topic: &str| {
        let schema = w.schema(name, "jsonschema", b"{}");
        w.channel(topic, schema, "json")
    };
    let json_pif = json(&mut w, "foxglove.PoseInFrame", "/pose");

    for step in 0..20u64 {
        let base = Nanos(START_NS + step * 10_000_000);
        let x = |k: f64| [k + step as f64 / 100.0, 0.0, 1.0];
        // Each message goes out `lag` behind `base` (channels interleave out of order).
        let mut messages: Vec<(u64, u16, Vec<u8>)> = Vec::new();
        let mut push = |lag_ms: u64, channel: u16, data: Vec<u8>| {
            messages.push((base.0 + 40_000_000 - lag_ms * 1_000_000, channel, data));
        };
        push(
            0,
            pose_stamped,
            pose_bytes(base, "world", x(1.0), [0.0, 0.0, 0.0, 1.0]),
        );
        push(
            40,
            transform_stamped,
            ros2_decode::encode_cdr(&transform(base, "uav2", x(2.0)), "ts").unwrap(),
        );
        let tf_msg = TfMessage {
            transforms: vec![
                transform(base, "uav3", x(3.0)),
                transform(base, "uav4", x(4.0)),
            ],
        };
        push(10, tf, ros2_decode::encode_cdr(&tf_msg, "tf").unwrap());
        let odom_msg = Odometry {
            header: header(base, "odom"),
            child_frame_id: "uav5".to_owned(),
            pose: ros2_decode::PoseWithCovariance {
                pose: ros_pose(x(5.0)),
                ..Default::default()
            },
            ..Default::default()
        };
        push(
            30,
            odom,
            ros2_decode::encode_cdr(&odom_msg, "odom").unwrap(),
        );
        let named_msg = NamedPoseArray {
            header: header(base, "world"),
            poses: vec![
                NamedPose {
                    name: "cf6".to_owned(),
                    pose: ros_pose(x(6.0)),
                },
                NamedPose {
                    name: "cf7".to_owned(),
                    pose: ros_pose(x(7.0)),
                },
            ],
        };
        push(
            20,
            named,
            ros2_decode::encode_cdr(&named_msg, "npa").unwrap(),
        );
        let pif_msg = ProtoPoseInFrame {
            timestamp: proto_time(base),
            frame_id: "world".to_owned(),
            pose: Some(proto_pose(x(10.0))),
        };
        push(5, pif, pif_msg.encode_to_vec());
        let poses_msg = ProtoPosesInFrame {
            timestamp: proto_time(base),
            frame_id: "world".to_owned(),
            poses: vec![proto_pose(x(11.0)), proto_pose(x(12.0))],
        };
        push(15, poses_if, poses_msg.encode_to_vec());
        let ft_msg = ProtoFrameTransform {
            timestamp: proto_time(base),
            parent_frame_id: "world".to_owned(),
            child_frame_id: "uav13".to_owned(),
            translation: Some(ProtoVector3 {
                x: x(13.0)[0],
                y: 0.0,
                z: 1.0,
            }),
            rotation: None,
        };
        push(25, ft, ft_msg.encode_to_vec());
        let json_msg = serde_json::json!({
            "timestamp": {"sec": base.0 / 1_000_000_000, "nsec": base.0 % 1_000_000_000},
            "frame_id": "RigidBody14",
            "pose": {"position": {"x": x(14.0)[0], "y": 0.0, "z": 1.0},
                     "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}
        });
        push(35, json_pif, serde_json::to_vec(&json_msg).unwrap());
        for (log, channel, data) in messages {
            w.message(channel, Nanos(log), &data);
        }
    }
    w.finish()
}

fn by_body(poses: &[PoseMessage]) -> BTreeMap<String, Vec<&PoseMessage>> {
    let mut out: BTreeMap<String, Vec<&PoseMessage>> = BTreeMap::new();
    for pose in poses {
        out.entry(pose.body.to_string()).or_default().push(pose);
    }
    out
}

#[test]
fn every_schema_in_one_file_is_decoded_named_and_merged_in_order() {
    let bytes = every_schema_file();
    let (poses, report) = read(&bytes, ReaderOptions::default());
    assert!(report.skip_counts.is_empty(), "{:?}", report.skipped);
    assert_eq!(poses.len(), 20 * 12);
    assert_sorted(&poses, quadtwin_ingest::TimeSource::LogTime);

    let bodies = by_body(&poses);
    let names: Vec<&str> = bodies.keys().map(String::as_str).collect();
    assert_eq!(
        names,
        [
            "/swarm/poses#0",
            "/swarm/poses#1",
            "RigidBody14",
            "cf10",
            "cf6",
            "cf7",
            "uav1",
            "uav13",
            "uav2",
            "uav3",
            "uav4",
            "uav5"
        ]
    );
    // Each body's x encodes which body it is (k) and the step: nothing swapped or misaligned.
    let k_of = |name: &str| -> f64 {
        match name {
            "/swarm/poses#0" => 11.0,
            "/swarm/poses#1" => 12.0,
            "RigidBody14" => 14.0,
            other => other
                .trim_start_matches(char::is_alphabetic)
                .parse()
                .unwrap(),
        }
    };
    for (name, list) in &bodies {
        assert_eq!(list.len(), 20, "{name}");
        for (step, pose) in list.iter().enumerate() {
            let expected = k_of(name) + step as f64 / 100.0;
            assert!(
                (pose.pose.position_in_world_m.x - expected).abs() < 1e-12,
                "{name} step {step}"
            );
            assert_eq!(pose.pose.world_from_body, UnitQuaternion::identity());
            assert_eq!(pose.stamp, Some(Nanos(START_NS + step as u64 * 10_000_000)));
        }
    }
    assert_eq!(&*bodies["uav5"][0].frame_id, "odom");
    assert_eq!(report.topics["/tf"].poses_emitted, 40);
    assert_eq!(report.topics["/swarm/poses"].messages, 20);
}

#[test]
fn explicit_mapping_renames_by_pose_name_topic_or_frame() {
    let bytes = every_schema_file();
    let mapping: BTreeMap<String, String> = [
        ("cf6", "leader"),             // a NamedPose name
        ("/uav1/pose", "follower1"),   // a topic
        ("RigidBody14", "follower14"), // a frame id
        ("/swarm/poses#1", "second"),  // an indexed pose
    ]
    .into_iter()
    .map(|(k, v)| (k.to_owned(), v.to_owned()))
    .collect();
    let options = ReaderOptions {
        bodies: Some(mapping),
        ..ReaderOptions::default()
    };
    let (poses, _) = read(&bytes, options);
    let bodies = by_body(&poses);
    for name in ["leader", "follower1", "follower14", "second", "cf7", "uav2"] {
        assert_eq!(bodies.get(name).map(Vec::len), Some(20), "{name}");
    }
    for gone in ["cf6", "uav1", "RigidBody14", "/swarm/poses#1"] {
        assert!(!bodies.contains_key(gone), "{gone}");
    }
}

#[test]
fn motive_y_up_recording_is_converted_to_z_up() {
    // A Motive (Y-up) rigid body 1.5 m above the floor, 2 m toward the viewer, yawed +90°
    // about Motive's up axis, and one tipped nose-down by 30° (−30° about Motive's +z).
    let yaw = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), std::f64::consts::FRAC_PI_2);
    let tip = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), -30f64.to_radians());
    let mut w = RawWriter::unchunked();
    let channel = w.pose_channel("/RigidBody1/pose");
    let t = Nanos(START_NS);
    w.message(
        channel,
        t,
        &pose_bytes(t, "world", [1.0, 1.5, 2.0], xyzw(yaw)),
    );
    let t2 = Nanos(START_NS + 1_000_000);
    w.message(
        channel,
        t2,
        &pose_bytes(t2, "world", [0.0, 0.5, 0.0], xyzw(tip)),
    );
    let bytes = w.finish();

    let options = ReaderOptions {
        up_axis: UpAxis::Y,
        ..ReaderOptions::default()
    };
    let (poses, _) = read(&bytes, options);
    assert_eq!(
        poses[0].pose.position_in_world_m,
        Point3::new(1.0, -2.0, 1.5)
    );
    let (roll, pitch, heading) = poses[0].pose.world_from_body.euler_angles();
    assert!(roll.abs() < 1e-12 && pitch.abs() < 1e-12);
    assert!(
        (heading - std::f64::consts::FRAC_PI_2).abs() < 1e-12,
        "yaw {heading}"
    );
    assert_eq!(
        poses[1].pose.position_in_world_m,
        Point3::new(0.0, 0.0, 0.5)
    );
    let (_, pitch, _) = poses[1].pose.world_from_body.euler_angles();
    assert!((pitch - 30f64.to_radians()).abs() < 1e-12, "pitch {pitch}");
    // The same function converts everywhere.
    assert_eq!(
        (
            poses[0].pose.position_in_world_m,
            poses[0].pose.world_from_body
        ),
        y_up_to_z_up(Point3::new(1.0, 1.5, 2.0), yaw)
    );

    let (z_up, _) = read(&bytes, ReaderOptions::default());
    assert_eq!(
        z_up[0].pose.position_in_world_m,
        Point3::new(1.0, 1.5, 2.0),
        "Z up: untouched"
    );
}
