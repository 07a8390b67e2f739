//! [`Diagnoser`]: a sink in front of the others that keeps each drone's last seconds of frames
//! and diagnoses every deviation event as it ends ([`super::diagnose`]), handing the diagnosis
//! to the sinks after the event ([`TwinSink::diagnosis`]).

use std::collections::VecDeque;

use quadtwin_model::scenario::Scenario;

use super::hypotheses::Setting;
use super::{DiagnosisFrame, diagnose};
use crate::engine::attitude_model::AttitudeModelParams;
use crate::engine::{OnboardSample, TwinEvent, TwinFrame, TwinParams, TwinSetup, TwinSink};

/// Frames kept per drone, s: the longest window a diagnosis looks at, with its lead-in, plus
/// the deviation's release.
const KEEP_S: f64 = 6.0;

/// What the diagnosis keeps between frames: each drone's last seconds and its episode.
pub struct DiagnosisState {
    scenario: Scenario,
    model_params: AttitudeModelParams,
    latency_s: f64,
    frames: Vec<VecDeque<DiagnosisFrame>>,
    /// Per drone, the current episode of deviations: (its start, the latest end), s.
    episodes: Vec<Option<(f64, f64)>>,
}

/// Deviations of a drone closer than this belong to one episode (one fault), s.
const EPISODE_GAP_S: f64 = 2.0;

impl DiagnosisState {
    /// For the twin of `scenario` with `params`.
    pub fn new(scenario: &Scenario, params: &TwinParams) -> Self {
        Self {
            model_params: AttitudeModelParams::new(scenario, params.model_rate_hz),
            scenario: scenario.clone(),
            latency_s: params.latency_s,
            frames: vec![VecDeque::new(); scenario.drones.len()],
            episodes: vec![None; scenario.drones.len()],
        }
    }

    fn keep(&mut self, frame: &TwinFrame) {
        for (kept, d) in self.frames.iter_mut().zip(&frame.drones) {
            kept.push_back(DiagnosisFrame {
                time_s: frame.time_s,
                desired_rpy_rad: d.desired_rpy_rad,
                measured: d.measured.then_some(d.world_from_body),
                force_along_body_z_n: d.disturbance_along_body_z_n,
            });
            while kept
                .front()
                .is_some_and(|f| f.time_s < frame.time_s - KEEP_S)
            {
                kept.pop_front();
            }
        }
    }

    fn diagnose(&mut self, drone: usize, start_s: f64, end_s: f64) -> Option<super::Diagnosis> {
        let episode = match *self.episodes.get(drone)? {
            Some((first, last)) if start_s <= last + EPISODE_GAP_S => (first, last.max(end_s)),
            _ => (start_s, end_s),
        };
        self.episodes[drone] = Some(episode);
        let setting = Setting {
            scenario: &self.scenario,
            model_params: &self.model_params,
            drone,
            latency_s: self.latency_s,
        };
        let frames = self.frames[drone].make_contiguous();
        diagnose(&setting, frames, episode.0, end_s)
    }
}

/// Diagnoses deviations on their way to `inner`.
pub struct Diagnoser<'a> {
    /// Where frames and events go on to.
    pub inner: &'a mut dyn TwinSink,
    /// The frames kept.
    pub state: &'a mut DiagnosisState,
}

impl TwinSink for Diagnoser<'_> {
    fn setup(&mut self, setup: &TwinSetup) -> crate::error::Result<()> {
        self.inner.setup(setup)
    }

    fn frame(&mut self, frame: &TwinFrame) -> crate::error::Result<()> {
        self.state.keep(frame);
        self.inner.frame(frame)
    }

    fn event(&mut self, event: &TwinEvent) -> crate::error::Result<()> {
        self.inner.event(event)?;
        if let TwinEvent::Deviation {
            drone,
            start_s,
            end_s,
            ..
        } = *event
            && let Some(diagnosis) = self.state.diagnose(drone, start_s, end_s)
        {
            self.inner.diagnosis(event, &diagnosis)?;
        }
        Ok(())
    }

    fn finish(&mut self) -> crate::error::Result<()> {
        self.inner.finish()
    }

    fn onboard(&mut self, sample: &OnboardSample) -> crate::error::Result<()> {
        self.inner.onboard(sample)
    }

    fn aligned(&mut self, alignment: &crate::align::AlignmentReport) -> crate::error::Result<()> {
        self.state.frames.iter_mut().for_each(VecDeque::clear);
        self.inner.aligned(alignment)
    }

    fn monitor_note(&mut self, time_s: f64, text: &str, warning: bool) -> crate::error::Result<()> {
        self.inner.monitor_note(time_s, text, warning)
    }
}
