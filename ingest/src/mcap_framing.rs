//! MCAP top-level framing over any [`Read`]: bytes to whole records, with damage survived.
//!
//! Each record's opcode and length are checked before its body is read: an opcode MCAP does
//! not define, a length over the reader's limit, or one that runs into the next chunk the
//! summary's index knows of, is damage. The bytes from the damaged record to the next place
//! reading can resume are reported ([`InputEvent::Unread`], with offset, length and why) and
//! reading goes on there:
//! - with a chunk index ([`FileSummary`]), at the next indexed chunk (a chunk whose own length
//!   prefix is damaged is read with the index's length);
//! - without one, at the next byte where a plausible chunk record starts (its header fields
//!   consistent with its length, its compression one MCAP names), a plausible message record
//!   (its times within an hour of the last message read, the record after it well framed), or
//!   the footer.
//!
//! The reader never seeks: resynchronising skips forward, so a pipe works as well as a file.

use std::io::Read;

use mcap::records::op;

use crate::error::IngestError;
use crate::mcap_summary::{FileSummary, MCAP_MAGIC, u64_at};

/// Most bytes asked of the input in one `read`.
pub const READ_SIZE: usize = 64 * 1024;
/// Opcode and length prefix of every record.
pub(crate) const RECORD_PREFIX_LEN: u64 = 9;
/// The shortest message record body: channel id, sequence, log time, publish time.
const MESSAGE_HEADER_LEN: u64 = 2 + 4 + 8 + 8;
/// A message record found by scanning must be at most this long and within this much of the
/// last message's log time.
const SCAN_MESSAGE_MAX_LEN: u64 = 1 << 20;
const SCAN_MESSAGE_WINDOW_NS: u64 = 3_600_000_000_000;

/// What [`RecordInput::next_event`] found.
pub(crate) enum InputEvent {
    /// A whole record, its body in [`RecordInput::record`]. `repaired`: its prefix disagreed
    /// with the chunk index, which was followed (the text says how).
    Record {
        opcode: u8,
        offset: u64,
        repaired: Option<String>,
    },
    /// Bytes `offset..offset + length` were not read; reading goes on after them.
    /// `index_only`: the chunk index shows they lie in a chunk's message index records, which
    /// hold no messages.
    Unread {
        offset: u64,
        length: u64,
        reason: String,
        index_only: bool,
    },
    /// The data ended, and the file was finalized (it has its footer).
    End,
    /// The file ends inside the record at `offset` (nothing after it).
    Truncated { offset: u64 },
    /// The input does not start with the MCAP magic.
    NotMcap { reason: String },
    /// Reading cannot go on: an I/O error.
    Failed { offset: u64, error: IngestError },
}

/// Top-level records out of a byte stream; see the [module docs](self).
pub(crate) struct RecordInput<R> {
    reader: R,
    /// Bytes read and not consumed are `buf[start..]`; `buf[start]` is at file offset `offset`.
    buf: Vec<u8>,
    start: usize,
    offset: u64,
    eof: bool,
    /// Bytes taken from the input.
    pub bytes_fed: u64,
    max_record: u64,
    summary: Option<FileSummary>,
    /// Index into the summary's chunks of the first chunk at or after `offset`.
    next_chunk: usize,
    magic_checked: bool,
    /// A footer record was read: the closing magic comes next.
    after_footer: bool,
    last_log_time: Option<u64>,
    /// Body of the last record.
    pub record: Vec<u8>,
}

/// Why a record prefix cannot be read as it stands.
enum Prefix {
    Ok {
        opcode: u8,
        len: u64,
        repaired: Option<String>,
    },
    Damaged(String),
}

impl<R: Read> RecordInput<R> {
    /// Records of `reader` (positioned at the file's start), at most `max_record` bytes each.
    pub fn new(reader: R, max_record: usize, summary: Option<FileSummary>) -> Self {
        Self {
            reader,
            buf: Vec::new(),
            start: 0,
            offset: 0,
            eof: false,
            bytes_fed: 0,
            max_record: max_record as u64,
            summary,
            next_chunk: 0,
            magic_checked: false,
            after_footer: false,
            last_log_time: None,
            record: Vec::new(),
        }
    }

