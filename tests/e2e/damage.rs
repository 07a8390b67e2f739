//! Damaged recordings through the binary: the issue's cases on the nominal sample raise no
//! deviation, the report says what was not read (`input_read`), `--fail-on-partial` exits 5;
//! a cut `.rrd` is recovered with Rerun's CLI; output errors (`> /dev/full`, a closed pipe) end
//! with their exit codes and no panic; a 2 kHz recording replays every frame.

use std::path::Path;
use std::process::{Command, Stdio};

use serde_json::Value;

use crate::support::*;

fn sample() -> Vec<u8> {
    std::fs::read(root().join("data/recordings/paper-circle.mcap")).unwrap()
}

fn damaged(dir: &Path, name: &str, damage: impl FnOnce(&mut Vec<u8>)) -> std::path::PathBuf {
    let mut bytes = sample();
    damage(&mut bytes);
    let path = dir.join(name);
    std::fs::write(&path, bytes).unwrap();
    path
}

fn deviations(report: &Value) -> Vec<&Value> {
    report["events"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|e| e["kind"].as_str().is_some_and(|k| k.contains("deviation")))
        .collect()
}

#[test]
fn the_issues_damaged_copies_of_the_nominal_sample_raise_no_deviation() {
    let dir = tempfile::tempdir().unwrap();
    let cases = [
        // A huge message index length (nothing lost), the schema chunk (the summary's copies
        // stand in), the first data chunk flipped and zeroed (its frames lost: flight time
        // stays anchored to the recording's start).
        damaged(dir.path(), "huge-index.mcap", |b| {
            b[461_689..461_697].copy_from_slice(&(1u64 << 62).to_le_bytes());
        }),
        damaged(dir.path(), "schema-flip.mcap", |b| b[700] ^= 1 << 4),
        damaged(dir.path(), "first-chunk-flip.mcap", |b| {
            b[413_607] ^= 1 << 5
        }),
        damaged(dir.path(), "first-chunk-zeroed.mcap", |b| {
            b[413_607..413_607 + 4096].fill(0);
        }),
    ];
    let (_, nominal) = replay_report(&root().join("data/recordings/paper-circle.mcap"), &[]);
    assert_eq!(
        nominal["input_read"]["status"], "complete",
        "{:#}",
        nominal["input_read"]
    );
    for (i, flight) in cases.iter().enumerate() {
        let (stdout, report) = replay_report(flight, &[]);
        let name = flight.display();
        assert!(
            deviations(&report).is_empty(),
            "{name}: {:#}",
            report["events"]
        );
        let frames = report["frames"].as_u64().unwrap();
        let input = &report["input_read"];
        if i < 2 {
            assert_eq!(frames, 7201, "{name}");
            assert_eq!(input["status"], "complete", "{name}: {input:#}");
        } else {
            assert!(frames > 6000 && frames < 7201, "{name}: {frames}");
            assert_eq!(input["status"], "partial", "{name}: {input:#}");
            let range = &input["unread"][0];
            assert_eq!(range["file_offset"], 3276, "{name}: {input:#}");
            assert!(range["missing_to_s"].as_f64().unwrap() < 4.5, "{input:#}");
            assert!(stdout.contains("input partial"), "{stdout}");
            // Residuals stay as small as on the intact file.
            for drone in report["drones"].as_array().unwrap() {
                let max = drone["pitch"]["max_deg"].as_f64().unwrap();
                assert!(max < 1.0, "{name}: {drone:#}");
            }
        }
    }
}

#[test]
fn fail_on_partial_exits_5_and_the_stream_is_not_judged_complete() {
    let dir = tempfile::tempdir().unwrap();
    let flight = damaged(dir.path(), "flip.mcap", |b| b[413_607] ^= 1 << 5);
    let out = quadtwin(&["replay", flight.to_str().unwrap(), "--fail-on-partial"]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(5), "{stderr}");
    assert!(stderr.contains("only part of the recording"), "{stderr}");
    let whole = root().join("data/recordings/paper-circle.mcap");
    let out = quadtwin(&["replay", whole.to_str().unwrap(), "--fail-on-partial"]);
    assert_eq!(out.status.code(), Some(0));
}

