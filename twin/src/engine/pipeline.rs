//! The twin's chain of models for a whole formation: the drones' outer loops (eqs. 5, 15/23,
//! 10, 12) run on the measurements, their set-points delayed by the latency to the drones, and
//! one attitude model per drone (eqs. 7–8) driven by those set-points.
//!
//! The engine runs one chain for its predictions; the judging rule runs a second one from a
//! perturbed state while a drone's prediction may still depend on its initial state.

use std::collections::VecDeque;

use nalgebra::{UnitQuaternion, Vector3};
use quadtwin_model::ModelError;
use quadtwin_model::attitude::euler_zyx;
use quadtwin_model::formation::ReferenceSample;
use quadtwin_model::outer_loops::{OuterLoops, OuterOutput};
use quadtwin_model::scenario::Scenario;

use super::attitude_model::{AttitudeModel, AttitudeModelParams};

/// A drone's attitude set-point Θ^d (rad) and altitude command u^Z (m/s²).
type Setpoint = (Vector3<f64>, f64);

/// Outer loops, set-points in flight and attitude models of every drone.
#[derive(Debug, Clone)]
pub struct Pipeline {
    outer: OuterLoops,
    models: Vec<Option<AttitudeModel>>,
    /// Set-points on their way to the drones: (time they act, per drone (Θ^d, u^Z)).
    pending: VecDeque<(f64, Vec<Setpoint>)>,
    model_time_s: Option<f64>,
    /// Emptied set-point lists for `pending`, so that a frame allocates nothing once warm.
    spare_commands: Vec<Vec<Setpoint>>,
}

impl Pipeline {
    /// The chain of `scenario`'s drones before any measurement.
    pub fn new(scenario: &Scenario) -> Result<Self, ModelError> {
        Ok(Self {
            outer: OuterLoops::new(scenario)?,
            models: vec![None; scenario.drones.len()],
            pending: VecDeque::new(),
            model_time_s: None,
            spare_commands: Vec::new(),
        })
    }

    /// The outer loops.
    pub fn outer(&self) -> &OuterLoops {
        &self.outer
    }

    /// The outer loops, to feed measurements or restart an estimate.
    pub fn outer_mut(&mut self) -> &mut OuterLoops {
        &mut self.outer
    }

    /// Drone `i`'s outer-loop outputs after the last round.
    pub fn output(&self, i: usize) -> &OuterOutput {
        self.outer.output(i)
    }

    /// Whether drone `i`'s attitude model exists (it starts at its first measurement).
    pub fn has_model(&self, i: usize) -> bool {
        self.models[i].is_some()
    }

    /// Starts (or restarts) drone `i`'s attitude model at rest in `world_from_body`, keeping
    /// the set-point in force.
    pub fn start_model(
        &mut self,
        i: usize,
        params: &AttitudeModelParams,
        world_from_body: UnitQuaternion<f64>,
    ) {
        match self.models[i].as_mut() {
            Some(m) => m.reset(params, world_from_body),
            None => self.models[i] = Some(AttitudeModel::new(params, world_from_body)),
        }
    }

    /// Drone `i`'s predicted (roll, pitch, yaw), rad, once its model has started.
    pub fn predicted_rpy_rad(&self, i: usize) -> Option<Vector3<f64>> {
        self.models[i].as_ref().map(|m| euler_zyx(&m.attitude()))
    }

    /// Runs the outer loops on the broadcast at `act_s` (when the drones act on it) and queues
    /// the set-points for the attitude models.
    pub fn round(&mut self, act_s: f64, reference: &ReferenceSample) {
        self.outer.round_as_broadcast(act_s, reference);
        let mut commands = self.spare_commands.pop().unwrap_or_default();
        commands.clear();
        let outer = &self.outer;
        commands.extend((0..outer.len()).map(|i| {
            let o = outer.output(i);
            (o.desired_rpy_rad, o.u_z_m_s2)
        }));
        self.pending.push_back((act_s, commands));
    }

    /// Advances the attitude models to `t`, applying set-points when they reach the drones.
    pub fn advance_to(&mut self, params: &AttitudeModelParams, t: f64) {
        let mut now = self.model_time_s.unwrap_or(t);
        while let Some((apply_s, _)) = self.pending.front() {
            if *apply_s > t {
                break;
            }
            let apply_s = apply_s.max(now);
            self.step_models(params, apply_s - now);
            now = apply_s;
            if let Some((_, commands)) = self.pending.pop_front() {
                for (m, &(desired, u_z)) in self.models.iter_mut().zip(&commands) {
                    if let Some(m) = m.as_mut() {
                        m.command(desired, u_z);
                    }
                }
                self.spare_commands.push(commands);
            }
        }
        self.step_models(params, t - now);
        self.model_time_s = Some(t);
    }

    fn step_models(&mut self, params: &AttitudeModelParams, dt_s: f64) {
        for m in self.models.iter_mut().flatten() {
            m.advance(params, dt_s);
        }
    }
}
