//! `quadtwin live` when others talk too or the stream stops: 100 000 random datagrams and
//! spoofed NAT_SERVERINFO from another port of the server's IP change nothing but a counter; a
//! server name with terminal escape codes is printed escaped; a stream that stops for longer
//! than `tracking_loss_s` raises "stream stalled" (terminal, report, Rerun) and its recovery; a
//! 2 kHz stream is assembled frame by frame, and its raw recording replays every frame.

use std::net::{Ipv4Addr, SocketAddr, UdpSocket};
use std::path::Path;
use std::time::Duration;

use quadtwin_ingest::natnet::{Message, ServerInfo, Version, try_encode};
use serde_json::Value;

use crate::live::{Proc, emulator, emulator_summary, event_keys, live_args, spawn_live, stop_live};
use crate::support::{
    assert_rrd_verifies, fast_physics_scenario, read_json, replay_report, rrd_entities,
};

/// Random datagrams sent from the foreign socket.
const RANDOM_DATAGRAMS: u64 = 100_000;
/// Spoofed server infos among them (bitstream 3.0, another application).
const SPOOFED_INFOS: u64 = 20;

/// A server info as a hostile host would send it (`natnet_version` 3.0 switches a client
/// that believed it to a bitstream the real server does not speak).
fn server_info(app_name: &str, natnet_version: [u8; 4]) -> ServerInfo {
    ServerInfo {
        app_name: app_name.to_owned(),
        app_version: [3, 0, 0, 0],
        natnet_version,
        clock_hz: Some(10_000_000),
        data_port: 1511,
        multicast: false,
        multicast_group: Ipv4Addr::UNSPECIFIED,
    }
}

/// The address `quadtwin live` receives on, from its "connecting … from ADDR" line.
fn client_address(live: &mut Proc) -> SocketAddr {
    let line = live.wait_for_line("connecting to NatNet server");
    let port: u16 = line
        .trim()
        .rsplit_once(':')
        .and_then(|(_, p)| p.parse().ok())
        .unwrap_or_else(|| panic!("no client port in {line:?}"));
    SocketAddr::from((Ipv4Addr::LOCALHOST, port))
}

/// From a socket of its own on 127.0.0.1 (the server's IP, another port): the spoofed server
/// infos and [`RANDOM_DATAGRAMS`] random datagrams (a third of them with the frame's message
/// id), paced so that the flood lasts about `over`.
fn flood(to: SocketAddr, over: Duration) -> u64 {
    let socket = UdpSocket::bind((Ipv4Addr::LOCALHOST, 0)).unwrap();
    let spoof = try_encode(
        &Message::ServerInfo(server_info("Motive", [3, 0, 0, 0])),
        Version::new(3, 0),
    )
    .unwrap();
    let mut state = 0x9E37_79B9_7F4A_7C15_u64;
    let mut next = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        state
    };
    let batches = 1000;
    let per_batch = RANDOM_DATAGRAMS / batches;
    let mut sent = 0;
    for batch in 0..batches {
        if batch % (batches / SPOOFED_INFOS) == 0 {
            socket.send_to(&spoof, to).unwrap();
            sent += 1;
        }
        for k in 0..per_batch {
            let len = 1 + (next() % 300) as usize;
            let mut bytes: Vec<u8> = (0..len).map(|_| next() as u8).collect();
            if k % 3 == 0 && len >= 2 {
                bytes[..2].copy_from_slice(&7u16.to_le_bytes());
            }
            socket.send_to(&bytes, to).unwrap();
            sent += 1;
        }
        std::thread::sleep(over / batches as u32);
    }
    sent
}

/// One emulated faulty flight through `live`; with `hostile`, the flood runs meanwhile.
/// Returns the live report, the emulator's summary, live's stdout and what the flood sent.
fn monitored(dir: &Path, hostile: bool) -> (Value, Value, String, u64) {
    let (emu, port) = emulator(
        "paper-circle-faults.toml",
        &["--speed", "2", "--duration-s", "16"],
    );
    let (report_path, mut live) = spawn_live(&live_args(port, dir, &[]));
    let client = client_address(&mut live);
    let flooder = hostile.then(|| {
        live.wait_for_line("connected: ");
        std::thread::spawn(move || flood(client, Duration::from_secs(6)))
    });
    let summary = emulator_summary(emu);
    let sent = flooder.map_or(0, |f| f.join().unwrap());
    let stdout = stop_live(live);
    (read_json(Path::new(&report_path)), summary, stdout, sent)
}

