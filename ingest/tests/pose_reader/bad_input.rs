//! Damaged and dubious input: each kind is salvaged or skipped, and counted.

use quadtwin_ingest::{
    IngestError, Nanos, ReaderOptions, RecordingOptions, SkipReason, TimeSource,
};

use crate::common::*;

/// Top-level records of an MCAP file: (opcode, start offset, end offset).
fn records(bytes: &[u8]) -> Vec<(u8, u64, u64)> {
    let mut out = Vec::new();
    let mut pos = 8usize;
    while pos + 9 <= bytes.len() {
        let opcode = bytes[pos];
        let len = u64::from_le_bytes(bytes[pos + 1..pos + 9].try_into().unwrap()) as usize;
        let end = pos + 9 + len;
        out.push((opcode, pos as u64, end as u64));
        pos = end;
    }
    out
}

const MESSAGE: u8 = 0x05;

#[test]
fn truncated_unchunked_file_salvages_every_complete_message() {
    let samples = flight(2, 60, 240.0);
    let bytes = write_raw(&samples, RawWriter::unchunked());
    let (full, _) = read(&bytes, ReaderOptions::default());
    assert_eq!(full.len(), samples.len());
    let records = records(&bytes);
    let message_ends: Vec<u64> = records
        .iter()
        .filter(|r| r.0 == MESSAGE)
        .map(|r| r.2)
        .collect();

    for cut in 0..bytes.len() {
        let cut64 = cut as u64;
        let expected = message_ends.iter().filter(|end| **end <= cut64).count();
        match try_read(&bytes[..cut], ReaderOptions::default()) {
            Ok((poses, report)) => {
                assert_eq!(poses, full[..expected], "cut at {cut}");
                // The damage starts at the record the cut falls in (or, in the end magic,
                // right after the footer).
                let footer_end = records.last().unwrap().2;
                let start = if cut64 >= footer_end {
                    footer_end
                } else {
                    records
                        .iter()
                        .map(|r| r.1)
                        .filter(|start| *start <= cut64)
                        .max()
                        .unwrap_or(0)
                };
                assert_eq!(report.truncated_at_offset, Some(start), "cut at {cut}");
                assert!(report.stopped.is_none());
                assert_eq!(report.bytes_read, cut64);
            }
            Err(IngestError::NothingReadable { offset, .. }) => {
                assert_eq!(expected, 0, "cut at {cut}: {expected} poses were readable");
                assert!(offset <= cut64);
            }
            Err(other) => panic!("cut at {cut}: {other}"),
        }
    }
}

#[test]
fn truncated_chunked_file_salvages_every_complete_chunk() {
    let samples = flight(2, 300, 240.0);
    let options = RecordingOptions {
        chunk_size_bytes: Some(2048),
        ..RecordingOptions::default()
    };
    let bytes = write_recording(&samples, options);
    let (full, _) = read(&bytes, ReaderOptions::default());
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    // (end offset, pose messages) per chunk.
    let chunks: Vec<(u64, usize)> = summary
        .chunk_indexes
        .iter()
        .map(|index| {
            let poses = summary
                .stream_chunk(&bytes, index)
                .unwrap()
                .filter(|m| m.as_ref().unwrap().channel.topic.ends_with("/pose"))
                .count();
            (index.chunk_start_offset + index.chunk_length, poses)
        })
        .collect();
    assert!(chunks.len() > 10, "{} chunks", chunks.len());
    assert_eq!(chunks.iter().map(|c| c.1).sum::<usize>(), full.len());

    let mut cuts: Vec<usize> = (0..bytes.len()).step_by(41).collect();
    for (end, _) in &chunks {
        let end = *end as usize;
        cuts.extend([end - 1, end, end + 1]);
    }
    for cut in cuts.into_iter().filter(|c| *c <= bytes.len()) {
        let cut64 = cut as u64;
        let complete = chunks.iter().filter(|c| c.0 <= cut64);
        let expected: usize = complete.clone().map(|c| c.1).sum();
        let last_complete_end = complete.map(|c| c.0).max().unwrap_or(0);
        match try_read(&bytes[..cut], ReaderOptions::default()) {
            Ok((poses, report)) => {
                assert_eq!(poses, full[..expected], "cut at {cut}");
                if cut == bytes.len() {
                    assert!(report.is_complete());
                } else {
                    let at = report.truncated_at_offset.unwrap();
                    assert!(
                        last_complete_end <= at && at <= cut64,
                        "cut at {cut}: truncated_at_offset {at}, last chunk ends at {last_complete_end}"
                    );
                }
            }
            Err(IngestError::NothingReadable { .. }) => {
                assert_eq!(expected, 0, "cut at {cut}");
            }
            Err(other) => panic!("cut at {cut}: {other}"),
        }
    }
}

