//! Writing a quadtwin recording: one MCAP file with a pose and a truth channel per drone, and
//! optionally the onboard attitude channels per drone and a formation reference channel.

use std::collections::BTreeMap;
use std::io::{Seek, Write};

use nalgebra::{Point3, UnitQuaternion};

use crate::decode::attitude::{
    QUATERNION_STAMPED_SCHEMA_NAME, VECTOR3_STAMPED_SCHEMA_NAME, quaternion_stamped_ros2msg,
    vector3_stamped_ros2msg,
};
use crate::decode::reference::{POINT_STAMPED_ROS2MSG, POINT_STAMPED_SCHEMA_NAME};
use crate::decode::ros2_msgs::{
    PointStamped, QuaternionStamped, Vector3, Vector3Stamped, encode_cdr,
};
use crate::error::{IngestError, Result};
use crate::onboard::OnboardKind;
use crate::ros2::{
    self, CDR_MESSAGE_ENCODING, Header, POSE_STAMPED_ROS2MSG, POSE_STAMPED_SCHEMA_NAME, Pose,
    PoseStamped, ROS2MSG_SCHEMA_ENCODING,
};
use crate::time::Nanos;
use crate::truth::{
    GROUND_TRUTH_JSON_SCHEMA, GROUND_TRUTH_SCHEMA_NAME, GroundTruthRecord, JSON_MESSAGE_ENCODING,
    JSON_SCHEMA_ENCODING,
};

/// How MCAP chunks are compressed.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum ChunkCompression {
    /// Zstandard: small files, the usual choice.
    #[default]
    Zstd,
    /// LZ4: faster, larger.
    Lz4,
    /// No compression.
    Uncompressed,
}

/// Options for [`RecordingWriter::new`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RecordingOptions {
    /// Target uncompressed chunk size; `None` keeps one chunk until metadata or `finish`.
    pub chunk_size_bytes: Option<u64>,
    /// Chunk compression.
    pub compression: ChunkCompression,
    /// MCAP header profile; `"ros2"` tells readers the channels follow ROS 2 conventions.
    pub profile: String,
    /// MCAP header library string: who wrote the file.
    pub library: String,
}

impl Default for RecordingOptions {
    fn default() -> Self {
        Self {
            chunk_size_bytes: Some(mcap::WriteOptions::DEFAULT_CHUNK_SIZE),
            compression: ChunkCompression::default(),
            profile: "ros2".to_owned(),
            library: concat!("quadtwin-ingest/", env!("CARGO_PKG_VERSION")).to_owned(),
        }
    }
}

/// One MCAP channel and what has been written to it.
#[derive(Debug)]
struct ChannelState {
    id: u16,
    topic: String,
    next_sequence: u32,
    count: u64,
}

#[derive(Debug)]
struct DroneChannels {
    pose: ChannelState,
    /// `None` for a pose-only source ([`RecordingWriter::add_pose_source`]).
    truth: Option<ChannelState>,
    /// `/<name>/onboard/attitude` and `/<name>/onboard/attitude_setpoint`, when added.
    onboard: Option<[ChannelState; 2]>,
}

/// Writes a recording: per drone, `/<name>/pose` (`geometry_msgs/msg/PoseStamped`, CDR) and
/// `/<name>/truth` ([`GroundTruthRecord`], JSON), chunked and indexed, with a summary.
pub struct RecordingWriter<W: Write + Seek> {
    mcap: mcap::Writer<W>,
    pose_schema_id: u16,
    truth_schema_id: u16,
    /// QuaternionStamped and Vector3Stamped, added with the first onboard channels (so that a
    /// recording without them keeps its bytes).
    onboard_schema_ids: Option<[u16; 2]>,
    drones: BTreeMap<String, DroneChannels>,
    /// The formation reference channel (PointStamped), when added.
    reference: Option<ChannelState>,
}

