//! The lockstep twin: per measurement frame, every drone's controllers are re-run exactly as
//! the drone ran them (eqs. 5, 15/23, 10, 12, from the measured neighbour states), its attitude
//! loop and rotational dynamics are simulated forward to predict its pitch and roll, and the
//! prediction is compared with the measurement.
//!
//! The engine is clock-free: frames carry their own times (replay drives it from the file,
//! live from the wire), and its output goes to a [`TwinSink`].

pub mod attitude_model;
mod auto_start;
pub mod detect;
mod disturbance;
pub mod judging;
mod measure;
pub mod output;
mod params;
pub mod pipeline;

use std::collections::VecDeque;

use nalgebra::{Vector2, Vector3};
use quadtwin_ingest::Nanos;
use quadtwin_model::ModelError;
use quadtwin_model::formation::ReferenceSample;
use quadtwin_model::reference::SampledReference;
use quadtwin_model::scenario::Scenario;

use self::attitude_model::AttitudeModelParams;
use self::detect::{MissingRun, ThresholdDetector};
use self::disturbance::DisturbanceEstimator;
use self::judging::{EngineRound, InputState, Judging, JudgingParams};
use self::measure::{DroneState, glitch_event, missing_event};
pub use self::output::{
    ActiveAlert, Axis, DroneFrame, Judgement, MocapIssue, NotJudgedReason, OnboardSample,
    TwinEvent, TwinFrame, TwinSetup, TwinSink,
};
pub use self::params::TwinParams;
use self::pipeline::Pipeline;

pub use quadtwin_model::MeasuredPose;

/// The lockstep twin of a formation.
#[derive(Debug)]
pub struct Engine {
    scenario: Scenario,
    params: TwinParams,
    model_params: AttitudeModelParams,
    /// The twin's models: outer loops, set-points in flight, attitude models.
    primary: Pipeline,
    judging: Judging,
    drones: Vec<DroneState>,
    first_ns: Option<Nanos>,
    last_frame_s: Option<f64>,
    period_s: Option<f64>,
    last_time_s: f64,
    /// Formation edges (their desired lengths |d_ij| are in `frame`, computed once).
    edges: Vec<(usize, usize)>,
    /// The reference read from the recording (`reference.kind = "channel"`), when used.
    recorded_reference: Option<RecordedReference>,
    /// Buffers reused from frame to frame, so that a frame allocates nothing once warm: the
    /// frame handed to the sink, its events, the drones' inputs and the detector cuts.
    frame: TwinFrame,
    events: Vec<TwinEvent>,
    inputs: Vec<InputState>,
    cuts: Vec<(usize, f64)>,
    /// Frames held for `reference.start = "auto"` until the estimate ([`auto_start`]).
    auto_start: Option<Box<auto_start::AutoStart>>,
    /// The estimated start, once made.
    alignment: Option<crate::align::AlignmentReport>,
}

/// The recorded reference: samples waiting for their frame, and the causal fit of those up to
/// the current frame.
#[derive(Debug, Clone)]
struct RecordedReference {
    fit: SampledReference,
    incoming: VecDeque<(Nanos, Vector2<f64>)>,
}

impl Engine {
    /// A twin of the formation of `scenario` (its simulator sections are not used).
    pub fn new(scenario: Scenario, params: TwinParams) -> Result<Self, ModelError> {
        let primary = Pipeline::new(&scenario)?;
        let judging = Judging::new(
            &scenario,
            JudgingParams {
                agree_rad: params.judge_agree_fraction * params.threshold_rad,
                agree_s: params.judge_agree_s,
                // A tracking loss restarts the drone's model: always a stale input.
                stale_input_s: params
                    .stale_input_s
                    .unwrap_or_else(|| JudgingParams::default_stale_input_s(&scenario))
                    .min(params.tracking_loss_s),
                perturbation_rad: params.threshold_rad,
                min_not_judged_s: params.warmup_s,
            },
        );
        let model_params = AttitudeModelParams::new(&scenario, params.model_rate_hz);
        let n = scenario.drones.len();
        let detector = ThresholdDetector::new(
            params.threshold_rad,
            params.release_fraction,
            params.persistence_s,
        );
        let disturbance = DisturbanceEstimator::new(scenario.velocity_cutoff_hz, &params);
        let state = DroneState {
            last_accepted: None,
            last_pose: None,
            missing: None,
            glitch: None,
            detectors: [detector.clone(), detector],
            disturbance,
        };
        let edges = scenario.graph.edges();
        let edge_desired_distances_m: Vec<f64> = edges
            .iter()
            .map(|&(a, b)| (scenario.drones[a].offset_m - scenario.drones[b].offset_m).norm())
            .collect();
        let frame = TwinFrame {
            time_s: 0.0,
            log_time_ns: 0,
            reference_m: Vector3::zeros(),
            drones: Vec::with_capacity(n),
            edge_distances_m: Vec::with_capacity(edges.len()),
            edge_desired_distances_m,
        };
        Ok(Self {
            primary,
            judging,
            model_params,
            drones: vec![state; n],
            scenario,
            params,
            first_ns: None,
            last_frame_s: None,
            period_s: None,
            last_time_s: 0.0,
            edges,
            recorded_reference: None,
            frame,
            events: Vec::new(),
            inputs: Vec::with_capacity(n),
            cuts: Vec::new(),
            auto_start: None,
            alignment: None,
        })
    }

