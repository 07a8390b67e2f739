//! The Rerun output of the twin, checked with Rerun's own tools: a synthetic 4-drone flight is
//! logged with `RerunSink` to an `.rrd`, which the Python SDK (rerun-sdk 0.36.3, through
//! scripts/pytools/rrd_summary.py) decodes and `rerun rrd verify` accepts; the blueprint file
//! likewise.
//!
//! The Python tools come from scripts/setup-test-tools.sh; without them these tests fail.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::float_cmp)]

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use nalgebra::{UnitQuaternion, Vector2, Vector3};
use quadtwin_test_support::{pytool_json, venv_tool};
use quadtwin_twin::engine::output::{
    Axis, DroneFrame, Judgement, MocapIssue, NotJudgedReason, TwinEvent, TwinFrame, TwinSetup,
    TwinSink,
};
use quadtwin_twin::rerun_sink::{BatchLimits, RerunSink, RerunSinks};
use serde_json::Value;

/// The layout: its blueprint read back, the committed `.rbl` and outline.
mod blueprint;
/// The Overview's entities of the synthetic flight.
mod overview;

use blueprint::assert_blueprint_is_the_layout;

const RATE_HZ: f64 = 240.0;
const DRONES: [&str; 4] = ["uav1", "uav2", "uav3", "uav4"];
/// uav3 loses these frames (10.000 s to 10.046 s).
const DROPOUT_FRAMES: std::ops::Range<usize> = 2400..2412;
const EPOCH_NS: u64 = 1_767_225_600_000_000_000; // 2026-01-01T00:00:00Z
/// Every drone is not judged in the first frames (the twin converging, 0.5 s).
const JOINING_FRAMES: usize = 120;

/// The `rerun` CLI installed next to the test tools' Python (rerun-sdk puts it in the venv).
fn rerun_cli() -> PathBuf {
    venv_tool("rerun")
}

fn rrd_summary(file: &Path) -> Value {
    pytool_json("rrd_summary.py", &[file.as_os_str()])
}

fn rerun_rrd(command: &str, file: &Path) -> String {
    let output = Command::new(rerun_cli())
        .args(["rrd", command])
        .arg(file)
        .output()
        .unwrap();
    assert!(
        output.status.success(),
        "rerun rrd {command} {} failed ({}); stderr:\n{}",
        file.display(),
        output.status,
        String::from_utf8_lossy(&output.stderr)
    );
    format!(
        "{}{}",
        String::from_utf8_lossy(&output.stdout),
        String::from_utf8_lossy(&output.stderr)
    )
}

fn names() -> Vec<String> {
    DRONES.iter().map(|s| (*s).to_owned()).collect()
}

fn setup() -> TwinSetup {
    TwinSetup {
        drones: names(),
        // The paper's ring 1-2-3-4-1, a < b.
        edges: vec![(0, 1), (1, 2), (2, 3), (0, 3)],
        leaders: vec![0],
        threshold_rad: 5f64.to_radians(),
        config_toml:
            "name = \"synthetic-circle\"\n[reference]\nkind = \"circle\"\nradius_m = 2.0\n"
                .to_owned(),
        formation_report: "G = [[3, -1, 0, -1], ...]\nλmin(G) = 0.186\n".to_owned(),
        epoch_ns: EPOCH_NS,
    }
}

/// The slots' offsets d_i0, m.
fn offset(i: usize) -> Vector2<f64> {
    [
        Vector2::new(0.5, 0.5),
        Vector2::new(-0.5, 0.5),
        Vector2::new(-0.5, -0.5),
        Vector2::new(0.5, -0.5),
    ][i]
}

