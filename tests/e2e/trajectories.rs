//! Reference trajectories as labs fly them: each kind of `data/scenarios/` flown by the
//! simulator and replayed with the same file as the twin's config, a sampled table of an
//! analytic circle against the circle itself, where `reference.start = "auto"` is refused, and
//! malformed trajectory files.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use serde_json::Value;

use crate::support::{quadtwin, replay_report, scenario, simulate};

/// Mocap rate of these flights (the paper's 240 Hz would double the replay time).
const RATE_HZ: &str = "120";

/// Where the flights of this module are kept for the whole test run.
fn flights_dir() -> &'static Path {
    static DIR: OnceLock<tempfile::TempDir> = OnceLock::new();
    DIR.get_or_init(|| tempfile::tempdir().unwrap()).path()
}

/// Simulates `scenario_path` once (per name) at [`RATE_HZ`].
fn flight(name: &str, scenario_path: &Path, cell: &'static OnceLock<PathBuf>) -> &'static Path {
    cell.get_or_init(|| {
        let out = flights_dir().join(format!("{name}.mcap"));
        simulate(
            scenario_path,
            &out,
            &["--mocap-rate-hz", RATE_HZ, "--truth-every", "16"],
        );
        out
    })
}

fn circle_stop_flight() -> &'static Path {
    static CELL: OnceLock<PathBuf> = OnceLock::new();
    flight("circle-stop", &scenario("circle-stop.toml"), &CELL)
}

/// Events other than mocap events (deviations, disturbances).
fn false_alarms(report: &Value) -> Vec<Value> {
    report["events"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|e| e["kind"] != "mocap")
        .cloned()
        .collect()
}

fn rms(report: &Value, drone: usize, axis: &str) -> f64 {
    report["drones"][drone][axis]["rms_deg"].as_f64().unwrap()
}

fn assert_nominal(name: &str, report: &Value) {
    assert_eq!(false_alarms(report), Vec::<Value>::new(), "{name}");
    for d in 0..4 {
        for axis in ["roll", "pitch"] {
            let r = rms(report, d, axis);
            let max = report["drones"][d][axis]["max_deg"].as_f64().unwrap();
            assert!(
                r < 0.3 && max < 1.0,
                "{name}: drone {d} {axis}: {r}° rms, {max}° max"
            );
        }
    }
}

#[test]
fn every_reference_kind_replays_with_its_own_config_without_false_deviation() {
    static FIGURE8: OnceLock<PathBuf> = OnceLock::new();
    static TABLE: OnceLock<PathBuf> = OnceLock::new();
    static CRAZYSWARM: OnceLock<PathBuf> = OnceLock::new();
    static SEGMENTS: OnceLock<PathBuf> = OnceLock::new();
    let kinds: [(&str, &Path); 5] = [
        ("circle-stop", circle_stop_flight()),
        (
            "figure8",
            flight("figure8", &scenario("figure8.toml"), &FIGURE8),
        ),
        (
            "circle-stop-table",
            flight("table", &scenario("circle-stop-table.toml"), &TABLE),
        ),
        (
            "figure8-crazyswarm",
            flight(
                "crazyswarm",
                &scenario("figure8-crazyswarm.toml"),
                &CRAZYSWARM,
            ),
        ),
        (
            "segments",
            flight("segments", &scenario("segments.toml"), &SEGMENTS),
        ),
    ];
    for (name, path) in kinds {
        let config = scenario(&format!("{name}.toml"));
        let (_, report) = replay_report(path, &["--config", config.to_str().unwrap()]);
        assert_nominal(name, &report);
        // The drones did move: the formation flew its trajectory, not a point.
        let frames = report["frames"].as_u64().unwrap();
        assert!(frames > 1700, "{name}: {frames} frames");
    }
}

