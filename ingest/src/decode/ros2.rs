//! ROS 2 pose messages in CDR (`ros2msg` schemas, `cdr` message encoding), decoded to
//! [`DecodedPose`]s.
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
//!
//! As in [`crate::ros2`], every length is checked against the bytes present before the `cdr`
//! crate sees the message: it would allocate whatever length a garbage field claims.

use serde::de::{self, DeserializeOwned, SeqAccess, Visitor};
use serde::ser::SerializeTuple;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

use super::DecodedPose;
use super::attitude::{AttitudeValue, DecodedAttitude};
use crate::error::{IngestError, Result};
use crate::ros2::{self, Header, Pose, Quaternion, Time};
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

/// Decodes `geometry_msgs/msg/PoseStamped`: one pose, no per-pose name.
pub fn decode_pose_stamped(bytes: &[u8]) -> Result<Vec<DecodedPose>> {
    let msg = ros2::decode_pose_stamped(bytes)?;
    Ok(vec![pose_in_header(&msg.header, None, &msg.pose)])
}

/// Decodes `geometry_msgs/msg/TransformStamped`: one pose named by `child_frame_id`.
pub fn decode_transform_stamped(bytes: &[u8]) -> Result<Vec<DecodedPose>> {
    let msg: TransformStamped =
        decode_cdr(bytes, TRANSFORM_STAMPED, TRANSFORM_STAMPED_SCHEMA_NAME)?;
    Ok(vec![transform_pose(&msg)])
}

/// Decodes `tf2_msgs/msg/TFMessage`: one pose per transform, named by its `child_frame_id`.
pub fn decode_tf_message(bytes: &[u8]) -> Result<Vec<DecodedPose>> {
    let msg: TfMessage = decode_cdr(bytes, TF_MESSAGE, TF_MESSAGE_SCHEMA_NAME)?;
    Ok(msg.transforms.iter().map(transform_pose).collect())
}

/// Decodes `nav_msgs/msg/Odometry`: `pose.pose`, named by `child_frame_id` (covariances and
/// twist are parsed past and dropped).
pub fn decode_odometry(bytes: &[u8]) -> Result<Vec<DecodedPose>> {
    let msg: Odometry = decode_cdr(bytes, ODOMETRY, ODOMETRY_SCHEMA_NAME)?;
    Ok(vec![pose_in_header(
        &msg.header,
        non_empty(&msg.child_frame_id),
        &msg.pose.pose,
    )])
}

/// Decodes `geometry_msgs/msg/PoseWithCovarianceStamped`: `pose.pose`, no per-pose name
/// (the covariance is parsed past and dropped).
pub fn decode_pose_with_covariance_stamped(bytes: &[u8]) -> Result<Vec<DecodedPose>> {
    let msg: PoseWithCovarianceStamped = decode_cdr(
        bytes,
        POSE_WITH_COVARIANCE_STAMPED,
        POSE_WITH_COVARIANCE_STAMPED_SCHEMA_NAME,
    )?;
    Ok(vec![pose_in_header(&msg.header, None, &msg.pose.pose)])
}

/// Decodes `motion_capture_tracking_interfaces/msg/NamedPoseArray` in the given layout: one
/// pose per element, named by `NamedPose.name`, all in the header's time and frame.
pub fn decode_named_pose_array(bytes: &[u8], layout: NamedPoseLayout) -> Result<Vec<DecodedPose>> {
    let (header, poses): (Header, Vec<(String, Pose)>) = match layout {
        NamedPoseLayout::Pose => {
            let msg: NamedPoseArray =
                decode_cdr(bytes, NAMED_POSE_ARRAY, NAMED_POSE_ARRAY_SCHEMA_NAME)?;
            (
                msg.header,
                msg.poses.into_iter().map(|p| (p.name, p.pose)).collect(),
            )
        }
        NamedPoseLayout::PoseAndVelocity => {
            let msg: NamedPoseArrayWithVelocity =
                decode_cdr(bytes, NAMED_POSE_ARRAY_V2, NAMED_POSE_ARRAY_SCHEMA_NAME)?;
            (
                msg.header,
                msg.poses.into_iter().map(|p| (p.name, p.pose)).collect(),
            )
        }
    };
    Ok(poses
        .iter()
        .map(|(name, pose)| pose_in_header(&header, non_empty(name), pose))
        .collect())
}

