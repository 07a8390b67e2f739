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
mod tests;
