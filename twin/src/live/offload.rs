//! A sink on its own thread: the twin hands each frame over a bounded channel and goes on, so
//! that the Rerun sink's batch encoding (tens of milliseconds for a second of 100 drones) does
//! not stall the live twin. The hand-over is the "Rerun log enqueue" of the latency figures,
//! as Rerun's own `log` enqueues to its batcher thread.
//!
//! [`OffloadedSink::spawn_background`] also lowers the thread to the lowest scheduling priority
//! (nice 19 on Linux) before it builds the sink, so that the threads the sink starts (Rerun's
//! batcher and file writer) inherit it: on a busy machine the scheduler then lets the twin run
//! as soon as a frame arrives, instead of finishing a slice of Rerun's encoding first. The
//! twin's alerts and decisions come first; its Rerun output is background work.
//!
//! When the sink thread falls behind by [`CAPACITY`] messages (a viewer that cannot keep up),
//! new frames are skipped and counted ([`OffloadedSink::frames_skipped`]) instead of making the
//! twin wait: memory stays bounded and the twin, which shares its thread with the NatNet client,
//! never stalls on its Rerun output. The set-up and the events are never skipped (the twin
//! waits for room for them; they are rare). The first error of the inner sink is returned by
//! the next call and by `finish`.

use std::sync::mpsc::{self, Receiver, SyncSender, TrySendError};
use std::thread::JoinHandle;

use crate::engine::{OnboardSample, TwinEvent, TwinFrame, TwinSetup, TwinSink};
use crate::error::Context as _;

/// Messages the channel holds before the twin waits for the sink thread.
pub const CAPACITY: usize = 4096;

/// Messages the channel of a [lossless](OffloadedSink::spawn_lossless) sink holds: a replay
/// waits for the sink thread instead of skipping, so a short queue suffices, and its frames
/// keep coming back for reuse.
pub const LOSSLESS_CAPACITY: usize = 8;

/// Frames a lossless sink hands over at once: one hand-over (and at most one wake-up of the
/// other thread) per this many frames instead of per frame, which cost more system time than
/// the sink's work saved on the twin's thread.
pub const LOSSLESS_FRAME_BATCH: usize = 64;

/// Frames the sink thread hands back for reuse: the twin refills a returned frame in place
/// instead of allocating its Vecs anew, and no frame is freed on the other thread (glibc's
/// cross-thread frees are slow).
const SPARE_FRAMES: usize = 64;

enum Message {
    Setup(Box<TwinSetup>),
    Frame(Box<TwinFrame>),
    /// A lossless sink's frames, in order (boxed: each goes back on its own as a spare).
    #[allow(clippy::vec_box)]
    Frames(Vec<Box<TwinFrame>>),
    Event(TwinEvent),
    Onboard(OnboardSample),
    Aligned(crate::align::AlignmentReport),
    Note(f64, String, bool),
    Diagnosis(TwinEvent, Box<crate::diagnosis::Diagnosis>),
}

/// Runs an inner [`TwinSink`] on a thread of its own.
pub struct OffloadedSink {
    tx: Option<SyncSender<Message>>,
    spare: Receiver<Box<TwinFrame>>,
    worker: Option<JoinHandle<crate::error::Result<()>>>,
    frames_skipped: u64,
    /// Whether a frame waits for room in the channel (a replay) instead of being skipped.
    lossless: bool,
    /// A lossless sink's frames not handed over yet (sent before any other message).
    #[allow(clippy::vec_box)] // boxed: each frame goes back on its own as a spare
    pending: Vec<Box<TwinFrame>>,
}

impl OffloadedSink {
    /// Moves `inner` to a new thread named `name`.
    pub fn spawn(name: &str, inner: Box<dyn TwinSink + Send>) -> crate::error::Result<Self> {
        Self::start(name, false, (CAPACITY, SPARE_FRAMES), move || Ok(inner))
    }

    /// Starts a thread named `name` and builds the sink there with `make`; no frame is ever
    /// skipped: the twin waits while [`LOSSLESS_CAPACITY`] messages are queued (a replay,
    /// whose every frame must reach the file, with the sink's work beside the twin's on
    /// another core). `make`'s error is returned here.
    pub fn spawn_lossless<F>(name: &str, make: F) -> crate::error::Result<Self>
    where
        F: FnOnce() -> crate::error::Result<Box<dyn TwinSink + Send>> + Send + 'static,
    {
        // Every frame in flight can come back: the queue's batches, the one being handled and
        // the one being filled.
        let spares = (LOSSLESS_CAPACITY + 2) * LOSSLESS_FRAME_BATCH;
        let mut sink = Self::start(name, false, (LOSSLESS_CAPACITY, spares), make)?;
        sink.lossless = true;
        Ok(sink)
    }

