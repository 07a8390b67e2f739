//! The reader's record level: top-level records and input events into the core, chunks opened
//! and walked, every range not read recorded with where and why, and the summary section's
//! schemas, channels and start time taken in.

use mcap::records::{Record, op};

use super::Core;
use super::channels::SchemaInfo;
use crate::error::IngestError;
use crate::mcap_chunk::{ChunkStep, open_chunk};
use crate::mcap_framing::{InputEvent, RECORD_PREFIX_LEN};
use crate::mcap_summary::{FileSummary, SummaryRead};
use crate::report::{SkipReason, Stop, SummaryUse, UnreadRange};
use crate::time::Nanos;

/// What the reader does after an input event.
pub(super) enum Flow {
    /// Read on.
    Continue,
    /// The input is done (the buffered poses still come out).
    End,
    /// Nothing could be read at all: the reader's error.
    Fail(IngestError),
}

impl Core {
    /// Takes in the summary read before the data section: its schemas and channels declare
    /// every id first (so a damaged copy in the data section does not matter), its statistics
    /// give the recording's start; the chunk index is returned for the framing.
    pub(super) fn take_summary(&mut self, summary: SummaryRead) -> Option<FileSummary> {
        match summary {
            SummaryRead::Missing { unfinalized, why } => {
                self.report.unfinalized = unfinalized;
                self.report.summary = SummaryUse::Missing(why);
                None
            }
            SummaryRead::Found(summary) => {
                self.report.summary = SummaryUse::Used;
                if let Some(stats) = summary.statistics {
                    self.report.recording_start = Some(Nanos(stats.message_start_time));
                    self.report.messages_in_file = Some(stats.message_count);
                }
                let records = summary
                    .schema_records
                    .iter()
                    .map(|r| (op::SCHEMA, r))
                    .chain(summary.channel_records.iter().map(|r| (op::CHANNEL, r)));
                for (opcode, (offset, body)) in records {
                    match self.record(opcode, body, *offset) {
                        Ok(()) => self.report.declarations_from_summary += 1,
                        Err(detail) => {
                            self.skip(SkipReason::CorruptRecord, "", None, *offset, detail);
                        }
                    }
                }
                Some(summary)
            }
        }
    }

    /// Handles one event of the framing; `record` holds the body of a record event.
    pub(super) fn input_event(&mut self, event: InputEvent, record: &[u8]) -> Flow {
        match event {
            InputEvent::Record {
                opcode,
                offset,
                repaired,
            } => {
                if repaired.is_some() {
                    self.report.repaired_by_index += 1;
                }
                self.top_record(opcode, record, offset);
                Flow::Continue
            }
            InputEvent::Unread {
                offset,
                length,
                reason,
                index_only,
            } => {
                let detail = format!("{length} bytes: {reason}");
                self.skip(SkipReason::DamagedBytes, "", None, offset, detail);
                self.unread(offset, length, None, reason, index_only);
                Flow::Continue
            }
            InputEvent::End => Flow::End,
            InputEvent::Truncated { offset } => {
                self.report.truncated_at_offset = Some(offset);
                self.report.unfinalized = true;
                let length = self.report.bytes_read.saturating_sub(offset);
                if length > 0 {
                    let reason = "the file ends inside this record".to_owned();
                    self.unread(offset, length, None, reason, false);
                }
                self.nothing_read(offset, "the file is truncated")
            }
            InputEvent::NotMcap { reason } => self.nothing_read(0, &reason),
            InputEvent::Failed { offset, error } => {
                let error = error.to_string();
                self.report.stopped = Some(Stop {
                    file_offset: offset,
                    error: error.clone(),
                });
                self.nothing_read(offset, &error)
            }
        }
    }

    /// The end of the input: an error if not a single message was read.
    fn nothing_read(&self, offset: u64, reason: &str) -> Flow {
        if self.report.messages_read == 0 {
            return Flow::Fail(IngestError::NothingReadable {
                offset,
                reason: reason.to_owned(),
            });
        }
        Flow::End
    }

