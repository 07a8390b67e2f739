//! Workload W1: 4 drones × 240 Hz × 10 minutes, simulated here (not committed), replayed by
//! `quadtwin replay --save W1.rrd`, against `rerun mcap convert` of the same file as the
//! baseline measured in the same run, and once more with `--save-compression off`. Reports the
//! real-time factor, the ratio to the baseline and the peak RSS (sampled from /proc while the
//! process runs).
//!
//! `cargo bench -p quadtwin-twin --bench replay_w1` (needs the venv of
//! `scripts/setup-test-tools.sh` for the `rerun` CLI; set QUADTWIN_W1_MINUTES to change the
//! length). Building it rebuilds `rerun` once (its dev-dependencies change the features of
//! shared dependencies); `scripts/replay-w1.py` measures the same with release binaries,
//! interleaved and repeated.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use quadtwin_twin::{record, scenario_file};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_owned()
}

/// Runs `cmd`, returns (wall time, peak RSS in kB from /proc/<pid>/status VmHWM).
fn measure(mut cmd: Command) -> (Duration, u64) {
    let started = Instant::now();
    let mut child = cmd.spawn().unwrap();
    let status_path = format!("/proc/{}/status", child.id());
    let mut peak_kb = 0;
    loop {
        if let Ok(text) = std::fs::read_to_string(&status_path) {
            for line in text.lines() {
                if let Some(v) = line.strip_prefix("VmHWM:") {
                    peak_kb =
                        peak_kb.max(v.trim().trim_end_matches("kB").trim().parse().unwrap_or(0));
                }
            }
        }
        if let Some(status) = child.try_wait().unwrap() {
            assert!(status.success(), "{cmd:?} failed");
            return (started.elapsed(), peak_kb);
        }
        std::thread::sleep(Duration::from_millis(2));
    }
}

/// `quadtwin replay FLIGHT --save RRD OPTIONS…`, its output discarded.
fn replay_save(flight: &Path, rrd: &Path, options: &[&str]) -> Command {
    let mut replay = Command::new(env!("CARGO_BIN_EXE_quadtwin"));
    replay
        .arg("replay")
        .arg(flight)
        .arg("--save")
        .arg(rrd)
        .args(options)
        .stdout(std::process::Stdio::null());
    replay
}

fn main() {
    let minutes: f64 = std::env::var("QUADTWIN_W1_MINUTES")
        .ok()
        .and_then(|m| m.parse().ok())
        .unwrap_or(10.0);
    let dir = tempfile::tempdir().unwrap();
    let flight = dir.path().join("W1.mcap");
    let mut loaded = scenario_file::load(&root().join("data/scenarios/paper-circle.toml")).unwrap();
    loaded.config.model.sim.duration_s = minutes * 60.0;
    let scenario = loaded.config.model.validate().unwrap();
    let started = Instant::now();
    let file = std::io::BufWriter::new(std::fs::File::create(&flight).unwrap());
    record::record_simulation(
        scenario,
        "",
        file,
        record::RecordOptions {
            truth_every_frames: 4,
            ..Default::default()
        },
    )
    .unwrap();
    let size = std::fs::metadata(&flight).unwrap().len();
    println!(
        "W1: {minutes} min, 4 drones, 240 Hz: {:.1} MB simulated in {:.2} s",
        size as f64 / 1e6,
        started.elapsed().as_secs_f64()
    );

    let (replay_wall, replay_rss) = measure(replay_save(&flight, &dir.path().join("W1.rrd"), &[]));
    let (off_wall, off_rss) = measure(replay_save(
        &flight,
        &dir.path().join("W1-uncompressed.rrd"),
        &["--save-compression", "off"],
    ));

    let rerun = [
        std::env::var_os("QUADTWIN_VENV").map(|v| Path::new(&v).join("bin/rerun")),
        Some(root().join(".venv/bin/rerun")),
    ]
    .into_iter()
    .flatten()
    .find(|p| p.exists())
    .expect("the rerun CLI is missing: run scripts/setup-test-tools.sh");
    let converted = dir.path().join("W1-convert.rrd");
    let mut convert = Command::new(rerun);
    convert
        .args([
            "mcap",
            "convert",
            flight.to_str().unwrap(),
            "-o",
            converted.to_str().unwrap(),
        ])
        .stderr(std::process::Stdio::null());
    let (convert_wall, convert_rss) = measure(convert);

    let flight_s = minutes * 60.0;
    println!(
        "quadtwin replay --save: {:.3} s wall = {:.0}x real time, peak RSS {:.0} MB",
        replay_wall.as_secs_f64(),
        flight_s / replay_wall.as_secs_f64(),
        replay_rss as f64 / 1024.0
    );
    println!(
        "  --save-compression off: {:.3} s wall = {:.0}x real time, peak RSS {:.0} MB",
        off_wall.as_secs_f64(),
        flight_s / off_wall.as_secs_f64(),
        off_rss as f64 / 1024.0
    );
    println!(
        "rerun mcap convert:     {:.3} s wall = {:.0}x real time, peak RSS {:.0} MB",
        convert_wall.as_secs_f64(),
        flight_s / convert_wall.as_secs_f64(),
        convert_rss as f64 / 1024.0
    );
    println!(
        "replay / convert time ratio: {:.2}, uncompressed {:.2} (goal: ≤ 0.25, and ≥ 1000x real time)",
        replay_wall.as_secs_f64() / convert_wall.as_secs_f64(),
        off_wall.as_secs_f64() / convert_wall.as_secs_f64()
    );
}
