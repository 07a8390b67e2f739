//! Any bytes as one message through every per-schema decoder (ROS 2 CDR poses, onboard
//! attitudes and reference points; Foxglove protobuf and JSON poses) and as `ros2msg` schema text
//! for the NamedPoseArray layout: an `Err`, never a panic (the values are checked by the reader,
//! `mcap_read`).
#![no_main]

use libfuzzer_sys::fuzz_target;
use quadtwin_ingest::PoseSchema;
use quadtwin_ingest::decode::attitude::AttitudeSchema;
use quadtwin_ingest::decode::FoxgloveEncoding;
use quadtwin_ingest::decode::reference::ReferenceSchema;
use quadtwin_ingest::decode::ros2_msgs::{NamedPoseLayout, named_pose_layout};

fn pose_schemas() -> Vec<PoseSchema> {
    let mut schemas = vec![
        PoseSchema::PoseStamped,
        PoseSchema::TransformStamped,
        PoseSchema::TfMessage,
        PoseSchema::Odometry,
        PoseSchema::PoseWithCovarianceStamped,
        PoseSchema::NamedPoseArray(NamedPoseLayout::Pose),
        PoseSchema::NamedPoseArray(NamedPoseLayout::PoseAndVelocity),
    ];
    for encoding in [FoxgloveEncoding::Json, FoxgloveEncoding::Protobuf] {
        schemas.extend([
            PoseSchema::PoseInFrame(encoding),
            PoseSchema::PosesInFrame(encoding),
            PoseSchema::FrameTransform(encoding),
            PoseSchema::FrameTransforms(encoding),
        ]);
    }
    schemas
}

fuzz_target!(|data: &[u8]| {
    for schema in pose_schemas() {
        let _ = schema.decode(data);
    }
    for schema in [
        AttitudeSchema::QuaternionStamped,
        AttitudeSchema::Vector3Stamped,
        AttitudeSchema::Imu,
    ] {
        let _ = schema.decode(data);
    }
    for schema in [ReferenceSchema::PointStamped, ReferenceSchema::PoseStamped] {
        let _ = schema.decode(data);
    }
    let _ = named_pose_layout(&String::from_utf8_lossy(data));
});
