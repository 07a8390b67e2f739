//! `quadtwin calibrate` on four more fleets whose firmware differs from the defaults in other
//! ways: stiffer and faster, without Θ̇^d/Θ̈^d feed-forward; ε and a slower feed-forward
//! low-pass, one drone's loop softer than the others'; a heavier, slower-motored vehicle with a
//! slower derivative filter, one drone with 4× the drag; no feed-forward at all, one drone
//! carrying a payload its firmware does not know and another with motors three times slower
//! than the others'. Each is calibrated from the default
//! formation config on one nominal 30 s flight, then replayed; a faulty flight of each is
//! replayed with its calibrated config.

use std::path::Path;

use serde_json::Value;

use crate::support::{quadtwin, read_json, replay_report, root, simulate};

/// One fleet: its firmware (TOML), the mocap-to-acting latency, and the true values of the
/// parameters the report names (ids as in the report).
struct Fleet {
    name: &'static str,
    firmware: &'static str,
    latency_s: f64,
    truth: &'static [(&'static str, f64)],
    feed_forward: &'static str,
    derivatives: &'static str,
    /// A drone whose attitude loop differs from the fleet's, every value it must have of its
    /// own: (drone, id, true value).
    own: &'static [(&'static str, &'static str, f64)],
    /// Drones whose drag/mass differs from the config's 0.05/0.42: (drone, the drag at the
    /// config's 0.42 kg that gives the same drag/mass, N·s/m).
    drag: &'static [(&'static str, f64)],
    /// Drones whose collective thrust per newton commanded differs from 1 (a payload their
    /// firmware's mass does not include): (drone, thrust scale).
    thrust_scale: &'static [(&'static str, f64)],
}

/// The config's drag, N·s/m (the simulated drones fly it unless [`Fleet::drag`] says).
const CONFIG_DRAG_N_S_M: f64 = 0.05;

const FLEETS: [Fleet; 4] = [
    Fleet {
        name: "stiff",
        // No Θ̇^d/Θ̈^d feed-forward in its attitude loop (the base config's cut-off unset).
        firmware: "[attitude]\nk1 = [5.0, 5.5, 1.0]\nk2 = [3.5, 3.8, 1.4]\n\
                   derivatives = \"zero\"\nunset = [\"derivative_cutoff_hz\"]\n\
                   [vehicle]\nmotor_time_constant_s = 0.012\n[estimator]\nvelocity_cutoff_hz = 8.0\n",
        latency_s: 0.0,
        truth: &[
            ("roll_k1_per_eps2", 500.0),
            ("pitch_k1_per_eps2", 550.0),
            ("roll_k2_per_eps", 35.0),
            ("pitch_k2_per_eps", 38.0),
            ("motor_time_constant_s", 0.012),
            ("latency_s", 0.0),
            ("gravity_m_s2", 10.0),
            ("velocity_cutoff_hz", 8.0),
        ],
        feed_forward: "neighbour-commands, low-pass",
        derivatives: "zero",
        own: &[],
        drag: &[],
        thrust_scale: &[],
    },
    Fleet {
        name: "epsilon",
        firmware: "[attitude]\nk1 = [3.2, 3.2, 1.0]\nk2 = [2.2, 2.2, 1.4]\nepsilon = 0.12\n\
                   [vehicle]\nmotor_time_constant_s = 0.025\ngravity_m_s2 = 9.81\n\
                   [controller]\nfeed_forward = { source = \"neighbour-commands\", lowpass_cutoff_hz = 5.0 }\n\
                   [drone.uav3.attitude]\nk1 = [2.2, 2.6, 1.0]\nk2 = [1.8, 2.0, 1.4]\n",
        latency_s: 0.004,
        truth: &[
            ("roll_k1_per_eps2", 222.2),
            ("pitch_k1_per_eps2", 222.2),
            ("roll_k2_per_eps", 18.33),
            ("pitch_k2_per_eps", 18.33),
            ("motor_time_constant_s", 0.025),
            ("latency_s", 0.004),
            ("gravity_m_s2", 9.81),
            ("feed_forward_cutoff_hz", 5.0),
        ],
        feed_forward: "neighbour-commands, low-pass",
        derivatives: "filtered",
        own: &[
            ("uav3", "roll_k1_per_eps2", 152.8),
            ("uav3", "pitch_k1_per_eps2", 180.6),
            ("uav3", "roll_k2_per_eps", 15.0),
            ("uav3", "pitch_k2_per_eps", 16.67),
        ],
        drag: &[],
        thrust_scale: &[],
    },
    Fleet {
        name: "heavy",
        // uav3 has 4× the drag (0.2 N·s/m at the fleet's mass).
        firmware: "[vehicle]\nmotor_time_constant_s = 0.04\ninertia_kg_m2 = [3.0e-3, 3.5e-3, 5.5e-3]\n\
                   [attitude]\nderivative_cutoff_hz = 5.0\n\
                   [drone.uav3.vehicle]\nlinear_drag_n_s_m = 0.2\n",
        latency_s: 0.006,
        truth: &[
            ("roll_k1_per_eps2", 400.0),
            ("pitch_k1_per_eps2", 400.0),
            ("motor_time_constant_s", 0.04),
            ("latency_s", 0.006),
            ("derivative_cutoff_hz", 5.0),
        ],
        feed_forward: "neighbour-commands, low-pass",
        derivatives: "filtered",
        own: &[],
        drag: &[("uav3", 0.2)],
        thrust_scale: &[],
    },
    Fleet {
        name: "no-feed-forward",
        // uav2 carries 22 g its firmware's 0.42 kg does not include: 0.42/0.442 ≈ 0.95; uav3's
        // motors are three times slower than the others'.
        firmware: "[controller]\nfeed_forward = { source = \"zero\" }\n\
                   [vehicle]\nmotor_time_constant_s = 0.01\n\
                   [drone.uav2.vehicle]\nthrust_scale = 0.95\n\
                   [drone.uav3.vehicle]\nmotor_time_constant_s = 0.03\n",
        latency_s: 0.010,
        truth: &[
            ("roll_k2_per_eps", 28.0),
            ("pitch_k2_per_eps", 28.0),
            ("motor_time_constant_s", 0.01),
            ("latency_s", 0.010),
            ("gravity_m_s2", 10.0),
            ("velocity_cutoff_hz", 15.0),
        ],
        feed_forward: "zero",
        derivatives: "filtered",
        own: &[("uav3", "motor_time_constant_s", 0.03)],
        drag: &[],
        thrust_scale: &[("uav2", 0.95)],
    },
];

