//! The optional onboard channels (attitude estimate and set-point per drone): recorded by
//! `quadtwin sim --record-onboard`, plotted beside the twin, compared with its desired attitude.

use std::path::Path;
use std::process::Command;

use serde_json::Value;

use crate::support::{
    mcap_summary, python, quadtwin, quadtwin_ok, replay_report, root, rows, rrd_entities, scenario,
};

const DRONES: [&str; 4] = ["uav1", "uav2", "uav3", "uav4"];

fn sim(out: &Path, extra: &[&str]) {
    let mut args = vec![
        "sim".to_owned(),
        scenario("paper-circle.toml").to_str().unwrap().to_owned(),
        "--out".to_owned(),
        out.to_str().unwrap().to_owned(),
        "--truth-every".to_owned(),
        "4".to_owned(),
    ];
    args.extend(extra.iter().map(|s| (*s).to_owned()));
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    quadtwin_ok(&args);
}

#[test]
fn onboard_channels_of_a_simulated_circle_are_plotted_and_agree_with_the_twin() {
    let dir = tempfile::tempdir().unwrap();
    let flight = dir.path().join("circle-onboard.mcap");
    sim(&flight, &["--record-onboard"]);
    // The official reader decodes every onboard message with the schema text in the file.
    let summary = mcap_summary(&flight);
    let topics = &summary["topics"];
    for d in DRONES {
        let estimate = &topics[format!("/{d}/onboard/attitude")];
        assert_eq!(estimate["schema"], "geometry_msgs/msg/QuaternionStamped");
        assert_eq!(estimate["count"], 7201, "one estimate per mocap frame");
        let setpoint = &topics[format!("/{d}/onboard/attitude_setpoint")];
        assert_eq!(setpoint["schema"], "geometry_msgs/msg/Vector3Stamped");
        // One per control round: the last frames' deliveries fall after the end of the flight.
        assert!(
            (7195..=7201).contains(&setpoint["count"].as_u64().unwrap()),
            "{setpoint}"
        );
    }

    let rrd = dir.path().join("circle-onboard.rrd");
    let (_, report) = replay_report(&flight, &["--save", rrd.to_str().unwrap()]);
    let entities = rrd_entities(&rrd);
    // The blueprint's per-drone pitch and roll views take everything under their origin, so
    // the onboard series show beside measured, predicted and desired.
    let summary = quadtwin_test_support::pytool_json("rrd_summary.py", &[rrd.as_os_str()]);
    let views = summary["blueprints"][0]["views"].as_array().unwrap();
    for d in DRONES {
        for axis in ["pitch", "roll"] {
            let origin = format!("/plots/{d}/{axis}");
            let view = views
                .iter()
                .find(|v| v["origin"] == origin.as_str())
                .unwrap_or_else(|| panic!("no view of {origin}: {views:?}"));
            assert_eq!(view["class"], "TimeSeries");
            assert_eq!(
                view["contents"],
                serde_json::json!(["$origin/**"]),
                "{view}"
            );
        }
    }
    for d in DRONES {
        for axis in ["pitch", "roll"] {
            for (kind, topic) in [
                ("estimate", format!("/{d}/onboard/attitude")),
                ("setpoint", format!("/{d}/onboard/attitude_setpoint")),
            ] {
                let path = format!("/plots/{d}/{axis}/onboard_{kind}");
                assert_eq!(rows(&entities, &path), topics[&topic]["count"], "{path}");
                assert_eq!(entities[&path]["static_rows"], 1, "{path}: SeriesLines");
            }
        }
        // The twin re-runs the drone's controllers: its desired attitude is the drone's own
        // set-point. Measured: 0.021–0.024° RMS, at most 0.067° (the twin evaluates r(t) at
        // capture + latency, the drone at the 1 kHz physics step that delivered the frame).
        let drone = report["drones"]
            .as_array()
            .unwrap()
            .iter()
            .find(|r| r["name"] == d)
            .unwrap();
        let agreement = &drone["onboard_setpoint"];
        assert_eq!(
            agreement["samples"],
            topics[format!("/{d}/onboard/attitude_setpoint")]["count"]
        );
        assert_eq!(agreement["unpaired"], 0);
        for key in ["roll_rms_deg", "pitch_rms_deg"] {
            let rms = agreement[key].as_f64().unwrap();
            assert!(rms < 0.05, "{d} {key} = {rms}°");
        }
        let max = agreement["max_deg"].as_f64().unwrap();
        assert!(max < 0.15, "{d}: max {max}°");
    }
}

