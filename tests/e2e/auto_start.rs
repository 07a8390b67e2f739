//! `reference.start = "auto"`: a circle that started 7.3 s into the recording, found within a
//! frame by replay and by live (which re-initializes its twin from the estimate), with no false
//! deviation and the same events.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use serde_json::Value;

use crate::live::{emulator, emulator_summary, event_keys, live_args, spawn_live, stop_live};
use crate::support::{read_json, replay_report, rrd_entities, scenario, simulate};
use crate::trajectories::false_alarms;

/// The true start of the circle, s after the first frame.
const START_S: f64 = 7.3;
/// One frame at the flight's 240 Hz.
const FRAME_S: f64 = 1.0 / 240.0;

/// The circle of circle-stop (faster, shorter) with `start` (a TOML value), 14 s.
pub(crate) fn circle_with_start(dir: &Path, name: &str, start: &str) -> PathBuf {
    let path = dir.join(name);
    std::fs::write(
        &path,
        format!(
            "extends = {:?}\n[sim]\nduration_s = 14.0\n[reference]\nkind = \"circle\"\n\
             radius_m = 2.0\nspeed_m_s = 2.7\nramp_s = 4.0\nstart_s = 0.0\nstop_s = 9.0\n\
             ramp_down_s = 3.0\nstart = {start}\n",
            scenario("paper-circle.toml").to_str().unwrap()
        ),
    )
    .unwrap();
    path
}

struct Flight {
    /// The configs flown (offset 7.3 s) and replayed (auto).
    flown: PathBuf,
    auto: PathBuf,
    /// Its replay with the auto config, and the Rerun recording of that replay.
    report: Value,
    rrd: PathBuf,
    _dir: tempfile::TempDir,
}

/// The flight, simulated and replayed once for the module.
fn flight() -> &'static Flight {
    static FLIGHT: OnceLock<Flight> = OnceLock::new();
    FLIGHT.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let flown = circle_with_start(dir.path(), "flown.toml", "{ offset_s = 7.3 }");
        let auto = circle_with_start(dir.path(), "auto.toml", "\"auto\"");
        let recording = dir.path().join("flight.mcap");
        simulate(&flown, &recording, &["--mocap-rate-hz", "240"]);
        let rrd = dir.path().join("auto.rrd");
        let (_, report) = replay_report(
            &recording,
            &[
                "--config",
                auto.to_str().unwrap(),
                "--save",
                rrd.to_str().unwrap(),
            ],
        );
        Flight {
            flown,
            auto,
            report,
            rrd,
            _dir: dir,
        }
    })
}

fn offset_s(report: &Value) -> f64 {
    report["reference_alignment"]["offset_s"].as_f64().unwrap()
}

#[test]
fn replay_finds_a_start_7_3_s_into_the_recording_within_a_frame_its_uncertainty_covering_the_error()
{
    let report = &flight().report;
    let a = &report["reference_alignment"];
    let error_s = offset_s(report) - START_S;
    let sigma_s = a["sigma_s"].as_f64().unwrap();
    assert!(error_s.abs() < FRAME_S, "{a:#}");
    assert!(error_s.abs() <= 2.0 * sigma_s, "error {error_s} s, {a:#}");
    assert!(sigma_s < FRAME_S / 2.0, "{a:#}");
    // The first guess from the reference error alone is biased by the leader's lag.
    let guess_error_s = a["first_guess_s"].as_f64().unwrap() - START_S;
    assert!(guess_error_s < -2.0 * FRAME_S, "{a:#}");
    assert_eq!(false_alarms(report), Vec::<Value>::new(), "{a:#}");
    // The viewer's event log says so, at the time of the estimate (Rerun's own reader).
    let entities = rrd_entities(&flight().rrd);
    let log = entities["/events/judging"]["text_log"].as_array().unwrap();
    let line = log
        .iter()
        .find(|e| {
            e["text"]
                .as_str()
                .unwrap()
                .starts_with("reference start (auto)")
        })
        .unwrap_or_else(|| panic!("{log:#?}"));
    let at = line["flight_time_s"].as_f64().unwrap();
    assert!(
        (at - a["estimated_at_s"].as_f64().unwrap()).abs() < 1e-6,
        "{line:#}"
    );
    for d in report["drones"].as_array().unwrap() {
        for axis in ["roll", "pitch"] {
            let max = d[axis]["max_deg"].as_f64().unwrap();
            assert!(max < 0.5, "{} {axis}: {max}°", d["name"]);
        }
    }
}

#[test]
fn live_estimates_the_same_start_re_initializes_and_agrees_with_the_replay_of_its_recording() {
    let _one_at_a_time = crate::support::timing_lock();
    let f = flight();
    let dir = tempfile::tempdir().unwrap();
    let raw = dir.path().join("raw.mcap");
    let (emu, port) = emulator(f.flown.to_str().unwrap(), &["--speed", "2"]);
    let args = live_args(
        port,
        dir.path(),
        &[
            "--config",
            f.auto.to_str().unwrap(),
            "--record",
            raw.to_str().unwrap(),
            // The frames that arrive during the estimate (~1 s of computing, the flight at 2×
            // speed on a loaded CI machine) wait in the backlog rather than being dropped.
            "--queue-frames",
            "8192",
        ],
    );
    let (report_path, live) = spawn_live(&args);
    emulator_summary(emu);
    let stdout = stop_live(live);
    let report = read_json(Path::new(&report_path));
    assert!(
        stdout.contains("ALIGNED reference start (auto)"),
        "{stdout}"
    );
    assert_eq!(report["live"]["frames_dropped_queue_full"], 0, "{stdout}");
    let live_offset = offset_s(&report);
    assert!(
        (live_offset - offset_s(&f.report)).abs() < FRAME_S
            && (live_offset - START_S).abs() < FRAME_S,
        "live {live_offset} s, replay {} s",
        offset_s(&f.report)
    );
    assert_eq!(false_alarms(&report), Vec::<Value>::new(), "{stdout}");
    // Nothing was judged before the estimate: the fresh twin judges from its joining rule.
    for d in report["drones"].as_array().unwrap() {
        assert!(
            d["judged_from_s"].as_f64().is_some_and(|t| t < 1.0),
            "{d:#}"
        );
    }
    // The raw recording replays to the same estimate and the same events.
    let (_, replayed) = replay_report(&raw, &["--config", f.auto.to_str().unwrap()]);
    assert!(
        (offset_s(&replayed) - live_offset).abs() < 1e-6,
        "{replayed:#}"
    );
    assert_eq!(replayed["frames"], report["frames"]);
    assert_eq!(event_keys(&replayed), event_keys(&report));
    assert_eq!(event_keys(&f.report), event_keys(&report));
}
