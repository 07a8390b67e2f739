//! Foxglove pose schemas — `foxglove.PoseInFrame`, `foxglove.PosesInFrame`,
//! `foxglove.FrameTransform`, `foxglove.FrameTransforms` (the SDK's usual `/tf` type) — in JSON (`jsonschema`/`json`) and protobuf
//! (`protobuf`/`protobuf`), decoded to [`DecodedPose`]s.
//!
//! The protobuf structs are written by hand after foxglove's `.proto` files (field numbers as
//! in `foxglove/schemas` and the `foxglove-schemas-protobuf` package):
//!
//! ```text
//! PoseInFrame    { google.protobuf.Timestamp timestamp = 1; string frame_id = 2; Pose pose = 3; }
//! PosesInFrame   { google.protobuf.Timestamp timestamp = 1; string frame_id = 2; repeated Pose poses = 3; }
//! FrameTransform { google.protobuf.Timestamp timestamp = 1; string parent_frame_id = 2;
//!                  string child_frame_id = 3; Vector3 translation = 4; Quaternion rotation = 5; }
//! FrameTransforms { repeated FrameTransform transforms = 1; }
//! Pose           { Vector3 position = 1; Quaternion orientation = 2; }
//! Vector3        { double x = 1; double y = 2; double z = 3; }
//! Quaternion     { double x = 1; double y = 2; double z = 3; double w = 4; }
//! Timestamp      { int64 seconds = 1; int32 nanos = 2; }
//! ```
//!
//! JSON uses the same field names, with `timestamp` as `{ "sec", "nsec" }`. A JSON
//! `FrameTransform` may also carry its translation and rotation in a nested `transform` object,
//! as the first published version of the schema did.
//!
//! A `PosesInFrame` of a single pose gives it no index: it is then named as a `PoseInFrame` is,
//! by its topic (`/drone1/poses` → `drone1`, see [`crate::discovery`]); the poses of a message of
//! several are told apart by their index.
//!
//! An absent position is the origin and an absent orientation the identity (protobuf's rule
//! for unset fields, and Foxglove's); an absent pose is an error.

use nalgebra::{Point3, Quaternion};
use serde::Deserialize;

use super::DecodedPose;
use crate::error::{IngestError, Result};
use crate::time::Nanos;

/// Schema name of `foxglove.PoseInFrame`.
pub const POSE_IN_FRAME_SCHEMA_NAME: &str = "foxglove.PoseInFrame";
/// Schema name of `foxglove.PosesInFrame`.
pub const POSES_IN_FRAME_SCHEMA_NAME: &str = "foxglove.PosesInFrame";
/// Schema name of `foxglove.FrameTransform`.
pub const FRAME_TRANSFORM_SCHEMA_NAME: &str = "foxglove.FrameTransform";
/// Schema name of `foxglove.FrameTransforms`.
pub const FRAME_TRANSFORMS_SCHEMA_NAME: &str = "foxglove.FrameTransforms";

// ---- protobuf ----

/// `google.protobuf.Timestamp`.
#[derive(Clone, Copy, PartialEq, prost::Message)]
pub struct ProtoTimestamp {
    /// Seconds since the epoch.
    #[prost(int64, tag = "1")]
    pub seconds: i64,
    /// Nanoseconds within the second, `[0, 1e9)`.
    #[prost(int32, tag = "2")]
    pub nanos: i32,
}

/// `foxglove.Vector3`.
#[derive(Clone, Copy, PartialEq, prost::Message)]
pub struct ProtoVector3 {
    /// x component.
    #[prost(double, tag = "1")]
    pub x: f64,
    /// y component.
    #[prost(double, tag = "2")]
    pub y: f64,
    /// z component.
    #[prost(double, tag = "3")]
    pub z: f64,
}

/// `foxglove.Quaternion`.
#[derive(Clone, Copy, PartialEq, prost::Message)]
pub struct ProtoQuaternion {
    /// i component.
    #[prost(double, tag = "1")]
    pub x: f64,
    /// j component.
    #[prost(double, tag = "2")]
    pub y: f64,
    /// k component.
    #[prost(double, tag = "3")]
    pub z: f64,
    /// Real component.
    #[prost(double, tag = "4")]
    pub w: f64,
}