#[test]
fn foreign_datagrams_and_a_spoofed_server_info_change_nothing_but_a_counter() {
    let _one_at_a_time = crate::support::timing_lock();
    let dir = tempfile::tempdir().unwrap();
    let (clean, clean_emu, _, _) = monitored(&dir.path().join("clean"), false);
    let (hostile, emu, stdout, sent) = monitored(&dir.path().join("hostile"), true);
    assert_eq!(sent, RANDOM_DATAGRAMS + SPOOFED_INFOS);
    let n = |v: &Value| v.as_u64().unwrap();
    let (live, client) = (&hostile["live"], &hostile["live"]["client"]);
    // Every frame of the server reached the twin, as in the clean run, with the same events.
    assert_eq!(n(&emu["frames"]), n(&clean_emu["frames"]));
    assert_eq!(n(&live["frames_processed"]), n(&emu["frames"]), "{live:#}");
    assert_eq!(event_keys(&hostile), event_keys(&clean));
    assert!(
        !event_keys(&clean).is_empty(),
        "the faulty flight has events"
    );
    // Dropped by their source port, never decoded: no decode error, nothing ignored, no
    // contradicting server info reached the session, which stayed on 4.1 with one connect.
    assert_eq!(n(&client["foreign_port_datagrams"]), sent, "{client:#}");
    assert_eq!(n(&client["decode_errors_total"]), 0, "{client:#}");
    assert_eq!(
        client["ignored_messages"], clean["live"]["client"]["ignored_messages"],
        "{client:#}"
    );
    assert_eq!(n(&client["contradicting_server_info"]), 0, "{client:#}");
    assert_eq!(client["version"], "4.1", "{client:#}");
    assert_eq!(n(&live["connections"]), 1, "{live:#}");
    assert!(
        stdout.contains(&format!("{sent} from other ports of the server dropped")),
        "{stdout}"
    );
}

#[test]
fn a_server_name_with_escape_codes_is_printed_escaped() {
    let _one_at_a_time = crate::support::timing_lock();
    // A server of our own: it answers the first request with a server info whose application
    // name clears the screen and sets the terminal's title.
    let server = UdpSocket::bind((Ipv4Addr::LOCALHOST, 0)).unwrap();
    server
        .set_read_timeout(Some(Duration::from_secs(10)))
        .unwrap();
    let port = server.local_addr().unwrap().port();
    let dir = tempfile::tempdir().unwrap();
    let (_, mut live) = spawn_live(&live_args(port, dir.path(), &["--duration-s", "1.5"]));
    let mut request = [0u8; 1024];
    let (_, from) = server.recv_from(&mut request).unwrap();
    let info = server_info("Mo\u{1b}[2J\u{1b}]0;owned\u{7}tive", [4, 1, 0, 0]);
    let bytes = try_encode(&Message::ServerInfo(info), Version::V4_1).unwrap();
    server.send_to(&bytes, from).unwrap();
    let line = live.wait_for_line("connected: ");
    assert!(
        !line.contains('\u{1b}') && !line.contains('\u{7}'),
        "{line:?}"
    );
    assert!(
        line.contains("Mo\\u{1b}[2J\\u{1b}]0;owned\\u{7}tive"),
        "{line:?}"
    );
}

