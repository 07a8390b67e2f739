//! The drones' outer loops as they run onboard, shared by the simulator and the twin: velocity
//! estimation from the mocap broadcast, the formation controller (eqs. 5, 15, 23) with the
//! chosen Ẍ^d, the desired attitude (eq. 12) and the altitude controller (eq. 10).
//!
//! One round runs at each mocap delivery, every drone in index order. A drone sees every
//! body's position from the broadcast and its neighbours' commands as they were broadcast at
//! the previous round (that is what eq. 17's feed-forward can use onboard).

use nalgebra::{Point3, Vector2, Vector3};

use crate::altitude::AltitudeController;
use crate::attitude::desired_attitude;
use crate::control::AxisController;
use crate::error::ModelError;
use crate::estimator::VelocityEstimator;
use crate::feedforward::{FeedForward, JointFeedForward, LowPass, neighbour_command_mean};
use crate::formation::{PlanarState, ReferenceSample, formation_error};
use crate::graph::FormationGraph;
use crate::reference::Reference;
use crate::scenario::Scenario;

/// What a round lets the caller change of what drone `i` sees: `patch(i, states, commands)`
/// may replace other bodies' states and commands (faulty radio links in the simulator).
pub type LinkPatch<'a> = dyn FnMut(usize, &mut [PlanarState], &mut [Vector2<f64>]) + 'a;

/// What one drone's outer loops command after a round.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct OuterOutput {
    /// Formation controller output u = (u^X, u^Y), m/s².
    pub command_u_m_s2: Vector2<f64>,
    /// Desired attitude (φ^d, θ^d, ψ^d) of eq. (12), rad.
    pub desired_rpy_rad: Vector3<f64>,
    /// Altitude command u^Z of eq. (10), m/s².
    pub u_z_m_s2: f64,
    /// Formation error e_i (eq. 5) as the drone computed it, m.
    pub formation_error_m: Vector2<f64>,
}

/// Buffers reused by every round, so that a round allocates nothing.
#[derive(Debug, Clone, Default)]
struct Scratch {
    states: Vec<PlanarState>,
    commands: Vec<Vector2<f64>>,
    feedback: Vec<Vector2<f64>>,
    neighbour_means: Vec<Vector2<f64>>,
    broadcast_states: Vec<PlanarState>,
}

/// The outer loops of every drone of a formation.
#[derive(Debug, Clone)]
pub struct OuterLoops {
    graph: FormationGraph,
    controller: AxisController,
    feed_forward: FeedForward,
    altitude: AltitudeController,
    gravity_m_s2: f64,
    reference: Reference,
    offsets_m: Vec<Vector2<f64>>,
    initial_xy_m: Vec<Vector2<f64>>,
    nominal_round_s: f64,
    estimators: Vec<VelocityEstimator>,
    heights: Vec<(f64, f64)>,
    outputs: Vec<OuterOutput>,
    broadcast_commands: Vec<Vector2<f64>>,
    lowpass: Vec<[Option<LowPass>; 2]>,
    last_round_s: Vec<Option<f64>>,
    joint: Option<JointFeedForward>,
    scratch: Scratch,
}

impl OuterLoops {
    /// The outer loops of `scenario`'s drones, before any measurement (hovering commands).
    pub fn new(scenario: &Scenario) -> Result<Self, ModelError> {
        let n = scenario.drones.len();
        let joint = match scenario.feed_forward {
            FeedForward::JointSolve => Some(JointFeedForward::new(&scenario.graph)?),
            _ => None,
        };
        Ok(Self {
            graph: scenario.graph.clone(),
            controller: scenario.controller,
            feed_forward: scenario.feed_forward,
            altitude: scenario.altitude,
            gravity_m_s2: scenario.vehicle.gravity_m_s2,
            reference: scenario.reference.clone(),
            offsets_m: scenario.drones.iter().map(|d| d.offset_m).collect(),
            initial_xy_m: scenario
                .drones
                .iter()
                .map(|d| d.initial_position_m.xy())
                .collect(),
            nominal_round_s: 1.0 / scenario.mocap.rate_hz,
            estimators: (0..n)
                .map(|_| VelocityEstimator::new(scenario.velocity_cutoff_hz))
                .collect(),
            heights: scenario
                .drones
                .iter()
                .map(|d| (d.initial_position_m.z, 0.0))
                .collect(),
            outputs: vec![OuterOutput::default(); n],
            broadcast_commands: vec![Vector2::zeros(); n],
            lowpass: vec![[None, None]; n],
            last_round_s: vec![None; n],
            joint,
            scratch: Scratch::default(),
        })
    }