/// Frame `k` of four drones on a 2 m circle at 2.7 m/s, 1 m up, tilted by the centripetal
/// acceleration, with a small model mismatch.
fn frame(k: usize) -> TwinFrame {
    let t = k as f64 / RATE_HZ;
    let (radius, omega, g) = (2.0, 2.7 / 2.0, 9.81);
    let (s, c) = (omega * t).sin_cos();
    let reference = Vector3::new(radius * c, radius * s, 1.0);
    let accel = -omega * omega * Vector2::new(reference.x, reference.y);
    let pitch = (accel.x / g).atan();
    let roll = (-accel.y / g).atan();
    let drones: Vec<DroneFrame> = (0..DRONES.len())
        .map(|i| {
            let wobble = 0.01 * (3.0 * t + i as f64).sin();
            let slot = reference + Vector3::new(offset(i).x, offset(i).y, 0.0);
            let position = slot + Vector3::new(wobble, -wobble, 0.5 * wobble);
            let measured = Vector3::new(roll + wobble, pitch - wobble, 0.0);
            let predicted = Vector3::new(roll, pitch, 0.0);
            DroneFrame {
                measured: !(i == 2 && DROPOUT_FRAMES.contains(&k)),
                position_in_world_m: position.into(),
                world_from_body: UnitQuaternion::from_euler_angles(measured.x, measured.y, 0.0),
                velocity_m_s: Vector3::new(-omega * radius * s, omega * radius * c, 0.0),
                measured_rpy_rad: measured,
                predicted_rpy_rad: predicted,
                desired_rpy_rad: predicted * 1.01,
                residual_rad: Vector2::new(measured.x - predicted.x, measured.y - predicted.y),
                formation_error_m: Vector2::new(wobble, -wobble),
                command_u_m_s2: accel,
                slot_m: slot,
                disturbance_force_n: Vector3::new(0.02 * wobble, 0.0, 0.0),
                disturbance_along_body_z_n: 0.0,
                judgement: if k < JOINING_FRAMES {
                    Judgement::NotJudged {
                        since_s: 0.0,
                        reason: NotJudgedReason::Joining,
                    }
                } else {
                    Judgement::Judged
                },
            }
        })
        .collect();
    let edges = setup().edges;
    let edge_distances_m = edges
        .iter()
        .map(|&(a, b)| (drones[a].position_in_world_m - drones[b].position_in_world_m).norm())
        .collect();
    let edge_desired_distances_m = edges
        .iter()
        .map(|&(a, b)| (offset(a) - offset(b)).norm())
        .collect();
    TwinFrame {
        time_s: t,
        log_time_ns: EPOCH_NS + (t * 1e9).round() as u64 + 2_000_000, // 2 ms mocap latency
        reference_m: reference,
        drones,
        edge_distances_m,
        edge_desired_distances_m,
    }
}

fn events() -> Vec<TwinEvent> {
    vec![
        TwinEvent::Mocap {
            drone: 2,
            issue: MocapIssue::Dropout,
            start_s: DROPOUT_FRAMES.start as f64 / RATE_HZ,
            end_s: DROPOUT_FRAMES.end as f64 / RATE_HZ,
        },
        // Two more dropouts less than a second apart: one burst, one line.
        TwinEvent::Mocap {
            drone: 2,
            issue: MocapIssue::Dropout,
            start_s: 10.3,
            end_s: 10.31,
        },
        TwinEvent::Mocap {
            drone: 2,
            issue: MocapIssue::Dropout,
            start_s: 10.6,
            end_s: 10.62,
        },
        TwinEvent::Deviation {
            drone: 1,
            axis: Axis::Pitch,
            start_s: 14.0,
            end_s: 14.8,
            peak_rad: 7f64.to_radians(),
        },
        // Overlapping the pitch deviation, starting before and ending after it.
        TwinEvent::Deviation {
            drone: 1,
            axis: Axis::Roll,
            start_s: 13.5,
            end_s: 15.2,
            peak_rad: -4f64.to_radians(),
        },
    ]
}