    /// Takes r(t) from samples ([`Self::push_reference`]) instead of the config's analytic
    /// reference: r, ṙ, r̈ from a causal cubic fit over the last `window_s` of the samples up to
    /// each frame ([`SampledReference`]), extrapolated to when the drones act on the frame.
    /// Before the first sample the reference is the origin at rest.
    pub fn use_recorded_reference(&mut self, window_s: f64) {
        self.recorded_reference = Some(RecordedReference {
            fit: SampledReference::new(window_s),
            incoming: VecDeque::new(),
        });
    }

    /// One sample of the recorded reference at recording time `time` (same clock as the
    /// frames); used from the first frame at or after it. Ignored without
    /// [`Self::use_recorded_reference`].
    pub fn push_reference(&mut self, time: Nanos, position_m: Vector2<f64>) {
        if let Some(r) = self.recorded_reference.as_mut() {
            r.incoming.push_back((time, position_m));
        }
    }

    /// r(t), ṙ, r̈ at flight time `t_s`: analytic, or from the recorded samples.
    fn reference_at(&self, t_s: f64) -> ReferenceSample {
        match &self.recorded_reference {
            None => self.primary.outer().reference().sample(t_s),
            Some(r) => r.fit.sample(t_s).unwrap_or_default(),
        }
    }

    /// Moves the recorded reference samples up to `time` into the fit.
    fn take_reference_samples(&mut self, time: Nanos, first: Nanos) {
        if let Some(r) = self.recorded_reference.as_mut() {
            while r.incoming.front().is_some_and(|(at, _)| *at <= time) {
                if let Some((at, p)) = r.incoming.pop_front() {
                    let t = (i128::from(at.0) - i128::from(first.0)) as f64 * 1e-9;
                    r.fit.push(t, p);
                }
            }
        }
    }

    /// Puts flight time 0 at recording time `origin` (the recording's own start) rather than
    /// at the first frame; to be called before the first frame.
    pub fn set_time_origin(&mut self, origin: Nanos) {
        self.first_ns.get_or_insert(origin);
    }

    /// Flight time of the last frame processed, s.
    pub fn last_frame_s(&self) -> Option<f64> {
        self.last_frame_s
    }

    /// The static facts sinks need; `config_toml` and `formation_report` are passed through.
    pub fn setup(&self, config_toml: String, formation_report: String, epoch_ns: u64) -> TwinSetup {
        let graph = &self.scenario.graph;
        TwinSetup {
            drones: self
                .scenario
                .drones
                .iter()
                .map(|d| d.name.clone())
                .collect(),
            edges: self.edges.clone(),
            leaders: (0..graph.len()).filter(|&i| graph.is_leader(i)).collect(),
            threshold_rad: self.params.threshold_rad,
            config_toml,
            formation_report,
            epoch_ns,
        }
    }

