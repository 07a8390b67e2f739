//! Helpers shared by the pose reader tests: flights with known values and MCAP writers.

use std::collections::BTreeMap;
use std::io::Cursor;

use nalgebra::{Point3, UnitQuaternion};
use quadtwin_ingest::ros2::{
    self, CDR_MESSAGE_ENCODING, Header, POSE_STAMPED_ROS2MSG, POSE_STAMPED_SCHEMA_NAME, Pose,
    PoseStamped, ROS2MSG_SCHEMA_ENCODING,
};
use quadtwin_ingest::{
    GroundTruthRecord, IngestError, IngestReport, Nanos, PoseMessage, PoseReader, ReaderOptions,
    RecordingOptions, RecordingWriter, TimeSource,
};

/// 2026-01-01T00:00:00Z, as the simulator's file clock.
pub const START_NS: u64 = 1_767_225_600_000_000_000;
/// Header stamps lead log times by this.
pub const LATENCY_NS: u64 = 2_000_000;

/// One pose as written.
#[derive(Debug, Clone)]
pub struct Sample {
    pub drone: String,
    pub log_time: Nanos,
    pub stamp: Nanos,
    pub position: Point3<f64>,
    pub world_from_body: UnitQuaternion<f64>,
}

/// `drones` drones (`cf1` …) flying `samples` poses each at `rate_hz`, in log-time order.
/// Drone k's samples are 10 µs after drone k−1's, so every log time is distinct.
pub fn flight(drones: usize, samples: usize, rate_hz: f64) -> Vec<Sample> {
    let period_ns = (1e9 / rate_hz).round() as u64;
    let mut out = Vec::with_capacity(drones * samples);
    for i in 0..samples {
        for k in 0..drones {
            let log_time = Nanos(START_NS + i as u64 * period_ns + k as u64 * 10_000);
            let (fi, fk) = (i as f64, k as f64);
            out.push(Sample {
                drone: format!("cf{}", k + 1),
                log_time,
                stamp: Nanos(log_time.0 - LATENCY_NS),
                position: Point3::new(
                    fk + 0.001_234 * fi,
                    -0.5 * fk + 0.002_1 * fi,
                    1.0 + 0.000_1 * fi,
                ),
                world_from_body: UnitQuaternion::from_euler_angles(
                    0.01 * fi.sin(),
                    -0.02 * fk,
                    0.3 * fk + 0.001 * fi,
                ),
            });
        }
    }
    out
}

/// The drone names of a flight, sorted.
pub fn drones(samples: &[Sample]) -> Vec<String> {
    let mut names: Vec<String> = samples.iter().map(|s| s.drone.clone()).collect();
    names.sort();
    names.dedup();
    names
}

/// Writes a flight with `RecordingWriter` (with a truth record every 4th pose).
pub fn write_recording(samples: &[Sample], options: RecordingOptions) -> Vec<u8> {
    let mut writer = RecordingWriter::new(Cursor::new(Vec::new()), options).unwrap();
    for drone in drones(samples) {
        writer.add_drone(&drone).unwrap();
    }
    for (n, s) in samples.iter().enumerate() {
        writer
            .write_pose(
                &s.drone,
                s.log_time,
                s.stamp,
                "world",
                s.position,
                s.world_from_body,
            )
            .unwrap();
        if n % 4 == 0 {
            let record = GroundTruthRecord {
                time_s: s.log_time.as_secs_f64(),
                position_m: s.position.coords.into(),
                ..Default::default()
            };
            writer.write_truth(&s.drone, s.log_time, &record).unwrap();
        }
    }
    writer.finish().unwrap().into_inner()
}

/// CDR `PoseStamped` bytes with a raw (possibly non-unit or NaN) quaternion `[x, y, z, w]`.
pub fn pose_bytes(stamp: Nanos, frame_id: &str, position: [f64; 3], xyzw: [f64; 4]) -> Vec<u8> {
    let msg = PoseStamped {
        header: Header {
            stamp: stamp.to_ros_time().unwrap(),
            frame_id: frame_id.to_owned(),
        },
        pose: Pose {
            position: ros2::Point {
                x: position[0],
                y: position[1],
                z: position[2],
            },
            orientation: ros2::Quaternion {
                x: xyzw[0],
                y: xyzw[1],
                z: xyzw[2],
                w: xyzw[3],
            },
        },
    };
    ros2::encode_pose_stamped(&msg).unwrap()
}

/// `[x, y, z, w]` of a unit quaternion.
pub fn xyzw(q: UnitQuaternion<f64>) -> [f64; 4] {
    [q.i, q.j, q.k, q.w]
}

/// An `mcap::Writer` over memory, with a channel map by topic.
pub struct RawWriter {
    writer: mcap::Writer<Cursor<Vec<u8>>>,
    pose_schema: Option<u16>,
    channels: BTreeMap<String, u16>,
    sequence: u32,
}

impl RawWriter {
    pub fn new(options: mcap::WriteOptions) -> Self {
        Self {
            writer: options.create(Cursor::new(Vec::new())).unwrap(),
            pose_schema: None,
            channels: BTreeMap::new(),
            sequence: 0,
        }
    }

    /// Chunked, `compression`, chunks of about `chunk_size` bytes, with index and summary.
    pub fn chunked(compression: Option<mcap::Compression>, chunk_size: u64) -> Self {
        Self::new(
            mcap::WriteOptions::new()
                .compression(compression)
                .chunk_size(Some(chunk_size))
                .profile("ros2"),
        )
    }