/// How far a fitted value may be from the truth: relative, or absolute for latency and g.
fn within(id: &str, fitted: f64, truth: f64) -> bool {
    match id {
        "latency_s" => (fitted - truth).abs() <= 0.0015,
        "gravity_m_s2" => (fitted - truth).abs() <= 0.12,
        "motor_time_constant_s" | "velocity_cutoff_hz" => (fitted / truth - 1.0).abs() <= 0.25,
        "linear_drag_n_s_m" => (fitted - truth).abs() <= DRAG_TOLERANCE_N_S_M,
        _ => (fitted / truth - 1.0).abs() <= 0.15,
    }
}

/// How far a fitted drag may be from the truth, N·s/m (a fifth of the config's).
const DRAG_TOLERANCE_N_S_M: f64 = 0.01;
/// How far a fitted thrust scale may be from the truth.
const THRUST_SCALE_TOLERANCE: f64 = 0.01;
/// The per-drone parameters fitted from the translational residual, not the attitude loop.
const TRANSLATIONAL: [&str; 2] = ["linear_drag_n_s_m", "thrust_scale"];

fn worst_rms_deg(report: &Value) -> f64 {
    report["drones"]
        .as_array()
        .unwrap()
        .iter()
        .flat_map(|d| [&d["roll"]["rms_deg"], &d["pitch"]["rms_deg"]])
        .map(|v| v.as_f64().unwrap())
        .fold(0.0, f64::max)
}

