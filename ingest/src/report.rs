//! What a [`crate::PoseReader`] read, emitted, skipped and why.

use std::collections::BTreeMap;
use std::fmt;

use crate::time::Nanos;

/// How many [`Skip`]s and [`ClockJump`]s a report keeps in full; the totals count all.
pub const MAX_KEPT: usize = 100;

/// Why a message, pose or chunk was not emitted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
#[non_exhaustive]
pub enum SkipReason {
    /// A channel whose schema this reader does not decode (counted once per channel).
    UnknownSchema,
    /// A message on a channel id that no channel record declared (e.g. lost in a bad chunk).
    UnknownChannel,
    /// A message on a pose channel that did not decode.
    DecodeError,
    /// A pose (or onboard attitude) with a NaN or infinite position or orientation component.
    NanPose,
    /// A quaternion (of a pose or an onboard attitude) of zero norm, or whose norm is more
    /// than 1e-3 away from 1.
    NonUnitQuaternion,
    /// A second pose of the same body at the same time: the later one is skipped.
    DuplicateTimestamp,
    /// A pose more than the reorder window older than the newest pose seen.
    OutOfOrder,
    /// The first pose after its body's clock went back by more than the reorder window.
    ClockJump,
    /// A chunk that failed its CRC, did not decompress or held malformed records; its
    /// remaining records are skipped and reading goes on with the next record.
    CorruptChunk,
    /// A top-level record whose contents did not parse (its framing was intact).
    CorruptRecord,
    /// A pose of a new body after [`crate::pose_reader::MAX_BODIES`] bodies.
    TooManyBodies,
    /// Damaged bytes (a record whose framing is a lie, or garbage between records) that were
    /// skipped to resynchronise; the range is in [`IngestReport::unread`].
    DamagedBytes,
}

impl fmt::Display for SkipReason {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let name = match self {
            Self::UnknownSchema => "unknown schema",
            Self::UnknownChannel => "unknown channel",
            Self::DecodeError => "decode error",
            Self::NanPose => "NaN pose",
            Self::NonUnitQuaternion => "non-unit quaternion",
            Self::DuplicateTimestamp => "duplicate timestamp",
            Self::OutOfOrder => "out of order beyond the reorder window",
            Self::ClockJump => "clock jump backwards",
            Self::CorruptChunk => "corrupt chunk",
            Self::CorruptRecord => "corrupt record",
            Self::TooManyBodies => "too many bodies",
            Self::DamagedBytes => "damaged bytes skipped",
        };
        f.write_str(name)
    }
}

/// One skipped message, pose or chunk.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Skip {
    /// Why.
    pub reason: SkipReason,
    /// The channel's topic (empty for a chunk or record).
    pub topic: String,
    /// The message's log time, when there is a message.
    pub log_time: Option<Nanos>,
    /// File offset of the record: the message record, or for a message inside a chunk the
    /// chunk record (a chunk's messages have no offset of their own in the file).
    pub file_offset: Option<u64>,
    /// What exactly, with the numbers.
    pub detail: String,
}

/// A discontinuity of one body's clock (the reader's chosen time source).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ClockJump {
    /// The topic of the pose after the jump.
    pub topic: String,
    /// The body whose time jumped.
    pub body: String,
    /// File offset of the message after the jump (its chunk's, inside a chunk).
    pub file_offset: Option<u64>,
    /// Log time of the message after the jump.
    pub log_time: Nanos,
    /// The body's time before the jump.
    pub before: Nanos,
    /// The time after the jump.
    pub after: Nanos,
}

impl ClockJump {
    /// Whether time went back.
    pub fn is_backward(&self) -> bool {
        self.after < self.before
    }

    /// Size of the jump, in nanoseconds (either direction).
    pub fn size_ns(&self) -> u64 {
        self.after.0.abs_diff(self.before.0)
    }
}

/// Counts for one topic.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct TopicReport {
    /// Schema name of the channel (empty without a schema).
    pub schema_name: String,
    /// Message records read.
    pub messages: u64,
    /// Poses decoded from them.
    pub poses_decoded: u64,
    /// Poses emitted.
    pub poses_emitted: u64,
    /// Messages or poses skipped.
    pub skipped: u64,
    /// Messages that did not decode.
    pub decode_errors: u64,
    /// The first decode error, in full.
    pub first_decode_error: Option<String>,
}

/// A channel whose messages are not poses: ignored, listed here.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct IgnoredChannel {
    /// Schema name (empty without a schema).
    pub schema_name: String,
    /// Schema encoding.
    pub schema_encoding: String,
    /// Message encoding.
    pub message_encoding: String,
    /// Why it is not decoded (empty for a known non-pose schema such as `quadtwin.GroundTruth`).
    pub reason: String,
    /// Messages seen on it.
    pub messages: u64,
}

