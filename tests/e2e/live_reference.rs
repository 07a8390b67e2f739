//! `quadtwin live --reference-udp`: the reference r(t) as a ground station publishes it, here
//! from the emulator (`sim --natnet-serve --reference-udp-to`), recorded with the poses so that
//! the replay of the raw recording gives the same events.

use std::path::{Path, PathBuf};

use crate::live::{
    deviations, emulator, emulator_summary, event_keys, free_udp_port, live_args, spawn_live,
    stop_live,
};
use crate::support::{quadtwin, quadtwin_ok, read_json, root};

fn channel_config(dir: &Path) -> PathBuf {
    let path = dir.join("channel.toml");
    let base = root().join("data/formation/paper-circle.toml");
    std::fs::write(
        &path,
        format!(
            "extends = {:?}\n\n[reference]\nkind = \"channel\"\n",
            base.to_str().unwrap()
        ),
    )
    .unwrap();
    path
}

#[test]
fn a_channel_config_without_the_stream_is_refused_with_what_to_do() {
    let dir = tempfile::tempdir().unwrap();
    let config = channel_config(dir.path());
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
    let config = channel_config(dir.path());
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
    assert_eq!(replayed["frames"], report["frames"]);
    assert_eq!(event_keys(&replayed), event_keys(&report));
}
