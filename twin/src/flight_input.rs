//! What the replay reads, and what it says about what it read: the flight's files opened
//! (progress counted on the bytes on disk), the configured drones the recording has no pose
//! of, and the verdicts on channels that gave nothing (unknown schemas, messages that all
//! failed to decode).
//!
//! A configured drone without a single pose in the recording is an input error: its
//! neighbours' formation errors would be computed against a member that is not there. With
//! `--allow-missing-drones` the flight is first scanned for its bodies, and the drones it has
//! no pose of are left out of the twin: the twin's formation is the configured one without
//! them (their edges gone), as if the others could not see them; every output says so.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufReader, Read};

use indicatif::ProgressBar;
use quadtwin_ingest::{
    FlightReader, FlightSource, FlightStream, IngestReport, ReaderOptions, SkipReason, SummaryRead,
};
use quadtwin_model::graph::FormationGraph;

use crate::error::Context as _;
use crate::twin_config::TwinConfig;

/// Read buffer of a file, bytes.
const FILE_BUFFER: usize = 1 << 16;

/// Counts the bytes read, for the progress bar.
struct Counting<R> {
    inner: R,
    bar: ProgressBar,
}

impl<R: Read> Read for Counting<R> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let n = self.inner.read(buf)?;
        self.bar.inc(n as u64);
        Ok(n)
    }
}

/// The reader options of `config` for `source` (its message compression).
pub fn reader_options(source: &FlightSource, config: &TwinConfig) -> ReaderOptions {
    ReaderOptions {
        message_compression: source.message_compression,
        ..config.reader.clone()
    }
}

/// Opens every file of `source`, the bytes on disk counted on `bar`, with its summary section
/// when it has one, and reads each one's first item. Also gives the recording's own start (the
/// earliest start of the files' statistics), to which flight time is anchored.
pub fn open(
    source: &FlightSource,
    options: &ReaderOptions,
    bar: &ProgressBar,
) -> crate::error::Result<(FlightReader, Option<u64>)> {
    let mut recording_start_ns: Option<u64> = None;
    let streams = source
        .files
        .iter()
        .map(|f| {
            let summary = f.summary()?;
            if let Some(SummaryRead::Found(s)) = &summary
                && let Some(stats) = s.statistics
            {
                let start = stats.message_start_time;
                recording_start_ns = Some(recording_start_ns.map_or(start, |t| t.min(start)));
            }
            let file =
                File::open(&f.path).with_context(|| format!("opening {}", f.path.display()))?;
            let counted = Counting {
                inner: BufReader::with_capacity(FILE_BUFFER, file),
                bar: bar.clone(),
            };
            let stream = f.compression.stream(counted, &f.path)?;
            Ok((f.path.clone(), stream, summary))
        })
        .collect::<crate::error::Result<Vec<FlightStream>>>()?;
    Ok((
        FlightReader::from_readers(streams, options)?,
        recording_start_ns,
    ))
}

/// The configured drones of which `report` has no pose.
pub fn missing_drones(config: &TwinConfig, report: &IngestReport) -> Vec<String> {
    config
        .scenario
        .drones
        .iter()
        .filter(|d| !report.bodies.contains_key(&d.name))
        .map(|d| d.name.clone())
        .collect()
}

/// Reads the whole flight for its bodies (the `--allow-missing-drones` scan) and gives the
/// configured drones it has no pose of.
pub fn scan_for_missing(
    source: &FlightSource,
    config: &TwinConfig,
) -> crate::error::Result<Vec<String>> {
    let (mut reader, _) = open(
        source,
        &reader_options(source, config),
        &ProgressBar::hidden(),
    )?;
    while reader.next_item()?.is_some() {}
    Ok(missing_drones(config, &reader.into_report()))
}

