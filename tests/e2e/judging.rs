//! Judging only what can be judged: files cut mid-manoeuvre are judged once the twin has
//! converged, gaps in one drone's poses make it and the drones it reaches "not judged" instead
//! of deviating, and the faulty sample still flags its faults.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use quadtwin_ingest::{
    DEFAULT_REFERENCE_TOPIC, PoseReader, ReadItem, ReaderOptions, RecordingOptions,
    RecordingWriter, TimeSource,
};
use serde_json::Value;

use crate::reference::channel_config;
use crate::support::{events_of_kind, replay_report, root, scenario, simulate};

/// What [`rewrite`] does with a pose.
enum Edit {
    Keep,
    Drop,
    /// Its position replaced by NaN (a damaged sample the reader skips).
    Nan,
}

/// Copies the poses and reference samples of `from` to `to`; `edit(body, stamp_ns)` says what
/// becomes of each pose, `keep_reference(stamp_ns)` of each reference sample.
fn rewrite(
    from: &Path,
    to: &Path,
    mut edit: impl FnMut(&str, u64) -> Edit,
    keep_reference: impl Fn(u64) -> bool,
) {
    let options = ReaderOptions {
        time_source: TimeSource::HeaderStamp,
        reference_topic: Some(DEFAULT_REFERENCE_TOPIC.to_owned()),
        ..ReaderOptions::default()
    };
    let mut reader = PoseReader::new(std::fs::File::open(from).unwrap(), options);
    let file = std::fs::File::create(to).unwrap();
    let mut writer = RecordingWriter::new(file, RecordingOptions::default()).unwrap();
    let mut reference_added = false;
    while let Some(item) = reader.next_item().unwrap() {
        match item {
            ReadItem::Pose(p) => {
                let stamp = p.stamp.unwrap_or(p.log_time);
                let mut position = p.pose.position_in_world_m;
                match edit(&p.body, stamp.0) {
                    Edit::Keep => {}
                    Edit::Drop => continue,
                    Edit::Nan => position.x = f64::NAN,
                }
                if !writer.has_source(&p.body) {
                    writer.add_pose_source(&p.body).unwrap();
                }
                writer
                    .write_pose(
                        &p.body,
                        p.log_time,
                        stamp,
                        &p.frame_id,
                        position,
                        p.pose.world_from_body,
                    )
                    .unwrap();
            }
            ReadItem::Reference(r) => {
                let stamp = r.stamp.unwrap_or(r.log_time);
                if !keep_reference(stamp.0) {
                    continue;
                }
                if !reference_added {
                    writer
                        .add_reference_channel(DEFAULT_REFERENCE_TOPIC)
                        .unwrap();
                    reference_added = true;
                }
                writer
                    .write_reference(r.log_time, stamp, r.position_m)
                    .unwrap();
            }
            ReadItem::Onboard(_) => {}
        }
    }
    writer.finish().unwrap();
}

/// The header stamp of the first pose of `path`, ns (flight time 0 of its replay).
fn first_stamp_ns(path: &Path) -> u64 {
    let options = ReaderOptions {
        time_source: TimeSource::HeaderStamp,
        ..ReaderOptions::default()
    };
    let mut reader = PoseReader::new(std::fs::File::open(path).unwrap(), options);
    let p = reader.next_pose().unwrap().unwrap();
    p.stamp.unwrap_or(p.log_time).0
}

fn drone<'a>(report: &'a Value, name: &str) -> &'a Value {
    report["drones"]
        .as_array()
        .unwrap()
        .iter()
        .find(|d| d["name"] == name)
        .unwrap()
}

/// The nominal sample with uav2's poses NaN for `gap_s` from 12 s (full speed on the circle).
fn replay_with_gap(gap_s: f64) -> Value {
    let dir = tempfile::tempdir().unwrap();
    let sample = root().join("data/recordings/paper-circle.mcap");
    let damaged = dir.path().join("gap.mcap");
    let start = first_stamp_ns(&sample) + 12_000_000_000;
    let end = start + (gap_s * 1e9) as u64;
    rewrite(
        &sample,
        &damaged,
        |body, stamp| {
            if body == "uav2" && (start..end).contains(&stamp) {
                Edit::Nan
            } else {
                Edit::Keep
            }
        },
        |_| true,
    );
    replay_report(&damaged, &[]).1
}

