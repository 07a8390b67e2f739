//! The corruption suite: damaged copies of the bundled nominal sample (truncations, bit flips,
//! zeroed ranges, huge lengths in chunk, message, index and schema records, a damaged first
//! chunk, damaged schema records), each read in-process with the summary as `quadtwin replay`
//! reads it. For every case: no panic; frames kept ≥ what the official Python `mcap` reader
//! recovers with its CRC checks on (scripts/pytools/mcap_recover.py, needs
//! scripts/setup-test-tools.sh: a chunk that fails its CRC is not read by either); and when
//! frames are lost, the report is partial and a skip covers the damaged byte.

use std::ffi::OsStr;
use std::io::Cursor;
use std::path::PathBuf;
use std::sync::OnceLock;

use quadtwin_ingest::{IngestError, IngestReport, PoseReader, ReaderOptions, read_summary};
use quadtwin_test_support::{pytool_json, workspace_root};

/// The bundled nominal sample: 7201 frames of four drones, eight zstd chunks.
fn sample() -> &'static [u8] {
    static BYTES: OnceLock<Vec<u8>> = OnceLock::new();
    BYTES.get_or_init(|| {
        std::fs::read(workspace_root().join("data/recordings/paper-circle.mcap")).unwrap()
    })
}

/// The sample re-written with uncompressed chunks (by the `mcap` crate's writer), so that
/// record fields inside chunks can be damaged in place.
fn uncompressed() -> &'static [u8] {
    static BYTES: OnceLock<Vec<u8>> = OnceLock::new();
    BYTES.get_or_init(|| {
        let mut writer = mcap::WriteOptions::new()
            .compression(None)
            .chunk_size(Some(256 << 10))
            .create(Cursor::new(Vec::new()))
            .unwrap();
        for message in mcap::MessageStream::new(sample()).unwrap() {
            writer.write(&message.unwrap()).unwrap();
        }
        writer.finish().unwrap();
        writer.into_inner().into_inner()
    })
}

/// One damaged file and what was done to it.
struct Case {
    name: String,
    bytes: Vec<u8>,
    /// The first damaged byte (`None`: a cut, nothing damaged in place).
    damaged_at: Option<u64>,
}

/// (offset, length) of file ranges.
type Spans = Vec<(u64, u64)>;

/// (offset, length) of each chunk record, and of the message index records after each.
fn layout(bytes: &[u8]) -> (Spans, Spans) {
    let summary = mcap::Summary::read(bytes).unwrap().unwrap();
    let chunks = summary
        .chunk_indexes
        .iter()
        .map(|c| (c.chunk_start_offset, c.chunk_length))
        .collect();
    let indexes = summary
        .chunk_indexes
        .iter()
        .map(|c| {
            (
                c.chunk_start_offset + c.chunk_length,
                c.message_index_length,
            )
        })
        .collect();
    (chunks, indexes)
}

fn flip(name: &str, base: &[u8], at: u64, bit: u8) -> Case {
    let mut bytes = base.to_vec();
    bytes[at as usize] ^= 1 << bit;
    Case {
        name: format!("{name}: bit {bit} of byte {at} flipped"),
        bytes,
        damaged_at: Some(at),
    }
}

fn zero(name: &str, base: &[u8], at: u64, len: usize) -> Case {
    let mut bytes = base.to_vec();
    let at_usize = at as usize;
    bytes[at_usize..at_usize + len].fill(0);
    Case {
        name: format!("{name}: {len} bytes zeroed at byte {at}"),
        bytes,
        damaged_at: Some(at),
    }
}

/// A huge u64 (or u32 for `width` 4) written over a length field at `at`.
fn huge(name: &str, base: &[u8], at: u64, width: usize) -> Case {
    let mut bytes = base.to_vec();
    let at_usize = at as usize;
    let value = (1u64 << 62).to_le_bytes();
    let value = if width == 4 {
        &u32::MAX.to_le_bytes()[..]
    } else {
        &value[..]
    };
    bytes[at_usize..at_usize + width].copy_from_slice(value);
    Case {
        name: format!("{name}: huge length at byte {at}"),
        bytes,
        damaged_at: Some(at),
    }
}

fn cut(base: &[u8], len: usize) -> Case {
    Case {
        name: format!("cut to {len} of {} bytes", base.len()),
        bytes: base[..len].to_vec(),
        damaged_at: None,
    }
}

