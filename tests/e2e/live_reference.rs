//! `quadtwin live --reference-udp`: the reference r(t) as a ground station publishes it, here
//! from the emulator (`sim --natnet-serve --reference-udp-to`), recorded with the poses so that
//! the replay of the raw recording gives the same events.

use std::path::Path;

use crate::live::{
    deviations, emulator, emulator_summary, event_keys, free_udp_port, live_args, spawn_live,
    stop_live,
};
use crate::reference::channel_config;
use serde_json::Value;

use crate::support::{quadtwin, quadtwin_ok, read_json, root, scenario};

#[test]
fn a_channel_config_without_the_stream_is_refused_with_what_to_do() {
    let _one_at_a_time = crate::support::timing_lock();
    let dir = tempfile::tempdir().unwrap();
    let config = channel_config(dir.path(), "");
    let out = quadtwin(&[
        "live",
        "--config",
        config.to_str().unwrap(),
        "--duration-s",
        "1",
    ]);
    assert_eq!(out.status.code(), Some(3));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("--reference-udp"), "{stderr}");
    assert!(stderr.contains("reference.kind = \"channel\""), "{stderr}");
}

/// What one live session gave and what the replay of its raw recording gave.
struct Session {
    live: Value,
    replayed: Value,
    stdout: String,
    frames_sent: u64,
}

/// Streams `scenario_file` from the emulator with the reference stream at `speed`, monitors it
/// live with the channel config and `--record`, then replays the raw recording.
fn stream_and_replay(scenario_file: &str, speed: &str, duration_s: &str) -> Session {
    let dir = tempfile::tempdir().unwrap();
    let config = channel_config(dir.path(), "");
    let raw = dir.path().join("raw.mcap");
    let to = format!("127.0.0.1:{}", free_udp_port());
    let (emu, port) = emulator(
        scenario_file,
        &[
            "--speed",
            speed,
            "--duration-s",
            duration_s,
            "--reference-udp-to",
            &to,
        ],
    );
    let args = live_args(
        port,
        dir.path(),
        &[
            "--config",
            config.to_str().unwrap(),
            "--reference-udp",
            &to,
            "--record",
            raw.to_str().unwrap(),
        ],
    );
    let (report_path, live) = spawn_live(&args);
    let summary = emulator_summary(emu);
    let stdout = stop_live(live);
    let live = read_json(Path::new(&report_path));
    let replayed = dir.path().join("replayed.json");
    quadtwin_ok(&[
        "replay",
        raw.to_str().unwrap(),
        "--config",
        config.to_str().unwrap(),
        "--report",
        replayed.to_str().unwrap(),
    ]);
    Session {
        live,
        replayed: read_json(&replayed),
        stdout,
        frames_sent: summary["frames"].as_u64().unwrap(),
    }
}

/// The stream was taken whole, and the raw recording (which carries the reference) replays
/// with the same config to the same frames and events.
fn assert_stream_whole_and_replay_agrees(s: &Session) {
    let stream = &s.live["live"]["reference"];
    assert_eq!(
        stream["accepted"].as_u64().unwrap(),
        s.frames_sent,
        "{stream:#}"
    );
    assert!(
        stream["skipped"].as_object().unwrap().is_empty(),
        "{stream:#}"
    );
    assert_eq!(
        s.replayed["frames"], s.live["frames"],
        "{:#} {:#}",
        s.replayed["input_skips"], s.live["live"]
    );
    assert_eq!(event_keys(&s.replayed), event_keys(&s.live));
}

/// Deviations only on `drone`, starting within `window_s` (and at least one).
fn assert_deviations_only(s: &Session, drone: &str, window_s: std::ops::Range<f64>) {
    let devs = deviations(&s.live);
    assert!(!devs.is_empty(), "{}", s.stdout);
    for e in &devs {
        let start = e["start_s"].as_f64().unwrap();
        assert!(
            e["drone"] == drone && window_s.contains(&start),
            "{devs:#?}"
        );
    }
    assert!(
        s.stdout.contains(&format!("EVENT deviation {drone}")),
        "{}",
        s.stdout
    );
}

#[test]
fn the_streamed_reference_drives_the_live_twin_and_its_recording_replays_to_the_same_events() {
    let _one_at_a_time = crate::support::timing_lock();
    let s = stream_and_replay("paper-circle-faults.toml", "4", "16");
    // The only deviations are uav2's motor fault from 14 s: none before it, none elsewhere.
    assert_deviations_only(&s, "uav2", 14.0..14.5);
    assert_stream_whole_and_replay_agrees(&s);
}