/// Offset of the first byte of a chunk's records, from its record start.
fn chunk_records_start(bytes: &[u8], chunk_start: usize) -> (usize, usize) {
    let header = chunk_start + 9;
    let compression_len =
        u32::from_le_bytes(bytes[header + 28..header + 32].try_into().unwrap()) as usize;
    let size_at = header + 32 + compression_len;
    let compressed = u64::from_le_bytes(bytes[size_at..size_at + 8].try_into().unwrap()) as usize;
    (size_at + 8, compressed)
}

#[test]
fn flipped_byte_in_a_chunk_skips_that_chunk_and_goes_on() {
    use quadtwin_ingest::ChunkCompression::{Lz4, Uncompressed, Zstd};
    let samples = flight(2, 200, 240.0);
    for compression in [Zstd, Lz4, Uncompressed] {
        let options = RecordingOptions {
            compression,
            chunk_size_bytes: Some(4096),
            ..RecordingOptions::default()
        };
        let bytes = write_recording(&samples, options);
        let (full, _) = read(&bytes, ReaderOptions::default());
        let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
        let victim = &summary.chunk_indexes[2];
        let lost: Vec<u64> = summary
            .stream_chunk(&bytes, victim)
            .unwrap()
            .map(|m| m.unwrap())
            .filter(|m| m.channel.topic.ends_with("/pose"))
            .map(|m| m.log_time)
            .collect();
        assert!(!lost.is_empty());

        let (records_at, len) = chunk_records_start(&bytes, victim.chunk_start_offset as usize);
        // The first bytes (frame magic / first record) and the middle; not the very end, where
        // an lz4 end mark can be damaged without touching the records.
        for at in [records_at + 1, records_at + len / 2] {
            let mut damaged = bytes.clone();
            damaged[at] ^= 0x40;
            let (poses, report) = read(&damaged, ReaderOptions::default());
            assert_eq!(
                report.skips(SkipReason::CorruptChunk),
                1,
                "{compression:?} byte {at}"
            );
            let skip = &report.skipped[0];
            assert_eq!(skip.file_offset, Some(victim.chunk_start_offset));
            let kept: Vec<_> = full
                .iter()
                .filter(|p| !lost.contains(&p.log_time.0))
                .cloned()
                .collect();
            assert_eq!(poses, kept, "{compression:?} byte {at}: {}", skip.detail);
            assert!(report.is_complete());
        }
    }
}

#[test]
fn a_chunk_with_a_crc_mismatch_is_reported_with_both_crcs() {
    let samples = flight(1, 100, 240.0);
    let options = RecordingOptions {
        compression: quadtwin_ingest::ChunkCompression::Uncompressed,
        chunk_size_bytes: Some(2048),
        ..RecordingOptions::default()
    };
    let mut bytes = write_recording(&samples, options);
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let victim = &summary.chunk_indexes[1];
    let (records_at, len) = chunk_records_start(&bytes, victim.chunk_start_offset as usize);
    // A message's position bytes: framing intact, only the CRC can tell.
    bytes[records_at + len - 3] ^= 0x01;
    let (poses, report) = read(&bytes, ReaderOptions::default());
    assert_eq!(report.skips(SkipReason::CorruptChunk), 1);
    assert!(
        report.skipped[0].detail.contains("CRC mismatch"),
        "{}",
        report.skipped[0].detail
    );
    assert!(poses.len() < 100 && poses.len() > 50);
}

