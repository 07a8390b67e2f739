//! rosbag2's `metadata.yaml`: the bag's storage, its files in order, compression, topics and
//! times (versions 1–9 of the format; fields a version lacks are optional here).

use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::error::{IngestError, Result};
use crate::time::Nanos;

/// The newest `metadata.yaml` version this reader knows (ROS 2 Jazzy and Kilted write 9).
pub const NEWEST_VERSION: u32 = 9;

/// The bag's description, as `metadata.yaml` gives it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BagMetadata {
    /// The `metadata.yaml` read.
    pub path: PathBuf,
    /// Format version.
    pub version: u32,
    /// Storage plugin (`mcap`, `sqlite3`).
    pub storage: String,
    /// The bag's files, in recording order, relative to the bag directory.
    pub relative_file_paths: Vec<String>,
    /// `compression_format` (`""`, `zstd`).
    pub compression_format: String,
    /// `compression_mode` (`""`, `file`, `message`).
    pub compression_mode: String,
    /// The first message's time.
    pub starting_time: Nanos,
    /// From the first to the last message, ns.
    pub duration_ns: u64,
    /// All messages.
    pub message_count: u64,
    /// Every topic with its type and message count, in the file's order.
    pub topics: Vec<BagTopic>,
    /// Per file, when its messages start and how many it holds (version 5 on).
    pub files: Vec<BagFile>,
}

/// One topic of the bag.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BagTopic {
    /// Topic name.
    pub name: String,
    /// Message type (`geometry_msgs/msg/PoseStamped`).
    pub message_type: String,
    /// Serialization format (`cdr`).
    pub serialization_format: String,
    /// Messages recorded on it.
    pub message_count: u64,
}

/// One file of the bag (version 5 on).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BagFile {
    /// Path relative to the bag directory.
    pub path: String,
    /// Its first message's time.
    pub starting_time: Nanos,
    /// First to last message, ns.
    pub duration_ns: u64,
    /// Messages in it.
    pub message_count: u64,
}

#[derive(Deserialize)]
struct Document {
    rosbag2_bagfile_information: Info,
}

#[derive(Deserialize)]
struct Info {
    version: u32,
    storage_identifier: String,
    #[serde(default)]
    relative_file_paths: Vec<String>,
    #[serde(default)]
    duration: Option<Duration>,
    #[serde(default)]
    starting_time: Option<Time>,
    #[serde(default)]
    message_count: u64,
    #[serde(default)]
    topics_with_message_count: Vec<TopicCount>,
    #[serde(default)]
    compression_format: Option<String>,
    #[serde(default)]
    compression_mode: Option<String>,
    #[serde(default)]
    files: Option<Vec<FileInfo>>,
}

#[derive(Deserialize)]
struct Duration {
    nanoseconds: u64,
}

#[derive(Deserialize)]
struct Time {
    nanoseconds_since_epoch: u64,
}

#[derive(Deserialize)]
struct TopicCount {
    topic_metadata: TopicMetadata,
    #[serde(default)]
    message_count: u64,
}

#[derive(Deserialize)]
struct TopicMetadata {
    name: String,
    #[serde(rename = "type")]
    message_type: String,
    #[serde(default)]
    serialization_format: String,
}

#[derive(Deserialize)]
struct FileInfo {
    path: String,
    #[serde(default)]
    starting_time: Option<Time>,
    #[serde(default)]
    duration: Option<Duration>,
    #[serde(default)]
    message_count: u64,
}

