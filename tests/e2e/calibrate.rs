//! `quadtwin calibrate`: a formation config with the default vehicle and firmware values,
//! calibrated on a nominal flight of drones whose firmware differs, then replayed with the
//! calibrated config; flights that cannot identify anything; a drone with a fault.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use serde_json::Value;

use crate::support::{
    assert_rrd_verifies, quadtwin, read_json, replay_report, root as workspace_root, rows,
    rrd_entities, simulate,
};

/// The firmware of the simulated fleet (`data/firmware/firmware-a.toml`, which the calibration
/// bench flies too): every value differs from the formation config's.
const FIRMWARE: &str = include_str!("../../data/firmware/firmware-a.toml");
/// k1Θ/ε², k2Θ/ε of roll and pitch (ε = 0.1), and the latency the mocap adds.
const TRUE_K1_PER_EPS2: [f64; 2] = [250.0, 300.0];
const TRUE_K2_PER_EPS: [f64; 2] = [20.0, 24.0];
const TRUE_LATENCY_S: f64 = 0.009;

fn formation_config() -> PathBuf {
    workspace_root().join("data/formation/paper-circle.toml")
}

fn dir() -> &'static Path {
    static DIR: OnceLock<tempfile::TempDir> = OnceLock::new();
    DIR.get_or_init(|| tempfile::tempdir().unwrap()).path()
}

/// Writes a scenario of the paper's circle flown with [`FIRMWARE`] plus `extra`.
fn scenario(name: &str, extra: &str) -> PathBuf {
    let path = dir().join(format!("{name}.toml"));
    let base = workspace_root().join("data/scenarios/paper-circle.toml");
    std::fs::write(
        &path,
        format!(
            "extends = {:?}\nname = {name:?}\n{FIRMWARE}\n[mocap]\nlatency_s = {TRUE_LATENCY_S}\n{extra}",
            base.display().to_string()
        ),
    )
    .unwrap();
    path
}

/// The nominal flight (30 s), shared.
fn nominal_flight() -> &'static Path {
    static FLIGHT: OnceLock<PathBuf> = OnceLock::new();
    FLIGHT.get_or_init(|| {
        let out = dir().join("nominal.mcap");
        simulate(&scenario("nominal", ""), &out, &[]);
        out
    })
}

/// Calibrates `flight`; returns the exit status, stdout+stderr, the config and report paths.
fn calibrate(flight: &Path, name: &str) -> (std::process::Output, PathBuf, PathBuf) {
    calibrate_with(flight, name, &[])
}

/// [`calibrate`] with more arguments.
fn calibrate_with(
    flight: &Path,
    name: &str,
    more: &[&str],
) -> (std::process::Output, PathBuf, PathBuf) {
    let out = dir().join(format!("{name}.calibrated.toml"));
    let report = dir().join(format!("{name}.calib.json"));
    let config = formation_config();
    let mut args = vec![
        "calibrate",
        flight.to_str().unwrap(),
        "--config",
        config.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--report",
        report.to_str().unwrap(),
        // One core, as every other test: the live tests beside it measure time.
        "--jobs",
        "1",
    ];
    args.extend_from_slice(more);
    let output = quadtwin(&args);
    (output, out, report)
}

fn parameter(report: &Value, id: &str) -> f64 {
    report["parameters"]
        .as_array()
        .unwrap()
        .iter()
        .find(|p| p["id"] == id)
        .unwrap_or_else(|| panic!("no parameter {id} in {report}"))["value"]
        .as_f64()
        .unwrap()
}

fn deviations(report: &Value) -> usize {
    report["events"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|e| e["kind"] == "deviation")
        .count()
}

fn worst_rms_deg(report: &Value) -> f64 {
    report["drones"]
        .as_array()
        .unwrap()
        .iter()
        .flat_map(|d| {
            [
                d["roll"]["rms_deg"].as_f64(),
                d["pitch"]["rms_deg"].as_f64(),
            ]
        })
        .map(Option::unwrap)
        .fold(0.0, f64::max)
}

