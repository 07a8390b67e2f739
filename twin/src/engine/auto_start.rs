//! `reference.start = "auto"` inside the engine, the same for replay and live: the frames are
//! held until the first leader has moved for [`align::WINDOW_S`] (or the flight ends), the start
//! is estimated from them ([`align::estimate`]), and the twin is re-initialized with the shifted
//! reference and runs the held frames, then the later ones as they come. Nothing is judged
//! before the estimate: the held frames reach the sinks only after it, through the fresh twin,
//! which judges them by its joining rule as any twin from its first frame.

use nalgebra::Vector2;
use quadtwin_ingest::Nanos;
use quadtwin_model::alignment::ONSET_M;

use super::{Engine, MeasuredPose, TwinSink};
use crate::align::{self, AlignmentReport};

/// Frames that may be held waiting for the leader's motion (10 min at 240 Hz) before the
/// estimate is given up, so that a monitor left running before a flight stays bounded.
pub const MAX_HELD_FRAMES: usize = 144_000;
/// Samples of the first leader whose mean is its rest position.
const REST_SAMPLES: usize = 10;

/// The frames held for the estimate and the first leader's onset of motion so far.
#[derive(Debug, Clone)]
pub(super) struct AutoStart {
    leader: usize,
    frames: Vec<(Nanos, Vec<Option<MeasuredPose>>)>,
    rest: Vec<Vector2<f64>>,
    onset_s: Option<f64>,
}

impl AutoStart {
    pub(super) fn new(leader: usize) -> Self {
        Self {
            leader,
            frames: Vec::new(),
            rest: Vec::new(),
            onset_s: None,
        }
    }

    /// Holds a frame; true once the window after the onset is complete.
    fn hold(&mut self, time: Nanos, t_s: f64, poses: &[Option<MeasuredPose>]) -> bool {
        if let Some(p) = poses.get(self.leader).copied().flatten() {
            let p = Vector2::new(p.position_in_world_m.x, p.position_in_world_m.y);
            if self.rest.len() < REST_SAMPLES {
                self.rest.push(p);
            } else if self.onset_s.is_none() {
                let rest = self.rest.iter().sum::<Vector2<f64>>() / self.rest.len() as f64;
                if (p - rest).norm() > ONSET_M {
                    self.onset_s = Some(t_s);
                }
            }
        }
        self.frames.push((time, poses.to_vec()));
        self.onset_s
            .is_some_and(|onset| t_s >= onset + align::WINDOW_S)
    }
}

impl Engine {
    /// Estimates the reference's start from the flight (`reference.start = "auto"`) before
    /// the twin runs: see the [module docs](self). To be called before the first frame.
    pub fn align_start_automatically(&mut self) {
        let graph = &self.scenario.graph;
        let leader = (0..graph.len()).find(|&i| graph.is_leader(i)).unwrap_or(0);
        self.auto_start = Some(Box::new(AutoStart::new(leader)));
    }

    /// The estimated start, once made.
    pub fn alignment(&self) -> Option<&AlignmentReport> {
        self.alignment.as_ref()
    }

    /// Whether frames are being held for the estimate.
    pub fn is_aligning(&self) -> bool {
        self.auto_start.is_some()
    }

    /// Holds the frame at `time` (flight time `t_s`); makes the estimate when it completes
    /// the window.
    pub(super) fn hold_for_alignment(
        &mut self,
        time: Nanos,
        t_s: f64,
        poses: &[Option<MeasuredPose>],
        sink: &mut dyn TwinSink,
    ) -> crate::error::Result<bool> {
        let Some(auto) = self.auto_start.as_mut() else {
            return Ok(false);
        };
        let complete = auto.hold(time, t_s, poses);
        if auto.frames.len() > MAX_HELD_FRAMES {
            return Err(crate::TwinError::Flight(format!(
                "reference.start = \"auto\": the leader {} did not move by {ONSET_M} m in the \
                 first {MAX_HELD_FRAMES} frames ({t_s:.1} s); give reference.start = {{ offset_s \
                 = … }} instead",
                self.scenario.drones[auto.leader].name
            )));
        }
        self.last_frame_s = Some(t_s);
        if complete {
            self.align_now(sink)?;
        }
        Ok(true)
    }

    /// Makes the estimate from the held frames, re-initializes the twin with the shifted
    /// reference and runs the held frames through it.
    pub(super) fn align_now(&mut self, sink: &mut dyn TwinSink) -> crate::error::Result<()> {
        let Some(auto) = self.auto_start.take() else {
            return Ok(());
        };
        let origin = self
            .first_ns
            .or_else(|| auto.frames.first().map(|f| f.0))
            .unwrap_or_default();
        let (reference, report) =
            align::estimate(&self.scenario, &self.params, origin, &auto.frames)?;
        let mut scenario = self.scenario.clone();
        scenario.reference = reference;
        let mut fresh = Engine::new(scenario, self.params.clone())?;
        fresh.set_time_origin(origin);
        fresh.alignment = Some(report);
        *self = fresh;
        sink.aligned(&report)?;
        for (time, poses) in &auto.frames {
            self.process_frame(*time, poses, sink)?;
        }
        Ok(())
    }
}