    /// Records a range not read.
    fn unread(
        &mut self,
        file_offset: u64,
        length: u64,
        chunk_byte: Option<u64>,
        reason: String,
        index_only: bool,
    ) {
        self.open_unread = true;
        self.report.unread_range(UnreadRange {
            file_offset,
            length,
            chunk_byte,
            reason,
            last_log_time_before: self.last_log_time,
            first_log_time_after: None,
            index_only,
        });
    }

    /// A message at `log_time` was read: it closes the unread ranges before it.
    pub(super) fn message_seen(&mut self, log_time: Nanos) {
        self.last_log_time = Some(log_time);
        if self.open_unread {
            self.open_unread = false;
            self.report.message_after_unread(log_time);
        }
    }

    fn top_record(&mut self, opcode: u8, body: &[u8], offset: u64) {
        match opcode {
            op::CHUNK => self.open_chunk(body, offset),
            op::SCHEMA | op::CHANNEL | op::MESSAGE => {
                if let Err(detail) = self.record(opcode, body, offset) {
                    self.skip(SkipReason::CorruptRecord, "", None, offset, detail);
                }
            }
            // Header, footer, indexes, statistics, metadata, attachments: nothing for poses.
            _ => {}
        }
    }

    fn open_chunk(&mut self, body: &[u8], offset: u64) {
        let record_len = RECORD_PREFIX_LEN + body.len() as u64;
        match open_chunk(body, offset, self.options.max_record_bytes) {
            Ok((chunk, lost)) => {
                if let Some(lost) = lost {
                    let reason = format!(
                        "chunk records from byte {} of {} did not decompress: {}",
                        lost.from, lost.declared, lost.error
                    );
                    self.skip(SkipReason::CorruptChunk, "", None, offset, reason.clone());
                    let length = lost.declared - lost.from;
                    self.lost_tail = Some((offset, length, lost.from, reason));
                }
                if !chunk.data.is_empty() {
                    self.chunk = Some(chunk);
                } else {
                    self.close_chunk();
                }
            }
            Err(error) => {
                let reason = error.to_string();
                self.skip(SkipReason::CorruptChunk, "", None, offset, reason.clone());
                self.unread(offset, record_len, None, reason, false);
            }
        }
    }

    /// Handles the open chunk's next record; damaged records are skipped up to the next
    /// plausible one.
    pub(super) fn next_in_chunk(&mut self) {
        let Some(mut chunk) = self.chunk.take() else {
            return;
        };
        let channels = &self.channels;
        let step = chunk.next_record(|id| channels.contains_key(&id));
        let step = match step {
            ChunkStep::Record { opcode, body } => {
                let body_start = body.start;
                match self.record(opcode, &chunk.data[body], chunk.offset) {
                    Ok(()) => None,
                    Err(detail) => {
                        chunk.pos = body_start - RECORD_PREFIX_LEN as usize;
                        let channels = &self.channels;
                        Some(chunk.resync(detail, &|id| channels.contains_key(&id)))
                    }
                }
            }
            step => Some(step),
        };
        match step {
            Some(ChunkStep::Unread { from, to, reason }) => {
                let detail = format!("{} bytes at chunk byte {from}: {reason}", to - from);
                self.skip(SkipReason::CorruptChunk, "", None, chunk.offset, detail);
                let length = (to - from) as u64;
                self.unread(chunk.offset, length, Some(from as u64), reason, false);
            }
            Some(ChunkStep::End) => {
                self.close_chunk();
                return;
            }
            _ => {}
        }
        if chunk.pos < chunk.data.len() {
            self.chunk = Some(chunk);
        } else {
            self.close_chunk();
        }
    }

    /// The open chunk is done: its lost tail, if any, is recorded after its records.
    fn close_chunk(&mut self) {
        if let Some((offset, length, from, reason)) = self.lost_tail.take() {
            self.unread(offset, length, Some(from), reason, false);
        }
    }
}

impl Core {
    /// Handles a schema, channel or message record; `Err` if it does not parse.
    pub(super) fn record(
        &mut self,
        opcode: u8,
        body: &[u8],
        offset: u64,
    ) -> std::result::Result<(), String> {
        crate::mcap_framing::check_record_strings(opcode, body)?;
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
}
