use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use serde_json::Value;

pub use quadtwin_test_support::workspace_root as root;

/// A bundled scenario file.
pub fn scenario(name: &str) -> PathBuf {
    root().join("data/scenarios").join(name)
}

/// The paper's circle with 4 kHz physics (for mocap at 2 kHz), written in `dir`.
pub fn fast_physics_scenario(dir: &Path) -> PathBuf {
    let scenario = dir.join("fast.toml");
    let base = root().join("data/scenarios/paper-circle.toml");
    std::fs::write(
        &scenario,
        format!(
            "extends = {:?}\n[sim]\nphysics_rate_hz = 4000.0\n",
            base.to_str().unwrap()
        ),
    )
    .unwrap();
    scenario
}

/// The `quadtwin` binary built by `cargo test --workspace` next to this test executable
/// (override with `QUADTWIN_BIN`).
pub fn quadtwin_bin() -> PathBuf {
    if let Some(bin) = std::env::var_os("QUADTWIN_BIN") {
        return bin.into();
    }
    let exe = std::env::current_exe().unwrap();
    // target/<profile>/deps/e2e-<hash> → target/<profile>/quadtwin
    let bin = exe
        .parent()
        .and_then(Path::parent)
        .unwrap()
        .join(format!("quadtwin{}", std::env::consts::EXE_SUFFIX));
    assert!(
        bin.exists(),
        "{} not found: run the tests with `cargo test --workspace` (it builds the binary) or set QUADTWIN_BIN",
        bin.display()
    );
    bin
}

/// Runs `quadtwin` with `args` and returns its output.
pub fn quadtwin(args: &[&str]) -> Output {
    Command::new(quadtwin_bin())
        .args(args)
        .current_dir(root())
        .output()
        .unwrap()
}

/// Runs `quadtwin`, asserting success, and returns its stdout.
pub fn quadtwin_ok(args: &[&str]) -> String {
    let out = quadtwin(args);
    assert!(
        out.status.success(),
        "quadtwin {args:?} failed ({}):\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

/// `quadtwin sim SCENARIO --out OUT EXTRA…`, asserting success (the simulated flight is `out`).
pub fn simulate(scenario: &Path, out: &Path, extra: &[&str]) {
    let mut args = vec![
        "sim",
        scenario.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    quadtwin_ok(&args);
}

pub use quadtwin_test_support::python;

/// The official Python reader's summary of an MCAP file (scripts/pytools/mcap_summary.py).
pub fn mcap_summary(path: &Path) -> Value {
    quadtwin_test_support::pytool_json("mcap_summary.py", &[path.as_os_str()])
}

/// The events of a JSON report of this kind (`deviation`, `disturbance`, `mocap`).
pub fn events_of_kind<'a>(report: &'a Value, kind: &str) -> Vec<&'a Value> {
    report["events"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|e| e["kind"] == kind)
        .collect()
}

/// Reads a JSON file.
pub fn read_json(path: &Path) -> Value {
    serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap()
}

/// Replays `flight` with a JSON report (and `extra` arguments); returns (stdout, report).
pub fn replay_report(flight: &Path, extra: &[&str]) -> (String, Value) {
    let dir = tempfile::tempdir().unwrap();
    let report = dir.path().join("report.json");
    let mut args = vec![
        "replay",
        flight.to_str().unwrap(),
        "--report",
        report.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    let stdout = quadtwin_ok(&args);
    (stdout, read_json(&report))
}

/// The entities of the one quadtwin recording in an `.rrd`, as Rerun's own decoder reads them
/// (scripts/pytools/rrd_summary.py).
pub fn rrd_entities(rrd: &Path) -> Value {
    let summary = quadtwin_test_support::pytool_json("rrd_summary.py", &[rrd.as_os_str()]);
    let recordings = summary["recordings"].as_array().unwrap();
    assert_eq!(recordings.len(), 1, "{}: {summary:#}", rrd.display());
    assert_eq!(recordings[0]["application_id"], "quadtwin");
    recordings[0]["entities"].clone()
}

/// Rows of `path` in [`rrd_entities`]' result.
pub fn rows(entities: &Value, path: &str) -> u64 {
    entities[path]["rows"]
        .as_u64()
        .unwrap_or_else(|| panic!("{path} missing"))
}

/// Asserts that Rerun's own checker (`rerun rrd verify`, the venv's rerun-sdk) accepts `rrd`.
pub fn assert_rrd_verifies(rrd: &Path) {
    let verify = Command::new(quadtwin_test_support::venv_tool("rerun"))
        .args(["rrd", "verify", rrd.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(
        verify.status.success(),
        "rerun rrd verify {}: {}",
        rrd.display(),
        String::from_utf8_lossy(&verify.stderr)
    );
}

/// Held by the tests that measure time (a live monitor against the emulator) and by those that
/// keep a core busy for long (calibrations): one of them at a time, so that a calibration's
/// load does not make a live monitor late. A test that panicked while holding it does not
/// stop the others.
pub fn timing_lock() -> std::sync::MutexGuard<'static, ()> {
    static LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());
    LOCK.lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
}
