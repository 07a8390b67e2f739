//! Any bytes as a whole MCAP file through the replay's reading path: the summary read first
//! (`read_summary`), then `FlightReader` over the in-memory file (poses, onboard samples and the
//! recorded reference, by log time and by header stamp), and a bare `PoseReader` without the
//! summary. Damage is an `Err` or a reported skip, never a panic; what comes out is finite
//! with a unit attitude, and the report counts what was emitted.
#![no_main]

use std::io::{Cursor, Read};
use std::path::PathBuf;

use libfuzzer_sys::fuzz_target;
use quadtwin_ingest::{
    DEFAULT_REFERENCE_TOPIC, FlightReader, FlightStream, PoseReader, ReaderOptions, TimeSource,
    read_summary,
};

/// Small enough that a declared huge record is refused without allocating it (the inputs are
/// at most 16 KiB; their chunks decompress to less than this), and executions stay fast.
const MAX_RECORD_BYTES: usize = 1 << 16;

fn options(time_source: TimeSource) -> ReaderOptions {
    ReaderOptions {
        time_source,
        max_record_bytes: MAX_RECORD_BYTES,
        reference_topic: Some(DEFAULT_REFERENCE_TOPIC.to_owned()),
        ..ReaderOptions::default()
    }
}

fn through_flight_reader(data: &[u8], time_source: TimeSource) {
    let mut cursor = Cursor::new(data.to_vec());
    let summary = read_summary(&mut cursor).ok();
    let stream: Box<dyn Read + Send> = Box::new(cursor);
    let streams: Vec<FlightStream> = vec![(PathBuf::from("fuzz.mcap"), stream, summary)];
    let Ok(mut reader) = FlightReader::from_readers(streams, &options(time_source)) else {
        return;
    };
    let mut items = 0u64;
    while let Ok(Some(_)) = reader.next_item() {
        items += 1;
    }
    let report = reader.into_report();
    assert!(
        report.poses_emitted <= items,
        "{} poses emitted, {items} items read",
        report.poses_emitted
    );
}

fuzz_target!(|data: &[u8]| {
    // One path per input (the length picks it), so that each execution reads the file once.
    match data.len() % 3 {
        0 => through_flight_reader(data, TimeSource::LogTime),
        1 => through_flight_reader(data, TimeSource::HeaderStamp),
        _ => {
            let mut reader = PoseReader::new(data, options(TimeSource::LogTime));
            let mut poses = 0u64;
            while let Ok(Some(pose)) = reader.next_pose() {
                // The reader's contract: only finite positions and unit attitudes come out.
                assert!(
                    pose.pose.position_in_world_m.iter().all(|c| c.is_finite()),
                    "{pose:?}"
                );
                let norm = pose.pose.world_from_body.quaternion().norm();
                assert!((norm - 1.0).abs() < 1e-9, "{pose:?}: |q| = {norm}");
                poses += 1;
            }
            assert_eq!(reader.report().poses_emitted, poses);
        }
    }
});
