//! Snapshots (`insta`, in `snapshots/`) of the poses the reader decodes: the first poses of
//! each topic of the bundled sample, of the official Python ROS 2 writer's fixture, of the
//! Foxglove fixture (protobuf and JSON) and of the every-schema file. A change in decoding,
//! naming, frame conversion or order shows as a readable diff.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

use quadtwin_ingest::{IngestReport, PoseMessage, PoseReader, ReaderOptions, read_all_poses_with};
use quadtwin_test_support::workspace_root;

use crate::independent::fixture;
use crate::schemas::every_schema_file;

/// One line per pose, the first `per_topic` of each topic, topics in the order first seen.
fn table(poses: &[PoseMessage], report: &IngestReport, per_topic: usize) -> String {
    let mut shown: BTreeMap<&str, usize> = BTreeMap::new();
    let mut out = String::new();
    for pose in poses {
        let n = shown.entry(&pose.topic).or_default();
        if *n == per_topic {
            continue;
        }
        *n += 1;
        let schema = report
            .topics
            .get(&*pose.topic)
            .map_or("?", |t| t.schema_name.as_str());
        let p = pose.pose.position_in_world_m;
        let q = pose.pose.world_from_body.quaternion();
        let stamp = pose.stamp.map_or("-".to_owned(), |s| s.0.to_string());
        writeln!(
            out,
            "{} [{schema}] body {} frame {} log {} stamp {stamp}\n    p ({:+.6}, {:+.6}, {:+.6}) q wxyz ({:+.6}, {:+.6}, {:+.6}, {:+.6})",
            pose.topic, pose.body, pose.frame_id, pose.log_time.0, p.x, p.y, p.z, q.w, q.i, q.j, q.k
        )
        .unwrap();
    }
    out
}

fn read(path: &Path) -> (Vec<PoseMessage>, IngestReport) {
    read_all_poses_with(path, ReaderOptions::default()).unwrap()
}

#[test]
fn bundled_sample_first_poses() {
    let path = workspace_root().join("data/recordings/paper-circle.mcap");
    let mut reader = PoseReader::new(
        std::fs::File::open(&path).unwrap(),
        ReaderOptions::default(),
    );
    let poses: Vec<PoseMessage> = (0..12)
        .map(|_| reader.next_pose().unwrap().unwrap())
        .collect();
    insta::assert_snapshot!("paper_circle", table(&poses, reader.report(), 3));
}

/// The first two poses of each topic of the fixture `script` writes.
fn fixture_table(script: &str) -> String {
    let dir = tempfile::tempdir().unwrap();
    let (path, _) = fixture(script, dir.path());
    let (poses, report) = read(&path);
    table(&poses, &report, 2)
}

#[test]
fn ros2_fixture_of_the_official_python_writer() {
    insta::assert_snapshot!("ros2_fixture", fixture_table("write_ros2_fixture.py"));
}

#[test]
fn foxglove_fixture_in_protobuf_and_json() {
    insta::assert_snapshot!(
        "foxglove_fixture",
        fixture_table("write_foxglove_fixture.py")
    );
}

#[test]
fn every_schema_file_first_poses() {
    let bytes = every_schema_file();
    let mut reader = PoseReader::new(bytes.as_slice(), ReaderOptions::default());
    let mut poses = Vec::new();
    while let Some(pose) = reader.next_pose().unwrap() {
        poses.push(pose);
    }
    insta::assert_snapshot!("every_schema", table(&poses, reader.report(), 1));
}