#[test]
fn an_unfinalized_recording_replays_with_a_warning() {
    let dir = tempfile::tempdir().unwrap();
    let bytes = sample();
    let cut = dir.path().join("killed.mcap");
    // As a recorder killed mid-flight leaves it: the data up to a chunk's end, no summary.
    std::fs::write(&cut, &bytes[..1_660_438]).unwrap();
    let (stdout, report) = replay_report(&cut, &[]);
    assert!(stdout.contains("never finalized"), "{stdout}");
    assert_eq!(report["input_read"]["unfinalized"], true);
    assert!(deviations(&report).is_empty());
}

#[test]
fn not_an_mcap_file_names_the_magic_and_exits_3() {
    let dir = tempfile::tempdir().unwrap();
    let zeros = dir.path().join("zeros.mcap");
    std::fs::write(&zeros, vec![0u8; 1 << 20]).unwrap();
    let out = quadtwin(&["replay", zeros.to_str().unwrap()]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(3), "{stderr}");
    assert!(
        stderr.contains("not an MCAP file (magic 00 00 00"),
        "{stderr}"
    );
}

#[test]
fn stdout_to_a_full_disk_is_an_output_error_with_exit_1() {
    let full = std::fs::OpenOptions::new()
        .write(true)
        .open("/dev/full")
        .unwrap();
    let out = Command::new(quadtwin_bin())
        .args(["check", "data/scenarios/paper-circle.toml"])
        .current_dir(root())
        .stdout(full)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("writing to stdout"), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
}

#[test]
fn a_closed_stdout_pipe_ends_quietly_with_exit_141() {
    for args in [
        &["check", "data/scenarios/paper-circle.toml"][..],
        &["paper"][..],
    ] {
        let (reader, writer) = std::io::pipe().unwrap();
        drop(reader); // closed before the first write: every write fails with EPIPE
        let out = Command::new(quadtwin_bin())
            .args(args)
            .current_dir(root())
            .stdout(Stdio::from(writer))
            .stderr(Stdio::piped())
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(141), "{args:?}: {stderr}");
        assert!(stderr.is_empty(), "{args:?}: {stderr}");
    }
}

#[test]
fn an_rrd_cut_short_as_kill_9_leaves_it_is_recovered_with_rerun_rrd_merge() {
    let dir = tempfile::tempdir().unwrap();
    let rrd = dir.path().join("flight.rrd");
    let flight = root().join("data/recordings/paper-circle.mcap");
    quadtwin_ok(&[
        "replay",
        flight.to_str().unwrap(),
        "--save",
        rrd.to_str().unwrap(),
    ]);
    // What a killed session leaves: the bytes written so far, no footer.
    let bytes = std::fs::read(&rrd).unwrap();
    let killed = dir.path().join("killed.rrd");
    std::fs::write(&killed, &bytes[..bytes.len() * 6 / 10]).unwrap();
    let rerun = quadtwin_test_support::venv_tool("rerun");
    let verify = Command::new(&rerun)
        .args(["rrd", "verify", killed.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(!verify.status.success(), "a cut .rrd does not verify");
    // The README's recovery: Rerun's own merge rewrites what is readable, with a footer.
    let fixed = dir.path().join("recovered.rrd");
    let merge = Command::new(&rerun)
        .args([
            "rrd",
            "merge",
            killed.to_str().unwrap(),
            "-o",
            fixed.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(
        merge.status.success(),
        "{}",
        String::from_utf8_lossy(&merge.stderr)
    );
    assert_rrd_verifies(&fixed);
    let entities = rrd_entities(&fixed);
    let frames = rows(&entities, "/world/drones/uav1");
    assert!(frames > 1000, "{frames} frames recovered");
}

#[test]
fn a_2_khz_recording_replays_every_frame() {
    let dir = tempfile::tempdir().unwrap();
    let scenario = fast_physics_scenario(dir.path());
    let flight = dir.path().join("fast.mcap");
    simulate(
        &scenario,
        &flight,
        &["--duration-s", "1", "--mocap-rate-hz", "2000"],
    );
    let (_, report) = replay_report(&flight, &[]);
    let frames = report["frames"].as_u64().unwrap();
    assert!(frames >= 1995, "{frames} of ~2001 frames at 2 kHz");
    let skips = report["input_skips"].as_object().unwrap();
    assert!(
        !skips.keys().any(|k| k.contains("second pose")),
        "{skips:?}"
    );
    assert!(deviations(&report).is_empty(), "{:#}", report["events"]);
}
