//! Getting poses into and out of quadtwin recordings.
//!
//! A recording is one MCAP file (profile `ros2`) with two channels per drone:
//! `/<name>/pose` carries `geometry_msgs/msg/PoseStamped` in ROS 2 CDR, so ROS tools and
//! Foxglove read it as they would a rosbag2 recording, and `/<name>/truth` carries the
//! simulator's [`GroundTruthRecord`] as JSON.
//!
//! - [`error`]: the crate's one error type.
//! - [`time`]: [`Nanos`], integer-nanosecond times from files.
//! - [`ros2`]: ROS 2 message types, their CDR encoding and `ros2msg` schema text.
//! - [`truth`]: the ground-truth record and its JSON Schema.
//! - [`recording`]: [`RecordingWriter`], the MCAP writer used by `quadtwin sim`.
//! - [`read`]: [`summarize`], a small reader for checks and tests.
//!
//! ```
//! use nalgebra::{Point3, UnitQuaternion};
//! use quadtwin_ingest::{Nanos, RecordingOptions, RecordingWriter, summarize};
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
//! # Ok(())
//! # }
//! ```

pub mod error;
pub mod read;
pub mod recording;
pub mod ros2;
pub mod time;
pub mod truth;

pub use error::{IngestError, Result};
pub use read::{ChannelSummary, RecordingSummary, summarize};
pub use recording::{ChunkCompression, RecordingOptions, RecordingWriter};
pub use ros2::{PoseStamped, decode_pose_stamped, encode_pose_stamped};
pub use time::Nanos;
pub use truth::GroundTruthRecord;
