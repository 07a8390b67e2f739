use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

use serde_json::Value;

use crate::support::{python, quadtwin, read_json, root};

/// Exit code of `quadtwin` for bad input.
const EXIT_INPUT: i32 = 3;
/// The part of the faulty circle the files hold, s after its first pose: the glitch on uav3
/// (10 s), uav2's rotor loss (14 s) and uav4's attitude fault (19 s) are in it.
const WINDOW_S: (&str, &str) = ("0", "20");
/// Residuals and event values agree to this, degrees (and the same in s and m).
const TOLERANCE: f64 = 1e-9;

/// Every form of the same flight, written once for all the tests of this module.
struct Fixtures {
    _dir: tempfile::TempDir,
    dir: PathBuf,
    /// The flight as one ROS 2 MCAP file (mcap_ros2's writer): what the others must match.
    ros2: PathBuf,
    /// Its replay report.
    ros2_report: Value,
}

/// Starts `scripts/pytools/<script> args` (the writers run side by side).
fn spawn_python(script: &str, args: &[&str]) -> (String, std::process::Child) {
    let path = root().join("scripts/pytools").join(script);
    let child = Command::new(python())
        .arg(&path)
        .args(args)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    (format!("{script} {args:?}"), child)
}

fn fixtures() -> &'static Fixtures {
    static FIXTURES: OnceLock<Fixtures> = OnceLock::new();
    FIXTURES.get_or_init(|| {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path().to_owned();
        let original = root().join("data/recordings/paper-circle-faults.mcap");
        let original = original.to_str().unwrap();
        let ros2 = dir.join("ros2.mcap");
        let (from, to) = WINDOW_S;
        let mut writers = vec![spawn_python(
            "rewrite_poses_ros2.py",
            &[original, ros2.to_str().unwrap(), from, to],
        )];
        for mode in ["single", "split", "file-zstd", "message-zstd", "covariance"] {
            let out = dir.join(format!("bag-{mode}"));
            let args = [original, out.to_str().unwrap(), mode, from, to];
            writers.push(spawn_python("write_rosbag2.py", &args));
        }
        let kinds = ["frame-transforms", "pose-in-frame", "poses-in-frame"];
        let unknown = [("pose-in-frame+unknown", "json"), ("unknown-only", "json")];
        let encodings = ["protobuf", "json"];
        let forms = kinds
            .iter()
            .flat_map(|k| encodings.iter().map(move |e| (*k, *e)));
        for (kind, encoding) in forms.chain(unknown) {
            let out = dir.join(format!("fg-{kind}-{encoding}.mcap"));
            let args = [original, out.to_str().unwrap(), kind, encoding, from, to];
            writers.push(spawn_python("write_foxglove_sdk.py", &args));
        }
        for (what, child) in writers {
            let out = child.wait_with_output().unwrap();
            assert!(
                out.status.success(),
                "{what}: {}",
                String::from_utf8_lossy(&out.stderr)
            );
        }
        let ros2_report = replay(&[&ros2], &[]);
        Fixtures {
            _dir: tmp,
            dir,
            ros2,
            ros2_report,
        }
    })
}

