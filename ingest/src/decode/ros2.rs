//! ROS 2 pose messages in CDR (`ros2msg` schemas, `cdr` message encoding), decoded to
//! [`DecodedPose`]s. The message definitions are in [`super::ros2_msgs`], the bounds checks
//! before decoding in `cdr_layout`.

use super::DecodedPose;
use super::cdr_layout::{
    NAMED_POSE_ARRAY, NAMED_POSE_ARRAY_V2, ODOMETRY, POSE_WITH_COVARIANCE_STAMPED, TF_MESSAGE,
    TRANSFORM_STAMPED, decode_cdr,
};
use super::ros2_msgs::{
    NAMED_POSE_ARRAY_SCHEMA_NAME, NamedPoseArray, NamedPoseArrayWithVelocity, NamedPoseLayout,
    ODOMETRY_SCHEMA_NAME, Odometry, POSE_WITH_COVARIANCE_STAMPED_SCHEMA_NAME,
    PoseWithCovarianceStamped, TF_MESSAGE_SCHEMA_NAME, TRANSFORM_STAMPED_SCHEMA_NAME, TfMessage,
    TransformStamped, header_stamp,
};
use crate::error::Result;
use crate::ros2::{self, Header, Pose};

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

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    #![allow(clippy::float_cmp)] // exact values written and read back bit for bit
    use super::*;
    use crate::decode::ros2_msgs::*;
    use crate::error::IngestError;
    use crate::ros2::{Point, Quaternion, Time};
    use crate::time::Nanos;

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