    /// Number of drones.
    pub fn len(&self) -> usize {
        self.outputs.len()
    }

    /// Always false: a formation has at least one drone.
    pub fn is_empty(&self) -> bool {
        self.outputs.is_empty()
    }

    /// Feeds drone `drone`'s mocap position captured at `capture_time_s` to the velocity
    /// estimate every drone keeps of it.
    pub fn measure(&mut self, drone: usize, capture_time_s: f64, position_in_world_m: Point3<f64>) {
        let v = self.estimators[drone].update(capture_time_s, position_in_world_m.coords);
        self.heights[drone] = (position_in_world_m.z, v.z);
    }

    /// Restarts the velocity estimate every drone keeps of body `drone` from the position
    /// measured at `t_s` and `velocity_m_s` (the twin's judging starts a second twin so).
    pub fn restart_estimate(
        &mut self,
        drone: usize,
        t_s: f64,
        position_in_world_m: Point3<f64>,
        velocity_m_s: Vector3<f64>,
    ) {
        self.estimators[drone].restart(t_s, position_in_world_m.coords, velocity_m_s);
        self.heights[drone] = (position_in_world_m.z, velocity_m_s.z);
    }

    /// Restarts what drone `drone`'s feed-forward remembers: its broadcast command becomes
    /// `command_m_s2` and its feed-forward low-pass starts again from its next input (the
    /// twin's judging starts a second twin so).
    pub fn restart_feed_forward(&mut self, drone: usize, command_m_s2: Vector2<f64>) {
        self.broadcast_commands[drone] = command_m_s2;
        self.lowpass[drone] = [None, None];
    }

    /// What the broadcast says of body `j` now: last measured position (its start position
    /// before any) and estimated velocity.
    pub fn broadcast_state(&self, j: usize) -> PlanarState {
        PlanarState {
            position_m: self.estimators[j]
                .position_m()
                .map_or(self.initial_xy_m[j], |p| p.xy()),
            velocity_m_s: self.estimators[j].velocity_m_s().xy(),
        }
    }

    /// The velocity estimate of body `j`, m/s (3D).
    pub fn velocity_m_s(&self, j: usize) -> Vector3<f64> {
        self.estimators[j].velocity_m_s()
    }

    /// Drone `i`'s command as its neighbours received it over the radio (the previous round's).
    pub fn broadcast_command(&self, i: usize) -> Vector2<f64> {
        self.broadcast_commands[i]
    }

    /// Drone `i`'s outputs after the last round.
    pub fn output(&self, i: usize) -> &OuterOutput {
        &self.outputs[i]
    }

    /// The reference r(t).
    pub fn reference(&self) -> &Reference {
        &self.reference
    }

    /// Runs every drone's outer loops at `t_s`. `patch(i, states, commands)` may replace what
    /// drone `i` sees of other bodies (faulty radio links in the simulator); the twin passes a
    /// no-op.
    pub fn round(&mut self, t_s: f64, patch: &mut LinkPatch<'_>) {
        let reference = self.reference.sample(t_s);
        self.round_with_reference(t_s, &reference, patch);
    }

