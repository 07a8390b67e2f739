//! The ROS 2 message definitions the decoders read, beyond [`crate::ros2`]'s `PoseStamped`:
//! serde mirrors of their CDR layouts, their type names, the `NamedPose` layout read from a
//! schema's text, and [`encode_cdr`] for tests and tools.
//!
//! Layouts, as in `ros2/common_interfaces` and `IMRCLab/motion_capture_tracking`:
//!
//! - `geometry_msgs/msg/PoseStamped`: `std_msgs/Header header`, `Pose pose`.
//! - `geometry_msgs/msg/TransformStamped`: `header`, `string child_frame_id`,
//!   `Transform transform` (`Vector3 translation`, `Quaternion rotation`).
//! - `tf2_msgs/msg/TFMessage`: `geometry_msgs/TransformStamped[] transforms`.
//! - `nav_msgs/msg/Odometry`: `header`, `string child_frame_id`,
//!   `PoseWithCovariance pose` (`Pose pose`, `float64[36] covariance`),
//!   `TwistWithCovariance twist` (`Twist twist`, `float64[36] covariance`).
//! - `motion_capture_tracking_interfaces/msg/NamedPoseArray` (Crazyswarm2's `/poses`):
//!   `header`, `NamedPose[] poses` with `NamedPose` = `string name`, `geometry_msgs/Pose pose`;
//!   newer releases append `geometry_msgs/Twist velocity`, which the schema text tells
//!   ([`named_pose_layout`]).
//! - Onboard attitude: `geometry_msgs/msg/QuaternionStamped`, `geometry_msgs/msg/Vector3Stamped`,
//!   `sensor_msgs/msg/Imu`; the reference: `geometry_msgs/msg/PointStamped`.

use serde::de::{self, SeqAccess, Visitor};
use serde::ser::SerializeTuple;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

use crate::error::{IngestError, Result};
use crate::ros2::{Header, Pose, Quaternion, Time};
use crate::time::Nanos;

/// ROS type name of [`TransformStamped`].
pub const TRANSFORM_STAMPED_SCHEMA_NAME: &str = "geometry_msgs/msg/TransformStamped";
/// ROS type name of [`TfMessage`].
pub const TF_MESSAGE_SCHEMA_NAME: &str = "tf2_msgs/msg/TFMessage";
/// ROS type name of [`Odometry`].
pub const ODOMETRY_SCHEMA_NAME: &str = "nav_msgs/msg/Odometry";
/// ROS type name of [`PoseWithCovarianceStamped`].
pub const POSE_WITH_COVARIANCE_STAMPED_SCHEMA_NAME: &str =
    "geometry_msgs/msg/PoseWithCovarianceStamped";
/// ROS type name of [`NamedPoseArray`].
pub const NAMED_POSE_ARRAY_SCHEMA_NAME: &str =
    "motion_capture_tracking_interfaces/msg/NamedPoseArray";

/// `geometry_msgs/Vector3`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Vector3 {
    /// x component.
    pub x: f64,
    /// y component.
    pub y: f64,
    /// z component.
    pub z: f64,
}

/// `geometry_msgs/Transform`: the child frame's origin and orientation in the parent frame.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Transform {
    /// Child origin in the parent frame, metres.
    pub translation: Vector3,
    /// Rotation from child to parent.
    pub rotation: Quaternion,
}

/// `geometry_msgs/TransformStamped`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TransformStamped {
    /// Time and parent frame.
    pub header: Header,
    /// The frame the transform places.
    pub child_frame_id: String,
    /// Parent from child.
    pub transform: Transform,
}

/// `tf2_msgs/TFMessage`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TfMessage {
    /// The transforms, each with its own header.
    pub transforms: Vec<TransformStamped>,
}

/// `geometry_msgs/Twist`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Twist {
    /// Linear velocity, m/s.
    pub linear: Vector3,
    /// Angular velocity, rad/s.
    pub angular: Vector3,
}

/// A row-major 6×6 covariance, `float64[36]`: a fixed-size CDR array, no length prefix.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Covariance(pub [f64; 36]);

