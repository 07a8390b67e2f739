//! `reference.kind = "channel"`: the twin reads r(t) from a recorded reference channel instead
//! of the config's analytic trajectory.

use std::path::{Path, PathBuf};

use serde_json::Value;

use crate::support::{quadtwin, quadtwin_ok, replay_report, root, scenario};

/// A config extending the paper's circle with `reference.kind = "channel"` (+ `extra`).
pub(crate) fn channel_config(dir: &Path, extra: &str) -> PathBuf {
    let path = dir.join("channel.toml");
    let base = root().join("data/formation/paper-circle.toml");
    std::fs::write(
        &path,
        format!(
            "extends = {:?}\n\n[reference]\nkind = \"channel\"\ntopic = \"/formation/reference\"\n{extra}",
            base.to_str().unwrap()
        ),
    )
    .unwrap();
    path
}

fn field(report: &Value, drone: usize, path: &[&str]) -> f64 {
    let mut v = &report["drones"][drone];
    for key in path {
        v = &v[*key];
    }
    v.as_f64()
        .unwrap_or_else(|| panic!("{path:?} of drone {drone}"))
}

#[test]
fn a_recorded_reference_channel_drives_the_twin_as_well_as_the_analytic_reference() {
    let dir = tempfile::tempdir().unwrap();
    let flight = dir.path().join("circle-reference.mcap");
    quadtwin_ok(&[
        "sim",
        scenario("paper-circle.toml").to_str().unwrap(),
        "--out",
        flight.to_str().unwrap(),
        "--truth-every",
        "4",
        "--record-reference",
        "--record-onboard",
    ]);
    let analytic = replay_report(&flight, &[]).1;
    let config = channel_config(dir.path(), "");
    let channel = replay_report(&flight, &["--config", config.to_str().unwrap()]).1;
    assert_eq!(channel["frames"], 7201);
    assert!(
        channel["input_skips"].as_object().unwrap().is_empty(),
        "{channel:#}"
    );
    // Measured on this flight: residual RMS 0.054–0.056° from the channel against 0.056–0.058°
    // with the analytic reference; set-point agreement 0.016–0.019° against 0.021–0.024° RMS.
    for d in 0..4 {
        for axis in ["roll", "pitch"] {
            let a = field(&analytic, d, &[axis, "rms_deg"]);
            let c = field(&channel, d, &[axis, "rms_deg"]);
            assert!(
                (c - a).abs() < 0.01 && c < 0.1,
                "drone {d} {axis}: {c}° vs {a}°"
            );
            let agreement = field(
                &channel,
                d,
                &["onboard_setpoint", &format!("{axis}_rms_deg")],
            );
            assert!(
                agreement < 0.03,
                "drone {d} {axis}: set-point agreement {agreement}°"
            );
        }
        let a = field(&analytic, d, &["formation_error_rms_m"]);
        let c = field(&channel, d, &["formation_error_rms_m"]);
        assert!((c - a).abs() < 0.001, "drone {d}: |e| rms {c} m vs {a} m");
    }
    let deviations = |r: &Value| {
        r["events"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|e| e["kind"] != "mocap")
            .count()
    };
    assert_eq!(deviations(&channel), 0, "{:#}", channel["events"]);
}

#[test]
fn a_missing_reference_channel_is_an_input_error_naming_the_topic() {
    let dir = tempfile::tempdir().unwrap();
    let config = channel_config(dir.path(), "");
    let sample = root().join("data/recordings/paper-circle.mcap");
    let out = quadtwin(&[
        "replay",
        sample.to_str().unwrap(),
        "--config",
        config.to_str().unwrap(),
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(3), "{stderr}");
    assert!(stderr.contains("\"/formation/reference\""), "{stderr}");
    assert!(stderr.contains("no such channel"), "{stderr}");
}

#[test]
fn reference_channel_keys_are_checked() {
    let dir = tempfile::tempdir().unwrap();
    let sample = root().join("data/recordings/paper-circle.mcap");
    let config = channel_config(dir.path(), "window_s = -0.5\n");
    let out = quadtwin(&[
        "replay",
        sample.to_str().unwrap(),
        "--config",
        config.to_str().unwrap(),
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(3), "{stderr}");
    assert!(
        stderr.contains("reference.window_s = -0.5: must be > 0"),
        "{stderr}"
    );
    // The simulator keeps its analytic reference.
    let out = quadtwin(&[
        "sim",
        config.to_str().unwrap(),
        "--out",
        dir.path().join("x.mcap").to_str().unwrap(),
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(3), "{stderr}");
    assert!(stderr.contains("reference.kind"), "{stderr}");
}
