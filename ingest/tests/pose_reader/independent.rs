//! Fixtures from independent encoders: the official Python `mcap_ros2` writer (CDR) and the
//! official Foxglove protobuf classes (scripts/pytools/write_*_fixture.py). Every pose must
//! decode to the values the script wrote.
//!
//! Needs the venv from `scripts/setup-test-tools.sh`; without it the tests fail, on purpose.

use std::path::{Path, PathBuf};
use std::process::Command;

use nalgebra::{Quaternion, UnitQuaternion};
use quadtwin_ingest::{
    Nanos, OnboardChannel, OnboardKind, PoseMessage, PoseReader, ReadItem, ReaderOptions,
    SkipReason, TimeSource, read_all_poses_with,
};
use quadtwin_test_support::{python, workspace_root};
use serde_json::Value;

use crate::common::assert_sorted;

/// Runs `scripts/pytools/<script> OUT.mcap`; returns the file and the manifest's poses.
pub fn fixture(script: &str, dir: &Path) -> (PathBuf, Vec<Value>) {
    let (path, manifest) = fixture_manifest(script, dir);
    (path, manifest["poses"].as_array().unwrap().clone())
}

/// Runs `scripts/pytools/<script> OUT.mcap`; returns the file and the manifest it printed.
fn fixture_manifest(script: &str, dir: &Path) -> (PathBuf, Value) {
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
    (path, manifest)
}

fn f64_at(value: &Value, i: usize) -> f64 {
    value[i].as_f64().unwrap()
}

fn assert_matches_manifest(poses: &[PoseMessage], manifest: &[Value]) {
    assert_eq!(poses.len(), manifest.len(), "pose count");
    for (n, (pose, expected)) in poses.iter().zip(manifest).enumerate() {
        let what = format!("pose {n} ({expected})");
        assert_eq!(&*pose.topic, expected["topic"].as_str().unwrap(), "{what}");
        assert_eq!(&*pose.body, expected["body"].as_str().unwrap(), "{what}");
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
            &*pose.frame_id,
            expected["frame_id"].as_str().unwrap(),
            "{what}"
        );
        let p = &expected["position"];
        for (axis, found) in pose.pose.position_in_world_m.iter().enumerate() {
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
        let angle = pose.pose.world_from_body.angle_to(&expected_q);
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

#[test]
fn onboard_channels_from_the_official_python_writer_decode_and_bad_ones_are_counted() {
    let dir = tempfile::tempdir().unwrap();
    let (path, manifest) = fixture_manifest("write_onboard_fixture.py", dir.path());
    let expected = manifest["onboard"].as_array().unwrap();
    let options = ReaderOptions {
        time_source: TimeSource::HeaderStamp,
        onboard: [(
            "/cf9/est".to_owned(),
            OnboardChannel {
                drone: "uav3".to_owned(),
                kind: OnboardKind::Setpoint,
            },
        )]
        .into(),
        ..ReaderOptions::default()
    };
    let mut reader = PoseReader::new(std::fs::File::open(&path).unwrap(), options);
    let (mut poses, mut samples) = (0, Vec::new());
    while let Some(item) = reader.next_item().unwrap() {
        match item {
            ReadItem::Pose(_) => poses += 1,
            ReadItem::Onboard(sample) => samples.push(sample),
            ReadItem::Reference(_) => unreachable!("no reference topic configured"),
        }
    }
    assert_eq!(poses, 5);
    assert_eq!(samples.len(), expected.len());
    for (sample, want) in samples.iter().zip(expected) {
        let what = format!("{sample:?} vs {want}");
        assert_eq!(sample.topic, want["topic"].as_str().unwrap(), "{what}");
        assert_eq!(sample.drone, want["drone"].as_str().unwrap(), "{what}");
        assert_eq!(sample.kind.name(), want["kind"].as_str().unwrap(), "{what}");
        assert_eq!(
            sample.stamp,
            Some(Nanos(want["stamp_ns"].as_u64().unwrap()))
        );
        for axis in 0..3 {
            let error = (sample.rpy_rad[axis] - f64_at(&want["rpy"], axis)).abs();
            assert!(error < 1e-12, "{what}: axis {axis} off by {error}");
        }
    }
    let report = reader.report();
    let bad = &manifest["bad"];
    assert_eq!(
        report.skips(SkipReason::DecodeError),
        bad["decode_error"].as_u64().unwrap()
    );
    assert_eq!(
        report.skips(SkipReason::NanPose),
        bad["nan"].as_u64().unwrap()
    );
    assert_eq!(
        report.skips(SkipReason::NonUnitQuaternion),
        bad["non_unit"].as_u64().unwrap()
    );
    assert_eq!(
        report.skip_counts.values().sum::<u64>(),
        4,
        "{:?}",
        report.skipped
    );
    assert_eq!(report.onboard_emitted, expected.len() as u64);
    assert_eq!(
        report.onboard_channels["/uav2/onboard/attitude"].schema_name,
        "sensor_msgs/msg/Imu"
    );
    assert_eq!(report.onboard_channels["/cf9/est"].samples_emitted, 5);
    assert!(
        report.ignored_channels.is_empty(),
        "{:?}",
        report.ignored_channels
    );

    // Without the mapping /cf9/est is an unknown schema (counted once for the channel), and
    // next_pose drops the onboard samples.
    let mut reader = PoseReader::new(
        std::fs::File::open(&path).unwrap(),
        ReaderOptions::default(),
    );
    let mut poses = 0;
    while reader.next_pose().unwrap().is_some() {
        poses += 1;
    }
    assert_eq!(poses, 5);
    assert_eq!(reader.report().onboard_emitted, 15);
    assert_eq!(reader.report().skips(SkipReason::UnknownSchema), 1);
    assert!(reader.report().ignored_channels.contains_key("/cf9/est"));
}
