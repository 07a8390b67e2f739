#![allow(clippy::unwrap_used)]
#![allow(clippy::float_cmp)] // exact values written and read back bit for bit

use nalgebra::{Point3, Quaternion};
use prost::Message;

use super::protobuf::proto_stamp;
use super::*;
use crate::error::{IngestError, Result};
use crate::time::Nanos;

fn quat(x: f64, y: f64, z: f64, w: f64) -> Option<ProtoQuaternion> {
    Some(ProtoQuaternion { x, y, z, w })
}

fn vec3(x: f64, y: f64, z: f64) -> Option<ProtoVector3> {
    Some(ProtoVector3 { x, y, z })
}

fn xyzw(q: Quaternion<f64>) -> [f64; 4] {
    [q.i, q.j, q.k, q.w]
}

#[test]
fn protobuf_pose_in_frame() -> Result<()> {
    let msg = ProtoPoseInFrame {
        timestamp: Some(ProtoTimestamp {
            seconds: 12,
            nanos: 345,
        }),
        frame_id: "world".to_owned(),
        pose: Some(ProtoPose {
            position: vec3(1.0, 2.0, 3.0),
            orientation: quat(0.0, 0.6, 0.0, 0.8),
        }),
    };
    let bytes = msg.encode_to_vec();
    // Field 1 (timestamp) is a length-delimited submessage: key 0x0a.
    assert_eq!(bytes[0], 0x0a);
    let poses = decode_pose_in_frame_protobuf(&bytes)?;
    assert_eq!(poses.len(), 1);
    assert_eq!(poses[0].stamp, Some(Nanos(12_000_000_345)));
    assert_eq!(poses[0].frame_id, "world");
    assert_eq!(poses[0].position_m, Point3::new(1.0, 2.0, 3.0));
    assert_eq!(xyzw(poses[0].orientation), [0.0, 0.6, 0.0, 0.8]);

    // Unset position and orientation are the origin and the identity; no pose is an error.
    let bare = ProtoPoseInFrame {
        pose: Some(ProtoPose::default()),
        ..msg.clone()
    };
    let poses = decode_pose_in_frame_protobuf(&bare.encode_to_vec())?;
    assert_eq!(poses[0].position_m, Point3::origin());
    assert_eq!(poses[0].orientation, Quaternion::identity());
    let none = ProtoPoseInFrame { pose: None, ..msg };
    assert!(matches!(
        decode_pose_in_frame_protobuf(&none.encode_to_vec()),
        Err(IngestError::MissingField { field: "pose", .. })
    ));
    Ok(())
}

#[test]
fn protobuf_poses_in_frame_and_frame_transform() -> Result<()> {
    let msg = ProtoPosesInFrame {
        timestamp: None,
        frame_id: "map".to_owned(),
        poses: vec![
            ProtoPose {
                position: vec3(1.0, 0.0, 0.0),
                orientation: quat(0.0, 0.0, 0.0, 1.0),
            },
            ProtoPose {
                position: vec3(2.0, 0.0, 0.0),
                orientation: quat(1.0, 0.0, 0.0, 0.0),
            },
        ],
    };
    let poses = decode_poses_in_frame_protobuf(&msg.encode_to_vec())?;
    assert_eq!(poses.len(), 2);
    assert_eq!(poses[1].array_index, Some(1));
    assert_eq!(poses[1].stamp, None);
    assert_eq!(poses[1].position_m.x, 2.0);
    assert_eq!(xyzw(poses[1].orientation), [1.0, 0.0, 0.0, 0.0]);

    let tf = ProtoFrameTransform {
        timestamp: Some(ProtoTimestamp {
            seconds: 1,
            nanos: 0,
        }),
        parent_frame_id: "world".to_owned(),
        child_frame_id: "uav3".to_owned(),
        translation: vec3(0.5, -0.5, 1.25),
        rotation: quat(0.0, 0.0, 0.6, 0.8),
    };
    let bytes = tf.encode_to_vec();
    let poses = decode_frame_transform_protobuf(&bytes)?;
    assert_eq!(poses[0].name.as_deref(), Some("uav3"));
    assert_eq!(poses[0].frame_id, "world");
    assert_eq!(poses[0].position_m, Point3::new(0.5, -0.5, 1.25));
    assert_eq!(xyzw(poses[0].orientation), [0.0, 0.0, 0.6, 0.8]);
    // Field numbers matter: translation is field 4 (key 0x22), rotation field 5 (key 0x2a).
    assert!(bytes.windows(2).any(|w| w == [0x22, 27]));
    assert!(bytes.windows(2).any(|w| w == [0x2a, 18])); // zero x, y are not encoded
    Ok(())
}

#[test]
fn protobuf_negative_or_out_of_range_stamps_are_absent() {
    let stamp = |seconds, nanos| proto_stamp(Some(ProtoTimestamp { seconds, nanos }));
    assert_eq!(stamp(-1, 0), None);
    assert_eq!(stamp(1, -1), None);
    assert_eq!(stamp(1, 1_000_000_000), None);
    assert_eq!(stamp(2, 5), Some(Nanos(2_000_000_005)));
}

