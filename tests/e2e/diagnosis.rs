//! What each deviation is: the faulty bundled sample's faults (a 50 % thrust loss of uav2's
//! rotor 1, uav4's attitude-loop gain at 8 %) diagnosed in the report; the gust and the mocap
//! events keep their own kind; the residual each diagnosis explains is in the .rrd beside the
//! measured one. Short simulated flights: a payload diagnosed as a payload, rotors at a lowered
//! limit as saturation.

use serde_json::Value;

use crate::support::{events_of_kind, replay_report, root, rows, rrd_entities};

fn events<'a>(report: &'a Value, kind: &str, drone: &str) -> Vec<&'a Value> {
    let mut of_kind = events_of_kind(report, kind);
    of_kind.retain(|e| e["drone"] == drone);
    of_kind
}

#[test]
fn the_faulty_samples_deviations_are_diagnosed_as_their_faults_and_other_events_keep_their_kind() {
    let sample = root().join("data/recordings/paper-circle-faults.mcap");
    let dir = tempfile::tempdir().unwrap();
    let junit = dir.path().join("junit.xml");
    let rrd = dir.path().join("faults.rrd");
    let (stdout, report) = replay_report(
        &sample,
        &[
            "--junit",
            junit.to_str().unwrap(),
            "--save",
            rrd.to_str().unwrap(),
        ],
    );
    let junit = std::fs::read_to_string(&junit).unwrap();
    assert!(junit.contains("diagnosis: rotor 1 lost"), "{junit}");

    let uav2 = events(&report, "deviation", "uav2");
    assert!(!uav2.is_empty(), "{report}");
    for e in &uav2 {
        let best = &e["diagnosis"]["best"];
        assert_eq!(best["kind"], "rotor-thrust-loss", "{e}");
        assert_eq!(best["rotor"], 1, "{e}");
        let loss = best["loss_fraction"].as_f64().unwrap();
        assert!((loss / 0.5 - 1.0).abs() <= 0.3, "loss {loss}: {e}");
        assert!(e["text"].as_str().unwrap().contains("rotor 1 lost"), "{e}");
    }
    assert!(stdout.contains("diagnosis: rotor 1 lost"), "{stdout}");

    // The residual the diagnosis explains is plotted beside the measured one, over the
    // windows it fitted (the episode's last 4 s at most).
    let entities = rrd_entities(&rrd);
    let explained = &entities["/plots/uav2/residual/diagnosis"];
    assert!(
        rows(&entities, "/plots/uav2/residual/diagnosis") > 10,
        "{explained}"
    );
    let span = explained["flight_time_s"].as_array().unwrap();
    let first_start = uav2[0]["start_s"].as_f64().unwrap();
    let last_end = uav2.last().unwrap()["end_s"].as_f64().unwrap();
    assert!(
        span[0].as_f64().unwrap() >= first_start - 4.6,
        "{explained}"
    );
    assert!(span[1].as_f64().unwrap() <= last_end + 0.01, "{explained}");
    assert!(entities.get("/plots/uav1/residual/diagnosis").is_none());

    // The gain degradation: the episode's last deviation, with the most of the fault seen.
    let uav4 = events(&report, "deviation", "uav4");
    let last = uav4.last().unwrap_or_else(|| panic!("{report}"));
    let best = &last["diagnosis"]["best"];
    assert_eq!(best["kind"], "attitude-gain-degradation", "{last}");
    let gain = best["gain_factor"].as_f64().unwrap();
    assert!((gain / 0.08 - 1.0).abs() <= 0.3, "gain {gain}: {last}");

    // The gust stays an external force and the mocap events mocap events: not diagnosed.
    let gust = events(&report, "disturbance", "uav3");
    assert!(!gust.is_empty(), "{report}");
    let others = report["events"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|e| e["kind"] != "deviation");
    for e in others {
        assert!(e.get("diagnosis").is_none(), "{e}");
    }
    assert!(events(&report, "deviation", "uav3").is_empty(), "{report}");
    assert!(events(&report, "deviation", "uav1").is_empty(), "{report}");
}

/// A soft attitude loop (ω_n = 10 rad/s) and an altitude loop that can carry a payload, for the
/// simulated drones and the twin alike.
const SOFT_FIRMWARE: &str = "[attitude]\nk1 = [1.0, 1.0, 1.0]\nk2 = [1.4, 1.4, 1.4]\nepsilon = 0.1\n\
    derivatives = \"filtered\"\nderivative_cutoff_hz = 8.0\n\
    [altitude]\nk1 = 4.0\nk2 = 3.0\nbound_m_s2 = 3.0\ntarget_m = 1.0\n";

/// Simulates the paper's circle for `duration_s` with `extra` TOML (firmware, faults) and
/// replays it with `twin` TOML over the formation file; returns the report.
fn simulate_and_replay(extra: &str, duration_s: f64, twin: &str) -> Value {
    let dir = tempfile::tempdir().unwrap();
    let write = |name: &str, base: &str, body: String| {
        let path = dir.path().join(name);
        let text = format!("extends = {:?}\n{body}", root().join(base));
        std::fs::write(&path, text).unwrap();
        path
    };
    let sim =
        format!("{extra}[sim]\nduration_s = {duration_s}\nphysics_rate_hz = 1000.0\nseed = 3\n");
    let scenario = write("sim.toml", "data/scenarios/paper-circle.toml", sim);
    let config = write(
        "twin.toml",
        "data/formation/paper-circle.toml",
        twin.to_owned(),
    );
    let flight = dir.path().join("flight.mcap");
    crate::support::simulate(&scenario, &flight, &[]);
    replay_report(&flight, &["--config", config.to_str().unwrap()]).1
}

