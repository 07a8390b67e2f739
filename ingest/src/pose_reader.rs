//! The streaming pose reader behind `quadtwin replay`: poses out of any MCAP byte stream, in
//! time order, in quadtwin's world frame, with a report of everything it skipped.
//!
//! # How it reads
//!
//! [`PoseReader`] frames the top-level records of any [`Read`] itself
//! (`crate::mcap_framing`, in reads of at most [`READ_SIZE`] bytes), opens each chunk
//! (`crate::mcap_chunk`: sizes checked against [`ReaderOptions::max_record_bytes`], zstd, lz4
//! or none, CRC verified) and walks the chunk's records one message at a time. Damage is
//! survived and reported, never silent:
//! - a chunk that fails its CRC or does not decompress is skipped whole
//!   ([`SkipReason::CorruptChunk`]); a zstd chunk damaged part-way gives the records before the
//!   damage;
//! - a record inside a chunk whose length is a lie is skipped up to the next plausible record;
//! - a top-level record whose framing is a lie (opcode, length) is skipped up to the next
//!   chunk of the summary's chunk index ([`PoseReader::with_summary`]) or, without one, the
//!   next plausible record found by scanning ([`SkipReason::DamagedBytes`]).
//!
//! Every range not read is in [`IngestReport::unread`] with its offset, length, why, and the
//! log times around it; [`IngestReport::is_partial`] says whether there is any. With the
//! summary, schemas and channels come from it (a damaged copy in the data section does not
//! matter) and [`IngestReport::recording_start`] gives the recording's own start.
//!
//! The poses of a channel share its topic, body and frame id strings ([`PoseMessage`]), and a
//! channel's body is named once, while its pose name and frame id stay the same.
//!
//! A file that ends early (a recorder killed mid-write) is not an error: the poses of every
//! complete record before the cut come out, then `None`, and
//! [`IngestReport::truncated_at_offset`] gives where the cut record starts (a file that ends
//! without its footer was never finalized: [`IngestReport::unfinalized`]). `next_pose` returns
//! an `Err` only when not a single message could be read (not MCAP — the error gives the
//! magic found —, or cut before the first message).
//!
//! # Onboard channels
//!
//! The optional onboard attitude channels ([`crate::onboard`]: estimate and set-point per
//! drone) come out of the same pass, through the same reorder buffer and checks (decode errors,
//! NaN, quaternion norm, out of order, duplicates are counted skips): [`PoseReader::next_item`]
//! yields both as [`ReadItem`]s in time order; [`PoseReader::next_pose`] yields the poses only
//! and drops the onboard samples. Onboard samples are not part of the clock-jump checks (those
//! watch the mocap bodies).
//!
//! # Memory
//!
//! Bounded independently of the file's length: the input buffer and the open chunk hold at
//! most one record each (at most `max_record_bytes`, compressed and decompressed), the reorder
//! buffer at most one window of poses (capped at `max_buffered_poses`), and the per-channel and
//! per-body tables at most 65 536 channels and [`MAX_BODIES`] bodies.
//!
//! # Time order
//!
//! Poses come out in non-decreasing order of the chosen [`TimeSource`]. Each is held until a pose
//! `reorder_window_ns` newer has been read; one that arrives later than that is dropped
//! ([`SkipReason::OutOfOrder`]), and so is a second pose of a body at a time it already has
//! ([`SkipReason::DuplicateTimestamp`]). A body's own time going back by more than the window,
//! or forward by more than [`CLOCK_GAP_NS`], is a clock jump ([`IngestReport::clock_jumps`]).
//! The pose after a backward jump is dropped ([`SkipReason::ClockJump`]), and so are the ones
//! after it until the clock is back within the window of the newest pose (counted as out of
//! order or duplicate): the output order is never broken, at the price of the poses between. A
//! recording whose clock restarts (Motive restarted, an NTP step) reads better with the other
//! [`TimeSource`].

use std::collections::{BTreeMap, HashMap};
use std::io::Read;
use std::path::Path;
use std::sync::Arc;

use mcap::records::{MessageHeader, Record, op};
use nalgebra::{Point3, UnitQuaternion};
use quadtwin_model::MeasuredPose;

use crate::bag::Compression;
use crate::decode::attitude::{AttitudeSchema, AttitudeValue};
use crate::decode::reference::ReferenceSchema;
use crate::decode::{PoseRef, PoseSchema, SchemaMatch};
use crate::discovery::{PoseOrigin, body_name};
use crate::error::{IngestError, Result};
use crate::frame_convention::{UpAxis, to_z_up};
use crate::mcap_chunk::OpenChunk;
use crate::mcap_framing::RecordInput;
use crate::mcap_summary::SummaryRead;
use crate::onboard::{OnboardChannel, OnboardKind, OnboardMessage, conventional_channel};
use crate::reorder::{Admit, Reorder};
use crate::report::{
    ClockJump, IgnoredChannel, IngestReport, OnboardChannelReport, Skip, SkipReason, TopicReport,
};
use crate::time::Nanos;

mod records;

/// Default reorder window: 100 ms.
pub const DEFAULT_REORDER_WINDOW_NS: u64 = 100_000_000;
/// A body's time moving forward by more than this (10 s) is reported as a clock jump.
pub const CLOCK_GAP_NS: u64 = 10_000_000_000;
pub use crate::mcap_framing::READ_SIZE;
/// Default limit on one record (a chunk, compressed or decompressed): 64 MiB.
pub const DEFAULT_MAX_RECORD_BYTES: usize = 64 << 20;
/// Default cap on the reorder buffer.
pub const DEFAULT_MAX_BUFFERED_POSES: usize = 100_000;
/// Most distinct bodies tracked; poses of further bodies are skipped.
pub const MAX_BODIES: usize = 4096;
/// A quaternion whose norm is within this of 1 is normalised; farther, the pose is skipped.
pub const QUATERNION_NORM_TOLERANCE: f64 = 1e-3;
/// Norm deviations up to this are round-off, not counted as renormalisations.
const NORM_ROUND_OFF: f64 = 1e-9;
/// Static transforms (fixed frames, published once): never motion, so never poses.
pub const TF_STATIC_TOPIC: &str = "/tf_static";