/// The report without what is expected to differ (the input path, the onboard agreement).
fn comparable(mut report: Value) -> Value {
    report["input"] = Value::Null;
    // The onboard channels are more messages in the file; what was read is complete either way.
    report["input_read"]["messages_read"] = Value::Null;
    report["input_read"]["messages_in_file"] = Value::Null;
    for d in report["drones"].as_array_mut().unwrap() {
        d.as_object_mut().unwrap().remove("onboard_setpoint");
    }
    report
}

#[test]
fn recordings_without_onboard_channels_replay_as_before_and_the_channels_change_nothing_else() {
    let dir = tempfile::tempdir().unwrap();
    let sample = root().join("data/recordings/paper-circle.mcap");
    let rrd = dir.path().join("sample.rrd");
    let (_, plain) = replay_report(&sample, &["--save", rrd.to_str().unwrap()]);
    let entities = rrd_entities(&rrd);
    let onboard: Vec<&String> = entities
        .as_object()
        .unwrap()
        .keys()
        .filter(|k| k.contains("onboard"))
        .collect();
    assert!(onboard.is_empty(), "{onboard:?}");
    assert!(
        plain["drones"][0].get("onboard_setpoint").is_none(),
        "{:#}",
        plain["drones"][0]
    );

    // The same flight recorded with the onboard channels: same poses, same twin, same report.
    let flight = dir.path().join("circle-onboard.mcap");
    sim(&flight, &["--record-onboard"]);
    let (_, with_onboard) = replay_report(&flight, &[]);
    assert_eq!(comparable(with_onboard), comparable(plain));
}

fn write_config(dir: &Path, onboard: &str) -> std::path::PathBuf {
    let path = dir.join("formation.toml");
    let base = root().join("data/formation/paper-circle.toml");
    std::fs::write(
        &path,
        format!(
            "extends = {:?}\n\n[twin.onboard]\n{onboard}\n",
            base.to_str().unwrap()
        ),
    )
    .unwrap();
    path
}

#[test]
fn onboard_channels_from_the_python_ros2_writer_are_read_and_bad_messages_are_counted_skips() {
    let dir = tempfile::tempdir().unwrap();
    let flight = dir.path().join("onboard-fixture.mcap");
    let output = Command::new(python())
        .arg(root().join("scripts/pytools/write_onboard_fixture.py"))
        .arg(&flight)
        .arg("--poses-of-all-drones")
        .output()
        .unwrap();
    assert!(
        output.status.success(),
        "write_onboard_fixture.py: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    let config = write_config(
        dir.path(),
        r#""/cf9/est" = { drone = "uav3", kind = "setpoint" }"#,
    );
    let rrd = dir.path().join("fixture.rrd");
    let (_, report) = replay_report(
        &flight,
        &[
            "--config",
            config.to_str().unwrap(),
            "--save",
            rrd.to_str().unwrap(),
        ],
    );
    let skips = &report["input_skips"];
    assert_eq!(skips["decode error"], 1, "{skips:#}");
    assert_eq!(skips["NaN pose"], 2, "{skips:#}");
    assert_eq!(skips["non-unit quaternion"], 1, "{skips:#}");
    let entities = rrd_entities(&rrd);
    for (path, n) in [
        ("/plots/uav1/pitch/onboard_estimate", 5),
        ("/plots/uav1/roll/onboard_setpoint", 5),
        ("/plots/uav2/pitch/onboard_estimate", 5),
        ("/plots/uav3/roll/onboard_setpoint", 5),
    ] {
        assert_eq!(rows(&entities, path), n, "{path}");
    }
}

#[test]
fn onboard_config_errors_name_the_key() {
    let dir = tempfile::tempdir().unwrap();
    let flight = root().join("data/recordings/paper-circle.mcap");
    for (entry, expected) in [
        (
            r#""/cf9/est" = { drone = "uav9", kind = "setpoint" }"#,
            r#"twin.onboard."/cf9/est".drone = "uav9": not a drone"#,
        ),
        (
            r#""/cf9/est" = { drone = "uav1", kind = "desired" }"#,
            r#"twin.onboard."/cf9/est".kind = "desired": expected"#,
        ),
        (
            r#""/cf9/est" = { drone = "uav1", kind = "setpoint", rate = 1 }"#,
            "rate",
        ),
    ] {
        let config = write_config(dir.path(), entry);
        let out = quadtwin(&[
            "replay",
            flight.to_str().unwrap(),
            "--config",
            config.to_str().unwrap(),
        ]);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(3), "{entry}: {stderr}");
        assert!(stderr.contains(expected), "{entry}: {stderr}");
    }
}