#[test]
fn a_payload_is_diagnosed_as_a_payload_with_its_inertia_and_mass() {
    let fault = "[[faults]]\ndrone = \"uav2\"\nkind = \"payload\"\nstart_s = 6.0\nend_s = 12.0\n\
        added_mass_kg = 0.12\ninertia_factor = 3.0\n";
    let report = simulate_and_replay(
        &format!("{SOFT_FIRMWARE}{fault}"),
        12.0,
        &format!("{SOFT_FIRMWARE}[twin]\nthreshold_deg = 0.5\n"),
    );
    let uav2 = events(&report, "deviation", "uav2");
    assert!(!uav2.is_empty(), "{report}");
    for e in &uav2 {
        assert!(e["start_s"].as_f64().unwrap() >= 6.0, "{e}");
        let best = &e["diagnosis"]["best"];
        assert_eq!(best["kind"], "payload", "{e}");
        let factor = best["inertia_factor"].as_f64().unwrap();
        assert!((factor / 3.0 - 1.0).abs() <= 0.3, "inertia ×{factor}: {e}");
        let mass = best["added_mass_kg"].as_f64().unwrap();
        assert!((mass / 0.12 - 1.0).abs() <= 0.3, "+{mass} kg: {e}");
        assert!(
            e["text"].as_str().unwrap().contains("payload: inertia ×"),
            "{e}"
        );
    }
    assert_only_uav2_deviates(&report);
}

#[test]
fn rotors_at_a_lowered_limit_are_diagnosed_as_saturation_with_the_limit_fitted() {
    let fault = "[[faults]]\ndrone = \"uav2\"\nkind = \"rotor-limit\"\nstart_s = 6.0\nend_s = 10.0\n\
        max_rotor_thrust_n = 1.2\n";
    let report = simulate_and_replay(fault, 10.0, "");
    let uav2 = events(&report, "deviation", "uav2");
    assert!(!uav2.is_empty(), "{report}");
    for e in &uav2 {
        let best = &e["diagnosis"]["best"];
        assert_eq!(best["kind"], "actuator-saturation", "{e}");
        assert_eq!(best["limit_fitted"], true, "{e}");
        let limit = best["max_rotor_thrust_n"].as_f64().unwrap();
        assert!((limit / 1.2 - 1.0).abs() <= 0.3, "limit {limit} N: {e}");
        assert!(best["saturated_fraction"].as_f64().unwrap() > 0.3, "{e}");
        assert!(
            e["text"].as_str().unwrap().contains("rotors saturated"),
            "{e}"
        );
    }
    assert_only_uav2_deviates(&report);
}

fn assert_only_uav2_deviates(report: &Value) {
    for drone in ["uav1", "uav3", "uav4"] {
        assert!(events(report, "deviation", drone).is_empty(), "{report}");
    }
}

#[test]
fn rotors_at_the_configured_limit_are_diagnosed_as_saturation_at_that_limit() {
    // The circle's last seconds ask ~1.2 N of a rotor: every drone of a vehicle whose rotors
    // give 1.2 N saturates, and the twin, configured with the limit, says so.
    let vehicle = "[vehicle]\nmass_kg = 0.42\ninertia_kg_m2 = [2.2e-3, 2.9e-3, 4.8e-3]\n\
        gravity_m_s2 = 10.0\narm_length_m = 0.13\nyaw_torque_per_thrust_m = 0.016\n\
        motor_time_constant_s = 0.02\nlinear_drag_n_s_m = 0.05\nmax_rotor_thrust_n = 1.2\n";
    let report = simulate_and_replay(vehicle, 10.0, vehicle);
    let deviations = events_of_kind(&report, "deviation");
    assert!(deviations.len() >= 4, "{report}");
    // The early deviations (5–7 s, rotors at the limit in turns) may go to a thrust loss by a
    // little (0.859 against 0.858 on uav3; its fitted yaw torque is more than a rotor's drag
    // can give): saturation is then the runner-up; 11 of 14 are saturation outright.
    let mut best_saturated = 0;
    for e in &deviations {
        let d = &e["diagnosis"];
        let saturation = [&d["best"], &d["runner_up"]]
            .into_iter()
            .find(|h| h["kind"] == "actuator-saturation")
            .unwrap_or_else(|| panic!("{e}"));
        assert_eq!(saturation["limit_fitted"], false, "{e}");
        assert_eq!(saturation["max_rotor_thrust_n"], 1.2, "{e}");
        best_saturated += usize::from(d["best"]["kind"] == "actuator-saturation");
    }
    assert!(best_saturated * 4 >= deviations.len() * 3, "{report}");
    assert!(
        deviations.iter().any(|e| e["text"]
            .as_str()
            .unwrap()
            .contains("at 1.20 N (configured)")),
        "{report}"
    );
}
