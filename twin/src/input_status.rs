//! How much of a recording a replay read: `complete` or `partial`, and what was not read (file
//! ranges with offset, length and why, and the log-time ranges they may have held). In the
//! JSON report as `input_read`, on the terminal after the table, and behind
//! `--fail-on-partial`.

use quadtwin_ingest::{IngestReport, SummaryUse};
use serde::Serialize;

/// Whether the replay covered everything the file holds.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum InputStatus {
    /// Every byte of the file was read (skipped messages, e.g. NaN poses, aside: those are in
    /// `input_skips`).
    #[default]
    Complete,
    /// Messages were lost: fewer were read than the file's statistics count, or (without
    /// statistics) a damaged range that may have held messages was not read, or the file is
    /// cut.
    Partial,
}

/// A range of the file that was not read.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct UnreadReport {
    /// File offset (the chunk's, for a range inside a chunk).
    pub file_offset: u64,
    /// Bytes (of the decompressed chunk, when `chunk_byte` is set).
    pub length: u64,
    /// Where the range starts in the decompressed chunk.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub chunk_byte: Option<u64>,
    /// Why.
    pub reason: String,
    /// The log times that may be missing: from the last message before the range to the
    /// first after it, s from the recording's start (`null`: open-ended).
    pub missing_from_s: Option<f64>,
    /// See `missing_from_s`.
    pub missing_to_s: Option<f64>,
}

/// What `input_read` in the report says.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct InputRead {
    /// `complete` or `partial`.
    pub status: InputStatus,
    /// Frames replayed.
    pub frames: u64,
    /// Messages read (all channels).
    pub messages_read: u64,
    /// Messages the file's statistics say it holds (`null` without a summary).
    pub messages_in_file: Option<u64>,
    /// Ranges not read (the first 100), in file order.
    pub unread: Vec<UnreadReport>,
    /// Bytes not read.
    pub unread_bytes: u64,
    /// Set when the file has no footer: it was never finalized (e.g. its recorder was killed).
    pub unfinalized: bool,
    /// `used`, or why the summary section (chunk index, statistics) could not help.
    pub summary: String,
}

impl InputRead {
    /// From the reader's report, after a replay of `frames` frames.
    pub fn new(report: &IngestReport, frames: u64) -> Self {
        let start = report.recording_start.map(|s| s.0);
        let seconds = |t: Option<quadtwin_ingest::Nanos>| {
            t.map(|t| match start {
                Some(start) => (i128::from(t.0) - i128::from(start)) as f64 * 1e-9,
                None => t.0 as f64 * 1e-9,
            })
        };
        let unread = report
            .unread
            .iter()
            .map(|r| UnreadReport {
                file_offset: r.file_offset,
                length: r.length,
                chunk_byte: r.chunk_byte,
                reason: r.reason.clone(),
                missing_from_s: seconds(r.last_log_time_before),
                missing_to_s: seconds(r.first_log_time_after),
            })
            .collect();
        // With the file's statistics, partial means messages were lost (a damaged chunk that
        // held none, e.g. the schema chunk when the summary has them, loses nothing); without
        // them, any range that may have held messages.
        let partial = match report.messages_in_file {
            Some(n) => report.messages_read < n,
            None => report.is_partial(),
        };
        Self {
            status: if partial {
                InputStatus::Partial
            } else {
                InputStatus::Complete
            },
            frames,
            messages_read: report.messages_read,
            messages_in_file: report.messages_in_file,
            unread,
            unread_bytes: report.unread_bytes,
            unfinalized: report.unfinalized,
            summary: match &report.summary {
                SummaryUse::Used => "used".to_owned(),
                SummaryUse::NotLooked => "not looked for".to_owned(),
                SummaryUse::Missing(why) => format!("missing: {why}"),
            },
        }
    }

    /// Whether part of the file was not read.
    pub fn is_partial(&self) -> bool {
        self.status == InputStatus::Partial
    }

    /// Lines for the terminal: nothing for a complete, finalized file.
    pub fn terminal_lines(&self) -> String {
        let mut out = String::new();
        if self.unfinalized {
            out.push_str(
                "warning: the recording was never finalized (no footer: its recorder stopped before closing it); replayed what it holds\n",
            );
        }
        if !self.is_partial() {
            return out;
        }
        let of = self
            .messages_in_file
            .map_or(String::new(), |n| format!(" of {n}"));
        out.push_str(&format!(
            "input partial: {} messages read{of}, {} range(s) not read ({} bytes); {} frames replayed\n",
            self.messages_read,
            self.unread.len(),
            self.unread_bytes,
            self.frames
        ));
        let time = |t: Option<f64>| t.map_or("?".to_owned(), |t| format!("{t:.3} s"));
        for r in &self.unread {
            let at = r
                .chunk_byte
                .map_or(String::new(), |b| format!(" (chunk byte {b})"));
            out.push_str(&format!(
                "  not read: {} bytes at byte {}{at}, log time {} to {}: {}\n",
                r.length,
                r.file_offset,
                time(r.missing_from_s),
                time(r.missing_to_s),
                r.reason
            ));
        }
        out
    }
}
