//! Live monitor latency: the Motive emulator (`quadtwin sim --natnet-serve`) streams to
//! `quadtwin live --save live.rrd` on loopback; the monitor's report gives the latency from
//! datagram receipt to the frame handed to the sinks (deviation decided, Rerun log enqueued),
//! p50 and p99, and the frames it had to drop. Peak RSS of the monitor is sampled from /proc.
//!
//! Workloads: 4 drones × 1000 Hz, 100 drones × 360 Hz (a 10 × 10 grid formation), and a 10×
//! flood of the first (emulator at 10× speed: 10 000 frames/s) to check that memory
//! stays bounded when the twin cannot keep up — the bounded queue drops, counted.
//!
//! `cargo bench --profile release -p quadtwin-twin --bench live_latency` (QUADTWIN_LIVE_SECONDS:
//! stream length, default 20). To compare builds in one run, `QUADTWIN_LIVE_MONITORS=a:b` names
//! monitor binaries (the emulator stays the one built here) and `QUADTWIN_LIVE_REPS=n` repeats
//! the 100-drone workloads n times, the monitors interleaved (the flood workloads are skipped).
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::Duration;

use quadtwin_model::scenario::{DroneConfig, FormationConfig};
use quadtwin_twin::scenario_file;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_owned()
}

/// A 10 × 10 grid formation (0.5 m spacing, 4-neighbour graph, the first drone of each row a
/// leader) on the paper's circle, with the twin settings of the paper's set-up.
fn hundred_drones(dir: &Path) -> PathBuf {
    let mut file = scenario_file::load(&root().join("data/scenarios/paper-circle.toml"))
        .unwrap()
        .config;
    let config = &mut file.model;
    let side = 10;
    let name = |k: usize| format!("uav{k:03}");
    config.drones = (0..side * side)
        .map(|k| DroneConfig {
            name: name(k),
            offset_m: [
                ((k % side) as f64 - 4.5) * 0.5,
                ((k / side) as f64 - 4.5) * 0.5,
            ],
            initial_position_m: None,
        })
        .collect();
    let mut edges = Vec::new();
    for row in 0..side {
        for col in 0..side {
            let k = row * side + col;
            if col + 1 < side {
                edges.push([name(k), name(k + 1)]);
            }
            if row + 1 < side {
                edges.push([name(k), name(k + side)]);
            }
        }
    }
    config.formation = FormationConfig {
        leaders: (0..side).map(|row| name(row * side)).collect(),
        edges,
    };
    config.validate().unwrap();
    let path = dir.join("grid-100.toml");
    std::fs::write(&path, file.to_toml().unwrap()).unwrap();
    path
}

/// Starts `quadtwin` (`binary`, or the one built here); stdout is piped when we read it (the
/// emulator's port and summary), and discarded otherwise (an unread pipe would fill and block
/// the monitor).
fn spawn(binary: Option<&str>, args: &[&str], read_stdout: bool) -> Child {
    Command::new(binary.unwrap_or(env!("CARGO_BIN_EXE_quadtwin")))
        .args(args)
        .current_dir(root())
        .stdout(if read_stdout {
            Stdio::piped()
        } else {
            Stdio::null()
        })
        .stderr(Stdio::null())
        .spawn()
        .unwrap()
}

fn peak_rss_kb(pid: u32) -> Option<u64> {
    let text = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    text.lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
}

struct Outcome {
    frames_sent: u64,
    report: serde_json::Value,
    peak_rss_mb: f64,
}

/// Streams `scenario` at `rate_hz` × `speed` for `seconds` of flight to `quadtwin live`
/// (with `--save live.rrd` when `save`).
fn run(dir: &Path, scenario: &Path, rate_hz: f64, speed: f64, seconds: f64, save: bool) -> Outcome {
    let outputs = Outputs {
        save,
        record: false,
    };
    run_monitor(None, dir, scenario, rate_hz, speed, seconds, outputs)
}

/// The monitor's file outputs: `--save live.rrd`, `--record raw.mcap`.
#[derive(Clone, Copy)]
struct Outputs {
    save: bool,
    record: bool,
}

