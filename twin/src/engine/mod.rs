//! The lockstep twin: per measurement frame, every drone's controllers are re-run exactly as
//! the drone ran them (eqs. 5, 15/23, 10, 12, from the measured neighbour states), its attitude
//! loop and rotational dynamics are simulated forward to predict its pitch and roll, and the
//! prediction is compared with the measurement.
//!
//! The engine is clock-free: frames carry their own times (replay drives it from the file,
//! live from the wire), and its output goes to a [`TwinSink`].

pub mod attitude_model;
pub mod detect;
pub mod output;

use std::collections::VecDeque;

use nalgebra::{UnitQuaternion, Vector2, Vector3};
use quadtwin_model::ModelError;
use quadtwin_model::attitude::{euler_zyx, wrap_angle};
use quadtwin_model::config_bounds as bounds;
use quadtwin_model::estimator::VelocityEstimator;
use quadtwin_model::formation::ReferenceSample;
use quadtwin_model::onboard::OuterLoops;
use quadtwin_model::reference::SampledReference;
use quadtwin_model::scenario::{Scenario, TwinSection};

use self::attitude_model::{AttitudeModel, AttitudeModelParams};
use self::detect::{MissingRun, ThresholdDetector};
pub use self::output::{
    ActiveAlert, Axis, DroneFrame, MocapIssue, OnboardSample, TwinEvent, TwinFrame, TwinSetup,
    TwinSink,
};

/// A measured pose, world frame (Z up).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MeasuredPose {
    /// Position, m.
    pub position_m: Vector3<f64>,
    /// Attitude, body to world.
    pub world_from_body: UnitQuaternion<f64>,
}

/// The twin's settings, validated from the `[twin]` section.
#[derive(Debug, Clone, PartialEq)]
pub struct TwinParams {
    /// Delay from capture to the drones acting on it, s.
    pub latency_s: f64,
    /// Attitude model substep rate, Hz.
    pub model_rate_hz: f64,
    /// Deviation threshold, rad.
    pub threshold_rad: f64,
    /// Hysteresis release fraction.
    pub release_fraction: f64,
    /// Deviation persistence, s.
    pub persistence_s: f64,
    /// Warm-up after (re)initialization, s.
    pub warmup_s: f64,
    /// Glitch speed, m/s.
    pub glitch_speed_m_s: f64,
    /// Glitch minimum jump, m.
    pub glitch_min_jump_m: f64,
    /// Missing frames that make a dropout.
    pub dropout_min_frames: u32,
    /// Gap that makes a tracking loss, s.
    pub tracking_loss_s: f64,
    /// Disturbance force threshold, N.
    pub disturbance_threshold_n: f64,
    /// Disturbance persistence, s.
    pub disturbance_persistence_s: f64,
    /// Disturbance comparison window, s.
    pub disturbance_window_s: f64,
}

impl TwinParams {
    /// Validates the `[twin]` section (time source and up axis are the reader's business).
    pub fn from_section(t: &TwinSection) -> Result<Self, ModelError> {
        let positive = |key: &str, v: f64| -> Result<f64, ModelError> {
            if !v.is_finite() {
                Err(ModelError::NotFinite {
                    key: format!("twin.{key}"),
                    value: v,
                })
            } else if v <= 0.0 {
                Err(ModelError::NotPositive {
                    key: format!("twin.{key}"),
                    value: v,
                })
            } else {
                Ok(v)
            }
        };
        let latency_s = bounds::LATENCY_S.check("twin.latency_s", t.latency_s)?;
        let release_fraction = positive("release_fraction", t.release_fraction)?;
        if release_fraction > 1.0 {
            return Err(ModelError::OutOfRange {
                key: "twin.release_fraction".into(),
                value: release_fraction,
                range: "(0, 1]".into(),
            });
        }
        Ok(Self {
            latency_s,
            model_rate_hz: bounds::MODEL_RATE_HZ.check("twin.model_rate_hz", t.model_rate_hz)?,
            threshold_rad: bounds::THRESHOLD_DEG
                .check("twin.threshold_deg", t.threshold_deg)?
                .to_radians(),
            release_fraction,
            persistence_s: bounds::TWIN_DURATION_S.check("twin.persistence_s", t.persistence_s)?,
            warmup_s: positive("warmup_s", t.warmup_s)?,
            glitch_speed_m_s: positive("glitch_speed_m_s", t.glitch_speed_m_s)?,
            glitch_min_jump_m: positive("glitch_min_jump_m", t.glitch_min_jump_m)?,
            dropout_min_frames: t.dropout_min_frames.max(1),
            tracking_loss_s: bounds::TWIN_DURATION_S
                .check("twin.tracking_loss_s", t.tracking_loss_s)?,
            disturbance_threshold_n: positive(
                "disturbance_threshold_n",
                t.disturbance_threshold_n,
            )?,
            disturbance_persistence_s: positive(
                "disturbance_persistence_s",
                t.disturbance_persistence_s,
            )?,
            disturbance_window_s: positive("disturbance_window_s", t.disturbance_window_s)?,
        })
    }
}

