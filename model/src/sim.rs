//! The flight simulator: n quadrotors in closed loop, each running its own onboard controllers
//! from the mocap broadcast and its neighbours' radio messages only.
//!
//! Per physics step (rate `physics_rate_hz`, RK4):
//! 1. mocap frames whose latency has elapsed are delivered: every drone updates its velocity
//!    estimates and runs its formation (eqs. 5, 15/23 with the chosen Ẍ^d), desired-attitude
//!    (eq. 12) and altitude (eq. 10) controllers — so these run at the mocap rate;
//! 2. each drone's attitude loop (eqs. 7–8) runs on its IMU (true attitude and body rate) and
//!    the thrust of eq. (9) is formed;
//!    where the rotors are limited (`[vehicle] max_rotor_thrust_n`, a `rotor-limit` fault) the
//!    mixer clamps each rotor and the body gets what the rotors give ([`crate::mixer`]);
//! 3. the rigid bodies are integrated with the faults' disturbances (a payload: with the
//!    changed mass and inertia, the controllers keeping the nominal ones);
//! 4. when a mocap capture time falls inside the step, the true poses are interpolated to it and
//!    the emulator produces the frame, which is returned with the ground truth.

use std::collections::VecDeque;

use nalgebra::{Matrix3, Vector2, Vector3};

use crate::altitude::thrust_with_tilt;
use crate::attitude::{DesiredAttitudeFilter, attitude_loop_step, euler_zyx};
use crate::dynamics::{BodyState, Wrench, motor_loss_disturbance, step_with_inverse};
use crate::error::ModelError;
use crate::faults::{FaultKind, PlantFaults};
use crate::formation::{PlanarState, formation_error, tracking_error};
use crate::mixer::Mixer;
use crate::mocap::{MocapEmulator, MocapSample};
use crate::outer_loops::OuterLoops;
use crate::per_drone::DroneModel;
use crate::pose::MeasuredPose;
use crate::scenario::Scenario;

/// One mocap frame as captured, with when it reaches the drones.
#[derive(Debug, Clone, PartialEq)]
pub struct MocapFrame {
    /// Frame number, from 0.
    pub frame_number: u64,
    /// Capture time (flight time), s.
    pub capture_time_s: f64,
    /// Delivery time = capture + latency, s.
    pub delivery_time_s: f64,
    /// One sample per drone, in scenario order.
    pub samples: Vec<MocapSample>,
}

/// The simulator's ground truth for one drone at a capture time. Never an input to the twin.
#[derive(Debug, Clone, PartialEq)]
pub struct DroneTruth {
    /// True position, m.
    pub position_m: Vector3<f64>,
    /// True velocity, m/s.
    pub velocity_m_s: Vector3<f64>,
    /// True attitude (roll, pitch, yaw), rad.
    pub attitude_rpy_rad: Vector3<f64>,
    /// The attitude the drone commands (eq. 12), rad.
    pub desired_rpy_rad: Vector3<f64>,
    /// Formation controller output (u^X, u^Y), m/s².
    pub command_u_m_s2: Vector2<f64>,
    /// Formation error e_i of eq. (5) from true states, m.
    pub formation_error_m: Vector2<f64>,
    /// Tracking error x_i − r − d_i0 of eq. (2), m.
    pub tracking_error_m: Vector2<f64>,
    /// Labels of the faults acting on this drone.
    pub faults: Vec<&'static str>,
}

/// A frame with the truth at its capture time.
#[derive(Debug, Clone, PartialEq)]
pub struct SimFrame {
    /// What the mocap system reports.
    pub mocap: MocapFrame,
    /// Ground truth, one per drone.
    pub truth: Vec<DroneTruth>,
}

/// One delivery of a mocap frame to the drones: the attitude set-points Θ^d (eq. 12) their
/// outer loops computed from it — what a firmware would log as its attitude set-point.
#[derive(Debug, Clone, PartialEq)]
pub struct ControlRound {
    /// Flight time of the round (the physics step at which the frame was delivered), s.
    pub time_s: f64,
    /// Per drone, in scenario order: the commanded (roll, pitch, yaw), rad.
    pub desired_rpy_rad: Vec<Vector3<f64>>,
}

/// What a drone knows of another body from the broadcast, at one delivery.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Broadcast {
    time_s: f64,
    state: PlanarState,
    command: Vector2<f64>,
}