#[test]
fn gaps_on_one_drone_make_it_and_the_drones_it_reaches_not_judged_instead_of_deviating() {
    for gap_s in [0.25, 1.0] {
        let report = replay_with_gap(gap_s);
        // Measured without the judging rule: 8° (0.25 s) and 49° (1 s) deviations on uav1,
        // uav3 and uav4.
        assert!(
            events_of_kind(&report, "deviation").is_empty(),
            "{gap_s} s: {:#}",
            report["events"]
        );
        assert!(
            events_of_kind(&report, "disturbance").is_empty(),
            "{gap_s} s: {:#}",
            report["events"]
        );
        let skipped: u64 = report["input_skips"]
            .as_object()
            .unwrap()
            .values()
            .map(|v| v.as_u64().unwrap())
            .sum();
        assert_eq!(
            skipped,
            (gap_s * 240.0).round() as u64,
            "{:#}",
            report["input_skips"]
        );
        // uav2 and its ring neighbours (with the neighbour-command feed-forward, the whole
        // ring: uav4's commands follow uav1's and uav3's) are not judged from the gap's start
        // until they re-converged (measured: 0.3 s after a 0.25 s gap, 1.3 s after a 1 s one,
        // the feed-forward's memory of the gap fading with the ring's slowest mode).
        for name in ["uav1", "uav2", "uav3", "uav4"] {
            let d = drone(&report, name);
            let gaps: Vec<&Value> = d["not_judged"]
                .as_array()
                .unwrap()
                .iter()
                .filter(|s| s["reason"] == "input-gap")
                .collect();
            assert_eq!(gaps.len(), 1, "{gap_s} s, {name}: {d:#}");
            let (from, to) = (
                gaps[0]["start_s"].as_f64().unwrap(),
                gaps[0]["end_s"].as_f64().unwrap(),
            );
            assert_eq!(gaps[0]["input_of"], "uav2", "{d:#}");
            assert_eq!(gaps[0]["converged"], true, "{d:#}");
            assert!((from - 12.0).abs() < 0.01, "{gap_s} s, {name}: from {from}");
            assert!(
                to > 12.0 + gap_s && to < 12.0 + gap_s + 1.5,
                "{gap_s} s, {name}: judged again at {to}"
            );
        }
    }
}

#[test]
fn the_faulty_sample_still_flags_its_faults_and_its_tracking_loss_is_not_judged() {
    let (stdout, report) = replay_report(
        &root().join("data/recordings/paper-circle-faults.mcap"),
        &[],
    );
    let devs = events_of_kind(&report, "deviation");
    for (name, window) in [("uav2", 14.0..14.5), ("uav4", 19.0..20.0)] {
        assert!(
            devs.iter()
                .any(|e| e["drone"] == name && window.contains(&e["start_s"].as_f64().unwrap())),
            "{name}: {devs:#?}"
        );
    }
    // uav2's 0.25 s tracking loss at 27 s: the ring is not judged from 27.0 s for a while.
    for name in ["uav1", "uav2", "uav3", "uav4"] {
        let d = drone(&report, name);
        assert!(d["judged_from_s"].as_f64().unwrap() < 1.0, "{d:#}");
        assert!(
            d["not_judged"]
                .as_array()
                .unwrap()
                .iter()
                .any(|s| s["reason"] == "input-gap"
                    && s["input_of"] == "uav2"
                    && (s["start_s"].as_f64().unwrap() - 27.0).abs() < 0.02),
            "{name}: {d:#}"
        );
    }
    assert!(stdout.contains("[judging] uav1: judged from"), "{stdout}");
}

/// A 16 s simulated circle with its reference recorded (shared by the cut tests).
fn circle_with_reference() -> &'static PathBuf {
    static FLIGHT: OnceLock<(tempfile::TempDir, PathBuf)> = OnceLock::new();
    &FLIGHT
        .get_or_init(|| {
            let dir = tempfile::tempdir().unwrap();
            let flight = dir.path().join("circle-reference.mcap");
            simulate(
                &scenario("paper-circle.toml"),
                &flight,
                &[
                    "--duration-s",
                    "16",
                    "--truth-every",
                    "240",
                    "--record-reference",
                ],
            );
            (dir, flight)
        })
        .1
}

#[test]
fn a_file_cut_2_10_and_100_frames_into_a_manoeuvre_is_judged_within_a_second_without_false_alarm() {
    let flight = circle_with_reference();
    let dir = tempfile::tempdir().unwrap();
    let config = channel_config(dir.path(), "");
    let t0 = first_stamp_ns(flight);
    // The circle starts at 2 s (speed ramp); at 12 s the drones fly at 2.7 m/s, ~22° tilt.
    for manoeuvre_s in [2.0, 12.0] {
        for frames in [2u64, 10, 100] {
            let cut = t0 + (manoeuvre_s * 1e9) as u64 + frames * 1_000_000_000 / 240;
            let end = cut + 4_000_000_000;
            let file = dir.path().join(format!("cut-{manoeuvre_s}-{frames}.mcap"));
            rewrite(
                flight,
                &file,
                |_, stamp| {
                    if (cut..end).contains(&stamp) {
                        Edit::Keep
                    } else {
                        Edit::Drop
                    }
                },
                |stamp| (cut..end).contains(&stamp),
            );
            let report = replay_report(&file, &["--config", config.to_str().unwrap()]).1;
            let label = format!("{frames} frames after {manoeuvre_s} s");
            assert!(
                events_of_kind(&report, "deviation").is_empty()
                    && events_of_kind(&report, "disturbance").is_empty(),
                "{label}: {:#}",
                report["events"]
            );
            for d in report["drones"].as_array().unwrap() {
                let from = d["judged_from_s"].as_f64();
                assert!(from.is_some_and(|t| t < 1.0), "{label}: {d:#}");
            }
        }
    }
}