/// Estimates the external force on one drone: measured velocity change against the velocity
/// change the model's thrust gives at the measured attitude, over a sliding window.
#[derive(Debug, Clone)]
struct DisturbanceEstimator {
    velocity: VelocityEstimator,
    thrust_n: Option<f64>,
    filtered_acceleration: Option<Vector3<f64>>,
    integral: Vector3<f64>,
    last_t: Option<f64>,
    history: VecDeque<(f64, Vector3<f64>, Vector3<f64>)>,
    detector: ThresholdDetector,
    peak_force_n: Vector3<f64>,
    force_n: Vector3<f64>,
}

/// Per-drone bookkeeping of the engine.
#[derive(Debug, Clone)]
struct DroneState {
    model: Option<AttitudeModel>,
    last_accepted: Option<(f64, Vector3<f64>)>,
    last_pose: Option<MeasuredPose>,
    missing: Option<MissingRun>,
    glitch: Option<(f64, f64)>,
    warmup_until_s: f64,
    detectors: [ThresholdDetector; 2],
    disturbance: DisturbanceEstimator,
}

/// A drone's attitude set-point Θ^d (rad) and altitude command u^Z (m/s²).
type Setpoint = (Vector3<f64>, f64);

/// The lockstep twin of a formation.
#[derive(Debug)]
pub struct Engine {
    scenario: Scenario,
    params: TwinParams,
    model_params: AttitudeModelParams,
    outer: OuterLoops,
    drones: Vec<DroneState>,
    /// Set-points on their way to the drones: (time they act, per drone (Θ^d, u^Z)).
    pending: VecDeque<(f64, Vec<Setpoint>)>,
    first_ns: Option<u64>,
    model_time_s: Option<f64>,
    last_frame_s: Option<f64>,
    period_s: Option<f64>,
    last_time_s: f64,
    /// Formation edges (their desired lengths |d_ij| are in `frame`, computed once).
    edges: Vec<(usize, usize)>,
    /// The reference read from the recording (`reference.kind = "channel"`), when used.
    recorded_reference: Option<RecordedReference>,
    /// Buffers reused from frame to frame, so that a frame allocates nothing once warm: the
    /// frame handed to the sink, its events, and emptied set-point lists for `pending`.
    frame: TwinFrame,
    events: Vec<TwinEvent>,
    spare_commands: Vec<Vec<Setpoint>>,
}

/// The recorded reference: samples waiting for their frame, and the causal fit of those up to
/// the current frame.
#[derive(Debug, Clone)]
struct RecordedReference {
    fit: SampledReference,
    incoming: VecDeque<(u64, Vector2<f64>)>,
}