    /// Starts a thread named `name` at the lowest scheduling priority and builds the sink
    /// there with `make` (whose threads inherit the priority); `make`'s error is returned here.
    pub fn spawn_background<F>(name: &str, make: F) -> crate::error::Result<Self>
    where
        F: FnOnce() -> crate::error::Result<Box<dyn TwinSink + Send>> + Send + 'static,
    {
        Self::start(name, true, (CAPACITY, SPARE_FRAMES), make)
    }

    /// `capacity` messages queued at most, `spares` frames handed back at most.
    fn start<F>(
        name: &str,
        background: bool,
        (capacity, spares): (usize, usize),
        make: F,
    ) -> crate::error::Result<Self>
    where
        F: FnOnce() -> crate::error::Result<Box<dyn TwinSink + Send>> + Send + 'static,
    {
        let (tx, rx) = mpsc::sync_channel(capacity);
        let (spare_tx, spare) = mpsc::sync_channel(spares);
        let (built_tx, built) = mpsc::sync_channel::<crate::error::Result<()>>(1);
        let worker = std::thread::Builder::new()
            .name(name.to_owned())
            .spawn(move || {
                if background {
                    // Best effort: where the OS refuses, Rerun merely competes as before.
                    let _ = thread_priority::set_current_thread_priority(
                        thread_priority::ThreadPriority::Min,
                    );
                }
                let inner = match make() {
                    Ok(inner) => {
                        let _ = built_tx.send(Ok(()));
                        inner
                    }
                    Err(e) => {
                        let _ = built_tx.send(Err(e));
                        return Ok(());
                    }
                };
                work(inner, &rx, &spare_tx)
            })
            .context("starting the sink thread")?;
        built.recv().map_err(|_| {
            crate::TwinError::Sink("the sink thread ended before its sink was built".to_owned())
        })??;
        Ok(Self {
            tx: Some(tx),
            spare,
            worker: Some(worker),
            frames_skipped: 0,
            lossless: false,
            pending: Vec::new(),
        })
    }

    /// Frames not handed to the inner sink because its thread was [`CAPACITY`] messages behind.
    pub fn frames_skipped(&self) -> u64 {
        self.frames_skipped
    }

    fn send(&mut self, message: Message) -> crate::error::Result<()> {
        self.send_pending()?;
        self.send_now(message)
    }

    /// A lossless sink's pending frames, handed over.
    fn send_pending(&mut self) -> crate::error::Result<()> {
        if self.pending.is_empty() {
            return Ok(());
        }
        let frames = std::mem::replace(&mut self.pending, Vec::with_capacity(LOSSLESS_FRAME_BATCH));
        self.send_now(Message::Frames(frames))
    }

    fn send_now(&mut self, message: Message) -> crate::error::Result<()> {
        match self.tx.as_ref().map(|tx| tx.send(message)) {
            Some(Ok(())) => Ok(()),
            _ => Err(self.ended_early()),
        }
    }

    /// The worker ended before `finish`: it failed, and its error is the one to report.
    fn ended_early(&mut self) -> crate::TwinError {
        self.join()
            .err()
            .unwrap_or_else(|| crate::TwinError::Sink("the sink thread ended".to_owned()))
    }

    fn join(&mut self) -> crate::error::Result<()> {
        self.tx = None;
        match self.worker.take() {
            Some(worker) => worker
                .join()
                .map_err(|_| crate::TwinError::Sink("the sink thread panicked".to_owned()))?,
            None => Ok(()),
        }
    }
}

fn work(
    mut inner: Box<dyn TwinSink + Send>,
    rx: &Receiver<Message>,
    spare: &SyncSender<Box<TwinFrame>>,
) -> crate::error::Result<()> {
    // Ends when the sender is dropped (finish) after everything queued was handled.
    for message in rx {
        match message {
            Message::Setup(setup) => inner.setup(&setup)?,
            Message::Frame(frame) => {
                inner.frame(&frame)?;
                // Back to the twin; when it holds enough spares already, dropped here.
                let _ = spare.try_send(frame);
            }
            Message::Frames(frames) => {
                for frame in frames {
                    inner.frame(&frame)?;
                    let _ = spare.try_send(frame);
                }
            }
            Message::Event(event) => inner.event(&event)?,
            Message::Onboard(sample) => inner.onboard(&sample)?,
            Message::Aligned(alignment) => inner.aligned(&alignment)?,
            Message::Note(time_s, text, warning) => inner.monitor_note(time_s, &text, warning)?,
            Message::Diagnosis(event, diagnosis) => inner.diagnosis(&event, &diagnosis)?,
        }
    }
    inner.finish()
}

