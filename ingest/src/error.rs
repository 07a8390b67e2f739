//! The one error type of this crate.

/// Result alias used throughout `quadtwin-ingest`.
pub type Result<T, E = IngestError> = std::result::Result<T, E>;

/// Everything that can go wrong while writing or reading quadtwin recordings.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum IngestError {
    /// The MCAP library rejected a write or could not parse a file.
    #[error("MCAP: {0}")]
    Mcap(#[from] mcap::McapError),

    /// Reading or writing the underlying stream failed.
    #[error("I/O: {0}")]
    Io(#[from] std::io::Error),

    /// The `cdr` crate could not encode or decode a ROS 2 message.
    #[error("CDR {message_type}: {source}")]
    Cdr {
        /// ROS 2 type being encoded or decoded, e.g. `geometry_msgs/msg/PoseStamped`.
        message_type: &'static str,
        /// The underlying CDR error.
        source: cdr::Error,
    },

    /// A JSON message could not be encoded or decoded.
    #[error("JSON: {0}")]
    Json(#[from] serde_json::Error),

    /// A CDR message ended before a field that it must contain.
    #[error(
        "CDR message truncated: {needed} bytes needed at offset {offset}, but the message has {len} bytes"
    )]
    Truncated {
        /// Byte offset (from the start of the message) where the missing field starts.
        offset: usize,
        /// Bytes the field needs.
        needed: usize,
        /// Total length of the message.
        len: usize,
    },

    /// The 4-byte CDR encapsulation header is not plain little-endian CDR.
    #[error("unsupported CDR encapsulation {found:02x?}, expected [00, 01] (CDR little-endian)")]
    UnsupportedEncapsulation {
        /// The first two bytes of the message.
        found: [u8; 2],
    },

    /// A CDR string has length 0 or does not end with its NUL terminator.
    #[error("CDR string at offset {offset} (length field {length}) is not NUL-terminated")]
    UnterminatedString {
        /// Byte offset of the string's length field.
        offset: usize,
        /// The length field as read (it counts the terminator).
        length: u32,
    },

    /// A string to be encoded contains a NUL byte, which ROS 2 strings cannot hold.
    #[error("{field} contains a NUL byte at index {index}")]
    NulInString {
        /// Message field, e.g. `header.frame_id`.
        field: &'static str,
        /// Byte index of the first NUL.
        index: usize,
    },

    /// A float in a ground-truth record is NaN or infinite, which JSON cannot carry.
    #[error("ground truth field {field} is not finite ({value})")]
    NonFiniteTruth {
        /// Field name, e.g. `velocity_m_s[1]`.
        field: String,
        /// The offending value.
        value: f64,
    },

    /// A drone name is not a valid ROS topic token (`[A-Za-z][A-Za-z0-9_]*`).
    #[error("drone name {name:?} is not a valid ROS topic token ([A-Za-z][A-Za-z0-9_]*)")]
    InvalidDroneName {
        /// The rejected name.
        name: String,
    },

    /// A drone was registered twice.
    #[error("drone {name:?} is already registered")]
    DuplicateDrone {
        /// The repeated name.
        name: String,
    },

    /// A message was written for a drone that was never registered with `add_drone`.
    #[error("unknown drone {name:?}: register it with add_drone first")]
    UnknownDrone {
        /// The unknown name.
        name: String,
    },

    /// A nanosecond time does not fit in ROS `builtin_interfaces/Time` (`sec` is an `i32`).
    #[error("time {nanos} ns does not fit in builtin_interfaces/Time (max {max_sec} s)")]
    TimeOutOfRange {
        /// The time in nanoseconds.
        nanos: u64,
        /// Largest representable whole second.
        max_sec: i32,
    },

    /// A ROS time is negative or has `nanosec` outside `[0, 1e9)`.
    #[error(
        "invalid builtin_interfaces/Time: sec {sec}, nanosec {nanosec} (need sec >= 0 and nanosec < 1000000000)"
    )]
    InvalidRosTime {
        /// Seconds field.
        sec: i32,
        /// Nanoseconds field.
        nanosec: u32,
    },

    /// A protobuf message could not be decoded.
    #[error("protobuf {message_type}: {source}")]
    Protobuf {
        /// Protobuf type being decoded, e.g. `foxglove.PoseInFrame`.
        message_type: &'static str,
        /// The underlying prost error.
        source: prost::DecodeError,
    },

    /// A message decoded but lacks a field the pose needs.
    #[error("{message_type}: field {field} is missing")]
    MissingField {
        /// Message type, e.g. `foxglove.PoseInFrame`.
        message_type: &'static str,
        /// The missing field, e.g. `pose`.
        field: &'static str,
    },

    /// A CDR sequence claims more elements than the remaining bytes could hold.
    #[error(
        "CDR sequence at offset {offset} claims {count} elements of at least {min_element_len} bytes, but only {remaining} bytes remain"
    )]
    SequenceTooLong {
        /// Byte offset (from the start of the message) of the sequence's length field.
        offset: usize,
        /// The element count as read.
        count: u32,
        /// Smallest encoded size of one element.
        min_element_len: usize,
        /// Bytes left after the length field.
        remaining: usize,
    },

    /// A CDR message has bytes after its last field (beyond alignment padding).
    #[error("CDR message has {extra} bytes after its last field at offset {offset}")]
    TrailingBytes {
        /// Where the last field ends.
        offset: usize,
        /// How many bytes follow it.
        extra: usize,
    },

    /// A `ros2msg` schema defines a message layout this reader does not decode.
    #[error("schema {schema}: unsupported layout of {message_type}: {detail}")]
    UnsupportedLayout {
        /// The schema name.
        schema: String,
        /// The embedded type whose fields differ, e.g. `NamedPose`.
        message_type: &'static str,
        /// What was found.
        detail: String,
    },

    /// A chunk's records do not match its stored CRC-32.
    #[error(
        "chunk at byte {offset}: CRC mismatch (saved {saved:08x}, calculated {calculated:08x})"
    )]
    ChunkCrc {
        /// File offset of the chunk record.
        offset: u64,
        /// CRC stored in the chunk header.
        saved: u32,
        /// CRC of the decompressed records.
        calculated: u32,
    },

    /// A chunk could not be decompressed, or decompressed to the wrong size.
    #[error("chunk at byte {offset} ({compression}): {detail}")]
    ChunkDecompression {
        /// File offset of the chunk record.
        offset: u64,
        /// The chunk's compression, e.g. `zstd`.
        compression: String,
        /// What went wrong, with the sizes involved.
        detail: String,
    },

    /// A chunk declares an uncompressed size above the reader's record limit.
    #[error(
        "chunk at byte {offset}: uncompressed size {uncompressed} bytes exceeds the limit of {limit} bytes"
    )]
    ChunkTooLarge {
        /// File offset of the chunk record.
        offset: u64,
        /// Uncompressed size from the chunk header.
        uncompressed: u64,
        /// The reader's `max_record_bytes`.
        limit: usize,
    },

    /// An MCAP record's length fields disagree with its size.
    #[error("MCAP record (opcode {opcode:#04x}) at byte {offset}: {detail}")]
    BadRecord {
        /// The record's opcode.
        opcode: u8,
        /// File offset of the record (for a record inside a chunk, the chunk's offset).
        offset: u64,
        /// Which field is out of bounds.
        detail: String,
    },

    /// The input ended or broke before a single message could be read.
    #[error("no message could be read: the input stops at byte {offset}: {reason}")]
    NothingReadable {
        /// File offset where reading stopped.
        offset: u64,
        /// Why, e.g. `file truncated` or the MCAP error.
        reason: String,
    },

    /// A NatNet datagram could not be decoded or a message could not be encoded.
    #[error("NatNet: {0}")]
    NatNet(#[from] NatNetError),

    /// The NatNet emulator was given a configuration it cannot run with.
    #[error("NatNet configuration: {0}")]
    NatNetConfig(String),

    /// A recording file could not be opened.
    #[error("cannot open {path}: {source}")]
    Open {
        /// The path as given.
        path: std::path::PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },

    /// A rosbag2 bag directory (its `metadata.yaml`) or a set of files given as one flight
    /// cannot be read as one: what and where, with what to do about it.
    #[error("{}: {detail}", path.display())]
    Flight {
        /// The bag directory, `metadata.yaml` or file concerned.
        path: std::path::PathBuf,
        /// What is wrong.
        detail: String,
    },
}