fn non_empty(s: &str) -> Option<String> {
    (!s.is_empty()).then(|| s.to_owned())
}

/// A header stamp as [`Nanos`]; `None` for the unset stamp 0 and for invalid (negative) times.
pub fn header_stamp(stamp: Time) -> Option<Nanos> {
    if stamp == Time::default() {
        return None;
    }
    Nanos::from_ros_time(stamp).ok()
}

fn pose_in_header(header: &Header, name: Option<String>, pose: &Pose) -> DecodedPose {
    let p = pose.position;
    let q = pose.orientation;
    DecodedPose {
        name,
        array_index: None,
        stamp: header_stamp(header.stamp),
        frame_id: header.frame_id.clone(),
        position_m: nalgebra::Point3::new(p.x, p.y, p.z),
        orientation: nalgebra::Quaternion::new(q.w, q.x, q.y, q.z),
    }
}

fn transform_pose(msg: &TransformStamped) -> DecodedPose {
    let t = msg.transform.translation;
    let q = msg.transform.rotation;
    DecodedPose {
        name: non_empty(&msg.child_frame_id),
        array_index: None,
        stamp: header_stamp(msg.header.stamp),
        frame_id: msg.header.frame_id.clone(),
        position_m: nalgebra::Point3::new(t.x, t.y, t.z),
        orientation: nalgebra::Quaternion::new(q.w, q.x, q.y, q.z),
    }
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

/// Decodes `geometry_msgs/msg/QuaternionStamped`.
pub fn decode_quaternion_stamped(bytes: &[u8]) -> Result<DecodedAttitude> {
    let msg: QuaternionStamped = decode_cdr(
        bytes,
        QUATERNION_STAMPED,
        super::attitude::QUATERNION_STAMPED_SCHEMA_NAME,
    )?;
    Ok(attitude_in_header(
        &msg.header,
        AttitudeValue::Quaternion(to_quaternion(msg.quaternion)),
    ))
}

/// Decodes `geometry_msgs/msg/Vector3Stamped` as (roll, pitch, yaw) in radians.
pub fn decode_vector3_stamped(bytes: &[u8]) -> Result<DecodedAttitude> {
    let msg: Vector3Stamped = decode_cdr(
        bytes,
        VECTOR3_STAMPED,
        super::attitude::VECTOR3_STAMPED_SCHEMA_NAME,
    )?;
    let v = msg.vector;
    Ok(attitude_in_header(
        &msg.header,
        AttitudeValue::RollPitchYaw(nalgebra::Vector3::new(v.x, v.y, v.z)),
    ))
}

/// Decodes `sensor_msgs/msg/Imu`: its `orientation` (the rest is parsed past).
pub fn decode_imu(bytes: &[u8]) -> Result<DecodedAttitude> {
    let msg: Imu = decode_cdr(bytes, IMU, super::attitude::IMU_SCHEMA_NAME)?;
    Ok(attitude_in_header(
        &msg.header,
        AttitudeValue::Quaternion(to_quaternion(msg.orientation)),
    ))
}

/// `geometry_msgs/PointStamped`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct PointStamped {
    /// Time and frame.
    pub header: Header,
    /// The point, m.
    pub point: crate::ros2::Point,
}

/// Decodes `geometry_msgs/msg/PointStamped`.
pub fn decode_point_stamped(bytes: &[u8]) -> Result<super::reference::DecodedReference> {
    let msg: PointStamped = decode_cdr(
        bytes,
        VECTOR3_STAMPED,
        super::reference::POINT_STAMPED_SCHEMA_NAME,
    )?;
    Ok(super::reference::DecodedReference {
        stamp: header_stamp(msg.header.stamp),
        frame_id: msg.header.frame_id,
        position_m: msg.point.into(),
    })
}

fn to_quaternion(q: Quaternion) -> nalgebra::Quaternion<f64> {
    nalgebra::Quaternion::new(q.w, q.x, q.y, q.z)
}

fn attitude_in_header(header: &Header, value: AttitudeValue) -> DecodedAttitude {
    DecodedAttitude {
        stamp: header_stamp(header.stamp),
        frame_id: header.frame_id.clone(),
        value,
    }
}

