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

use nalgebra::Point3;
use quadtwin_model::MeasuredPose;

use crate::bag::Compression;
use crate::error::{IngestError, Result};
use crate::frame_convention::UpAxis;
use crate::mcap_chunk::OpenChunk;
use crate::mcap_framing::RecordInput;
use crate::mcap_summary::SummaryRead;
use crate::onboard::{OnboardChannel, OnboardMessage};
use crate::reorder::Reorder;
use crate::report::{IngestReport, Skip, SkipReason};
use crate::time::Nanos;

mod admission;
mod channels;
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

// ---- Core: the reader's state; records (`records`), channels (`channels`) and messages
// (`admission`) into poses ----

use channels::{ChannelState, SchemaInfo};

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
}

#[cfg(test)]
mod tests {
    use nalgebra::UnitQuaternion;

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
}