impl Engine {
    /// A twin of the formation of `scenario` (its simulator sections are not used).
    pub fn new(scenario: Scenario, params: TwinParams) -> Result<Self, ModelError> {
        let outer = OuterLoops::new(&scenario)?;
        let model_params = AttitudeModelParams::new(&scenario, params.model_rate_hz);
        let n = scenario.drones.len();
        let detector = ThresholdDetector::new(
            params.threshold_rad,
            params.release_fraction,
            params.persistence_s,
        );
        let disturbance = DisturbanceEstimator {
            velocity: VelocityEstimator::new(scenario.velocity_cutoff_hz),
            thrust_n: None,
            filtered_acceleration: None,
            integral: Vector3::zeros(),
            last_t: None,
            history: VecDeque::new(),
            detector: ThresholdDetector::new(
                params.disturbance_threshold_n,
                params.release_fraction,
                params.disturbance_persistence_s,
            ),
            peak_force_n: Vector3::zeros(),
            force_n: Vector3::zeros(),
        };
        let state = DroneState {
            model: None,
            last_accepted: None,
            last_pose: None,
            missing: None,
            glitch: None,
            warmup_until_s: 0.0,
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
            outer,
            model_params,
            drones: vec![state; n],
            scenario,
            params,
            pending: VecDeque::new(),
            first_ns: None,
            model_time_s: None,
            last_frame_s: None,
            period_s: None,
            last_time_s: 0.0,
            edges,
            recorded_reference: None,
            frame,
            events: Vec::new(),
            spare_commands: Vec::new(),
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

    /// One sample of the recorded reference at recording time `time_ns` (same clock as the
    /// frames); used from the first frame at or after it. Ignored without
    /// [`Self::use_recorded_reference`].
    pub fn push_reference(&mut self, time_ns: u64, position_m: Vector2<f64>) {
        if let Some(r) = self.recorded_reference.as_mut() {
            r.incoming.push_back((time_ns, position_m));
        }
    }

    /// r(t), ṙ, r̈ at flight time `t_s`: analytic, or from the recorded samples.
    fn reference_at(&self, t_s: f64) -> ReferenceSample {
        match &self.recorded_reference {
            None => self.outer.reference().sample(t_s),
            Some(r) => r.fit.sample(t_s).unwrap_or_default(),
        }
    }

    /// Moves the recorded reference samples up to `time_ns` into the fit.
    fn take_reference_samples(&mut self, time_ns: u64, first_ns: u64) {
        if let Some(r) = self.recorded_reference.as_mut() {
            while r.incoming.front().is_some_and(|(ns, _)| *ns <= time_ns) {
                if let Some((ns, p)) = r.incoming.pop_front() {
                    let t = (i128::from(ns) - i128::from(first_ns)) as f64 * 1e-9;
                    r.fit.push(t, p);
                }
            }
        }
    }

    /// Puts flight time 0 at recording time `origin_ns` (the recording's own start) rather than
    /// at the first frame; to be called before the first frame.
    pub fn set_time_origin(&mut self, origin_ns: u64) {
        self.first_ns.get_or_insert(origin_ns);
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

    /// Processes one frame at recording time `time_ns`: `poses[i]` is drone i's measurement,
    /// or `None` if it is missing from the frame. Frames must come in increasing time; a frame
    /// that does not advance is ignored (returns `Ok(false)`).
    pub fn process_frame(
        &mut self,
        time_ns: u64,
        poses: &[Option<MeasuredPose>],
        sink: &mut dyn TwinSink,
    ) -> anyhow::Result<bool> {
        let first = *self.first_ns.get_or_insert(time_ns);
        let Some(offset) = time_ns.checked_sub(first) else {
            return Ok(false);
        };
        let t = offset as f64 * 1e-9;
        if self.last_frame_s.is_some_and(|last| t <= last) {
            return Ok(false);
        }
        self.advance_models_to(t);
        self.note_frame_gap(t);
        self.take_reference_samples(time_ns, first);

        let n = self.drones.len();
        let mut events = std::mem::take(&mut self.events);
        events.clear();
        let mut frame = std::mem::replace(&mut self.frame, empty_frame());
        frame.drones.clear();
        for i in 0..n {
            let pose = poses.get(i).copied().flatten();
            let drone = self.measure_drone(i, t, pose, &mut events);
            frame.drones.push(drone);
        }
        // The drones' outer loops ran on this broadcast once it reached them, glitches
        // included: the twin does the same so that it commands what they commanded.
        for (i, pose) in poses.iter().enumerate().take(n) {
            if let Some(p) = pose {
                self.outer.measure(i, t, p.position_m);
            }
        }
        let act_s = t + self.params.latency_s;
        let reference_act = self.reference_at(act_s);
        self.outer.round_as_broadcast(act_s, &reference_act);
        let mut commands = self.spare_commands.pop().unwrap_or_default();
        commands.clear();
        commands.extend((0..n).map(|i| {
            let o = self.outer.output(i);
            (o.desired_rpy_rad, o.u_z_m_s2)
        }));
        self.pending.push_back((act_s, commands));

        let reference = self.reference_at(t);
        let z_ref = self.scenario.altitude.target_m;
        for (i, drone) in frame.drones.iter_mut().enumerate() {
            let o = self.outer.output(i);
            drone.desired_rpy_rad = o.desired_rpy_rad;
            drone.command_u_m_s2 = o.command_u_m_s2;
            drone.formation_error_m = o.formation_error_m;
            let slot = reference.position_m + self.scenario.drones[i].offset_m;
            drone.slot_m = Vector3::new(slot.x, slot.y, z_ref);
        }
        frame.edge_distances_m.clear();
        let drones = &frame.drones;
        frame.edge_distances_m.extend(
            self.edges
                .iter()
                .map(|&(a, b)| (drones[a].position_m - drones[b].position_m).norm()),
        );
        frame.time_s = t;
        frame.log_time_ns = time_ns;
        frame.reference_m = Vector3::new(reference.position_m.x, reference.position_m.y, z_ref);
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
    pub fn finish(&mut self, sink: &mut dyn TwinSink) -> anyhow::Result<()> {
        let t = self.last_time_s;
        let mut events = Vec::new();
        for (i, d) in self.drones.iter_mut().enumerate() {
            for (axis_index, axis) in [Axis::Roll, Axis::Pitch].into_iter().enumerate() {
                if let Some(span) = d.detectors[axis_index].finish(t) {
                    events.push(TwinEvent::Deviation {
                        drone: i,
                        axis,
                        start_s: span.start_s,
                        end_s: span.end_s,
                        peak_rad: span.peak,
                    });
                }
            }
            if let Some(span) = d.disturbance.detector.finish(t) {
                events.push(TwinEvent::Disturbance {
                    drone: i,
                    start_s: span.start_s,
                    end_s: span.end_s,
                    peak_force_n: d.disturbance.peak_force_n,
                });
            }
            if let Some(run) = d.missing.take() {
                events.push(missing_event(i, run, t, &self.params));
            }
            if let Some((start_s, end_s)) = d.glitch.take() {
                events.push(TwinEvent::Mocap {
                    drone: i,
                    issue: MocapIssue::Glitch,
                    start_s,
                    end_s,
                });
            }
        }
        for e in &events {
            sink.event(e)?;
        }
        sink.finish()
    }

    /// Advances the attitude models to `t`, applying set-points when they reach the drones.
    fn advance_models_to(&mut self, t: f64) {
        let mut now = self.model_time_s.unwrap_or(t);
        while let Some((apply_s, _)) = self.pending.front() {
            if *apply_s > t {
                break;
            }
            let apply_s = apply_s.max(now);
            self.step_models(apply_s - now);
            now = apply_s;
            if let Some((_, commands)) = self.pending.pop_front() {
                for (d, &(desired, u_z)) in self.drones.iter_mut().zip(&commands) {
                    if let Some(m) = d.model.as_mut() {
                        m.command(desired, u_z);
                    }
                }
                self.spare_commands.push(commands);
            }
        }
        self.step_models(t - now);
        self.model_time_s = Some(t);
    }

    fn step_models(&mut self, dt_s: f64) {
        for d in &mut self.drones {
            if let Some(m) = d.model.as_mut() {
                m.advance(&self.model_params, dt_s);
            }
        }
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

    fn measure_drone(
        &mut self,
        i: usize,
        t: f64,
        pose: Option<MeasuredPose>,
        events: &mut Vec<TwinEvent>,
    ) -> DroneFrame {
        let params = &self.params;
        let model_params = &self.model_params;
        let mass_kg = self.scenario.vehicle.mass_kg;
        let d = &mut self.drones[i];
        let Some(pose) = pose else {
            d.missing
                .get_or_insert(MissingRun {
                    start_s: t,
                    frames: 0,
                })
                .frames += 1;
            return self.held_frame(i);
        };
        if let Some(run) = d.missing.take() {
            let event = missing_event(i, run, t, params);
            if matches!(
                event,
                TwinEvent::Mocap {
                    issue: MocapIssue::TrackingLoss,
                    ..
                }
            ) {
                if let Some(m) = d.model.as_mut() {
                    m.reset(model_params, pose.world_from_body);
                }
                d.warmup_until_s = t + params.warmup_s;
            }
            if run.frames >= params.dropout_min_frames
                || matches!(
                    event,
                    TwinEvent::Mocap {
                        issue: MocapIssue::TrackingLoss,
                        ..
                    }
                )
            {
                events.push(event);
            }
        }
        // A jump no drone can make between accepted samples is a glitch.
        let glitch = d.last_accepted.is_some_and(|(t0, p0)| {
            let jump = (pose.position_m - p0).norm();
            jump > params.glitch_min_jump_m && jump / (t - t0).max(1e-6) > params.glitch_speed_m_s
        });
        if glitch {
            let span = d.glitch.get_or_insert((t, t));
            span.1 = t;
        } else {
            if let Some((start_s, end_s)) = d.glitch.take() {
                events.push(TwinEvent::Mocap {
                    drone: i,
                    issue: MocapIssue::Glitch,
                    start_s,
                    end_s,
                });
            }
            d.last_accepted = Some((t, pose.position_m));
        }
        if d.model.is_none() {
            d.warmup_until_s = t + params.warmup_s;
            d.model = Some(AttitudeModel::new(model_params, pose.world_from_body));
        }
        let measured_rpy = euler_zyx(&pose.world_from_body);
        let predicted_rpy = d
            .model
            .as_ref()
            .map_or(measured_rpy, |m| euler_zyx(&m.attitude()));
        let residual = Vector2::new(
            wrap_angle(measured_rpy.x - predicted_rpy.x),
            wrap_angle(measured_rpy.y - predicted_rpy.y),
        );
        if t < d.warmup_until_s {
            d.detectors.iter_mut().for_each(ThresholdDetector::reset);
        } else if !glitch {
            for (axis_index, axis) in [Axis::Roll, Axis::Pitch].into_iter().enumerate() {
                if let Some(span) = d.detectors[axis_index].update(t, residual[axis_index]) {
                    events.push(TwinEvent::Deviation {
                        drone: i,
                        axis,
                        start_s: span.start_s,
                        end_s: span.end_s,
                        peak_rad: span.peak,
                    });
                }
            }
        }
        if !glitch {
            let u_z = self.outer.output(i).u_z_m_s2;
            let d = &mut self.drones[i];
            if let Some(span) = disturbance_update(
                &mut d.disturbance,
                &self.scenario,
                t,
                &pose,
                &measured_rpy,
                u_z,
                mass_kg,
                params,
                t >= d.warmup_until_s,
            ) {
                events.push(TwinEvent::Disturbance {
                    drone: i,
                    start_s: span.start_s,
                    end_s: span.end_s,
                    peak_force_n: d.disturbance.peak_force_n,
                });
            }
        }
        self.drones[i].last_pose = Some(pose);
        self.drone_frame(i, pose, !glitch, measured_rpy, predicted_rpy, residual)
    }

    /// The frame of a drone without a measurement: its last pose, the model's prediction.
    fn held_frame(&self, i: usize) -> DroneFrame {
        let d = &self.drones[i];
        let pose = d.last_pose.unwrap_or(MeasuredPose {
            position_m: self.scenario.drones[i].initial_position_m,
            world_from_body: UnitQuaternion::identity(),
        });
        let predicted = d
            .model
            .as_ref()
            .map_or(Vector3::zeros(), |m| euler_zyx(&m.attitude()));
        let measured = euler_zyx(&pose.world_from_body);
        self.drone_frame(i, pose, false, measured, predicted, Vector2::zeros())
    }

    /// A drone's frame from its pose and prediction; the outer loops' outputs and the slot are
    /// filled in once the round has run.
    fn drone_frame(
        &self,
        i: usize,
        pose: MeasuredPose,
        measured: bool,
        measured_rpy_rad: Vector3<f64>,
        predicted_rpy_rad: Vector3<f64>,
        residual_rad: Vector2<f64>,
    ) -> DroneFrame {
        DroneFrame {
            measured,
            position_m: pose.position_m,
            world_from_body: pose.world_from_body,
            velocity_m_s: self.outer.velocity_m_s(i),
            measured_rpy_rad,
            predicted_rpy_rad,
            desired_rpy_rad: Vector3::zeros(),
            residual_rad,
            formation_error_m: Vector2::zeros(),
            command_u_m_s2: Vector2::zeros(),
            slot_m: Vector3::zeros(),
            disturbance_force_n: self.drones[i].disturbance.force_n,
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

fn missing_event(drone: usize, run: MissingRun, t: f64, params: &TwinParams) -> TwinEvent {
    let issue = if t - run.start_s >= params.tracking_loss_s {
        MocapIssue::TrackingLoss
    } else {
        MocapIssue::Dropout
    };
    TwinEvent::Mocap {
        drone,
        issue,
        start_s: run.start_s,
        end_s: t,
    }
}

/// One step of the disturbance estimate; returns a finished disturbance event.
#[allow(clippy::too_many_arguments)]
fn disturbance_update(
    est: &mut DisturbanceEstimator,
    scenario: &Scenario,
    t: f64,
    pose: &MeasuredPose,
    measured_rpy_rad: &Vector3<f64>,
    u_z_m_s2: f64,
    mass_kg: f64,
    params: &TwinParams,
    judge: bool,
) -> Option<detect::Span> {
    let vehicle = &scenario.vehicle;
    let v = est.velocity.update(t, pose.position_m);
    let dt = est.last_t.map_or(0.0, |t0| t - t0);
    est.last_t = Some(t);
    let rpy = measured_rpy_rad;
    let command_n =
        quadtwin_model::altitude::thrust(mass_kg, vehicle.gravity_m_s2, u_z_m_s2, rpy.x, rpy.y);
    let tau = scenario.plant.motor_time_constant_s;
    let thrust = est.thrust_n.get_or_insert(command_n);
    if tau > 0.0 {
        *thrust += (1.0 - (-dt / tau).exp()) * (command_n - *thrust);
    } else {
        *thrust = command_n;
    }
    let body_z = pose.world_from_body * Vector3::z();
    let a_model = body_z * (*thrust / mass_kg)
        - Vector3::new(0.0, 0.0, vehicle.gravity_m_s2)
        - v * (scenario.plant.linear_drag_n_s_m / mass_kg);
    // The same first-order lag as the velocity estimator, so both sides carry it.
    let tau_v = 1.0 / (std::f64::consts::TAU * scenario.velocity_cutoff_hz);
    let previous = est.filtered_acceleration.unwrap_or(a_model);
    let alpha = if dt > 0.0 { dt / (tau_v + dt) } else { 1.0 };
    let filtered = previous + (a_model - previous) * alpha;
    est.filtered_acceleration = Some(filtered);
    est.integral += (previous + filtered) * (0.5 * dt);
    est.history.push_back((t, v, est.integral));
    while est.history.len() > 2
        && est
            .history
            .get(1)
            .is_some_and(|h| h.0 <= t - params.disturbance_window_s)
    {
        est.history.pop_front();
    }
    let &(t0, v0, a0) = est.history.front()?;
    if t - t0 < 0.9 * params.disturbance_window_s {
        return None;
    }
    let force = ((v - v0) - (est.integral - a0)) * (mass_kg / (t - t0));
    // A thrust error acts along body z; what is left across it is an external push.
    let lateral = force - body_z * force.dot(&body_z);
    est.force_n = lateral;
    if !judge {
        est.detector.reset();
        return None;
    }
    let magnitude = lateral.norm();
    if est.detector.is_idle() {
        est.peak_force_n = Vector3::zeros();
    }
    if magnitude >= params.disturbance_threshold_n && magnitude > est.peak_force_n.norm() {
        est.peak_force_n = lateral;
    }
    est.detector.update(t, magnitude)
}