// ---- Layout pre-validation ----

/// One field of a CDR layout, as far as bounds checking needs to know it.
#[derive(Debug, Clone, Copy)]
enum Field {
    /// `builtin_interfaces/Time`: int32 + uint32, 4-aligned.
    Time,
    /// `string`: uint32 length (NUL included), bytes, NUL; 4-aligned.
    Str,
    /// `n` consecutive float64s, 8-aligned (Point, Quaternion, covariances …).
    F64s(usize),
    /// A sequence: uint32 count, then the elements.
    Seq(&'static [Field]),
}

use Field::{F64s, Seq, Str};

/// Pose = Point (3) + Quaternion (4).
const POSE_F64S: usize = 7;
const TRANSFORM_STAMPED: &[Field] = &[Field::Time, Str, Str, F64s(POSE_F64S)];
const TF_MESSAGE: &[Field] = &[Seq(TRANSFORM_STAMPED)];
/// header, child_frame_id, pose (7) + covariance (36), twist (6) + covariance (36).
const ODOMETRY: &[Field] = &[Field::Time, Str, Str, F64s(POSE_F64S + 36 + 6 + 36)];
/// header, pose (7) + covariance (36).
const POSE_WITH_COVARIANCE_STAMPED: &[Field] = &[Field::Time, Str, F64s(POSE_F64S + 36)];
const NAMED_POSE: &[Field] = &[Str, F64s(POSE_F64S)];
const NAMED_POSE_ARRAY: &[Field] = &[Field::Time, Str, Seq(NAMED_POSE)];
const NAMED_POSE_V2: &[Field] = &[Str, F64s(POSE_F64S + 6)];
const NAMED_POSE_ARRAY_V2: &[Field] = &[Field::Time, Str, Seq(NAMED_POSE_V2)];

/// header, quaternion (4).
const QUATERNION_STAMPED: &[Field] = &[Field::Time, Str, F64s(4)];
/// header, vector (3).
const VECTOR3_STAMPED: &[Field] = &[Field::Time, Str, F64s(3)];
/// header, orientation (4) + covariance (9), angular velocity (3) + covariance (9), linear
/// acceleration (3) + covariance (9).
const IMU: &[Field] = &[Field::Time, Str, F64s(4 + 9 + 3 + 9 + 3 + 9)];

const ENCAPSULATION_LEN: usize = 4;
/// Bytes allowed after the last field: alignment and DDS payload padding.
const MAX_TRAILING_PADDING: usize = 7;

fn decode_cdr<T: DeserializeOwned>(
    bytes: &[u8],
    layout: &[Field],
    message_type: &'static str,
) -> Result<T> {
    check_layout(bytes, layout)?;
    cdr::deserialize(bytes).map_err(|source| IngestError::Cdr {
        message_type,
        source,
    })
}

/// Walks `layout` over `bytes`, checking the encapsulation header, every length against the
/// bytes that remain, every string's NUL, and that at most a few padding bytes follow.
fn check_layout(bytes: &[u8], layout: &[Field]) -> Result<()> {
    let encapsulation = bytes
        .get(..ENCAPSULATION_LEN)
        .ok_or(IngestError::Truncated {
            offset: 0,
            needed: ENCAPSULATION_LEN,
            len: bytes.len(),
        })?;
    if encapsulation[..2] != [0x00, 0x01] {
        return Err(IngestError::UnsupportedEncapsulation {
            found: [encapsulation[0], encapsulation[1]],
        });
    }
    let mut walker = Walker {
        bytes,
        pos: ENCAPSULATION_LEN,
    };
    walker.walk(layout)?;
    let extra = bytes.len().saturating_sub(walker.pos);
    if extra > MAX_TRAILING_PADDING {
        return Err(IngestError::TrailingBytes {
            offset: walker.pos,
            extra,
        });
    }
    Ok(())
}

struct Walker<'a> {
    bytes: &'a [u8],
    /// Offset from the start of the message (encapsulation header included).
    pos: usize,
}