/// A running simulation. Call [`Simulation::next_frame`] until it returns `None`.
#[derive(Debug)]
pub struct Simulation {
    scenario: Scenario,
    dt_s: f64,
    steps_total: u64,
    step_index: u64,
    inertia_inverse: Vec<Matrix3<f64>>,
    /// Each drone's mixer (used where its rotors are limited).
    mixers: Vec<Mixer>,
    /// Each drone's attitude loop, vehicle and plant (the fleet's with its own values).
    models: Vec<DroneModel>,
    bodies: Vec<BodyState>,
    /// The bodies at the start of the current step (for interpolating captures).
    before: Vec<BodyState>,
    outer: OuterLoops,
    attitude_filters: Vec<DesiredAttitudeFilter>,
    history: Vec<VecDeque<Broadcast>>,
    history_span_s: f64,
    frozen_links: Vec<Option<Broadcast>>,
    offsets_m: Vec<Vector2<f64>>,
    mocap: MocapEmulator,
    pending: VecDeque<MocapFrame>,
    next_frame_number: u64,
    /// Control rounds since the last [`Simulation::take_control_rounds`], when recorded.
    rounds: Option<Vec<ControlRound>>,
}

impl Simulation {
    /// Starts a simulation of `scenario`, every drone hovering at its initial position.
    pub fn new(scenario: Scenario) -> Result<Self, ModelError> {
        let n = scenario.drones.len();
        let dt_s = 1.0 / scenario.physics_rate_hz;
        let steps_total = (scenario.duration_s * scenario.physics_rate_hz).round() as u64;
        let models: Vec<DroneModel> = (0..n).map(|i| scenario.drone_model(i)).collect();
        let bodies: Vec<_> = scenario
            .drones
            .iter()
            .zip(&models)
            .map(|(d, m)| BodyState::hovering(d.initial_position_m, &m.vehicle))
            .collect();
        let outer = OuterLoops::new(&scenario)?;
        let attitude_filters = vec![DesiredAttitudeFilter::new(scenario.desired_derivatives); n];
        let history_span_s = scenario
            .faults
            .iter()
            .filter_map(|f| match f.kind {
                FaultKind::NeighbourLinkDelay { delay_s, .. } => Some(delay_s),
                _ => None,
            })
            .fold(0.0, f64::max);
        let history = (0..n).map(|_| VecDeque::new()).collect();
        let frozen_links = vec![None; scenario.faults.len()];
        let mocap = MocapEmulator::new(scenario.mocap.clone(), scenario.seed);
        let inertia_inverse = models.iter().map(|m| m.vehicle.inertia_inverse()).collect();
        let offsets_m = scenario.drones.iter().map(|d| d.offset_m).collect();
        Ok(Self {
            scenario,
            dt_s,
            steps_total,
            step_index: 0,
            inertia_inverse,
            mixers: models.iter().map(|m| Mixer::new(&m.vehicle)).collect(),
            models,
            before: bodies.clone(),
            bodies,
            outer,
            attitude_filters,
            history,
            history_span_s,
            frozen_links,
            offsets_m,
            mocap,
            pending: VecDeque::new(),
            next_frame_number: 0,
            rounds: None,
        })
    }

    /// Starts keeping the control rounds (off by default), for
    /// [`Simulation::take_control_rounds`].
    pub fn record_control_rounds(&mut self) {
        self.rounds.get_or_insert_with(Vec::new);
    }

    /// The control rounds run since the last call (empty unless recorded).
    pub fn take_control_rounds(&mut self) -> Vec<ControlRound> {
        self.rounds.as_mut().map(std::mem::take).unwrap_or_default()
    }

    /// The scenario being simulated.
    pub fn scenario(&self) -> &Scenario {
        &self.scenario
    }

    /// Current simulation time, s.
    pub fn time_s(&self) -> f64 {
        self.step_index as f64 * self.dt_s
    }

    /// The true body states now.
    pub fn bodies(&self) -> &[BodyState] {
        &self.bodies
    }

    /// Runs until the next mocap capture and returns it; `None` once the flight is over.
    pub fn next_frame(&mut self) -> Option<SimFrame> {
        while self.step_index < self.steps_total {
            let t = self.time_s();
            while self
                .pending
                .front()
                .is_some_and(|f| f.delivery_time_s <= t + 1e-9)
            {
                if let Some(frame) = self.pending.pop_front() {
                    self.control_round(&frame, t);
                }
            }
            self.before.copy_from_slice(&self.bodies);
            self.physics_step(t);
            self.step_index += 1;
            let t_next = self.time_s();
            let capture_t = self.next_frame_number as f64 / self.scenario.mocap.rate_hz;
            if capture_t <= t_next + 1e-9 {
                let s = ((capture_t - t) / self.dt_s).clamp(0.0, 1.0);
                let before = std::mem::take(&mut self.before);
                let frame = self.capture(capture_t, &before, s);
                self.before = before;
                return Some(frame);
            }
        }
        None
    }