/// `foxglove.Pose`.
#[derive(Clone, Copy, PartialEq, prost::Message)]
pub struct ProtoPose {
    /// Position in the frame.
    #[prost(message, optional, tag = "1")]
    pub position: Option<ProtoVector3>,
    /// Orientation in the frame.
    #[prost(message, optional, tag = "2")]
    pub orientation: Option<ProtoQuaternion>,
}

/// `foxglove.PoseInFrame`.
#[derive(Clone, PartialEq, prost::Message)]
pub struct ProtoPoseInFrame {
    /// Timestamp of the pose.
    #[prost(message, optional, tag = "1")]
    pub timestamp: Option<ProtoTimestamp>,
    /// Frame of reference.
    #[prost(string, tag = "2")]
    pub frame_id: String,
    /// The pose.
    #[prost(message, optional, tag = "3")]
    pub pose: Option<ProtoPose>,
}

/// `foxglove.PosesInFrame`.
#[derive(Clone, PartialEq, prost::Message)]
pub struct ProtoPosesInFrame {
    /// Timestamp of the poses.
    #[prost(message, optional, tag = "1")]
    pub timestamp: Option<ProtoTimestamp>,
    /// Frame of reference.
    #[prost(string, tag = "2")]
    pub frame_id: String,
    /// The poses.
    #[prost(message, repeated, tag = "3")]
    pub poses: Vec<ProtoPose>,
}

/// `foxglove.FrameTransform`.
#[derive(Clone, PartialEq, prost::Message)]
pub struct ProtoFrameTransform {
    /// Timestamp of the transform.
    #[prost(message, optional, tag = "1")]
    pub timestamp: Option<ProtoTimestamp>,
    /// Parent frame.
    #[prost(string, tag = "2")]
    pub parent_frame_id: String,
    /// Child frame: the body.
    #[prost(string, tag = "3")]
    pub child_frame_id: String,
    /// Child origin in the parent frame.
    #[prost(message, optional, tag = "4")]
    pub translation: Option<ProtoVector3>,
    /// Child orientation in the parent frame.
    #[prost(message, optional, tag = "5")]
    pub rotation: Option<ProtoQuaternion>,
}

/// `foxglove.FrameTransforms`.
#[derive(Clone, PartialEq, prost::Message)]
pub struct ProtoFrameTransforms {
    /// The transforms, each with its own timestamp.
    #[prost(message, repeated, tag = "1")]
    pub transforms: Vec<ProtoFrameTransform>,
}

/// The index of pose `i` of a message of `len` unnamed poses: none when it is the only one.
fn index_among(i: usize, len: usize) -> Option<usize> {
    (len > 1).then_some(i)
}

fn proto_stamp(t: Option<ProtoTimestamp>) -> Option<Nanos> {
    let t = t?;
    let seconds = u64::try_from(t.seconds).ok()?;
    let nanos = u64::try_from(t.nanos).ok().filter(|n| *n < 1_000_000_000)?;
    seconds
        .checked_mul(1_000_000_000)
        .and_then(|s| s.checked_add(nanos))
        .map(Nanos)
}

fn proto_position(v: Option<ProtoVector3>) -> Point3<f64> {
    v.map_or_else(Point3::origin, |v| Point3::new(v.x, v.y, v.z))
}

fn proto_orientation(q: Option<ProtoQuaternion>) -> Quaternion<f64> {
    q.map_or_else(Quaternion::identity, |q| {
        Quaternion::new(q.w, q.x, q.y, q.z)
    })
}

fn prost_decode<M: prost::Message + Default>(
    bytes: &[u8],
    message_type: &'static str,
) -> Result<M> {
    M::decode(bytes).map_err(|source| IngestError::Protobuf {
        message_type,
        source,
    })
}