#[test]
fn a_ramp_down_circle_streamed_live_flags_only_its_motor_fault_and_replays_to_the_same_events() {
    let _one_at_a_time = crate::support::timing_lock();
    let dir = tempfile::tempdir().unwrap();
    // circle-stop: up from 1 s, cruise 5–10 s, down 10–14 s, then held; uav3 loses half of
    // rotor 2's thrust during the ramp-down.
    let scenario_path = dir.path().join("circle-stop-fault.toml");
    std::fs::write(
        &scenario_path,
        format!(
            "extends = {:?}\n[[faults]]\ndrone = \"uav3\"\nkind = \"motor-thrust-loss\"\n\
             start_s = 11.0\nend_s = 12.5\nmotor = 2\nloss_fraction = 0.5\n",
            scenario("circle-stop.toml").to_str().unwrap()
        ),
    )
    .unwrap();
    let s = stream_and_replay(scenario_path.to_str().unwrap(), "4", "15");
    assert_deviations_only(&s, "uav3", 11.0..11.5);
    let others: Vec<_> = s.live["events"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|e| e["kind"] != "mocap" && e["drone"] != "uav3")
        .collect();
    assert!(others.is_empty(), "{others:#?}");
    assert_stream_whole_and_replay_agrees(&s);
}

#[test]
fn a_monitor_started_2_10_and_100_frames_into_a_manoeuvre_judges_within_a_second_without_false_alarm()
 {
    let _one_at_a_time = crate::support::timing_lock();
    let dir = tempfile::tempdir().unwrap();
    let config = channel_config(dir.path(), "");
    // 12 s into the circle the drones fly at 2.7 m/s with ~22° of tilt.
    for frames in [2u32, 10, 100] {
        let skip = format!("{}", 12.0 + f64::from(frames) / 240.0);
        let to = format!("127.0.0.1:{}", free_udp_port());
        let (emu, port) = emulator(
            "paper-circle.toml",
            &[
                "--speed",
                "4",
                "--duration-s",
                "15",
                "--skip-s",
                &skip,
                "--reference-udp-to",
                &to,
            ],
        );
        let run = dir.path().join(format!("join-{frames}"));
        std::fs::create_dir_all(&run).unwrap();
        let args = live_args(
            port,
            &run,
            &["--config", config.to_str().unwrap(), "--reference-udp", &to],
        );
        let (report_path, live) = spawn_live(&args);
        emulator_summary(emu);
        stop_live(live);
        let report = read_json(Path::new(&report_path));
        assert!(
            report["frames"].as_u64().unwrap() > 600,
            "{frames}: {report:#}"
        );
        let events: Vec<_> = report["events"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|e| e["kind"] != "mocap")
            .collect();
        assert!(events.is_empty(), "{frames} frames in: {events:#?}");
        for d in report["drones"].as_array().unwrap() {
            let from = d["judged_from_s"].as_f64();
            assert!(from.is_some_and(|t| t < 1.0), "{frames} frames in: {d:#}");
        }
    }
}

/// The Python sender of the README's "Live reference stream", as printed there.
fn readme_sender() -> String {
    let readme = std::fs::read_to_string(root().join("README.md")).unwrap();
    let from = readme.find("A sender in Python:").unwrap();
    let code = &readme[from..];
    let start = code.find("```python\n").unwrap() + "```python\n".len();
    let end = code[start..].find("```").unwrap();
    code[start..start + end].to_owned()
}

#[test]
fn the_readmes_python_sender_publishes_datagrams_the_stream_accepts() {
    let _one_at_a_time = crate::support::timing_lock();
    use quadtwin_ingest::reference_stream::{ReferenceClock, ReferenceStream};
    let socket = std::net::UdpSocket::bind("127.0.0.1:9870").unwrap();
    socket
        .set_read_timeout(Some(std::time::Duration::from_secs(5)))
        .unwrap();
    let mut sender = std::process::Command::new(crate::support::python())
        .args(["-c", &readme_sender()])
        .spawn()
        .unwrap();
    let mut stream = ReferenceStream::new();
    let mut buf = [0u8; 2048];
    let mut radii = Vec::new();
    while radii.len() < 50 {
        let n = socket.recv(&mut buf).unwrap();
        if let Some(sample) = stream.accept(&buf[..n]) {
            assert_eq!(sample.clock, ReferenceClock::Unix);
            radii.push(sample.position_m.xy().norm());
        }
    }
    let _ = sender.kill();
    let _ = sender.wait();
    assert!(stream.counts().skipped.is_empty(), "{:?}", stream.counts());
    assert!(radii.iter().all(|r| (r - 2.0).abs() < 1e-9), "{radii:?}");
}
