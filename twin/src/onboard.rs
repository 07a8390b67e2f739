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
    pub fn sample(&mut self, sample: RawOnboard) -> crate::error::Result<()> {
        self.pending.push_back(sample);
        if self.pending.len() > MAX_PENDING {
            self.release(true, 1)?;
        }
        self.release(false, usize::MAX)
    }

    /// Forwards the pending samples that can be paired now (all of them when `force`), at
    /// most `limit`.
    fn release(&mut self, force: bool, limit: usize) -> crate::error::Result<()> {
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
    fn setup(&mut self, setup: &TwinSetup) -> crate::error::Result<()> {
        self.epoch_ns = Some(setup.epoch_ns);
        self.inner.setup(setup)?;
        self.release(false, usize::MAX)
    }

    fn frame(&mut self, frame: &TwinFrame) -> crate::error::Result<()> {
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

    fn event(&mut self, event: &TwinEvent) -> crate::error::Result<()> {
        self.inner.event(event)
    }

    fn finish(&mut self) -> crate::error::Result<()> {
        self.release(true, usize::MAX)?;
        self.inner.finish()
    }

    fn onboard(&mut self, sample: &OnboardSample) -> crate::error::Result<()> {
        self.inner.onboard(sample)
    }

    fn aligned(&mut self, alignment: &crate::align::AlignmentReport) -> crate::error::Result<()> {
        self.inner.aligned(alignment)
    }

    fn diagnosis(
        &mut self,
        event: &TwinEvent,
        diagnosis: &crate::diagnosis::Diagnosis,
    ) -> crate::error::Result<()> {
        self.inner.diagnosis(event, diagnosis)
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use nalgebra::{UnitQuaternion, Vector2};

    use super::*;
    use crate::engine::DroneFrame;

    /// Keeps the onboard samples it is given.
    #[derive(Default)]
    struct Keep(Vec<OnboardSample>);

    impl TwinSink for Keep {
        fn setup(&mut self, _: &TwinSetup) -> crate::error::Result<()> {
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
        fn onboard(&mut self, sample: &OnboardSample) -> crate::error::Result<()> {
            self.0.push(*sample);
            Ok(())
        }
    }

    const EPOCH_NS: u64 = 1_000_000_000;

    fn frame(ms: u64, pitch: f64) -> TwinFrame {
        let zero = Vector3::zeros();
        TwinFrame {
            time_s: ms as f64 * 1e-3,
            log_time_ns: EPOCH_NS + ms * 1_000_000,
            reference_m: zero,
            drones: vec![DroneFrame {
                measured: true,
                position_in_world_m: nalgebra::Point3::origin(),
                world_from_body: UnitQuaternion::identity(),
                velocity_m_s: zero,
                measured_rpy_rad: zero,
                predicted_rpy_rad: zero,
                desired_rpy_rad: Vector3::new(0.0, pitch, 0.0),
                residual_rad: Vector2::zeros(),
                formation_error_m: Vector2::zeros(),
                command_u_m_s2: Vector2::zeros(),
                slot_m: zero,
                disturbance_force_n: zero,
                disturbance_along_body_z_n: 0.0,
                judgement: Default::default(),
            }],
            edge_distances_m: Vec::new(),
            edge_desired_distances_m: Vec::new(),
        }
    }

    fn setpoint(ms: f64) -> RawOnboard {
        RawOnboard {
            drone: 0,
            kind: OnboardKind::Setpoint,
            time_ns: EPOCH_NS + (ms * 1e6) as u64,
            rpy_rad: Vector3::zeros(),
        }
    }

    #[test]
    fn set_points_pair_with_the_frame_in_force_at_the_drone() {
        let mut keep = Keep::default();
        let mut matcher = OnboardMatcher::new(&mut keep, 0.005);
        // Before setup, before any frame: held.
        matcher.sample(setpoint(3.0)).unwrap();
        matcher.sample(setpoint(0.0)).unwrap();
        let setup = TwinSetup {
            drones: vec!["a".into()],
            edges: Vec::new(),
            leaders: vec![0],
            threshold_rad: 0.01,
            config_toml: String::new(),
            formation_report: String::new(),
            epoch_ns: EPOCH_NS,
        };
        matcher.setup(&setup).unwrap();
        matcher.frame(&frame(0, 0.1)).unwrap(); // in force from 5 ms
        matcher.sample(setpoint(5.0)).unwrap();
        matcher.sample(setpoint(14.0)).unwrap();
        matcher.frame(&frame(10, 0.2)).unwrap(); // from 15 ms
        matcher.sample(setpoint(15.2)).unwrap();
        matcher.frame(&frame(20, 0.3)).unwrap(); // from 25 ms
        matcher.sample(setpoint(30.0)).unwrap(); // resolved at finish
        matcher.finish().unwrap();
        let pitch: Vec<Option<f64>> = keep
            .0
            .iter()
            .map(|s| s.twin_desired_rpy_rad.map(|d| d.y))
            .collect();
        assert_eq!(
            pitch,
            [None, None, Some(0.1), Some(0.1), Some(0.2), Some(0.3)]
        );
        let times: Vec<f64> = keep
            .0
            .iter()
            .map(|s| (s.time_s * 1e4).round() / 10.0)
            .collect();
        assert_eq!(times, [3.0, 0.0, 5.0, 14.0, 15.2, 30.0]);
    }
}