    /// The next record, or what stands in its way.
    pub fn next_event(&mut self) -> InputEvent {
        match self.next_inner() {
            Ok(event) => event,
            Err(e) => InputEvent::Failed {
                offset: self.offset,
                error: e.into(),
            },
        }
    }

    fn next_inner(&mut self) -> std::io::Result<InputEvent> {
        if !self.magic_checked {
            let have = self.fill(MCAP_MAGIC.len())?;
            let found = &self.buf[self.start..self.start + have.min(MCAP_MAGIC.len())];
            if found != MCAP_MAGIC {
                let reason = if have == 0 {
                    "not an MCAP file (it is empty)".to_owned()
                } else {
                    format!(
                        "not an MCAP file (magic {}, expected {})",
                        hex(found),
                        hex(&MCAP_MAGIC)
                    )
                };
                return Ok(InputEvent::NotMcap { reason });
            }
            self.magic_checked = true;
            self.consume(MCAP_MAGIC.len());
        }
        if let Some(summary) = &self.summary
            && self.offset >= summary.data_end
        {
            return Ok(InputEvent::End);
        }
        if self.after_footer {
            return Ok(if self.fill(MCAP_MAGIC.len())? < MCAP_MAGIC.len() {
                InputEvent::Truncated {
                    offset: self.offset,
                }
            } else {
                InputEvent::End
            });
        }
        let have = self.fill(RECORD_PREFIX_LEN as usize)?;
        if have == 0 {
            // A file must end with its footer: one that ends between records was cut there.
            return Ok(InputEvent::Truncated {
                offset: self.offset,
            });
        }
        if have < RECORD_PREFIX_LEN as usize {
            return Ok(InputEvent::Truncated {
                offset: self.offset,
            });
        }
        let (opcode, len, repaired) = match self.check_prefix() {
            Prefix::Ok {
                opcode,
                len,
                repaired,
            } => (opcode, len, repaired),
            Prefix::Damaged(reason) => return self.resync(reason),
        };
        let total = (RECORD_PREFIX_LEN + len) as usize; // len <= max_record: fits
        if self.fill(total)? < total {
            return Ok(InputEvent::Truncated {
                offset: self.offset,
            });
        }
        let body = &self.buf[self.start + RECORD_PREFIX_LEN as usize..self.start + total];
        if opcode == op::MESSAGE && body.len() as u64 >= MESSAGE_HEADER_LEN {
            self.last_log_time = Some(u64_at(body, 6));
        }
        self.record.clear();
        self.record.extend_from_slice(body);
        let offset = self.offset;
        self.consume(total);
        self.after_footer = opcode == op::FOOTER;
        Ok(InputEvent::Record {
            opcode,
            offset,
            repaired,
        })
    }

    /// Checks the prefix at `offset` (9 bytes are buffered) against MCAP and the chunk index.
    fn check_prefix(&mut self) -> Prefix {
        let prefix = &self.buf[self.start..self.start + RECORD_PREFIX_LEN as usize];
        let (opcode, len) = (prefix[0], u64_at(prefix, 1));
        let at = self.offset;
        if let Some(summary) = &self.summary {
            while summary
                .chunks
                .get(self.next_chunk)
                .is_some_and(|c| c.offset < at)
            {
                self.next_chunk += 1;
            }
            let next = summary.chunks.get(self.next_chunk);
            if let Some(chunk) = next.filter(|c| c.offset == at) {
                let indexed = chunk.length.saturating_sub(RECORD_PREFIX_LEN);
                if (opcode, len) == (op::CHUNK, indexed) {
                    return Prefix::Ok {
                        opcode,
                        len,
                        repaired: None,
                    };
                }
                if indexed > self.max_record {
                    return Prefix::Damaged(format!(
                        "the chunk index gives the chunk at byte {at} {indexed} bytes, over the limit of {}",
                        self.max_record
                    ));
                }
                let repaired = format!(
                    "record at byte {at}: opcode {opcode:#04x}, {len} bytes; read as the chunk of {indexed} bytes the chunk index has there"
                );
                return Prefix::Ok {
                    opcode: op::CHUNK,
                    len: indexed,
                    repaired: Some(repaired),
                };
            }
            let end = at.saturating_add(RECORD_PREFIX_LEN).saturating_add(len);
            if let Some(chunk) = next
                && end > chunk.offset
            {
                return Prefix::Damaged(format!(
                    "record at byte {at} (opcode {opcode:#04x}) claims {len} bytes, running into the chunk at byte {}",
                    chunk.offset
                ));
            }
            if end > summary.data_end {
                return Prefix::Damaged(format!(
                    "record at byte {at} (opcode {opcode:#04x}) claims {len} bytes, running past the data section's end at byte {}",
                    summary.data_end
                ));
            }
        }
        if !known_opcode(opcode) {
            return Prefix::Damaged(format!("byte {at}: opcode {opcode:#04x} is no MCAP record"));
        }
        if len > self.max_record {
            return Prefix::Damaged(format!(
                "record at byte {at} (opcode {opcode:#04x}) claims {len} bytes, over the limit of {}",
                self.max_record
            ));
        }
        Prefix::Ok {
            opcode,
            len,
            repaired: None,
        }
    }

