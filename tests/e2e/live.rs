//! `quadtwin live` against the Motive emulator (`quadtwin sim --natnet-serve`), end to end on
//! 127.0.0.1: NatNet 3.1 and 4.1, unicast and multicast, nominal and faulty flights, packet
//! faults, the raw recording replayed, Ctrl-C and kill -9, a server restart.
//!
//! The emulator streams faster than real time (`--speed`); the twin follows Motive's frame
//! clock, not the wall clock, so what it computes is the same as in real time.

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::Value;

use crate::support::{
    assert_rrd_verifies, quadtwin, quadtwin_bin, quadtwin_ok, read_json, root, rows, rrd_entities,
    scenario,
};

/// A process of ours, killed (by its PID, through the handle) when dropped.
pub(crate) struct Proc {
    child: Child,
    stdout: Option<BufReader<std::process::ChildStdout>>,
}

impl Proc {
    pub(crate) fn spawn(args: &[&str]) -> Self {
        let mut child = Command::new(quadtwin_bin())
            .args(args)
            .current_dir(root())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let stdout = child.stdout.take().map(BufReader::new);
        Self { child, stdout }
    }

    /// Reads stdout lines until one contains `needle`; returns it.
    pub(crate) fn wait_for_line(&mut self, needle: &str) -> String {
        let out = self.stdout.as_mut().unwrap();
        let mut line = String::new();
        loop {
            line.clear();
            let n = out.read_line(&mut line).unwrap();
            assert!(n > 0, "process ended before printing {needle:?}");
            if line.contains(needle) {
                return line;
            }
        }
    }

    /// Waits for the exit (killing the process after `timeout`), returns (success, stdout rest,
    /// stderr).
    pub(crate) fn finish(mut self, timeout: Duration) -> (bool, String, String) {
        let started = Instant::now();
        let status = loop {
            if let Some(status) = self.child.try_wait().unwrap() {
                break status;
            }
            if started.elapsed() > timeout {
                let _ = self.child.kill();
                panic!("process did not end within {timeout:?}");
            }
            std::thread::sleep(Duration::from_millis(20));
        };
        let mut stdout = String::new();
        if let Some(mut out) = self.stdout.take() {
            std::io::Read::read_to_string(&mut out, &mut stdout).unwrap();
        }
        let mut stderr = String::new();
        if let Some(mut err) = self.child.stderr.take() {
            std::io::Read::read_to_string(&mut err, &mut stderr).unwrap();
        }
        (status.success(), stdout, stderr)
    }

