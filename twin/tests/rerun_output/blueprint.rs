//! The layout as Rerun stores it: the blueprint read back from a recording or an `.rbl` (views,
//! trails, tabs), the committed `viewer-blueprints/quadtwin-4-drones.rbl`, and the outline
//! snapshot.

use std::collections::BTreeSet;

use quadtwin_test_support::workspace_root;
use serde_json::Value;

use super::{DRONES, rerun_rrd, rrd_summary};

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

pub(crate) fn assert_blueprint_is_the_layout(blueprint: &Value) {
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
