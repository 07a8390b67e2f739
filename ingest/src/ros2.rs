//! ROS 2 message types used in recordings, their CDR encoding and `ros2msg` schema text.
//!
//! ROS 2 serializes messages as CDR little-endian behind the 4-byte encapsulation header
//! `00 01 00 00`; field alignment counts from the end of that header.

use nalgebra::{Point3, UnitQuaternion};
use serde::{Deserialize, Serialize};

use crate::error::{IngestError, Result};

/// ROS type name of [`PoseStamped`], as written in MCAP schema records.
pub const POSE_STAMPED_SCHEMA_NAME: &str = "geometry_msgs/msg/PoseStamped";

/// Schema encoding of [`POSE_STAMPED_ROS2MSG`].
pub const ROS2MSG_SCHEMA_ENCODING: &str = "ros2msg";

/// Message encoding of CDR-serialized ROS 2 messages.
pub const CDR_MESSAGE_ENCODING: &str = "cdr";

/// Complete `ros2msg` definition of `geometry_msgs/msg/PoseStamped`, as ROS 2 bag recorders
/// write it: the main definition, then each dependency after a line of 80 `=` and `MSG: <type>`.
pub const POSE_STAMPED_ROS2MSG: &str = "\
# A Pose with reference coordinate frame and timestamp

std_msgs/Header header
Pose pose
================================================================================
MSG: std_msgs/Header
# Standard metadata for higher-level stamped data types.
# This is generally used to communicate timestamped data
# in a particular coordinate frame.

# Two-integer timestamp that is expressed as seconds and nanoseconds.
builtin_interfaces/Time stamp

# Transform frame with which this data is associated.
string frame_id
================================================================================
MSG: builtin_interfaces/Time
# This message communicates ROS Time defined here:
# https://design.ros2.org/articles/clock_and_time.html

# The seconds component, valid over all int32 values.
int32 sec

# The nanoseconds component, valid in the range [0, 1e9), to be added to the seconds component.
# e.g.
# The time -1.7 seconds is represented as {sec: -2, nanosec: 3e8}
# The time 1.7 seconds is represented as {sec: 1, nanosec: 7e8}
uint32 nanosec
================================================================================
MSG: geometry_msgs/Pose
# A representation of pose in free space, composed of position and orientation.

Point position
Quaternion orientation
================================================================================
MSG: geometry_msgs/Point
# This contains the position of a point in free space
float64 x
float64 y
float64 z
================================================================================
MSG: geometry_msgs/Quaternion
# This represents an orientation in free space in quaternion form.

float64 x 0
float64 y 0
float64 z 0
float64 w 1
";

/// `builtin_interfaces/Time`: seconds and nanoseconds.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Time {
    /// Whole seconds.
    pub sec: i32,
    /// Nanoseconds within the second, in `[0, 1e9)`.
    pub nanosec: u32,
}

/// `std_msgs/Header`: when and in which frame.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Header {
    /// Time the data refers to.
    pub stamp: Time,
    /// Coordinate frame of the data.
    pub frame_id: String,
}

/// `geometry_msgs/Point`, in metres.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Point {
    /// x coordinate.
    pub x: f64,
    /// y coordinate.
    pub y: f64,
    /// z coordinate.
    pub z: f64,
}

/// `geometry_msgs/Quaternion`, stored x, y, z, w (not necessarily normalised on the wire).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    /// i component.
    pub x: f64,
    /// j component.
    pub y: f64,
    /// k component.
    pub z: f64,
    /// Real component.
    pub w: f64,
}

impl Default for Quaternion {
    /// The identity, as in the ROS definition's defaults.
    fn default() -> Self {
        Self {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 1.0,
        }
    }
}

/// `geometry_msgs/Pose`: position and orientation of a body in its header's frame, as the
/// wire carries them (the measured pose the reader makes of it is
/// [`quadtwin_model::MeasuredPose`]).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    /// Body origin in the frame.
    pub position: Point,
    /// Rotation from body to frame.
    pub orientation: Quaternion,
}

/// `geometry_msgs/PoseStamped`: a pose with its time and frame.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct PoseStamped {
    /// Time and frame.
    pub header: Header,
    /// The pose.
    pub pose: Pose,
}