    pub(crate) fn signal(&self, name: &str) {
        let ok = Command::new("kill")
            .args([&format!("-{name}"), &self.child.id().to_string()])
            .status()
            .unwrap()
            .success();
        assert!(ok, "kill -{name} failed");
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// A free UDP port on loopback (for a multicast data port).
pub(crate) fn free_udp_port() -> u16 {
    std::net::UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// Starts the emulator on an ephemeral command port; returns it and the port.
pub(crate) fn emulator(scenario_file: &str, extra: &[&str]) -> (Proc, u16) {
    emulator_on(scenario_file, 0, extra)
}

/// Starts the emulator on `port` (0: ephemeral); returns it and the port it listens on.
fn emulator_on(scenario_file: &str, port: u16, extra: &[&str]) -> (Proc, u16) {
    let path = scenario(scenario_file);
    let port = port.to_string();
    let mut args = vec![
        "sim",
        path.to_str().unwrap(),
        "--natnet-serve",
        "--command-port",
        &port,
    ];
    args.extend_from_slice(extra);
    let mut proc = Proc::spawn(&args);
    let line = proc.wait_for_line("NatNet server");
    let port = line
        .split_whitespace()
        .find_map(|w| w.trim_end_matches(',').rsplit_once(':'))
        .and_then(|(_, p)| p.parse().ok())
        .unwrap_or_else(|| panic!("no port in {line:?}"));
    (proc, port)
}

/// The emulator's closing JSON summary.
pub(crate) fn emulator_summary(proc: Proc) -> Value {
    let (ok, stdout, stderr) = proc.finish(Duration::from_secs(120));
    assert!(ok, "emulator failed:\n{stderr}");
    let line = stdout
        .lines()
        .find_map(|l| l.strip_prefix("emulator summary: "))
        .unwrap_or_else(|| panic!("no summary in {stdout}"));
    serde_json::from_str(line).unwrap()
}

pub(crate) fn live_args(port: u16, dir: &Path, extra: &[&str]) -> Vec<String> {
    let mut args: Vec<String> = vec![
        "live".into(),
        "--command-port".into(),
        port.to_string(),
        "--report".into(),
        dir.join("live.json").display().to_string(),
    ];
    args.extend(extra.iter().map(|s| s.to_string()));
    args
}

/// Starts `quadtwin live`; returns its report path and the process.
pub(crate) fn spawn_live(args: &[String]) -> (String, Proc) {
    let refs: Vec<&str> = args.iter().map(String::as_str).collect();
    let proc = Proc::spawn(&refs);
    let report_path = args
        .iter()
        .position(|a| a == "--report")
        .map(|i| args[i + 1].clone())
        .unwrap();
    (report_path, proc)
}

/// Stops the monitor as a user would, with Ctrl-C, once the last datagrams are in.
pub(crate) fn stop_live(live: Proc) -> String {
    std::thread::sleep(Duration::from_millis(300));
    live.signal("INT");
    let (ok, stdout, stderr) = live.finish(Duration::from_secs(30));
    assert!(ok, "live failed:\n{stdout}\n{stderr}");
    stdout
}

pub(crate) fn deviations(report: &Value) -> Vec<&Value> {
    report["events"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|e| e["kind"] == "deviation")
        .collect()
}

/// Events as comparable tuples: kind, drone, detail, start and end to the millisecond.
pub(crate) fn event_keys(report: &Value) -> Vec<(String, String, String, i64, i64)> {
    let ms = |v: &Value| (v.as_f64().unwrap() * 1000.0).round() as i64;
    let mut keys: Vec<_> = report["events"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| {
            (
                e["kind"].as_str().unwrap().to_owned(),
                e["drone"].as_str().unwrap().to_owned(),
                e["detail"].as_str().unwrap_or("").to_owned(),
                ms(&e["start_s"]),
                ms(&e["end_s"]),
            )
        })
        .collect();
    keys.sort();
    keys
}

/// Runs a whole emulated flight through `quadtwin live`; returns (live report, emulator
/// summary, live stdout).
fn emulate_and_monitor(
    scenario_file: &str,
    emulator_extra: &[&str],
    live_extra: &[&str],
    dir: &Path,
) -> (Value, Value, String) {
    let (emu, port) = emulator(scenario_file, emulator_extra);
    let args = live_args(port, dir, live_extra);
    let (report_path, live) = spawn_live(&args);
    let summary = emulator_summary(emu);
    let stdout = stop_live(live);
    (read_json(Path::new(&report_path)), summary, stdout)
}

#[test]
fn nominal_flight_over_unicast_3_1_raises_no_deviation() {
    let _one_at_a_time = crate::support::timing_lock();
    let dir = tempfile::tempdir().unwrap();
    let (report, emu, stdout) = emulate_and_monitor(
        "paper-circle.toml",
        &[
            "--natnet-version",
            "3.1",
            "--speed",
            "4",
            "--duration-s",
            "12",
        ],
        &[],
        dir.path(),
    );
    let live = &report["live"];
    let sent = emu["frames"].as_u64().unwrap();
    assert_eq!(sent, 12 * 240 + 1, "{emu}");
    // Loopback, no packet faults: every frame arrives and is processed.
    assert_eq!(live["frames_processed"].as_u64().unwrap(), sent, "{live:#}");
    assert_eq!(live["frames_dropped_queue_full"], 0, "{live:#}");
    assert_eq!(live["assembly"]["frame_number_gaps"], 0, "{live:#}");
    assert!(deviations(&report).is_empty(), "{:#}", report["events"]);
    assert!(stdout.contains("connected: "), "{stdout}");
    for d in report["drones"].as_array().unwrap() {
        // Y-up stream converted back to Z up: the drones fly at their 1 m altitude set-point
        // and the formation error stays small.
        assert!(d["formation_error_rms_m"].as_f64().unwrap() < 0.05, "{d}");
        assert!(d["pitch"]["rms_deg"].as_f64().unwrap() < 0.3, "{d}");
    }
    assert!(live["meter"]["latency_p99_ms"].as_f64().unwrap() > 0.0);
}

#[test]
fn faulty_flight_over_unicast_4_1_is_flagged_live_and_the_recording_replays_to_the_same_events() {
    let _one_at_a_time = crate::support::timing_lock();
    let dir = tempfile::tempdir().unwrap();
    let raw = dir.path().join("raw.mcap");
    let (report, emu, stdout) = emulate_and_monitor(
        "paper-circle-faults.toml",
        &["--natnet-version", "4.1", "--speed", "4"],
        &["--record", raw.to_str().unwrap()],
        dir.path(),
    );
    let sent = emu["frames"].as_u64().unwrap();
    assert_eq!(report["live"]["frames_processed"].as_u64().unwrap(), sent);
    // The same faults as in the replay test, flagged on the right drone and axis.
    let devs = deviations(&report);
    for (drone, axis, window) in [
        ("uav2", "roll", 14.0..14.5),
        ("uav2", "pitch", 14.0..14.5),
        ("uav4", "roll", 19.0..20.0),
    ] {
        let hit = devs.iter().any(|e| {
            e["drone"] == drone
                && (axis == "roll" || e["detail"] == axis)
                && window.contains(&e["start_s"].as_f64().unwrap())
        });
        assert!(hit, "{drone} {axis}: {devs:#?}");
    }
    // Alerts were printed when they started, before the event's end.
    assert!(stdout.contains("ALERT uav2"), "{stdout}");
    assert!(stdout.contains("EVENT deviation uav2"), "{stdout}");
    // Each deviation diagnosed once it ended: uav2's rotor 1 lost half its thrust.
    assert!(stdout.contains("DIAGNOSIS uav2: rotor 1 lost"), "{stdout}");

    // The raw recording replays to exactly the same events.
    let replayed = dir.path().join("replayed.json");
    quadtwin_ok(&[
        "replay",
        raw.to_str().unwrap(),
        "--report",
        replayed.to_str().unwrap(),
    ]);
    let replayed = read_json(&replayed);
    assert_eq!(replayed["frames"], report["frames"]);
    assert_eq!(event_keys(&replayed), event_keys(&report));
    assert!(!event_keys(&report).is_empty());
}

#[test]
fn multicast_streams_are_received_for_3_1_and_4_1() {
    let _one_at_a_time = crate::support::timing_lock();
    for version in ["3.1", "4.1"] {
        let dir = tempfile::tempdir().unwrap();
        let data_port = free_udp_port().to_string();
        let (report, emu, _) = emulate_and_monitor(
            "paper-circle.toml",
            &[
                "--natnet-version",
                version,
                "--speed",
                "4",
                "--duration-s",
                "6",
                "--multicast",
                "--data-port",
                &data_port,
            ],
            &["--multicast", "--data-port", &data_port],
            dir.path(),
        );
        let sent = emu["frames"].as_u64().unwrap();
        let processed = report["live"]["frames_processed"].as_u64().unwrap();
        assert_eq!(
            processed, sent,
            "NatNet {version} multicast: {:#}",
            report["live"]
        );
        assert!(
            deviations(&report).is_empty(),
            "{version}: {:#}",
            report["events"]
        );
    }
}

#[test]
fn packet_faults_are_counted_and_do_not_crash_the_monitor() {
    let _one_at_a_time = crate::support::timing_lock();
    let dir = tempfile::tempdir().unwrap();
    let (report, emu, _) = emulate_and_monitor(
        "paper-circle.toml",
        &[
            "--speed",
            "4",
            "--duration-s",
            "8",
            "--loss",
            "0.05",
            "--duplicate",
            "0.03",
            "--reorder",
            "0.03",
            "--truncate",
            "0.02",
            "--garbage",
            "0.02",
            "--fault-seed",
            "7",
        ],
        &[],
        dir.path(),
    );
    let live = &report["live"];
    let client = &live["client"];
    let n = |v: &Value| v.as_u64().unwrap();
    let sent = n(&emu["frames"]);
    let lost = n(&emu["dropped"]);
    let truncated = n(&emu["truncated"]);
    let garbage = n(&emu["garbage"]);
    let reordered = n(&emu["reordered"]);
    let duplicated = n(&emu["duplicated"]);
    assert!(lost > 0 && truncated > 0 && garbage > 0 && reordered > 0 && duplicated > 0);
    // Every frame that arrived intact reached the twin, unless it came after a newer one: a
    // frame held back by the reorder fault is dropped as out of order (unless the frame it was
    // held behind was itself lost).
    let processed = n(&live["frames_processed"]);
    let out_of_order = n(&client["out_of_order_frames"]);
    assert_eq!(
        processed + out_of_order,
        sent - lost - truncated - garbage,
        "{emu:#}\n{live:#}"
    );
    assert!(out_of_order > 0 && out_of_order <= reordered, "{client:#}");
    assert_eq!(n(&client["duplicate_frames"]), duplicated, "{client:#}");
    // Truncated datagrams fail to decode; garbage either fails or is an unknown message id.
    let decode_errors = n(&client["decode_errors_total"]);
    assert!(decode_errors >= truncated, "{client:#}");
    assert!(
        decode_errors + n(&client["ignored_messages"]) >= truncated + garbage,
        "{client:#}"
    );
    // Lost frames leave gaps in the frame numbers, counted.
    assert!(
        n(&live["assembly"]["frame_number_gaps"]) >= lost,
        "{live:#}"
    );
    // Gaps of single frames are not mocap dropouts worth a deviation.
    assert!(deviations(&report).is_empty(), "{:#}", report["events"]);
}

#[test]
fn ctrl_c_finalizes_the_files_and_kill_9_leaves_a_readable_recording() {
    let _one_at_a_time = crate::support::timing_lock();
    // Ctrl-C mid-flight: the recording has its summary, the report is written.
    let dir = tempfile::tempdir().unwrap();
    let raw = dir.path().join("raw.mcap");
    let rrd = dir.path().join("live.rrd");
    let (emu, port) = emulator("paper-circle.toml", &["--speed", "2"]);
    let args = live_args(
        port,
        dir.path(),
        &[
            "--record",
            raw.to_str().unwrap(),
            "--save",
            rrd.to_str().unwrap(),
        ],
    );
    let (report_path, mut live) = spawn_live(&args);
    live.wait_for_line("rigid bodies:");
    std::thread::sleep(Duration::from_secs(3));
    live.signal("INT");
    let (ok, stdout, stderr) = live.finish(Duration::from_secs(30));
    assert!(ok, "{stdout}\n{stderr}");
    drop(emu);
    let report = read_json(Path::new(&report_path));
    let frames = report["live"]["frames_processed"].as_u64().unwrap();
    let untracked = report["live"]["assembly"]["untracked_poses"]
        .as_u64()
        .unwrap();
    assert!(frames > 240, "{report:#}");
    // Read by the official Python reader: finalized (summary written), every tracked pose.
    let summary = crate::support::mcap_summary(&raw);
    assert_eq!(summary["has_summary"], true, "{summary:#}");
    let poses: u64 = ["uav1", "uav2", "uav3", "uav4"]
        .iter()
        .map(|d| {
            summary["topics"][format!("/{d}/pose")]["count"]
                .as_u64()
                .unwrap()
        })
        .sum();
    assert_eq!(poses, 4 * frames - untracked, "{summary:#}");
    // The .rrd was finalized too: Rerun's own checker accepts it, one row per frame (none was
    // left out of the Rerun output).
    assert_eq!(report["live"]["rerun_frames_skipped"], 0, "{report:#}");
    assert_rrd_verifies(&rrd);
    let entities = rrd_entities(&rrd);
    assert_eq!(rows(&entities, "/world/drones/uav1"), frames);
    assert_eq!(rows(&entities, "/plots/uav3/pitch/twin"), frames);

    // kill -9 mid-flight: no summary, but everything up to the last flush replays.
    let raw9 = dir.path().join("raw9.mcap");
    let (emu, port) = emulator("paper-circle.toml", &["--speed", "2"]);
    let args = live_args(port, dir.path(), &["--record", raw9.to_str().unwrap()]);
    let (_, mut live) = spawn_live(&args);
    live.wait_for_line("rigid bodies:");
    std::thread::sleep(Duration::from_secs(3));
    live.signal("KILL");
    let _ = live.finish(Duration::from_secs(10));
    drop(emu);
    let out = quadtwin(&["replay", raw9.to_str().unwrap()]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // At 2× speed for ≥ 3 s, with a flush at least every second: well over 2 s of flight.
    let replayed = dir.path().join("r9.json");
    quadtwin_ok(&[
        "replay",
        raw9.to_str().unwrap(),
        "--report",
        replayed.to_str().unwrap(),
    ]);
    let r9 = read_json(&replayed);
    assert!(r9["duration_s"].as_f64().unwrap() > 2.0, "{r9:#}");
}

#[test]
fn the_monitor_reconnects_when_the_server_restarts() {
    let _one_at_a_time = crate::support::timing_lock();
    let dir = tempfile::tempdir().unwrap();
    let (emu, port) = emulator("paper-circle.toml", &["--speed", "4", "--duration-s", "4"]);
    let args = live_args(port, dir.path(), &[]);
    let (report_path, mut live) = spawn_live(&args);
    live.wait_for_line("rigid bodies:");
    let first = emulator_summary(emu);
    // The same port again: Motive restarted (frame numbers and timestamps start over).
    let (emu, _) = emulator_on(
        "paper-circle.toml",
        port,
        &["--speed", "4", "--duration-s", "4"],
    );
    let second = emulator_summary(emu);
    let stdout = stop_live(live);
    let report = read_json(Path::new(&report_path));
    let live = &report["live"];
    assert_eq!(live["connections"], 2, "{live:#}\n{stdout}");
    assert!(
        live["assembly"]["clock_jumps"].as_u64().unwrap() >= 1,
        "{live:#}"
    );
    let sent = first["frames"].as_u64().unwrap() + second["frames"].as_u64().unwrap();
    assert_eq!(live["frames_processed"].as_u64().unwrap(), sent, "{live:#}");
}

/// The emulator's datagrams, captured off the wire by a bare UDP client, decoded by OptiTrack's
/// own Python depacketizer (natnetsdk 4.1.1, `scripts/pytools/natnet_decode.py`) and by ours:
/// the same frames, bodies and poses — and Y up on the wire, as Motive streams by default.
#[test]
fn the_emulators_datagrams_decode_the_same_in_natnetsdk() {
    let _one_at_a_time = crate::support::timing_lock();
    use quadtwin_ingest::natnet::{ConnectRequest, Message, Version, encode, parse};
    use std::net::UdpSocket;

    for (version, flag) in [(Version::V3_1, "3.1"), (Version::V4_1, "4.1")] {
        let (emu, port) = emulator(
            "paper-circle-faults.toml",
            &["--natnet-version", flag, "--duration-s", "1"],
        );
        let socket = UdpSocket::bind("127.0.0.1:0").unwrap();
        socket
            .set_read_timeout(Some(Duration::from_secs(5)))
            .unwrap();
        let server = ("127.0.0.1", port);
        let send = |m: &Message| socket.send_to(&encode(m, version), server).unwrap();
        send(&Message::Connect(ConnectRequest::default()));
        let mut datagrams: Vec<Vec<u8>> = Vec::new();
        let mut buf = vec![0u8; 65536];
        let mut asked_models = false;
        while datagrams.len() < 60 {
            let (n, _) = socket.recv_from(&mut buf).unwrap();
            let datagram = buf[..n].to_vec();
            match parse(&datagram, version).unwrap() {
                Message::ServerInfo(info) if !asked_models => {
                    assert_eq!(info.bitstream(), version);
                    send(&Message::RequestModelDef);
                    asked_models = true;
                }
                Message::ModelDef(_) | Message::FrameOfData(_) => datagrams.push(datagram),
                _ => {}
            }
        }
        drop(emu);

        let dir = tempfile::tempdir().unwrap();
        let lines: String = datagrams
            .iter()
            .map(|d| {
                let hex: String = d.iter().map(|b| format!("{b:02x}")).collect();
                format!("{flag} {hex}\n")
            })
            .collect();
        let path = dir.path().join("wire.txt");
        std::fs::write(&path, lines).unwrap();
        let decoded = quadtwin_test_support::pytool_json("natnet_decode.py", &[path.as_os_str()]);
        let decoded = decoded.as_array().unwrap();
        assert_eq!(decoded.len(), datagrams.len());

        let mut frames = 0;
        for (d, py) in datagrams.iter().zip(decoded) {
            assert!(py["error"].is_null(), "natnetsdk at {flag}: {py}");
            match parse(d, version).unwrap() {
                Message::ModelDef(models) => {
                    let names: Vec<String> =
                        models.rigid_bodies().map(|b| b.name.clone()).collect();
                    assert_eq!(names, ["uav1", "uav2", "uav3", "uav4"]);
                    let text = py["decoded"].to_string();
                    for name in &names {
                        assert!(text.contains(&format!("\"{name}\"")), "{text}");
                    }
                }
                Message::FrameOfData(ours) => {
                    frames += 1;
                    let p = &py["decoded"];
                    assert_eq!(
                        p["prefix_data"]["frame_number"].as_i64().unwrap(),
                        i64::from(ours.frame_number)
                    );
                    let ts = p["suffix_data"]["timestamp"].as_f64().unwrap();
                    assert!((ts - ours.timestamp_s).abs() < 1e-12);
                    let bodies = p["rigid_body_data"]["rigid_body_list"].as_array().unwrap();
                    assert_eq!(bodies.len(), ours.rigid_bodies.len());
                    for (pb, ob) in bodies.iter().zip(&ours.rigid_bodies) {
                        assert_eq!(pb["id_num"].as_i64().unwrap(), i64::from(ob.id));
                        assert_eq!(pb["tracking_valid"], ob.tracking_valid);
                        let pos: Vec<f32> = pb["pos"]
                            .as_array()
                            .unwrap()
                            .iter()
                            .map(|v| v.as_f64().unwrap() as f32)
                            .collect();
                        let rot: Vec<f32> = pb["rot"]
                            .as_array()
                            .unwrap()
                            .iter()
                            .map(|v| v.as_f64().unwrap() as f32)
                            .collect();
                        assert_eq!(pos, ob.position);
                        assert_eq!(rot, ob.orientation_xyzw);
                        // Motive's default world is Y up: the drones hover at y ≈ 1 m.
                        assert!((pos[1] - 1.0).abs() < 0.1, "{pos:?}");
                    }
                }
                other => panic!("unexpected {other:?}"),
            }
        }
        assert!(frames > 50);
    }
}