/// One pose read from a recording, already in the quadtwin world frame (Z up).
///
/// The strings are shared (`Arc<str>`): the poses of a channel share one topic, body and frame
/// id, so reading a pose allocates no string.
#[derive(Debug, Clone, PartialEq)]
pub struct PoseMessage {
    /// The channel's topic.
    pub topic: Arc<str>,
    /// The drone/body the pose belongs to (see [`crate::discovery`]).
    pub body: Arc<str>,
    /// MCAP log time.
    pub log_time: Nanos,
    /// Header stamp / message timestamp, when the schema has one and it is set.
    pub stamp: Option<Nanos>,
    /// The frame the pose was expressed in (header `frame_id`, parent frame).
    pub frame_id: Arc<str>,
    /// The pose, in the world frame (Z up).
    pub pose: MeasuredPose,
}

/// What [`PoseReader::next_item`] yields.
#[derive(Debug, Clone, PartialEq)]
pub enum ReadItem {
    /// A mocap pose.
    Pose(PoseMessage),
    /// An onboard attitude sample (estimate or set-point).
    Onboard(OnboardMessage),
    /// A sample of the recorded formation reference ([`ReaderOptions::reference_topic`]).
    Reference(ReferenceMessage),
}

impl ReadItem {
    /// What the item is of, for skip details: the body, `onboard <kind> of <drone>` or
    /// `the reference`.
    pub fn source(&self) -> String {
        match self {
            Self::Pose(p) => p.body.to_string(),
            Self::Onboard(o) => format!("onboard {} of {}", o.kind, o.drone),
            Self::Reference(_) => "the reference".to_owned(),
        }
    }
}

/// One sample of the recorded formation reference r(t), checked (finite).
#[derive(Debug, Clone, PartialEq)]
pub struct ReferenceMessage {
    /// The channel's topic.
    pub topic: String,
    /// MCAP log time.
    pub log_time: Nanos,
    /// Header stamp, when set.
    pub stamp: Option<Nanos>,
    /// The point, in quadtwin's world frame (Z up; not converted by `up_axis`), m.
    pub position_m: Point3<f64>,
}

/// Which time orders the poses.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum TimeSource {
    /// The MCAP log time (when the recorder received the message): always present.
    #[default]
    LogTime,
    /// The header stamp / message timestamp (when the pose was captured); a pose without one
    /// uses its log time, counted in [`IngestReport::stamp_fallbacks`].
    HeaderStamp,
}

/// Options for [`PoseReader::new`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ReaderOptions {
    /// Which time orders the poses.
    pub time_source: TimeSource,
    /// The recording's up axis; [`UpAxis::Y`] converts Motive's Y-up poses.
    pub up_axis: UpAxis,
    /// Explicit body names: key = topic, the schema's body name or a frame id; value = the
    /// drone name to use (see [`crate::discovery`] for the lookup order).
    pub bodies: Option<BTreeMap<String, String>>,
    /// How late a pose may arrive and still be put in order, nanoseconds.
    pub reorder_window_ns: u64,
    /// Largest record (chunk, compressed or decompressed) the reader accepts, bytes.
    pub max_record_bytes: usize,
    /// Cap on the reorder buffer, poses.
    pub max_buffered_poses: usize,
    /// Explicit onboard channels by topic (besides the [`crate::onboard`] topic convention).
    pub onboard: BTreeMap<String, OnboardChannel>,
    /// The topic of a recorded formation reference (`geometry_msgs/msg/PointStamped` or
    /// `PoseStamped`), yielded as [`ReadItem::Reference`]; `None`: no such channel is read.
    pub reference_topic: Option<String>,
    /// Compression of each message's data (rosbag2 `compression_mode: message`): undone
    /// before decoding; a message that does not decompress is a decode error.
    pub message_compression: Compression,
}

impl Default for ReaderOptions {
    fn default() -> Self {
        Self {
            time_source: TimeSource::default(),
            up_axis: UpAxis::default(),
            bodies: None,
            reorder_window_ns: DEFAULT_REORDER_WINDOW_NS,
            max_record_bytes: DEFAULT_MAX_RECORD_BYTES,
            max_buffered_poses: DEFAULT_MAX_BUFFERED_POSES,
            onboard: BTreeMap::new(),
            reference_topic: None,
            message_compression: Compression::None,
        }
    }
}

/// Reads every pose of the MCAP file at `path` with default options.
pub fn read_all_poses(path: impl AsRef<Path>) -> Result<(Vec<PoseMessage>, IngestReport)> {
    read_all_poses_with(path, ReaderOptions::default())
}

/// Reads every pose of the MCAP file at `path`.
pub fn read_all_poses_with(
    path: impl AsRef<Path>,
    options: ReaderOptions,
) -> Result<(Vec<PoseMessage>, IngestReport)> {
    let path = path.as_ref();
    let file = std::fs::File::open(path).map_err(|source| IngestError::Open {
        path: path.to_owned(),
        source,
    })?;
    let mut reader = PoseReader::new(file, options);
    let poses = reader.by_ref().collect::<Result<Vec<_>>>()?;
    Ok((poses, reader.into_report()))
}