#[test]
fn a_chunk_length_that_lies_is_skipped_and_reading_resumes_at_the_next_chunk() {
    let samples = flight(2, 200, 240.0);
    let options = RecordingOptions {
        chunk_size_bytes: Some(4096),
        ..RecordingOptions::default()
    };
    let mut bytes = write_recording(&samples, options);
    let (full, _) = read(&bytes, ReaderOptions::default());
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let victim = &summary.chunk_indexes[3];
    let lost: Vec<u64> = summary
        .stream_chunk(&bytes, victim)
        .unwrap()
        .map(|m| m.unwrap())
        .filter(|m| m.channel.topic.ends_with("/pose"))
        .map(|m| m.log_time)
        .collect();
    let at = victim.chunk_start_offset as usize;
    bytes[at + 1..at + 9].copy_from_slice(&(u64::MAX / 2).to_le_bytes());
    // Without the summary (a stream): the scan finds the next chunk.
    let (poses, report) = read(&bytes, ReaderOptions::default());
    let kept: Vec<_> = full
        .iter()
        .filter(|p| !lost.contains(&p.log_time.0))
        .cloned()
        .collect();
    assert_eq!(poses, kept);
    assert!(report.stopped.is_none());
    assert_eq!(report.skips(SkipReason::DamagedBytes), 1, "{report}");
    let range = &report.unread[0];
    assert_eq!(range.file_offset, at as u64);
    let next = summary.chunk_indexes[4].chunk_start_offset;
    assert_eq!(range.file_offset + range.length, next, "{}", range.reason);
    assert!(range.reason.contains("over the limit"), "{}", range.reason);
    assert!(report.is_partial());
    assert!(report.to_string().contains(&format!("at byte {at}")));
    // With the summary, the chunk index gives the chunk's true length: nothing is lost.
    let mut cursor = std::io::Cursor::new(&bytes);
    let file_summary = quadtwin_ingest::read_summary(&mut cursor).unwrap();
    let mut reader =
        quadtwin_ingest::PoseReader::with_summary(cursor, ReaderOptions::default(), file_summary);
    let mut indexed = Vec::new();
    while let Some(pose) = reader.next_pose().unwrap() {
        indexed.push(pose);
    }
    assert_eq!(indexed, full);
    assert_eq!(reader.report().repaired_by_index, 1);
}

#[test]
fn losing_the_chunk_that_declares_the_channels_counts_unknown_channels() {
    let samples = flight(2, 200, 240.0);
    let options = RecordingOptions {
        compression: quadtwin_ingest::ChunkCompression::Uncompressed,
        chunk_size_bytes: Some(4096),
        ..RecordingOptions::default()
    };
    let mut bytes = write_recording(&samples, options);
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let first = &summary.chunk_indexes[0];
    let (records_at, len) = chunk_records_start(&bytes, first.chunk_start_offset as usize);
    bytes[records_at + len / 2] ^= 0xFF;
    let (poses, report) = read(&bytes, ReaderOptions::default());
    assert!(poses.is_empty());
    assert_eq!(report.skips(SkipReason::CorruptChunk), 1);
    let later: u64 = summary.chunk_indexes[1..]
        .iter()
        .map(|i| summary.stream_chunk(&bytes, i).unwrap().count() as u64)
        .sum();
    assert_eq!(report.skips(SkipReason::UnknownChannel), later);
    assert_eq!(report.messages_read, later);
}