/// Flies, calibrates and replays one fleet; returns what went wrong (empty: nothing).
fn check_fleet(fleet: &Fleet, dir: &Path) -> Vec<String> {
    let formation = root().join("data/formation/paper-circle.toml");
    let base = root().join("data/scenarios/paper-circle.toml");
    let scenario = dir.join(format!("{}.toml", fleet.name));
    let extends = |p: &Path| format!("extends = {:?}\n", p.display().to_string());
    std::fs::write(
        &scenario,
        format!(
            "{}{}[mocap]\nlatency_s = {}\n",
            extends(&base),
            fleet.firmware,
            fleet.latency_s
        ),
    )
    .unwrap();
    let flight = dir.join(format!("{}.mcap", fleet.name));
    simulate(&scenario, &flight, &[]);
    let calibrated = dir.join(format!("{}.calibrated.toml", fleet.name));
    let calib = dir.join(format!("{}.calib.json", fleet.name));
    let out = quadtwin(&[
        "calibrate",
        flight.to_str().unwrap(),
        "--config",
        formation.to_str().unwrap(),
        "--out",
        calibrated.to_str().unwrap(),
        "--report",
        calib.to_str().unwrap(),
        // One core, as every other test: the live tests beside it measure time.
        "--jobs",
        "1",
    ]);
    if !out.status.success() {
        return vec![format!(
            "{}: {}",
            fleet.name,
            String::from_utf8_lossy(&out.stderr)
        )];
    }
    let mut wrong = Vec::new();
    let report = read_json(&calib);
    for &(id, truth) in fleet.truth {
        let p = report["parameters"]
            .as_array()
            .unwrap()
            .iter()
            .find(|p| p["id"] == id)
            .unwrap_or_else(|| panic!("{}: no {id}", fleet.name));
        let fitted = p["value"].as_f64().unwrap();
        // A parameter the flight does not pin down may stay at its prior (and say so).
        if p["identified"] == true && !within(id, fitted, truth) {
            wrong.push(format!("{}: {id} {fitted} (true {truth})", fleet.name));
        }
    }
    wrong.extend(check_own_gains(fleet, &report));
    wrong.extend(check_drag(fleet, &report));
    wrong.extend(check_thrust_scale(fleet, &report));
    wrong.extend(check_payload_line(
        fleet,
        &String::from_utf8_lossy(&out.stdout),
    ));
    let chosen = report["feed_forward"].as_str().unwrap();
    if !chosen.starts_with(fleet.feed_forward) {
        wrong.push(format!("{}: feed-forward {chosen}", fleet.name));
    }
    let mode = report["derivatives"].as_str().unwrap();
    if !mode.starts_with(fleet.derivatives) {
        wrong.push(format!("{}: Θ̇^d/Θ̈^d {mode}", fleet.name));
    }
    let truth_config = dir.join(format!("{}.truth.toml", fleet.name));
    std::fs::write(
        &truth_config,
        format!(
            "{}{}[twin]\nlatency_s = {}\n",
            extends(&formation),
            fleet.firmware,
            fleet.latency_s
        ),
    )
    .unwrap();
    let (_, after) = replay_report(&flight, &["--config", calibrated.to_str().unwrap()]);
    let (_, truth) = replay_report(&flight, &["--config", truth_config.to_str().unwrap()]);
    let deviations = after["events"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|e| e["kind"] == "deviation")
        .count();
    if deviations > 0 {
        wrong.push(format!(
            "{}: {deviations} deviations after calibration",
            fleet.name
        ));
    }
    if let Some(e) = after["events"]
        .as_array()
        .unwrap()
        .iter()
        .find(|e| e["kind"] == "disturbance")
    {
        wrong.push(format!("{}: false disturbance {e}", fleet.name));
    }
    if !fleet.drag.is_empty() {
        wrong.extend(check_translational(fleet, &flight, &report));
    }
    let (a, t) = (worst_rms_deg(&after), worst_rms_deg(&truth));
    if a > 1.5 * t {
        wrong.push(format!(
            "{}: residual RMS {a:.3}° vs {t:.3}° with the truth",
            fleet.name
        ));
    }
    wrong.extend(check_faults(fleet, dir, &scenario, &calibrated));
    wrong
}

/// The drones' own gains: the drone that differs has its own, recovered, and is not excluded;
/// a drone that does not differ has none.
fn check_own_gains(fleet: &Fleet, report: &Value) -> Vec<String> {
    let mut wrong = Vec::new();
    let own: Vec<&Value> = report["parameters"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|p| !p["drone"].is_null() && !TRANSLATIONAL.contains(&p["id"].as_str().unwrap()))
        .collect();
    for &(drone, id, truth) in fleet.own {
        match own.iter().find(|p| p["drone"] == drone && p["id"] == id) {
            Some(p) if within(id, p["value"].as_f64().unwrap(), truth) => {}
            other => wrong.push(format!("{}: {drone}'s own {id}: {other:?}", fleet.name)),
        }
    }
    for p in own {
        if !fleet
            .own
            .iter()
            .any(|&(d, id, _)| p["drone"] == d && p["id"] == id)
        {
            wrong.push(format!(
                "{}: a value of its own where none differs: {p}",
                fleet.name
            ));
        }
    }
    for d in report["drones"].as_array().unwrap() {
        let differs = fleet.own.iter().any(|&(name, _, _)| d["name"] == name);
        if d["own_loop"] != differs || !d["excluded"].is_null() {
            wrong.push(format!("{}: {d}", fleet.name));
        }
    }
    wrong
}