impl<W: Write + Seek> RecordingWriter<W> {
    /// Starts a recording on `writer` (writes the MCAP header and the two schemas).
    pub fn new(writer: W, options: RecordingOptions) -> Result<Self> {
        let compression = match options.compression {
            ChunkCompression::Zstd => Some(mcap::Compression::Zstd),
            ChunkCompression::Lz4 => Some(mcap::Compression::Lz4),
            ChunkCompression::Uncompressed => None,
        };
        let mut mcap = mcap::WriteOptions::new()
            .compression(compression)
            .chunk_size(options.chunk_size_bytes)
            .profile(options.profile)
            .library(options.library)
            .emit_chunk_indexes(true)
            .emit_summary_records(true)
            // Single-threaded zstd, so a file's bytes do not depend on the machine's core count.
            .compression_threads(0)
            .create(writer)?;
        let pose_schema_id = mcap.add_schema(
            POSE_STAMPED_SCHEMA_NAME,
            ROS2MSG_SCHEMA_ENCODING,
            POSE_STAMPED_ROS2MSG.as_bytes(),
        )?;
        let truth_schema_id = mcap.add_schema(
            GROUND_TRUTH_SCHEMA_NAME,
            JSON_SCHEMA_ENCODING,
            GROUND_TRUTH_JSON_SCHEMA.as_bytes(),
        )?;
        Ok(Self {
            mcap,
            pose_schema_id,
            truth_schema_id,
            onboard_schema_ids: None,
            drones: BTreeMap::new(),
            reference: None,
        })
    }

    /// Registers a drone's channels `/<name>/pose` and `/<name>/truth`.
    ///
    /// `name` must be a ROS topic token (`[A-Za-z][A-Za-z0-9_]*`) not registered before.
    pub fn add_drone(&mut self, name: &str) -> Result<()> {
        self.add_source(name, true)
    }

    /// Registers only the pose channel `/<name>/pose` of a body, as a live recording of
    /// motion capture does (there is no ground truth in a lab).
    ///
    /// `name` must be a ROS topic token not registered before.
    pub fn add_pose_source(&mut self, name: &str) -> Result<()> {
        self.add_source(name, false)
    }

    /// Whether `name` has been registered.
    pub fn has_source(&self, name: &str) -> bool {
        self.drones.contains_key(name)
    }

    fn add_source(&mut self, name: &str, with_truth: bool) -> Result<()> {
        if !is_topic_token(name) {
            return Err(IngestError::InvalidDroneName {
                name: name.to_owned(),
            });
        }
        if self.drones.contains_key(name) {
            return Err(IngestError::DuplicateDrone {
                name: name.to_owned(),
            });
        }
        let pose = self.add_channel(
            format!("/{name}/pose"),
            self.pose_schema_id,
            CDR_MESSAGE_ENCODING,
        )?;
        let truth = if with_truth {
            Some(self.add_channel(
                format!("/{name}/truth"),
                self.truth_schema_id,
                JSON_MESSAGE_ENCODING,
            )?)
        } else {
            None
        };
        self.drones.insert(
            name.to_owned(),
            DroneChannels {
                pose,
                truth,
                onboard: None,
            },
        );
        Ok(())
    }

    /// Registers a drone's onboard channels (see [`crate::onboard`]):
    /// `/<name>/onboard/attitude` (`geometry_msgs/msg/QuaternionStamped`, the estimate) and
    /// `/<name>/onboard/attitude_setpoint` (`geometry_msgs/msg/Vector3Stamped`, roll, pitch,
    /// yaw in rad). The drone must have been added; adding them twice is a no-op.
    pub fn add_onboard_channels(&mut self, name: &str) -> Result<()> {
        if drone_channels(&mut self.drones, name)?.onboard.is_some() {
            return Ok(());
        }
        let [estimate_schema, setpoint_schema] = match self.onboard_schema_ids {
            Some(ids) => ids,
            None => {
                let ids = [
                    self.mcap.add_schema(
                        QUATERNION_STAMPED_SCHEMA_NAME,
                        ROS2MSG_SCHEMA_ENCODING,
                        quaternion_stamped_ros2msg().as_bytes(),
                    )?,
                    self.mcap.add_schema(
                        VECTOR3_STAMPED_SCHEMA_NAME,
                        ROS2MSG_SCHEMA_ENCODING,
                        vector3_stamped_ros2msg().as_bytes(),
                    )?,
                ];
                self.onboard_schema_ids = Some(ids);
                ids
            }
        };
        let estimate = self.add_channel(
            OnboardKind::Estimate.topic(name),
            estimate_schema,
            CDR_MESSAGE_ENCODING,
        )?;
        let setpoint = self.add_channel(
            OnboardKind::Setpoint.topic(name),
            setpoint_schema,
            CDR_MESSAGE_ENCODING,
        )?;
        drone_channels(&mut self.drones, name)?.onboard = Some([estimate, setpoint]);
        Ok(())
    }