impl BagMetadata {
    /// Reads and checks `metadata.yaml` at `path`.
    pub fn read(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|source| IngestError::Open {
            path: path.to_owned(),
            source,
        })?;
        Self::parse(&text, path)
    }

    /// Parses the text of a `metadata.yaml` (`path` names it in errors).
    pub fn parse(text: &str, path: &Path) -> Result<Self> {
        let bad = |detail: String| IngestError::Flight {
            path: path.to_owned(),
            detail,
        };
        let document: Document = serde_yaml_ng::from_str(text)
            .map_err(|e| bad(format!("not a rosbag2 metadata.yaml: {e}")))?;
        let info = document.rosbag2_bagfile_information;
        if info.version == 0 || info.version > NEWEST_VERSION {
            return Err(bad(format!(
                "rosbag2 metadata version {} is not one this reader knows (1–{NEWEST_VERSION})",
                info.version
            )));
        }
        let files: Vec<BagFile> = info
            .files
            .unwrap_or_default()
            .into_iter()
            .map(|f| BagFile {
                path: f.path,
                starting_time: Nanos(f.starting_time.map_or(0, |t| t.nanoseconds_since_epoch)),
                duration_ns: f.duration.map_or(0, |d| d.nanoseconds),
                message_count: f.message_count,
            })
            .collect();
        let relative_file_paths = if info.relative_file_paths.is_empty() {
            files.iter().map(|f| f.path.clone()).collect()
        } else {
            info.relative_file_paths
        };
        if relative_file_paths.is_empty() {
            return Err(bad(
                "lists no file (relative_file_paths is empty)".to_owned()
            ));
        }
        Ok(Self {
            path: path.to_owned(),
            version: info.version,
            storage: info.storage_identifier,
            relative_file_paths,
            compression_format: info.compression_format.unwrap_or_default(),
            compression_mode: info.compression_mode.unwrap_or_default(),
            starting_time: Nanos(info.starting_time.map_or(0, |t| t.nanoseconds_since_epoch)),
            duration_ns: info.duration.map_or(0, |d| d.nanoseconds),
            message_count: info.message_count,
            topics: info
                .topics_with_message_count
                .into_iter()
                .map(|t| BagTopic {
                    name: t.topic_metadata.name,
                    message_type: t.topic_metadata.message_type,
                    serialization_format: t.topic_metadata.serialization_format,
                    message_count: t.message_count,
                })
                .collect(),
            files,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A version-4 file as ROS 2 Galactic's recorder wrote it (no `files`, QoS as a string).
    const GALACTIC: &str = r#"
rosbag2_bagfile_information:
  version: 4
  storage_identifier: sqlite3
  relative_file_paths:
    - flight_0.db3
  duration:
    nanoseconds: 30000000000
  starting_time:
    nanoseconds_since_epoch: 1767225600000000000
  message_count: 28800
  topics_with_message_count:
    - topic_metadata:
        name: /uav1/pose
        type: geometry_msgs/msg/PoseStamped
        serialization_format: cdr
        offered_qos_profiles: "- history: 3\n  depth: 0\n"
      message_count: 7200
  compression_format: ""
  compression_mode: ""
"#;

    #[test]
    fn a_version_4_file_without_a_file_table() -> Result<()> {
        let meta = BagMetadata::parse(GALACTIC, Path::new("bag/metadata.yaml"))?;
        assert_eq!(meta.version, 4);
        assert_eq!(meta.storage, "sqlite3");
        assert_eq!(meta.relative_file_paths, ["flight_0.db3"]);
        assert!(meta.files.is_empty());
        assert_eq!(meta.duration_ns, 30_000_000_000);
        assert_eq!(meta.topics.len(), 1);
        assert_eq!(meta.topics[0].message_count, 7200);
        assert_eq!(meta.topics[0].message_type, "geometry_msgs/msg/PoseStamped");
        Ok(())
    }

    #[test]
    fn unknown_versions_and_other_yaml_are_errors_naming_the_file() {
        let newer = GALACTIC.replace("version: 4", "version: 10");
        let err = BagMetadata::parse(&newer, Path::new("b/metadata.yaml"))
            .err()
            .map(|e| e.to_string());
        assert_eq!(
            err.as_deref(),
            Some("b/metadata.yaml: rosbag2 metadata version 10 is not one this reader knows (1–9)")
        );
        let err = BagMetadata::parse("name: x\n", Path::new("b/metadata.yaml"))
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert!(
            err.starts_with("b/metadata.yaml: not a rosbag2 metadata.yaml: "),
            "{err}"
        );
    }
}