    /// Processes one frame at recording time `time`: `poses[i]` is drone i's measurement,
    /// or `None` if it is missing from the frame. Frames must come in increasing time; a frame
    /// that does not advance is ignored (returns `Ok(false)`).
    pub fn process_frame(
        &mut self,
        time: Nanos,
        poses: &[Option<MeasuredPose>],
        sink: &mut dyn TwinSink,
    ) -> crate::error::Result<bool> {
        let first = *self.first_ns.get_or_insert(time);
        let Some(offset) = time.0.checked_sub(first.0) else {
            return Ok(false);
        };
        let t = offset as f64 * 1e-9;
        if self.last_frame_s.is_some_and(|last| t <= last) {
            return Ok(false);
        }
        if self.auto_start.is_some() {
            return self.hold_for_alignment(time, t, poses, sink);
        }
        self.predict_attitudes(t);
        self.note_frame_gap(t);
        self.take_reference_samples(time, first);

        let mut events = std::mem::take(&mut self.events);
        events.clear();
        self.judge_inputs(t, poses, &mut events);
        let mut frame = std::mem::replace(&mut self.frame, empty_frame());
        self.measure_drones(t, poses, &mut frame, &mut events);
        let poses = poses.get(..self.drones.len()).unwrap_or(poses);
        let (act_s, reference_act) = self.run_outer_loops(t, poses);
        self.judging.end_frame(&EngineRound {
            t,
            act_s,
            reference: &reference_act,
            poses,
            primary: &self.primary,
            model_params: &self.model_params,
        });
        self.fill_outputs(&mut frame, t, time);
        let delivered = sink
            .frame(&frame)
            .and_then(|()| events.iter().try_for_each(|e| sink.event(e)));
        self.frame = frame;
        self.events = events;
        delivered?;
        self.last_frame_s = Some(t);
        self.last_time_s = t;
        Ok(true)
    }

    /// The attitude models (eqs. 7–8: each drone's attitude loop and rotational dynamics,
    /// [`attitude_model`]) integrated from the last frame to `t`, each round's set-points
    /// applied when they reach the drones (`latency_s` after their capture): the predicted
    /// roll and pitch at this frame. The judging rule's shadow twin too.
    fn predict_attitudes(&mut self, t: f64) {
        self.primary.advance_to(&self.model_params, t);
        self.judging.advance_to(&self.model_params, t);
    }

    /// Each drone's part of the frame at `t` ([`measure`]): mocap judging, residuals,
    /// detectors, the disturbance residual.
    fn measure_drones(
        &mut self,
        t: f64,
        poses: &[Option<MeasuredPose>],
        frame: &mut TwinFrame,
        events: &mut Vec<TwinEvent>,
    ) {
        frame.drones.clear();
        for i in 0..self.drones.len() {
            let pose = poses.get(i).copied().flatten();
            let drone = self.measure_drone(i, t, pose, events);
            frame.drones.push(drone);
        }
    }

    /// The drones' outer loops on this frame's broadcast, as the drones run them when it
    /// reaches them at `act_s` = `t + latency_s`: the velocity estimates from the positions,
    /// the formation error (eq. 5) against r(act_s), the CNF commands u^X, u^Y (eqs. 15, 23),
    /// the desired attitude (eq. 12) and the altitude command (eq. 10); their set-points are
    /// queued for the attitude models. Returns `act_s` and r there.
    fn run_outer_loops(
        &mut self,
        t: f64,
        poses: &[Option<MeasuredPose>],
    ) -> (f64, ReferenceSample) {
        // The drones' outer loops ran on this broadcast once it reached them, glitches
        // included: the twin does the same so that it commands what they commanded.
        for (i, pose) in poses.iter().enumerate() {
            if let Some(p) = pose {
                self.primary
                    .outer_mut()
                    .measure(i, t, p.position_in_world_m);
            }
        }
        let act_s = t + self.params.latency_s;
        let reference_act = self.reference_at(act_s);
        self.primary.round(act_s, &reference_act);
        (act_s, reference_act)
    }

    /// The frame's outputs once the round has run: each drone's set-point, command, formation
    /// error and slot, the edges' lengths, the time and the reference r(t).
    fn fill_outputs(&self, frame: &mut TwinFrame, t: f64, time: Nanos) {
        let reference = self.reference_at(t);
        let z_ref = self.scenario.altitude.target_m;
        for (i, drone) in frame.drones.iter_mut().enumerate() {
            let o = self.primary.output(i);
            drone.desired_rpy_rad = o.desired_rpy_rad;
            drone.command_u_m_s2 = o.command_u_m_s2;
            drone.formation_error_m = o.formation_error_m;
            let slot = reference.position_m + self.scenario.drones[i].offset_m;
            drone.slot_m = Vector3::new(slot.x, slot.y, z_ref);
        }
        frame.edge_distances_m.clear();
        let drones = &frame.drones;
        frame.edge_distances_m.extend(
            self.edges.iter().map(|&(a, b)| {
                (drones[a].position_in_world_m - drones[b].position_in_world_m).norm()
            }),
        );
        frame.time_s = t;
        frame.log_time_ns = time.0;
        frame.reference_m = Vector3::new(reference.position_m.x, reference.position_m.y, z_ref);
    }

