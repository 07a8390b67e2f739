//! The Overview's entities of the synthetic flight of `main.rs`, read back with Rerun's reader:
//! the deviation lanes (bars of points), the not-judged bars, the judging log, the status text
//! and the per-frame magnitudes.

use quadtwin_twin::engine::output::TwinFrame;
use serde_json::Value;

use super::{DRONES, JOINING_FRAMES, RATE_HZ, rows};

/// Whether a lane has a point within one bar step of `t` (its bars are points every 10 ms).
fn lane_at(points: &[Value], t: f64) -> Option<f64> {
    points
        .iter()
        .find(|p| (p[0].as_f64().unwrap() - t).abs() <= 0.0101)
        .map(|p| p[1].as_f64().unwrap())
}

/// `entities`: the recording's entities (`rrd_summary.py`); `f0` the first frame; `n` frames,
/// `dropout` of them without uav3's measurement.
pub(crate) fn assert_overview(entities: &Value, f0: &TwinFrame, n: u64, dropout: u64) {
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
}