    /// Skips from the damaged record at `offset` to where reading can resume.
    fn resync(&mut self, reason: String) -> std::io::Result<InputEvent> {
        let from = self.offset;
        let target = self.summary.as_ref().map(|s| {
            s.chunks
                .iter()
                .map(|c| c.offset)
                .find(|o| *o > from)
                .unwrap_or(s.data_end)
        });
        match target {
            Some(target) => self.skip_to(target)?,
            None => self.scan()?,
        }
        let length = self.offset - from;
        let resumed = if self.fill(1)? == 0 {
            "the file ends there".to_owned()
        } else {
            format!("reading resumed at byte {}", self.offset)
        };
        let index_only = self.summary.as_ref().is_some_and(|s| {
            s.chunks
                .iter()
                .take_while(|c| c.offset < from)
                .last()
                .is_some_and(|c| {
                    let index_start = c.offset + c.length;
                    index_start <= from && self.offset <= index_start + c.message_index_length
                })
        });
        let reason = if index_only {
            format!(
                "{reason}; reading resumed at byte {} (the range holds message index records only, which the reader does not need)",
                self.offset
            )
        } else {
            format!("{reason}; {resumed}")
        };
        Ok(InputEvent::Unread {
            offset: from,
            length,
            reason,
            index_only,
        })
    }

    /// Moves past the damaged byte at `offset` to the next plausible record start, or the end.
    fn scan(&mut self) -> std::io::Result<()> {
        self.consume(1);
        loop {
            let have = self.fill(READ_SIZE)?;
            if have == 0 {
                return Ok(());
            }
            let window = &self.buf[self.start..self.start + have];
            let Some(candidate) = window
                .iter()
                .position(|b| matches!(*b, op::CHUNK | op::MESSAGE | op::FOOTER))
            else {
                self.consume(have);
                continue;
            };
            self.consume(candidate);
            if self.plausible_start()? {
                return Ok(());
            }
            self.consume(1);
        }
    }

    /// Whether a plausible chunk, message or footer record starts at `offset`.
    fn plausible_start(&mut self) -> std::io::Result<bool> {
        // Opcode, length and the chunk header's fields up to its compression string.
        const LOOK: usize = RECORD_PREFIX_LEN as usize + 8 + 8 + 8 + 4 + 4 + 4;
        let have = self.fill(LOOK)?;
        let b = &self.buf[self.start..self.start + have];
        if b.len() < RECORD_PREFIX_LEN as usize {
            return Ok(false);
        }
        let len = u64_at(b, 1);
        match b[0] {
            op::CHUNK if b.len() >= LOOK - 4 => {
                let body = &b[RECORD_PREFIX_LEN as usize..];
                let (start, end, size) = (u64_at(body, 0), u64_at(body, 8), u64_at(body, 16));
                let compression_len =
                    u64::from(u32::from_le_bytes([body[28], body[29], body[30], body[31]]));
                let compression = body.get(32..32 + compression_len as usize);
                let known = matches!(
                    compression,
                    Some(b"" | b"zstd" | b"lz4") | None if compression_len <= 4
                );
                if !(len <= self.max_record && start <= end && size <= self.max_record && known) {
                    return Ok(false);
                }
                // The records' length field must fill the record exactly.
                let fixed = 8 + 8 + 8 + 4 + 4 + compression_len + 8;
                let total = RECORD_PREFIX_LEN as usize + fixed as usize;
                if self.fill(total)? < total || len < fixed {
                    return Ok(false);
                }
                let records_len = u64_at(&self.buf[self.start..], total - 8);
                Ok(records_len == len - fixed)
            }
            op::MESSAGE => self.plausible_message(len),
            op::FOOTER => Ok(len == 20 && self.footer_follows()?),
            _ => Ok(false),
        }
    }

