use super::*;
use crate::read::summarize;
use crate::ros2::decode_pose_stamped;
use std::io::Cursor;

fn new_writer(options: RecordingOptions) -> Result<RecordingWriter<Cursor<Vec<u8>>>> {
    RecordingWriter::new(Cursor::new(Vec::new()), options)
}

fn truth_at(time_s: f64) -> GroundTruthRecord {
    GroundTruthRecord {
        time_s,
        position_m: [time_s, 0.0, 1.0],
        ..Default::default()
    }
}

/// Two drones, 10 poses each at 100 Hz, truth every other pose, one metadata record.
fn two_drone_recording(options: RecordingOptions) -> Result<Vec<u8>> {
    let mut writer = new_writer(options)?;
    writer.add_drone("cf1")?;
    writer.add_drone("cf2")?;
    for i in 0..10u64 {
        let t = Nanos(1_000_000_000 + i * 10_000_000);
        for (k, drone) in ["cf1", "cf2"].into_iter().enumerate() {
            let position = Point3::new(i as f64, k as f64, 1.0);
            let attitude = UnitQuaternion::from_euler_angles(0.1, -0.2, 0.3);
            writer.write_pose(drone, t, t, "world", position, attitude)?;
            if i % 2 == 0 {
                writer.write_truth(drone, t, &truth_at(t.as_secs_f64()))?;
            }
        }
    }
    let scenario = BTreeMap::from([("toml".to_owned(), "[formation]\nn = 2\n".to_owned())]);
    writer.write_metadata("scenario", scenario)?;
    assert_eq!(
        writer.counts(),
        BTreeMap::from([
            ("/cf1/pose".to_owned(), 10),
            ("/cf1/truth".to_owned(), 5),
            ("/cf2/pose".to_owned(), 10),
            ("/cf2/truth".to_owned(), 5),
        ])
    );
    Ok(writer.finish()?.into_inner())
}

#[test]
fn writer_to_summarize_roundtrip_with_two_drones() -> Result<()> {
    let bytes = two_drone_recording(RecordingOptions::default())?;
    let summary = summarize(&bytes)?;

    assert!(summary.has_summary_section);
    assert!(summary.chunk_index_count >= 1);
    let topics: Vec<&str> = summary.channels.iter().map(|c| c.topic.as_str()).collect();
    assert_eq!(
        topics,
        ["/cf1/pose", "/cf1/truth", "/cf2/pose", "/cf2/truth"]
    );
    for drone in ["cf1", "cf2"] {
        let pose = summary.channel(&format!("/{drone}/pose"));
        assert_eq!(
            pose.and_then(|c| c.schema_name.as_deref()),
            Some(POSE_STAMPED_SCHEMA_NAME)
        );
        assert_eq!(
            pose.and_then(|c| c.schema_encoding.as_deref()),
            Some("ros2msg")
        );
        assert_eq!(pose.map(|c| c.message_encoding.as_str()), Some("cdr"));
        assert_eq!(pose.map(|c| c.message_count), Some(10));
        assert_eq!(
            pose.and_then(|c| c.first_log_time),
            Some(Nanos(1_000_000_000))
        );
        assert_eq!(
            pose.and_then(|c| c.last_log_time),
            Some(Nanos(1_090_000_000))
        );

        let truth = summary.channel(&format!("/{drone}/truth"));
        assert_eq!(
            truth.and_then(|c| c.schema_name.as_deref()),
            Some(GROUND_TRUTH_SCHEMA_NAME)
        );
        assert_eq!(
            truth.and_then(|c| c.schema_encoding.as_deref()),
            Some("jsonschema")
        );
        assert_eq!(truth.map(|c| c.message_encoding.as_str()), Some("json"));
        assert_eq!(truth.map(|c| c.message_count), Some(5));
    }
    assert_eq!(
        summary
            .metadata
            .get("scenario")
            .and_then(|m| m.get("toml"))
            .map(String::as_str),
        Some("[formation]\nn = 2\n")
    );
    Ok(())
}