impl Walker<'_> {
    /// Skips padding: CDR alignment counts from the end of the encapsulation header.
    fn align(&mut self, n: usize) {
        let rel = self.pos - ENCAPSULATION_LEN;
        self.pos = ENCAPSULATION_LEN + rel.next_multiple_of(n);
    }

    fn take(&mut self, n: usize) -> Result<&[u8]> {
        let slice = self
            .pos
            .checked_add(n)
            .and_then(|end| self.bytes.get(self.pos..end))
            .ok_or(IngestError::Truncated {
                offset: self.pos,
                needed: n,
                len: self.bytes.len(),
            })?;
        self.pos += n;
        Ok(slice)
    }

    fn u32(&mut self) -> Result<u32> {
        self.align(4);
        let b = self.take(4)?;
        Ok(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    }

    fn walk(&mut self, fields: &[Field]) -> Result<()> {
        for field in fields {
            match *field {
                Field::Time => {
                    self.align(4);
                    self.take(8)?;
                }
                Str => {
                    self.align(4);
                    let offset = self.pos;
                    let length = self.u32()?;
                    let len = usize::try_from(length).unwrap_or(usize::MAX);
                    let string = self.take(len)?;
                    if string.last() != Some(&0) {
                        return Err(IngestError::UnterminatedString { offset, length });
                    }
                }
                F64s(n) => {
                    self.align(8);
                    self.take(8 * n)?;
                }
                Seq(element) => {
                    self.align(4);
                    let offset = self.pos;
                    let count = self.u32()?;
                    let min_element_len = min_len(element).max(1);
                    let remaining = self.bytes.len().saturating_sub(self.pos);
                    let count_usize = usize::try_from(count).unwrap_or(usize::MAX);
                    if count_usize.saturating_mul(min_element_len) > remaining {
                        return Err(IngestError::SequenceTooLong {
                            offset,
                            count,
                            min_element_len,
                            remaining,
                        });
                    }
                    for _ in 0..count {
                        self.walk(element)?;
                    }
                }
            }
        }
        Ok(())
    }
}