#[test]
fn a_stalled_stream_raises_the_alert_and_its_recovery_in_terminal_report_and_rerun() {
    let _one_at_a_time = crate::support::timing_lock();
    let dir = tempfile::tempdir().unwrap();
    // 1.5 s of flight not streamed at speed 2: 0.75 s without a frame, tracking_loss_s = 0.1.
    let (emu, port) = emulator(
        "paper-circle.toml",
        &[
            "--speed",
            "2",
            "--duration-s",
            "6",
            "--pause-at-s",
            "3",
            "--pause-s",
            "1.5",
        ],
    );
    let rrd = dir.path().join("live.rrd");
    let args = live_args(port, dir.path(), &["--save", rrd.to_str().unwrap()]);
    let (report_path, live) = spawn_live(&args);
    let summary = emulator_summary(emu);
    let stdout = stop_live(live);
    assert_eq!(summary["paused_frames"], 360, "{summary}");

    // The pause; usually also the end of the stream (the emulator done, the monitor still
    // running until the Ctrl-C).
    let alerts = stdout
        .lines()
        .filter(|l| l.contains("ALERT stream stalled"))
        .count();
    let resumed = stdout
        .lines()
        .find_map(|l| l.split_once("stream resumed: frames again after "))
        .and_then(|(_, rest)| rest.split_whitespace().next()?.parse::<f64>().ok())
        .unwrap_or_else(|| panic!("no recovery line: {stdout}"));
    assert!((0.6..1.5).contains(&resumed), "{resumed} s: {stdout}");

    let report = read_json(Path::new(&report_path));
    let live = &report["live"];
    assert_eq!(live["stream_stalls"], alerts, "{live:#}\n{stdout}");
    assert!((1..=2).contains(&alerts), "{live:#}");
    let stall = &live["stream_stall_intervals"][0];
    let after = stall["after_frame_s"].as_f64().unwrap();
    assert!((after - 3.0).abs() < 0.05, "{stall}");
    let lasted = stall["lasted_s"].as_f64().unwrap();
    assert!((lasted - resumed).abs() < 0.051, "{stall} vs {resumed}");
    if alerts == 2 {
        let end = &live["stream_stall_intervals"][1];
        assert!(end["after_frame_s"].as_f64().unwrap() > 5.9, "{end}");
        assert!(
            end["lasted_s"].is_null(),
            "the session ended stalled: {end}"
        );
    }

    // The alerts and the one recovery.
    assert_rrd_verifies(&rrd);
    let entities = rrd_entities(&rrd);
    let stream_notes = entities["/events/alerts"]["text_log"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|t| {
            t["text"]
                .as_str()
                .is_some_and(|t| t.contains("stream stalled") || t.contains("stream resumed"))
        })
        .count();
    assert_eq!(stream_notes, alerts + 1, "{}", entities["/events/alerts"]);
}

#[test]
fn a_2_khz_stream_is_assembled_frame_by_frame_and_its_recording_replays_every_frame() {
    let _one_at_a_time = crate::support::timing_lock();
    let dir = tempfile::tempdir().unwrap();
    let scenario = fast_physics_scenario(dir.path());
    let (emu, port) = emulator(
        scenario.to_str().unwrap(),
        &[
            "--mocap-rate-hz",
            "2000",
            "--duration-s",
            "1",
            "--speed",
            "0.5",
        ],
    );
    let raw = dir.path().join("raw.mcap");
    let (report_path, live) = spawn_live(&live_args(
        port,
        dir.path(),
        &["--record", raw.to_str().unwrap()],
    ));
    let summary = emulator_summary(emu);
    stop_live(live);
    let sent = summary["frames"].as_u64().unwrap();
    assert_eq!(sent, 2001, "{summary}");
    let report = read_json(Path::new(&report_path));
    let live = &report["live"];
    // Frames 0.5 ms apart: none merged, none late, none lost on loopback.
    assert_eq!(live["frames_processed"], sent, "{live:#}");
    let assembly = &live["assembly"];
    assert_eq!(assembly["frames_accepted"], sent, "{assembly:#}");
    assert_eq!(assembly["late_frames"], 0, "{assembly:#}");
    assert_eq!(assembly["clock_jumps"], 0, "{assembly:#}");
    assert_eq!(assembly["frame_number_gaps"], 0, "{assembly:#}");
    assert_eq!(assembly["duplicate_poses"], 0, "{assembly:#}");
    assert_eq!(assembly["coarse_stamps"], 0, "{assembly:#}");

    let (_, replayed) = replay_report(&raw, &[]);
    assert_eq!(replayed["frames"], sent, "{:#}", replayed["input_skips"]);
    assert!(
        replayed["input_skips"].as_object().unwrap().is_empty(),
        "{:#}",
        replayed["input_skips"]
    );
}