/// An onboard attitude channel ([`crate::onboard`]) and what came out of it.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct OnboardChannelReport {
    /// The drone it belongs to.
    pub drone: String,
    /// Estimate or set-point.
    pub kind: crate::onboard::OnboardKind,
    /// Schema name.
    pub schema_name: String,
    /// Samples decoded.
    pub samples_decoded: u64,
    /// Samples emitted (by `next_item`).
    pub samples_emitted: u64,
}

/// Why reading stopped before the end of the file, other than truncation.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Stop {
    /// File offset of the record where reading stopped.
    pub file_offset: u64,
    /// The error, as text.
    pub error: String,
}

/// A range of the file that was not read (damaged, or cut off).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct UnreadRange {
    /// File offset where the range starts (for bytes inside a chunk, the chunk record's).
    pub file_offset: u64,
    /// Bytes not read: of the file, or for a range inside a chunk, of its decompressed records.
    pub length: u64,
    /// For a range inside a chunk: where it starts in the decompressed records.
    pub chunk_byte: Option<u64>,
    /// Why, with the numbers.
    pub reason: String,
    /// The log time of the last message read before the range, if any.
    pub last_log_time_before: Option<Nanos>,
    /// The log time of the first message read after it, if any.
    pub first_log_time_after: Option<Nanos>,
    /// The chunk index shows the range holds message index records only (no messages lost).
    pub index_only: bool,
}

impl UnreadRange {
    /// The messages' log-time range that may be missing: from the last message before to the
    /// first after (open-ended at either end when there is none).
    pub fn missing_log_times(&self) -> (Option<Nanos>, Option<Nanos>) {
        (self.last_log_time_before, self.first_log_time_after)
    }
}

/// Whether the file's summary section was there to help the reader.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub enum SummaryUse {
    /// Not looked for (a stream read without it).
    #[default]
    NotLooked,
    /// Read: chunk index, statistics, schemas and channels available.
    Used,
    /// Looked for and not usable; why.
    Missing(String),
}

/// What a [`crate::PoseReader`] has read so far (complete once it returned `None`).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct IngestReport {
    /// Bytes taken from the input.
    pub bytes_read: u64,
    /// MCAP message records read (all channels).
    pub messages_read: u64,
    /// Poses decoded from pose channels.
    pub poses_decoded: u64,
    /// Poses emitted by `next_pose`.
    pub poses_emitted: u64,
    /// Per topic, every channel that carried a message.
    pub topics: BTreeMap<String, TopicReport>,
    /// Poses emitted per body (drone) name.
    pub bodies: BTreeMap<String, u64>,
    /// Onboard attitude samples decoded.
    pub onboard_decoded: u64,
    /// Onboard attitude samples emitted (as [`crate::ReadItem::Onboard`]).
    pub onboard_emitted: u64,
    /// Samples of the recorded reference decoded.
    pub reference_decoded: u64,
    /// Samples of the recorded reference emitted (as [`crate::ReadItem::Reference`]).
    pub reference_emitted: u64,
    /// The onboard attitude channels, by topic.
    pub onboard_channels: BTreeMap<String, OnboardChannelReport>,
    /// Channels that are not decoded as poses (nor onboard samples), by topic.
    pub ignored_channels: BTreeMap<String, IgnoredChannel>,
    /// Unknown schemas by name, with how many channels use each.
    pub unknown_schemas: BTreeMap<String, u64>,
    /// Skips by reason (all of them).
    pub skip_counts: BTreeMap<SkipReason, u64>,
    /// The first [`MAX_KEPT`] skips in full.
    pub skipped: Vec<Skip>,
    /// Quaternions within 1e-3 of unit norm (but more than 1e-9 away) that were normalised.
    pub renormalized_quaternions: u64,
    /// Poses without a usable stamp that fell back to log time (with `TimeSource::HeaderStamp`).
    pub stamp_fallbacks: u64,
    /// All clock jumps.
    pub clock_jump_count: u64,
    /// The first [`MAX_KEPT`] clock jumps in full.
    pub clock_jumps: Vec<ClockJump>,
    /// Where a truncated file ends: the offset of the record that was cut off (the poses before
    /// it were returned).
    pub truncated_at_offset: Option<u64>,
    /// Why reading stopped early, if it did for another reason than truncation.
    pub stopped: Option<Stop>,
    /// Most poses held in the reorder buffer at once.
    pub max_buffered_poses: usize,
    /// The first [`MAX_KEPT`] ranges of the file that were not read, in file order.
    pub unread: Vec<UnreadRange>,
    /// All unread ranges.
    pub unread_count: u64,
    /// Unread ranges that may have held messages (not only index records).
    pub lossy_unread: u64,
    /// Bytes in them (file bytes, or decompressed bytes for ranges inside chunks).
    pub unread_bytes: u64,
    /// Records whose length prefix disagreed with the chunk index and were read by the index.
    pub repaired_by_index: u64,
    /// Whether the summary section was used.
    pub summary: SummaryUse,
    /// Set when the file has no footer: it was never finalized (a recorder killed mid-write).
    pub unfinalized: bool,
    /// Schema and channel records taken from the summary section (the data section's copy of
    /// an id, if any, was not used).
    pub declarations_from_summary: u64,
    /// The recording's own start (the summary's statistics: the earliest message log time).
    pub recording_start: Option<Nanos>,
    /// Messages the statistics say the file holds.
    pub messages_in_file: Option<u64>,
}

