//! Foxglove's pose schemas in JSON (`jsonschema`/`json`): the same field names as protobuf,
//! `timestamp` as `{ "sec", "nsec" }`, a `FrameTransform`'s pose optionally nested in
//! `transform` (the schema's first published version).

use nalgebra::{Point3, Quaternion};
use serde::Deserialize;

use super::{DecodedPose, POSE_IN_FRAME_SCHEMA_NAME, index_among};
use crate::error::{IngestError, Result};
use crate::time::Nanos;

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
    Nanos::from_sec_nsec(t.sec, t.nsec)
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
