//! `quadtwin live --record raw.mcap`: every tracked pose received, written to MCAP in the
//! schema `quadtwin replay` reads (`/<body>/pose`, `geometry_msgs/msg/PoseStamped`, Z up),
//! with the chunk flushed to disk once [`FLUSH_INTERVAL`] has passed (checked on every write
//! and on a [`FLUSH_CHECK`] timer: no pose waits longer than the two together, 0.75 s), so that
//! after a crash or `kill -9` the file is readable up to the last flush (the reader salvages a
//! file without a summary). Ctrl-C and the normal end write the summary and footer.
//!
//! [`RecorderThread`] runs the recorder on a thread of its own: compressing a chunk takes
//! milliseconds for 100 drones, which the live twin would otherwise wait for (it raised the
//! 100-drone latency p99 from ~0.35 ms to ~1.7 ms).
//!
//! With a live reference stream (`--reference-udp`), each accepted reference sample is written
//! on `/formation/reference` (`geometry_msgs/msg/PointStamped`) at the twin time it was used
//! at, so that a replay with `reference.kind = "channel"` sees the same reference.
//!
//! Header stamp = the twin's frame time (see [`super::assemble`]), log time = wall-clock time
//! of receipt: a replay with the default `time_source = "header-stamp"` sees exactly the frames
//! the live twin saw.

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::mpsc::{self, RecvTimeoutError, SyncSender};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use quadtwin_ingest::natnet::LiveFrame;
use quadtwin_ingest::{Nanos, RecordingOptions, RecordingWriter};

use crate::error::Context as _;

/// Time after a flush from which the next write or timer check flushes again.
pub const FLUSH_INTERVAL: Duration = Duration::from_millis(500);
/// How often [`LiveRecorder::flush_if_due`] is called when nothing is written.
pub const FLUSH_CHECK: Duration = Duration::from_millis(250);
/// Frames handed to the [`RecorderThread`] that may wait to be written (10 s at 1000 Hz)
/// before the caller waits for the disk: the raw recording keeps every pose.
pub const RECORDER_QUEUE_FRAMES: usize = 10_000;

/// A live session's raw recording.
pub struct LiveRecorder {
    path: PathBuf,
    writer: RecordingWriter<BufWriter<File>>,
    /// Motive body name → topic token it is recorded under.
    topics: HashMap<String, String>,
    last_flush: Instant,
    unflushed: bool,
    poses: u64,
    reference_channel: bool,
}

impl LiveRecorder {
    /// Creates `path` (overwriting it).
    pub fn create(path: &Path) -> crate::error::Result<Self> {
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
            reference_channel: false,
        })
    }

    /// Poses written so far.
    pub fn poses(&self) -> u64 {
        self.poses
    }

    /// Writes the tracked poses of `frame` at twin time `time`, received at wall-clock `wall`.
    pub fn write(
        &mut self,
        frame: &LiveFrame,
        time: Nanos,
        wall: Nanos,
    ) -> crate::error::Result<()> {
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
                wall,
                time,
                "world",
                body.pose.position_in_world_m,
                body.pose.world_from_body,
            )?;
            self.poses += 1;
            self.unflushed = true;
        }
        self.flush_if_due()
    }

    /// Writes a reference sample r (m, Z up) at twin time `time`, received at wall-clock `wall`.
    pub fn write_reference(
        &mut self,
        time: Nanos,
        wall: Nanos,
        position_m: nalgebra::Point3<f64>,
    ) -> crate::error::Result<()> {
        if !self.reference_channel {
            self.writer
                .add_reference_channel(quadtwin_ingest::DEFAULT_REFERENCE_TOPIC)?;
            self.reference_channel = true;
        }
        self.writer.write_reference(wall, time, position_m)?;
        self.unflushed = true;
        self.flush_if_due()
    }

    /// Flushes when [`FLUSH_INTERVAL`] has passed since the last flush and something is
    /// waiting; call it on a timer too, so that a quiet stream is flushed as well.
    pub fn flush_if_due(&mut self) -> crate::error::Result<()> {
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
    pub fn finish(
        mut self,
        name: &str,
        metadata: BTreeMap<String, String>,
    ) -> crate::error::Result<()> {
        self.writer.write_metadata(name, metadata)?;
        let file = self.writer.finish()?;
        file.into_inner()
            .map_err(|e| e.into_error())
            .and_then(|f| f.sync_all())
            .with_context(|| format!("closing {}", self.path.display()))
    }
}

/// A [`LiveRecorder`] on a thread of its own, fed over a bounded channel.
pub struct RecorderThread {
    tx: Option<SyncSender<Received>>,
    worker: Option<JoinHandle<crate::error::Result<LiveRecorder>>>,
}

/// Something to record at twin time `time`, received at wall-clock time `wall`.
enum Received {
    Frame {
        frame: LiveFrame,
        time: Nanos,
        wall: Nanos,
    },
    Reference {
        time: Nanos,
        wall: Nanos,
        position_m: nalgebra::Point3<f64>,
    },
}

