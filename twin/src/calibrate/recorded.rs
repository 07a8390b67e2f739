//! A flight held in memory for calibration: the frames exactly as the replay's engine saw them
//! (after reading, stamp grouping and body matching), captured once by a sink, so that each of
//! the fit's evaluations re-runs only the twin.

use nalgebra::Vector3;
use quadtwin_model::reference::Reference;
use quadtwin_model::scenario::Scenario;

use crate::engine::{Engine, MeasuredPose, TwinEvent, TwinFrame, TwinParams, TwinSetup, TwinSink};

/// One frame: recording time and each drone's pose (`None`: not measured in this frame).
#[derive(Debug, Clone)]
pub struct RecordedFrame {
    /// Recording time, ns.
    pub time_ns: u64,
    /// Flight time, s.
    pub time_s: f64,
    /// Per drone, in config order.
    pub poses: Vec<Option<MeasuredPose>>,
}

/// A flight's frames and what the replay with the given config found in it.
#[derive(Debug, Clone, Default)]
pub struct RecordedFlight {
    /// The flight's name (its file), for messages.
    pub label: String,
    /// Frames in time order.
    pub frames: Vec<RecordedFrame>,
    /// Mocap events and external forces per drone, (start s, end s): left out of the fit.
    pub excluded: Vec<Vec<(f64, f64)>>,
    /// Per drone and frame: measured and judged in the replay (the fit's candidate samples).
    pub judged: Vec<Vec<bool>>,
    /// Per drone: (roll, pitch) measured, rad, per frame.
    pub measured_rp_rad: Vec<Vec<[f64; 2]>>,
    /// The reference's start estimated by the replay (`reference.start = "auto"`), flight s.
    pub start_offset_s: Option<f64>,
}

impl RecordedFlight {
    /// Flight time of the recording's own start relative to the first frame's recording time:
    /// the recording time at flight time 0, ns.
    pub fn origin_ns(&self) -> Option<u64> {
        let first = self.frames.first()?;
        let offset = (first.time_s * 1e9).round() as u64;
        first.time_ns.checked_sub(offset)
    }

    /// A fresh twin of `scenario`/`params` for this flight: its reference shifted by the start
    /// the replay estimated, its time origin the recording's; `None` if the model is invalid.
    pub fn engine(&self, scenario: &Scenario, params: &TwinParams) -> Option<Engine> {
        let mut scenario = scenario.clone();
        if let Some(offset_s) = self.start_offset_s {
            scenario.reference = Reference::Shifted {
                offset_s,
                inner: Box::new(scenario.reference.clone()),
            };
        }
        let mut engine = Engine::new(scenario, params.clone()).ok()?;
        if let Some(origin) = self.origin_ns() {
            engine.set_time_origin(quadtwin_ingest::Nanos(origin));
        }
        Some(engine)
    }

    /// Length of the flight, s.
    pub fn duration_s(&self) -> f64 {
        match (self.frames.first(), self.frames.last()) {
            (Some(a), Some(b)) => b.time_s - a.time_s,
            _ => 0.0,
        }
    }
}

/// Captures the frames and events of a replay into a [`RecordedFlight`].
#[derive(Debug, Default)]
pub struct Recorder {
    /// What was captured.
    pub flight: RecordedFlight,
}

impl TwinSink for Recorder {
    fn setup(&mut self, setup: &TwinSetup) -> crate::error::Result<()> {
        let n = setup.drones.len();
        self.flight.excluded = vec![Vec::new(); n];
        self.flight.judged = vec![Vec::new(); n];
        self.flight.measured_rp_rad = vec![Vec::new(); n];
        Ok(())
    }

    fn frame(&mut self, frame: &TwinFrame) -> crate::error::Result<()> {
        let poses = frame
            .drones
            .iter()
            .map(|d| {
                d.measured
                    .then_some(MeasuredPose::new(d.position_in_world_m, d.world_from_body))
            })
            .collect();
        for (i, d) in frame.drones.iter().enumerate() {
            self.flight.judged[i].push(d.measured && d.judgement.is_judged());
            let rpy: Vector3<f64> = d.measured_rpy_rad;
            self.flight.measured_rp_rad[i].push([rpy.x, rpy.y]);
        }
        self.flight.frames.push(RecordedFrame {
            time_ns: frame.log_time_ns,
            time_s: frame.time_s,
            poses,
        });
        Ok(())
    }

    fn event(&mut self, event: &TwinEvent) -> crate::error::Result<()> {
        match *event {
            TwinEvent::Mocap {
                drone,
                start_s,
                end_s,
                ..
            }
            | TwinEvent::Disturbance {
                drone,
                start_s,
                end_s,
                ..
            } => self.flight.excluded[drone].push((start_s, end_s)),
            TwinEvent::Deviation { .. } => {}
        }
        Ok(())
    }

    fn finish(&mut self) -> crate::error::Result<()> {
        Ok(())
    }

    fn aligned(&mut self, alignment: &crate::align::AlignmentReport) -> crate::error::Result<()> {
        // The replay estimated the start and starts over: the frames from the first follow.
        self.flight.frames.clear();
        self.flight.judged.iter_mut().for_each(Vec::clear);
        self.flight.measured_rp_rad.iter_mut().for_each(Vec::clear);
        self.flight.excluded.iter_mut().for_each(Vec::clear);
        self.flight.start_offset_s = Some(alignment.offset_s);
        Ok(())
    }
}
