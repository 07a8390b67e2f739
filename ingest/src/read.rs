//! A minimal reader: what a recording holds, for round-trip tests and quick checks.

use std::collections::BTreeMap;

use crate::error::Result;
use crate::time::Nanos;

/// One channel of a recording and its messages.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ChannelSummary {
    /// Topic, e.g. `/cf1/pose`.
    pub topic: String,
    /// Schema name, if the channel has a schema.
    pub schema_name: Option<String>,
    /// Schema encoding, e.g. `ros2msg`, if the channel has a schema.
    pub schema_encoding: Option<String>,
    /// Message encoding, e.g. `cdr`.
    pub message_encoding: String,
    /// Number of messages.
    pub message_count: u64,
    /// Log time of the earliest message.
    pub first_log_time: Option<Nanos>,
    /// Log time of the latest message.
    pub last_log_time: Option<Nanos>,
}

/// What [`summarize`] found in a recording.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RecordingSummary {
    /// Channels, sorted by topic.
    pub channels: Vec<ChannelSummary>,
    /// Whether the file has a summary section.
    pub has_summary_section: bool,
    /// Number of chunk index records in the summary section.
    pub chunk_index_count: usize,
    /// Metadata records, by name.
    pub metadata: BTreeMap<String, BTreeMap<String, String>>,
}

impl RecordingSummary {
    /// The channel on `topic`, if any.
    pub fn channel(&self, topic: &str) -> Option<&ChannelSummary> {
        self.channels.iter().find(|c| c.topic == topic)
    }
}

/// Reads a whole MCAP file in memory: channels from the summary (if any) and every message.
pub fn summarize(bytes: &[u8]) -> Result<RecordingSummary> {
    let summary = mcap::Summary::read(bytes)?;
    let mut channels: BTreeMap<u16, ChannelSummary> = BTreeMap::new();
    let mut metadata = BTreeMap::new();

    if let Some(summary) = &summary {
        for channel in summary.channels.values() {
            channels.insert(channel.id, channel_summary(channel));
        }
        for index in &summary.metadata_indexes {
            let record = mcap::read::metadata(bytes, index)?;
            metadata.insert(record.name, record.metadata);
        }
    }

    for message in mcap::MessageStream::new(bytes)? {
        let message = message?;
        let log_time = Nanos(message.log_time);
        let entry = channels
            .entry(message.channel.id)
            .or_insert_with(|| channel_summary(&message.channel));
        entry.message_count += 1;
        entry.first_log_time = Some(entry.first_log_time.map_or(log_time, |t| t.min(log_time)));
        entry.last_log_time = Some(entry.last_log_time.map_or(log_time, |t| t.max(log_time)));
    }

    let mut channels: Vec<ChannelSummary> = channels.into_values().collect();
    channels.sort_by(|a, b| a.topic.cmp(&b.topic));
    Ok(RecordingSummary {
        channels,
        has_summary_section: summary.is_some(),
        chunk_index_count: summary.as_ref().map_or(0, |s| s.chunk_indexes.len()),
        metadata,
    })
}

fn channel_summary(channel: &mcap::Channel<'_>) -> ChannelSummary {
    ChannelSummary {
        topic: channel.topic.clone(),
        schema_name: channel.schema.as_ref().map(|s| s.name.clone()),
        schema_encoding: channel.schema.as_ref().map(|s| s.encoding.clone()),
        message_encoding: channel.message_encoding.clone(),
        message_count: 0,
        first_log_time: None,
        last_log_time: None,
    }
}