/// Why a NatNet datagram could not be decoded (or a message not encoded). Offsets count bytes
/// from the start of the datagram (the 4-byte header included).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum NatNetError {
    /// The datagram is shorter than the 4-byte message header.
    #[error("datagram of {len} bytes is shorter than the 4-byte NatNet header")]
    TooShort {
        /// Length of the datagram.
        len: usize,
    },

    /// The datagram length is not `4 + payload_length`.
    #[error(
        "message {message_id}: header says {declared} payload bytes, the datagram carries {actual}"
    )]
    LengthMismatch {
        /// Message id from the header.
        message_id: u16,
        /// `payload_length` from the header.
        declared: usize,
        /// Bytes after the header.
        actual: usize,
    },

    /// A field runs past the end of its message or section.
    #[error("{section}: {needed} bytes needed at offset {offset}, only {remaining} remain")]
    Truncated {
        /// Section or field being read, e.g. `rigid bodies`.
        section: &'static str,
        /// Offset of the field.
        offset: usize,
        /// Bytes the field needs.
        needed: usize,
        /// Bytes left in the message (or in the section, for 4.1 byte-counted sections).
        remaining: usize,
    },

    /// A count is negative or claims more items than the remaining bytes can hold.
    #[error(
        "{section}: count {count} at offset {offset} is negative or needs at least {min_item_bytes} bytes per item, only {remaining} bytes remain"
    )]
    BadCount {
        /// Section whose count it is.
        section: &'static str,
        /// Offset of the count field.
        offset: usize,
        /// The count as read.
        count: i32,
        /// Smallest encoded size of one item.
        min_item_bytes: usize,
        /// Bytes left after the count.
        remaining: usize,
    },

    /// A 4.1 byte count is negative, runs past the end, or differs from the bytes its items use.
    #[error("{section}: byte count {declared} at offset {offset} does not match: {detail}")]
    ByteCountMismatch {
        /// Section whose byte count it is.
        section: &'static str,
        /// Offset of the byte-count field.
        offset: usize,
        /// The byte count as read.
        declared: i32,
        /// What was found instead (bytes used, or bytes remaining).
        detail: String,
    },

    /// A NUL-terminated string has no terminator before the end of its message or section.
    #[error("{section}: string at offset {offset} has no NUL terminator")]
    UnterminatedString {
        /// Field being read.
        section: &'static str,
        /// Offset of the string.
        offset: usize,
    },

    /// A frame's end-of-data tag is not 0.
    #[error("end-of-data tag at offset {offset} is {found}, expected 0")]
    BadEndTag {
        /// Offset of the tag.
        offset: usize,
        /// The value found.
        found: i32,
    },

    /// Bytes follow the last field of a message.
    #[error("message {message_id}: {extra} bytes after the last field at offset {offset}")]
    TrailingBytes {
        /// Message id from the header.
        message_id: u16,
        /// Where the last field ends.
        offset: usize,
        /// How many bytes follow.
        extra: usize,
    },

    /// A model definition below 4.1 has a dataset type this decoder does not know; without a
    /// byte count the rest cannot be found.
    #[error(
        "model definitions: unknown dataset type {kind} at offset {offset} (no byte count below 4.1)"
    )]
    UnknownDatasetType {
        /// The type as read.
        kind: i32,
        /// Offset of the type field.
        offset: usize,
    },

    /// The bitstream version is outside the supported 3.0 – 4.1.
    #[error("NatNet bitstream {major}.{minor} is not supported (3.0 – 4.1)")]
    UnsupportedVersion {
        /// Major version.
        major: u8,
        /// Minor version.
        minor: u8,
    },

    /// An encoded message would exceed the 65 535-byte payload limit of the header.
    #[error("message {message_id}: payload of {len} bytes exceeds the 65535-byte limit")]
    PayloadTooLarge {
        /// Message id.
        message_id: u16,
        /// Payload length that was produced.
        len: usize,
    },
}
