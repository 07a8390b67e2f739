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
use quadtwin_test_support::{pytool_json, venv_tool, workspace_root};
use quadtwin_twin::engine::output::{
    Axis, DroneFrame, Judgement, MocapIssue, NotJudgedReason, TwinEvent, TwinFrame, TwinSetup,
    TwinSink,
};
use quadtwin_twin::rerun_sink::{BatchLimits, RerunSink, RerunSinks};
use serde_json::Value;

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
                position_m: position,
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
        .map(|&(a, b)| (drones[a].position_m - drones[b].position_m).norm())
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

/// (class, name, origin, contents) of every view, sorted, from the Rust layout.
fn layout_views() -> BTreeSet<(String, String, String, Vec<String>)> {
    quadtwin_blueprints::layout(&DRONES)
        .views()
        .iter()
        .map(|v| {
            (
                v.class.identifier().to_owned(),
                v.name.clone(),
                v.origin.clone(),
                v.contents.clone(),
            )
        })
        .collect()
}

/// The same, decoded from a blueprint store by rrd_summary.py.
fn decoded_views(blueprint: &Value) -> BTreeSet<(String, String, String, Vec<String>)> {
    blueprint["views"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| {
            let s = |key: &str| v[key].as_str().unwrap_or_default().to_owned();
            let contents = v["contents"]
                .as_array()
                .unwrap()
                .iter()
                .map(|q| q.as_str().unwrap().to_owned())
                .collect();
            (s("class"), s("name"), s("origin"), contents)
        })
        .collect()
}

/// The trails' visible time ranges: entity → (timeline, start ns, end ns).
fn decoded_trails(blueprint: &Value) -> Vec<(String, String, i64, i64)> {
    let mut out = Vec::new();
    for view in blueprint["views"].as_array().unwrap() {
        for (entity, ranges) in view["visible_time_ranges"].as_object().unwrap() {
            let r = &ranges[0];
            out.push((
                entity.clone(),
                r["timeline"].as_str().unwrap().to_owned(),
                r["range"]["start"].as_i64().unwrap(),
                r["range"]["end"].as_i64().unwrap(),
            ));
        }
    }
    out.sort();
    out
}

fn assert_blueprint_is_the_layout(blueprint: &Value) {
    assert_eq!(blueprint["application_id"], "quadtwin");
    assert_eq!(decoded_views(blueprint), layout_views());
    let expected_trails: Vec<_> = DRONES
        .iter()
        .map(|d| {
            (
                format!("/world/trails/{d}"),
                "flight_time".to_owned(),
                -3_000_000_000,
                0,
            )
        })
        .collect();
    assert_eq!(decoded_trails(blueprint), expected_trails);
    assert_eq!(blueprint["time_panel_timeline"], "flight_time");
    let root = &blueprint["root"];
    assert_eq!(root["container"], "Horizontal", "{root}");
    let right_tabs: Vec<&str> = root["children"][1]["children"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["name"].as_str().unwrap())
        .collect();
    assert_eq!(right_tabs, ["Overview", "Drones", "Formation"]);
    assert_eq!(
        root["children"][1]["active_tab"],
        Value::Null,
        "the Overview: the first"
    );
    let drone_tabs: Vec<&str> = root["children"][1]["children"][1]["children"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["name"].as_str().unwrap())
        .collect();
    assert_eq!(drone_tabs, DRONES);
}