/// Streams poses out of an MCAP byte stream; see the [module docs](self).
pub struct PoseReader<R: Read> {
    input: RecordInput<R>,
    core: Core,
    input_done: bool,
}

impl<R: Read> PoseReader<R> {
    /// A reader of `reader`'s bytes (nothing is read until the first [`Self::next_pose`]).
    pub fn new(reader: R, options: ReaderOptions) -> Self {
        Self {
            input: RecordInput::new(reader, options.max_record_bytes, None),
            core: Core::new(options),
            input_done: false,
        }
    }

    /// A reader that knows the file's summary section (read first with
    /// [`crate::mcap_summary::read_summary`]): it resynchronises on the chunk index after
    /// damage, takes schemas and channels from the summary, and reports the recording's start.
    pub fn with_summary(reader: R, options: ReaderOptions, summary: SummaryRead) -> Self {
        let mut core = Core::new(options);
        let summary = core.take_summary(summary);
        Self {
            input: RecordInput::new(reader, core.options.max_record_bytes, summary),
            core,
            input_done: false,
        }
    }

    /// The next pose in time order; `Ok(None)` at the end (also after truncation or damage,
    /// see [`IngestReport`]). `Err` only if not a single message could be read. Onboard
    /// samples are read and dropped (use [`Self::next_item`] for them).
    pub fn next_pose(&mut self) -> Result<Option<PoseMessage>> {
        loop {
            match self.next_item()? {
                Some(ReadItem::Pose(pose)) => return Ok(Some(pose)),
                Some(ReadItem::Onboard(_) | ReadItem::Reference(_)) => {}
                None => return Ok(None),
            }
        }
    }

    /// The next pose or onboard sample in time order; `Ok(None)` at the end, `Err` as for
    /// [`Self::next_pose`].
    pub fn next_item(&mut self) -> Result<Option<ReadItem>> {
        loop {
            if let Some((_, item)) = self.core.reorder.pop_ready() {
                return Ok(Some(self.core.emitted(item)));
            }
            if self.input_done {
                return Ok(self
                    .core
                    .reorder
                    .pop()
                    .map(|(_, item)| self.core.emitted(item)));
            }
            self.pump()?;
        }
    }

    /// What has been read, emitted and skipped so far.
    pub fn report(&self) -> &IngestReport {
        &self.core.report
    }

    /// The report, giving up the reader.
    pub fn into_report(self) -> IngestReport {
        self.core.report
    }

    /// Poses held in the reorder buffer now.
    pub fn buffered_len(&self) -> usize {
        self.core.reorder.len()
    }

    /// Reads one record (or one record of the open chunk) and admits its poses.
    fn pump(&mut self) -> Result<()> {
        if self.core.chunk.is_some() {
            self.core.next_in_chunk();
            return Ok(());
        }
        let event = self.input.next_event();
        self.core.report.bytes_read = self.input.bytes_fed;
        match self.core.input_event(event, &self.input.record) {
            records::Flow::Continue => Ok(()),
            records::Flow::End => {
                self.input_done = true;
                Ok(())
            }
            records::Flow::Fail(error) => {
                self.input_done = true;
                Err(error)
            }
        }
    }
}

impl<R: Read> Iterator for PoseReader<R> {
    type Item = Result<PoseMessage>;

    fn next(&mut self) -> Option<Self::Item> {
        self.next_pose().transpose()
    }
}

// ---- Core: records to poses ----

struct SchemaInfo {
    name: String,
    encoding: String,
    /// Kept only where decoding needs it (`NamedPoseArray`'s layout).
    data: Vec<u8>,
}

struct ChannelState {
    topic: Arc<str>,
    schema_name: String,
    /// The body of the channel's last admitted pose.
    last_body: Option<LastBody>,
    decoder: Option<PoseSchema>,
    onboard: Option<(AttitudeSchema, OnboardChannel)>,
    reference: Option<ReferenceSchema>,
}

/// The body a channel's last pose was given, by what named it: most channels carry one body in
/// one frame, so the naming rule and the body table are consulted only when that changes.
struct LastBody {
    name: Option<String>,
    array_index: Option<usize>,
    named: NamedBody,
}

impl LastBody {
    /// Whether `pose` is named as the last pose was (the body name is a function of these and
    /// the channel's topic).
    fn names(&self, pose: &PoseRef<'_>) -> bool {
        self.name.as_deref() == pose.name
            && self.array_index == pose.array_index
            && *self.named.frame_id == *pose.frame_id
    }
}

/// A pose's body as [`Core::name_body`] named it, with the strings its poses share.
#[derive(Clone)]
struct NamedBody {
    body: Arc<str>,
    body_id: u32,
    frame_id: Arc<str>,
}

/// What [`Core::identify`] found a channel to carry.
enum Found {
    /// Onboard attitude samples of a drone.
    Onboard(AttitudeSchema, OnboardChannel),
    /// The recorded formation reference.
    Reference(ReferenceSchema),
    /// Poses, or nothing the reader decodes.
    Other(SchemaMatch),
}

struct Core {
    options: ReaderOptions,
    schemas: HashMap<u16, SchemaInfo>,
    channels: HashMap<u16, ChannelState, crate::reorder::IntBuild>,
    bodies: HashMap<String, u32>,
    /// Each body's name (by body id), shared by its poses.
    body_names: Vec<Arc<str>>,
    /// Time of each body's last pose (by body id), for clock-jump checks.
    body_clocks: Vec<u64>,
    /// Reorder-buffer stream ids of the onboard channels (from [`MAX_BODIES`] on).
    onboard_streams: HashMap<OnboardChannel, u32>,
    reorder: Reorder<ReadItem>,
    chunk: Option<OpenChunk>,
    /// The open chunk's records that did not decompress: (offset, length, from, why), recorded
    /// as unread once its records are out.
    lost_tail: Option<(u64, u64, u64, String)>,
    /// An unread range waits for the first message after it.
    open_unread: bool,
    /// Log time of the last message read.
    last_log_time: Option<Nanos>,
    report: IngestReport,
}

