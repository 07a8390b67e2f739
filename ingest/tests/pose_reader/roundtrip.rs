//! Write a flight, read it back with `PoseReader`: the same poses, in the same order, with the
//! same times — for every way an MCAP file can be laid out.

use std::collections::BTreeMap;

use quadtwin_ingest::{
    ChunkCompression, ReaderOptions, RecordingOptions, SkipReason, TimeSource, read_all_poses,
};

use crate::common::*;

#[test]
fn recording_writer_zstd_roundtrip() {
    let samples = flight(3, 240, 240.0);
    let bytes = write_recording(&samples, RecordingOptions::default());
    let (poses, report) = read(&bytes, ReaderOptions::default());

    assert_same_poses(&poses, &samples);
    assert_eq!(report.poses_emitted, 720);
    assert_eq!(report.poses_decoded, 720);
    assert_eq!(report.messages_read, 720 + 180, "poses and truth records");
    assert_eq!(
        report.bodies,
        BTreeMap::from([
            ("cf1".to_owned(), 240),
            ("cf2".to_owned(), 240),
            ("cf3".to_owned(), 240)
        ])
    );
    // The truth channels are listed as ignored, without being "unknown".
    let ignored: Vec<&str> = report.ignored_channels.keys().map(String::as_str).collect();
    assert_eq!(ignored, ["/cf1/truth", "/cf2/truth", "/cf3/truth"]);
    for channel in report.ignored_channels.values() {
        assert_eq!(channel.schema_name, "quadtwin.GroundTruth");
        assert_eq!(channel.messages, 60);
        assert_eq!(channel.reason, "");
    }
    assert!(report.unknown_schemas.is_empty());
    assert!(report.skip_counts.is_empty(), "{:?}", report.skipped);
    assert!(report.is_complete());
    assert_eq!(report.bytes_read, bytes.len() as u64);
    assert_eq!(report.topics["/cf2/pose"].poses_emitted, 240);
    assert_eq!(report.topics["/cf2/truth"].messages, 60);
}

#[test]
fn recording_writer_every_compression_and_small_chunks() {
    let samples = flight(2, 150, 120.0);
    for compression in [
        ChunkCompression::Zstd,
        ChunkCompression::Lz4,
        ChunkCompression::Uncompressed,
    ] {
        let options = RecordingOptions {
            compression,
            chunk_size_bytes: Some(2048),
            ..RecordingOptions::default()
        };
        let bytes = write_recording(&samples, options);
        let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
        assert!(
            summary.chunk_indexes.len() > 5,
            "{compression:?}: many chunks"
        );
        let (poses, report) = read(&bytes, ReaderOptions::default());
        assert_same_poses(&poses, &samples);
        assert!(
            report.skip_counts.is_empty(),
            "{compression:?}: {:?}",
            report.skipped
        );
    }
}

#[test]
fn mcap_writer_lz4_uncompressed_and_unindexed_unchunked() {
    let samples = flight(4, 120, 240.0);
    let layouts = [
        (
            "lz4",
            RawWriter::chunked(Some(mcap::Compression::Lz4), 8192),
        ),
        (
            "zstd",
            RawWriter::chunked(Some(mcap::Compression::Zstd), 8192),
        ),
        ("uncompressed", RawWriter::chunked(None, 4096)),
        ("unchunked, no index, no summary", RawWriter::unchunked()),
    ];
    for (name, writer) in layouts {
        let bytes = write_raw(&samples, writer);
        let summary = mcap::Summary::read(&bytes).unwrap();
        if name.starts_with("unchunked") {
            assert!(
                summary.is_none_or(|s| s.chunk_indexes.is_empty() && s.channels.is_empty()),
                "{name}: no chunks, no summary"
            );
        } else {
            assert!(summary.unwrap().chunk_indexes.len() > 1, "{name}");
        }
        for source in [TimeSource::LogTime, TimeSource::HeaderStamp] {
            let options = ReaderOptions {
                time_source: source,
                ..ReaderOptions::default()
            };
            let (poses, report) = read(&bytes, options);
            // Stamps lead log times by the same latency, so both orders are the written one.
            assert_same_poses(&poses, &samples);
            assert!(
                report.skip_counts.is_empty(),
                "{name}: {:?}",
                report.skipped
            );
            assert!(report.is_complete(), "{name}");
            assert_eq!(report.stamp_fallbacks, 0);
        }
    }
}

