//! Sans-IO decoders of onboard attitude messages: what a drone's firmware believes its
//! attitude is (the estimate) and the attitude it commands (the set-point), as a lab records
//! them next to the mocap poses.
//!
//! | schema | encodings | attitude |
//! |---|---|---|
//! | `geometry_msgs/msg/QuaternionStamped` | `ros2msg` / `cdr` | `quaternion` (world from body) |
//! | `geometry_msgs/msg/Vector3Stamped` | `ros2msg` / `cdr` | `vector` = (roll φ, pitch θ, yaw ψ), rad, ZYX |
//! | `sensor_msgs/msg/Imu` | `ros2msg` / `cdr` | `orientation` (world from body; rates, accelerations and covariances ignored) |
//!
//! Values come out raw ([`DecodedAttitude`]); the reader checks them (NaN, quaternion norm).

use nalgebra::{Quaternion, Vector3};

use super::cdr_layout::{IMU, QUATERNION_STAMPED, VECTOR3_STAMPED, decode_cdr};
use super::ros2_msgs::{Imu, QuaternionStamped, Vector3Stamped, header_stamp};
use crate::error::Result;
use crate::ros2::{CDR_MESSAGE_ENCODING, ROS2MSG_SCHEMA_ENCODING};
use crate::ros2::{Header, Quaternion as RosQuaternion};
use crate::time::Nanos;

/// ROS type name of `geometry_msgs/QuaternionStamped`.
pub const QUATERNION_STAMPED_SCHEMA_NAME: &str = "geometry_msgs/msg/QuaternionStamped";
/// ROS type name of `geometry_msgs/Vector3Stamped`.
pub const VECTOR3_STAMPED_SCHEMA_NAME: &str = "geometry_msgs/msg/Vector3Stamped";
/// ROS type name of `sensor_msgs/Imu`.
pub const IMU_SCHEMA_NAME: &str = "sensor_msgs/msg/Imu";

const HEADER_AND_TIME_ROS2MSG: &str = "\
================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
";

/// The `ros2msg` main definition of `geometry_msgs/msg/QuaternionStamped` (dependencies follow
/// in [`quaternion_stamped_ros2msg`]).
const QUATERNION_STAMPED_MAIN: &str = "\
# This represents an orientation with reference coordinate frame and timestamp.

std_msgs/Header header
Quaternion quaternion
";

const QUATERNION_ROS2MSG: &str = "\
================================================================================
MSG: geometry_msgs/Quaternion
float64 x 0
float64 y 0
float64 z 0
float64 w 1
";

const VECTOR3_STAMPED_MAIN: &str = "\
# This represents a Vector3 with reference coordinate frame and timestamp

std_msgs/Header header
Vector3 vector
";

const VECTOR3_ROS2MSG: &str = "\
================================================================================
MSG: geometry_msgs/Vector3
float64 x
float64 y
float64 z
";

/// Complete `ros2msg` text of `geometry_msgs/msg/QuaternionStamped`, as bag recorders write it.
pub fn quaternion_stamped_ros2msg() -> String {
    [
        QUATERNION_STAMPED_MAIN,
        HEADER_AND_TIME_ROS2MSG,
        QUATERNION_ROS2MSG,
    ]
    .concat()
}

/// Complete `ros2msg` text of `geometry_msgs/msg/Vector3Stamped`.
pub fn vector3_stamped_ros2msg() -> String {
    [
        VECTOR3_STAMPED_MAIN,
        HEADER_AND_TIME_ROS2MSG,
        VECTOR3_ROS2MSG,
    ]
    .concat()
}

/// An attitude as the message holds it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum AttitudeValue {
    /// world_from_body, as written: not necessarily of unit norm, may be NaN.
    Quaternion(Quaternion<f64>),
    /// (roll φ, pitch θ, yaw ψ), rad, world_from_body = Rz(ψ)·Ry(θ)·Rx(φ); may be NaN.
    RollPitchYaw(Vector3<f64>),
}

/// One attitude sample as a message carries it.
#[derive(Debug, Clone, PartialEq)]
pub struct DecodedAttitude {
    /// Header stamp; `None` when unset (0) or invalid.
    pub stamp: Option<Nanos>,
    /// Header frame id.
    pub frame_id: String,
    /// The attitude.
    pub value: AttitudeValue,
}

/// An onboard attitude schema this crate decodes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AttitudeSchema {
    /// `geometry_msgs/msg/QuaternionStamped`, CDR.
    QuaternionStamped,
    /// `geometry_msgs/msg/Vector3Stamped` holding roll, pitch, yaw in rad, CDR.
    Vector3Stamped,
    /// `sensor_msgs/msg/Imu` (its orientation), CDR.
    Imu,
}

impl AttitudeSchema {
    /// Identifies an attitude schema: `None` if the name is none of them, `Some(Err(why))` if it
    /// is one in an encoding this crate does not decode.
    pub fn identify(
        schema_name: &str,
        schema_encoding: &str,
        message_encoding: &str,
    ) -> Option<std::result::Result<Self, String>> {
        let kind = match schema_name.replacen("/msg/", "/", 1).as_str() {
            "geometry_msgs/QuaternionStamped" => Self::QuaternionStamped,
            "geometry_msgs/Vector3Stamped" => Self::Vector3Stamped,
            "sensor_msgs/Imu" => Self::Imu,
            _ => return None,
        };
        if schema_encoding != ROS2MSG_SCHEMA_ENCODING || message_encoding != CDR_MESSAGE_ENCODING {
            return Some(Err(format!(
                "{schema_name}: schema encoding {schema_encoding:?}, message encoding \
                 {message_encoding:?}; only {ROS2MSG_SCHEMA_ENCODING:?}/{CDR_MESSAGE_ENCODING:?} is decoded"
            )));
        }
        Some(Ok(kind))
    }