impl Core {
    fn new(options: ReaderOptions) -> Self {
        Self {
            reorder: Reorder::new(options.reorder_window_ns, options.max_buffered_poses),
            options,
            schemas: HashMap::new(),
            channels: HashMap::default(),
            bodies: HashMap::new(),
            body_names: Vec::new(),
            body_clocks: Vec::new(),
            onboard_streams: HashMap::new(),
            chunk: None,
            lost_tail: None,
            open_unread: false,
            last_log_time: None,
            report: IngestReport::default(),
        }
    }

    fn emitted(&mut self, item: ReadItem) -> ReadItem {
        match item {
            ReadItem::Pose(pose) => ReadItem::Pose(self.emitted_pose(pose)),
            ReadItem::Onboard(sample) => {
                self.report.onboard_emitted += 1;
                if let Some(c) = self.report.onboard_channels.get_mut(&sample.topic) {
                    c.samples_emitted += 1;
                }
                ReadItem::Onboard(sample)
            }
            ReadItem::Reference(sample) => {
                self.report.reference_emitted += 1;
                ReadItem::Reference(sample)
            }
        }
    }

    fn emitted_pose(&mut self, pose: PoseMessage) -> PoseMessage {
        self.report.poses_emitted += 1;
        if let Some(topic) = self.report.topics.get_mut(&*pose.topic) {
            topic.poses_emitted += 1;
        }
        match self.report.bodies.get_mut(&*pose.body) {
            Some(count) => *count += 1,
            None => {
                self.report.bodies.insert(pose.body.to_string(), 1);
            }
        }
        pose
    }

    fn skip(
        &mut self,
        reason: SkipReason,
        topic: &str,
        log_time: Option<Nanos>,
        offset: u64,
        detail: String,
    ) {
        self.report.skip(Skip {
            reason,
            topic: topic.to_owned(),
            log_time,
            file_offset: Some(offset),
            detail,
        });
    }

    /// Handles a schema, channel or message record; `Err` if it does not parse.
    fn record(&mut self, opcode: u8, body: &[u8], offset: u64) -> std::result::Result<(), String> {
        check_record_strings(opcode, body)?;
        let record = mcap::parse_record(opcode, body)
            .map_err(|e| format!("opcode {opcode:#04x}, {} bytes: {e}", body.len()))?;
        match record {
            // Schema id 0 is reserved for "no schema".
            Record::Schema { header, data } if header.id != 0 => {
                // The first declaration stands (the summary's, when the reader has it).
                let keep = header.name.contains("NamedPoseArray");
                self.schemas.entry(header.id).or_insert_with(|| SchemaInfo {
                    name: header.name,
                    encoding: header.encoding,
                    data: if keep { data.into_owned() } else { Vec::new() },
                });
            }
            Record::Channel(channel) => self.add_channel(channel, offset),
            Record::Message { header, data } => self.message(&header, &data, offset),
            _ => {}
        }
        Ok(())
    }

    fn add_channel(&mut self, channel: mcap::records::Channel, offset: u64) {
        if self.channels.contains_key(&channel.id) {
            return; // the summary section repeats channels; the first declaration stands
        }
        let (schema_name, schema_encoding, found) = self.identify(&channel);
        let (found, onboard, reference) = match found {
            Found::Onboard(schema, onboard) => {
                self.report.onboard_channels.insert(
                    channel.topic.clone(),
                    OnboardChannelReport {
                        drone: onboard.drone.clone(),
                        kind: onboard.kind,
                        schema_name: schema.schema_name().to_owned(),
                        ..OnboardChannelReport::default()
                    },
                );
                (SchemaMatch::NotPose, Some((schema, onboard)), None)
            }
            Found::Reference(schema) => (SchemaMatch::NotPose, None, Some(schema)),
            Found::Other(found) => (found, None, None),
        };
        let decoder = match found {
            _ if onboard.is_some() || reference.is_some() => None,
            SchemaMatch::Pose(schema) => Some(schema),
            SchemaMatch::NotPose | SchemaMatch::Unknown(_) => {
                let reason = match &found {
                    SchemaMatch::Unknown(reason) => reason.clone(),
                    _ => String::new(),
                };
                if !reason.is_empty() {
                    *self
                        .report
                        .unknown_schemas
                        .entry(schema_name.clone())
                        .or_insert(0) += 1;
                    self.skip(
                        SkipReason::UnknownSchema,
                        &channel.topic,
                        None,
                        offset,
                        format!("channel {} on {}: {reason}", channel.id, channel.topic),
                    );
                }
                self.report
                    .ignored_channels
                    .entry(channel.topic.clone())
                    .or_insert_with(|| IgnoredChannel {
                        schema_name: schema_name.clone(),
                        schema_encoding,
                        message_encoding: channel.message_encoding.clone(),
                        reason,
                        messages: 0,
                    });
                None
            }
        };
        self.channels.insert(
            channel.id,
            ChannelState {
                topic: Arc::from(channel.topic),
                schema_name,
                last_body: None,
                decoder,
                onboard,
                reference,
            },
        );
    }

