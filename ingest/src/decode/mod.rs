//! Sans-IO pose decoders: pure functions from one message's bytes to the poses it holds.
//!
//! [`PoseSchema::identify`] tells from a channel's schema (name, schema encoding, message
//! encoding, schema data) whether its messages carry poses, and [`PoseSchema::decode`] turns
//! one message into [`DecodedPose`]s — raw values as in the message, in the message's frame:
//! the reader ([`crate::PoseReader`]) validates, normalises and converts them.
//!
//! | schema | encodings | poses per message | per-pose name |
//! |---|---|---|---|
//! | `geometry_msgs/msg/PoseStamped` | `ros2msg` / `cdr` | 1 | — |
//! | `geometry_msgs/msg/TransformStamped` | `ros2msg` / `cdr` | 1 | `child_frame_id` |
//! | `tf2_msgs/msg/TFMessage` | `ros2msg` / `cdr` | one per transform | `child_frame_id` |
//! | `nav_msgs/msg/Odometry` | `ros2msg` / `cdr` | 1 | `child_frame_id` |
//! | `motion_capture_tracking_interfaces/msg/NamedPoseArray` | `ros2msg` / `cdr` | one per body | `name` |
//! | `geometry_msgs/msg/PoseWithCovarianceStamped` | `ros2msg` / `cdr` | 1 | — |
//! | `foxglove.PoseInFrame` | `jsonschema` / `json`, `protobuf` / `protobuf` | 1 | — |
//! | `foxglove.PosesInFrame` | same | one per element | its index (none when it is alone) |
//! | `foxglove.FrameTransform` | same | 1 | `child_frame_id` |
//! | `foxglove.FrameTransforms` | same | one per transform | `child_frame_id` |

pub mod attitude;
mod cdr_layout;
pub mod foxglove;
pub mod reference;
pub mod ros2;
pub mod ros2_msgs;

use nalgebra::{Point3, Quaternion};

use crate::error::Result;
use crate::ros2::{CDR_MESSAGE_ENCODING, POSE_STAMPED_SCHEMA_NAME, ROS2MSG_SCHEMA_ENCODING};
use crate::time::Nanos;
use crate::truth::{GROUND_TRUTH_SCHEMA_NAME, JSON_MESSAGE_ENCODING, JSON_SCHEMA_ENCODING};

pub use ros2_msgs::NamedPoseLayout;

/// Schema and message encoding of protobuf channels.
pub const PROTOBUF_ENCODING: &str = "protobuf";

/// One pose as a message carries it: not yet validated, normalised or converted — the raw
/// values (a quaternion of any norm, maybe NaN), so not a measured pose yet: the reader makes
/// each admitted one the [`quadtwin_model::MeasuredPose`] of a [`crate::PoseMessage`].
#[derive(Debug, Clone, PartialEq)]
pub struct DecodedPose {
    /// The schema's own name for the body, if it has one (`NamedPose.name`, `child_frame_id`).
    pub name: Option<String>,
    /// Index of the pose in a message of several unnamed poses (`foxglove.PosesInFrame`).
    pub array_index: Option<usize>,
    /// Header stamp or message timestamp; `None` when the schema has none or it is unset (0).
    pub stamp: Option<Nanos>,
    /// The frame the pose is expressed in (header `frame_id`, parent frame).
    pub frame_id: String,
    /// Position in `frame_id`, as written (may be NaN).
    pub position_m: Point3<f64>,
    /// Orientation `frame_from_body` as written: not necessarily of unit norm, may be NaN.
    pub orientation: Quaternion<f64>,
}

/// A [`DecodedPose`] with borrowed strings: what the reader admits (it copies none of them for
/// a channel whose body it has already named).
#[derive(Debug, Clone, Copy)]
pub(crate) struct PoseRef<'a> {
    pub name: Option<&'a str>,
    pub array_index: Option<usize>,
    pub stamp: Option<Nanos>,
    pub frame_id: &'a str,
    pub position_m: Point3<f64>,
    pub orientation: Quaternion<f64>,
}

impl DecodedPose {
    /// The pose with its strings borrowed.
    pub(crate) fn view(&self) -> PoseRef<'_> {
        PoseRef {
            name: self.name.as_deref(),
            array_index: self.array_index,
            stamp: self.stamp,
            frame_id: &self.frame_id,
            position_m: self.position_m,
            orientation: self.orientation,
        }
    }
}

/// Encoding of a Foxglove schema's messages.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FoxgloveEncoding {
    /// `jsonschema` schema, `json` messages.
    Json,
    /// `protobuf` schema (a FileDescriptorSet), `protobuf` messages.
    Protobuf,
}

