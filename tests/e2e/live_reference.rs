//! `quadtwin live --reference-udp`: the reference r(t) as a ground station publishes it, here
//! from the emulator (`sim --natnet-serve --reference-udp-to`), recorded with the poses so that
//! the replay of the raw recording gives the same events.

use std::path::Path;

use crate::live::{
    deviations, emulator, emulator_summary, event_keys, free_udp_port, live_args, spawn_live,
    stop_live,
};
use crate::reference::channel_config;
use crate::support::{quadtwin, quadtwin_ok, read_json, root};

#[test]
fn a_channel_config_without_the_stream_is_refused_with_what_to_do() {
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

#[test]
fn the_streamed_reference_drives_the_live_twin_and_its_recording_replays_to_the_same_events() {
    let dir = tempfile::tempdir().unwrap();
    let config = channel_config(dir.path(), "");
    let raw = dir.path().join("raw.mcap");
    let reference_port = free_udp_port().to_string();
    let to = format!("127.0.0.1:{reference_port}");
    let (emu, port) = emulator(
        "paper-circle-faults.toml",
        &[
            "--speed",
            "4",
            "--duration-s",
            "16",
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
    let report = read_json(Path::new(&report_path));
    let sent = summary["frames"].as_u64().unwrap();
    let stream = &report["live"]["reference"];
    assert_eq!(stream["accepted"].as_u64().unwrap(), sent, "{stream:#}");
    assert!(
        stream["skipped"].as_object().unwrap().is_empty(),
        "{stream:#}"
    );
    // The only deviations are uav2's motor fault from 14 s: none before it, none elsewhere.
    let devs = deviations(&report);
    assert!(!devs.is_empty(), "{stdout}");
    for e in &devs {
        let start = e["start_s"].as_f64().unwrap();
        assert!(
            e["drone"] == "uav2" && (14.0..14.5).contains(&start),
            "{devs:#?}"
        );
    }
    assert!(stdout.contains("EVENT deviation uav2"), "{stdout}");
    // The raw recording carries the reference: its replay with the same config gives the
    // same events.
    let replayed = dir.path().join("replayed.json");
    quadtwin_ok(&[
        "replay",
        raw.to_str().unwrap(),
        "--config",
        config.to_str().unwrap(),
        "--report",
        replayed.to_str().unwrap(),
    ]);
    let replayed = read_json(&replayed);
    assert_eq!(
        replayed["frames"], report["frames"],
        "{:#} {:#}",
        replayed["input_skips"], report["live"]
    );
    assert_eq!(event_keys(&replayed), event_keys(&report));
}

#[test]
fn a_monitor_started_2_10_and_100_frames_into_a_manoeuvre_judges_within_a_second_without_false_alarm()
 {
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