impl Default for Covariance {
    fn default() -> Self {
        Self([0.0; 36])
    }
}

impl Serialize for Covariance {
    fn serialize<S: Serializer>(&self, serializer: S) -> std::result::Result<S::Ok, S::Error> {
        let mut tuple = serializer.serialize_tuple(36)?;
        for value in &self.0 {
            tuple.serialize_element(value)?;
        }
        tuple.end()
    }
}

impl<'de> Deserialize<'de> for Covariance {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> std::result::Result<Self, D::Error> {
        struct CovarianceVisitor;
        impl<'de> Visitor<'de> for CovarianceVisitor {
            type Value = Covariance;
            fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str("36 float64 values")
            }
            fn visit_seq<A: SeqAccess<'de>>(
                self,
                mut seq: A,
            ) -> std::result::Result<Covariance, A::Error> {
                let mut values = [0.0; 36];
                for (i, value) in values.iter_mut().enumerate() {
                    *value = seq
                        .next_element()?
                        .ok_or_else(|| de::Error::invalid_length(i, &self))?;
                }
                Ok(Covariance(values))
            }
        }
        deserializer.deserialize_tuple(36, CovarianceVisitor)
    }
}

/// `geometry_msgs/PoseWithCovariance`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct PoseWithCovariance {
    /// The pose.
    pub pose: Pose,
    /// Its covariance (ignored by the reader).
    pub covariance: Covariance,
}

/// `geometry_msgs/TwistWithCovariance`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct TwistWithCovariance {
    /// The twist.
    pub twist: Twist,
    /// Its covariance (ignored by the reader).
    pub covariance: Covariance,
}

/// `nav_msgs/Odometry`: the pose is in `header.frame_id`, the twist in `child_frame_id`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Odometry {
    /// Time and the pose's frame.
    pub header: Header,
    /// The body the odometry describes.
    pub child_frame_id: String,
    /// Pose of the body in `header.frame_id`.
    pub pose: PoseWithCovariance,
    /// Velocity (ignored by the reader, parsed past).
    pub twist: TwistWithCovariance,
}

/// `geometry_msgs/PoseWithCovarianceStamped` (what `robot_localization` and AMCL publish).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct PoseWithCovarianceStamped {
    /// Time and the pose's frame.
    pub header: Header,
    /// The pose and its covariance (ignored by the reader).
    pub pose: PoseWithCovariance,
}

/// `motion_capture_tracking_interfaces/NamedPose`, the original layout.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct NamedPose {
    /// Rigid-body name, e.g. `cf231`.
    pub name: String,
    /// Its pose in the array's header frame.
    pub pose: Pose,
}

/// `motion_capture_tracking_interfaces/NamedPoseArray` with [`NamedPose`] elements.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct NamedPoseArray {
    /// Time and frame of every pose.
    pub header: Header,
    /// The bodies.
    pub poses: Vec<NamedPose>,
}

/// `motion_capture_tracking_interfaces/NamedPose` of newer releases, with a velocity.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct NamedPoseWithVelocity {
    /// Rigid-body name.
    pub name: String,
    /// Its pose in the array's header frame.
    pub pose: Pose,
    /// Its velocity (ignored by the reader).
    pub velocity: Twist,
}

/// `NamedPoseArray` with [`NamedPoseWithVelocity`] elements.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct NamedPoseArrayWithVelocity {
    /// Time and frame of every pose.
    pub header: Header,
    /// The bodies.
    pub poses: Vec<NamedPoseWithVelocity>,
}

/// Which `NamedPose` definition a `NamedPoseArray` schema uses.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum NamedPoseLayout {
    /// `string name`, `geometry_msgs/Pose pose`.
    #[default]
    Pose,
    /// `string name`, `geometry_msgs/Pose pose`, `geometry_msgs/Twist velocity`.
    PoseAndVelocity,
}