/// `config` without the drones named in `missing`: their edges and leader roles gone. An error
/// when what is left is no formation the twin can run (no drone, or a group without a leader).
pub fn without_drones(config: &TwinConfig, missing: &[String]) -> crate::error::Result<TwinConfig> {
    let scenario = &config.scenario;
    let kept: Vec<usize> = (0..scenario.drones.len())
        .filter(|&i| !missing.contains(&scenario.drones[i].name))
        .collect();
    if kept.is_empty() {
        return Err(crate::TwinError::Flight(
            "no configured drone has a pose in the recording".to_owned(),
        ));
    }
    let new_index = |old: usize| kept.iter().position(|&k| k == old);
    let edges: Vec<(usize, usize)> = scenario
        .graph
        .edges()
        .into_iter()
        .filter_map(|(a, b)| Some((new_index(a)?, new_index(b)?)))
        .collect();
    let leaders: Vec<usize> = kept
        .iter()
        .enumerate()
        .filter(|&(_, &old)| scenario.graph.is_leader(old))
        .map(|(new, _)| new)
        .collect();
    let names: Vec<&str> = kept
        .iter()
        .map(|&i| scenario.drones[i].name.as_str())
        .collect();
    let graph = FormationGraph::new(kept.len(), &edges, &leaders)
        .and_then(|g| g.check_invertible().map(|()| g))
        .map_err(|e| {
            crate::TwinError::Flight(format!(
                "without {} the formation of {} cannot be run: {e} (drones by index: {})",
                missing.join(", "),
                config.origin,
                names.join(", ")
            ))
        })?;
    let mut reduced = config.clone();
    reduced.scenario.drones = kept.iter().map(|&i| scenario.drones[i].clone()).collect();
    reduced.scenario.graph = graph;
    reduced.toml = format!(
        "# --allow-missing-drones: {} had no pose in the recording and are left out of the twin\n{}",
        missing.join(", "),
        config.toml
    );
    Ok(reduced)
}

/// The error for configured drones without a pose, naming the bodies seen and the mapping to
/// add.
pub fn missing_error(
    label: &str,
    config: &TwinConfig,
    missing: &[String],
    report: &IngestReport,
) -> crate::TwinError {
    let seen: Vec<&str> = report.bodies.keys().map(String::as_str).collect();
    let configured = |body: &String| config.scenario.drones.iter().any(|d| d.name == *body);
    let (what, verb) = match missing {
        [_] => ("drone", "has"),
        _ => ("drones", "have"),
    };
    let candidate = report
        .bodies
        .keys()
        .find(|b| !configured(b))
        .map_or("BODY", String::as_str);
    let first = missing.first().map_or("", String::as_str);
    let failures = decode_verdicts(report);
    crate::TwinError::Flight(format!(
        "{label}: configured {what} {} {verb} no pose in the recording (bodies seen: {}){}. If \
         one of the bodies is {first}, map it in the formation config ([[drones]] name = \
         \"{first}\" with source = \"{candidate}\"); or replay with --allow-missing-drones to \
         leave {} out of the twin",
        missing.join(", "),
        if seen.is_empty() {
            "none".to_owned()
        } else {
            seen.join(", ")
        },
        if failures.is_empty() {
            String::new()
        } else {
            format!("; {}", failures.join("; "))
        },
        if missing.len() == 1 { "it" } else { "them" }
    ))
}

/// Why a recording gave no pose of a configured drone, as far as the report tells: channels
/// whose every message failed to decode, channels of unknown schemas, or no message at all.
/// Empty when none of these applies.
pub fn why_no_pose(report: &IngestReport) -> String {
    let mut reasons = decode_verdicts(report);
    for (topic, schema, messages) in unknown_schema_channels(report) {
        reasons.push(format!(
            "{topic} has the unknown schema {schema} ({messages} messages)"
        ));
    }
    if report.messages_read == 0 {
        reasons.push("the recording holds no message".to_owned());
    }
    if reasons.is_empty() {
        return String::new();
    }
    format!(" because {}", reasons.join("; "))
}