    /// Registers the formation reference channel on `topic` (`geometry_msgs/msg/PointStamped`:
    /// r(t) in x, y, the altitude set-point in z), for twins that read the reference from the
    /// recording. Once per recording.
    pub fn add_reference_channel(&mut self, topic: &str) -> Result<()> {
        if self.reference.is_some() {
            return Err(IngestError::DuplicateDrone {
                name: format!("reference channel {topic}"),
            });
        }
        let schema = self.mcap.add_schema(
            POINT_STAMPED_SCHEMA_NAME,
            ROS2MSG_SCHEMA_ENCODING,
            POINT_STAMPED_ROS2MSG.as_bytes(),
        )?;
        self.reference = Some(self.add_channel(topic.to_owned(), schema, CDR_MESSAGE_ENCODING)?);
        Ok(())
    }

    /// Writes one sample of the formation reference at `stamp`.
    pub fn write_reference(
        &mut self,
        log_time: Nanos,
        stamp: Nanos,
        position_m: Point3<f64>,
    ) -> Result<()> {
        let channel = self
            .reference
            .as_mut()
            .ok_or_else(|| IngestError::UnknownDrone {
                name: "(the reference channel was not added)".to_owned(),
            })?;
        let msg = PointStamped {
            header: Header {
                stamp: stamp.to_ros_time()?,
                frame_id: "world".to_owned(),
            },
            point: position_m.into(),
        };
        let data = encode_cdr(&msg, POINT_STAMPED_SCHEMA_NAME)?;
        write_message(&mut self.mcap, channel, log_time, &data)
    }

    /// Writes the onboard attitude estimate of `drone` (world_from_body) at `stamp`.
    pub fn write_onboard_estimate(
        &mut self,
        drone: &str,
        log_time: Nanos,
        stamp: Nanos,
        world_from_body: UnitQuaternion<f64>,
    ) -> Result<()> {
        let [channel, _] = onboard_channels(&mut self.drones, drone)?;
        let msg = QuaternionStamped {
            header: Header {
                stamp: stamp.to_ros_time()?,
                frame_id: "world".to_owned(),
            },
            quaternion: world_from_body.into(),
        };
        let data = encode_cdr(&msg, QUATERNION_STAMPED_SCHEMA_NAME)?;
        write_message(&mut self.mcap, channel, log_time, &data)
    }

    /// Writes the attitude set-point of `drone`, (roll, pitch, yaw) in rad, at `stamp`.
    pub fn write_onboard_setpoint(
        &mut self,
        drone: &str,
        log_time: Nanos,
        stamp: Nanos,
        rpy_rad: nalgebra::Vector3<f64>,
    ) -> Result<()> {
        let [_, channel] = onboard_channels(&mut self.drones, drone)?;
        let msg = Vector3Stamped {
            header: Header {
                stamp: stamp.to_ros_time()?,
                frame_id: "world".to_owned(),
            },
            vector: Vector3 {
                x: rpy_rad.x,
                y: rpy_rad.y,
                z: rpy_rad.z,
            },
        };
        let data = encode_cdr(&msg, VECTOR3_STAMPED_SCHEMA_NAME)?;
        write_message(&mut self.mcap, channel, log_time, &data)
    }

    /// Writes one pose of `drone`: header stamp `stamp`, log and publish time `log_time`.
    ///
    /// `world_from_body` rotates body vectors into `frame_id`, as ROS orientations do.
    pub fn write_pose(
        &mut self,
        drone: &str,
        log_time: Nanos,
        stamp: Nanos,
        frame_id: &str,
        position_m: Point3<f64>,
        world_from_body: UnitQuaternion<f64>,
    ) -> Result<()> {
        // Look the drone up first so an unknown name is reported as such.
        let channel = &mut drone_channels(&mut self.drones, drone)?.pose;
        let msg = PoseStamped {
            header: Header {
                stamp: stamp.to_ros_time()?,
                frame_id: frame_id.to_owned(),
            },
            pose: Pose {
                position: position_m.into(),
                orientation: world_from_body.into(),
            },
        };
        let data = ros2::encode_pose_stamped(&msg)?;
        write_message(&mut self.mcap, channel, log_time, &data)
    }

