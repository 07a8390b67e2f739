use std::path::Path;

use crate::support::{quadtwin, scenario};

/// Exit code of `quadtwin` for bad input.
const EXIT_INPUT: i32 = 3;

/// Writes `text` as a scenario extending the paper's circle, runs `quadtwin check` on it, and
/// returns stderr after asserting the input-error exit code and no panic.
fn rejected(dir: &Path, text: &str) -> String {
    let path = dir.join("bad.toml");
    let base = scenario("paper-circle.toml");
    std::fs::write(
        &path,
        format!("extends = {:?}\n{text}", base.to_str().unwrap()),
    )
    .unwrap();
    let out = quadtwin(&["check", path.to_str().unwrap()]);
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(out.status.code(), Some(EXIT_INPUT), "stderr: {stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    stderr
}

#[test]
fn unknown_key_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let err = rejected(
        dir.path(),
        "[sim]\nduration_s = 5.0\nphysics_rate_hz = 1000.0\nseed = 1\nspeed_up = 3\n",
    );
    assert!(err.contains("speed_up"), "{err}");
}

#[test]
fn edge_to_an_undeclared_drone_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let err = rejected(
        dir.path(),
        "[formation]\nleaders = [\"uav1\"]\nedges = [[\"uav1\", \"uav9\"]]\n",
    );
    assert!(
        err.contains("formation.edges[0]") && err.contains("uav9"),
        "{err}"
    );
}

#[test]
fn leaderless_subgroup_is_diagnosed_by_corollary_1() {
    let dir = tempfile::tempdir().unwrap();
    // Two pairs; only the first has a leader.
    let err = rejected(
        dir.path(),
        "[formation]\nleaders = [\"uav1\"]\nedges = [[\"uav1\", \"uav2\"], [\"uav3\", \"uav4\"]]\n",
    );
    assert!(
        err.contains("uav3, uav4") && err.contains("no leader") && err.contains("Corollary 1"),
        "{err}"
    );
}

#[test]
fn non_positive_gain_is_named_with_its_value() {
    let dir = tempfile::tempdir().unwrap();
    let err = rejected(
        dir.path(),
        "[controller]\nvariant = \"cnf\"\nm = 3.0\nk1 = -1.5\nk2 = 0.1\neta1 = 1.0\neta2 = 10.0\n",
    );
    assert!(err.contains("controller.k1 = -1.5"), "{err}");
}

#[test]
fn nan_is_named_with_its_key() {
    let dir = tempfile::tempdir().unwrap();
    let err = rejected(
        dir.path(),
        "[attitude]\nk1 = [4.0, nan, 1.0]\nk2 = [2.8, 2.8, 1.4]\nepsilon = 0.1\nderivatives = \"zero\"\n",
    );
    assert!(err.contains("attitude.k1[1] = NaN"), "{err}");
}

#[test]
fn missing_drones_section_is_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let err = rejected(dir.path(), "drones = []\n");
    assert!(err.contains("no drone"), "{err}");
}

#[test]
fn fault_on_a_non_neighbour_link_is_rejected() {
    let dir = tempfile::tempdir().unwrap();
    let err = rejected(
        dir.path(),
        "[[faults]]\ndrone = \"uav1\"\nkind = \"neighbour-link-loss\"\nneighbour = \"uav3\"\nstart_s = 1.0\nend_s = 2.0\n",
    );
    assert!(
        err.contains("faults[0].neighbour") && err.contains("not a neighbour"),
        "{err}"
    );
}

#[test]
fn unreadable_and_malformed_files_are_input_errors() {
    let dir = tempfile::tempdir().unwrap();
    let out = quadtwin(&["check", dir.path().join("missing.toml").to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(EXIT_INPUT));
    let path = dir.path().join("broken.toml");
    std::fs::write(&path, "name = \"x\"\n[[drones]\n").unwrap();
    let out = quadtwin(&["check", path.to_str().unwrap()]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(EXIT_INPUT), "{stderr}");
    assert!(stderr.contains("line 2"), "{stderr}");
}