/// Replays `flight` (one or more paths) with a JSON report; asserts success.
fn replay(flight: &[&Path], extra: &[&str]) -> Value {
    let dir = tempfile::tempdir().unwrap();
    let report = dir.path().join("report.json");
    let mut args: Vec<&str> = vec!["replay"];
    args.extend(flight.iter().map(|p| p.to_str().unwrap()));
    args.extend(["--report", report.to_str().unwrap()]);
    args.extend_from_slice(extra);
    let out = quadtwin(&args);
    assert!(
        out.status.success(),
        "quadtwin {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    read_json(&report)
}

/// Runs `quadtwin args`, asserting the input-error exit code; returns stderr.
fn rejected(args: &[&str]) -> String {
    let out = quadtwin(args);
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(out.status.code(), Some(EXIT_INPUT), "{args:?}: {stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    stderr
}

/// Asserts two reports tell the same flight: every number (residuals, formation errors, event
/// times and peaks) within [`TOLERANCE`], every string equal; what names the input is not
/// compared, nor the input's message counts.
fn assert_same_flight(a: &Value, b: &Value, what: &str, path: &str) {
    match (a, b) {
        (Value::Object(x), Value::Object(y)) => {
            // What names the input, and how many messages of what kind its files hold and
            // whether a summary could be used (files of other writers differ there); the
            // frames and the complete/partial status are compared.
            let skip = [
                "input",
                "input_skips",
                "recording",
                "text",
                "messages_read",
                "messages_in_file",
                "summary",
            ];
            let keys = |m: &serde_json::Map<String, Value>| -> Vec<String> {
                m.keys()
                    .filter(|k| !skip.contains(&k.as_str()))
                    .cloned()
                    .collect()
            };
            assert_eq!(keys(x), keys(y), "{what}: keys of {path}");
            for k in keys(x) {
                assert_same_flight(&x[&k], &y[&k], what, &format!("{path}.{k}"));
            }
        }
        (Value::Array(x), Value::Array(y)) => {
            assert_eq!(x.len(), y.len(), "{what}: length of {path}");
            for (i, (p, q)) in x.iter().zip(y).enumerate() {
                assert_same_flight(p, q, what, &format!("{path}[{i}]"));
            }
        }
        (Value::Number(x), Value::Number(y)) => {
            let (x, y) = (x.as_f64().unwrap(), y.as_f64().unwrap());
            assert!(
                (x - y).abs() <= TOLERANCE,
                "{what}: {path} = {y}, the ROS 2 file's {x}"
            );
        }
        _ => assert_eq!(a, b, "{what}: {path}"),
    }
}

/// The reference flight is the one the tests mean: both faults flagged, 2400 frames.
fn assert_reference_is_the_faulty_window(report: &Value) {
    assert_eq!(report["frames"], 4800, "{report:#}");
    let deviations: Vec<&str> = report["events"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|e| e["kind"] == "deviation")
        .map(|e| e["drone"].as_str().unwrap())
        .collect();
    assert!(
        deviations.contains(&"uav2") && deviations.contains(&"uav4"),
        "{deviations:?}"
    );
}

#[test]
fn rosbags_bags_single_split_and_compressed_replay_as_the_ros2_file() {
    let f = fixtures();
    assert_reference_is_the_faulty_window(&f.ros2_report);
    for mode in ["single", "split", "file-zstd", "message-zstd", "covariance"] {
        let bag = f.dir.join(format!("bag-{mode}"));
        let report = replay(&[&bag], &[]);
        assert_same_flight(&f.ros2_report, &report, &format!("rosbags {mode}"), "");
        let recording = &report["recording"];
        assert_eq!(recording["rosbag2_version"], 9, "{mode}: {recording:#}");
        assert_eq!(recording["storage"], "mcap");
        let files = if mode == "split" { 3 } else { 1 };
        assert_eq!(
            recording["files"].as_array().unwrap().len(),
            files,
            "{mode}"
        );
    }
    // /tf_static (in the single bag, naming a frame uav1 100 m away) is not motion.
    let single = replay(&[&f.dir.join("bag-single")], &[]);
    let skips = single["input_skips"].as_object().unwrap();
    assert!(skips.keys().all(|k| !k.contains("tf_static")), "{skips:?}");
    let compression = |mode: &str| replay(&[&f.dir.join(format!("bag-{mode}"))], &[]);
    assert_eq!(
        compression("file-zstd")["recording"]["compression"],
        "file zstd"
    );
    assert_eq!(
        compression("message-zstd")["recording"]["compression"],
        "message zstd"
    );
}

#[test]
fn foxglove_sdk_files_replay_as_the_ros2_file() {
    let f = fixtures();
    for kind in ["frame-transforms", "pose-in-frame", "poses-in-frame"] {
        for encoding in ["protobuf", "json"] {
            let file = f.dir.join(format!("fg-{kind}-{encoding}.mcap"));
            let report = replay(&[&file], &[]);
            let what = format!("foxglove-sdk {kind} {encoding}");
            assert_same_flight(&f.ros2_report, &report, &what, "");
            assert!(
                report["input_skips"].as_object().unwrap().is_empty(),
                "{what}: {:#}",
                report["input_skips"]
            );
        }
    }
}

#[test]
fn the_split_bag_and_its_files_by_hand_are_one_flight_with_the_right_times() {
    let f = fixtures();
    let bag = f.dir.join("bag-split");
    let parts: Vec<PathBuf> = (0..3)
        .map(|k| bag.join(format!("bag-split_{k}.mcap")))
        .collect();
    let by_hand = replay(&parts.iter().map(PathBuf::as_path).collect::<Vec<_>>(), &[]);
    assert_same_flight(&f.ros2_report, &by_hand, "split files by hand", "");
    // Flight time runs on across the files: the glitch (10 s) is in the second file, the faults
    // in the third (from 13.3 s), and all are reported at their times in the flight.
    let starts = |drone: &str| -> Vec<f64> {
        by_hand["events"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|e| e["kind"] == "deviation" && e["drone"] == drone)
            .map(|e| e["start_s"].as_f64().unwrap())
            .collect()
    };
    let (uav2, uav4) = (starts("uav2"), starts("uav4"));
    assert!(
        !uav2.is_empty() && uav2.iter().all(|t| (14.0..14.5).contains(t)),
        "{uav2:?}"
    );
    assert!(
        !uav4.is_empty() && uav4.iter().all(|t| (19.0..20.0).contains(t)),
        "{uav4:?}"
    );
    let glitch: Vec<f64> = by_hand["events"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|e| e["kind"] == "mocap" && e["drone"] == "uav3" && e["detail"] == "glitch")
        .map(|e| e["start_s"].as_f64().unwrap())
        .collect();
    assert!(
        glitch.len() == 1 && (glitch[0] - 10.0).abs() < 0.05,
        "{glitch:?}"
    );

    // Out of order: an input error naming both files.
    let (a, b) = (parts[1].to_str().unwrap(), parts[0].to_str().unwrap());
    let stderr = rejected(&["replay", a, b]);
    assert!(
        stderr.contains(&format!("{b}: starts at "))
            && stderr.contains(&format!(
                "before {a} given before it: give the files in time order"
            )),
        "{stderr}"
    );
}

#[test]
fn a_configured_drone_never_seen_is_an_input_error_unless_allowed() {
    let f = fixtures();
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("cf4.toml");
    let base = root().join("data/formation/paper-circle.toml");
    let text = std::fs::read_to_string(&base)
        .unwrap()
        .replace("uav4", "cf4");
    std::fs::write(&config, text).unwrap();
    let (flight, config) = (f.ros2.to_str().unwrap(), config.to_str().unwrap());
    let stderr = rejected(&["replay", flight, "--config", config]);
    let expected = format!(
        "{flight}: configured drone cf4 has no pose in the recording (bodies seen: uav1, uav2, \
         uav3, uav4). If one of the bodies is cf4, map it in the formation config ([[drones]] \
         name = \"cf4\" with source = \"uav4\"); or replay with --allow-missing-drones to leave \
         it out of the twin"
    );
    assert!(stderr.contains(&expected), "{stderr}");

    let out_dir = tempfile::tempdir().unwrap();
    let (report, junit) = (out_dir.path().join("r.json"), out_dir.path().join("j.xml"));
    let out = quadtwin(&[
        "replay",
        flight,
        "--config",
        config,
        "--allow-missing-drones",
        "--report",
        report.to_str().unwrap(),
        "--junit",
        junit.to_str().unwrap(),
    ]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        stdout.contains("input: cf4 has no pose in the recording: left out of the twin"),
        "{stdout}"
    );
    let report = read_json(&report);
    assert_eq!(report["missing_drones"], serde_json::json!(["cf4"]));
    let drones: Vec<&str> = report["drones"]
        .as_array()
        .unwrap()
        .iter()
        .map(|d| d["name"].as_str().unwrap())
        .collect();
    assert_eq!(drones, ["uav1", "uav2", "uav3"]);
    let junit = std::fs::read_to_string(&junit).unwrap();
    assert!(
        junit.contains("name=\"cf4 has poses\" time=\"0\"><skipped"),
        "{junit}"
    );
}

#[test]
fn unknown_schemas_are_counted_per_schema_and_topic() {
    let f = fixtures();
    let mixed = f.dir.join("fg-pose-in-frame+unknown-json.mcap");
    let out = quadtwin(&["replay", mixed.to_str().unwrap()]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        stdout.contains("input: skipped 4800 × unknown schema foxglove.Foo on /x"),
        "{stdout}"
    );

    let only = f.dir.join("fg-unknown-only-json.mcap");
    let only = only.to_str().unwrap();
    let stderr = rejected(&["replay", only]);
    let expected = format!(
        "{only}: no pose of a configured drone (uav1, uav2, uav3, uav4) found because /x has the \
         unknown schema foxglove.Foo (4800 messages)"
    );
    assert!(stderr.contains(&expected), "{stderr}");
}

#[test]
fn a_bag_whose_every_message_fails_to_decode_says_so() {
    // A message-compressed bag whose metadata.yaml lost its compression mode: every message is
    // zstd data where CDR is expected.
    let f = fixtures();
    let dir = tempfile::tempdir().unwrap();
    let bag = dir.path().join("bag");
    std::fs::create_dir(&bag).unwrap();
    let source = f.dir.join("bag-message-zstd");
    std::fs::copy(
        source.join("bag-message-zstd.mcap"),
        bag.join("bag-message-zstd.mcap"),
    )
    .unwrap();
    let yaml = std::fs::read_to_string(source.join("metadata.yaml")).unwrap();
    std::fs::write(
        bag.join("metadata.yaml"),
        yaml.replace("compression_mode: message", "compression_mode: ''"),
    )
    .unwrap();
    let bag = bag.to_str().unwrap();
    let stderr = rejected(&["replay", bag]);
    let expected = format!(
        "{bag}: no pose of a configured drone (uav1, uav2, uav3, uav4) found because every \
         message of /uav1/pose failed to decode: geometry_msgs/msg/PoseStamped of "
    );
    assert!(stderr.contains(&expected), "{stderr}");
    assert!(
        stderr.contains("unsupported CDR encapsulation [28, b5]"),
        "{stderr}"
    );
    for drone in ["uav2", "uav3", "uav4"] {
        assert!(
            stderr.contains(&format!("every message of /{drone}/pose failed")),
            "{stderr}"
        );
    }
}

#[test]
fn a_sqlite3_bag_says_how_to_convert_it() {
    let f = fixtures();
    let dir = tempfile::tempdir().unwrap();
    let yaml = std::fs::read_to_string(f.dir.join("bag-single/metadata.yaml")).unwrap();
    std::fs::write(
        dir.path().join("metadata.yaml"),
        yaml.replace("storage_identifier: mcap", "storage_identifier: sqlite3"),
    )
    .unwrap();
    let stderr = rejected(&["replay", dir.path().to_str().unwrap()]);
    assert!(
        stderr.contains("metadata.yaml: storage sqlite3 is not read; convert the bag to MCAP with `ros2 bag convert"),
        "{stderr}"
    );
}
