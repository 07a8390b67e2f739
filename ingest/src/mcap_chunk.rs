//! One MCAP chunk, opened and walked record by record, with damage survived.
//!
//! [`open_chunk`] checks the declared sizes against the reader's limit, decompresses (zstd, lz4
//! or none) and verifies the CRC. A zstd chunk that fails to decompress part-way gives the
//! records of the blocks before the damage (zstd blocks decode in order, so those bytes are
//! what was written); the rest is reported unread. A chunk that decompresses but fails its CRC
//! is not read: which of its bytes are wrong cannot be told.
//!
//! [`OpenChunk::next_record`] frames the decompressed records. A record whose length is a lie
//! is damage: the walk scans on for the next plausible record (a message on a declared channel
//! with a log time within the chunk's range, or a schema or channel record) and reports the
//! bytes in between ([`ChunkStep::Unread`]).

use std::io::Read;

use mcap::records::{Record, op};

use crate::error::{IngestError, Result};
use crate::mcap_framing::RECORD_PREFIX_LEN;
use crate::mcap_summary::u64_at;

/// The shortest message record body: channel id, sequence, log time, publish time.
const MESSAGE_HEADER_LEN: usize = 2 + 4 + 8 + 8;

/// A decompressed chunk being walked.
pub(crate) struct OpenChunk {
    /// The records (all of them, or the prefix that decompressed).
    pub data: Vec<u8>,
    /// Next record's position in `data`.
    pub pos: usize,
    /// File offset of the chunk record.
    pub offset: u64,
    /// The chunk header's message time range, ns.
    start_time: u64,
    end_time: u64,
}

/// A chunk opened with part of it lost: the records past `from` (uncompressed) did not
/// decompress.
pub(crate) struct LostTail {
    /// Uncompressed bytes recovered.
    pub from: u64,
    /// Uncompressed bytes declared.
    pub declared: u64,
    /// The decompressor's error.
    pub error: String,
}

/// What [`OpenChunk::next_record`] found.
pub(crate) enum ChunkStep {
    /// A schema, channel or message record: `data[body]`.
    Record {
        opcode: u8,
        body: std::ops::Range<usize>,
    },
    /// Another record (message index, metadata …): nothing for the reader.
    Other,
    /// Chunk bytes `from..to` (uncompressed) skipped as damaged.
    Unread {
        from: usize,
        to: usize,
        reason: String,
    },
    /// The chunk is done.
    End,
}

/// Opens the chunk record `body` at file `offset`; records over `limit` bytes are refused.
pub(crate) fn open_chunk(
    body: &[u8],
    offset: u64,
    limit: usize,
) -> Result<(OpenChunk, Option<LostTail>)> {
    let bad = |detail: String| IngestError::BadRecord {
        opcode: op::CHUNK,
        offset,
        detail,
    };
    crate::mcap_framing::check_record_strings(op::CHUNK, body).map_err(bad)?;
    let Record::Chunk { header, data } =
        mcap::parse_record(op::CHUNK, body).map_err(|e| bad(e.to_string()))?
    else {
        return Err(bad("not a chunk".to_owned()));
    };
    // The records must fill the record: a zeroed header declares none and would hide the rest.
    let header_len = 8 + 8 + 8 + 4 + 4 + header.compression.len() + 8;
    if header_len + data.len() != body.len() {
        return Err(bad(format!(
            "the chunk header declares {} bytes of records, the record holds {}",
            data.len(),
            body.len().saturating_sub(header_len)
        )));
    }
    let size = usize::try_from(header.uncompressed_size)
        .ok()
        .filter(|s| *s <= limit)
        .ok_or(IngestError::ChunkTooLarge {
            offset,
            uncompressed: header.uncompressed_size,
            limit,
        })?;
    let failed = |detail: String| IngestError::ChunkDecompression {
        offset,
        compression: header.compression.clone(),
        detail,
    };
    let (records, lost) = decompress(&header.compression, &data, size, failed)?;
    if lost.is_none() {
        if records.len() != size {
            return Err(failed(format!(
                "decompressed to {} bytes, the header declares {size}",
                records.len()
            )));
        }
        let saved = header.uncompressed_crc;
        if saved != 0 {
            let calculated = crc32fast::hash(&records);
            if calculated != saved {
                return Err(IngestError::ChunkCrc {
                    offset,
                    saved,
                    calculated,
                });
            }
        }
    }
    let chunk = OpenChunk {
        data: records,
        pos: 0,
        offset,
        start_time: header.message_start_time,
        end_time: header.message_end_time,
    };
    Ok((chunk, lost))
}