#[test]
fn json_schemas() -> Result<()> {
    let pose = br#"{"timestamp":{"sec":3,"nsec":7},"frame_id":"world",
        "pose":{"position":{"x":1,"y":2.5,"z":-1},"orientation":{"x":0,"y":0,"z":0.6,"w":0.8}}}"#;
    let poses = decode_pose_in_frame_json(pose)?;
    assert_eq!(poses[0].stamp, Some(Nanos(3_000_000_007)));
    assert_eq!(poses[0].position_m, Point3::new(1.0, 2.5, -1.0));
    assert_eq!(xyzw(poses[0].orientation), [0.0, 0.0, 0.6, 0.8]);

    let many = br#"{"frame_id":"world","poses":[
        {"position":{"x":1,"y":0,"z":0},"orientation":{"x":0,"y":0,"z":0,"w":1}},
        {"position":{"x":2,"y":0,"z":0},"orientation":{"x":0,"y":0,"z":0,"w":1}},
        {"position":{"x":3,"y":0,"z":0},"orientation":{"x":0,"y":0,"z":0,"w":1}}]}"#;
    let poses = decode_poses_in_frame_json(many)?;
    let xs: Vec<f64> = poses.iter().map(|p| p.position_m.x).collect();
    assert_eq!(xs, [1.0, 2.0, 3.0]);
    assert_eq!(poses[2].array_index, Some(2));
    assert_eq!(poses[0].stamp, None);

    let flat = br#"{"timestamp":{"sec":1,"nsec":0},"parent_frame_id":"world",
        "child_frame_id":"cf1","translation":{"x":1,"y":2,"z":3},
        "rotation":{"x":0,"y":0,"z":0,"w":1}}"#;
    let nested = br#"{"timestamp":{"sec":1,"nsec":0},"parent_frame_id":"world",
        "child_frame_id":"cf1","transform":{"translation":{"x":1,"y":2,"z":3},
        "rotation":{"x":0,"y":0,"z":0,"w":1}}}"#;
    let a = decode_frame_transform_json(flat)?;
    let b = decode_frame_transform_json(nested)?;
    assert_eq!(a, b);
    assert_eq!(a[0].name.as_deref(), Some("cf1"));
    assert_eq!(a[0].position_m, Point3::new(1.0, 2.0, 3.0));

    assert!(decode_pose_in_frame_json(br#"{"frame_id":"world"}"#).is_err());
    assert!(decode_pose_in_frame_json(b"not json").is_err());
    assert!(decode_pose_in_frame_json(br#"{"pose":{"position":{"x":"1","y":0,"z":0}}}"#).is_err());
    Ok(())
}

#[test]
fn frame_transforms_give_one_named_pose_per_transform() -> Result<()> {
    let tf = |child: &str, x: f64| ProtoFrameTransform {
        timestamp: Some(ProtoTimestamp {
            seconds: 2,
            nanos: 9,
        }),
        parent_frame_id: "world".to_owned(),
        child_frame_id: child.to_owned(),
        translation: vec3(x, 0.0, 1.0),
        rotation: quat(0.0, 0.0, 0.0, 1.0),
    };
    let msg = ProtoFrameTransforms {
        transforms: vec![tf("uav1", 1.0), tf("uav2", 2.0)],
    };
    let poses = decode_frame_transforms_protobuf(&msg.encode_to_vec())?;
    let names: Vec<_> = poses.iter().map(|p| p.name.as_deref()).collect();
    assert_eq!(names, [Some("uav1"), Some("uav2")]);
    assert_eq!(poses[1].position_m, Point3::new(2.0, 0.0, 1.0));
    assert_eq!(poses[1].stamp, Some(Nanos(2_000_000_009)));

    let json = br#"{"transforms":[{"timestamp":{"sec":2,"nsec":9},"parent_frame_id":"world",
        "child_frame_id":"uav1","translation":{"x":1,"y":0,"z":1},
        "rotation":{"x":0,"y":0,"z":0,"w":1}}]}"#;
    let from_json = decode_frame_transforms_json(json)?;
    assert_eq!(from_json[0], poses[0]);
    assert!(decode_frame_transforms_json(br#"{"transforms":[{"child_frame_id":3}]}"#).is_err());
    Ok(())
}

#[test]
fn a_poses_in_frame_of_one_pose_has_no_index() -> Result<()> {
    let one = br#"{"frame_id":"world","poses":[{"position":{"x":1,"y":0,"z":0}}]}"#;
    assert_eq!(decode_poses_in_frame_json(one)?[0].array_index, None);
    let msg = ProtoPosesInFrame {
        timestamp: None,
        frame_id: "world".to_owned(),
        poses: vec![ProtoPose::default()],
    };
    assert_eq!(
        decode_poses_in_frame_protobuf(&msg.encode_to_vec())?[0].array_index,
        None
    );
    Ok(())
}

#[test]
fn garbage_never_panics() {
    let mut state: u64 = 0xDEAD_BEEF_CAFE_F00D;
    let mut next = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        state
    };
    for _ in 0..3000 {
        let len = (next() % 120) as usize;
        let bytes: Vec<u8> = (0..len).map(|_| next() as u8).collect();
        let _ = decode_pose_in_frame_protobuf(&bytes);
        let _ = decode_poses_in_frame_protobuf(&bytes);
        let _ = decode_frame_transform_protobuf(&bytes);
        let _ = decode_pose_in_frame_json(&bytes);
        let _ = decode_poses_in_frame_json(&bytes);
        let _ = decode_frame_transform_json(&bytes);
        let _ = decode_frame_transforms_protobuf(&bytes);
        let _ = decode_frame_transforms_json(&bytes);
    }
}