/// Smallest encoded size of `fields`, padding not counted.
fn min_len(fields: &[Field]) -> usize {
    fields
        .iter()
        .map(|f| match f {
            Field::Time => 8,
            Str => 5,
            F64s(n) => 8 * n,
            Seq(_) => 4,
        })
        .sum()
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    #![allow(clippy::float_cmp)] // exact values written and read back bit for bit
    use super::*;
    use crate::ros2::Point;

    fn header(sec: i32, nanosec: u32, frame_id: &str) -> Header {
        Header {
            stamp: Time { sec, nanosec },
            frame_id: frame_id.to_owned(),
        }
    }

    fn pose(x: f64, y: f64, z: f64, q: [f64; 4]) -> Pose {
        Pose {
            position: Point { x, y, z },
            orientation: Quaternion {
                x: q[0],
                y: q[1],
                z: q[2],
                w: q[3],
            },
        }
    }

    fn transform(child: &str, sec: i32, t: [f64; 3], q: [f64; 4]) -> TransformStamped {
        TransformStamped {
            header: header(sec, 250_000_000, "world"),
            child_frame_id: child.to_owned(),
            transform: Transform {
                translation: Vector3 {
                    x: t[0],
                    y: t[1],
                    z: t[2],
                },
                rotation: Quaternion {
                    x: q[0],
                    y: q[1],
                    z: q[2],
                    w: q[3],
                },
            },
        }
    }

    fn assert_pose(p: &DecodedPose, position: [f64; 3], xyzw: [f64; 4]) {
        assert_eq!([p.position_m.x, p.position_m.y, p.position_m.z], position);
        let q = p.orientation;
        assert_eq!([q.i, q.j, q.k, q.w], xyzw);
    }

    #[test]
    fn transform_stamped_bytes_and_decode() -> Result<()> {
        let msg = transform("cf1", 3, [1.0, -2.0, 0.5], [0.0, 0.0, 0.6, 0.8]);
        let bytes = encode_cdr(&msg, TRANSFORM_STAMPED_SCHEMA_NAME)?;
        // encapsulation 4 | stamp 8 | "world\0" len 4 + 6, pad 2 | "cf1\0" len 4 + 4 |
        // data offset 28 → pad to 32 | 7 f64 = 56: total 4 + 32 + 56.
        assert_eq!(bytes.len(), 92);
        assert_eq!(bytes[24..28], [4, 0, 0, 0]);
        assert_eq!(&bytes[28..32], b"cf1\0");
        let poses = decode_transform_stamped(&bytes)?;
        assert_eq!(poses.len(), 1);
        assert_eq!(poses[0].name.as_deref(), Some("cf1"));
        assert_eq!(poses[0].frame_id, "world");
        assert_eq!(poses[0].stamp, Some(Nanos(3_250_000_000)));
        assert_pose(&poses[0], [1.0, -2.0, 0.5], [0.0, 0.0, 0.6, 0.8]);
        Ok(())
    }

    #[test]
    fn tf_message_gives_one_pose_per_transform() -> Result<()> {
        let msg = TfMessage {
            transforms: vec![
                transform("uav1", 1, [1.0, 2.0, 3.0], [0.0, 0.0, 0.0, 1.0]),
                transform("uav22", 2, [4.0, 5.0, 6.0], [1.0, 0.0, 0.0, 0.0]),
                transform("", 3, [7.0, 8.0, 9.0], [0.0, 1.0, 0.0, 0.0]),
            ],
        };
        let bytes = encode_cdr(&msg, TF_MESSAGE_SCHEMA_NAME)?;
        assert_eq!(bytes[4..8], [3, 0, 0, 0], "sequence length");
        let poses = decode_tf_message(&bytes)?;
        let names: Vec<Option<&str>> = poses.iter().map(|p| p.name.as_deref()).collect();
        assert_eq!(names, [Some("uav1"), Some("uav22"), None]);
        assert_pose(&poses[1], [4.0, 5.0, 6.0], [1.0, 0.0, 0.0, 0.0]);
        assert_eq!(poses[2].stamp, Some(Nanos(3_250_000_000)));

        let empty = encode_cdr(&TfMessage::default(), TF_MESSAGE_SCHEMA_NAME)?;
        assert!(decode_tf_message(&empty)?.is_empty());
        Ok(())
    }

    #[test]
    fn odometry_parses_past_covariances_and_twist() -> Result<()> {
        let mut msg = Odometry {
            header: header(5, 1, "odom"),
            child_frame_id: "base_link".to_owned(),
            ..Default::default()
        };
        msg.pose.pose = pose(1.5, 2.5, 3.5, [0.5, 0.5, 0.5, 0.5]);
        msg.pose.covariance.0[35] = 9.0;
        msg.twist.twist.linear.x = 7.0;
        msg.twist.covariance.0[0] = 11.0;
        let bytes = encode_cdr(&msg, ODOMETRY_SCHEMA_NAME)?;
        // "odom\0" ends at data offset 17, "base_link\0" (len at 20) ends at 34, f64s from 40.
        assert_eq!(bytes.len(), 4 + 40 + 8 * 85);
        let poses = decode_odometry(&bytes)?;
        assert_eq!(poses[0].name.as_deref(), Some("base_link"));
        assert_eq!(poses[0].frame_id, "odom");
        assert_eq!(poses[0].stamp, Some(Nanos(5_000_000_001)));
        assert_pose(&poses[0], [1.5, 2.5, 3.5], [0.5, 0.5, 0.5, 0.5]);
        // The twist and covariances decode to what was written: the walk is aligned.
        let back: Odometry = decode_cdr(&bytes, ODOMETRY, ODOMETRY_SCHEMA_NAME)?;
        assert_eq!(back, msg);
        Ok(())
    }

    #[test]
    fn pose_with_covariance_stamped_parses_past_the_covariance() -> Result<()> {
        let mut msg = PoseWithCovarianceStamped {
            header: header(7, 3, "world"),
            ..Default::default()
        };
        msg.pose.pose = pose(0.5, -1.5, 2.0, [0.0, 0.6, 0.0, 0.8]);
        msg.pose.covariance.0[35] = 4.0;
        let bytes = encode_cdr(&msg, POSE_WITH_COVARIANCE_STAMPED_SCHEMA_NAME)?;
        // "world\0" ends at data offset 18, f64s from 24: pose (7) + covariance (36).
        assert_eq!(bytes.len(), 4 + 24 + 8 * 43);
        let poses = decode_pose_with_covariance_stamped(&bytes)?;
        assert_eq!(poses[0].name, None);
        assert_eq!(poses[0].frame_id, "world");
        assert_eq!(poses[0].stamp, Some(Nanos(7_000_000_003)));
        assert_pose(&poses[0], [0.5, -1.5, 2.0], [0.0, 0.6, 0.0, 0.8]);
        // Without the covariance the message is too short.
        assert!(decode_pose_with_covariance_stamped(&bytes[..bytes.len() - 8]).is_err());
        Ok(())
    }

    #[test]
    fn named_pose_array_in_both_layouts() -> Result<()> {
        let msg = NamedPoseArray {
            header: header(10, 0, "world"),
            poses: vec![
                NamedPose {
                    name: "cf231".to_owned(),
                    pose: pose(0.1, 0.2, 0.3, [0.0, 0.0, 0.0, 1.0]),
                },
                NamedPose {
                    name: "cf5".to_owned(),
                    pose: pose(-1.0, -2.0, 1.0, [0.0, 0.0, 1.0, 0.0]),
                },
            ],
        };
        let bytes = encode_cdr(&msg, NAMED_POSE_ARRAY_SCHEMA_NAME)?;
        let poses = decode_named_pose_array(&bytes, NamedPoseLayout::Pose)?;
        assert_eq!(poses.len(), 2);
        assert_eq!(poses[0].name.as_deref(), Some("cf231"));
        assert_eq!(poses[1].name.as_deref(), Some("cf5"));
        assert_pose(&poses[1], [-1.0, -2.0, 1.0], [0.0, 0.0, 1.0, 0.0]);
        assert!(poses.iter().all(|p| p.stamp == Some(Nanos(10_000_000_000))));
        // The wrong layout is an error, not garbage poses.
        assert!(decode_named_pose_array(&bytes, NamedPoseLayout::PoseAndVelocity).is_err());

        let v2 = NamedPoseArrayWithVelocity {
            header: msg.header.clone(),
            poses: msg
                .poses
                .iter()
                .map(|p| NamedPoseWithVelocity {
                    name: p.name.clone(),
                    pose: p.pose,
                    velocity: Twist {
                        linear: Vector3 {
                            x: 3.0,
                            y: 0.0,
                            z: 0.0,
                        },
                        ..Default::default()
                    },
                })
                .collect(),
        };
        let bytes = encode_cdr(&v2, NAMED_POSE_ARRAY_SCHEMA_NAME)?;
        let poses_v2 = decode_named_pose_array(&bytes, NamedPoseLayout::PoseAndVelocity)?;
        assert_eq!(poses_v2, poses);
        assert!(decode_named_pose_array(&bytes, NamedPoseLayout::Pose).is_err());
        Ok(())
    }

    #[test]
    fn named_pose_layout_from_schema_text() -> Result<()> {
        let sep = "=".repeat(80);
        let v1 = format!(
            "std_msgs/Header header\nNamedPose[] poses\n{sep}\nMSG: std_msgs/Header\n\
             builtin_interfaces/Time stamp\nstring frame_id\n{sep}\n\
             MSG: motion_capture_tracking_interfaces/NamedPose\n# a comment\nstring name\n\
             geometry_msgs/Pose pose  # trailing comment\n{sep}\nMSG: geometry_msgs/Pose\n\
             Point position\nQuaternion orientation\n"
        );
        assert_eq!(named_pose_layout(&v1)?, NamedPoseLayout::Pose);
        let v2 = v1.replace(
            "geometry_msgs/Pose pose  # trailing comment\n",
            "geometry_msgs/Pose pose\ngeometry_msgs/Twist velocity\n",
        );
        assert_eq!(named_pose_layout(&v2)?, NamedPoseLayout::PoseAndVelocity);
        assert_eq!(named_pose_layout("")?, NamedPoseLayout::Pose);
        let odd = v1.replace("string name\n", "int32 id\nstring name\n");
        assert!(matches!(
            named_pose_layout(&odd),
            Err(IngestError::UnsupportedLayout { .. })
        ));
        Ok(())
    }

    #[test]
    fn pre_validation_rejects_lies_before_cdr_allocates() -> Result<()> {
        let msg = TfMessage {
            transforms: vec![transform("uav1", 1, [1.0, 2.0, 3.0], [0.0, 0.0, 0.0, 1.0])],
        };
        let good = encode_cdr(&msg, TF_MESSAGE_SCHEMA_NAME)?;

        let mut huge_count = good.clone();
        huge_count[4..8].copy_from_slice(&u32::MAX.to_le_bytes());
        assert!(matches!(
            decode_tf_message(&huge_count),
            Err(IngestError::SequenceTooLong { offset: 4, .. })
        ));

        // The frame id's length field of the first transform sits after count (4) and stamp (8).
        let mut huge_string = good.clone();
        huge_string[16..20].copy_from_slice(&0x7FFF_FFFFu32.to_le_bytes());
        assert!(matches!(
            decode_tf_message(&huge_string),
            Err(IngestError::Truncated { offset: 20, .. })
        ));

        let mut no_nul = good.clone();
        no_nul[25] = b'!'; // the NUL of "world\0" (bytes 20..26)
        assert!(matches!(
            decode_tf_message(&no_nul),
            Err(IngestError::UnterminatedString {
                offset: 16,
                length: 6
            })
        ));

        let mut trailing = good.clone();
        trailing.extend_from_slice(&[0; 16]);
        assert!(matches!(
            decode_tf_message(&trailing),
            Err(IngestError::TrailingBytes { extra: 16, .. })
        ));
        let mut padded = good.clone();
        padded.extend_from_slice(&[0; 3]);
        assert_eq!(decode_tf_message(&padded)?.len(), 1);

        let mut big_endian = good;
        big_endian[1] = 0;
        assert!(matches!(
            decode_tf_message(&big_endian),
            Err(IngestError::UnsupportedEncapsulation { .. })
        ));
        Ok(())
    }

    #[test]
    fn every_prefix_of_every_message_is_an_error() -> Result<()> {
        type Decoder = fn(&[u8]) -> Result<Vec<DecodedPose>>;
        let odom = Odometry {
            child_frame_id: "b".to_owned(),
            ..Default::default()
        };
        let cases: Vec<(Vec<u8>, Decoder)> = vec![
            (
                encode_cdr(
                    &transform("a", 1, [0.0; 3], [0.0, 0.0, 0.0, 1.0]),
                    TRANSFORM_STAMPED_SCHEMA_NAME,
                )?,
                decode_transform_stamped,
            ),
            (
                encode_cdr(
                    &TfMessage {
                        transforms: vec![transform("a", 1, [0.0; 3], [0.0, 0.0, 0.0, 1.0]); 2],
                    },
                    TF_MESSAGE_SCHEMA_NAME,
                )?,
                decode_tf_message,
            ),
            (encode_cdr(&odom, ODOMETRY_SCHEMA_NAME)?, decode_odometry),
        ];
        for (bytes, decode) in cases {
            assert!(decode(&bytes).is_ok());
            for len in 0..bytes.len() {
                assert!(
                    decode(&bytes[..len]).is_err(),
                    "prefix of {len} bytes decoded"
                );
            }
        }
        Ok(())
    }

    #[test]
    fn pseudo_random_bytes_never_panic() {
        let mut state: u64 = 0x2545_F491_4F6C_DD1D;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        };
        for _ in 0..3000 {
            let len = (next() % 200) as usize;
            let mut bytes: Vec<u8> = (0..len).map(|_| next() as u8).collect();
            if bytes.len() >= 8 {
                bytes[..4].copy_from_slice(&[0x00, 0x01, 0x00, 0x00]);
                if next() % 2 == 0 {
                    bytes[4..8].copy_from_slice(&((next() % 4) as u32).to_le_bytes());
                }
            }
            let _ = decode_transform_stamped(&bytes);
            let _ = decode_tf_message(&bytes);
            let _ = decode_odometry(&bytes);
            let _ = decode_named_pose_array(&bytes, NamedPoseLayout::Pose);
            let _ = decode_named_pose_array(&bytes, NamedPoseLayout::PoseAndVelocity);
        }
    }

    #[test]
    fn zero_and_negative_stamps_are_absent() {
        assert_eq!(header_stamp(Time { sec: 0, nanosec: 0 }), None);
        assert_eq!(
            header_stamp(Time {
                sec: -1,
                nanosec: 0
            }),
            None
        );
        assert_eq!(header_stamp(Time { sec: 0, nanosec: 1 }), Some(Nanos(1)));
    }
}