/// Every drone's drag identified at the drag/mass it flies, within [`DRAG_TOLERANCE_N_S_M`].
fn check_drag(fleet: &Fleet, report: &Value) -> Vec<String> {
    let mut wrong = Vec::new();
    for d in report["drones"].as_array().unwrap() {
        let name = d["name"].as_str().unwrap();
        let truth = fleet
            .drag
            .iter()
            .find(|(n, _)| *n == name)
            .map_or(CONFIG_DRAG_N_S_M, |&(_, v)| v);
        let fitted = report["parameters"]
            .as_array()
            .unwrap()
            .iter()
            .find(|p| p["drone"] == name && p["id"] == "linear_drag_n_s_m");
        match fitted {
            Some(p)
                if p["identified"] == true
                    && within("linear_drag_n_s_m", p["value"].as_f64().unwrap(), truth) => {}
            other => wrong.push(format!(
                "{}: {name}'s drag {other:?} (true {truth})",
                fleet.name
            )),
        }
    }
    wrong
}

/// Every drone's thrust scale: the one that carries a payload identified within
/// [`THRUST_SCALE_TOLERANCE`], its along-body-z estimate at least halved; the others within
/// it of 1 (kept at the prior).
fn check_thrust_scale(fleet: &Fleet, report: &Value) -> Vec<String> {
    let mut wrong = Vec::new();
    for d in report["drones"].as_array().unwrap() {
        let name = d["name"].as_str().unwrap();
        let truth = fleet
            .thrust_scale
            .iter()
            .find(|(n, _)| *n == name)
            .map(|&(_, s)| s);
        let fitted = report["parameters"]
            .as_array()
            .unwrap()
            .iter()
            .find(|p| p["drone"] == name && p["id"] == "thrust_scale");
        let Some(p) = fitted else {
            wrong.push(format!("{}: {name} has no thrust_scale", fleet.name));
            continue;
        };
        let value = p["value"].as_f64().unwrap();
        let [before, after] = [
            d["thrust_error_rms_before_n"].as_f64().unwrap(),
            d["thrust_error_rms_after_n"].as_f64().unwrap(),
        ];
        let right = match truth {
            Some(s) => {
                p["identified"] == true
                    && (value - s).abs() <= THRUST_SCALE_TOLERANCE
                    && after < 0.5 * before
            }
            None => (value - 1.0).abs() <= THRUST_SCALE_TOLERANCE,
        };
        if !right {
            wrong.push(format!(
                "{}: {name}'s thrust scale {p} (true {truth:?}); along body z {before:.4} → \
                 {after:.4} N",
                fleet.name
            ));
        }
    }
    wrong
}

/// The terminal summary reads each thrust scale as the payload that gives it, within 5 g
/// (m (1/s − 1) at the config's 0.42 kg).
fn check_payload_line(fleet: &Fleet, summary: &str) -> Vec<String> {
    let mut wrong = Vec::new();
    for &(drone, scale) in fleet.thrust_scale {
        let grams = 420.0 * (1.0 / scale - 1.0);
        let prefix = format!("{drone}: as if it carried ");
        let said = summary
            .lines()
            .find_map(|l| l.split_once(&prefix))
            .and_then(|(_, rest)| rest.split(' ').next()?.parse::<f64>().ok());
        if !said.is_some_and(|g| (g - grams).abs() <= 5.0) {
            wrong.push(format!(
                "{}: {drone}'s payload {said:?} g (true {grams:.0}): {summary}",
                fleet.name
            ));
        }
    }
    wrong
}