#[test]
fn read_all_poses_from_a_file() {
    let samples = flight(2, 50, 100.0);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("flight.mcap");
    std::fs::write(
        &path,
        write_recording(&samples, RecordingOptions::default()),
    )
    .unwrap();
    let (poses, report) = read_all_poses(&path).unwrap();
    assert_same_poses(&poses, &samples);
    assert_eq!(report.poses_emitted, 100);

    let missing = read_all_poses(dir.path().join("missing.mcap"));
    assert!(matches!(
        missing,
        Err(quadtwin_ingest::IngestError::Open { .. })
    ));
}

#[test]
fn header_stamp_orders_by_capture_time_and_falls_back_to_log_time() {
    // Drone a is delivered 5 ms after capture, drone b 35 ms after: in log-time order b's
    // poses come late, in stamp order they interleave differently.
    let mut writer = RawWriter::unchunked();
    let a = writer.pose_channel("/a/pose");
    let b = writer.pose_channel("/b/pose");
    let mut written = Vec::new();
    for i in 0..50u64 {
        let capture = START_NS + i * 10_000_000;
        written.push((a, capture + 5_000_000, capture + 1_000));
        written.push((b, capture + 35_000_000, capture));
    }
    written.sort_by_key(|(_, log, _)| *log);
    for (n, (channel, log, stamp)) in written.iter().enumerate() {
        // Every tenth message of b has no stamp (0): it falls back to its log time.
        let stamp = if *channel == b && n % 10 == 1 {
            0
        } else {
            *stamp
        };
        let data = pose_bytes(
            quadtwin_ingest::Nanos(stamp),
            "world",
            [n as f64, 0.0, 1.0],
            [0.0, 0.0, 0.0, 1.0],
        );
        writer.message(*channel, quadtwin_ingest::Nanos(*log), &data);
    }
    let bytes = writer.finish();
    let fallbacks = written
        .iter()
        .enumerate()
        .filter(|(n, (c, _, _))| *c == b && n % 10 == 1)
        .count() as u64;
    assert!(fallbacks > 0);

    let (by_log, report) = read(&bytes, ReaderOptions::default());
    assert_eq!(by_log.len(), 100);
    assert_sorted(&by_log, TimeSource::LogTime);
    assert_eq!(report.stamp_fallbacks, 0, "log time needs no stamps");

    let options = ReaderOptions {
        time_source: TimeSource::HeaderStamp,
        ..ReaderOptions::default()
    };
    let (by_stamp, report) = read(&bytes, options);
    assert_eq!(by_stamp.len(), 100, "{:?}", report.skipped);
    assert_sorted(&by_stamp, TimeSource::HeaderStamp);
    assert_eq!(report.stamp_fallbacks, fallbacks);
    assert_eq!(report.skips(SkipReason::OutOfOrder), 0);
    // The orders differ: b's capture at t precedes a's at t + 1 µs.
    assert_ne!(
        by_log.iter().map(|p| &*p.body).collect::<Vec<_>>(),
        by_stamp.iter().map(|p| &*p.body).collect::<Vec<_>>()
    );
    assert_eq!(&*by_stamp[0].body, "b");
}

#[test]
fn committed_sample_recordings_read_without_a_skip() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../data/recordings");
    for name in ["paper-circle.mcap", "paper-circle-faults.mcap"] {
        let (poses, report) = read_all_poses(root.join(name)).unwrap();
        assert!(report.is_complete(), "{name}");
        assert!(
            report.skip_counts.is_empty(),
            "{name}: {:?}",
            report.skipped
        );
        assert!(report.unknown_schemas.is_empty(), "{name}");
        // One body per drone, and one ignored truth channel per drone.
        assert!(!report.bodies.is_empty(), "{name}");
        assert_eq!(
            report.ignored_channels.len(),
            report.bodies.len(),
            "{name}: {:?}",
            report.bodies
        );
        assert_eq!(poses.len() as u64, report.poses_decoded);
        assert_sorted(&poses, TimeSource::LogTime);
        let options = ReaderOptions {
            time_source: TimeSource::HeaderStamp,
            ..ReaderOptions::default()
        };
        let (by_stamp, report) =
            crate::common::read(&std::fs::read(root.join(name)).unwrap(), options);
        assert_eq!(
            by_stamp.len(),
            poses.len(),
            "{name}: {:?}",
            report.skip_counts
        );
    }
}