impl IngestReport {
    /// Skips counted for `reason`.
    pub fn skips(&self, reason: SkipReason) -> u64 {
        self.skip_counts.get(&reason).copied().unwrap_or(0)
    }

    /// Whether the whole file was read without damage to its structure (skipped messages or
    /// poses aside).
    pub fn is_complete(&self) -> bool {
        self.truncated_at_offset.is_none() && self.stopped.is_none()
    }

    /// Whether messages may have been lost: a damaged range that may hold messages, a cut, or
    /// a stop.
    pub fn is_partial(&self) -> bool {
        self.truncated_at_offset.is_some() || self.stopped.is_some() || self.lossy_unread > 0
    }

    pub(crate) fn unread_range(&mut self, range: UnreadRange) {
        self.unread_count += 1;
        if !range.index_only {
            self.lossy_unread += 1;
        }
        self.unread_bytes = self.unread_bytes.saturating_add(range.length);
        if self.unread.len() < MAX_KEPT {
            self.unread.push(range);
        }
    }

    /// Fills in the first log time after the unread ranges still open.
    pub(crate) fn message_after_unread(&mut self, log_time: Nanos) {
        for range in self.unread.iter_mut().rev() {
            if range.first_log_time_after.is_some() {
                break;
            }
            range.first_log_time_after = Some(log_time);
        }
    }

    pub(crate) fn skip(&mut self, skip: Skip) {
        *self.skip_counts.entry(skip.reason).or_insert(0) += 1;
        if let Some(topic) = self.topics.get_mut(&skip.topic) {
            topic.skipped += 1;
        }
        if self.skipped.len() < MAX_KEPT {
            self.skipped.push(skip);
        }
    }

    pub(crate) fn clock_jump(&mut self, jump: ClockJump) {
        self.clock_jump_count += 1;
        if self.clock_jumps.len() < MAX_KEPT {
            self.clock_jumps.push(jump);
        }
    }
}

impl fmt::Display for IngestReport {
    /// A short human summary: counts, then each skip reason with its total.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "{} messages read, {} poses decoded, {} emitted for {} bodies",
            self.messages_read,
            self.poses_decoded,
            self.poses_emitted,
            self.bodies.len()
        )?;
        for (reason, count) in &self.skip_counts {
            writeln!(f, "  skipped ({reason}): {count}")?;
        }
        if self.renormalized_quaternions > 0 {
            writeln!(
                f,
                "  renormalized quaternions: {}",
                self.renormalized_quaternions
            )?;
        }
        if self.stamp_fallbacks > 0 {
            writeln!(
                f,
                "  header stamps missing, log time used: {}",
                self.stamp_fallbacks
            )?;
        }
        if self.clock_jump_count > 0 {
            writeln!(f, "  clock jumps: {}", self.clock_jump_count)?;
        }
        for (topic, channel) in &self.onboard_channels {
            writeln!(
                f,
                "  onboard {} of {} on {topic} ({}): {} samples",
                channel.kind, channel.drone, channel.schema_name, channel.samples_emitted
            )?;
        }
        for (topic, channel) in &self.ignored_channels {
            writeln!(
                f,
                "  ignored {topic} ({}): {} messages",
                channel.schema_name, channel.messages
            )?;
        }
        if let Some(offset) = self.truncated_at_offset {
            writeln!(f, "  file truncated at byte {offset}")?;
        }
        if let Some(stop) = &self.stopped {
            writeln!(f, "  stopped at byte {}: {}", stop.file_offset, stop.error)?;
        }
        for range in &self.unread {
            let at = range
                .chunk_byte
                .map_or(String::new(), |b| format!(" (chunk byte {b})"));
            writeln!(
                f,
                "  not read: {} bytes at byte {}{at}: {}",
                range.length, range.file_offset, range.reason
            )?;
        }
        if self.unfinalized {
            writeln!(f, "  the file was never finalized (no footer)")?;
        }
        Ok(())
    }
}