impl From<Point3<f64>> for Point {
    fn from(p: Point3<f64>) -> Self {
        Self {
            x: p.x,
            y: p.y,
            z: p.z,
        }
    }
}

impl From<Point> for Point3<f64> {
    fn from(p: Point) -> Self {
        Point3::new(p.x, p.y, p.z)
    }
}

impl From<UnitQuaternion<f64>> for Quaternion {
    fn from(q: UnitQuaternion<f64>) -> Self {
        Self {
            x: q.i,
            y: q.j,
            z: q.k,
            w: q.w,
        }
    }
}

impl Quaternion {
    /// Normalises to a unit quaternion; `None` if the norm is (nearly) zero or not finite.
    pub fn to_unit(&self) -> Option<UnitQuaternion<f64>> {
        let q = nalgebra::Quaternion::new(self.w, self.x, self.y, self.z);
        let unit = UnitQuaternion::try_new(q, 1e-9)?;
        unit.coords.iter().all(|c| c.is_finite()).then_some(unit)
    }
}

/// Encodes a `PoseStamped` as ROS 2 CDR (little-endian, with encapsulation header).
pub fn encode_pose_stamped(msg: &PoseStamped) -> Result<Vec<u8>> {
    if let Some(index) = msg.header.frame_id.bytes().position(|b| b == 0) {
        return Err(IngestError::NulInString {
            field: "header.frame_id",
            index,
        });
    }
    cdr::serialize::<_, _, cdr::CdrLe>(msg, cdr::Infinite).map_err(|source| IngestError::Cdr {
        message_type: POSE_STAMPED_SCHEMA_NAME,
        source,
    })
}

/// Decodes a ROS 2 CDR `PoseStamped`. Truncated or malformed bytes give an error, never a panic.
pub fn decode_pose_stamped(bytes: &[u8]) -> Result<PoseStamped> {
    check_pose_stamped_layout(bytes)?;
    cdr::deserialize(bytes).map_err(|source| IngestError::Cdr {
        message_type: POSE_STAMPED_SCHEMA_NAME,
        source,
    })
}

/// Offsets in a CDR `PoseStamped`, from the start of the message (header included).
const ENCAPSULATION_LEN: usize = 4;
const FRAME_ID_LEN_OFFSET: usize = ENCAPSULATION_LEN + 8; // after stamp.sec, stamp.nanosec
const FRAME_ID_OFFSET: usize = FRAME_ID_LEN_OFFSET + 4;
const POSE_LEN: usize = 7 * 8;

