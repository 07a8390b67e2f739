//! Foxglove's pose schemas in protobuf: the messages written by hand after foxglove's `.proto`
//! files (see [`super`]), decoded with `prost`.

use nalgebra::{Point3, Quaternion};

use super::{
    DecodedPose, FRAME_TRANSFORM_SCHEMA_NAME, FRAME_TRANSFORMS_SCHEMA_NAME,
    POSE_IN_FRAME_SCHEMA_NAME, POSES_IN_FRAME_SCHEMA_NAME, index_among,
};
use crate::error::{IngestError, Result};
use crate::time::Nanos;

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

pub(super) fn proto_stamp(t: Option<ProtoTimestamp>) -> Option<Nanos> {
    let t = t?;
    Nanos::from_sec_nsec(u64::try_from(t.seconds).ok()?, u64::try_from(t.nanos).ok()?)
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