#[test]
fn unknown_and_schemaless_channels_are_counted_once_per_channel_and_listed() {
    let mut w = RawWriter::unchunked();
    let pose = w.pose_channel("/cf1/pose");
    let imu_schema = w.schema("sensor_msgs/msg/Imu", "ros2msg", b"");
    let imu = w.channel("/cf1/imu", imu_schema, "cdr");
    let imu2 = w.channel("/cf2/imu", imu_schema, "cdr");
    let raw = w.channel("/raw", 0, "json");
    for i in 0..10u64 {
        let t = Nanos(START_NS + i * 1_000_000);
        w.message(
            pose,
            t,
            &pose_bytes(t, "world", [0.0, 0.0, 1.0], [0.0, 0.0, 0.0, 1.0]),
        );
        for channel in [imu, imu2, raw] {
            w.message(channel, t, b"{}");
        }
    }
    let (poses, report) = read(&w.finish(), ReaderOptions::default());
    assert_eq!(poses.len(), 10);
    assert_eq!(report.skips(SkipReason::UnknownSchema), 3);
    assert_eq!(
        report.unknown_schemas,
        [("".to_owned(), 1), ("sensor_msgs/msg/Imu".to_owned(), 2)]
            .into_iter()
            .collect()
    );
    assert_eq!(report.ignored_channels.len(), 3);
    assert_eq!(report.ignored_channels["/cf1/imu"].messages, 10);
    assert_eq!(report.ignored_channels["/raw"].reason, "no schema");
    assert_eq!(report.messages_read, 40);
}

#[test]
fn nan_non_unit_and_zero_quaternions() {
    let mut w = RawWriter::unchunked();
    let channel = w.pose_channel("/cf1/pose");
    let cases: [([f64; 3], [f64; 4]); 8] = [
        ([1.0, 2.0, 3.0], [0.0, 0.0, 0.0, 1.0]),             // good
        ([f64::NAN, 2.0, 3.0], [0.0, 0.0, 0.0, 1.0]),        // NaN position
        ([1.0, 2.0, 3.0], [0.0, 0.0, 0.0, f64::INFINITY]),   // infinite quaternion
        ([1.0, 2.0, 3.0], [0.0, 0.0, 0.6, 0.8 * 1.000_625]), // |q| ≈ 1.0005: renormalised
        ([1.0, 2.0, 3.0], [0.0, 0.0, 0.0, 1.01]),            // |q| = 1.01: skipped
        ([1.0, 2.0, 3.0], [0.0, 0.0, 0.0, 0.0]),             // zero: skipped
        ([1.0, 2.0, 3.0], [0.0, 0.0, 0.0, 1.0 + 1e-12]),     // round-off: not counted
        ([1.0, 2.0, 3.0], [0.0, 0.0, 0.0, 0.9995]),          // |q| = 0.9995: renormalised
    ];
    for (i, (p, q)) in cases.iter().enumerate() {
        let t = Nanos(START_NS + i as u64 * 1_000_000);
        w.message(channel, t, &pose_bytes(t, "world", *p, *q));
    }
    let (poses, report) = read(&w.finish(), ReaderOptions::default());
    assert_eq!(report.skips(SkipReason::NanPose), 2);
    assert_eq!(report.skips(SkipReason::NonUnitQuaternion), 2);
    assert_eq!(report.renormalized_quaternions, 2);
    assert_eq!(poses.len(), 4);
    let renormalised = xyzw(poses[1].pose.world_from_body);
    let n = (0.36 + (0.8f64 * 1.000_625).powi(2)).sqrt();
    assert!((renormalised[2] - 0.6 / n).abs() < 1e-15);
    assert!((renormalised[3] - 0.8 * 1.000_625 / n).abs() < 1e-15);
    for pose in &poses {
        assert!((pose.pose.world_from_body.norm() - 1.0).abs() < 1e-15);
    }
    let zero = report
        .skipped
        .iter()
        .find(|s| s.detail.starts_with("|q| = 0 "))
        .unwrap();
    assert_eq!(zero.log_time, Some(Nanos(START_NS + 5_000_000)));
}

