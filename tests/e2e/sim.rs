use crate::support::{mcap_summary, quadtwin_ok, scenario};

const DRONES: [&str; 4] = ["uav1", "uav2", "uav3", "uav4"];

#[test]
fn circle_recording_has_four_pose_topics_at_the_mocap_rate_and_reaches_20_degrees() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("circle.mcap");
    let stdout = quadtwin_ok(&[
        "sim",
        scenario("paper-circle.toml").to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(stdout.contains("wrote"), "{stdout}");

    let summary = mcap_summary(&out);
    assert_eq!(summary["profile"], "ros2");
    assert_eq!(summary["has_summary"], true);
    assert_eq!(summary["has_chunk_indexes"], true);
    for drone in DRONES {
        let pose = &summary["topics"][format!("/{drone}/pose")];
        assert_eq!(pose["schema"], "geometry_msgs/msg/PoseStamped", "{drone}");
        assert_eq!(pose["schema_encoding"], "ros2msg");
        assert_eq!(pose["message_encoding"], "cdr");
        assert_eq!(pose["first_frame_id"], "world");
        // 30 s at 240 Hz, frames 0..=7200.
        assert_eq!(pose["count"], 7201, "{drone}");
        let rate = pose["mean_rate_hz"].as_f64().unwrap();
        assert!((rate - 240.0).abs() < 0.01, "{drone}: {rate} Hz");
        // Centripetal 2.7²/2 = 3.645 m/s² with g = 10: atan(0.3645) = 20.0°, plus the transients
        // of the moving formation. Decoded from the quaternions by the independent reader.
        for key in ["max_abs_pitch_deg", "max_abs_roll_deg"] {
            let deg = pose[key].as_f64().unwrap();
            assert!((18.0..24.0).contains(&deg), "{drone} {key} = {deg}");
        }
        // The header stamp is the capture time; the log time comes 5 ms later (latency).
        let lead =
            pose["first_log_time_ns"].as_u64().unwrap() - pose["first_stamp_ns"].as_u64().unwrap();
        assert_eq!(lead, 5_000_000);
        let truth = &summary["topics"][format!("/{drone}/truth")];
        assert_eq!(truth["schema"], "quadtwin.GroundTruth");
        assert_eq!(truth["count"], 7201);
    }
}

#[test]
fn mocap_rate_override_gives_120_and_360_hz_topics() {
    let dir = tempfile::tempdir().unwrap();
    for rate in [120u32, 360] {
        let out = dir.path().join(format!("r{rate}.mcap"));
        let rate_arg = rate.to_string();
        quadtwin_ok(&[
            "sim",
            scenario("paper-circle.toml").to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--duration-s",
            "5",
            "--mocap-rate-hz",
            &rate_arg,
        ]);
        let summary = mcap_summary(&out);
        for drone in DRONES {
            let pose = &summary["topics"][format!("/{drone}/pose")];
            assert_eq!(
                pose["count"].as_u64().unwrap(),
                u64::from(5 * rate + 1),
                "{drone} at {rate} Hz"
            );
            let measured = pose["mean_rate_hz"].as_f64().unwrap();
            assert!((measured - f64::from(rate)).abs() < 0.01, "{measured}");
        }
    }
}

#[test]
fn faulty_circle_records_missing_samples_and_labels_faults_in_truth_only() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("faults.mcap");
    let stdout = quadtwin_ok(&[
        "sim",
        scenario("paper-circle-faults.toml").to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--truth-every",
        "4",
    ]);
    let summary = mcap_summary(&out);
    let topics = &summary["topics"];
    // uav2 loses tracking for 0.25 s (60 frames at 240 Hz) plus random dropouts: fewer poses.
    let uav2 = topics["/uav2/pose"]["count"].as_u64().unwrap();
    assert!(uav2 <= 7201 - 60, "{uav2}");
    // Truth is decimated to every 4th frame (1801 records), but frames with mocap events are
    // always written: at least the 45 of the 60 tracking-loss frames that are not multiples of 4.
    let truth = topics["/uav2/truth"]["count"].as_u64().unwrap();
    assert!((1801 + 45..7201 / 2).contains(&truth), "{truth}");
    // The glitch on uav3 is reported by the simulator's summary.
    let uav3_line = stdout.lines().find(|l| l.starts_with("uav3")).unwrap();
    let glitches: u64 = uav3_line
        .split_whitespace()
        .nth(3)
        .unwrap()
        .parse()
        .unwrap();
    assert_eq!(glitches, 1, "{stdout}");
}