#[test]
fn a_default_config_calibrated_on_a_nominal_flight_recovers_the_firmware_and_fits_as_well_as_the_truth()
 {
    let _one_at_a_time = crate::support::timing_lock();
    let flight = nominal_flight();
    let rrd = dir().join("calib.rrd");
    let (output, calibrated, report) =
        calibrate_with(flight, "nominal", &["--save", rrd.to_str().unwrap()]);
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&output.stdout),
        String::from_utf8_lossy(&output.stderr)
    );
    assert!(output.status.success(), "{text}");
    let report = read_json(&report);
    for (axis, name) in ["roll", "pitch"].iter().enumerate() {
        let k1 = parameter(&report, &format!("{name}_k1_per_eps2"));
        let k2 = parameter(&report, &format!("{name}_k2_per_eps"));
        assert!(
            (k1 / TRUE_K1_PER_EPS2[axis] - 1.0).abs() < 0.10,
            "{name} k1/ε² {k1}"
        );
        assert!(
            (k2 / TRUE_K2_PER_EPS[axis] - 1.0).abs() < 0.10,
            "{name} k2/ε {k2}"
        );
    }
    let latency = parameter(&report, "latency_s");
    assert!(
        (latency - TRUE_LATENCY_S).abs() < 0.0015,
        "latency {latency}"
    );
    let g = parameter(&report, "gravity_m_s2");
    assert!((g - 9.81).abs() < 0.1, "g {g}");
    let lag = parameter(&report, "motor_time_constant_s");
    assert!((lag / 0.035 - 1.0).abs() < 0.25, "motor lag {lag}");

    // The calibrated config extends the formation config and says what was fitted.
    let written = std::fs::read_to_string(&calibrated).unwrap();
    assert!(written.contains("extends = "), "{written}");
    assert!(
        written.contains("# Calibrated by `quadtwin calibrate`"),
        "{written}"
    );
    // The residuals are ~10× smaller now: the threshold advised for them is written, and the
    // replay below raises no false deviation with it.
    let advised_deg = report["threshold"]["value_deg"].as_f64().unwrap();
    // 3× the healthy p99 (~0.14°), at least 0.4°.
    assert!((0.4..1.0).contains(&advised_deg), "{report}");
    assert!(written.contains("threshold_deg = "), "{written}");
    assert_eq!(
        report["derivatives"]
            .as_str()
            .map(|d| d.starts_with("filtered")),
        Some(true)
    );

    // The residuals before and after, per drone and axis, on the flight timeline.
    assert_rrd_verifies(&rrd);
    let entities = rrd_entities(&rrd);
    for drone in ["uav1", "uav4"] {
        let path = format!("/calibration/flight1/{drone}/pitch");
        assert!(rows(&entities, &path) > 5000, "{path}: {}", entities[&path]);
        let instances = entities[&path]["instances"]["Scalars:scalars"].as_u64();
        assert_eq!(
            instances,
            Some(2 * rows(&entities, &path)),
            "before and after"
        );
    }

    let formation = formation_config();
    let (_, before) = replay_report(flight, &["--config", formation.to_str().unwrap()]);
    let (_, after) = replay_report(flight, &["--config", calibrated.to_str().unwrap()]);
    let truth_config = dir().join("truth.toml");
    std::fs::write(
        &truth_config,
        format!(
            "extends = {:?}\n{FIRMWARE}\n[twin]\nlatency_s = {TRUE_LATENCY_S}\n",
            formation.display().to_string()
        ),
    )
    .unwrap();
    let (_, truth) = replay_report(flight, &["--config", truth_config.to_str().unwrap()]);
    assert_eq!(deviations(&after), 0, "{after}");
    let (b, a, t) = (
        worst_rms_deg(&before),
        worst_rms_deg(&after),
        worst_rms_deg(&truth),
    );
    assert!(
        b > 3.0 * a,
        "the defaults should be visibly off: {b}° vs {a}°"
    );
    assert!(a <= 1.5 * t, "calibrated {a}° vs true parameters {t}°");
}

#[test]
fn a_flight_too_short_or_without_motion_is_refused_and_writes_no_config() {
    let _one_at_a_time = crate::support::timing_lock();
    let short = dir().join("short.mcap");
    simulate(&scenario("short", ""), &short, &["--duration-s", "6"]);
    let (output, out, _) = calibrate(&short, "short");
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(3), "{stderr}");
    assert!(stderr.contains("too little flight"), "{stderr}");
    assert!(!out.exists());

    let hover = dir().join("hover.mcap");
    let hover_scenario = scenario(
        "hover",
        "[reference]\nkind = \"fixed\"\npoint_m = [0.0, 0.0]\n",
    );
    simulate(&hover_scenario, &hover, &["--duration-s", "15"]);
    let (output, out, _) = calibrate(&hover, "hover");
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(3), "{stderr}");
    assert!(stderr.contains("no motion"), "{stderr}");
    assert!(!out.exists());
}

#[test]
fn a_drone_with_a_fault_is_excluded_from_the_fleet_parameters_not_fitted_away() {
    let _one_at_a_time = crate::support::timing_lock();
    let faulty = dir().join("faulty.mcap");
    let fault = "[[faults]]\ndrone = \"uav3\"\nkind = \"motor-thrust-loss\"\n\
                 start_s = 12.0\nend_s = 18.0\nmotor = 1\nloss_fraction = 0.5\n";
    simulate(&scenario("faulty", fault), &faulty, &[]);
    let (output, _, report) = calibrate(&faulty, "faulty");
    let text = String::from_utf8_lossy(&output.stdout);
    assert!(
        output.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&output.stderr)
    );
    assert!(text.contains("does not look nominal"), "{text}");
    let report = read_json(&report);
    for d in report["drones"].as_array().unwrap() {
        let excluded = !d["excluded"].is_null();
        assert_eq!(excluded, d["name"] == "uav3", "{d}");
    }
    for (axis, name) in ["roll", "pitch"].iter().enumerate() {
        let k1 = parameter(&report, &format!("{name}_k1_per_eps2"));
        assert!(
            (k1 / TRUE_K1_PER_EPS2[axis] - 1.0).abs() < 0.10,
            "{name} k1/ε² {k1}"
        );
    }
}