/// Checks the header and the frame_id length against the bytes present before the `cdr`
/// crate sees them: it would allocate whatever length a garbage field claims.
fn check_pose_stamped_layout(bytes: &[u8]) -> Result<()> {
    let len = bytes.len();
    let truncated = |offset: usize, needed: usize| IngestError::Truncated {
        offset,
        needed,
        len,
    };

    let encapsulation = bytes
        .get(..ENCAPSULATION_LEN)
        .ok_or(truncated(0, ENCAPSULATION_LEN))?;
    if encapsulation[..2] != [0x00, 0x01] {
        return Err(IngestError::UnsupportedEncapsulation {
            found: [encapsulation[0], encapsulation[1]],
        });
    }

    let length_field = bytes
        .get(FRAME_ID_LEN_OFFSET..FRAME_ID_OFFSET)
        .ok_or(truncated(
            ENCAPSULATION_LEN,
            FRAME_ID_OFFSET - ENCAPSULATION_LEN,
        ))?;
    let string_len = u32::from_le_bytes([
        length_field[0],
        length_field[1],
        length_field[2],
        length_field[3],
    ]);
    // A u32 always fits in usize on the 32- and 64-bit targets we build for; saturate otherwise.
    let string_len_usize = usize::try_from(string_len).unwrap_or(usize::MAX);
    let string = bytes
        .get(FRAME_ID_OFFSET..)
        .and_then(|rest| rest.get(..string_len_usize))
        .ok_or(truncated(FRAME_ID_OFFSET, string_len_usize))?;
    if string.last() != Some(&0) {
        return Err(IngestError::UnterminatedString {
            offset: FRAME_ID_LEN_OFFSET,
            length: string_len,
        });
    }

    // The pose's f64s align to 8 bytes, counted from the end of the encapsulation header.
    let after_string = FRAME_ID_OFFSET + string.len() - ENCAPSULATION_LEN;
    let pose_offset = ENCAPSULATION_LEN + after_string.next_multiple_of(8);
    if len < pose_offset.saturating_add(POSE_LEN) {
        return Err(truncated(pose_offset, POSE_LEN));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pose_stamped(frame_id: &str) -> PoseStamped {
        PoseStamped {
            header: Header {
                stamp: Time {
                    sec: 1,
                    nanosec: 500_000_000,
                },
                frame_id: frame_id.to_owned(),
            },
            pose: Pose {
                position: Point {
                    x: 1.0,
                    y: -2.0,
                    z: 0.5,
                },
                orientation: Quaternion {
                    x: 0.0,
                    y: 0.0,
                    z: 0.6,
                    w: 0.8,
                },
            },
        }
    }

    /// The seven f64s of `pose_stamped()`'s pose, little-endian.
    const POSE_BYTES: [u8; 56] = [
        0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0xF0, 0x3F, // position.x = 1.0
        0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0xC0, // position.y = -2.0
        0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0xE0, 0x3F, // position.z = 0.5
        0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, // orientation.x = 0.0
        0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, // orientation.y = 0.0
        0x33, 0x33, 0x33, 0x33, 0x33, 0x33, 0xE3, 0x3F, // orientation.z = 0.6
        0x9A, 0x99, 0x99, 0x99, 0x99, 0x99, 0xE9, 0x3F, // orientation.w = 0.8
    ];

    #[test]
    fn cdr_bytes_of_pose_stamped_with_padding() -> Result<()> {
        let msg = pose_stamped("world");
        let mut expected = vec![
            0x00, 0x01, 0x00, 0x00, // encapsulation: CDR little-endian, options 0
            0x01, 0x00, 0x00, 0x00, // stamp.sec = 1 (data offset 0)
            0x00, 0x65, 0xCD, 0x1D, // stamp.nanosec = 500_000_000 (offset 4)
            0x06, 0x00, 0x00, 0x00, // frame_id length 6, NUL included (offset 8)
            b'w', b'o', b'r', b'l', b'd', 0x00, // "world\0" (offsets 12..18)
            0x00, 0x00, 0x00, 0x00, 0x00, 0x00, // padding to data offset 24
        ];
        expected.extend_from_slice(&POSE_BYTES);
        let encoded = encode_pose_stamped(&msg)?;
        assert_eq!(encoded, expected);
        assert_eq!(encoded.len(), 84);
        assert_eq!(decode_pose_stamped(&encoded)?, msg);
        Ok(())
    }

    #[test]
    fn cdr_bytes_of_pose_stamped_already_aligned() -> Result<()> {
        let msg = pose_stamped("map");
        let mut expected = vec![
            0x00, 0x01, 0x00, 0x00, // encapsulation
            0x01, 0x00, 0x00, 0x00, // stamp.sec
            0x00, 0x65, 0xCD, 0x1D, // stamp.nanosec
            0x04, 0x00, 0x00, 0x00, // frame_id length 4
            b'm', b'a', b'p', 0x00, // "map\0", ends at data offset 16: no padding
        ];
        expected.extend_from_slice(&POSE_BYTES);
        let encoded = encode_pose_stamped(&msg)?;
        assert_eq!(encoded, expected);
        assert_eq!(decode_pose_stamped(&encoded)?, msg);
        Ok(())
    }

    #[test]
    fn cdr_empty_frame_id_roundtrips() -> Result<()> {
        let msg = pose_stamped("");
        let encoded = encode_pose_stamped(&msg)?;
        // length 1 (just the NUL) at data offset 8..12, NUL at 12, padding to 16.
        assert_eq!(
            encoded[12..20],
            [0x01, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00]
        );
        assert_eq!(decode_pose_stamped(&encoded)?, msg);
        Ok(())
    }

    #[test]
    fn decode_of_every_truncation_is_an_error() -> Result<()> {
        for frame_id in ["world", "map", "", "a_longer_frame_name"] {
            let encoded = encode_pose_stamped(&pose_stamped(frame_id))?;
            for len in 0..encoded.len() {
                assert!(
                    decode_pose_stamped(&encoded[..len]).is_err(),
                    "frame {frame_id:?}, prefix of {len} bytes decoded"
                );
            }
        }
        Ok(())
    }

    #[test]
    fn decode_rejects_malformed_headers_and_strings() -> Result<()> {
        let good = encode_pose_stamped(&pose_stamped("world"))?;

        let mut big_endian = good.clone();
        big_endian[1] = 0x00;
        assert!(matches!(
            decode_pose_stamped(&big_endian),
            Err(IngestError::UnsupportedEncapsulation {
                found: [0x00, 0x00]
            })
        ));

        // A huge length must be caught before anything allocates it.
        let mut huge = good.clone();
        huge[12..16].copy_from_slice(&u32::MAX.to_le_bytes());
        assert!(matches!(
            decode_pose_stamped(&huge),
            Err(IngestError::Truncated { offset: 16, .. })
        ));

        let mut zero_len = good.clone();
        zero_len[12..16].copy_from_slice(&0u32.to_le_bytes());
        assert!(matches!(
            decode_pose_stamped(&zero_len),
            Err(IngestError::UnterminatedString {
                offset: 12,
                length: 0
            })
        ));

        let mut no_nul = good.clone();
        no_nul[21] = b'!';
        assert!(matches!(
            decode_pose_stamped(&no_nul),
            Err(IngestError::UnterminatedString { length: 6, .. })
        ));

        let mut bad_utf8 = good;
        bad_utf8[16] = 0xFF;
        assert!(matches!(
            decode_pose_stamped(&bad_utf8),
            Err(IngestError::Cdr { .. })
        ));
        Ok(())
    }

    #[test]
    fn decode_of_pseudo_random_bytes_never_panics() {
        // A fixed xorshift sequence: cheap, deterministic garbage of many lengths.
        let mut state: u64 = 0x9E37_79B9_7F4A_7C15;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        };
        for _ in 0..2000 {
            let len = (next() % 120) as usize;
            let mut bytes: Vec<u8> = (0..len).map(|_| next() as u8).collect();
            // Mostly keep a valid header and small string lengths, to get past the first checks.
            if bytes.len() >= 16 && next() % 4 != 0 {
                bytes[..4].copy_from_slice(&[0x00, 0x01, 0x00, 0x00]);
                bytes[12..16].copy_from_slice(&((next() % 40) as u32).to_le_bytes());
            }
            let _ = decode_pose_stamped(&bytes);
        }
    }

    #[test]
    fn schema_separators_are_80_equals_and_types_follow_in_order() {
        let separator = "=".repeat(80);
        let names: Vec<&str> = POSE_STAMPED_ROS2MSG
            .lines()
            .filter_map(|line| line.strip_prefix("MSG: "))
            .collect();
        assert_eq!(
            names,
            [
                "std_msgs/Header",
                "builtin_interfaces/Time",
                "geometry_msgs/Pose",
                "geometry_msgs/Point",
                "geometry_msgs/Quaternion"
            ]
        );
        let lines: Vec<&str> = POSE_STAMPED_ROS2MSG.lines().collect();
        for (i, line) in lines.iter().enumerate() {
            if line.starts_with('=') {
                assert_eq!(*line, separator, "line {i}");
                assert!(
                    lines[i + 1].starts_with("MSG: "),
                    "line {} follows a separator",
                    i + 1
                );
            }
        }
    }

    #[test]
    fn quaternion_to_unit_rejects_zero_and_nan() {
        let zero = Quaternion {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 0.0,
        };
        assert!(zero.to_unit().is_none());
        let nan = Quaternion {
            x: f64::NAN,
            ..Quaternion::default()
        };
        assert!(nan.to_unit().is_none());
        let scaled = Quaternion {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 2.0,
        };
        assert_eq!(scaled.to_unit(), Some(UnitQuaternion::identity()));
    }

    #[test]
    fn encode_rejects_nul_in_frame_id() {
        let mut msg = PoseStamped::default();
        msg.header.frame_id = "wor\0ld".to_owned();
        assert!(matches!(
            encode_pose_stamped(&msg),
            Err(IngestError::NulInString { index: 3, .. })
        ));
    }
}
