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

use super::DecodedPose;

mod json;
mod protobuf;

pub use json::{
    decode_frame_transform_json, decode_frame_transforms_json, decode_pose_in_frame_json,
    decode_poses_in_frame_json,
};
pub use protobuf::{
    ProtoFrameTransform, ProtoFrameTransforms, ProtoPose, ProtoPoseInFrame, ProtoPosesInFrame,
    ProtoQuaternion, ProtoTimestamp, ProtoVector3, decode_frame_transform_protobuf,
    decode_frame_transforms_protobuf, decode_pose_in_frame_protobuf,
    decode_poses_in_frame_protobuf,
};

/// Schema name of `foxglove.PoseInFrame`.
pub const POSE_IN_FRAME_SCHEMA_NAME: &str = "foxglove.PoseInFrame";
/// Schema name of `foxglove.PosesInFrame`.
pub const POSES_IN_FRAME_SCHEMA_NAME: &str = "foxglove.PosesInFrame";
/// Schema name of `foxglove.FrameTransform`.
pub const FRAME_TRANSFORM_SCHEMA_NAME: &str = "foxglove.FrameTransform";
/// Schema name of `foxglove.FrameTransforms`.
pub const FRAME_TRANSFORMS_SCHEMA_NAME: &str = "foxglove.FrameTransforms";

/// The index of pose `i` of a message of `len` unnamed poses: none when it is the only one.
fn index_among(i: usize, len: usize) -> Option<usize> {
    (len > 1).then_some(i)
}

#[cfg(test)]
mod tests;