/// [`run`] with `monitor` as the `quadtwin live` binary and the given outputs.
fn run_monitor(
    monitor: Option<&str>,
    dir: &Path,
    scenario: &Path,
    rate_hz: f64,
    speed: f64,
    seconds: f64,
    Outputs { save, record }: Outputs,
) -> Outcome {
    let rate = rate_hz.to_string();
    let speed = speed.to_string();
    let duration = seconds.to_string();
    let mut emulator = spawn(
        None,
        &[
            "sim",
            scenario.to_str().unwrap(),
            "--natnet-serve",
            "--command-port",
            "0",
            "--mocap-rate-hz",
            &rate,
            "--speed",
            &speed,
            "--duration-s",
            &duration,
        ],
        true,
    );
    let mut emulator_out = BufReader::new(emulator.stdout.take().unwrap());
    let mut line = String::new();
    emulator_out.read_line(&mut line).unwrap();
    let port = line
        .split_whitespace()
        .find_map(|w| w.trim_end_matches(',').rsplit_once(':'))
        .and_then(|(_, p)| p.parse::<u16>().ok())
        .unwrap_or_else(|| panic!("no port in {line:?}"))
        .to_string();
    let report = dir.join("live.json");
    let rrd = dir.join("live.rrd");
    let mut config = vec![];
    let scenario_text = scenario.to_str().unwrap().to_owned();
    if scenario.file_name().unwrap() == "grid-100.toml" {
        config = vec!["--config", scenario_text.as_str()];
    }
    let mut args = vec![
        "live",
        "--command-port",
        &port,
        "--report",
        report.to_str().unwrap(),
    ];
    let raw = dir.join("raw.mcap");
    if record {
        args.extend(["--record", raw.to_str().unwrap()]);
    }
    if save {
        args.extend(["--save", rrd.to_str().unwrap()]);
    }
    args.extend(config);
    let mut live = spawn(monitor, &args, false);
    let pid = live.id();
    let mut peak_kb = 0;
    let mut rest = String::new();
    // The emulator ends when the flight does; sample the monitor's memory meanwhile.
    loop {
        peak_kb = peak_kb.max(peak_rss_kb(pid).unwrap_or(0));
        if emulator.try_wait().unwrap().is_some() {
            break;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    std::io::Read::read_to_string(&mut emulator_out, &mut rest).unwrap();
    let summary: serde_json::Value = serde_json::from_str(
        rest.lines()
            .find_map(|l| l.strip_prefix("emulator summary: "))
            .unwrap(),
    )
    .unwrap();
    // Let the queue drain, then stop the monitor with SIGINT, as Ctrl-C would.
    for _ in 0..50 {
        peak_kb = peak_kb.max(peak_rss_kb(pid).unwrap_or(0));
        std::thread::sleep(Duration::from_millis(20));
    }
    Command::new("kill")
        .args(["-INT", &pid.to_string()])
        .status()
        .unwrap();
    let status = live.wait().unwrap();
    assert!(status.success(), "quadtwin live failed");
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    Outcome {
        frames_sent: summary["frames"].as_u64().unwrap(),
        report,
        peak_rss_mb: peak_kb as f64 / 1024.0,
    }
}

fn print(label: &str, o: &Outcome) {
    let live = &o.report["live"];
    let m = &live["meter"];
    println!(
        "{label:<28} sent {:>6} processed {:>6} dropped {:>5} | latency p50 {:.3} ms p99 {:.3} ms max {:.2} ms | {:.0} Hz | peak RSS {:.0} MB",
        o.frames_sent,
        live["frames_processed"],
        live["frames_dropped_queue_full"],
        m["latency_p50_ms"].as_f64().unwrap_or(f64::NAN),
        m["latency_p99_ms"].as_f64().unwrap_or(f64::NAN),
        m["latency_max_ms"].as_f64().unwrap_or(f64::NAN),
        m["rate_hz"].as_f64().unwrap_or(f64::NAN),
        o.peak_rss_mb
    );
}

fn main() {
    let seconds: f64 = std::env::var("QUADTWIN_LIVE_SECONDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(20.0);
    let dir = tempfile::tempdir().unwrap();
    let circle = root().join("data/scenarios/paper-circle.toml");
    let grid = hundred_drones(dir.path());
    println!("live latency, {seconds} s streams on loopback (goal: p99 ≤ 0.5 ms, no drops)");
    if let Ok(monitors) = std::env::var("QUADTWIN_LIVE_MONITORS") {
        let reps: usize = std::env::var("QUADTWIN_LIVE_REPS")
            .ok()
            .and_then(|s| s.parse().ok())
            .unwrap_or(1);
        for rep in 0..reps {
            for save in [true, false] {
                for monitor in monitors.split(':') {
                    let o = run_monitor(
                        Some(monitor),
                        dir.path(),
                        &grid,
                        360.0,
                        1.0,
                        seconds,
                        Outputs {
                            save,
                            record: false,
                        },
                    );
                    let what = if save { "--save" } else { "no save" };
                    print(&format!("100×360 Hz {what} #{rep}"), &o);
                    println!("    monitor {monitor}");
                }
            }
        }
        return;
    }
    print(
        "4 drones × 1000 Hz",
        &run(dir.path(), &circle, 1000.0, 1.0, seconds, true),
    );
    print(
        "100 drones × 360 Hz",
        &run(dir.path(), &grid, 360.0, 1.0, seconds, true),
    );
    // The same without Rerun output: what the sink thread's encoding costs the twin's tail.
    print(
        "  … without --save",
        &run(dir.path(), &grid, 360.0, 1.0, seconds, false),
    );
    // With the raw recording as well: its chunk compression must not reach the twin's tail.
    print(
        "  … with --record too",
        &run_monitor(
            None,
            dir.path(),
            &grid,
            360.0,
            1.0,
            seconds,
            Outputs {
                save: true,
                record: true,
            },
        ),
    );
    // A 10× flood of the first workload (10 000 frames/s): memory must stay bounded (the queue
    // drops what the twin cannot take, counted) and not grow with the stream's length.
    let short = run(dir.path(), &circle, 1000.0, 10.0, seconds, true);
    let long = run(dir.path(), &circle, 1000.0, 10.0, 3.0 * seconds, true);
    print("4 drones × 1000 Hz at 10×", &short);
    print("  … three times as long", &long);
}