impl TwinSink for OffloadedSink {
    fn setup(&mut self, setup: &TwinSetup) -> crate::error::Result<()> {
        self.send(Message::Setup(Box::new(setup.clone())))
    }
    fn frame(&mut self, frame: &TwinFrame) -> crate::error::Result<()> {
        let copy = match self.spare.try_recv() {
            Ok(mut spare) => {
                refill(&mut spare, frame);
                spare
            }
            Err(_) => Box::new(frame.clone()),
        };
        if self.lossless {
            self.pending.push(copy);
            if self.pending.len() >= LOSSLESS_FRAME_BATCH {
                self.send_pending()?;
            }
            return Ok(());
        }
        match self.tx.as_ref().map(|tx| tx.try_send(Message::Frame(copy))) {
            Some(Ok(())) => Ok(()),
            Some(Err(TrySendError::Full(_))) => {
                self.frames_skipped += 1;
                Ok(())
            }
            _ => Err(self.ended_early()),
        }
    }
    fn event(&mut self, event: &TwinEvent) -> crate::error::Result<()> {
        self.send(Message::Event(event.clone()))
    }
    fn onboard(&mut self, sample: &OnboardSample) -> crate::error::Result<()> {
        self.send(Message::Onboard(*sample))
    }
    fn aligned(&mut self, alignment: &crate::align::AlignmentReport) -> crate::error::Result<()> {
        self.send(Message::Aligned(*alignment))
    }

    fn diagnosis(
        &mut self,
        event: &TwinEvent,
        diagnosis: &crate::diagnosis::Diagnosis,
    ) -> crate::error::Result<()> {
        self.send(Message::Diagnosis(
            event.clone(),
            Box::new(diagnosis.clone()),
        ))
    }

    fn monitor_note(&mut self, time_s: f64, text: &str, warning: bool) -> crate::error::Result<()> {
        self.send(Message::Note(time_s, text.to_owned(), warning))
    }
    fn finish(&mut self) -> crate::error::Result<()> {
        self.send_pending()?;
        self.join()
    }
}

/// `*frame = source.clone()`, reusing `frame`'s allocations (the derived `clone_from` would not).
fn refill(frame: &mut TwinFrame, source: &TwinFrame) {
    frame.time_s = source.time_s;
    frame.log_time_ns = source.log_time_ns;
    frame.reference_m = source.reference_m;
    frame.drones.clone_from(&source.drones);
    frame.edge_distances_m.clone_from(&source.edge_distances_m);
    frame
        .edge_desired_distances_m
        .clone_from(&source.edge_desired_distances_m);
}

impl Drop for OffloadedSink {
    fn drop(&mut self) {
        let _ = self.join();
    }
}

#[cfg(test)]
mod tests {
    use std::sync::{Arc, Mutex};

    use super::*;

    /// Records what it gets; fails on the frame at `fail_at`.
    struct Log {
        seen: Arc<Mutex<Vec<String>>>,
        fail_at: Option<f64>,
    }

    impl TwinSink for Log {
        fn setup(&mut self, _: &TwinSetup) -> crate::error::Result<()> {
            self.seen.lock().unwrap().push("setup".into());
            Ok(())
        }
        fn frame(&mut self, frame: &TwinFrame) -> crate::error::Result<()> {
            if self.fail_at == Some(frame.time_s) {
                return Err(crate::TwinError::Sink(format!(
                    "disk full at {}",
                    frame.time_s
                )));
            }
            self.seen
                .lock()
                .unwrap()
                .push(format!("frame {}", frame.time_s));
            Ok(())
        }
        fn event(&mut self, _: &TwinEvent) -> crate::error::Result<()> {
            Ok(())
        }
        fn finish(&mut self) -> crate::error::Result<()> {
            self.seen.lock().unwrap().push("finish".into());
            Ok(())
        }
    }

    fn frame(time_s: f64) -> TwinFrame {
        TwinFrame {
            time_s,
            log_time_ns: 0,
            reference_m: nalgebra::Vector3::zeros(),
            drones: vec![],
            edge_distances_m: vec![],
            edge_desired_distances_m: vec![],
        }
    }