    /// [`Self::round`] with r(t), ṙ, r̈ given instead of sampled from the scenario's reference
    /// (the twin's recorded reference channel).
    pub fn round_with_reference(
        &mut self,
        t_s: f64,
        reference: &ReferenceSample,
        patch: &mut LinkPatch<'_>,
    ) {
        self.round_seeing(t_s, reference, Some(patch));
    }

    /// [`Self::round_with_reference`] with every drone seeing the broadcast as it is (the
    /// twin's case): the same round as with a no-op patch, without copying the n states and
    /// commands once per drone (O(n²) per round).
    pub fn round_as_broadcast(&mut self, t_s: f64, reference: &ReferenceSample) {
        self.round_seeing(t_s, reference, None);
    }

    fn round_seeing(
        &mut self,
        t_s: f64,
        reference: &ReferenceSample,
        mut patch: Option<&mut LinkPatch<'_>>,
    ) {
        let reference = *reference;
        let n = self.len();
        let mut scratch = std::mem::take(&mut self.scratch);
        scratch.broadcast_states.clear();
        scratch
            .broadcast_states
            .extend((0..n).map(|j| self.broadcast_state(j)));
        scratch.feedback.clear();
        scratch.neighbour_means.clear();
        for i in 0..n {
            let (states, commands) = match patch.as_mut() {
                Some(patch) => {
                    scratch.states.clear();
                    scratch.states.extend_from_slice(&scratch.broadcast_states);
                    scratch.commands.clear();
                    scratch.commands.extend_from_slice(&self.broadcast_commands);
                    patch(i, &mut scratch.states, &mut scratch.commands);
                    (&scratch.states, &scratch.commands)
                }
                None => (&scratch.broadcast_states, &self.broadcast_commands),
            };
            let e = formation_error(&self.graph, i, states, &self.offsets_m, &reference);
            self.outputs[i].formation_error_m = e.position_m;
            scratch.feedback.push(Vector2::new(
                self.controller.feedback(e.position_m.x, e.velocity_m_s.x),
                self.controller.feedback(e.position_m.y, e.velocity_m_s.y),
            ));
            let mean =
                neighbour_command_mean(&self.graph, i, commands, &reference.acceleration_m_s2);
            scratch.neighbour_means.push(mean);
        }
        let joint = self
            .joint
            .as_ref()
            .map(|j| j.solve(&scratch.feedback, &reference.acceleration_m_s2));
        for i in 0..n {
            let feed_forward = match self.feed_forward {
                FeedForward::Zero => Vector2::zeros(),
                FeedForward::JointSolve => joint.as_ref().map_or_else(Vector2::zeros, |a| a[i]),
                FeedForward::NeighbourCommands {
                    lowpass_cutoff_hz: None,
                } => scratch.neighbour_means[i],
                FeedForward::NeighbourCommands {
                    lowpass_cutoff_hz: Some(fc),
                } => {
                    let dt = self.last_round_s[i]
                        .map_or(self.nominal_round_s, |t0| (t_s - t0).max(1e-6));
                    let mut out = Vector2::zeros();
                    for (axis, filter) in self.lowpass[i].iter_mut().enumerate() {
                        let filter = filter.get_or_insert_with(|| LowPass::new(fc, dt));
                        out[axis] = filter.update_with_dt(scratch.neighbour_means[i][axis], dt, fc);
                    }
                    out
                }
            };
            let u = scratch.feedback[i] + feed_forward;
            let (z, z_rate) = self.heights[i];
            let out = &mut self.outputs[i];
            out.command_u_m_s2 = u;
            out.desired_rpy_rad = desired_attitude(&u, self.gravity_m_s2);
            out.u_z_m_s2 = self.altitude.command(z, z_rate);
            self.last_round_s[i] = Some(t_s);
        }
        for (broadcast, out) in self.broadcast_commands.iter_mut().zip(&self.outputs) {
            *broadcast = out.command_u_m_s2;
        }
        self.scratch = scratch;
    }
}