    /// Writes one ground-truth record of `drone` at `log_time`.
    pub fn write_truth(
        &mut self,
        drone: &str,
        log_time: Nanos,
        record: &GroundTruthRecord,
    ) -> Result<()> {
        let channel = drone_channels(&mut self.drones, drone)?
            .truth
            .as_mut()
            .ok_or_else(|| IngestError::UnknownDrone {
                name: format!("{drone} (registered without a truth channel)"),
            })?;
        let data = record.to_json()?;
        write_message(&mut self.mcap, channel, log_time, &data)
    }

    /// Writes a metadata record, e.g. name `"scenario"` with the scenario TOML under one key.
    pub fn write_metadata(&mut self, name: &str, metadata: BTreeMap<String, String>) -> Result<()> {
        self.mcap.write_metadata(&mcap::records::Metadata {
            name: name.to_owned(),
            metadata,
        })?;
        Ok(())
    }

    /// Messages written so far, by topic (every registered topic, zero included).
    pub fn counts(&self) -> BTreeMap<String, u64> {
        self.drones
            .values()
            .flat_map(|d| {
                std::iter::once(&d.pose)
                    .chain(d.truth.as_ref())
                    .chain(d.onboard.iter().flatten())
            })
            .chain(&self.reference)
            .map(|c| (c.topic.clone(), c.count))
            .collect()
    }

    /// Ends the current chunk and flushes the underlying writer, so that everything written so
    /// far is readable from the file even if the process dies before [`Self::finish`] (the
    /// reader salvages a file without a summary).
    pub fn flush(&mut self) -> Result<()> {
        self.mcap.flush()?;
        Ok(())
    }

    /// Writes the summary section and footer, and hands back the underlying writer.
    pub fn finish(mut self) -> Result<W> {
        self.mcap.finish()?;
        Ok(self.mcap.into_inner())
    }

    fn add_channel(
        &mut self,
        topic: String,
        schema_id: u16,
        message_encoding: &str,
    ) -> Result<ChannelState> {
        let id = self
            .mcap
            .add_channel(schema_id, &topic, message_encoding, &BTreeMap::new())?;
        Ok(ChannelState {
            id,
            topic,
            next_sequence: 0,
            count: 0,
        })
    }
}

fn drone_channels<'a>(
    drones: &'a mut BTreeMap<String, DroneChannels>,
    name: &str,
) -> Result<&'a mut DroneChannels> {
    drones
        .get_mut(name)
        .ok_or_else(|| IngestError::UnknownDrone {
            name: name.to_owned(),
        })
}

fn onboard_channels<'a>(
    drones: &'a mut BTreeMap<String, DroneChannels>,
    name: &str,
) -> Result<&'a mut [ChannelState; 2]> {
    drone_channels(drones, name)?
        .onboard
        .as_mut()
        .ok_or_else(|| IngestError::UnknownDrone {
            name: format!("{name} (onboard channels not added)"),
        })
}

fn write_message<W: Write + Seek>(
    mcap: &mut mcap::Writer<W>,
    channel: &mut ChannelState,
    log_time: Nanos,
    data: &[u8],
) -> Result<()> {
    let header = mcap::records::MessageHeader {
        channel_id: channel.id,
        sequence: channel.next_sequence,
        log_time: log_time.0,
        publish_time: log_time.0,
    };
    mcap.write_to_known_channel(&header, data)?;
    // MCAP sequence numbers are u32 and may wrap; the count is the exact total.
    channel.next_sequence = channel.next_sequence.wrapping_add(1);
    channel.count += 1;
    Ok(())
}

/// True for a valid ROS topic token: `[A-Za-z][A-Za-z0-9_]*`.
fn is_topic_token(name: &str) -> bool {
    let mut chars = name.chars();
    chars.next().is_some_and(|c| c.is_ascii_alphabetic())
        && chars.all(|c| c.is_ascii_alphanumeric() || c == '_')
}

#[cfg(test)]
mod tests {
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
}
