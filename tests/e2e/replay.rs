use std::path::PathBuf;

use serde_json::Value;

use crate::support::{assert_rrd_verifies, quadtwin, quadtwin_ok, replay_report, root, scenario};

/// Exit code of `replay --fail-on-deviation` when a deviation occurred.
const EXIT_DEVIATION: i32 = 4;

fn recording(name: &str) -> PathBuf {
    root().join("data/recordings").join(name)
}

fn events<'a>(report: &'a Value, kind: &str, drone: &str) -> Vec<&'a Value> {
    report["events"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|e| e["kind"] == kind && e["drone"] == drone)
        .collect()
}

fn drone<'a>(report: &'a Value, name: &str) -> &'a Value {
    report["drones"]
        .as_array()
        .unwrap()
        .iter()
        .find(|d| d["name"] == name)
        .unwrap()
}

#[test]
fn nominal_circle_has_no_deviation_and_a_small_residual() {
    let (stdout, report) = replay_report(&recording("paper-circle.mcap"), &[]);
    assert!(stdout.contains("uav4"), "{stdout}");
    assert_eq!(report["frames"], 7201);
    assert!(
        report["events"]
            .as_array()
            .unwrap()
            .iter()
            .all(|e| e["kind"] != "deviation"),
        "{report:#}"
    );
    assert!(
        report["events"]
            .as_array()
            .unwrap()
            .iter()
            .all(|e| e["kind"] != "disturbance"),
        "{report:#}"
    );
    for name in ["uav1", "uav2", "uav3", "uav4"] {
        let d = drone(&report, name);
        for axis in ["roll", "pitch"] {
            let rms = d[axis]["rms_deg"].as_f64().unwrap();
            let max = d[axis]["max_deg"].as_f64().unwrap();
            // Measured here: RMS ≈ 0.1°, max < 0.5° (mocap orientation noise is 0.05°).
            assert!(
                rms < 0.3 && max < 1.0,
                "{name} {axis}: rms {rms}°, max {max}°"
            );
        }
        assert!(d["formation_error_rms_m"].as_f64().unwrap() < 0.05, "{d}");
    }
}

#[test]
fn faults_are_flagged_on_the_right_drone_and_mocap_issues_are_not_deviations() {
    let (_, report) = replay_report(&recording("paper-circle-faults.mcap"), &[]);
    // Rotor 1 (front left) of uav2 loses half its thrust at 14 s: roll and pitch both deviate.
    for axis in ["roll", "pitch"] {
        let dev: Vec<_> = events(&report, "deviation", "uav2")
            .into_iter()
            .filter(|e| e["detail"] == axis)
            .collect();
        assert!(
            dev.iter()
                .any(|e| (14.0..14.5).contains(&e["start_s"].as_f64().unwrap())),
            "uav2 {axis}: {dev:#?}"
        );
    }
    // uav4's attitude gains drop to 30 % at 19 s.
    let dev4 = events(&report, "deviation", "uav4");
    assert!(
        dev4.iter()
            .any(|e| (19.0..20.0).contains(&e["start_s"].as_f64().unwrap())),
        "uav4: {dev4:#?}"
    );
    // Deviations only where the faults are.
    for e in report["events"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|e| e["kind"] == "deviation")
    {
        let start = e["start_s"].as_f64().unwrap();
        let ok = (e["drone"] == "uav2" && (14.0..17.5).contains(&start))
            || (e["drone"] == "uav4" && (19.0..22.5).contains(&start));
        assert!(ok, "unexpected deviation: {e}");
    }
    // The gust on uav3 (23–25 s) is an external force, not a pitch/roll deviation.
    let gust = events(&report, "disturbance", "uav3");
    assert!(
        gust.iter()
            .any(|e| (23.0..24.5).contains(&e["start_s"].as_f64().unwrap())),
        "uav3: {gust:#?}"
    );
    // The paper's glitch on uav3 at 10 s and uav2's tracking loss at 27 s are mocap events.
    let mocap3 = events(&report, "mocap", "uav3");
    assert!(
        mocap3.iter().any(
            |e| e["detail"] == "glitch" && (e["start_s"].as_f64().unwrap() - 10.0).abs() < 0.01
        ),
        "{mocap3:#?}"
    );
    let mocap2 = events(&report, "mocap", "uav2");
    assert!(
        mocap2.iter().any(|e| e["detail"] == "tracking-loss"
            && (e["start_s"].as_f64().unwrap() - 27.0).abs() < 0.01),
        "{mocap2:#?}"
    );
    assert!(
        mocap2.iter().any(|e| e["detail"] == "dropout"),
        "random dropouts: {mocap2:#?}"
    );
}