    fn plausible_message(&mut self, len: u64) -> std::io::Result<bool> {
        let Some(last) = self.last_log_time else {
            return Ok(false);
        };
        if !(MESSAGE_HEADER_LEN..=SCAN_MESSAGE_MAX_LEN.min(self.max_record)).contains(&len) {
            return Ok(false);
        }
        let total = (RECORD_PREFIX_LEN + len + RECORD_PREFIX_LEN) as usize;
        let have = self.fill(total)?;
        let b = &self.buf[self.start..self.start + have];
        let near = |t: u64| t.abs_diff(last) <= SCAN_MESSAGE_WINDOW_NS;
        if b.len() < (RECORD_PREFIX_LEN + MESSAGE_HEADER_LEN) as usize
            || !near(u64_at(b, 9 + 6))
            || !near(u64_at(b, 9 + 14))
        {
            return Ok(false);
        }
        let next = (RECORD_PREFIX_LEN + len) as usize;
        Ok(match b.get(next..next + RECORD_PREFIX_LEN as usize) {
            None => b.len() == next, // the file ends after it
            Some(p) => known_opcode(p[0]) && u64_at(p, 1) <= self.max_record,
        })
    }

    /// Whether a footer record at `offset` is followed by the closing magic.
    fn footer_follows(&mut self) -> std::io::Result<bool> {
        let total = 29 + MCAP_MAGIC.len();
        let have = self.fill(total)?;
        Ok(have >= total && self.buf[self.start + 29..self.start + total] == MCAP_MAGIC)
    }

    /// Discards input up to file offset `target` (at or after `offset`).
    fn skip_to(&mut self, target: u64) -> std::io::Result<()> {
        let buffered = (self.buf.len() - self.start) as u64;
        let want = target.saturating_sub(self.offset);
        if want <= buffered {
            self.consume(want as usize);
            return Ok(());
        }
        self.consume(buffered as usize);
        let rest = want - buffered;
        let skipped = std::io::copy(&mut (&mut self.reader).take(rest), &mut std::io::sink())?;
        self.bytes_fed += skipped;
        self.offset += skipped;
        if skipped < rest {
            self.eof = true;
        }
        Ok(())
    }

    /// Reads until `n` bytes are buffered or the input ends; how many are buffered (≤ n).
    fn fill(&mut self, n: usize) -> std::io::Result<usize> {
        while self.buf.len() - self.start < n && !self.eof {
            if self.start > 0 && self.start >= self.buf.len() / 2 {
                self.buf.drain(..self.start);
                self.start = 0;
            }
            let old = self.buf.len();
            let want = (n - (old - self.start)).max(READ_SIZE);
            self.buf.resize(old + want, 0);
            let read = loop {
                match self.reader.read(&mut self.buf[old..]) {
                    Ok(read) => break read,
                    Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                    Err(e) => {
                        self.buf.truncate(old);
                        return Err(e);
                    }
                }
            };
            self.buf.truncate(old + read);
            self.bytes_fed += read as u64;
            self.eof = read == 0;
        }
        Ok((self.buf.len() - self.start).min(n))
    }

    fn consume(&mut self, n: usize) {
        self.start += n;
        self.offset += n as u64;
        if self.start == self.buf.len() {
            self.buf.clear();
            self.start = 0;
        }
    }
}

/// Opcodes MCAP defines (0x01–0x0F) and those it reserves for extensions (0x80–0xFF).
fn known_opcode(opcode: u8) -> bool {
    matches!(opcode, 0x01..=0x0F | 0x80..=0xFF)
}

/// Bytes as spaced hex, for messages.
fn hex(bytes: &[u8]) -> String {
    bytes
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect::<Vec<_>>()
        .join(" ")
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