/// Decodes a protobuf `foxglove.PoseInFrame`: one pose, no per-pose name.
pub fn decode_pose_in_frame_protobuf(bytes: &[u8]) -> Result<Vec<DecodedPose>> {
    let msg: ProtoPoseInFrame = prost_decode(bytes, POSE_IN_FRAME_SCHEMA_NAME)?;
    let pose = msg.pose.ok_or(IngestError::MissingField {
        message_type: POSE_IN_FRAME_SCHEMA_NAME,
        field: "pose",
    })?;
    Ok(vec![DecodedPose {
        name: None,
        array_index: None,
        stamp: proto_stamp(msg.timestamp),
        frame_id: msg.frame_id,
        position_m: proto_position(pose.position),
        orientation: proto_orientation(pose.orientation),
    }])
}

/// Decodes a protobuf `foxglove.PosesInFrame`: one pose per element, identified by its index.
pub fn decode_poses_in_frame_protobuf(bytes: &[u8]) -> Result<Vec<DecodedPose>> {
    let msg: ProtoPosesInFrame = prost_decode(bytes, POSES_IN_FRAME_SCHEMA_NAME)?;
    let stamp = proto_stamp(msg.timestamp);
    let len = msg.poses.len();
    Ok(msg
        .poses
        .iter()
        .enumerate()
        .map(|(i, pose)| DecodedPose {
            name: None,
            array_index: index_among(i, len),
            stamp,
            frame_id: msg.frame_id.clone(),
            position_m: proto_position(pose.position),
            orientation: proto_orientation(pose.orientation),
        })
        .collect())
}

/// Decodes a protobuf `foxglove.FrameTransform`: one pose named by `child_frame_id`, in
/// `parent_frame_id`.
pub fn decode_frame_transform_protobuf(bytes: &[u8]) -> Result<Vec<DecodedPose>> {
    let msg: ProtoFrameTransform = prost_decode(bytes, FRAME_TRANSFORM_SCHEMA_NAME)?;
    Ok(vec![proto_transform_pose(msg)])
}

/// Decodes a protobuf `foxglove.FrameTransforms`: one pose per transform, each named by its
/// `child_frame_id`.
pub fn decode_frame_transforms_protobuf(bytes: &[u8]) -> Result<Vec<DecodedPose>> {
    let msg: ProtoFrameTransforms = prost_decode(bytes, FRAME_TRANSFORMS_SCHEMA_NAME)?;
    Ok(msg
        .transforms
        .into_iter()
        .map(proto_transform_pose)
        .collect())
}

fn proto_transform_pose(msg: ProtoFrameTransform) -> DecodedPose {
    DecodedPose {
        name: (!msg.child_frame_id.is_empty()).then_some(msg.child_frame_id),
        array_index: None,
        stamp: proto_stamp(msg.timestamp),
        frame_id: msg.parent_frame_id,
        position_m: proto_position(msg.translation),
        orientation: proto_orientation(msg.rotation),
    }
}

// ---- JSON ----

#[derive(Debug, Deserialize)]
struct JsonTime {
    sec: u64,
    nsec: u64,
}

#[derive(Debug, Deserialize)]
struct JsonVector3 {
    x: f64,
    y: f64,
    z: f64,
}

#[derive(Debug, Deserialize)]
struct JsonQuaternion {
    x: f64,
    y: f64,
    z: f64,
    w: f64,
}

#[derive(Debug, Deserialize)]
struct JsonPose {
    position: Option<JsonVector3>,
    orientation: Option<JsonQuaternion>,
}

#[derive(Debug, Deserialize)]
struct JsonPoseInFrame {
    timestamp: Option<JsonTime>,
    #[serde(default)]
    frame_id: String,
    pose: Option<JsonPose>,
}

#[derive(Debug, Deserialize)]
struct JsonPosesInFrame {
    timestamp: Option<JsonTime>,
    #[serde(default)]
    frame_id: String,
    #[serde(default)]
    poses: Vec<JsonPose>,
}

#[derive(Debug, Deserialize)]
struct JsonTransform {
    translation: Option<JsonVector3>,
    rotation: Option<JsonQuaternion>,
}

#[derive(Debug, Deserialize)]
struct JsonFrameTransform {
    timestamp: Option<JsonTime>,
    #[serde(default)]
    parent_frame_id: String,
    #[serde(default)]
    child_frame_id: String,
    translation: Option<JsonVector3>,
    rotation: Option<JsonQuaternion>,
    /// The first published schema nested these two.
    transform: Option<JsonTransform>,
}