/// A pose schema this crate decodes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PoseSchema {
    /// `geometry_msgs/msg/PoseStamped`, CDR.
    PoseStamped,
    /// `geometry_msgs/msg/TransformStamped`, CDR.
    TransformStamped,
    /// `tf2_msgs/msg/TFMessage`, CDR.
    TfMessage,
    /// `nav_msgs/msg/Odometry`, CDR.
    Odometry,
    /// `geometry_msgs/msg/PoseWithCovarianceStamped`, CDR.
    PoseWithCovarianceStamped,
    /// `motion_capture_tracking_interfaces/msg/NamedPoseArray`, CDR, in the schema's layout.
    NamedPoseArray(NamedPoseLayout),
    /// `foxglove.PoseInFrame`.
    PoseInFrame(FoxgloveEncoding),
    /// `foxglove.PosesInFrame`.
    PosesInFrame(FoxgloveEncoding),
    /// `foxglove.FrameTransform`.
    FrameTransform(FoxgloveEncoding),
    /// `foxglove.FrameTransforms`.
    FrameTransforms(FoxgloveEncoding),
}

/// What a channel's schema is, as far as poses go.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum SchemaMatch {
    /// Its messages carry poses.
    Pose(PoseSchema),
    /// A schema known to carry no poses (quadtwin's `quadtwin.GroundTruth`): ignored silently.
    NotPose,
    /// Anything else, with why it is not decoded (unknown name, unsupported encoding or layout).
    Unknown(String),
}

/// `pkg/msg/Type` and `pkg/Type` name the same ROS 2 type.
fn ros_type_name(name: &str) -> String {
    name.replacen("/msg/", "/", 1)
}

impl PoseSchema {
    /// Identifies a channel's schema. `schema_data` is the schema record's data (the `ros2msg`
    /// text, JSON Schema or FileDescriptorSet); only `NamedPoseArray` looks into it.
    pub fn identify(
        schema_name: &str,
        schema_encoding: &str,
        message_encoding: &str,
        schema_data: &[u8],
    ) -> SchemaMatch {
        if schema_name == GROUND_TRUTH_SCHEMA_NAME {
            return SchemaMatch::NotPose;
        }
        let ros = ros_type_name(schema_name);
        let ros_kind = match ros.as_str() {
            "geometry_msgs/PoseStamped" => Some(Ok(Self::PoseStamped)),
            "geometry_msgs/TransformStamped" => Some(Ok(Self::TransformStamped)),
            "tf2_msgs/TFMessage" => Some(Ok(Self::TfMessage)),
            "nav_msgs/Odometry" => Some(Ok(Self::Odometry)),
            "geometry_msgs/PoseWithCovarianceStamped" => Some(Ok(Self::PoseWithCovarianceStamped)),
            "motion_capture_tracking_interfaces/NamedPoseArray" => Some(
                ros2_msgs::named_pose_layout(&String::from_utf8_lossy(schema_data))
                    .map(Self::NamedPoseArray),
            ),
            _ => None,
        };
        if let Some(kind) = ros_kind {
            if schema_encoding != ROS2MSG_SCHEMA_ENCODING
                || message_encoding != CDR_MESSAGE_ENCODING
            {
                return SchemaMatch::Unknown(format!(
                    "{schema_name}: schema encoding {schema_encoding:?}, message encoding \
                     {message_encoding:?}; only {ROS2MSG_SCHEMA_ENCODING:?}/{CDR_MESSAGE_ENCODING:?} is decoded"
                ));
            }
            return match kind {
                Ok(kind) => SchemaMatch::Pose(kind),
                Err(err) => SchemaMatch::Unknown(err.to_string()),
            };
        }

        let foxglove: Option<fn(FoxgloveEncoding) -> Self> = match schema_name {
            foxglove::POSE_IN_FRAME_SCHEMA_NAME => Some(Self::PoseInFrame),
            foxglove::POSES_IN_FRAME_SCHEMA_NAME => Some(Self::PosesInFrame),
            foxglove::FRAME_TRANSFORM_SCHEMA_NAME => Some(Self::FrameTransform),
            foxglove::FRAME_TRANSFORMS_SCHEMA_NAME => Some(Self::FrameTransforms),
            _ => None,
        };
        if let Some(kind) = foxglove {
            return match (schema_encoding, message_encoding) {
                (JSON_SCHEMA_ENCODING, JSON_MESSAGE_ENCODING) => {
                    SchemaMatch::Pose(kind(FoxgloveEncoding::Json))
                }
                (PROTOBUF_ENCODING, PROTOBUF_ENCODING) => {
                    SchemaMatch::Pose(kind(FoxgloveEncoding::Protobuf))
                }
                _ => SchemaMatch::Unknown(format!(
                    "{schema_name}: schema encoding {schema_encoding:?}, message encoding \
                     {message_encoding:?}; only jsonschema/json and protobuf/protobuf are decoded"
                )),
            };
        }
        SchemaMatch::Unknown(format!(
            "{schema_name:?} ({schema_encoding:?}/{message_encoding:?}) is not a pose schema this reader decodes"
        ))
    }