#[test]
fn duplicate_timestamps_of_a_body_keep_the_first() {
    let mut w = RawWriter::unchunked();
    let a = w.pose_channel("/cf1/pose");
    let b = w.pose_channel("/cf2/pose");
    let t = Nanos(START_NS);
    let q = [0.0, 0.0, 0.0, 1.0];
    w.message(a, t, &pose_bytes(t, "world", [1.0, 0.0, 0.0], q));
    w.message(b, t, &pose_bytes(t, "world", [2.0, 0.0, 0.0], q)); // other body: kept
    w.message(a, t, &pose_bytes(t, "world", [9.0, 0.0, 0.0], q)); // duplicate: skipped
    let t2 = Nanos(START_NS + 1_000_000);
    w.message(a, t2, &pose_bytes(t2, "world", [3.0, 0.0, 0.0], q));
    let (poses, report) = read(&w.finish(), ReaderOptions::default());
    assert_eq!(report.skips(SkipReason::DuplicateTimestamp), 1);
    let xs: Vec<f64> = poses.iter().map(|p| p.pose.position_in_world_m.x).collect();
    assert_eq!(xs, [1.0, 2.0, 3.0]);
}

#[test]
fn out_of_order_within_the_window_is_sorted_beyond_it_dropped() {
    let ms = |m: u64| Nanos(START_NS + m * 1_000_000);
    let q = [0.0, 0.0, 0.0, 1.0];
    let mut w = RawWriter::unchunked();
    let a = w.pose_channel("/cf1/pose");
    let b = w.pose_channel("/cf2/pose");
    // Within 100 ms: written 0, 50, 20, 80 (a) and 30 (b).
    for (channel, m) in [(a, 0), (a, 50), (a, 20), (b, 30), (a, 80)] {
        w.message(
            channel,
            ms(m),
            &pose_bytes(ms(m), "world", [m as f64, 0.0, 0.0], q),
        );
    }
    // a jumps ahead to 300 ms; b's 150 and 170 arrive after it: beyond the window.
    for (channel, m) in [(a, 300), (b, 150), (b, 170), (b, 290), (a, 310)] {
        w.message(
            channel,
            ms(m),
            &pose_bytes(ms(m), "world", [m as f64, 0.0, 0.0], q),
        );
    }
    let bytes = w.finish();
    let (poses, report) = read(&bytes, ReaderOptions::default());
    let times: Vec<f64> = poses.iter().map(|p| p.pose.position_in_world_m.x).collect();
    assert_eq!(times, [0.0, 20.0, 30.0, 50.0, 80.0, 290.0, 300.0, 310.0]);
    assert_eq!(report.skips(SkipReason::OutOfOrder), 2);
    assert_eq!(report.clock_jump_count, 0);

    // A wider window takes them all in order.
    let wide = ReaderOptions {
        reorder_window_ns: 200_000_000,
        ..ReaderOptions::default()
    };
    let (poses, report) = read(&bytes, wide);
    assert_eq!(poses.len(), 10);
    assert_sorted(&poses, TimeSource::LogTime);
    assert!(report.skip_counts.is_empty());
}