/// The records of a chunk compressed with `compression` (declared `size` bytes decompressed);
/// a zstd stream damaged part-way gives what came before the damage and the lost tail.
fn decompress(
    compression: &str,
    data: &[u8],
    size: usize,
    failed: impl Fn(String) -> IngestError,
) -> Result<(Vec<u8>, Option<LostTail>)> {
    let mut lost = None;
    let records = match compression {
        "" => data.to_vec(),
        "zstd" => match zstd::bulk::decompress(data, size) {
            Ok(records) => records,
            Err(e) => {
                let (prefix, error) = zstd_prefix(data, size);
                if prefix.is_empty() {
                    return Err(failed(format!("{e} (declared {size} bytes)")));
                }
                lost = Some(LostTail {
                    from: prefix.len() as u64,
                    declared: size as u64,
                    error,
                });
                prefix
            }
        },
        "lz4" => {
            let mut decoder = lz4::Decoder::new(data).map_err(|e| failed(e.to_string()))?;
            let mut out = Vec::with_capacity(size);
            (&mut decoder)
                .take(size as u64 + 1)
                .read_to_end(&mut out)
                .map_err(|e| failed(e.to_string()))?;
            out
        }
        other => return Err(failed(format!("unsupported compression {other:?}"))),
    };
    Ok((records, lost))
}

/// What a zstd stream decompresses to before its first error (at most `size` bytes), and the
/// error.
fn zstd_prefix(data: &[u8], size: usize) -> (Vec<u8>, String) {
    let mut out = Vec::new();
    let error = match zstd::stream::read::Decoder::new(data) {
        Err(e) => e.to_string(),
        Ok(decoder) => {
            let mut limited = decoder.take(size as u64);
            let mut buf = [0u8; 16 * 1024];
            loop {
                match limited.read(&mut buf) {
                    Ok(0) => break "the stream ended early".to_owned(),
                    Ok(n) => out.extend_from_slice(&buf[..n]),
                    Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                    Err(e) => break e.to_string(),
                }
            }
        }
    };
    (out, error)
}

/// Why no record starts at a chunk byte.
#[derive(Debug, Clone, Copy)]
enum BadFrame {
    /// Fewer bytes than a record prefix are left.
    Short { pos: usize, left: usize },
    /// The record's length runs past the chunk's end.
    TooLong { pos: usize, len: u64, room: usize },
}

impl BadFrame {
    fn describe(self) -> String {
        match self {
            Self::Short { pos, left } => {
                format!("{left} bytes left at chunk byte {pos}, a record needs at least 9")
            }
            Self::TooLong { pos, len, room } => {
                format!("record at chunk byte {pos} claims {len} bytes, {room} remain")
            }
        }
    }
}

impl OpenChunk {
    /// The next record; `declared(channel_id)` says whether a channel is known (a message
    /// found by scanning must be on one).
    pub fn next_record(&mut self, declared: impl Fn(u16) -> bool) -> ChunkStep {
        if self.pos >= self.data.len() {
            return ChunkStep::End;
        }
        match self.frame(self.pos) {
            Ok((opcode, len)) => {
                let start = self.pos + RECORD_PREFIX_LEN as usize;
                self.pos = start + len;
                if matches!(opcode, op::SCHEMA | op::CHANNEL | op::MESSAGE) {
                    ChunkStep::Record {
                        opcode,
                        body: start..start + len,
                    }
                } else {
                    ChunkStep::Other
                }
            }
            Err(bad) => self.resync(bad.describe(), &declared),
        }
    }

    /// Skips the damaged record at `pos` (and what follows it) up to the next plausible
    /// record; `reason`: what was wrong with it.
    pub fn resync(&mut self, reason: String, declared: &dyn Fn(u16) -> bool) -> ChunkStep {
        let from = self.pos;
        let to = (from + 1..self.data.len())
            .find(|&p| self.plausible(p, declared))
            .unwrap_or(self.data.len());
        self.pos = to;
        ChunkStep::Unread { from, to, reason }
    }

    /// The opcode and body length of the record at `pos`, if its length fits the chunk. The
    /// error says why in words only when asked ([`BadFrame::describe`]): the resync scan calls
    /// this at every byte of a damaged stretch.
    fn frame(&self, pos: usize) -> std::result::Result<(u8, usize), BadFrame> {
        let rest = &self.data[pos..];
        if rest.len() < RECORD_PREFIX_LEN as usize {
            return Err(BadFrame::Short {
                pos,
                left: rest.len(),
            });
        }
        let len = u64_at(rest, 1);
        let room = rest.len() - RECORD_PREFIX_LEN as usize;
        usize::try_from(len)
            .ok()
            .filter(|len| *len <= room)
            .map(|len| (rest[0], len))
            .ok_or(BadFrame::TooLong { pos, len, room })
    }

    /// Whether a well-framed schema, channel or message record (a message on a declared
    /// channel, in the chunk's time range) starts at `pos`.
    fn plausible(&self, pos: usize, declared: &dyn Fn(u16) -> bool) -> bool {
        let Ok((opcode, len)) = self.frame(pos) else {
            return false;
        };
        let body = &self.data[pos + RECORD_PREFIX_LEN as usize..][..len];
        match opcode {
            op::MESSAGE if len >= MESSAGE_HEADER_LEN => {
                let channel = u16::from_le_bytes([body[0], body[1]]);
                let log_time = u64_at(body, 6);
                declared(channel) && (self.start_time..=self.end_time).contains(&log_time)
            }
            op::SCHEMA | op::CHANNEL => {
                crate::mcap_framing::check_record_strings(opcode, body).is_ok()
            }
            _ => false,
        }
    }
}
