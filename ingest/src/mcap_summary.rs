//! The summary section of an MCAP file, read from its end before the data section is streamed:
//! the chunk index (where every chunk starts and how long it is, so that the
//! [`crate::mcap_framing`] reader can resynchronise on the next chunk after damage), the
//! statistics (the recording's own start time, which anchors flight time) and the summary's
//! copies of every schema and channel record (used when the data section's copies are damaged).
//!
//! Everything here is checked before use: the footer's offsets against the file's length, the
//! summary's CRC when the writer stored one, every record's length against the section. A file
//! without a footer (a recorder killed before it finished) or with a damaged summary gives
//! [`SummaryRead::Missing`] with why: the data section is then read without an index.

use std::io::{Read, Seek, SeekFrom};

use mcap::records::op;

/// MCAP magic, at both ends of a file.
pub const MCAP_MAGIC: [u8; 8] = [0x89, b'M', b'C', b'A', b'P', b'0', b'\r', b'\n'];
/// Footer record: opcode, length, summary start, summary offset start, summary CRC.
const FOOTER_RECORD_LEN: u64 = 1 + 8 + 8 + 8 + 4;
/// Largest summary section read (the chunk index of a day-long recording is a few MiB).
const MAX_SUMMARY_BYTES: u64 = 256 << 20;

/// One chunk of the data section, from the summary's chunk index.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct IndexedChunk {
    /// File offset of the chunk record.
    pub offset: u64,
    /// Length of the whole chunk record (opcode and length prefix included).
    pub length: u64,
    /// Earliest message log time in it, ns.
    pub message_start_time: u64,
    /// Latest message log time in it, ns.
    pub message_end_time: u64,
    /// Bytes of message index records right after the chunk.
    pub message_index_length: u64,
}

/// What the summary section gives the reader.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct FileSummary {
    /// The file's length, bytes.
    pub file_len: u64,
    /// Where the data section ends (the summary section, or the footer, starts).
    pub data_end: u64,
    /// The chunks, by offset (none when the file has no chunk index).
    pub chunks: Vec<IndexedChunk>,
    /// Statistics: earliest and latest message log time and the message count, when stored.
    pub statistics: Option<SummaryStatistics>,
    /// The summary's schema records (opcode 0x03): file offset and body, in file order.
    pub schema_records: Vec<(u64, Vec<u8>)>,
    /// The summary's channel records (opcode 0x04): file offset and body, in file order.
    pub channel_records: Vec<(u64, Vec<u8>)>,
}

/// The fields of the summary's statistics record the reader uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SummaryStatistics {
    /// Messages in the file.
    pub message_count: u64,
    /// Earliest message log time, ns: the recording's start.
    pub message_start_time: u64,
    /// Latest message log time, ns.
    pub message_end_time: u64,
}

/// The outcome of [`read_summary`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum SummaryRead {
    /// The footer and summary section are intact (the summary may still be empty: a writer
    /// need not write one).
    Found(FileSummary),
    /// No usable summary; the text says why.
    Missing {
        /// Whether the file ends without a footer: never finalized (e.g. a recorder killed by
        /// SIGKILL).
        unfinalized: bool,
        /// What is missing or damaged, with the offsets.
        why: String,
    },
}

/// Reads the footer and summary section of the MCAP file behind `input` and seeks back to the
/// start. Only I/O errors are `Err`; a missing or damaged summary is [`SummaryRead::Missing`].
pub fn read_summary<R: Read + Seek>(input: &mut R) -> std::io::Result<SummaryRead> {
    let file_len = input.seek(SeekFrom::End(0))?;
    let outcome = read_summary_at_end(input, file_len);
    input.seek(SeekFrom::Start(0))?;
    outcome
}

fn read_summary_at_end<R: Read + Seek>(
    input: &mut R,
    file_len: u64,
) -> std::io::Result<SummaryRead> {
    let missing = |unfinalized, why: String| Ok(SummaryRead::Missing { unfinalized, why });
    let tail_len = FOOTER_RECORD_LEN + MCAP_MAGIC.len() as u64;
    if file_len < MCAP_MAGIC.len() as u64 + tail_len {
        return missing(true, format!("the file's {file_len} bytes hold no footer"));
    }
    let footer_offset = file_len - tail_len;
    input.seek(SeekFrom::Start(footer_offset))?;
    let mut tail = [0u8; (FOOTER_RECORD_LEN + 8) as usize];
    input.read_exact(&mut tail)?;
    let (footer, magic) = tail.split_at(FOOTER_RECORD_LEN as usize);
    let footer_len = u64_at(footer, 1);
    if magic != MCAP_MAGIC || footer[0] != op::FOOTER || footer_len != FOOTER_RECORD_LEN - 9 {
        return missing(
            true,
            format!(
                "no footer and closing magic at byte {footer_offset}: the file was never finalized"
            ),
        );
    }
    let summary_start = u64_at(footer, 9);
    let summary_crc = u32::from_le_bytes([footer[25], footer[26], footer[27], footer[28]]);
    if summary_start == 0 {
        let summary = FileSummary {
            file_len,
            data_end: footer_offset,
            ..FileSummary::default()
        };
        return Ok(SummaryRead::Found(summary));
    }
    if summary_start < MCAP_MAGIC.len() as u64
        || summary_start > footer_offset
        || footer_offset - summary_start > MAX_SUMMARY_BYTES
    {
        return missing(
            false,
            format!(
                "the footer's summary start {summary_start} is outside the file's {file_len} bytes (or the section is over {MAX_SUMMARY_BYTES} bytes)"
            ),
        );
    }
    input.seek(SeekFrom::Start(summary_start))?;
    let mut section = vec![0u8; (footer_offset - summary_start) as usize];
    input.read_exact(&mut section)?;
    if summary_crc != 0 {
        // The CRC covers the summary section and the footer up to the CRC field.
        let mut hasher = crc32fast::Hasher::new();
        hasher.update(&section);
        hasher.update(&footer[..25]);
        let calculated = hasher.finalize();
        if calculated != summary_crc {
            return missing(
                false,
                format!(
                    "the summary section at byte {summary_start} fails its CRC (saved {summary_crc:#010x}, calculated {calculated:#010x})"
                ),
            );
        }
    }
    match parse_section(&section, summary_start, file_len) {
        Ok(mut summary) => {
            summary.file_len = file_len;
            summary.data_end = summary_start;
            Ok(SummaryRead::Found(summary))
        }
        Err(why) => missing(false, why),
    }
}

