//! The optional onboard channels in a replay: onboard attitude samples (estimate, set-point)
//! handed to the sinks beside the twin's frames, each set-point paired with the twin's own
//! desired attitude in force at the drone at that time.
//!
//! [`OnboardMatcher`] wraps the sinks: it passes everything through, remembers each frame's
//! desired attitudes with the time they reach the drones (`capture + latency_s`, as the engine
//! applies them), and holds a set-point sample until a frame later than it has come, so the
//! pairing does not depend on how the file interleaves poses and onboard messages. Memory: the
//! frames of the last second plus the samples of about one frame, capped at [`MAX_PENDING`].

use std::collections::VecDeque;

use nalgebra::Vector3;
use quadtwin_ingest::OnboardKind;

use crate::engine::{OnboardSample, TwinEvent, TwinFrame, TwinSetup, TwinSink};

/// Most onboard samples held back (waiting for setup or for the frame that pairs them).
pub const MAX_PENDING: usize = 65_536;
/// A set-point stamped up to this before `capture + latency_s` still pairs with that frame, ns
/// (clock round-off between the drone's stamp and the mocap stamp).
const PAIRING_TOLERANCE_NS: u64 = 500_000;
/// Frames kept for pairing, behind the newest: 1 s (the reader's reorder window is 100 ms).
const FRAME_MEMORY_NS: u64 = 1_000_000_000;

/// A sample as read: drone index, kind, time on the replay's time source (ns), rpy (rad).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RawOnboard {
    /// Drone index.
    pub drone: usize,
    /// Estimate or set-point.
    pub kind: OnboardKind,
    /// Time, ns, on the replay's time source.
    pub time_ns: u64,
    /// (roll, pitch, yaw), rad.
    pub rpy_rad: Vector3<f64>,
}

/// Pairs onboard samples with the twin's frames and forwards both to `inner`.
pub struct OnboardMatcher<'a> {
    inner: &'a mut dyn TwinSink,
    latency_ns: u64,
    epoch_ns: Option<u64>,
    /// (time the frame's set-points reach the drones, ns; desired rpy per drone).
    frames: VecDeque<(u64, Vec<Vector3<f64>>)>,
    pending: VecDeque<RawOnboard>,
    /// Samples older than the first frame, dropped.
    pub before_first_frame: u64,
}

impl<'a> OnboardMatcher<'a> {
    /// Forwards to `inner`; the twin's set-points reach the drones `latency_s` after capture.
    pub fn new(inner: &'a mut dyn TwinSink, latency_s: f64) -> Self {
        Self {
            inner,
            latency_ns: (latency_s.max(0.0) * 1e9).round() as u64,
            epoch_ns: None,
            frames: VecDeque::new(),
            pending: VecDeque::new(),
            before_first_frame: 0,
        }
    }

    /// Takes one onboard sample (in any order against the frames).
    pub fn sample(&mut self, sample: RawOnboard) -> anyhow::Result<()> {
        self.pending.push_back(sample);
        if self.pending.len() > MAX_PENDING {
            self.release(true, 1)?;
        }
        self.release(false, usize::MAX)
    }

    /// Forwards the pending samples that can be paired now (all of them when `force`), at
    /// most `limit`.
    fn release(&mut self, force: bool, limit: usize) -> anyhow::Result<()> {
        let Some(epoch) = self.epoch_ns else {
            return Ok(());
        };
        let newest_act = self.frames.back().map(|(act, _)| *act);
        for _ in 0..limit {
            let Some(&raw) = self.pending.front() else {
                break;
            };
            let deadline = raw.time_ns.saturating_add(PAIRING_TOLERANCE_NS);
            let resolvable = raw.kind == OnboardKind::Estimate
                || force
                || newest_act.is_some_and(|act| act > deadline);
            if !resolvable {
                break;
            }
            self.pending.pop_front();
            if raw.time_ns < epoch {
                self.before_first_frame += 1;
                continue;
            }
            let twin_desired_rpy_rad = match raw.kind {
                OnboardKind::Estimate => None,
                OnboardKind::Setpoint => {
                    // Drop frames a later one supersedes at this time; keep the one in force.
                    while self.frames.get(1).is_some_and(|(act, _)| *act <= deadline) {
                        self.frames.pop_front();
                    }
                    self.frames
                        .front()
                        .filter(|(act, _)| *act <= deadline)
                        .and_then(|(_, desired)| desired.get(raw.drone).copied())
                }
            };
            self.inner.onboard(&OnboardSample {
                drone: raw.drone,
                kind: raw.kind,
                time_s: (raw.time_ns - epoch) as f64 * 1e-9,
                rpy_rad: raw.rpy_rad,
                twin_desired_rpy_rad,
            })?;
        }
        Ok(())
    }
}

impl TwinSink for OnboardMatcher<'_> {
    fn setup(&mut self, setup: &TwinSetup) -> anyhow::Result<()> {
        self.epoch_ns = Some(setup.epoch_ns);
        self.inner.setup(setup)?;
        self.release(false, usize::MAX)
    }

    fn frame(&mut self, frame: &TwinFrame) -> anyhow::Result<()> {
        self.inner.frame(frame)?;
        let act_ns = frame.log_time_ns.saturating_add(self.latency_ns);
        let desired = frame.drones.iter().map(|d| d.desired_rpy_rad).collect();
        self.frames.push_back((act_ns, desired));
        self.release(false, usize::MAX)?;
        // A set-point read later than this frame is at most the reorder window older than it.
        while self.frames.len() > 1
            && self
                .frames
                .get(1)
                .is_some_and(|(act, _)| act.saturating_add(FRAME_MEMORY_NS) < act_ns)
        {
            self.frames.pop_front();
        }
        Ok(())
    }

    fn event(&mut self, event: &TwinEvent) -> anyhow::Result<()> {
        self.inner.event(event)
    }

    fn finish(&mut self) -> anyhow::Result<()> {
        self.release(true, usize::MAX)?;
        self.inner.finish()
    }

    fn onboard(&mut self, sample: &OnboardSample) -> anyhow::Result<()> {
        self.inner.onboard(sample)
    }
}