    /// What a channel carries: its schema's name and encoding, and poses, onboard samples or
    /// neither (with why).
    fn identify(&self, channel: &mcap::records::Channel) -> (String, String, Found) {
        let (schema_name, schema_encoding, schema_data) = match channel.schema_id {
            0 => {
                let why = SchemaMatch::Unknown("no schema".to_owned());
                return (String::new(), String::new(), Found::Other(why));
            }
            id => match self.schemas.get(&id) {
                Some(s) => (s.name.clone(), s.encoding.clone(), s.data.as_slice()),
                None => {
                    let why = SchemaMatch::Unknown(format!("schema id {id} was never declared"));
                    return (String::new(), String::new(), Found::Other(why));
                }
            },
        };
        if self.options.reference_topic.as_deref() == Some(channel.topic.as_str()) {
            let found = match ReferenceSchema::identify(
                &schema_name,
                &schema_encoding,
                &channel.message_encoding,
            ) {
                Ok(schema) => Found::Reference(schema),
                Err(why) => Found::Other(SchemaMatch::Unknown(format!(
                    "the reference channel: {why}"
                ))),
            };
            return (schema_name, schema_encoding, found);
        }
        let mapped = self.options.onboard.get(&channel.topic);
        let onboard = mapped
            .cloned()
            .or_else(|| conventional_channel(&channel.topic));
        if let Some(onboard) = onboard {
            match AttitudeSchema::identify(
                &schema_name,
                &schema_encoding,
                &channel.message_encoding,
            ) {
                Some(Ok(AttitudeSchema::Imu)) if onboard.kind == OnboardKind::Setpoint => {
                    let why = format!(
                        "{schema_name} on the onboard set-point channel of {}: an IMU message \
                         carries an estimate (QuaternionStamped or Vector3Stamped for a set-point)",
                        onboard.drone
                    );
                    return (
                        schema_name,
                        schema_encoding,
                        Found::Other(SchemaMatch::Unknown(why)),
                    );
                }
                Some(Ok(schema)) => {
                    return (
                        schema_name,
                        schema_encoding,
                        Found::Onboard(schema, onboard),
                    );
                }
                Some(Err(why)) => {
                    return (
                        schema_name,
                        schema_encoding,
                        Found::Other(SchemaMatch::Unknown(why)),
                    );
                }
                None if mapped.is_some() => {
                    let why = format!(
                        "{schema_name:?} on the onboard {} channel of {} is not an attitude \
                         schema (QuaternionStamped, Vector3Stamped, Imu)",
                        onboard.kind, onboard.drone
                    );
                    return (
                        schema_name,
                        schema_encoding,
                        Found::Other(SchemaMatch::Unknown(why)),
                    );
                }
                None => {}
            }
        }
        if channel.topic == TF_STATIC_TOPIC {
            return (
                schema_name,
                schema_encoding,
                Found::Other(SchemaMatch::NotPose),
            );
        }
        let found = PoseSchema::identify(
            &schema_name,
            &schema_encoding,
            &channel.message_encoding,
            schema_data,
        );
        (schema_name, schema_encoding, Found::Other(found))
    }

    fn message(&mut self, header: &MessageHeader, data: &[u8], offset: u64) {
        self.report.messages_read += 1;
        let log_time = Nanos(header.log_time);
        self.message_seen(log_time);
        let Some(channel) = self.channels.get(&header.channel_id) else {
            let detail = format!("channel id {} was never declared", header.channel_id);
            self.skip(
                SkipReason::UnknownChannel,
                "",
                Some(log_time),
                offset,
                detail,
            );
            return;
        };
        let topic = channel.topic.clone();
        let decoder = channel.decoder;
        let onboard = channel.onboard.clone();
        let reference = channel.reference;
        let decoded_here = decoder.is_some() || onboard.is_some() || reference.is_some();
        // Looked up before inserting: no allocation per message for a known topic.
        match self.report.topics.get_mut(&*topic) {
            Some(topic_report) => topic_report.messages += 1,
            None => {
                self.report.topics.insert(
                    topic.to_string(),
                    TopicReport {
                        schema_name: channel.schema_name.clone(),
                        messages: 1,
                        ..TopicReport::default()
                    },
                );
            }
        }
        let decompressed;
        let data = match self.options.message_compression {
            Compression::None => data,
            _ if !decoded_here => data,
            compression => match compression.decompress(data, self.options.max_record_bytes) {
                Ok(plain) => {
                    decompressed = plain;
                    &decompressed[..]
                }
                Err(error) => {
                    let schema = channel_schema(decoder, onboard.as_ref(), reference);
                    self.decode_failed(schema, data, &error, &topic, log_time, offset);
                    return;
                }
            },
        };
        if let Some(schema) = reference {
            match schema.decode(data) {
                Ok(sample) => self.admit_reference(&topic, log_time, sample, offset),
                Err(error) => {
                    self.decode_failed(
                        schema.schema_name(),
                        data,
                        &error,
                        &topic,
                        log_time,
                        offset,
                    );
                }
            }
            return;
        }
        if let Some((schema, onboard)) = onboard {
            match schema.decode(data) {
                Ok(sample) => self.admit_onboard(&topic, onboard, log_time, sample, offset),
                Err(error) => {
                    self.decode_failed(
                        schema.schema_name(),
                        data,
                        &error,
                        &topic,
                        log_time,
                        offset,
                    );
                }
            }
            return;
        }
        let Some(decoder) = decoder else {
            if let Some(ignored) = self.report.ignored_channels.get_mut(&*topic) {
                ignored.messages += 1;
            }
            return;
        };
        let channel_id = header.channel_id;
        match decoder.decode(data) {
            Ok(poses) => {
                for pose in &poses {
                    self.admit(channel_id, &topic, log_time, pose.view(), offset);
                }
            }
            Err(error) => {
                self.decode_failed(
                    decoder.schema_name(),
                    data,
                    &error,
                    &topic,
                    log_time,
                    offset,
                );
            }
        }
    }