    fn setup() -> TwinSetup {
        TwinSetup {
            drones: vec![],
            edges: vec![],
            leaders: vec![],
            threshold_rad: 0.1,
            config_toml: String::new(),
            formation_report: String::new(),
            epoch_ns: 0,
        }
    }

    #[test]
    fn everything_reaches_the_inner_sink_in_order_and_finish_waits_for_it() {
        let seen = Arc::new(Mutex::new(Vec::new()));
        let inner = Log {
            seen: Arc::clone(&seen),
            fail_at: None,
        };
        let mut sink = OffloadedSink::spawn("test-sink", Box::new(inner)).unwrap();
        sink.setup(&setup()).unwrap();
        // The set-up and the frames fit in the channel: none can be skipped.
        let frames = CAPACITY - 1;
        for k in 0..frames as u32 {
            sink.frame(&frame(f64::from(k))).unwrap();
        }
        sink.finish().unwrap();
        assert_eq!(sink.frames_skipped(), 0);
        let seen = seen.lock().unwrap();
        assert_eq!(seen.len(), frames + 2);
        assert_eq!(seen[0], "setup");
        assert_eq!(seen[1], "frame 0");
        assert_eq!(seen[frames], format!("frame {}", frames - 1));
        assert_eq!(seen[frames + 1], "finish");
    }

    #[test]
    fn frames_beyond_a_stalled_sink_are_skipped_and_counted_and_events_still_arrive() {
        /// Blocks on its first frame until the test opens the gate.
        struct Stalled {
            gate: Arc<(Mutex<bool>, std::sync::Condvar)>,
            log: Log,
        }
        impl TwinSink for Stalled {
            fn setup(&mut self, s: &TwinSetup) -> crate::error::Result<()> {
                self.log.setup(s)
            }
            fn frame(&mut self, frame: &TwinFrame) -> crate::error::Result<()> {
                let (open, opened) = &*self.gate;
                let mut open = open.lock().unwrap();
                while !*open {
                    open = opened.wait(open).unwrap();
                }
                drop(open);
                self.log.frame(frame)
            }
            fn event(&mut self, _: &TwinEvent) -> crate::error::Result<()> {
                self.log.seen.lock().unwrap().push("event".into());
                Ok(())
            }
            fn finish(&mut self) -> crate::error::Result<()> {
                self.log.finish()
            }
        }
        let seen = Arc::new(Mutex::new(Vec::new()));
        let gate = Arc::new((Mutex::new(false), std::sync::Condvar::new()));
        let inner = Stalled {
            gate: Arc::clone(&gate),
            log: Log {
                seen: Arc::clone(&seen),
                fail_at: None,
            },
        };
        let mut sink = OffloadedSink::spawn("test-sink", Box::new(inner)).unwrap();
        sink.setup(&setup()).unwrap();
        let sent = CAPACITY + 100;
        for k in 0..sent as u32 {
            sink.frame(&frame(f64::from(k))).unwrap();
        }
        // The worker holds at most one frame and the channel CAPACITY messages (the set-up among
        // them if the worker had not taken it yet): the rest were skipped, and the caller never
        // waited (it would have deadlocked on the closed gate).
        let skipped = sink.frames_skipped();
        assert!((99..=101).contains(&skipped), "{skipped}");
        *gate.0.lock().unwrap() = true;
        gate.1.notify_all();
        let event = TwinEvent::Disturbance {
            drone: 0,
            start_s: 0.0,
            end_s: 1.0,
            peak_force_n: nalgebra::Vector3::zeros(),
        };
        sink.event(&event).unwrap();
        sink.finish().unwrap();
        let seen = seen.lock().unwrap();
        let frames: Vec<&String> = seen.iter().filter(|s| s.starts_with("frame")).collect();
        assert_eq!(frames.len() as u64 + skipped, sent as u64);
        // The frames that got through are the first ones, in order.
        assert_eq!(
            frames.last().unwrap().as_str(),
            format!("frame {}", frames.len() - 1)
        );
        assert_eq!(seen[seen.len() - 2], "event");
    }