#[test]
fn clock_jump_backwards_is_reported_and_the_stale_poses_dropped() {
    let ms = |m: u64| Nanos(START_NS + m * 1_000_000);
    let mut w = RawWriter::unchunked();
    let a = w.pose_channel("/cf1/pose");
    let q = [0.0, 0.0, 0.0, 1.0];
    let times: Vec<u64> = (0..100)
        .map(|i| i * 10)
        .chain((0..120).map(|i| 300 + i * 10))
        .collect();
    for m in &times {
        w.message(
            a,
            ms(*m),
            &pose_bytes(ms(*m), "world", [*m as f64, 0.0, 0.0], q),
        );
    }
    let (poses, report) = read(&w.finish(), ReaderOptions::default());

    assert_eq!(report.clock_jump_count, 1);
    let jump = &report.clock_jumps[0];
    assert!(jump.is_backward());
    assert_eq!((jump.before, jump.after), (ms(990), ms(300)));
    assert_eq!(jump.size_ns(), 690_000_000);
    assert_eq!(
        (jump.topic.as_str(), jump.body.as_str()),
        ("/cf1/pose", "cf1")
    );
    assert!(jump.file_offset.is_some());
    // 300 is the jump itself; 310..=880 are older than the window allows; 890..=990 are
    // already held or emitted for this body; from 1000 on the clock is past the old one.
    assert_eq!(report.skips(SkipReason::ClockJump), 1);
    assert_eq!(report.skips(SkipReason::OutOfOrder), 58);
    assert_eq!(report.skips(SkipReason::DuplicateTimestamp), 11);
    assert_eq!(poses.len(), 150);
    assert_sorted(&poses, TimeSource::LogTime);
    assert_eq!(poses[100].log_time, ms(1000));
}

#[test]
fn clock_jump_forward_is_reported_and_kept() {
    let ms = |m: u64| Nanos(START_NS + m * 1_000_000);
    let mut w = RawWriter::unchunked();
    let a = w.pose_channel("/cf1/pose");
    let q = [0.0, 0.0, 0.0, 1.0];
    for m in [0, 10, 20, 30_000, 30_010] {
        w.message(a, ms(m), &pose_bytes(ms(m), "world", [0.0, 0.0, 0.0], q));
    }
    let (poses, report) = read(&w.finish(), ReaderOptions::default());
    assert_eq!(poses.len(), 5);
    assert_eq!(report.clock_jump_count, 1);
    assert!(!report.clock_jumps[0].is_backward());
    assert_eq!(report.clock_jumps[0].size_ns(), 29_980_000_000);
    assert!(report.skip_counts.is_empty());
}

#[test]
fn not_mcap_or_empty_is_an_error_and_an_empty_recording_is_not() {
    for bytes in [
        &b""[..],
        b"hello",
        b"this is certainly not an MCAP file at all",
    ] {
        assert!(matches!(
            try_read(bytes, ReaderOptions::default()),
            Err(IngestError::NothingReadable { offset: 0, .. })
        ));
    }
    let empty = write_recording(&[], RecordingOptions::default());
    let (poses, report) = read(&empty, ReaderOptions::default());
    assert!(poses.is_empty());
    assert!(report.is_complete());
}

#[test]
fn bodies_beyond_the_limit_are_skipped_and_counted() {
    use quadtwin_ingest::decode::ros2_msgs::{NamedPose, NamedPoseArray, encode_cdr};
    use quadtwin_ingest::pose_reader::MAX_BODIES;
    use quadtwin_ingest::ros2::Header;
    let t = Nanos(START_NS);
    let msg = NamedPoseArray {
        header: Header {
            stamp: t.to_ros_time().unwrap(),
            frame_id: "world".to_owned(),
        },
        poses: (0..MAX_BODIES + 3)
            .map(|i| NamedPose {
                name: format!("b{i}"),
                ..NamedPose::default()
            })
            .collect(),
    };
    let mut w = RawWriter::unchunked();
    let schema = w.schema(
        "motion_capture_tracking_interfaces/msg/NamedPoseArray",
        "ros2msg",
        b"",
    );
    let channel = w.channel("/poses", schema, "cdr");
    w.message(channel, t, &encode_cdr(&msg, "NamedPoseArray").unwrap());
    let (poses, report) = read(&w.finish(), ReaderOptions::default());
    assert_eq!(poses.len(), MAX_BODIES);
    assert_eq!(report.skips(SkipReason::TooManyBodies), 3);
    assert_eq!(report.bodies.len(), MAX_BODIES);
}