    fn capture(&mut self, capture_t: f64, before: &[BodyState], s: f64) -> SimFrame {
        let interpolated: Vec<BodyState> = before
            .iter()
            .zip(&self.bodies)
            .map(|(a, b)| BodyState {
                position_m: a.position_m.lerp(&b.position_m, s),
                velocity_m_s: a.velocity_m_s.lerp(&b.velocity_m_s, s),
                world_from_body: a.world_from_body.slerp(&b.world_from_body, s),
                ..*b
            })
            .collect();
        let poses: Vec<MeasuredPose> = interpolated
            .iter()
            .map(|b| MeasuredPose::new(b.position_m.into(), b.world_from_body))
            .collect();
        let samples = self.mocap.capture(capture_t, &poses);
        let frame = MocapFrame {
            frame_number: self.next_frame_number,
            capture_time_s: capture_t,
            delivery_time_s: capture_t + self.scenario.mocap.latency_s,
            samples,
        };
        self.next_frame_number += 1;
        self.pending.push_back(frame.clone());
        let truth = self.truth(capture_t, &interpolated);
        SimFrame {
            mocap: frame,
            truth,
        }
    }

    fn truth(&self, t: f64, bodies: &[BodyState]) -> Vec<DroneTruth> {
        let sc = &self.scenario;
        let reference = sc.reference.sample(t);
        let offsets = &self.offsets_m;
        let planar: Vec<PlanarState> = bodies.iter().map(planar_of).collect();
        bodies
            .iter()
            .enumerate()
            .map(|(i, b)| DroneTruth {
                position_m: b.position_m,
                velocity_m_s: b.velocity_m_s,
                attitude_rpy_rad: euler_zyx(&b.world_from_body),
                desired_rpy_rad: self.outer.output(i).desired_rpy_rad,
                command_u_m_s2: self.outer.output(i).command_u_m_s2,
                formation_error_m: formation_error(&sc.graph, i, &planar, offsets, &reference)
                    .position_m,
                tracking_error_m: tracking_error(&planar[i], &offsets[i], &reference).position_m,
                faults: sc
                    .faults
                    .iter()
                    .filter(|f| f.drone == i && f.is_active(t))
                    .map(|f| f.kind.label())
                    .collect(),
            })
            .collect()
    }

    /// Delivery of one frame: estimators, then every drone's outer loops in a fixed order.
    fn control_round(&mut self, frame: &MocapFrame, t: f64) {
        for (j, sample) in frame.samples.iter().enumerate() {
            if let Some(pose) = sample.pose {
                self.outer
                    .measure(j, frame.capture_time_s, pose.position_in_world_m);
            }
        }
        let now: Vec<Broadcast> = (0..self.outer.len())
            .map(|j| Broadcast {
                time_s: t,
                state: self.outer.broadcast_state(j),
                command: self.outer.broadcast_command(j),
            })
            .collect();
        for (k, fault) in self.scenario.faults.iter().enumerate() {
            if let FaultKind::NeighbourLinkLoss { neighbour } = fault.kind {
                if !fault.is_active(t) {
                    self.frozen_links[k] = None;
                } else if self.frozen_links[k].is_none() {
                    self.frozen_links[k] = Some(now[neighbour]);
                }
            }
        }
        let Self {
            scenario,
            history,
            frozen_links,
            outer,
            ..
        } = self;
        let mut patch = |i: usize, states: &mut [PlanarState], commands: &mut [Vector2<f64>]| {
            for (j, seen) in link_overrides(scenario, history, frozen_links, i, t) {
                states[j] = seen.state;
                commands[j] = seen.command;
            }
        };
        outer.round(t, &mut patch);
        if let Some(rounds) = self.rounds.as_mut() {
            rounds.push(ControlRound {
                time_s: t,
                desired_rpy_rad: (0..self.outer.len())
                    .map(|i| self.outer.output(i).desired_rpy_rad)
                    .collect(),
            });
        }
        for (j, b) in now.into_iter().enumerate() {
            let hist = &mut self.history[j];
            hist.push_back(Broadcast {
                command: self.outer.output(j).command_u_m_s2,
                ..b
            });
            let horizon = t - self.history_span_s - 0.05;
            while hist.len() > 1 && hist.front().is_some_and(|h| h.time_s < horizon) {
                hist.pop_front();
            }
        }
    }

