//! [`FlightReader`]: the files of one flight read as one stream of poses.
//!
//! Every file gets its own [`PoseReader`] (channel ids, schemas and chunks are per file), and
//! their items are merged by time: the item with the earliest time of all the files' next items
//! comes out next (on equal times, the earlier file's). So a split bag — rosbag2 starts a new
//! file at `--max-bag-size`/`--max-bag-duration` — comes out as the one flight it was, and files
//! that overlap in time are interleaved rather than replayed one after the other; a pose of a
//! body at a time another file already gave it is the twin's to drop (a second pose of a drone
//! in one frame). Files must be given in time order: a file whose first item is earlier than the
//! first item of a file given before it is an error, as it is almost always a mistake in the
//! list.
//!
//! All files are open at once (a read buffer and one chunk each), and each file's poses are put
//! in order by its own reorder buffer. The report is the files' reports added up
//! ([`merged_report`]); each skip's detail names its file.

use std::collections::BTreeMap;
use std::io::Read;
use std::path::PathBuf;

use crate::bag::{FlightFile, FlightSource};
use crate::error::{IngestError, Result};
use crate::mcap_summary::SummaryRead;
use crate::pose_reader::{PoseReader, ReadItem, ReaderOptions, TimeSource};
use crate::report::{IngestReport, MAX_KEPT, SummaryUse};

/// One file of a flight, open: its path, its MCAP bytes, and its summary section when read.
pub type FlightStream = (PathBuf, Box<dyn Read + Send>, Option<SummaryRead>);

/// One open file of the flight.
struct Part {
    path: PathBuf,
    reader: PoseReader<Box<dyn Read + Send>>,
    /// Its next item, already read.
    head: Option<ReadItem>,
}

/// Streams the items of every file of a flight in time order; see the [module docs](self).
pub struct FlightReader {
    parts: Vec<Part>,
    time_source: TimeSource,
}

impl FlightReader {
    /// Opens every file of `source` and reads each one's first item; `Err` when a file cannot
    /// be opened or read at all, or the files are not in time order.
    pub fn open(source: &FlightSource, options: &ReaderOptions) -> Result<Self> {
        let options = ReaderOptions {
            message_compression: source.message_compression,
            ..options.clone()
        };
        Self::from_readers(
            source
                .files
                .iter()
                .map(|f: &FlightFile| Ok((f.path.clone(), f.open()?, f.summary()?)))
                .collect::<Result<Vec<_>>>()?,
            &options,
        )
    }

    /// A flight of already open byte streams, each named by its path, with its summary
    /// section when it was read (see [`FlightFile::summary`]).
    pub fn from_readers(streams: Vec<FlightStream>, options: &ReaderOptions) -> Result<Self> {
        let several = streams.len() > 1;
        let mut parts: Vec<Part> = Vec::with_capacity(streams.len());
        for (path, stream, summary) in streams {
            let mut reader = match summary {
                Some(summary) => PoseReader::with_summary(stream, options.clone(), summary),
                None => PoseReader::new(stream, options.clone()),
            };
            let head = reader
                .next_item()
                .map_err(|e| name_file(&path, e, several))?;
            let part = Part { path, reader, head };
            let previous = parts.iter().rev().find_map(|p| {
                let time = p.head.as_ref().map(|h| item_time(h, options.time_source))?;
                Some((p, time))
            });
            if let (Some((before, t0)), Some(t1)) = (
                previous,
                part.head
                    .as_ref()
                    .map(|h| item_time(h, options.time_source)),
            ) && t1 < t0
            {
                return Err(IngestError::Flight {
                    path: part.path.clone(),
                    detail: format!(
                        "starts at {t1} ns, {:.3} s before {} given before it: give the files \
                         in time order",
                        (t0 - t1) as f64 * 1e-9,
                        before.path.display()
                    ),
                });
            }
            parts.push(part);
        }
        Ok(Self {
            parts,
            time_source: options.time_source,
        })
    }

    /// The next item of the flight in time order; `Ok(None)` at the end. `Err` only for a file
    /// that could not be read at all.
    pub fn next_item(&mut self) -> Result<Option<ReadItem>> {
        let time_source = self.time_source;
        let next = self
            .parts
            .iter()
            .enumerate()
            .filter_map(|(i, p)| Some((item_time(p.head.as_ref()?, time_source), i)))
            .min();
        let Some((_, i)) = next else {
            return Ok(None);
        };
        let several = self.parts.len() > 1;
        let part = &mut self.parts[i];
        let refill = part
            .reader
            .next_item()
            .map_err(|e| name_file(&part.path, e, several))?;
        Ok(std::mem::replace(&mut part.head, refill))
    }