impl RecorderThread {
    /// Moves `recorder` to a new thread, which also flushes it on the [`FLUSH_CHECK`] timer.
    pub fn spawn(recorder: LiveRecorder) -> crate::error::Result<Self> {
        let (tx, rx) = mpsc::sync_channel::<Received>(RECORDER_QUEUE_FRAMES);
        let worker = std::thread::Builder::new()
            .name("recorder".into())
            .spawn(move || -> crate::error::Result<LiveRecorder> {
                // Background work, like the Rerun sink's: the twin comes first. Best effort.
                let _ = thread_priority::set_current_thread_priority(
                    thread_priority::ThreadPriority::Min,
                );
                let mut recorder = recorder;
                loop {
                    match rx.recv_timeout(FLUSH_CHECK) {
                        Ok(Received::Frame { frame, time, wall }) => {
                            recorder.write(&frame, time, wall)?;
                        }
                        Ok(Received::Reference {
                            time,
                            wall,
                            position_m,
                        }) => recorder.write_reference(time, wall, position_m)?,
                        Err(RecvTimeoutError::Timeout) => recorder.flush_if_due()?,
                        Err(RecvTimeoutError::Disconnected) => return Ok(recorder),
                    }
                }
            })
            .context("starting the recorder thread")?;
        Ok(Self {
            tx: Some(tx),
            worker: Some(worker),
        })
    }

    /// Hands `frame` over, to be written at twin time `time`, received at `wall`; waits
    /// only when [`RECORDER_QUEUE_FRAMES`] frames are still unwritten. A write error of the
    /// thread comes back here (or from [`Self::stop`]).
    pub fn write(
        &mut self,
        frame: LiveFrame,
        time: Nanos,
        wall: Nanos,
    ) -> crate::error::Result<()> {
        self.send(Received::Frame { frame, time, wall })
    }

    /// Hands a reference sample over, like [`Self::write`].
    pub fn write_reference(
        &mut self,
        time: Nanos,
        wall: Nanos,
        position_m: nalgebra::Point3<f64>,
    ) -> crate::error::Result<()> {
        self.send(Received::Reference {
            time,
            wall,
            position_m,
        })
    }

    fn send(&mut self, received: Received) -> crate::error::Result<()> {
        match self.tx.as_ref().map(|tx| tx.send(received)) {
            Some(Ok(())) => Ok(()),
            // The thread ended early: it failed; its error is the one to report.
            _ => Err(self
                .stop()
                .err()
                .unwrap_or_else(|| crate::TwinError::Sink("the recorder thread ended".to_owned()))),
        }
    }

    /// Waits until every frame handed over is written, and gives the recorder back (for
    /// [`LiveRecorder::finish`]).
    pub fn stop(&mut self) -> crate::error::Result<LiveRecorder> {
        self.tx = None;
        match self.worker.take() {
            Some(worker) => worker
                .join()
                .map_err(|_| crate::TwinError::Sink("the recorder thread panicked".to_owned()))?,
            None => Err(crate::TwinError::Sink(
                "the recorder thread was already stopped".to_owned(),
            )),
        }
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
    use quadtwin_ingest::natnet::LivePose;
    use quadtwin_ingest::{PoseReader, ReaderOptions};

    use super::*;

    fn frame(k: u32) -> LiveFrame {
        let body = |name: &str, tracked| LivePose {
            name: name.to_owned(),
            id: 1,
            pose: quadtwin_model::MeasuredPose::new(
                nalgebra::Point3::new(f64::from(k) * 0.01, 0.0, 1.0),
                nalgebra::UnitQuaternion::identity(),
            ),
            mean_error_m: 0.0,
            tracking_valid: tracked,
        };
        LiveFrame {
            frame_number: k.cast_signed(),
            received_ns: 1_000_000_000 + u64::from(k) * 4_000_000,
            server_timestamp_s: f64::from(k) * 0.004,
            latency_s: None,
            bodies: vec![
                body("uav1", true),
                body("Rigid Body 2", true),
                body("lost", false),
            ],
        }
    }

    /// The (body, header stamp) of the poses a reader gets out of `path` (salvaging a file
    /// without summary).
    fn poses_in(path: &Path) -> Vec<(String, u64)> {
        let mut reader = PoseReader::new(File::open(path).unwrap(), ReaderOptions::default());
        let mut poses = Vec::new();
        while let Some(pose) = reader.next_pose().unwrap() {
            poses.push((pose.body.to_string(), pose.stamp.map_or(0, |t| t.0)));
        }
        poses
    }

    #[test]
    fn the_recorder_thread_flushes_on_its_timer_and_writes_everything_before_stopping() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("raw.mcap");
        let mut thread = RecorderThread::spawn(LiveRecorder::create(&path).unwrap()).unwrap();
        let write = |thread: &mut RecorderThread, k: u32| {
            let frame = frame(k);
            let wall_ns = frame.received_ns;
            thread.write(frame, Nanos(u64::from(k + 1) * 4_000_000), Nanos(wall_ns))
        };
        for k in 0..10 {
            write(&mut thread, k).unwrap();
        }
        // No more writes: the thread's own timer flushes within FLUSH_INTERVAL + FLUSH_CHECK,
        // so a crash now would leave these poses readable.
        std::thread::sleep(FLUSH_INTERVAL + FLUSH_CHECK + Duration::from_millis(250));
        assert_eq!(poses_in(&path).len(), 20, "two tracked bodies × 10 frames");
        for k in 10..1000 {
            write(&mut thread, k).unwrap();
        }
        let recorder = thread.stop().unwrap();
        assert_eq!(recorder.poses(), 2000);
        recorder.finish("test", BTreeMap::new()).unwrap();
        let poses = poses_in(&path);
        assert_eq!(poses.len(), 2000);
        assert_eq!(poses[0], ("uav1".to_owned(), 4_000_000));
        assert_eq!(poses[1999], ("Rigid_Body_2".to_owned(), 1000 * 4_000_000));
        assert!(thread.stop().is_err(), "stopped once");
    }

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