    #[test]
    fn a_lossless_sink_gets_every_frame_and_event_in_order() {
        /// Slow on every frame, so that the twin side outruns it and must wait.
        struct Slow(Log);
        impl TwinSink for Slow {
            fn setup(&mut self, s: &TwinSetup) -> crate::error::Result<()> {
                self.0.setup(s)
            }
            fn frame(&mut self, frame: &TwinFrame) -> crate::error::Result<()> {
                std::thread::sleep(std::time::Duration::from_micros(20));
                self.0.frame(frame)
            }
            fn event(&mut self, _: &TwinEvent) -> crate::error::Result<()> {
                self.0.seen.lock().unwrap().push("event".into());
                Ok(())
            }
            fn finish(&mut self) -> crate::error::Result<()> {
                self.0.finish()
            }
        }
        let seen = Arc::new(Mutex::new(Vec::new()));
        let log = Log {
            seen: Arc::clone(&seen),
            fail_at: None,
        };
        let mut sink = OffloadedSink::spawn_lossless("test-sink", move || {
            Ok(Box::new(Slow(log)) as Box<dyn TwinSink + Send>)
        })
        .unwrap();
        sink.setup(&setup()).unwrap();
        // Far more frames than the channel holds, an event after a batch's worth and one in the
        // middle of a batch, and a last batch left partly filled for `finish`.
        let frames = (LOSSLESS_CAPACITY + 4) * LOSSLESS_FRAME_BATCH + 7;
        let events_after = [LOSSLESS_FRAME_BATCH - 1, 100, frames - 3];
        let event = TwinEvent::Disturbance {
            drone: 0,
            start_s: 0.0,
            end_s: 1.0,
            peak_force_n: nalgebra::Vector3::zeros(),
        };
        let mut expected = vec!["setup".to_owned()];
        for k in 0..frames {
            sink.frame(&frame(k as f64)).unwrap();
            expected.push(format!("frame {k}"));
            if events_after.contains(&k) {
                sink.event(&event).unwrap();
                expected.push("event".to_owned());
            }
        }
        sink.finish().unwrap();
        expected.push("finish".to_owned());
        assert_eq!(sink.frames_skipped(), 0);
        assert_eq!(*seen.lock().unwrap(), expected);
    }

    /// This thread's nice value (Linux), from /proc.
    #[cfg(target_os = "linux")]
    fn nice() -> i64 {
        let stat = std::fs::read_to_string("/proc/thread-self/stat").unwrap();
        let after_name = stat.rsplit(')').next().unwrap();
        after_name
            .split_whitespace()
            .nth(16)
            .unwrap()
            .parse()
            .unwrap()
    }

    #[cfg(target_os = "linux")]
    #[test]
    fn a_background_sink_and_the_threads_it_starts_run_at_the_lowest_priority() {
        struct Probe(Arc<Mutex<Vec<i64>>>);
        impl TwinSink for Probe {
            fn setup(&mut self, _: &TwinSetup) -> crate::error::Result<()> {
                self.0.lock().unwrap().push(nice());
                Ok(())
            }
            fn frame(&mut self, _: &TwinFrame) -> crate::error::Result<()> {
                Ok(())
            }
            fn event(&mut self, _: &TwinEvent) -> crate::error::Result<()> {
                Ok(())
            }
            fn finish(&mut self) -> crate::error::Result<()> {
                Ok(())
            }
        }
        let before = nice();
        let seen = Arc::new(Mutex::new(Vec::new()));
        let inner_seen = Arc::clone(&seen);
        let mut sink = OffloadedSink::spawn_background("test-sink", move || {
            // A thread the sink starts while being built, as Rerun's writer is.
            let child = std::thread::spawn(nice).join().unwrap();
            inner_seen.lock().unwrap().push(child);
            Ok(Box::new(Probe(inner_seen)) as Box<dyn TwinSink + Send>)
        })
        .unwrap();
        sink.setup(&setup()).unwrap();
        sink.finish().unwrap();
        assert_eq!(*seen.lock().unwrap(), [19, 19]);
        assert_eq!(nice(), before, "the caller's priority is untouched");

        let failed = OffloadedSink::spawn_background("test-sink", || {
            Err(crate::TwinError::Sink("no disk".to_owned()))
        });
        assert!(failed.err().unwrap().to_string().contains("no disk"));
    }

    #[test]
    fn the_inner_sinks_error_comes_back() {
        let inner = Log {
            seen: Arc::new(Mutex::new(Vec::new())),
            fail_at: Some(3.0),
        };
        let mut sink = OffloadedSink::spawn("test-sink", Box::new(inner)).unwrap();
        let mut error = None;
        for k in 0..100_000 {
            if let Err(e) = sink.frame(&frame(f64::from(k))) {
                error = Some(e);
                break;
            }
        }
        let error = error.or_else(|| sink.finish().err()).unwrap();
        assert!(error.to_string().contains("disk full at 3"), "{error}");
    }
}