#[test]
fn a_sampled_table_of_the_circle_replays_its_flight_within_0_1_deg_rms_of_the_analytic_circle() {
    let flight = circle_stop_flight();
    let analytic = scenario("circle-stop.toml");
    let table = scenario("circle-stop-table.toml");
    let (_, a) = replay_report(flight, &["--config", analytic.to_str().unwrap()]);
    let (_, t) = replay_report(flight, &["--config", table.to_str().unwrap()]);
    assert_nominal("table config", &t);
    for d in 0..4 {
        for axis in ["roll", "pitch"] {
            let (ra, rt) = (rms(&a, d, axis), rms(&t, d, axis));
            assert!(
                (ra - rt).abs() < 0.1,
                "drone {d} {axis}: table {rt}° vs analytic {ra}°"
            );
        }
        let e = |r: &Value| r["drones"][d]["formation_error_rms_m"].as_f64().unwrap();
        assert!(
            (e(&a) - e(&t)).abs() < 0.002,
            "drone {d}: |e| {} vs {}",
            e(&t),
            e(&a)
        );
    }
}

/// A config: circle-stop's circle with `start` (a TOML value) after `extends`.
fn circle_with_start(dir: &Path, name: &str, start: &str, duration_s: f64) -> PathBuf {
    let path = dir.join(name);
    let base = scenario("paper-circle.toml");
    std::fs::write(
        &path,
        format!(
            "extends = {:?}\n[sim]\nduration_s = {duration_s}\n[reference]\nkind = \"circle\"\n\
             radius_m = 2.0\nspeed_m_s = 2.7\nramp_s = 4.0\nstart_s = 0.0\nstop_s = 9.0\n\
             ramp_down_s = 3.0\nstart = {start}\n",
            base.to_str().unwrap()
        ),
    )
    .unwrap();
    path
}

#[test]
fn malformed_trajectory_files_exit_3_naming_line_and_column() {
    let dir = tempfile::tempdir().unwrap();
    let cases = [
        (
            "table",
            "t,x,y\n0,0,0\n0.1,0,0\n0.05,0,0\n",
            "line 4, column 1",
        ),
        ("table", "t,x,y\n0,0,0\n0.1,NaN,0\n", "line 3, column 2"),
        ("table", "t,x,y\n0,0,0\n0.1,0\n", "line 3, column 3"),
        (
            "polynomial",
            &format!("{}\n-1{}\n", polynomial_header(), ",0".repeat(32)),
            "line 2, column 1",
        ),
    ];
    for (k, (kind, text, expected)) in cases.iter().enumerate() {
        let file = dir.path().join(format!("bad{k}.csv"));
        std::fs::write(&file, text).unwrap();
        let config = dir.path().join(format!("bad{k}.toml"));
        std::fs::write(
            &config,
            format!(
                "extends = {:?}\n[reference]\nkind = \"{kind}\"\nfile = \"bad{k}.csv\"\n",
                scenario("paper-circle.toml").to_str().unwrap()
            ),
        )
        .unwrap();
        for command in [
            &["check", config.to_str().unwrap()][..],
            &[
                "replay",
                "data/recordings/paper-circle.mcap",
                "--config",
                config.to_str().unwrap(),
            ],
        ] {
            let out = quadtwin(command);
            let stderr = String::from_utf8_lossy(&out.stderr);
            assert_eq!(out.status.code(), Some(3), "{command:?}: {stderr}");
            assert!(
                stderr.contains(expected) && stderr.contains(&format!("bad{k}.csv")),
                "{command:?}: {stderr}"
            );
            assert!(!stderr.contains("panicked"), "{stderr}");
        }
    }
}

fn polynomial_header() -> String {
    let mut names = vec!["Duration".to_owned()];
    for axis in ["x", "y", "z", "yaw"] {
        names.extend((0..8).map(|k| format!("{axis}^{k}")));
    }
    names.join(",")
}

#[test]
fn auto_start_is_refused_by_the_simulator_and_by_live_with_what_to_do() {
    let dir = tempfile::tempdir().unwrap();
    let auto = circle_with_start(dir.path(), "auto.toml", "\"auto\"", 5.0);
    let out = quadtwin(&["check", auto.to_str().unwrap()]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(3), "{stderr}");
    assert!(
        stderr.contains("reference.start") && stderr.contains("offset_s"),
        "{stderr}"
    );
    let out = quadtwin(&[
        "live",
        "--config",
        auto.to_str().unwrap(),
        "--duration-s",
        "1",
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(3), "{stderr}");
    assert!(
        stderr.contains("\"auto\"") && stderr.contains("offset_s"),
        "{stderr}"
    );
}