    /// Counts a message of `schema` that did not decode.
    fn decode_failed(
        &mut self,
        schema: &str,
        data: &[u8],
        error: &dyn std::fmt::Display,
        topic: &str,
        log_time: Nanos,
        offset: u64,
    ) {
        let detail = format!("{schema} of {} bytes: {error}", data.len());
        if let Some(t) = self.report.topics.get_mut(topic) {
            t.decode_errors += 1;
            t.first_decode_error.get_or_insert_with(|| detail.clone());
        }
        self.skip(
            SkipReason::DecodeError,
            topic,
            Some(log_time),
            offset,
            detail,
        );
    }

    /// Validates, converts, names and time-checks one decoded pose, then buffers it.
    fn admit(
        &mut self,
        channel_id: u16,
        topic: &Arc<str>,
        log_time: Nanos,
        pose: PoseRef<'_>,
        offset: u64,
    ) {
        self.report.poses_decoded += 1;
        if let Some(t) = self.report.topics.get_mut(&**topic) {
            t.poses_decoded += 1;
        }
        let skip = |core: &mut Self, reason, detail| {
            core.skip(reason, topic, Some(log_time), offset, detail);
        };

        let p = pose.position_m;
        let q = pose.orientation;
        let finite = p.iter().chain(q.coords.iter()).all(|c| c.is_finite());
        if !finite {
            let detail = format!(
                "position ({}, {}, {}), quaternion (w {}, x {}, y {}, z {})",
                p.x, p.y, p.z, q.w, q.i, q.j, q.k
            );
            return skip(self, SkipReason::NanPose, detail);
        }
        let norm = q.norm();
        if norm == 0.0 || (norm - 1.0).abs() > QUATERNION_NORM_TOLERANCE {
            let detail = format!(
                "|q| = {norm} (w {}, x {}, y {}, z {}); accepted within {QUATERNION_NORM_TOLERANCE} of 1",
                q.w, q.i, q.j, q.k
            );
            return skip(self, SkipReason::NonUnitQuaternion, detail);
        }
        if (norm - 1.0).abs() > NORM_ROUND_OFF {
            self.report.renormalized_quaternions += 1;
        }
        let (position_in_world_m, world_from_body) =
            to_z_up(self.options.up_axis, p, UnitQuaternion::new_normalize(q));

        let time = self.order_time(log_time, pose.stamp);
        let last = self
            .channels
            .get(&channel_id)
            .and_then(|c| c.last_body.as_ref())
            .filter(|last| last.names(&pose));
        let NamedBody {
            body,
            body_id,
            frame_id,
        } = match last {
            Some(last) => last.named.clone(),
            None => {
                let named = match self.name_body(topic, &pose, time) {
                    Ok(named) => named,
                    Err(detail) => return skip(self, SkipReason::TooManyBodies, detail),
                };
                if let Some(channel) = self.channels.get_mut(&channel_id) {
                    channel.last_body = Some(LastBody {
                        name: pose.name.map(str::to_owned),
                        array_index: pose.array_index,
                        named: named.clone(),
                    });
                }
                named
            }
        };

        // The body's own clock.
        let window = self.options.reorder_window_ns;
        let before = std::mem::replace(&mut self.body_clocks[body_id as usize], time.0);
        let backward = time.0.saturating_add(window) < before;
        let forward = time.0 > before.saturating_add(CLOCK_GAP_NS);
        if backward || forward {
            self.report.clock_jump(ClockJump {
                topic: topic.to_string(),
                body: body.to_string(),
                file_offset: Some(offset),
                log_time,
                before: Nanos(before),
                after: time,
            });
        }
        if backward {
            let detail = format!(
                "{body}: time went back from {before} ns to {} ns ({} ns, window {window} ns)",
                time.0,
                before - time.0
            );
            return skip(self, SkipReason::ClockJump, detail);
        }

        let message = PoseMessage {
            topic: topic.clone(),
            body,
            log_time,
            stamp: pose.stamp,
            frame_id,
            pose: MeasuredPose::new(position_in_world_m, world_from_body),
        };
        self.buffer(
            time,
            body_id,
            ReadItem::Pose(message),
            topic,
            log_time,
            offset,
        );
    }

    /// Names the body of `pose` on `topic` (a first pose at `time` starts its clock): its name,
    /// id and the pose's frame id. `Err` (the skip's detail) past [`MAX_BODIES`] bodies.
    fn name_body(
        &mut self,
        topic: &str,
        pose: &PoseRef<'_>,
        time: Nanos,
    ) -> std::result::Result<NamedBody, String> {
        let body = body_name(
            self.options.bodies.as_ref(),
            PoseOrigin {
                topic,
                pose_name: pose.name,
                array_index: pose.array_index,
                frame_id: pose.frame_id,
            },
        );
        let body_id = match self.bodies.get(&body) {
            Some(id) => *id,
            None if self.bodies.len() >= MAX_BODIES => {
                return Err(format!("body {body:?} after {MAX_BODIES} bodies"));
            }
            None => {
                let id = self.bodies.len() as u32; // < MAX_BODIES
                self.body_names.push(Arc::from(body.as_str()));
                self.bodies.insert(body, id);
                self.body_clocks.push(time.0);
                id
            }
        };
        Ok(NamedBody {
            body: self.body_names[body_id as usize].clone(),
            body_id,
            frame_id: Arc::from(pose.frame_id),
        })
    }