/// The records of a summary section starting at file offset `base`.
fn parse_section(section: &[u8], base: u64, file_len: u64) -> Result<FileSummary, String> {
    let mut summary = FileSummary::default();
    let mut pos = 0usize;
    while pos < section.len() {
        let at = base + pos as u64;
        let prefix = section
            .get(pos..pos + 9)
            .ok_or_else(|| format!("summary record at byte {at} is cut off"))?;
        let len = u64_at(prefix, 1);
        let body_start = pos + 9;
        let body = usize::try_from(len)
            .ok()
            .and_then(|len| section.get(body_start..body_start.checked_add(len)?))
            .ok_or_else(|| {
                format!("summary record at byte {at} claims {len} bytes, the section has fewer")
            })?;
        match prefix[0] {
            op::SCHEMA => summary.schema_records.push((at, body.to_vec())),
            op::CHANNEL => summary.channel_records.push((at, body.to_vec())),
            op::CHUNK_INDEX => {
                let chunk = chunk_index(body)
                    .ok_or_else(|| format!("chunk index at byte {at}: {len} bytes, too short"))?;
                let end = chunk.offset.checked_add(chunk.length);
                if chunk.offset < MCAP_MAGIC.len() as u64 || end.is_none_or(|e| e > base) {
                    return Err(format!(
                        "chunk index at byte {at} places a chunk at {}..+{} outside the data section (0..{base} of {file_len})",
                        chunk.offset, chunk.length
                    ));
                }
                summary.chunks.push(chunk);
            }
            op::STATISTICS if body.len() >= 42 => {
                summary.statistics = Some(SummaryStatistics {
                    message_count: u64_at(body, 0),
                    message_start_time: u64_at(body, 26),
                    message_end_time: u64_at(body, 34),
                });
            }
            _ => {}
        }
        pos = body_start + body.len();
    }
    summary.chunks.sort_by_key(|c| c.offset);
    Ok(summary)
}

/// The fields of a chunk index record up to its message index length.
fn chunk_index(body: &[u8]) -> Option<IndexedChunk> {
    let map_len = usize::try_from(u32::from_le_bytes(body.get(32..36)?.try_into().ok()?)).ok()?;
    let at = 36usize.checked_add(map_len)?;
    let message_index_length =
        u64::from_le_bytes(body.get(at..at.checked_add(8)?)?.try_into().ok()?);
    Some(IndexedChunk {
        message_start_time: u64_at(body, 0),
        message_end_time: u64_at(body, 8),
        offset: u64_at(body, 16),
        length: u64_at(body, 24),
        message_index_length,
    })
}

/// The little-endian u64 at `pos` (the caller checked the length).
pub(crate) fn u64_at(bytes: &[u8], pos: usize) -> u64 {
    let mut b = [0u8; 8];
    b.copy_from_slice(&bytes[pos..pos + 8]);
    u64::from_le_bytes(b)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Vec<u8> {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../data/recordings/paper-circle.mcap"
        );
        std::fs::read(path).unwrap_or_default()
    }

    #[test]
    fn the_bundled_sample_has_its_chunk_index_statistics_schemas_and_channels() {
        let bytes = sample();
        let Ok(SummaryRead::Found(summary)) = read_summary(&mut std::io::Cursor::new(&bytes))
        else {
            panic!("no summary in the bundled sample");
        };
        assert_eq!(summary.chunks.len(), 8);
        assert_eq!(summary.chunks[0].offset, 50);
        assert_eq!(summary.schema_records.len(), 2);
        assert_eq!(summary.channel_records.len(), 8);
        let stats = summary.statistics.expect("statistics");
        assert_eq!(stats.message_count, 36_008);
        assert_eq!(stats.message_start_time, 1_767_225_600_005_000_000);
    }

    #[test]
    fn a_file_cut_or_with_a_flipped_summary_bit_has_no_summary() {
        let bytes = sample();
        let cut = &bytes[..bytes.len() - 100];
        let read = read_summary(&mut std::io::Cursor::new(cut)).ok();
        assert!(
            matches!(
                read,
                Some(SummaryRead::Missing {
                    unfinalized: true,
                    ..
                })
            ),
            "{read:?}"
        );
        let mut flipped = bytes.clone();
        let n = flipped.len();
        flipped[n - 200] ^= 0x10;
        let read = read_summary(&mut std::io::Cursor::new(&flipped)).ok();
        assert!(
            matches!(&read, Some(SummaryRead::Missing { unfinalized: false, why }) if why.contains("CRC")),
            "{read:?}"
        );
    }
}