#[test]
fn written_messages_decode_back() -> Result<()> {
    let bytes = two_drone_recording(RecordingOptions::default())?;
    let mut poses = 0;
    for message in mcap::MessageStream::new(&bytes)? {
        let message = message?;
        match message.channel.topic.as_str() {
            "/cf2/pose" => {
                let pose = decode_pose_stamped(&message.data)?;
                assert_eq!(pose.header.frame_id, "world");
                assert_eq!(
                    Nanos::from_ros_time(pose.header.stamp)?,
                    Nanos(message.log_time)
                );
                assert_eq!(message.publish_time, message.log_time);
                assert_eq!(message.sequence, poses);
                let attitude = pose.pose.orientation.to_unit();
                let (roll, pitch, yaw) = attitude.map_or((0.0, 0.0, 0.0), |q| q.euler_angles());
                assert!((roll - 0.1).abs() < 1e-12 && (pitch + 0.2).abs() < 1e-12);
                assert!((yaw - 0.3).abs() < 1e-12);
                poses += 1;
            }
            "/cf1/truth" => {
                let record = GroundTruthRecord::from_json(&message.data)?;
                assert!((record.time_s - Nanos(message.log_time).as_secs_f64()).abs() < 1e-12);
            }
            _ => {}
        }
    }
    assert_eq!(poses, 10);
    Ok(())
}

#[test]
fn every_compression_and_small_chunks_roundtrip() -> Result<()> {
    for compression in [
        ChunkCompression::Zstd,
        ChunkCompression::Lz4,
        ChunkCompression::Uncompressed,
    ] {
        let options = RecordingOptions {
            chunk_size_bytes: Some(256),
            compression,
            ..Default::default()
        };
        let summary = summarize(&two_drone_recording(options)?)?;
        let total: u64 = summary.channels.iter().map(|c| c.message_count).sum();
        assert_eq!(total, 30, "{compression:?}");
        assert!(
            summary.chunk_index_count > 1,
            "{compression:?}: small chunks split"
        );
    }
    Ok(())
}

#[test]
fn same_input_gives_identical_bytes() -> Result<()> {
    let options = RecordingOptions {
        chunk_size_bytes: Some(256),
        ..Default::default()
    };
    assert_eq!(
        two_drone_recording(options.clone())?,
        two_drone_recording(options)?
    );
    Ok(())
}

#[test]
fn duplicate_and_invalid_drone_names_are_rejected() -> Result<()> {
    let mut writer = new_writer(RecordingOptions::default())?;
    writer.add_drone("cf1")?;
    assert!(matches!(
        writer.add_drone("cf1"),
        Err(IngestError::DuplicateDrone { .. })
    ));
    for bad in ["", "1cf", "cf-1", "cf/1", "_cf", "cf 1"] {
        assert!(
            matches!(
                writer.add_drone(bad),
                Err(IngestError::InvalidDroneName { .. })
            ),
            "{bad:?} accepted"
        );
    }
    assert_eq!(writer.counts().len(), 2, "only cf1's two channels exist");
    Ok(())
}

#[test]
fn writes_for_unknown_drones_or_unrepresentable_stamps_fail_and_count_nothing() -> Result<()> {
    let mut writer = new_writer(RecordingOptions::default())?;
    writer.add_drone("cf1")?;
    let t = Nanos(0);
    let origin = Point3::origin();
    let level = UnitQuaternion::identity();
    assert!(matches!(
        writer.write_pose("cf9", t, t, "world", origin, level),
        Err(IngestError::UnknownDrone { .. })
    ));
    assert!(matches!(
        writer.write_truth("cf9", t, &truth_at(0.0)),
        Err(IngestError::UnknownDrone { .. })
    ));
    let after_2038 = Nanos(3_000_000_000 * 1_000_000_000);
    assert!(matches!(
        writer.write_pose("cf1", t, after_2038, "world", origin, level),
        Err(IngestError::TimeOutOfRange { .. })
    ));
    assert!(writer.counts().values().all(|&n| n == 0));
    // The writer is still usable after rejected input.
    writer.write_pose("cf1", t, t, "world", origin, level)?;
    let summary = summarize(&writer.finish()?.into_inner())?;
    assert_eq!(
        summary.channel("/cf1/pose").map(|c| c.message_count),
        Some(1)
    );
    Ok(())
}

#[test]
fn topic_tokens() {
    for good in ["a", "cf1", "Drone_2", "x_"] {
        assert!(is_topic_token(good), "{good}");
    }
    for bad in ["", "1cf", "_a", "a-b", "a/b", "a b", "dröne", "a.b"] {
        assert!(!is_topic_token(bad), "{bad}");
    }
}