#[test]
fn fail_on_deviation_exits_4_and_writes_junit() {
    let dir = tempfile::tempdir().unwrap();
    let junit = dir.path().join("junit.xml");
    let flight = recording("paper-circle-faults.mcap");
    let out = quadtwin(&[
        "replay",
        flight.to_str().unwrap(),
        "--junit",
        junit.to_str().unwrap(),
        "--fail-on-deviation",
    ]);
    assert_eq!(
        out.status.code(),
        Some(EXIT_DEVIATION),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let xml = std::fs::read_to_string(&junit).unwrap();
    assert!(
        xml.contains(
            "<testcase classname=\"quadtwin.deviation\" name=\"uav2 roll follows the twin\""
        ),
        "{xml}"
    );
    assert!(xml.contains("<failure"), "{xml}");
    assert!(
        xml.contains("tests=\"12\""),
        "4 drones × (roll, pitch, disturbance): {xml}"
    );
    // The nominal flight passes with the same flag.
    let nominal = recording("paper-circle.mcap");
    quadtwin_ok(&["replay", nominal.to_str().unwrap(), "--fail-on-deviation"]);
}

#[test]
fn replaying_a_fresh_simulation_at_360_hz_works_too() {
    let dir = tempfile::tempdir().unwrap();
    let flight = dir.path().join("c360.mcap");
    quadtwin_ok(&[
        "sim",
        scenario("paper-circle.toml").to_str().unwrap(),
        "--out",
        flight.to_str().unwrap(),
        "--duration-s",
        "12",
        "--mocap-rate-hz",
        "360",
    ]);
    let (_, report) = replay_report(&flight, &[]);
    assert_eq!(report["frames"], 12 * 360 + 1);
    assert!(
        report["events"]
            .as_array()
            .unwrap()
            .iter()
            .all(|e| e["kind"] != "deviation"),
        "{report:#}"
    );
}

/// The `rerun` CLI of the test-tools venv (next to its Python).
#[test]
fn replay_rrd_decodes_with_rerun_and_passes_rrd_verify() {
    let dir = tempfile::tempdir().unwrap();
    let rrd = dir.path().join("faults.rrd");
    let (stdout, report) = replay_report(
        &recording("paper-circle-faults.mcap"),
        &["--save", rrd.to_str().unwrap()],
    );
    assert!(stdout.contains("rerun "), "prints how to open it: {stdout}");
    assert_rrd_verifies(&rrd);

    let summary = quadtwin_test_support::pytool_json("rrd_summary.py", &[rrd.as_os_str()]);
    let recording = &summary["recordings"][0];
    assert_eq!(recording["application_id"], "quadtwin");
    let entities = &recording["entities"];
    let rows = |path: &str| {
        entities[path]["rows"]
            .as_u64()
            .unwrap_or_else(|| panic!("{path} missing"))
    };
    // One row per frame for per-frame series; measured series skip the frames without a pose.
    assert_eq!(rows("/world/drones/uav1"), 7201);
    assert_eq!(rows("/plots/uav2/pitch/twin"), 7201);
    assert_eq!(rows("/plots/formation/distance"), 7201);
    let measured_uav2 = drone(&report, "uav2")["measured_frames"].as_u64().unwrap();
    assert_eq!(rows("/plots/uav2/residual"), measured_uav2);
    assert_eq!(rows("/plots/uav2/pitch/measured"), measured_uav2);
    assert!(measured_uav2 < 7201 - 60, "uav2 lost tracking for 0.25 s");
    // Every deviation and external force of the report is an alert line (and each diagnosis
    // one more); the mocap events are lines of their own list, short dropouts one per burst.
    let events = report["events"].as_array().unwrap();
    let count = |f: &dyn Fn(&Value) -> bool| events.iter().filter(|e| f(e)).count() as u64;
    let alerts = count(&|e| e["kind"] != "mocap");
    let diagnosed = count(&|e| e.get("diagnosis").is_some());
    assert_eq!(rows("/events/alerts"), alerts + diagnosed);
    let mocap = count(&|e| e["kind"] == "mocap");
    assert!(
        (1..=mocap).contains(&rows("/events/mocap")),
        "{mocap} mocap events"
    );
    assert_eq!(entities["/config"]["static_rows"], 1);
    // The blueprint travels with the recording.
    let views = summary["blueprints"][0]["views"].as_array().unwrap();
    assert!(
        views
            .iter()
            .any(|v| v["class"] == "3D" && v["origin"] == "/world"),
        "{views:?}"
    );
    assert!(
        views.iter().any(|v| v["name"] == "uav4 residual"),
        "{views:?}"
    );
}

#[test]
fn a_recording_rewritten_by_the_official_ros2_writer_replays_to_the_same_events() {
    let dir = tempfile::tempdir().unwrap();
    let rewritten = dir.path().join("ros2-writer.mcap");
    let out = std::process::Command::new(crate::support::python())
        .arg(root().join("scripts/pytools/rewrite_poses_ros2.py"))
        .arg(recording("paper-circle-faults.mcap"))
        .arg(&rewritten)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let (_, ours) = replay_report(&recording("paper-circle-faults.mcap"), &[]);
    let (_, theirs) = replay_report(&rewritten, &[]);
    assert_eq!(ours["frames"], theirs["frames"]);
    assert_eq!(
        ours["events"], theirs["events"],
        "same poses, same twin, same events"
    );
}

#[test]
fn a_truncated_recording_replays_what_came_before_the_damage() {
    let dir = tempfile::tempdir().unwrap();
    let whole = std::fs::read(recording("paper-circle.mcap")).unwrap();
    let cut = dir.path().join("cut.mcap");
    std::fs::write(&cut, &whole[..whole.len() * 6 / 10]).unwrap();
    let (stdout, report) = replay_report(&cut, &[]);
    let frames = report["frames"].as_u64().unwrap();
    assert!(frames > 3000 && frames < 7201, "{frames} frames salvaged");
    assert!(stdout.contains("truncated file"), "{stdout}");
    assert!(
        report["input_skips"]
            .as_object()
            .unwrap()
            .keys()
            .any(|k| k.contains("truncated")),
        "{report:#}"
    );
}

#[test]
fn a_recording_of_other_drones_is_a_clear_input_error() {
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("other.toml");
    let base = root().join("data/formation/paper-circle.toml");
    let text = std::fs::read_to_string(&base).unwrap().replace("uav", "cf");
    std::fs::write(&config, text).unwrap();
    let flight = recording("paper-circle.mcap");
    let out = quadtwin(&[
        "replay",
        flight.to_str().unwrap(),
        "--config",
        config.to_str().unwrap(),
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(3), "{stderr}");
    assert!(
        stderr.contains("no pose of a configured drone") && stderr.contains("uav1"),
        "{stderr}"
    );
}
