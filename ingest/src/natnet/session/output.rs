//! What the session gives out: its events (connected, models, frames of poses in the Z-up
//! world, disconnected) and its counters.

use quadtwin_model::MeasuredPose;

use crate::error::NatNetError;
use crate::natnet::message::{ServerInfo, Version};

/// What the session reports.
#[derive(Debug, Clone, PartialEq)]
pub enum ClientEvent {
    /// NAT_SERVERINFO arrived (after every (re)connect).
    Connected {
        /// The server's description.
        server_info: ServerInfo,
    },
    /// New model definitions: the rigid-body names, ordered by id.
    ModelsUpdated {
        /// Rigid-body names, ordered by streaming id.
        names: Vec<String>,
    },
    /// A new frame.
    Frame(LiveFrame),
    /// Nothing came from the server for the reconnect timeout; the session connects again.
    Disconnected,
}

/// One frame of live poses.
#[derive(Debug, Clone, PartialEq)]
pub struct LiveFrame {
    /// NatNet frame number.
    pub frame_number: i32,
    /// When the datagram was received, nanoseconds of the injected clock.
    pub received_ns: u64,
    /// Motive's frame timestamp, seconds.
    pub server_timestamp_s: f64,
    /// System latency (transmit − camera mid-exposure) / clock frequency, when the server gives
    /// a clock frequency and the stamps are set.
    pub latency_s: Option<f64>,
    /// The named rigid bodies of the frame, in frame order, in the Z-up world.
    pub bodies: Vec<LivePose>,
}

/// One rigid body's pose in a [`LiveFrame`].
#[derive(Debug, Clone, PartialEq)]
pub struct LivePose {
    /// Name from the model definitions.
    pub name: String,
    /// Streaming id.
    pub id: i32,
    /// The pose in the Z-up world.
    pub pose: MeasuredPose,
    /// Mean marker error, metres.
    pub mean_error_m: f64,
    /// Whether Motive solved the body in this frame (when false the pose is stale).
    pub tracking_valid: bool,
}

/// Decode errors, counted by kind.
#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize)]
pub struct DecodeErrorCounts {
    /// Shorter than the header.
    pub too_short: u64,
    /// Length differs from `4 + payload_length`.
    pub length_mismatch: u64,
    /// A field ran past the end.
    pub truncated: u64,
    /// A count was negative or too large.
    pub bad_count: u64,
    /// A 4.1 byte count did not match.
    pub byte_count_mismatch: u64,
    /// A string had no terminator.
    pub unterminated_string: u64,
    /// The end-of-data tag was not 0.
    pub bad_end_tag: u64,
    /// Bytes after the last field.
    pub trailing_bytes: u64,
    /// Any other decode error (unknown dataset type, unsupported version).
    pub other: u64,
}

impl DecodeErrorCounts {
    /// All decode errors.
    pub fn total(&self) -> u64 {
        self.too_short
            + self.length_mismatch
            + self.truncated
            + self.bad_count
            + self.byte_count_mismatch
            + self.unterminated_string
            + self.bad_end_tag
            + self.trailing_bytes
            + self.other
    }

    pub(super) fn count(&mut self, e: &NatNetError) {
        let slot = match e {
            NatNetError::TooShort { .. } => &mut self.too_short,
            NatNetError::LengthMismatch { .. } => &mut self.length_mismatch,
            NatNetError::Truncated { .. } => &mut self.truncated,
            NatNetError::BadCount { .. } => &mut self.bad_count,
            NatNetError::ByteCountMismatch { .. } => &mut self.byte_count_mismatch,
            NatNetError::UnterminatedString { .. } => &mut self.unterminated_string,
            NatNetError::BadEndTag { .. } => &mut self.bad_end_tag,
            NatNetError::TrailingBytes { .. } => &mut self.trailing_bytes,
            _ => &mut self.other,
        };
        *slot += 1;
    }
}

/// The session's counters, readable at any time (serialized for reports, the version as text).
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct ClientStats {
    /// Datagrams handed to the session (from anywhere).
    pub datagrams_received: u64,
    /// Datagrams from an address other than the server's IP, dropped.
    pub foreign_datagrams: u64,
    /// Datagrams from the server's IP but not from the port their kind comes from (command
    /// replies: the command port; frames: the port of the session's first frame), dropped.
    pub foreign_port_datagrams: u64,
    /// NAT_SERVERINFO contradicting the session's (another application, version or bitstream)
    /// while connected, ignored: only a reconnect takes a new server.
    pub contradicting_server_info: u64,
    /// Datagrams from the server that did not decode, by kind.
    pub decode_errors: DecodeErrorCounts,
    /// Frame datagrams from the server that decoded.
    pub frames_decoded: u64,
    /// Frames emitted as [`ClientEvent::Frame`].
    pub frames_emitted: u64,
    /// Frames with the number of the newest frame, dropped.
    pub duplicate_frames: u64,
    /// Frames older than the newest (within [`super::FRAME_NUMBER_RESTART_WINDOW`]), dropped.
    pub out_of_order_frames: u64,
    /// Frame numbering restarts (a jump back by more than the window), accepted.
    pub frame_number_restarts: u64,
    /// Jumps forward by more than one frame.
    pub frame_gaps: u64,
    /// Frame numbers skipped over by those jumps.
    pub frames_missed: u64,
    /// Frames received before the first NAT_SERVERINFO (no version to decode with), dropped.
    pub frames_before_connect: u64,
    /// Frames that had at least one body whose id has no name yet (those bodies are omitted).
    pub unnamed_body_frames: u64,
    /// Bodies omitted because their quaternion could not be normalised.
    pub invalid_orientations: u64,
    /// Messages from the server that the session does not act on.
    pub ignored_messages: u64,
    /// NAT_CONNECT sent.
    pub connect_requests: u64,
    /// NAT_SERVERINFO received.
    pub connects: u64,
    /// Times the server was declared lost.
    pub disconnects: u64,
    /// NAT_REQUEST_MODELDEF sent.
    pub modeldef_requests: u64,
    /// NAT_MODELDEF received.
    pub modeldefs_received: u64,
    /// NAT_KEEPALIVE sent.
    pub keepalives_sent: u64,
    /// Send or receive errors reported by the IO adapter.
    pub io_errors: u64,
    /// The newest frame number seen.
    pub last_frame_number: Option<i32>,
    /// The bitstream version decoded with, once connected.
    #[serde(serialize_with = "version_text")]
    pub version: Option<Version>,
}

/// `Some(4.1)` as `"4.1"`, `None` as null.
fn version_text<S: serde::Serializer>(v: &Option<Version>, s: S) -> Result<S::Ok, S::Error> {
    match v {
        Some(v) => s.collect_str(v),
        None => s.serialize_none(),
    }
}