/// Replays `frames` frames into a sink saving to `path`, events where the engine would send
/// them (when they end).
fn log_flight(path: &Path, frames: usize) {
    let mut sink = RerunSink::new(
        &RerunSinks {
            save: Some(path.to_owned()),
            ..Default::default()
        },
        "synthetic-circle",
    )
    .unwrap();
    sink.setup(&setup()).unwrap();
    let mut pending = events();
    for k in 0..frames {
        let f = frame(k);
        sink.frame(&f).unwrap();
        pending.retain(|e| {
            let end_s = match e {
                TwinEvent::Deviation { end_s, .. }
                | TwinEvent::Mocap { end_s, .. }
                | TwinEvent::Disturbance { end_s, .. } => *end_s,
            };
            if end_s <= f.time_s {
                sink.event(e).unwrap();
                false
            } else {
                true
            }
        });
    }
    assert!(pending.is_empty(), "events after the flight: {pending:?}");
    sink.finish().unwrap();
}

fn rows(entities: &Value, path: &str) -> u64 {
    entities[path]["rows"]
        .as_u64()
        .unwrap_or_else(|| panic!("no temporal rows for {path}: {}", entities[path]))
}

#[test]
fn rrd_decodes_with_rerun_to_the_documented_entities_and_row_counts() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("synthetic-circle.rrd");
    let frames = 20 * RATE_HZ as usize;
    log_flight(&path, frames);
    // To look at it: QUADTWIN_KEEP_RRD=out.rrd, then `rerun out.rrd`.
    if let Some(keep) = std::env::var_os("QUADTWIN_KEEP_RRD") {
        std::fs::copy(&path, keep).unwrap();
    }

    let summary = rrd_summary(&path);
    let recordings = summary["recordings"].as_array().unwrap();
    assert_eq!(recordings.len(), 1, "{summary}");
    let recording = &recordings[0];
    assert_eq!(recording["application_id"], "quadtwin");
    let entities = &recording["entities"];

    // Exactly the documented tree (plus Rerun's own recording properties).
    let mut expected: BTreeSet<String> = [
        "/__properties",
        "/world",
        "/world/reference",
        "/world/edges",
        "/events/alerts",
        "/events/mocap",
        "/events/judging",
        "/config",
        "/overview/status",
        "/overview/residual/threshold",
        "/overview/deviation/not_judged",
    ]
    .iter()
    .map(|s| (*s).to_owned())
    .collect();
    // Several series share an entity, one row of several scalars per frame.
    let per_frame_leaves = [
        "pitch/twin",
        "roll/twin",
        "formation_error",
        "u",
        "disturbance_n",
    ];
    let measured_leaves = ["pitch/measured", "roll/measured", "residual"];
    for d in DRONES {
        for p in [
            "world/drones/{d}",
            "world/drones/{d}/body",
            "world/drones/{d}/arms",
        ] {
            expected.insert(format!("/{}", p.replace("{d}", d)));
        }
        expected.insert(format!("/world/trails/{d}"));
        expected.insert(format!("/world/desired/{d}"));
        for leaf in per_frame_leaves.iter().chain(&measured_leaves) {
            expected.insert(format!("/plots/{d}/{leaf}"));
        }
        expected.insert(format!("/plots/{d}/residual/threshold"));
        expected.insert(format!("/overview/residual/{d}"));
        expected.insert(format!("/overview/formation_error/{d}"));
        expected.insert(format!("/overview/deviation/{d}"));
    }
    expected.insert("/plots/formation/distance".to_owned());
    let found: BTreeSet<String> = entities.as_object().unwrap().keys().cloned().collect();
    assert_eq!(
        found.symmetric_difference(&expected).collect::<Vec<_>>(),
        Vec::<&String>::new(),
        "entity paths differ from the documented tree"
    );

    // Frames per series; uav3's measured series miss its dropout.
    let n = frames as u64;
    let dropout = DROPOUT_FRAMES.len() as u64;
    for p in ["/world/reference", "/world/edges"] {
        assert_eq!(rows(entities, p), n, "{p}");
    }
    for d in DRONES {
        for p in [format!("/world/drones/{d}"), format!("/world/desired/{d}")] {
            assert_eq!(rows(entities, &p), n, "{p}");
        }
        for leaf in per_frame_leaves {
            assert_eq!(
                rows(entities, &format!("/plots/{d}/{leaf}")),
                n,
                "{d} {leaf}"
            );
        }
        let measured_rows = if d == "uav3" { n - dropout } else { n };
        assert_eq!(
            rows(entities, &format!("/world/trails/{d}")),
            measured_rows,
            "{d} trail"
        );
        for leaf in measured_leaves {
            assert_eq!(
                rows(entities, &format!("/plots/{d}/{leaf}")),
                measured_rows,
                "{d} {leaf}"
            );
        }
        // Threshold lines: first and last frame of each batch (a file alone: FILE batches,
        // which here fill up before they span their time limit).
        let limits = BatchLimits::FILE;
        assert!(limits.max_frames as f64 / RATE_HZ < limits.max_span_s);
        let batches = frames.div_ceil(limits.max_frames) as u64;
        assert_eq!(
            rows(entities, &format!("/plots/{d}/residual/threshold")),
            2 * batches
        );
        let transform = &entities[format!("/world/drones/{d}")];
        assert_eq!(transform["components"]["Transform3D:translation"], n);
        assert_eq!(transform["components"]["Transform3D:quaternion"], n);
        assert_eq!(
            transform["timelines"],
            serde_json::json!(["flight_time", "log_time"])
        );
        assert!(
            entities[format!("/world/drones/{d}/body")]["static_rows"]
                .as_u64()
                .unwrap()
                >= 1
        );
        let style = &entities[format!("/plots/{d}/pitch/measured")]["static_components"];
        assert!(
            style
                .as_array()
                .unwrap()
                .contains(&"SeriesLines:names".into()),
            "{style}"
        );
    }
    assert_eq!(rows(entities, "/plots/formation/distance"), n);
    // Multi-series entities: k scalars per row, in the documented order.
    let instances = |path: &str| {
        entities[path]["instances"]["Scalars:scalars"]
            .as_u64()
            .unwrap()
    };
    let f0 = frame(0);
    let d0 = &f0.drones[0];
    for (path, per_row, first) in [
        (
            "/plots/uav1/pitch/twin",
            2,
            vec![
                d0.predicted_rpy_rad.y.to_degrees(),
                d0.desired_rpy_rad.y.to_degrees(),
            ],
        ),
        (
            "/plots/uav1/roll/twin",
            2,
            vec![
                d0.predicted_rpy_rad.x.to_degrees(),
                d0.desired_rpy_rad.x.to_degrees(),
            ],
        ),
        (
            "/plots/uav1/residual",
            2,
            vec![
                d0.residual_rad.y.to_degrees(),
                d0.residual_rad.x.to_degrees(),
            ],
        ),
        (
            "/plots/uav1/u",
            2,
            vec![d0.command_u_m_s2.x, d0.command_u_m_s2.y],
        ),
        ("/plots/formation/distance", 4, f0.edge_distances_m.clone()),
    ] {
        assert_eq!(instances(path), per_row * rows(entities, path), "{path}");
        let logged: Vec<f64> = entities[path]["first_scalars"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        assert_eq!(logged.len(), first.len(), "{path}");
        for (a, b) in logged.iter().zip(&first) {
            assert!((a - b).abs() < 1e-12, "{path}: {logged:?} vs {first:?}");
        }
    }
    let span = &entities["/plots/uav1/pitch/twin"]["flight_time_s"];
    assert_eq!(span[0], 0.0);
    assert!(
        (span[1].as_f64().unwrap() - (n - 1) as f64 / RATE_HZ).abs() < 1e-9,
        "{span}"
    );
    assert_eq!(
        entities["/world/edges"]["components"]["LineStrips3D:strips"],
        n
    );

    // The alerts: the deviations, WARN, at their start times, with their texts.
    let names = names();
    let alerts = entities["/events/alerts"]["text_log"].as_array().unwrap();
    let mut deviations: Vec<TwinEvent> = events()
        .into_iter()
        .filter(|e| matches!(e, TwinEvent::Deviation { .. }))
        .collect();
    deviations.sort_by(|a, b| a.start_s().total_cmp(&b.start_s()));
    assert_eq!(alerts.len(), 2, "{alerts:?}");
    for (entry, event) in alerts.iter().zip(&deviations) {
        assert!((entry["flight_time_s"].as_f64().unwrap() - event.start_s()).abs() < 1e-9);
        assert_eq!(entry["level"], "WARN");
        assert_eq!(entry["text"], event.describe(&names));
    }
    // The mocap log: uav3's three dropouts within a second of each other, one line.
    let mocap = entities["/events/mocap"]["text_log"].as_array().unwrap();
    assert_eq!(mocap.len(), 1, "{mocap:?}");
    assert_eq!(mocap[0]["level"], "INFO");
    assert_eq!(
        mocap[0]["text"],
        "uav3: 3 mocap dropouts from 10.000 s to 10.620 s (longest 50 ms)"
    );
    assert!((mocap[0]["flight_time_s"].as_f64().unwrap() - 10.0).abs() < 1e-9);

    // The Overview: deviation lanes, not-judged bars, judging log, status, magnitudes.
    overview::assert_overview(entities, &f0, n, dropout);

    // The config: static, with the TOML and the formation report.
    let config = &entities["/config"];
    assert_eq!(config["rows"], 0);
    assert!(config["static_rows"].as_u64().unwrap() >= 1);
    let text = config["text_document"].as_str().unwrap();
    assert!(
        text.contains(&setup().config_toml.trim_end().to_string()),
        "{text}"
    );
    assert!(text.contains("λmin(G) = 0.186"), "{text}");

    // The layout travels with the recording, written at the end (a file alone), opened on
    // uav2's tab, the residual plots' y range holding the threshold (5°).
    let blueprints = summary["blueprints"].as_array().unwrap();
    assert_eq!(blueprints.len(), 1, "{summary}");
    assert_blueprint_is_the_layout(&blueprints[0]);
    let drones_tabs = &blueprints[0]["root"]["children"][1]["children"][1];
    assert_eq!(drones_tabs["name"], "Drones");
    assert_eq!(drones_tabs["active_tab"], 1, "uav2 first: {drones_tabs}");
    let y_range = |name: &str| -> Vec<f64> {
        let view = blueprints[0]["views"]
            .as_array()
            .unwrap()
            .iter()
            .find(|v| v["name"] == name)
            .unwrap();
        serde_json::from_value(view["y_range"].clone()).unwrap()
    };
    let healthy = y_range("uav1 residual");
    assert!(healthy[1] > 5.0 && healthy[0] < -5.0, "{healthy:?}");
    assert!(y_range("Residual max(|pitch|, |roll|)")[1] > 5.0);

    rerun_rrd("verify", &path);
}

/// The micro-benchmark of the README: a 10-minute 4-drone 240 Hz flight to an .rrd.
/// `cargo test -p quadtwin-twin --test rerun_output -- --ignored --nocapture`
#[test]
#[ignore = "a timing, not a check; run it by hand"]
fn timing_10_minute_4_drone_240_hz_flight() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("long.rrd");
    let frames = 600 * RATE_HZ as usize;
    let built: Vec<TwinFrame> = (0..frames).map(frame).collect();
    let started = Instant::now();
    let mut sink = RerunSink::new(
        &RerunSinks {
            save: Some(path.clone()),
            ..Default::default()
        },
        "long",
    )
    .unwrap();
    sink.setup(&setup()).unwrap();
    for f in &built {
        sink.frame(f).unwrap();
    }
    let logged = started.elapsed();
    sink.finish().unwrap();
    let total = started.elapsed();
    let bytes = std::fs::metadata(&path).unwrap().len();
    println!(
        "10 min, 4 drones, 240 Hz ({frames} frames): frame() calls {:.3} s, with finish (file complete) {:.3} s, {:.1} MB",
        logged.as_secs_f64(),
        total.as_secs_f64(),
        bytes as f64 / 1e6
    );
}
