//! `quadtwin live --record raw.mcap`: every tracked pose received, written to MCAP in the
//! schema `quadtwin replay` reads (`/<body>/pose`, `geometry_msgs/msg/PoseStamped`, Z up),
//! with the chunk flushed to disk once [`FLUSH_INTERVAL`] has passed (checked on every write
//! and, by the caller, on a [`FLUSH_CHECK`] timer: no pose waits longer than the two together,
//! 0.75 s), so that after a crash or
//! `kill -9` the file is readable up to the last flush (the reader salvages a file without a
//! summary). Ctrl-C and the normal end write the summary and footer.
//!
//! Header stamp = the twin's frame time (see [`super::assemble`]), log time = wall-clock time
//! of receipt: a replay with the default `time_source = "header-stamp"` sees exactly the frames
//! the live twin saw.

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::Context as _;
use quadtwin_ingest::natnet::LiveFrame;
use quadtwin_ingest::{Nanos, RecordingOptions, RecordingWriter};

/// Time after a flush from which the next write or timer check flushes again.
pub const FLUSH_INTERVAL: Duration = Duration::from_millis(500);
/// How often the caller should call [`LiveRecorder::flush_if_due`] when nothing is written.
pub const FLUSH_CHECK: Duration = Duration::from_millis(250);

/// A live session's raw recording.
pub struct LiveRecorder {
    path: PathBuf,
    writer: RecordingWriter<BufWriter<File>>,
    /// Motive body name → topic token it is recorded under.
    topics: HashMap<String, String>,
    last_flush: Instant,
    unflushed: bool,
    poses: u64,
}

impl LiveRecorder {
    /// Creates `path` (overwriting it).
    pub fn create(path: &Path) -> anyhow::Result<Self> {
        let file = File::create(path).with_context(|| format!("creating {}", path.display()))?;
        // Small chunks: each flush closes one, and a crash loses at most the open one.
        let options = RecordingOptions {
            chunk_size_bytes: Some(256 * 1024),
            ..RecordingOptions::default()
        };
        let writer = RecordingWriter::new(BufWriter::new(file), options)
            .with_context(|| format!("starting {}", path.display()))?;
        Ok(Self {
            path: path.to_owned(),
            writer,
            topics: HashMap::new(),
            last_flush: Instant::now(),
            unflushed: false,
            poses: 0,
        })
    }

    /// Poses written so far.
    pub fn poses(&self) -> u64 {
        self.poses
    }

    /// Writes the tracked poses of `frame` at twin time `time_ns`, received at `wall_ns`.
    pub fn write(&mut self, frame: &LiveFrame, time_ns: u64, wall_ns: u64) -> anyhow::Result<()> {
        for body in frame.bodies.iter().filter(|b| b.tracking_valid) {
            let topic = match self.topics.get(&body.name) {
                Some(t) => t.clone(),
                None => {
                    let token = unique_token(&body.name, &self.topics);
                    self.writer.add_pose_source(&token)?;
                    self.topics.insert(body.name.clone(), token.clone());
                    token
                }
            };
            self.writer.write_pose(
                &topic,
                Nanos(wall_ns),
                Nanos(time_ns),
                "world",
                body.position_m,
                body.world_from_body,
            )?;
            self.poses += 1;
            self.unflushed = true;
        }
        self.flush_if_due()
    }

    /// Flushes when [`FLUSH_INTERVAL`] has passed since the last flush and something is
    /// waiting; call it on a timer too, so that a quiet stream is flushed as well.
    pub fn flush_if_due(&mut self) -> anyhow::Result<()> {
        if self.unflushed && self.last_flush.elapsed() >= FLUSH_INTERVAL {
            self.writer
                .flush()
                .with_context(|| format!("flushing {}", self.path.display()))?;
            self.last_flush = Instant::now();
            self.unflushed = false;
        }
        Ok(())
    }

    /// Writes `metadata` (e.g. the server's description and the session's counters) under
    /// `name`, then the summary and footer.
    pub fn finish(mut self, name: &str, metadata: BTreeMap<String, String>) -> anyhow::Result<()> {
        self.writer.write_metadata(name, metadata)?;
        let file = self.writer.finish()?;
        file.into_inner()
            .map_err(|e| e.into_error())
            .and_then(|f| f.sync_all())
            .with_context(|| format!("closing {}", self.path.display()))
    }
}

/// A ROS topic token for a Motive body name (`Rigid Body 1` → `Rigid_Body_1`), not yet used.
fn unique_token(name: &str, taken: &HashMap<String, String>) -> String {
    let mut token: String = name
        .chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
        .collect();
    if !token.starts_with(|c: char| c.is_ascii_alphabetic()) {
        token.insert(0, 'b');
    }
    let base = token.clone();
    let mut n = 2;
    while taken.values().any(|t| *t == token) {
        token = format!("{base}_{n}");
        n += 1;
    }
    token
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn body_names_become_distinct_topic_tokens() {
        let mut taken = HashMap::new();
        assert_eq!(unique_token("uav1", &taken), "uav1");
        assert_eq!(unique_token("Rigid Body 1", &taken), "Rigid_Body_1");
        assert_eq!(unique_token("1st", &taken), "b1st");
        taken.insert("Rigid-Body-1".to_owned(), "Rigid_Body_1".to_owned());
        assert_eq!(unique_token("Rigid Body 1", &taken), "Rigid_Body_1_2");
    }
}