    /// Whether any file has so far lost data: a range not read, or a corrupt chunk.
    pub fn lost_data(&self) -> bool {
        self.parts.iter().any(|p| {
            let report = p.reader.report();
            report.unread_count > 0 || report.skips(crate::report::SkipReason::CorruptChunk) > 0
        })
    }

    /// The report of everything read: one file's own report, or the files' reports added up.
    pub fn into_report(self) -> IngestReport {
        let several = self.parts.len() > 1;
        let mut reports = self
            .parts
            .into_iter()
            .map(|p| (p.path, p.reader.into_report()));
        if !several {
            return reports.next().map(|(_, r)| r).unwrap_or_default();
        }
        merged_report(reports)
    }
}

/// The time an item is ordered by (as the pose reader orders them).
pub fn item_time(item: &ReadItem, time_source: TimeSource) -> u64 {
    let (stamp, log_time) = match item {
        ReadItem::Pose(p) => (p.stamp, p.log_time),
        ReadItem::Onboard(o) => (o.stamp, o.log_time),
        ReadItem::Reference(r) => (r.stamp, r.log_time),
    };
    match time_source {
        TimeSource::HeaderStamp => stamp.unwrap_or(log_time).0,
        TimeSource::LogTime => log_time.0,
    }
}

/// A file's error named by its file, when the flight has several.
fn name_file(path: &std::path::Path, error: IngestError, several: bool) -> IngestError {
    if !several {
        return error;
    }
    IngestError::Flight {
        path: path.to_owned(),
        detail: error.to_string(),
    }
}

/// The reports of several files added up: counts summed, tables merged, skips and clock jumps
/// kept in file order (up to [`MAX_KEPT`]) with their file named, the first damage kept.
pub fn merged_report(reports: impl IntoIterator<Item = (PathBuf, IngestReport)>) -> IngestReport {
    let mut total = IngestReport::default();
    let mut first = true;
    for (path, mut r) in reports {
        let file = path.display().to_string();
        merge_damage(&mut total, &mut r, &file, first);
        first = false;
        total.bytes_read += r.bytes_read;
        total.messages_read += r.messages_read;
        total.poses_decoded += r.poses_decoded;
        total.poses_emitted += r.poses_emitted;
        for (topic, t) in r.topics {
            let sum = total.topics.entry(topic).or_default();
            if sum.schema_name.is_empty() {
                sum.schema_name = t.schema_name;
            }
            sum.messages += t.messages;
            sum.poses_decoded += t.poses_decoded;
            sum.poses_emitted += t.poses_emitted;
            sum.skipped += t.skipped;
            sum.decode_errors += t.decode_errors;
            if sum.first_decode_error.is_none() {
                sum.first_decode_error = t.first_decode_error.map(|e| format!("{file}: {e}"));
            }
        }
        add_counts(&mut total.bodies, r.bodies);
        total.onboard_decoded += r.onboard_decoded;
        total.onboard_emitted += r.onboard_emitted;
        total.reference_decoded += r.reference_decoded;
        total.reference_emitted += r.reference_emitted;
        for (topic, c) in r.onboard_channels {
            match total.onboard_channels.get_mut(&topic) {
                Some(sum) => {
                    sum.samples_decoded += c.samples_decoded;
                    sum.samples_emitted += c.samples_emitted;
                }
                None => {
                    total.onboard_channels.insert(topic, c);
                }
            }
        }
        for (topic, c) in r.ignored_channels {
            match total.ignored_channels.get_mut(&topic) {
                Some(sum) => sum.messages += c.messages,
                None => {
                    total.ignored_channels.insert(topic, c);
                }
            }
        }
        add_counts(&mut total.unknown_schemas, r.unknown_schemas);
        add_counts(&mut total.skip_counts, r.skip_counts);
        for mut skip in r.skipped {
            if total.skipped.len() < MAX_KEPT {
                skip.detail = format!("{file}: {}", skip.detail);
                total.skipped.push(skip);
            }
        }
        total.renormalized_quaternions += r.renormalized_quaternions;
        total.stamp_fallbacks += r.stamp_fallbacks;
        total.clock_jump_count += r.clock_jump_count;
        let room = MAX_KEPT.saturating_sub(total.clock_jumps.len());
        total
            .clock_jumps
            .extend(r.clock_jumps.into_iter().take(room));
        if total.truncated_at_offset.is_none() && total.stopped.is_none() {
            total.truncated_at_offset = r.truncated_at_offset;
            total.stopped = r.stopped.map(|mut s| {
                s.error = format!("{file}: {}", s.error);
                s
            });
        }
        total.max_buffered_poses = total.max_buffered_poses.max(r.max_buffered_poses);
    }
    total
}