    /// The schema name, as in MCAP files.
    pub fn schema_name(self) -> &'static str {
        match self {
            Self::QuaternionStamped => QUATERNION_STAMPED_SCHEMA_NAME,
            Self::Vector3Stamped => VECTOR3_STAMPED_SCHEMA_NAME,
            Self::Imu => IMU_SCHEMA_NAME,
        }
    }

    /// Decodes one message. Malformed bytes are an `Err`, never a panic.
    pub fn decode(self, bytes: &[u8]) -> Result<DecodedAttitude> {
        match self {
            Self::QuaternionStamped => decode_quaternion_stamped(bytes),
            Self::Vector3Stamped => decode_vector3_stamped(bytes),
            Self::Imu => decode_imu(bytes),
        }
    }
}

/// Decodes `geometry_msgs/msg/QuaternionStamped`.
pub fn decode_quaternion_stamped(bytes: &[u8]) -> Result<DecodedAttitude> {
    let msg: QuaternionStamped =
        decode_cdr(bytes, QUATERNION_STAMPED, QUATERNION_STAMPED_SCHEMA_NAME)?;
    Ok(attitude_in_header(
        &msg.header,
        AttitudeValue::Quaternion(to_quaternion(msg.quaternion)),
    ))
}

/// Decodes `geometry_msgs/msg/Vector3Stamped` as (roll, pitch, yaw) in radians.
pub fn decode_vector3_stamped(bytes: &[u8]) -> Result<DecodedAttitude> {
    let msg: Vector3Stamped = decode_cdr(bytes, VECTOR3_STAMPED, VECTOR3_STAMPED_SCHEMA_NAME)?;
    let v = msg.vector;
    Ok(attitude_in_header(
        &msg.header,
        AttitudeValue::RollPitchYaw(nalgebra::Vector3::new(v.x, v.y, v.z)),
    ))
}

/// Decodes `sensor_msgs/msg/Imu`: its `orientation` (the rest is parsed past).
pub fn decode_imu(bytes: &[u8]) -> Result<DecodedAttitude> {
    let msg: Imu = decode_cdr(bytes, IMU, IMU_SCHEMA_NAME)?;
    Ok(attitude_in_header(
        &msg.header,
        AttitudeValue::Quaternion(to_quaternion(msg.orientation)),
    ))
}

fn to_quaternion(q: RosQuaternion) -> Quaternion<f64> {
    Quaternion::new(q.w, q.x, q.y, q.z)
}

fn attitude_in_header(header: &Header, value: AttitudeValue) -> DecodedAttitude {
    DecodedAttitude {
        stamp: header_stamp(header.stamp),
        frame_id: header.frame_id.clone(),
        value,
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use crate::decode::ros2_msgs::{Vector3 as RosVector3, encode_cdr};
    use crate::ros2::Time;

    fn header() -> Header {
        Header {
            stamp: Time {
                sec: 3,
                nanosec: 500,
            },
            frame_id: "world".to_owned(),
        }
    }

    #[test]
    fn identify_by_name_and_encoding() {
        assert_eq!(
            AttitudeSchema::identify("geometry_msgs/msg/QuaternionStamped", "ros2msg", "cdr"),
            Some(Ok(AttitudeSchema::QuaternionStamped))
        );
        assert_eq!(
            AttitudeSchema::identify("sensor_msgs/Imu", "ros2msg", "cdr"),
            Some(Ok(AttitudeSchema::Imu))
        );
        assert!(matches!(
            AttitudeSchema::identify("geometry_msgs/msg/Vector3Stamped", "ros1msg", "ros1"),
            Some(Err(_))
        ));
        assert_eq!(
            AttitudeSchema::identify("geometry_msgs/msg/PoseStamped", "ros2msg", "cdr"),
            None
        );
    }

    #[test]
    fn each_schema_decodes_and_truncation_is_an_error() {
        let q = RosQuaternion {
            x: 0.1,
            y: 0.2,
            z: 0.3,
            w: 0.9,
        };
        let quat = encode_cdr(
            &QuaternionStamped {
                header: header(),
                quaternion: q,
            },
            QUATERNION_STAMPED_SCHEMA_NAME,
        )
        .unwrap();
        let decoded = AttitudeSchema::QuaternionStamped.decode(&quat).unwrap();
        assert_eq!(decoded.stamp, Some(Nanos(3_000_000_500)));
        assert_eq!(
            decoded.value,
            AttitudeValue::Quaternion(Quaternion::new(0.9, 0.1, 0.2, 0.3))
        );
        for cut in [0, 3, 10, quat.len() - 8] {
            assert!(
                AttitudeSchema::QuaternionStamped
                    .decode(&quat[..cut])
                    .is_err()
            );
        }

        let rpy = encode_cdr(
            &Vector3Stamped {
                header: header(),
                vector: RosVector3 {
                    x: 0.01,
                    y: -0.2,
                    z: 1.0,
                },
            },
            VECTOR3_STAMPED_SCHEMA_NAME,
        )
        .unwrap();
        assert_eq!(
            AttitudeSchema::Vector3Stamped.decode(&rpy).unwrap().value,
            AttitudeValue::RollPitchYaw(Vector3::new(0.01, -0.2, 1.0))
        );

        let imu = encode_cdr(
            &Imu {
                header: header(),
                orientation: q,
                ..Imu::default()
            },
            IMU_SCHEMA_NAME,
        )
        .unwrap();
        assert_eq!(
            AttitudeSchema::Imu.decode(&imu).unwrap().value,
            AttitudeValue::Quaternion(Quaternion::new(0.9, 0.1, 0.2, 0.3))
        );
        assert!(AttitudeSchema::Imu.decode(&quat).is_err(), "too short");
    }
}