    /// No chunks, no indexes, no summary: what a streaming recorder that died would leave.
    pub fn unchunked() -> Self {
        Self::new(
            mcap::WriteOptions::new()
                .use_chunks(false)
                .emit_summary_records(false)
                .emit_summary_offsets(false)
                .emit_statistics(false)
                .emit_message_indexes(false)
                .emit_chunk_indexes(false)
                .emit_metadata_indexes(false)
                .emit_attachment_indexes(false),
        )
    }

    pub fn schema(&mut self, name: &str, encoding: &str, data: &[u8]) -> u16 {
        self.writer.add_schema(name, encoding, data).unwrap()
    }

    pub fn channel(&mut self, topic: &str, schema_id: u16, message_encoding: &str) -> u16 {
        let id = self
            .writer
            .add_channel(schema_id, topic, message_encoding, &BTreeMap::new())
            .unwrap();
        self.channels.insert(topic.to_owned(), id);
        id
    }

    /// A `geometry_msgs/msg/PoseStamped` channel on `topic`.
    pub fn pose_channel(&mut self, topic: &str) -> u16 {
        let schema = match self.pose_schema {
            Some(id) => id,
            None => {
                let id = self.schema(
                    POSE_STAMPED_SCHEMA_NAME,
                    ROS2MSG_SCHEMA_ENCODING,
                    POSE_STAMPED_ROS2MSG.as_bytes(),
                );
                self.pose_schema = Some(id);
                id
            }
        };
        self.channel(topic, schema, CDR_MESSAGE_ENCODING)
    }

    pub fn message(&mut self, channel: u16, log_time: Nanos, data: &[u8]) {
        let header = mcap::records::MessageHeader {
            channel_id: channel,
            sequence: self.sequence,
            log_time: log_time.0,
            publish_time: log_time.0,
        };
        self.sequence += 1;
        self.writer.write_to_known_channel(&header, data).unwrap();
    }

    /// Writes `PoseStamped` on `/<drone>/pose` (channel made on first use).
    pub fn pose(&mut self, s: &Sample) {
        let topic = format!("/{}/pose", s.drone);
        let channel = match self.channels.get(&topic) {
            Some(id) => *id,
            None => self.pose_channel(&topic),
        };
        let p = s.position;
        let data = pose_bytes(s.stamp, "world", [p.x, p.y, p.z], xyzw(s.world_from_body));
        self.message(channel, s.log_time, &data);
    }

    pub fn finish(mut self) -> Vec<u8> {
        self.writer.finish().unwrap();
        self.writer.into_inner().into_inner()
    }
}

/// Writes a flight with `mcap::Writer` directly.
pub fn write_raw(samples: &[Sample], mut writer: RawWriter) -> Vec<u8> {
    for s in samples {
        writer.pose(s);
    }
    writer.finish()
}

/// Reads every pose; the reader must not fail.
pub fn read(bytes: &[u8], options: ReaderOptions) -> (Vec<PoseMessage>, IngestReport) {
    try_read(bytes, options).unwrap()
}

/// Reads every pose, or the reader's error.
pub fn try_read(
    bytes: &[u8],
    options: ReaderOptions,
) -> Result<(Vec<PoseMessage>, IngestReport), IngestError> {
    let mut reader = PoseReader::new(bytes, options);
    let mut poses = Vec::new();
    while let Some(pose) = reader.next_pose()? {
        poses.push(pose);
    }
    // After the end it stays at the end.
    assert!(reader.next_pose()?.is_none());
    Ok((poses, reader.into_report()))
}

/// The time a pose is ordered by.
pub fn time_of(pose: &PoseMessage, source: TimeSource) -> Nanos {
    match source {
        TimeSource::LogTime => pose.log_time,
        TimeSource::HeaderStamp => pose.stamp.unwrap_or(pose.log_time),
    }
}

/// Poses come out in non-decreasing order of `source`.
pub fn assert_sorted(poses: &[PoseMessage], source: TimeSource) {
    for pair in poses.windows(2) {
        assert!(
            time_of(&pair[0], source) <= time_of(&pair[1], source),
            "out of order: {:?} then {:?}",
            pair[0],
            pair[1]
        );
    }
}

/// The poses read are exactly the samples written, in the same order.
pub fn assert_same_poses(poses: &[PoseMessage], samples: &[Sample]) {
    assert_eq!(poses.len(), samples.len(), "pose count");
    for (n, (pose, s)) in poses.iter().zip(samples).enumerate() {
        assert_eq!(&*pose.body, s.drone, "pose {n} body");
        assert_eq!(&*pose.topic, format!("/{}/pose", s.drone), "pose {n} topic");
        assert_eq!(pose.log_time, s.log_time, "pose {n} log time");
        assert_eq!(pose.stamp, Some(s.stamp), "pose {n} stamp");
        assert_eq!(&*pose.frame_id, "world", "pose {n} frame");
        assert_eq!(
            pose.pose.position_in_world_m, s.position,
            "pose {n} position"
        );
        let angle = pose.pose.world_from_body.angle_to(&s.world_from_body);
        assert!(angle < 1e-12, "pose {n} attitude off by {angle} rad");
    }
}