/// "every message of /x failed to decode: <first error>", per pose channel where it is so.
pub fn decode_verdicts(report: &IngestReport) -> Vec<String> {
    report
        .topics
        .iter()
        .filter(|(_, t)| t.messages > 0 && t.decode_errors == t.messages)
        .map(|(topic, t)| {
            format!(
                "every message of {topic} failed to decode: {}",
                t.first_decode_error.as_deref().unwrap_or("")
            )
        })
        .collect()
}

/// Channels of unknown schemas that carried messages: (topic, schema name, messages).
fn unknown_schema_channels(report: &IngestReport) -> Vec<(&str, String, u64)> {
    report
        .ignored_channels
        .iter()
        .filter(|(_, c)| !c.reason.is_empty() && c.messages > 0)
        .map(|(topic, c)| {
            let schema = if c.schema_name.is_empty() {
                "(none)".to_owned()
            } else {
                c.schema_name.clone()
            };
            (topic.as_str(), schema, c.messages)
        })
        .collect()
}

/// The input skips of the report, by reason: unknown schemas per schema name and topic (with
/// the messages skipped), channels whose every message failed to decode, then every other
/// reason with its count.
pub fn input_skips(report: &IngestReport) -> BTreeMap<String, u64> {
    let mut skips = BTreeMap::new();
    let unknown = unknown_schema_channels(report);
    for (reason, n) in &report.skip_counts {
        if *reason == SkipReason::UnknownSchema && !unknown.is_empty() {
            continue; // told per schema and topic below
        }
        skips.insert(reason.to_string(), *n);
    }
    for (topic, schema, messages) in unknown {
        skips.insert(
            format!("{} {schema} on {topic}", SkipReason::UnknownSchema),
            messages,
        );
    }
    for verdict in decode_verdicts(report) {
        let topic = verdict
            .strip_prefix("every message of ")
            .and_then(|rest| rest.split(' ').next())
            .unwrap_or("");
        let messages = report.topics.get(topic).map_or(0, |t| t.messages);
        skips.insert(verdict, messages);
    }
    skips
}

/// A rosbag2 bag's own description of itself (`metadata.yaml`), for the report.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct RecordingInfo {
    /// `metadata.yaml` format version.
    pub rosbag2_version: u32,
    /// Storage plugin.
    pub storage: String,
    /// The bag's files, in order.
    pub files: Vec<String>,
    /// `compression_mode`/`compression_format` (`"file zstd"`), empty when not compressed.
    pub compression: String,
    /// Its first message's time, ns since the epoch.
    pub starting_time_ns: u64,
    /// First to last message, s.
    pub duration_s: f64,
    /// All messages.
    pub message_count: u64,
    /// Every topic: name, type and message count.
    pub topics: Vec<RecordedTopic>,
}

/// One topic of a bag, as `metadata.yaml` lists it.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct RecordedTopic {
    /// Topic name.
    pub name: String,
    /// Message type.
    #[serde(rename = "type")]
    pub message_type: String,
    /// Messages recorded.
    pub message_count: u64,
}

/// What the bag of `source` says of itself; `None` for MCAP files given directly.
pub fn recording_info(source: &FlightSource) -> Option<RecordingInfo> {
    let bag = source.bag.as_ref()?;
    Some(RecordingInfo {
        rosbag2_version: bag.version,
        storage: bag.storage.clone(),
        files: bag.relative_file_paths.clone(),
        compression: format!("{} {}", bag.compression_mode, bag.compression_format)
            .trim()
            .to_owned(),
        starting_time_ns: bag.starting_time.0,
        duration_s: bag.duration_ns as f64 * 1e-9,
        message_count: bag.message_count,
        topics: bag
            .topics
            .iter()
            .map(|t| RecordedTopic {
                name: t.name.clone(),
                message_type: t.message_type.clone(),
                message_count: t.message_count,
            })
            .collect(),
    })
}