/// Whether a lane has a point within one bar step of `t` (its bars are points every 10 ms).
fn lane_at(points: &[Value], t: f64) -> Option<f64> {
    points
        .iter()
        .find(|p| (p[0].as_f64().unwrap() - t).abs() <= 0.0101)
        .map(|p| p[1].as_f64().unwrap())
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

    // The deviation lanes: uav2's bar over the union of its two deviations (13.5–15.2 s) at
    // its lane height (3 of 4, the first drone on top), no bar of any other drone.
    for (i, d) in DRONES.iter().enumerate() {
        let path = format!("/overview/deviation/{d}");
        let empty = Vec::new();
        let points = entities[&path]["points"].as_array().unwrap_or(&empty);
        if *d != "uav2" {
            assert!(points.is_empty(), "{d}: {points:?}");
            continue;
        }
        for t in [13.5, 13.6, 14.5, 14.9, 15.1, 15.2] {
            assert_eq!(lane_at(points, t), Some(4.0 - i as f64), "{d} at {t} s");
        }
        for t in [13.3, 15.4, 1.0] {
            assert_eq!(lane_at(points, t), None, "{d} at {t} s");
        }
        assert!(
            entities[&path]["static_components"]
                .as_array()
                .unwrap()
                .contains(&Value::from("SeriesPoints:colors")),
            "{d}: drawn as points"
        );
    }
    // Not judged while joining (0–0.5 s): a grey bar on every lane, and the judging log.
    let not_judged = entities["/overview/deviation/not_judged"]["points"]
        .as_array()
        .unwrap();
    for i in 0..DRONES.len() {
        let lane = 4.0 - i as f64;
        let on_lane: Vec<f64> = not_judged
            .iter()
            .filter(|p| p[1].as_f64() == Some(lane))
            .map(|p| p[0].as_f64().unwrap())
            .collect();
        let joined_s = JOINING_FRAMES as f64 / RATE_HZ;
        assert_eq!(on_lane.first().copied(), Some(0.0), "lane {lane}");
        assert!(
            (on_lane.last().unwrap() - joined_s).abs() < 1e-9,
            "lane {lane}"
        );
    }
    let judging = entities["/events/judging"]["text_log"].as_array().unwrap();
    assert_eq!(judging.len(), 2 * DRONES.len(), "{judging:?}");
    assert_eq!(
        judging[0]["text"],
        "uav1: not judged from here (the twin is converging)"
    );
    assert!(
        judging.iter().any(|e| e["text"] == "uav4: judged from here"
            && (e["flight_time_s"].as_f64().unwrap() - 0.5).abs() < 1e-9),
        "{judging:?}"
    );
    let status = entities["/overview/status"]["text_document"]
        .as_str()
        .unwrap();
    assert!(status.contains("- **uav1**: healthy\n"), "{status}");
    assert!(
        status.contains(
            "- **uav2**: **deviated** from 13.50 s to 15.20 s (2 deviations), peak +7.0° (pitch)\n"
        ),
        "{status}"
    );
    assert!(
        status.contains("- **uav3**: healthy · mocap: 3 dropouts\n"),
        "{status}"
    );

    // The Overview's residual magnitudes and the formation error norms, per frame.
    let d0 = &f0.drones[0];
    let first = |path: &str| entities[path]["first_scalars"][0].as_f64().unwrap();
    assert!((first("/overview/residual/uav1") - d0.residual_rad.amax().to_degrees()).abs() < 1e-12);
    assert!((first("/overview/formation_error/uav1") - d0.formation_error_m.norm()).abs() < 1e-12);
    assert_eq!(rows(entities, "/overview/residual/uav3"), n - dropout);
    assert_eq!(rows(entities, "/overview/formation_error/uav3"), n);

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

#[test]
fn rbl_is_written_and_holds_only_the_layout() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("quadtwin-4-drones.rbl");
    quadtwin_blueprints::write_rbl(&path, &DRONES).unwrap();
    rerun_rrd("verify", &path);
    let summary = rrd_summary(&path);
    assert_eq!(summary["recordings"], serde_json::json!([]), "{summary}");
    let blueprints = summary["blueprints"].as_array().unwrap();
    assert_eq!(blueprints.len(), 1, "{summary}");
    assert_blueprint_is_the_layout(&blueprints[0]);
}

/// Regenerate with
/// `target/debug/quadtwin blueprint --out viewer-blueprints/quadtwin-4-drones.rbl` (after `cargo test --workspace --no-run`).
#[test]
fn committed_rbl_matches_the_current_layout() {
    let path = workspace_root().join("viewer-blueprints/quadtwin-4-drones.rbl");
    rerun_rrd("verify", &path);
    let summary = rrd_summary(&path);
    assert_eq!(summary["recordings"], serde_json::json!([]));
    assert_blueprint_is_the_layout(&summary["blueprints"][0]);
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

/// The layout's structure (views, names, origins, contents, trails) for uav1..uav4, as a
/// snapshot next to the committed .rbl. Regenerate with
/// `QUADTWIN_UPDATE_SNAPSHOTS=1 cargo test --workspace --test rerun_output layout_snapshot`.
#[test]
fn layout_snapshot_of_four_drones() {
    let outline = quadtwin_blueprints::layout(&DRONES).outline();
    let path = workspace_root().join("viewer-blueprints/quadtwin-4-drones.outline.txt");
    if std::env::var_os("QUADTWIN_UPDATE_SNAPSHOTS").is_some() {
        std::fs::write(&path, &outline).unwrap();
    }
    let expected = std::fs::read_to_string(&path).unwrap_or_default();
    assert!(
        outline == expected,
        "the layout differs from {}; if the change is meant, regenerate it with \
         QUADTWIN_UPDATE_SNAPSHOTS=1 cargo test --workspace --test rerun_output layout_snapshot\n\
         --- now:\n{outline}\n--- snapshot:\n{expected}",
        path.display()
    );
}