fn cases() -> Vec<Case> {
    let s = sample();
    let n = s.len();
    let (chunks, indexes) = layout(s);
    let (first_data, _) = chunks[1];
    let (mid, mid_len) = chunks[4];
    let mut cases = vec![
        // The issue's cases: a message index length, the schema chunk, the first data chunk.
        huge(
            "message index record after the first data chunk",
            s,
            indexes[1].0 + 1,
            8,
        ),
        flip(
            "the chunk holding the schema and channel records",
            s,
            700,
            4,
        ),
        flip("the first data chunk", s, 413_607, 5),
        zero("the first data chunk", s, 413_607, 4096),
        // Chunk framing and contents.
        huge("a chunk's length prefix", s, mid + 1, 8),
        zero("a chunk's prefix and header", s, mid, 64),
        flip("a chunk's compressed records", s, mid + mid_len / 2, 3),
        flip("a chunk's opcode", s, chunks[3].0, 0),
        huge(
            "a chunk header's compression string",
            s,
            chunks[2].0 + 9 + 28,
            4,
        ),
        zero(
            "the first bytes of the first data chunk",
            s,
            first_data,
            4096,
        ),
        zero(
            "across a chunk's end and its message index",
            s,
            chunks[2].0 + chunks[2].1 - 100,
            4096,
        ),
        zero("a message index", s, indexes[5].0 + 200, 4096),
        // The summary section and the file's ends.
        flip("the summary section", s, n as u64 - 600, 2),
        zero("the footer", s, n as u64 - 37, 29),
        zero("the header", s, 8, 32),
        cut(s, 1),
        cut(s, 7),
        cut(s, n / 4),
        cut(s, n / 2),
        cut(s, (mid + mid_len / 3) as usize),
        cut(s, n - 40),
    ];
    // Inside uncompressed chunks: message, schema and channel record fields.
    let u = uncompressed();
    let (u_chunks, _) = layout(u);
    let chunk = u_chunks[0].0 as usize;
    let first = chunk + records_start_in_chunk(u, chunk);
    let schema = find_record(u, first, first, 0x03);
    let channel = find_record(u, first, first, 0x04);
    let later_message = find_record(u, first, first + 20_000, 0x05);
    cases.extend([
        huge(
            "a message record in an uncompressed chunk",
            u,
            later_message as u64 + 1,
            8,
        ),
        huge("a schema record's name length", u, schema as u64 + 9 + 2, 4),
        flip(
            "a schema record's name",
            u,
            schema as u64 + 9 + 2 + 4 + 3,
            1,
        ),
        huge(
            "a channel record's topic length",
            u,
            channel as u64 + 9 + 4,
            4,
        ),
        zero(
            "messages in an uncompressed chunk",
            u,
            later_message as u64 + 30,
            4096,
        ),
        flip("a message's channel id", u, later_message as u64 + 9, 0),
    ]);
    cases
}

/// Offset of a chunk's first record from the chunk record's start.
fn records_start_in_chunk(bytes: &[u8], chunk: usize) -> usize {
    let header = chunk + 9;
    let compression_len =
        u32::from_le_bytes(bytes[header + 28..header + 32].try_into().unwrap()) as usize;
    9 + 32 + compression_len + 8
}

/// The start of the first record of `opcode` at or after `min`, walking the records of an
/// uncompressed chunk from its first record at `first`.
fn find_record(bytes: &[u8], first: usize, min: usize, opcode: u8) -> usize {
    let mut pos = first;
    loop {
        let len = u64::from_le_bytes(bytes[pos + 1..pos + 9].try_into().unwrap()) as usize;
        if bytes[pos] == opcode && pos >= min {
            return pos;
        }
        pos += 9 + len;
    }
}

/// Frames (distinct pose log times) and the report, as replay reads the file.
fn read(bytes: &[u8]) -> Result<(usize, IngestReport), IngestError> {
    let mut cursor = Cursor::new(bytes);
    let summary = read_summary(&mut cursor).unwrap();
    let mut reader = PoseReader::with_summary(cursor, ReaderOptions::default(), summary);
    let mut times = std::collections::BTreeSet::new();
    while let Some(pose) = reader.next_pose()? {
        times.insert(pose.log_time.0);
    }
    Ok((times.len(), reader.into_report()))
}

/// Whether a skip or unread range of `report` covers byte `at` (a chunk's skip covers its
/// chunk).
fn covered(report: &IngestReport, at: u64, chunks: &[(u64, u64)]) -> bool {
    let chunk_of = |offset: u64| chunks.iter().find(|c| c.0 == offset).map_or(0, |c| c.1);
    let in_range = |offset: u64, len: u64| offset <= at && at < offset + len.max(chunk_of(offset));
    report
        .unread
        .iter()
        .any(|r| in_range(r.file_offset, r.length))
        || report
            .skipped
            .iter()
            .any(|s| s.file_offset.is_some_and(|o| in_range(o, chunk_of(o))))
}