#[derive(Debug, Deserialize)]
struct JsonFrameTransforms {
    #[serde(default)]
    transforms: Vec<JsonFrameTransform>,
}

fn json_stamp(t: Option<JsonTime>) -> Option<Nanos> {
    let t = t?;
    if t.nsec >= 1_000_000_000 {
        return None;
    }
    t.sec
        .checked_mul(1_000_000_000)
        .and_then(|s| s.checked_add(t.nsec))
        .map(Nanos)
}

fn json_position(v: Option<JsonVector3>) -> Point3<f64> {
    v.map_or_else(Point3::origin, |v| Point3::new(v.x, v.y, v.z))
}

fn json_orientation(q: Option<JsonQuaternion>) -> Quaternion<f64> {
    q.map_or_else(Quaternion::identity, |q| {
        Quaternion::new(q.w, q.x, q.y, q.z)
    })
}

/// Decodes a JSON `foxglove.PoseInFrame`.
pub fn decode_pose_in_frame_json(bytes: &[u8]) -> Result<Vec<DecodedPose>> {
    let msg: JsonPoseInFrame = serde_json::from_slice(bytes)?;
    let pose = msg.pose.ok_or(IngestError::MissingField {
        message_type: POSE_IN_FRAME_SCHEMA_NAME,
        field: "pose",
    })?;
    Ok(vec![DecodedPose {
        name: None,
        array_index: None,
        stamp: json_stamp(msg.timestamp),
        frame_id: msg.frame_id,
        position_m: json_position(pose.position),
        orientation: json_orientation(pose.orientation),
    }])
}

/// Decodes a JSON `foxglove.PosesInFrame`.
pub fn decode_poses_in_frame_json(bytes: &[u8]) -> Result<Vec<DecodedPose>> {
    let msg: JsonPosesInFrame = serde_json::from_slice(bytes)?;
    let stamp = json_stamp(msg.timestamp);
    let frame_id = msg.frame_id;
    let len = msg.poses.len();
    Ok(msg
        .poses
        .into_iter()
        .enumerate()
        .map(|(i, pose)| DecodedPose {
            name: None,
            array_index: index_among(i, len),
            stamp,
            frame_id: frame_id.clone(),
            position_m: json_position(pose.position),
            orientation: json_orientation(pose.orientation),
        })
        .collect())
}

/// Decodes a JSON `foxglove.FrameTransform` (top-level or nested `transform`).
pub fn decode_frame_transform_json(bytes: &[u8]) -> Result<Vec<DecodedPose>> {
    let msg: JsonFrameTransform = serde_json::from_slice(bytes)?;
    Ok(vec![json_transform_pose(msg)])
}

/// Decodes a JSON `foxglove.FrameTransforms` (`{"transforms": [...]}`).
pub fn decode_frame_transforms_json(bytes: &[u8]) -> Result<Vec<DecodedPose>> {
    let msg: JsonFrameTransforms = serde_json::from_slice(bytes)?;
    Ok(msg
        .transforms
        .into_iter()
        .map(json_transform_pose)
        .collect())
}

fn json_transform_pose(msg: JsonFrameTransform) -> DecodedPose {
    let (translation, rotation) = match msg.transform {
        Some(nested) if msg.translation.is_none() && msg.rotation.is_none() => {
            (nested.translation, nested.rotation)
        }
        _ => (msg.translation, msg.rotation),
    };
    DecodedPose {
        name: (!msg.child_frame_id.is_empty()).then_some(msg.child_frame_id),
        array_index: None,
        stamp: json_stamp(msg.timestamp),
        frame_id: msg.parent_frame_id,
        position_m: json_position(translation),
        orientation: json_orientation(rotation),
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    #![allow(clippy::float_cmp)] // exact values written and read back bit for bit
    use super::*;
    use prost::Message;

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
        assert!(
            decode_pose_in_frame_json(br#"{"pose":{"position":{"x":"1","y":0,"z":0}}}"#).is_err()
        );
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
}
