//! Fixtures from independent encoders: the official Python `mcap_ros2` writer (CDR) and the
//! official Foxglove protobuf classes (scripts/pytools/write_*_fixture.py). Every pose must
//! decode to the values the script wrote.
//!
//! Needs the venv from `scripts/setup-test-tools.sh`; without it the tests fail, on purpose.

use std::path::{Path, PathBuf};
use std::process::Command;

use nalgebra::{Quaternion, UnitQuaternion};
use quadtwin_ingest::{Nanos, PoseMessage, ReaderOptions, TimeSource, read_all_poses_with};
use quadtwin_test_support::{python, workspace_root};
use serde_json::Value;

use crate::common::assert_sorted;

/// Runs `scripts/pytools/<script> OUT.mcap`; returns the file and the manifest it printed.
fn fixture(script: &str, dir: &Path) -> (PathBuf, Vec<Value>) {
    let path = dir.join(script.replace(".py", ".mcap"));
    let script = workspace_root().join("scripts/pytools").join(script);
    let output = Command::new(python())
        .arg(&script)
        .arg(&path)
        .output()
        .unwrap();
    assert!(
        output.status.success(),
        "{} failed ({}); run scripts/setup-test-tools.sh. stderr:\n{}",
        script.display(),
        output.status,
        String::from_utf8_lossy(&output.stderr)
    );
    let manifest: Value = serde_json::from_slice(&output.stdout).unwrap();
    (path, manifest["poses"].as_array().unwrap().clone())
}

fn f64_at(value: &Value, i: usize) -> f64 {
    value[i].as_f64().unwrap()
}

fn assert_matches_manifest(poses: &[PoseMessage], manifest: &[Value]) {
    assert_eq!(poses.len(), manifest.len(), "pose count");
    for (n, (pose, expected)) in poses.iter().zip(manifest).enumerate() {
        let what = format!("pose {n} ({expected})");
        assert_eq!(pose.topic, expected["topic"].as_str().unwrap(), "{what}");
        assert_eq!(pose.body, expected["body"].as_str().unwrap(), "{what}");
        assert_eq!(
            pose.log_time,
            Nanos(expected["log_time_ns"].as_u64().unwrap()),
            "{what}"
        );
        assert_eq!(
            pose.stamp,
            expected["stamp_ns"].as_u64().map(Nanos),
            "{what}"
        );
        assert_eq!(
            pose.frame_id,
            expected["frame_id"].as_str().unwrap(),
            "{what}"
        );
        let p = &expected["position"];
        for (axis, found) in pose.position_m.iter().enumerate() {
            assert!(
                (found - f64_at(p, axis)).abs() < 1e-12,
                "{what}: axis {axis} = {found}"
            );
        }
        let q = &expected["orientation_xyzw"];
        let expected_q = UnitQuaternion::from_quaternion(Quaternion::new(
            f64_at(q, 3),
            f64_at(q, 0),
            f64_at(q, 1),
            f64_at(q, 2),
        ));
        let angle = pose.world_from_body.angle_to(&expected_q);
        assert!(angle < 1e-9, "{what}: attitude off by {angle} rad");
    }
}

#[test]
fn ros2_cdr_from_the_official_python_writer_decodes_to_the_known_values() {
    let dir = tempfile::tempdir().unwrap();
    let (path, manifest) = fixture("write_ros2_fixture.py", dir.path());
    // PoseStamped, TransformStamped, TFMessage ×2, Odometry, NamedPoseArray ×2 in both layouts.
    assert_eq!(manifest.len(), 6 * 9);

    let (poses, report) = read_all_poses_with(&path, ReaderOptions::default()).unwrap();
    assert!(report.skip_counts.is_empty(), "{:?}", report.skipped);
    assert!(report.unknown_schemas.is_empty());
    // Log times increase message by message: the order is the file's.
    assert_matches_manifest(&poses, &manifest);
    for body in [
        "uav1", "uav2", "uav3", "uav4", "uav5", "cf1", "cf22", "cf3", "cf404",
    ] {
        assert!(
            report.bodies.get(body).is_some_and(|n| *n == 6),
            "{body}: {:?}",
            report.bodies
        );
    }

    let options = ReaderOptions {
        time_source: TimeSource::HeaderStamp,
        ..ReaderOptions::default()
    };
    let (by_stamp, report) = read_all_poses_with(&path, options).unwrap();
    assert_eq!(by_stamp.len(), manifest.len());
    assert_sorted(&by_stamp, TimeSource::HeaderStamp);
    assert_eq!(report.stamp_fallbacks, 0);
}

#[test]
fn foxglove_protobuf_and_json_from_independent_encoders_decode_to_the_known_values() {
    let dir = tempfile::tempdir().unwrap();
    let (path, manifest) = fixture("write_foxglove_fixture.py", dir.path());
    // Per step: PoseInFrame, PosesInFrame ×3, FrameTransform (protobuf), then ×1, ×2, ×1 (JSON).
    assert_eq!(manifest.len(), 5 * 9);

    let (poses, report) = read_all_poses_with(&path, ReaderOptions::default()).unwrap();
    assert!(report.skip_counts.is_empty(), "{:?}", report.skipped);
    assert_matches_manifest(&poses, &manifest);
    assert_eq!(
        report.topics["/cf7/pose"].schema_name,
        "foxglove.PoseInFrame"
    );
    assert_eq!(report.bodies["/formation/poses#2"], 5);

    let options = ReaderOptions {
        time_source: TimeSource::HeaderStamp,
        ..ReaderOptions::default()
    };
    let (_, report) = read_all_poses_with(&path, options).unwrap();
    assert_eq!(
        report.stamp_fallbacks, 1,
        "the one PoseInFrame written without a timestamp"
    );
}