#[test]
fn every_corrupted_copy_of_the_nominal_sample_keeps_at_least_what_the_official_reader_recovers() {
    let dir = tempfile::tempdir().unwrap();
    let cases = cases();
    let paths: Vec<PathBuf> = cases
        .iter()
        .enumerate()
        .map(|(i, case)| {
            let path = dir.path().join(format!("case{i:02}.mcap"));
            std::fs::write(&path, &case.bytes).unwrap();
            path
        })
        .collect();
    let args: Vec<&OsStr> = paths.iter().map(|p| p.as_os_str()).collect();
    let official = pytool_json("mcap_recover.py", &args);
    let (chunks, _) = layout(sample());
    let (u_chunks, _) = layout(uncompressed());
    let (full, _) = read(sample()).unwrap();
    assert_eq!(full, 7201);

    let mut failures = Vec::new();
    for (case, path) in cases.iter().zip(&paths) {
        let recovered = official[path.to_str().unwrap()].as_u64().unwrap() as usize;
        let (frames, report) = match read(&case.bytes) {
            Ok(read) => read,
            Err(e) => {
                // Only a file with nothing in it may be refused, and the official reader
                // recovers nothing from it either.
                if recovered > 0 {
                    failures.push(format!(
                        "{}: refused ({e}), official {recovered}",
                        case.name
                    ));
                }
                continue;
            }
        };
        if frames < recovered {
            failures.push(format!(
                "{}: {frames} frames, official {recovered}",
                case.name
            ));
        }
        if frames < full {
            if !report.is_partial() {
                failures.push(format!(
                    "{}: {frames} frames, not partial\n{report}",
                    case.name
                ));
            }
            let chunks = if case.bytes.len() == uncompressed().len() {
                &u_chunks
            } else {
                &chunks
            };
            if let Some(at) = case.damaged_at
                && !covered(&report, at, chunks)
            {
                failures.push(format!("{}: no skip covers byte {at}\n{report}", case.name));
            }
        }
        eprintln!("{}: {frames} frames (official {recovered})", case.name);
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn the_issues_cases_lose_nothing_or_only_the_damaged_chunk() {
    let s = sample();
    let (chunks, indexes) = layout(s);
    // A huge message index length: nothing lost, the index range reported, not partial.
    let (frames, report) = read(&huge("", s, indexes[1].0 + 1, 8).bytes).unwrap();
    assert_eq!(frames, 7201);
    assert!(!report.is_partial(), "{report}");
    assert_eq!(report.unread.len(), 1, "{report}");
    assert_eq!(report.unread[0].file_offset, indexes[1].0);
    assert!(report.unread[0].index_only);
    // A flipped bit in the schema chunk: schemas and channels come from the summary.
    let (frames, report) = read(&flip("", s, 700, 4).bytes).unwrap();
    assert_eq!(frames, 7201, "{report}");
    assert_eq!(report.declarations_from_summary, 10);
    // The first data chunk damaged: the frames of the rest, and the recording's start known.
    let (frames, report) = read(&flip("", s, 413_607, 5).bytes).unwrap();
    assert!(frames > 7201 - 1100, "{frames}\n{report}");
    assert!(report.is_partial());
    assert_eq!(
        report.recording_start.map(|t| t.0),
        Some(1_767_225_600_005_000_000)
    );
    let range = &report.unread[0];
    assert_eq!(range.file_offset, chunks[1].0, "{report}");
    // Zeroed there, the zstd chunk fails part-way: the records before the damage are kept.
    let (frames, report) = read(&zero("", s, 413_607, 4096).bytes).unwrap();
    assert!(frames > 7201 - 300, "{frames}\n{report}");
    assert!(report.is_partial());
    assert!(report.unread[0].chunk_byte.is_some(), "{report}");
}

#[test]
fn not_mcap_and_zero_filled_files_are_refused_at_once_naming_the_magic() {
    for bytes in [
        vec![0u8; 64 << 20],
        vec![b'x'],
        b"PK\x03\x04 a zip file".to_vec(),
    ] {
        let started = std::time::Instant::now();
        let error = read(&bytes).unwrap_err().to_string();
        assert!(error.contains("not an MCAP file (magic"), "{error}");
        assert!(started.elapsed().as_secs_f64() < 1.0);
    }
    let error = read(&[]).unwrap_err().to_string();
    assert!(error.contains("not an MCAP file (it is empty)"), "{error}");
}

#[test]
fn an_unfinalized_file_reads_to_its_last_whole_record_and_says_so() {
    let s = sample();
    let (chunks, _) = layout(s);
    // As a recorder killed after its fourth chunk leaves it: no summary, no footer.
    let end = (chunks[4].0 + chunks[4].1) as usize;
    let (frames, report) = read(&s[..end]).unwrap();
    assert!(frames > 3500 && frames < 7201, "{frames}");
    assert!(report.unfinalized, "{report}");
    assert!(report.is_partial());
    assert!(report.to_string().contains("never finalized"), "{report}");
}