/// Reads the `NamedPose` definition out of a `NamedPoseArray` schema's `ros2msg` text.
///
/// The text holds the main definition, then one section per dependency after a line of `=` and
/// `MSG: <type>`. Without a `NamedPose` section (e.g. empty schema data) the original layout is
/// assumed; a section with other fields is an error naming them.
pub fn named_pose_layout(schema_text: &str) -> Result<NamedPoseLayout> {
    let mut in_section = false;
    let mut found = false;
    let mut fields: Vec<(String, String)> = Vec::new();
    for line in schema_text.lines() {
        let line = line.split('#').next().unwrap_or("").trim();
        if line.starts_with("===") {
            in_section = false;
            continue;
        }
        if let Some(type_name) = line.strip_prefix("MSG:") {
            in_section = last_segment(type_name.trim()) == "NamedPose";
            found |= in_section;
            continue;
        }
        if !in_section || line.is_empty() {
            continue;
        }
        let mut tokens = line.split_whitespace();
        let (Some(field_type), Some(field_name)) = (tokens.next(), tokens.next()) else {
            continue;
        };
        if field_name.contains('=') || field_type.contains('=') {
            continue; // a constant
        }
        fields.push((last_segment(field_type).to_owned(), field_name.to_owned()));
    }
    if !found {
        return Ok(NamedPoseLayout::Pose);
    }
    let fields: Vec<(&str, &str)> = fields
        .iter()
        .map(|(t, n)| (t.as_str(), n.as_str()))
        .collect();
    match fields.as_slice() {
        [("string", "name"), ("Pose", "pose")] => Ok(NamedPoseLayout::Pose),
        [("string", "name"), ("Pose", "pose"), ("Twist", "velocity")] => {
            Ok(NamedPoseLayout::PoseAndVelocity)
        }
        other => Err(IngestError::UnsupportedLayout {
            schema: NAMED_POSE_ARRAY_SCHEMA_NAME.to_owned(),
            message_type: "NamedPose",
            detail: format!("fields {other:?}"),
        }),
    }
}

fn last_segment(type_name: &str) -> &str {
    type_name.rsplit('/').next().unwrap_or(type_name)
}

/// Encodes any of this module's messages as ROS 2 CDR (little-endian, with the encapsulation
/// header). For tests and tools: strings must not contain NUL bytes (not checked).
pub fn encode_cdr<T: Serialize>(msg: &T, message_type: &'static str) -> Result<Vec<u8>> {
    cdr::serialize::<_, _, cdr::CdrLe>(msg, cdr::Infinite).map_err(|source| IngestError::Cdr {
        message_type,
        source,
    })
}

/// A header stamp as [`Nanos`]; `None` for the unset stamp 0 and for invalid (negative) times.
pub fn header_stamp(stamp: Time) -> Option<Nanos> {
    if stamp == Time::default() {
        return None;
    }
    Nanos::from_ros_time(stamp).ok()
}

// ---- Onboard attitude messages ----

/// `geometry_msgs/QuaternionStamped`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct QuaternionStamped {
    /// Time and frame.
    pub header: Header,
    /// The orientation.
    pub quaternion: Quaternion,
}

/// `geometry_msgs/Vector3Stamped`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Vector3Stamped {
    /// Time and frame.
    pub header: Header,
    /// The vector.
    pub vector: Vector3,
}

/// `sensor_msgs/Imu`: orientation, angular velocity and linear acceleration with their
/// row-major 3×3 covariances.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Imu {
    /// Time and frame.
    pub header: Header,
    /// The onboard estimate of the attitude.
    pub orientation: Quaternion,
    /// Its covariance (ignored by the reader).
    pub orientation_covariance: [f64; 9],
    /// Body rate, rad/s (ignored by the reader).
    pub angular_velocity: Vector3,
    /// Its covariance.
    pub angular_velocity_covariance: [f64; 9],
    /// Specific force, m/s² (ignored by the reader).
    pub linear_acceleration: Vector3,
    /// Its covariance.
    pub linear_acceleration_covariance: [f64; 9],
}

// ---- The reference ----

/// `geometry_msgs/PointStamped`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct PointStamped {
    /// Time and frame.
    pub header: Header,
    /// The point, m.
    pub point: crate::ros2::Point,
}
