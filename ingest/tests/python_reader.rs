//! Independent reader check: a recording written by `RecordingWriter` is read back by the
//! official Python `mcap` reader and `mcap_ros2` decoder (`scripts/pytools/mcap_summary.py`).
//!
//! Needs the venv from `scripts/setup-test-tools.sh`; without it the test fails, on purpose.
#![allow(clippy::unwrap_used, clippy::expect_used)] // a test: panics are the failure report

use std::path::Path;

use nalgebra::{Point3, UnitQuaternion};
use quadtwin_ingest::{GroundTruthRecord, Nanos, RecordingOptions, RecordingWriter};
use quadtwin_test_support::pytool_json;
use serde_json::Value;

const POSES_PER_DRONE: u64 = 200;
const POSE_RATE_HZ: f64 = 240.0;
/// One truth record every this many poses (60 Hz).
const TRUTH_EVERY: u64 = 4;
const START_S: f64 = 10.0;
/// Header stamps lead log times by this (a stand-in for transport latency).
const STAMP_LEAD_NS: u64 = 1_000_000;
const FRAME_ID: &str = "world";

/// A drone flying a straight line while its attitude ramps linearly to a final tilt.
struct Flight {
    name: &'static str,
    start_in_world: Point3<f64>,
    final_roll_deg: f64,
    final_pitch_deg: f64,
    final_yaw_deg: f64,
}

const FLIGHTS: [Flight; 2] = [
    Flight {
        name: "cf1",
        start_in_world: Point3::new(0.0, 0.0, 1.0),
        final_roll_deg: -10.0,
        final_pitch_deg: 20.0,
        final_yaw_deg: 170.0,
    },
    Flight {
        name: "cf2",
        start_in_world: Point3::new(1.5, -0.5, 1.2),
        final_roll_deg: 25.0,
        final_pitch_deg: -15.0,
        final_yaw_deg: -90.0,
    },
];

fn log_time(i: u64) -> Nanos {
    Nanos::from_secs_f64(START_S + i as f64 / POSE_RATE_HZ).unwrap()
}

fn write_recording(path: &Path) {
    let file = std::fs::File::create(path).unwrap();
    let mut writer = RecordingWriter::new(file, RecordingOptions::default()).unwrap();
    for flight in &FLIGHTS {
        writer.add_drone(flight.name).unwrap();
    }
    for i in 0..POSES_PER_DRONE {
        let t = log_time(i);
        let ramp = i as f64 / (POSES_PER_DRONE - 1) as f64;
        for flight in &FLIGHTS {
            let pos_in_world =
                flight.start_in_world + nalgebra::Vector3::new(0.01, 0.0, 0.0) * i as f64;
            let world_from_body = UnitQuaternion::from_euler_angles(
                (ramp * flight.final_roll_deg).to_radians(),
                (ramp * flight.final_pitch_deg).to_radians(),
                (ramp * flight.final_yaw_deg).to_radians(),
            );
            let stamp = Nanos(t.0 - STAMP_LEAD_NS);
            writer
                .write_pose(
                    flight.name,
                    t,
                    stamp,
                    FRAME_ID,
                    pos_in_world,
                    world_from_body,
                )
                .unwrap();
            if i % TRUTH_EVERY == 0 {
                let record = GroundTruthRecord {
                    time_s: t.as_secs_f64(),
                    position_m: pos_in_world.coords.into(),
                    faults: vec!["motor-thrust-loss".to_owned()],
                    mocap_event: (i == 8).then(|| "glitch".to_owned()),
                    ..Default::default()
                };
                writer.write_truth(flight.name, t, &record).unwrap();
            }
        }
    }
    writer.finish().unwrap().sync_all().unwrap();
}

fn python_summary(recording: &Path) -> Value {
    pytool_json("mcap_summary.py", &[recording.as_os_str()])
}

fn assert_close(what: &str, found: &Value, expected: f64, tolerance: f64) {
    let found = found
        .as_f64()
        .unwrap_or_else(|| panic!("{what}: not a number: {found}"));
    assert!(
        (found - expected).abs() <= tolerance,
        "{what}: found {found}, expected {expected} ± {tolerance}"
    );
}

#[test]
fn python_mcap_reader_agrees_with_what_was_written() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("recording.mcap");
    write_recording(&path);
    let summary = python_summary(&path);

    assert_eq!(summary["profile"], "ros2");
    assert_eq!(summary["has_summary"], true);
    assert_eq!(summary["has_chunk_indexes"], true);
    let topics = summary["topics"].as_object().unwrap();
    assert_eq!(
        topics.len(),
        2 * FLIGHTS.len(),
        "topics: {:?}",
        topics.keys()
    );

    let first = log_time(0).0;
    let last = log_time(POSES_PER_DRONE - 1).0;
    for flight in &FLIGHTS {
        let pose = &summary["topics"][format!("/{}/pose", flight.name)];
        let what = |field: &str| format!("/{}/pose {field}", flight.name);
        assert_eq!(
            pose["schema"],
            "geometry_msgs/msg/PoseStamped",
            "{}",
            what("schema")
        );
        assert_eq!(
            pose["schema_encoding"],
            "ros2msg",
            "{}",
            what("schema_encoding")
        );
        assert_eq!(
            pose["message_encoding"],
            "cdr",
            "{}",
            what("message_encoding")
        );
        assert_eq!(pose["count"], POSES_PER_DRONE, "{}", what("count"));
        assert_eq!(
            pose["first_log_time_ns"],
            first,
            "{}",
            what("first log time")
        );
        assert_eq!(pose["last_log_time_ns"], last, "{}", what("last log time"));
        assert_close(
            &what("mean rate"),
            &pose["mean_rate_hz"],
            POSE_RATE_HZ,
            1e-3,
        );
        assert_close(
            &what("max |pitch|"),
            &pose["max_abs_pitch_deg"],
            flight.final_pitch_deg.abs(),
            0.01,
        );
        assert_close(
            &what("max |roll|"),
            &pose["max_abs_roll_deg"],
            flight.final_roll_deg.abs(),
            0.01,
        );
        assert_eq!(pose["first_frame_id"], FRAME_ID, "{}", what("frame id"));
        assert_eq!(
            pose["first_stamp_ns"],
            first - STAMP_LEAD_NS,
            "{}",
            what("stamp")
        );
        for (axis, expected) in flight.start_in_world.iter().enumerate() {
            assert_close(
                &what(&format!("first position[{axis}]")),
                &pose["first_position"][axis],
                *expected,
                1e-12,
            );
        }

        let truth = &summary["topics"][format!("/{}/truth", flight.name)];
        assert_eq!(truth["schema"], "quadtwin.GroundTruth");
        assert_eq!(truth["schema_encoding"], "jsonschema");
        assert_eq!(truth["message_encoding"], "json");
        assert_eq!(truth["count"], POSES_PER_DRONE / TRUTH_EVERY);
        assert_close(
            "truth rate",
            &truth["mean_rate_hz"],
            POSE_RATE_HZ / TRUTH_EVERY as f64,
            1e-3,
        );
    }
}
