//! `--save`'s `.rrd` file: Rerun's own encoder (`re_log_encoding::Encoder`, what its
//! `FileSink` writes with) on a writer thread of ours, fed through a short bounded queue.
//!
//! Rerun's `FileSink` queues up to 1024 messages (chunks) for its writer; a replay outruns the
//! writer's encoding and that queue alone held ~100 MB or more, so the replay used to wait for
//! the writer every few batches, idling one core each time. Here the queue holds
//! [`QUEUE_MESSAGES`] chunks (about one batch of frames): a full queue blocks Rerun's
//! forwarding thread, and with it (through the batcher's bounded channels,
//! [`BATCHER_BYTES_IN_FLIGHT`]) the twin, so memory stays bounded while the twin and the
//! encoding keep running side by side. The file is the same format, header, chunks and footer
//! (manifest), as the `FileSink`'s.

use std::path::{Path, PathBuf};
use std::sync::mpsc::{Receiver, SyncSender, sync_channel};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;

use rerun::external::re_log_encoding::{Compression, CrateVersion, Encoder, EncodingOptions};
use rerun::log::{ChunkBatcherConfig, LogMsg};
use rerun::sink::{LogSink, SinkFlushError};

/// Chunks queued for the writer thread at most.
pub(super) const QUEUE_MESSAGES: usize = 64;

/// The bytes Rerun's batcher may hold in its two channels before the twin's `send_columns`
/// blocks (Rerun's default is 100 MiB, which a replay fills).
pub(super) const BATCHER_BYTES_IN_FLIGHT: u64 = 16 * 1024 * 1024;

/// The batcher configuration for a recording whose only sink is a file.
pub(super) fn batcher_config() -> ChunkBatcherConfig {
    ChunkBatcherConfig {
        max_bytes_in_flight: BATCHER_BYTES_IN_FLIGHT,
        ..ChunkBatcherConfig::DEFAULT
    }
}

enum Command {
    Send(LogMsg),
    /// Flush the file, then answer.
    Flush(SyncSender<()>),
}

/// A Rerun log sink that writes a `.rrd` file (see the [module docs](self)).
pub(super) struct RrdFileSink {
    /// `None` once dropped (which ends the writer thread).
    commands: Option<SyncSender<Command>>,
    writer: Option<JoinHandle<()>>,
    /// The writer's first error, reported by the next flush.
    error: Arc<Mutex<Option<String>>>,
    path: PathBuf,
}

impl RrdFileSink {
    /// Creates the file (header written) and starts its writer thread; `compression` is that of
    /// each chunk.
    pub(super) fn create(path: &Path, compression: Compression) -> crate::error::Result<Self> {
        let file = std::fs::File::create(path)?;
        let options = EncodingOptions {
            compression,
            ..EncodingOptions::PROTOBUF_COMPRESSED
        };
        let encoder =
            Encoder::new_eager(CrateVersion::LOCAL, options, std::io::BufWriter::new(file))
                .map_err(crate::TwinError::rerun)?;
        let (commands, queue) = sync_channel(QUEUE_MESSAGES);
        let error = Arc::new(Mutex::new(None));
        let writer = std::thread::Builder::new()
            .name("rrd_writer".to_owned())
            .spawn({
                let error = Arc::clone(&error);
                let path = path.to_owned();
                move || write_all(encoder, &queue, &error, &path)
            })?;
        Ok(Self {
            commands: Some(commands),
            writer: Some(writer),
            error,
            path: path.to_owned(),
        })
    }

    fn take_error(&self) -> Option<String> {
        self.error.lock().ok().and_then(|mut e| e.take())
    }
}

/// The writer thread: encodes and writes each message until the sink is dropped, then the
/// footer. The first error stops it (later messages are dropped) and is kept for the flush.
fn write_all(
    mut encoder: Encoder<std::io::BufWriter<std::fs::File>>,
    queue: &Receiver<Command>,
    error: &Mutex<Option<String>>,
    path: &Path,
) {
    let fail = |what: &str, e: &dyn std::fmt::Display| {
        if let Ok(mut slot) = error.lock() {
            slot.get_or_insert_with(|| format!("{what} {}: {e}", path.display()));
        }
    };
    let mut failed = false;
    for command in queue {
        match command {
            Command::Send(msg) if !failed => {
                if let Err(e) = encoder.append(&msg) {
                    fail("writing", &e);
                    failed = true;
                }
            }
            Command::Send(_) => {}
            Command::Flush(done) => {
                if !failed && let Err(e) = encoder.flush_blocking() {
                    fail("flushing", &e);
                    failed = true;
                }
                done.send(()).ok();
            }
        }
    }
    if !failed && let Err(e) = encoder.finish() {
        fail("ending", &e);
    }
}

impl LogSink for RrdFileSink {
    fn send(&self, msg: LogMsg) {
        if let Some(commands) = &self.commands {
            // Blocks while the queue is full: the back-pressure that bounds memory.
            commands.send(Command::Send(msg)).ok();
        }
    }

    fn flush_blocking(&self, timeout: Duration) -> Result<(), SinkFlushError> {
        let commands = self
            .commands
            .as_ref()
            .ok_or_else(|| SinkFlushError::failed("the .rrd writer has stopped"))?;
        let (done, answer) = sync_channel(1);
        commands
            .send(Command::Flush(done))
            .map_err(|_| SinkFlushError::failed("the .rrd writer thread has stopped"))?;
        answer.recv_timeout(timeout).map_err(|e| match e {
            std::sync::mpsc::RecvTimeoutError::Timeout => SinkFlushError::Timeout,
            std::sync::mpsc::RecvTimeoutError::Disconnected => {
                SinkFlushError::failed("the .rrd writer thread has stopped")
            }
        })?;
        match self.take_error() {
            Some(e) => Err(SinkFlushError::failed(e)),
            None => Ok(()),
        }
    }

    fn defers_finalization_to_shutdown(&self) -> bool {
        // The footer is written when the sink is dropped.
        true
    }
}

impl Drop for RrdFileSink {
    fn drop(&mut self) {
        // Closing the queue ends the writer, which writes the footer.
        drop(self.commands.take());
        if let Some(writer) = self.writer.take()
            && writer.join().is_err()
        {
            eprintln!("error: the .rrd writer of {} panicked", self.path.display());
        }
        // Only the footer's error can be left: everything before it was flushed at the end.
        if let Some(e) = self.take_error() {
            eprintln!("error: {e}");
        }
    }
}

impl std::fmt::Debug for RrdFileSink {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RrdFileSink")
            .field("path", &self.path)
            .finish_non_exhaustive()
    }
}