    /// Validates one decoded reference sample and buffers it.
    fn admit_reference(
        &mut self,
        topic: &str,
        log_time: Nanos,
        sample: crate::decode::reference::DecodedReference,
        offset: u64,
    ) {
        self.report.reference_decoded += 1;
        let skip = |core: &mut Self, reason, detail| {
            core.skip(reason, topic, Some(log_time), offset, detail);
        };
        let p = sample.position_m;
        if !p.iter().all(|c| c.is_finite()) {
            let detail = format!("reference ({}, {}, {})", p.x, p.y, p.z);
            return skip(self, SkipReason::NanPose, detail);
        }
        let time = self.order_time(log_time, sample.stamp);
        // One stream id past every body's and onboard channel's.
        let stream = (2 * MAX_BODIES) as u32;
        let message = ReferenceMessage {
            topic: topic.to_owned(),
            log_time,
            stamp: sample.stamp,
            position_m: p,
        };
        let item = ReadItem::Reference(message);
        self.buffer(time, stream, item, topic, log_time, offset);
    }

    /// Validates one decoded onboard sample, converts it to Euler angles and buffers it.
    fn admit_onboard(
        &mut self,
        topic: &str,
        channel: OnboardChannel,
        log_time: Nanos,
        sample: crate::decode::attitude::DecodedAttitude,
        offset: u64,
    ) {
        self.report.onboard_decoded += 1;
        if let Some(c) = self.report.onboard_channels.get_mut(topic) {
            c.samples_decoded += 1;
        }
        let skip = |core: &mut Self, reason, detail| {
            core.skip(reason, topic, Some(log_time), offset, detail);
        };
        let rpy_rad = match sample.value {
            AttitudeValue::RollPitchYaw(rpy) if rpy.iter().all(|c| c.is_finite()) => rpy,
            AttitudeValue::RollPitchYaw(rpy) => {
                let detail = format!("onboard roll, pitch, yaw ({}, {}, {})", rpy.x, rpy.y, rpy.z);
                return skip(self, SkipReason::NanPose, detail);
            }
            AttitudeValue::Quaternion(q) => {
                if !q.coords.iter().all(|c| c.is_finite()) {
                    let detail = format!(
                        "onboard quaternion (w {}, x {}, y {}, z {})",
                        q.w, q.i, q.j, q.k
                    );
                    return skip(self, SkipReason::NanPose, detail);
                }
                let norm = q.norm();
                if norm == 0.0 || (norm - 1.0).abs() > QUATERNION_NORM_TOLERANCE {
                    let detail = format!(
                        "onboard |q| = {norm} (w {}, x {}, y {}, z {}); accepted within {QUATERNION_NORM_TOLERANCE} of 1",
                        q.w, q.i, q.j, q.k
                    );
                    return skip(self, SkipReason::NonUnitQuaternion, detail);
                }
                let (roll, pitch, yaw) = UnitQuaternion::new_normalize(q).euler_angles();
                nalgebra::Vector3::new(roll, pitch, yaw)
            }
        };
        let time = self.order_time(log_time, sample.stamp);
        let stream = match self.onboard_streams.get(&channel) {
            Some(id) => *id,
            None if self.onboard_streams.len() >= MAX_BODIES => {
                let detail = format!("onboard channel {topic:?} after {MAX_BODIES} of them");
                return skip(self, SkipReason::TooManyBodies, detail);
            }
            None => {
                // Ids from MAX_BODIES on: never a body's (bodies are numbered below it).
                let id = (MAX_BODIES + self.onboard_streams.len()) as u32;
                self.onboard_streams.insert(channel.clone(), id);
                id
            }
        };
        let message = OnboardMessage {
            topic: topic.to_owned(),
            drone: channel.drone,
            kind: channel.kind,
            log_time,
            stamp: sample.stamp,
            rpy_rad,
        };
        let item = ReadItem::Onboard(message);
        self.buffer(time, stream, item, topic, log_time, offset);
    }

    /// The time a message is ordered by: its header stamp or its log time, as configured (a
    /// missing stamp falls back to the log time, counted).
    fn order_time(&mut self, log_time: Nanos, stamp: Option<Nanos>) -> Nanos {
        match (self.options.time_source, stamp) {
            (TimeSource::LogTime, _) => log_time,
            (TimeSource::HeaderStamp, Some(stamp)) => stamp,
            (TimeSource::HeaderStamp, None) => {
                self.report.stamp_fallbacks += 1;
                log_time
            }
        }
    }

    /// Puts `item` of `stream` at `time` into the reorder buffer, or skips it (counted) when
    /// it comes too late or repeats a time of its stream.
    fn buffer(
        &mut self,
        time: Nanos,
        stream: u32,
        item: ReadItem,
        topic: &str,
        log_time: Nanos,
        offset: u64,
    ) {
        let window = self.options.reorder_window_ns;
        let (reason, detail) = match self.reorder.admit(time.0, stream) {
            Admit::Accepted => {
                self.reorder.push(time.0, stream, item);
                self.report.max_buffered_poses =
                    self.report.max_buffered_poses.max(self.reorder.len());
                return;
            }
            Admit::Late { floor } => (
                SkipReason::OutOfOrder,
                format!(
                    "{} at {} ns arrived after messages up to {floor} ns were placed (window {window} ns)",
                    item.source(),
                    time.0
                ),
            ),
            Admit::Duplicate => (
                SkipReason::DuplicateTimestamp,
                format!("{} already has a message at {} ns", item.source(), time.0),
            ),
        };
        self.skip(reason, topic, Some(log_time), offset, detail);
    }
}