    /// The schema name, as in MCAP files.
    pub fn schema_name(self) -> &'static str {
        match self {
            Self::PoseStamped => POSE_STAMPED_SCHEMA_NAME,
            Self::TransformStamped => ros2_msgs::TRANSFORM_STAMPED_SCHEMA_NAME,
            Self::TfMessage => ros2_msgs::TF_MESSAGE_SCHEMA_NAME,
            Self::Odometry => ros2_msgs::ODOMETRY_SCHEMA_NAME,
            Self::PoseWithCovarianceStamped => ros2_msgs::POSE_WITH_COVARIANCE_STAMPED_SCHEMA_NAME,
            Self::NamedPoseArray(_) => ros2_msgs::NAMED_POSE_ARRAY_SCHEMA_NAME,
            Self::PoseInFrame(_) => foxglove::POSE_IN_FRAME_SCHEMA_NAME,
            Self::PosesInFrame(_) => foxglove::POSES_IN_FRAME_SCHEMA_NAME,
            Self::FrameTransform(_) => foxglove::FRAME_TRANSFORM_SCHEMA_NAME,
            Self::FrameTransforms(_) => foxglove::FRAME_TRANSFORMS_SCHEMA_NAME,
        }
    }

    /// Decodes one message. Malformed bytes are an `Err`, never a panic.
    pub fn decode(self, bytes: &[u8]) -> Result<Vec<DecodedPose>> {
        use FoxgloveEncoding::{Json, Protobuf};
        match self {
            Self::PoseStamped => ros2::decode_pose_stamped(bytes),
            Self::TransformStamped => ros2::decode_transform_stamped(bytes),
            Self::TfMessage => ros2::decode_tf_message(bytes),
            Self::Odometry => ros2::decode_odometry(bytes),
            Self::PoseWithCovarianceStamped => ros2::decode_pose_with_covariance_stamped(bytes),
            Self::NamedPoseArray(layout) => ros2::decode_named_pose_array(bytes, layout),
            Self::PoseInFrame(Json) => foxglove::decode_pose_in_frame_json(bytes),
            Self::PoseInFrame(Protobuf) => foxglove::decode_pose_in_frame_protobuf(bytes),
            Self::PosesInFrame(Json) => foxglove::decode_poses_in_frame_json(bytes),
            Self::PosesInFrame(Protobuf) => foxglove::decode_poses_in_frame_protobuf(bytes),
            Self::FrameTransform(Json) => foxglove::decode_frame_transform_json(bytes),
            Self::FrameTransform(Protobuf) => foxglove::decode_frame_transform_protobuf(bytes),
            Self::FrameTransforms(Json) => foxglove::decode_frame_transforms_json(bytes),
            Self::FrameTransforms(Protobuf) => foxglove::decode_frame_transforms_protobuf(bytes),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn identify_by_name_and_encodings() {
        use SchemaMatch::{NotPose, Pose, Unknown};
        let id = |name, se, me| PoseSchema::identify(name, se, me, b"");
        assert_eq!(
            id("geometry_msgs/msg/PoseStamped", "ros2msg", "cdr"),
            Pose(PoseSchema::PoseStamped)
        );
        assert_eq!(
            id("tf2_msgs/TFMessage", "ros2msg", "cdr"),
            Pose(PoseSchema::TfMessage)
        );
        assert_eq!(
            id(
                "motion_capture_tracking_interfaces/msg/NamedPoseArray",
                "ros2msg",
                "cdr"
            ),
            Pose(PoseSchema::NamedPoseArray(NamedPoseLayout::Pose))
        );
        assert_eq!(
            id("foxglove.PoseInFrame", "protobuf", "protobuf"),
            Pose(PoseSchema::PoseInFrame(FoxgloveEncoding::Protobuf))
        );
        assert_eq!(
            id("foxglove.FrameTransform", "jsonschema", "json"),
            Pose(PoseSchema::FrameTransform(FoxgloveEncoding::Json))
        );
        assert_eq!(id("quadtwin.GroundTruth", "jsonschema", "json"), NotPose);
        assert!(matches!(
            id("geometry_msgs/msg/PoseStamped", "ros1msg", "ros1"),
            Unknown(_)
        ));
        assert!(matches!(
            id("foxglove.PoseInFrame", "flatbuffer", "flatbuffer"),
            Unknown(_)
        ));
        assert!(matches!(
            id("sensor_msgs/msg/Imu", "ros2msg", "cdr"),
            Unknown(_)
        ));
    }
}