    fn physics_step(&mut self, t: f64) {
        let sc = &self.scenario;
        for i in 0..self.bodies.len() {
            let body = self.bodies[i];
            let own = &self.models[i];
            let outer = self.outer.output(i);
            let mut torque_effectiveness = 1.0;
            let mut wrench = Wrench::default();
            let mut plant = PlantFaults {
                payload: None,
                max_rotor_thrust_n: own.vehicle.max_rotor_thrust_n,
            };
            for fault in sc.faults.iter().filter(|f| f.drone == i && f.is_active(t)) {
                plant.add(&fault.kind);
                match fault.kind {
                    FaultKind::AttitudeGainDegradation { factor } => torque_effectiveness *= factor,
                    FaultKind::MotorThrustLoss {
                        motor,
                        loss_fraction,
                    } => {
                        let (lost, torque) = motor_loss_disturbance(
                            &own.vehicle,
                            motor,
                            loss_fraction,
                            body.thrust_n,
                        );
                        wrench.thrust_loss_n += lost;
                        wrench.external_torque_in_body_nm += torque;
                    }
                    FaultKind::WindGust { .. } => {
                        wrench.external_force_in_world_n += fault.gust_force_n(t)
                    }
                    _ => {}
                }
            }
            let (torque_in_body_nm, trig) = attitude_loop_step(
                &own.attitude,
                &own.vehicle.inertia_kg_m2,
                &mut self.attitude_filters[i],
                &body.world_from_body,
                &body.rate_in_body_rad_s,
                &outer.desired_rpy_rad,
                self.dt_s,
            );
            wrench.torque_command_in_body_nm = torque_effectiveness * torque_in_body_nm;
            wrench.thrust_command_n = thrust_with_tilt(
                own.vehicle.mass_kg,
                own.vehicle.gravity_m_s2,
                outer.u_z_m_s2,
                trig.tilt_cos(),
            );
            if let Some(max) = plant.max_rotor_thrust_n {
                let given = self.mixers[i].deliver(
                    wrench.thrust_command_n,
                    &wrench.torque_command_in_body_nm,
                    max,
                );
                wrench.thrust_command_n = given.thrust_n;
                wrench.torque_command_in_body_nm = given.torque_in_body_nm;
            }
            // What the rotors give of the firmware's collective command (a payload it does not
            // know); exact for the nominal 1.
            wrench.thrust_command_n *= own.plant.thrust_scale;
            // A payload changes the plant only: the controllers above kept the nominal values.
            let payload = plant.plant_vehicle(&own.vehicle);
            let (vehicle, inertia_inverse) = match &payload {
                Some(v) => (v, v.inertia_inverse()),
                None => (&own.vehicle, self.inertia_inverse[i]),
            };
            self.bodies[i] = step_with_inverse(
                &body,
                vehicle,
                &inertia_inverse,
                &own.plant,
                &wrench,
                self.dt_s,
            );
        }
    }
}

/// What drone `i` receives instead of the broadcast across its faulty links at `t`: a
/// neighbour's older message (delay) or its last message before the loss.
fn link_overrides<'a>(
    scenario: &'a Scenario,
    history: &'a [VecDeque<Broadcast>],
    frozen_links: &'a [Option<Broadcast>],
    i: usize,
    t: f64,
) -> impl Iterator<Item = (usize, Broadcast)> + 'a {
    scenario
        .faults
        .iter()
        .enumerate()
        .filter(move |(_, f)| f.drone == i && f.is_active(t))
        .filter_map(move |(k, fault)| match fault.kind {
            FaultKind::NeighbourLinkDelay { neighbour, delay_s } => {
                let old = history[neighbour]
                    .iter()
                    .rev()
                    .find(|h| h.time_s <= t - delay_s);
                old.or_else(|| history[neighbour].front())
                    .map(|h| (neighbour, *h))
            }
            FaultKind::NeighbourLinkLoss { neighbour } => frozen_links[k].map(|b| (neighbour, b)),
            _ => None,
        })
}

fn planar_of(b: &BodyState) -> PlanarState {
    PlanarState {
        position_m: b.position_m.xy(),
        velocity_m_s: b.velocity_m_s.xy(),
    }
}