    /// Replaces `alerts` with the events under way after the last frame, in a stable order
    /// (for a live monitor; the caller's Vec is reused, so a frame allocates nothing).
    pub fn active_alerts_into(&self, alerts: &mut Vec<ActiveAlert>) {
        alerts.clear();
        for (drone, d) in self.drones.iter().enumerate() {
            for (axis_index, axis) in [Axis::Roll, Axis::Pitch].into_iter().enumerate() {
                if d.detectors[axis_index].is_active() {
                    alerts.push(ActiveAlert::Deviation { drone, axis });
                }
            }
            if d.disturbance.detector.is_active() {
                alerts.push(ActiveAlert::Disturbance { drone });
            }
            // Short dropouts are reported as events when they end; only a gap as long as a
            // tracking loss, or a glitch, is worth an alert while it lasts.
            let lost = d.missing.is_some_and(|run| {
                self.last_frame_s
                    .is_some_and(|t| t - run.start_s >= self.params.tracking_loss_s)
            });
            if lost || d.glitch.is_some() {
                alerts.push(ActiveAlert::Mocap { drone });
            }
        }
    }

    /// Closes every open event at the last frame's time and tells the sink the flight is over.
    pub fn finish(&mut self, sink: &mut dyn TwinSink) -> crate::error::Result<()> {
        self.align_now(sink)?;
        let t = self.last_time_s;
        let mut events = Vec::new();
        for (i, d) in self.drones.iter_mut().enumerate() {
            d.close_detectors(i, &mut events, |detector| detector.finish(t));
            if let Some(run) = d.missing.take() {
                events.push(missing_event(i, run, t, &self.params));
            }
            if let Some(span) = d.glitch.take() {
                events.push(glitch_event(i, span));
            }
        }
        for e in &events {
            sink.event(e)?;
        }
        sink.finish()
    }

    /// Tells the judging rule which inputs are missing at `t`; the excursions of the drones
    /// it stops judging are ended at the gap's start (or dropped if they began in it).
    fn judge_inputs(
        &mut self,
        t: f64,
        poses: &[Option<MeasuredPose>],
        events: &mut Vec<TwinEvent>,
    ) {
        self.inputs.clear();
        for (i, d) in self.drones.iter().enumerate() {
            let present = poses.get(i).copied().flatten().is_some();
            self.inputs.push(InputState {
                gap_start_s: d.missing.map(|run| run.start_s).or((!present).then_some(t)),
                present,
            });
        }
        let mut cuts = std::mem::take(&mut self.cuts);
        cuts.clear();
        self.judging.note_inputs(t, &self.inputs, &mut cuts);
        for &(i, at_s) in &cuts {
            self.drones[i].close_detectors(i, events, |detector| detector.cut(at_s));
        }
        self.cuts = cuts;
    }

    /// A whole frame missing (a gap much longer than the frame period) counts as missing
    /// samples for every drone.
    fn note_frame_gap(&mut self, t: f64) {
        if let Some(last) = self.last_frame_s {
            let dt = t - last;
            match self.period_s {
                Some(p) if dt > 2.5 * p => {
                    let missed = ((dt / p).round() as u32).saturating_sub(1);
                    for d in &mut self.drones {
                        let run = d.missing.get_or_insert(MissingRun {
                            start_s: last + p,
                            frames: 0,
                        });
                        run.frames += missed;
                    }
                }
                Some(p) => self.period_s = Some(p.min(dt).max(0.5 * p)),
                None => self.period_s = Some(dt),
            }
        }
    }
}

/// A frame without drones or edges (allocates nothing): the placeholder while the reused frame
/// is being filled.
fn empty_frame() -> TwinFrame {
    TwinFrame {
        time_s: 0.0,
        log_time_ns: 0,
        reference_m: Vector3::zeros(),
        drones: Vec::new(),
        edge_distances_m: Vec::new(),
        edge_desired_distances_m: Vec::new(),
    }
}