/// The schema name of a decoded channel's messages.
fn channel_schema(
    decoder: Option<PoseSchema>,
    onboard: Option<&(AttitudeSchema, OnboardChannel)>,
    reference: Option<ReferenceSchema>,
) -> &'static str {
    match (decoder, onboard, reference) {
        (Some(schema), _, _) => schema.schema_name(),
        (_, Some((schema, _)), _) => schema.schema_name(),
        (_, _, Some(schema)) => schema.schema_name(),
        _ => "",
    }
}

/// Checks the length-prefixed strings of schema, channel and chunk records against the
/// record's size before `mcap` parses them (its parser reserves whatever a length claims).
pub(crate) fn check_record_strings(opcode: u8, body: &[u8]) -> std::result::Result<(), String> {
    let (start, strings) = match opcode {
        op::SCHEMA => (2, 2),  // id: u16; name, encoding
        op::CHANNEL => (4, 2), // id, schema_id: u16; topic, message_encoding
        op::CHUNK => (28, 1),  // start, end, uncompressed size: u64; crc: u32; compression
        _ => return Ok(()),
    };
    let mut pos = start;
    let field = |pos: usize| -> std::result::Result<usize, String> {
        let len_bytes = body.get(pos..pos + 4).ok_or_else(|| {
            format!(
                "record of {} bytes ends before byte {}",
                body.len(),
                pos + 4
            )
        })?;
        let len = u32::from_le_bytes([len_bytes[0], len_bytes[1], len_bytes[2], len_bytes[3]]);
        let end = (pos + 4).saturating_add(usize::try_from(len).unwrap_or(usize::MAX));
        if end > body.len() {
            return Err(format!(
                "length {len} at byte {pos} runs past the record's {} bytes",
                body.len()
            ));
        }
        Ok(end)
    };
    for _ in 0..strings {
        pos = field(pos)?;
    }
    if opcode == op::CHANNEL {
        // Metadata: a byte length, then key and value strings filling it exactly.
        let map_end = field(pos)?;
        pos += 4;
        while pos < map_end {
            pos = field(pos)?;
            pos = field(pos)?;
        }
        if pos != map_end {
            return Err(format!(
                "channel metadata strings end at byte {pos}, the map at {map_end}"
            ));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::recording::{RecordingOptions, RecordingWriter};

    #[test]
    fn the_reference_topic_is_read_as_reference_samples_in_either_schema() -> Result<()> {
        let mut writer = RecordingWriter::new(
            std::io::Cursor::new(Vec::new()),
            RecordingOptions::default(),
        )?;
        writer.add_drone("uav1")?;
        writer.add_drone("formation")?; // a PoseStamped reference on /formation/pose
        writer.add_reference_channel("/formation/reference")?;
        let level = UnitQuaternion::identity();
        for i in 0..4u64 {
            let t = Nanos(1_000_000_000 + i * 10_000_000);
            let x = i as f64 * 0.1;
            writer.write_pose("uav1", t, t, "world", Point3::new(x, 0.0, 1.0), level)?;
            writer.write_pose("formation", t, t, "world", Point3::new(x, 2.0, 0.0), level)?;
            writer.write_reference(t, t, Point3::new(x, 3.0, 1.0))?;
        }
        let bytes = writer.finish()?.into_inner();
        for (topic, y) in [("/formation/reference", 3.0), ("/formation/pose", 2.0)] {
            let options = ReaderOptions {
                reference_topic: Some(topic.to_owned()),
                ..ReaderOptions::default()
            };
            let mut reader = PoseReader::new(bytes.as_slice(), options);
            let (mut poses, mut references) = (Vec::new(), Vec::new());
            while let Some(item) = reader.next_item()? {
                match item {
                    ReadItem::Pose(p) => poses.push(p.body),
                    ReadItem::Reference(r) => references.push(r.position_m),
                    ReadItem::Onboard(_) => {}
                }
            }
            assert_eq!(references.len(), 4, "{topic}");
            assert!(
                references.iter().all(|p| (p.y - y).abs() < 1e-12),
                "{topic}"
            );
            assert_eq!(reader.report().reference_emitted, 4);
            // The reference is not a body; the other channel stays what it was.
            let expected_poses = if topic == "/formation/pose" { 4 } else { 8 };
            assert_eq!(poses.len(), expected_poses, "{topic}: {poses:?}");
            assert!(poses.iter().all(|b| &**b != "formation") || topic != "/formation/pose");
        }
        Ok(())
    }

    #[test]
    fn record_string_checks_catch_lying_lengths() {
        // A channel: id 1, schema 1, topic "/a", encoding "cdr", empty metadata.
        let mut channel = vec![1, 0, 1, 0];
        channel.extend_from_slice(&2u32.to_le_bytes());
        channel.extend_from_slice(b"/a");
        channel.extend_from_slice(&3u32.to_le_bytes());
        channel.extend_from_slice(b"cdr");
        channel.extend_from_slice(&0u32.to_le_bytes());
        assert_eq!(check_record_strings(op::CHANNEL, &channel), Ok(()));

        let mut huge_topic = channel.clone();
        huge_topic[4..8].copy_from_slice(&u32::MAX.to_le_bytes());
        assert!(check_record_strings(op::CHANNEL, &huge_topic).is_err());

        let mut bad_map = channel.clone();
        let n = bad_map.len();
        bad_map[n - 4..].copy_from_slice(&8u32.to_le_bytes());
        bad_map.extend_from_slice(&[1, 0, 0, 0, b'k', 9, 0, 0]);
        assert!(check_record_strings(op::CHANNEL, &bad_map).is_err());

        assert!(check_record_strings(op::SCHEMA, &[1, 0, 5, 0]).is_err());
        assert_eq!(check_record_strings(op::MESSAGE, &[]), Ok(()));
    }
}
