//! Getting poses into and out of quadtwin recordings. Every pose read (MCAP or NatNet) is the
//! model's [`quadtwin_model::MeasuredPose`], in the Z-up world; times from files are [`Nanos`].
//!
//! A recording is one MCAP file (profile `ros2`) with two channels per drone:
//! `/<name>/pose` carries `geometry_msgs/msg/PoseStamped` in ROS 2 CDR, so ROS tools and
//! Foxglove read it as they would a rosbag2 recording, and `/<name>/truth` carries the
//! simulator's [`GroundTruthRecord`] as JSON. Optionally, per drone, the onboard attitude
//! estimate and set-point ([`onboard`]), and the formation reference r(t)
//! ([`DEFAULT_REFERENCE_TOPIC`], `geometry_msgs/msg/PointStamped`).
//!
//! - [`error`]: the crate's one error type.
//! - [`time`]: [`Nanos`], integer-nanosecond times from files.
//! - [`ros2`]: ROS 2 message types, their CDR encoding and `ros2msg` schema text.
//! - [`truth`]: the ground-truth record and its JSON Schema.
//! - [`recording`]: [`RecordingWriter`], the MCAP writer used by `quadtwin sim`.
//! - [`read`]: [`summarize`], a small reader for checks and tests.
//! - [`pose_reader`]: [`PoseReader`], the streaming pose reader behind `quadtwin replay`: poses
//!   of any supported schema out of any MCAP byte stream, time-ordered, in the Z-up world
//!   frame, with an [`IngestReport`] of everything skipped.
//! - [`bag`]: rosbag2 bag directories (`metadata.yaml`), several files as one flight
//!   ([`FlightReader`]), file- and message-mode compression.
//! - [`decode`]: the sans-IO pose decoders (ROS 2 CDR, Foxglove JSON and protobuf) and
//!   onboard attitude decoders.
//! - [`onboard`]: the optional onboard channels (attitude estimate and set-point per drone):
//!   topic convention and [`OnboardMessage`].
//! - [`discovery`]: which drone a pose belongs to.
//! - [`frame_convention`]: [`UpAxis`] and [`y_up_to_z_up`] for Motive's Y-up world.
//! - [`natnet`]: OptiTrack NatNet: the sans-IO codec and session, the tokio client and the
//!   Motive emulator's network side.
//! - [`mcap_summary`]: the MCAP summary section (chunk index, statistics, schemas, channels),
//!   read first so that the pose reader can resynchronise after damage; the framing
//!   (`mcap_framing`) and chunk walking (`mcap_chunk`) behind the reader survive damaged records.
//! - [`report`]: [`IngestReport`], [`Skip`] and their counters.
//! - [`reference_stream`]: the live reference datagram (r(t) from a ground station), sans-IO.
//!
//! ```
//! use nalgebra::{Point3, UnitQuaternion};
//! use quadtwin_ingest::{Nanos, PoseReader, ReaderOptions, RecordingOptions, RecordingWriter, summarize};
//!
//! # fn main() -> Result<(), quadtwin_ingest::IngestError> {
//! let mut writer = RecordingWriter::new(std::io::Cursor::new(Vec::new()), RecordingOptions::default())?;
//! writer.add_drone("cf1")?;
//! let t = Nanos(1_000_000);
//! let world_from_body = UnitQuaternion::from_euler_angles(0.0, 0.1, 0.0);
//! writer.write_pose("cf1", t, t, "world", Point3::new(1.0, 2.0, 0.5), world_from_body)?;
//! let bytes = writer.finish()?.into_inner();
//!
//! let summary = summarize(&bytes)?;
//! assert_eq!(summary.channel("/cf1/pose").map(|c| c.message_count), Some(1));
//!
//! // Stream the poses back, from any `std::io::Read`.
//! let mut reader = PoseReader::new(bytes.as_slice(), ReaderOptions::default());
//! let pose = reader.next_pose()?.expect("one pose");
//! assert_eq!((&*pose.body, pose.log_time), ("cf1", t));
//! assert!(reader.next_pose()?.is_none());
//! assert_eq!(reader.report().poses_emitted, 1);
//! # Ok(())
//! # }
//! ```

pub mod bag;
pub mod decode;
pub mod discovery;
pub mod error;
pub mod frame_convention;
mod mcap_chunk;
mod mcap_framing;
pub mod mcap_summary;
pub mod natnet;
pub mod onboard;
pub mod pose_reader;
pub mod read;
pub mod recording;
pub mod reference_stream;
mod reorder;
pub mod report;
pub mod ros2;
pub mod time;
pub mod truth;

pub use bag::{BagMetadata, Compression, FlightFile, FlightReader, FlightSource, FlightStream};
pub use decode::reference::DEFAULT_REFERENCE_TOPIC;
pub use decode::{DecodedPose, PoseSchema};
pub use error::{IngestError, NatNetError, Result};
pub use frame_convention::{UpAxis, y_up_to_z_up, z_up_to_y_up};
pub use mcap_summary::{FileSummary, SummaryRead, read_summary};
pub use onboard::{OnboardChannel, OnboardKind, OnboardMessage};
pub use pose_reader::{
    PoseMessage, PoseReader, ReadItem, ReaderOptions, ReferenceMessage, TimeSource, read_all_poses,
    read_all_poses_with,
};
pub use read::{ChannelSummary, RecordingSummary, summarize};
pub use recording::{ChunkCompression, RecordingOptions, RecordingWriter};
pub use report::{
    ClockJump, IngestReport, OnboardChannelReport, Skip, SkipReason, SummaryUse, UnreadRange,
};
pub use ros2::{PoseStamped, decode_pose_stamped, encode_pose_stamped};
pub use time::Nanos;
pub use truth::GroundTruthRecord;
