//! Sans-IO decoders of a recorded formation reference r(t) (the twin's `reference.kind =
//! "channel"`).
//!
//! | schema | encodings | r(t) |
//! |---|---|---|
//! | `geometry_msgs/msg/PointStamped` | `ros2msg` / `cdr` | `point` (x, y; z ignored), m |
//! | `geometry_msgs/msg/PoseStamped` | `ros2msg` / `cdr` | `pose.position` (x, y; z and orientation ignored), m |

use nalgebra::Point3;

use super::cdr_layout::{VECTOR3_STAMPED, decode_cdr};
use super::ros2_msgs::{PointStamped, header_stamp};
use crate::error::Result;
use crate::ros2::{CDR_MESSAGE_ENCODING, POSE_STAMPED_SCHEMA_NAME, ROS2MSG_SCHEMA_ENCODING};
use crate::time::Nanos;

/// The reference topic `quadtwin sim --record-reference` writes and the twin's config names
/// in its examples.
pub const DEFAULT_REFERENCE_TOPIC: &str = "/formation/reference";

/// ROS type name of `geometry_msgs/PointStamped`.
pub const POINT_STAMPED_SCHEMA_NAME: &str = "geometry_msgs/msg/PointStamped";

/// Complete `ros2msg` text of `geometry_msgs/msg/PointStamped`.
pub const POINT_STAMPED_ROS2MSG: &str = "\
# This represents a Point with reference coordinate frame and timestamp

std_msgs/Header header
Point point
================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
================================================================================
MSG: geometry_msgs/Point
float64 x
float64 y
float64 z
";

/// One sample of r(t) as the message holds it (may be NaN).
#[derive(Debug, Clone, PartialEq)]
pub struct DecodedReference {
    /// Header stamp; `None` when unset.
    pub stamp: Option<Nanos>,
    /// Header frame id.
    pub frame_id: String,
    /// The point, m.
    pub position_m: Point3<f64>,
}

/// A reference schema this crate decodes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ReferenceSchema {
    /// `geometry_msgs/msg/PointStamped`, CDR.
    PointStamped,
    /// `geometry_msgs/msg/PoseStamped` (its position), CDR.
    PoseStamped,
}

impl ReferenceSchema {
    /// Identifies a reference schema: `Err(why)` for any other schema or encoding.
    pub fn identify(
        schema_name: &str,
        schema_encoding: &str,
        message_encoding: &str,
    ) -> std::result::Result<Self, String> {
        let kind = match schema_name.replacen("/msg/", "/", 1).as_str() {
            "geometry_msgs/PointStamped" => Self::PointStamped,
            "geometry_msgs/PoseStamped" => Self::PoseStamped,
            _ => {
                return Err(format!(
                    "{schema_name:?} is not a reference schema (PointStamped, PoseStamped)"
                ));
            }
        };
        if schema_encoding != ROS2MSG_SCHEMA_ENCODING || message_encoding != CDR_MESSAGE_ENCODING {
            return Err(format!(
                "{schema_name}: schema encoding {schema_encoding:?}, message encoding \
                 {message_encoding:?}; only {ROS2MSG_SCHEMA_ENCODING:?}/{CDR_MESSAGE_ENCODING:?} is decoded"
            ));
        }
        Ok(kind)
    }

    /// The schema name, as in MCAP files.
    pub fn schema_name(self) -> &'static str {
        match self {
            Self::PointStamped => POINT_STAMPED_SCHEMA_NAME,
            Self::PoseStamped => POSE_STAMPED_SCHEMA_NAME,
        }
    }

    /// Decodes one message. Malformed bytes are an `Err`, never a panic.
    pub fn decode(self, bytes: &[u8]) -> Result<DecodedReference> {
        match self {
            Self::PointStamped => decode_point_stamped(bytes),
            Self::PoseStamped => {
                let msg = crate::ros2::decode_pose_stamped(bytes)?;
                let p = msg.pose.position;
                Ok(DecodedReference {
                    stamp: header_stamp(msg.header.stamp),
                    frame_id: msg.header.frame_id,
                    position_m: Point3::new(p.x, p.y, p.z),
                })
            }
        }
    }
}

/// Decodes `geometry_msgs/msg/PointStamped`.
pub fn decode_point_stamped(bytes: &[u8]) -> Result<DecodedReference> {
    let msg: PointStamped = decode_cdr(bytes, VECTOR3_STAMPED, POINT_STAMPED_SCHEMA_NAME)?;
    Ok(DecodedReference {
        stamp: header_stamp(msg.header.stamp),
        frame_id: msg.header.frame_id,
        position_m: msg.point.into(),
    })
}