/// Adds one file's account of what it could not read (and of its summary) to `total`.
fn merge_damage(total: &mut IngestReport, r: &mut IngestReport, file: &str, first: bool) {
    let room = MAX_KEPT.saturating_sub(total.unread.len());
    total.unread.extend(
        std::mem::take(&mut r.unread)
            .into_iter()
            .take(room)
            .map(|mut u| {
                u.reason = format!("{file}: {}", u.reason);
                u
            }),
    );
    total.unread_count += r.unread_count;
    total.lossy_unread += r.lossy_unread;
    total.unread_bytes = total.unread_bytes.saturating_add(r.unread_bytes);
    total.repaired_by_index += r.repaired_by_index;
    total.declarations_from_summary += r.declarations_from_summary;
    total.unfinalized |= r.unfinalized;
    let named = |summary: SummaryUse| match summary {
        SummaryUse::Missing(why) => SummaryUse::Missing(format!("{file}: {why}")),
        other => other,
    };
    if first {
        total.summary = named(std::mem::take(&mut r.summary));
        total.recording_start = r.recording_start;
        total.messages_in_file = r.messages_in_file;
        return;
    }
    // Used only when every file's summary was; else the first reason it was not.
    if total.summary == SummaryUse::Used {
        total.summary = named(std::mem::take(&mut r.summary));
    }
    total.recording_start = match (total.recording_start, r.recording_start) {
        (Some(a), Some(b)) => Some(a.min(b)),
        _ => None,
    };
    total.messages_in_file = match (total.messages_in_file, r.messages_in_file) {
        (Some(a), Some(b)) => Some(a + b),
        _ => None,
    };
}

fn add_counts<K: Ord>(total: &mut BTreeMap<K, u64>, more: BTreeMap<K, u64>) {
    for (k, n) in more {
        *total.entry(k).or_insert(0) += n;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::recording::{RecordingOptions, RecordingWriter};
    use crate::time::Nanos;
    use nalgebra::{Point3, UnitQuaternion};

    /// An MCAP file of `uav1` poses at `times_ms`.
    fn file(times_ms: &[u64]) -> Result<Vec<u8>> {
        let mut writer = RecordingWriter::new(
            std::io::Cursor::new(Vec::new()),
            RecordingOptions::default(),
        )?;
        writer.add_drone("uav1")?;
        for &ms in times_ms {
            let t = Nanos(1_000_000_000 + ms * 1_000_000);
            let p = Point3::new(ms as f64, 0.0, 1.0);
            writer.write_pose("uav1", t, t, "world", p, UnitQuaternion::identity())?;
        }
        Ok(writer.finish()?.into_inner())
    }

    fn streams(files: Vec<Vec<u8>>) -> Vec<FlightStream> {
        files
            .into_iter()
            .enumerate()
            .map(|(i, bytes)| {
                let mut cursor = std::io::Cursor::new(bytes);
                let summary = crate::mcap_summary::read_summary(&mut cursor).ok();
                let stream: Box<dyn Read + Send> = Box::new(cursor);
                (PathBuf::from(format!("part{i}.mcap")), stream, summary)
            })
            .collect()
    }

    #[test]
    fn overlapping_files_come_out_merged_in_time_order_with_one_report() -> Result<()> {
        let files = vec![file(&[0, 10, 20, 30])?, file(&[25, 35, 45])?];
        let mut reader = FlightReader::from_readers(streams(files), &ReaderOptions::default())?;
        let mut times = Vec::new();
        while let Some(item) = reader.next_item()? {
            times.push((item_time(&item, TimeSource::LogTime) - 1_000_000_000) / 1_000_000);
        }
        assert_eq!(times, [0, 10, 20, 25, 30, 35, 45]);
        let report = reader.into_report();
        assert_eq!(report.poses_emitted, 7);
        assert_eq!(report.bodies.get("uav1"), Some(&7));
        assert_eq!(report.topics.get("/uav1/pose").map(|t| t.messages), Some(7));
        Ok(())
    }

    #[test]
    fn files_out_of_time_order_are_an_error_naming_both() -> Result<()> {
        let files = vec![file(&[500, 600])?, file(&[0, 100])?];
        let err = FlightReader::from_readers(streams(files), &ReaderOptions::default())
            .err()
            .map(|e| e.to_string());
        assert_eq!(
            err.as_deref(),
            Some(
                "part1.mcap: starts at 1000000000 ns, 0.500 s before part0.mcap given before \
                 it: give the files in time order"
            )
        );
        Ok(())
    }

    #[test]
    fn a_file_that_is_no_mcap_is_named_among_several() -> Result<()> {
        let files = vec![file(&[0])?, b"not an mcap file".to_vec()];
        let err = FlightReader::from_readers(streams(files), &ReaderOptions::default())
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert!(
            err.starts_with("part1.mcap: no message could be read"),
            "{err}"
        );
        Ok(())
    }
}