/// A fleet with a drone whose drag/mass differs: the config's raises a false external force on
/// it; with the calibrated config its external-force estimate (the translational residual) is
/// within 1.5× of the other drones', whose calibrated twin has the true values (their drag is
/// the config's; the fleet's lag, g and velocity cut-off recovered: asserted above).
fn check_translational(fleet: &Fleet, flight: &Path, report: &Value) -> Vec<String> {
    let mut wrong = Vec::new();
    let formation = root().join("data/formation/paper-circle.toml");
    let (_, given) = replay_report(flight, &["--config", formation.to_str().unwrap()]);
    let drones = report["drones"].as_array().unwrap();
    let odd = |d: &Value| fleet.drag.iter().any(|&(name, _)| d["name"] == name);
    let mut others: Vec<f64> = drones
        .iter()
        .filter(|d| !odd(d))
        .map(|d| d["disturbance_rms_after_n"].as_f64().unwrap())
        .collect();
    others.sort_by(f64::total_cmp);
    let reference = others[others.len() / 2];
    for d in drones.iter().filter(|d| odd(d)) {
        let pushed = given["events"]
            .as_array()
            .unwrap()
            .iter()
            .any(|e| e["kind"] == "disturbance" && e["drone"] == d["name"]);
        let (before, after) = (
            d["disturbance_rms_before_n"].as_f64().unwrap(),
            d["disturbance_rms_after_n"].as_f64().unwrap(),
        );
        if !pushed || after > 1.5 * reference || before < 1.5 * after {
            wrong.push(format!(
                "{}: {}: a false external force with the config's drag: {pushed}; \
                 external-force RMS {before:.4} → {after:.4} N, the others' {reference:.4} N",
                fleet.name, d["name"]
            ));
        }
    }
    wrong
}

/// The faults every fleet flies: (drone, fault TOML, its start s, the time it must be flagged
/// within, s). A thrust loss kicks the attitude at once. A degraded loop shows only as the drone
/// manoeuvres, its residual growing at a few degrees per second: with the threshold the
/// calibration advises (3× the healthy p99, ~0.4°; its residuals are ~10× smaller than with the
/// defaults) it is flagged within 0.08–0.22 s — the heavier, slower vehicle's the latest
/// (0.26 s at the 0.5° the calibration advised before; 0.33 s with the true parameters and the
/// default threshold on the bundled faulty sample).
const FAULTS: [(&str, &str, f64, f64); 2] = [
    (
        "uav2",
        "kind = \"motor-thrust-loss\"\nstart_s = 12.0\nend_s = 15.0\nmotor = 1\nloss_fraction = 0.5\n",
        12.0,
        0.25,
    ),
    (
        "uav4",
        "kind = \"attitude-gain-degradation\"\nstart_s = 20.0\nend_s = 23.0\nfactor = 0.08\n",
        20.0,
        0.25,
    ),
];

/// A faulty flight of the same fleet replayed with its calibrated config: each fault flagged
/// on its drone in time, nothing on the healthy drones.
fn check_faults(fleet: &Fleet, dir: &Path, scenario: &Path, calibrated: &Path) -> Vec<String> {
    let faulty = dir.join(format!("{}.faulty.toml", fleet.name));
    let mut text = format!("extends = {:?}\n", scenario.display().to_string());
    for (drone, fault, _, _) in FAULTS {
        text += &format!("[[faults]]\ndrone = {drone:?}\n{fault}");
    }
    std::fs::write(&faulty, text).unwrap();
    let flight = dir.join(format!("{}.faulty.mcap", fleet.name));
    simulate(&faulty, &flight, &[]);
    let (_, report) = replay_report(&flight, &["--config", calibrated.to_str().unwrap()]);
    let deviations: Vec<&Value> = report["events"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|e| e["kind"] == "deviation")
        .collect();
    let mut wrong = Vec::new();
    for (drone, _, start_s, within_s) in FAULTS {
        let first = deviations
            .iter()
            .filter(|e| e["drone"] == drone)
            .map(|e| e["start_s"].as_f64().unwrap())
            .fold(f64::INFINITY, f64::min);
        if !(start_s..=start_s + within_s).contains(&first) {
            wrong.push(format!(
                "{}: {drone}'s fault flagged at {first} s",
                fleet.name
            ));
        }
    }
    for e in deviations
        .iter()
        .filter(|e| e["drone"] == "uav1" || e["drone"] == "uav3")
    {
        wrong.push(format!("{}: false deviation {e}", fleet.name));
    }
    wrong
}

#[test]
fn four_more_firmwares_are_calibrated_from_the_defaults_and_then_flag_their_faults() {
    let _one_at_a_time = crate::support::timing_lock();
    let dir = tempfile::tempdir().unwrap();
    // One after the other: a test takes one core, the live tests beside it measure time.
    let wrong: Vec<String> = FLEETS
        .iter()
        .flat_map(|fleet| check_fleet(fleet, dir.path()))
        .collect();
    assert!(wrong.is_empty(), "{wrong:#?}");
}
