//! The twin's model of one drone's attitude: the attitude loop (eqs. 7–8) with the nominal
//! gains and inertia, driving the rigid body, fed with the set-points the twin's outer loops
//! compute from the measurements.
//!
//! Anchoring: the model is initialized from the measured attitude (at the first measurement
//! and after a tracking gap) and then driven only by the commanded Θ^d. The closed attitude
//! loop is exponentially stable (ω_n = √k1Θ/ε, 20 rad/s by default), so the prediction forgets
//! its initial state within a few tenths of a second and cannot drift; it is never pulled
//! towards the measurement, since any such correction would absorb exactly the persistent
//! deviations the twin is there to flag.

use nalgebra::{Matrix3, UnitQuaternion, Vector3};
use quadtwin_model::attitude::{DesiredAttitudeFilter, DesiredDerivatives, attitude_loop_step};
use quadtwin_model::dynamics::{RotationState, step_rotation};
use quadtwin_model::per_drone::DroneModel;
use quadtwin_model::scenario::Scenario;

/// How a drone's plant may differ from the model: a fault hypothesis of the diagnosis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantChange {
    /// A constant extra body torque (e.g. a rotor's lost lift at its arm), N·m.
    pub torque_in_body_nm: Vector3<f64>,
    /// The fraction of the commanded torque the rotors produce (1: nominal; below 1: the
    /// attitude loop's gain degraded, or the inertia grew by its inverse).
    pub torque_factor: f64,
}

impl PlantChange {
    /// The nominal plant.
    pub const NONE: Self = Self {
        torque_in_body_nm: Vector3::new(0.0, 0.0, 0.0),
        torque_factor: 1.0,
    };
}

/// One drone's attitude model.
#[derive(Debug, Clone)]
pub struct AttitudeModel {
    /// Which drone (its gains, inertia and motor lag in [`AttitudeModelParams`]).
    drone: usize,
    /// Only the rotation is integrated: neither translation nor thrust feeds back into it, and
    /// the twin reads only the attitude.
    body: RotationState,
    filter: DesiredAttitudeFilter,
    desired_rpy_rad: Vector3<f64>,
    u_z_m_s2: f64,
}

/// The parameters of every drone's attitude model.
#[derive(Debug, Clone)]
pub struct AttitudeModelParams {
    /// Each drone's gains, vehicle and plant (the fleet's with its own values).
    drones: Vec<DroneModel>,
    inertia_inverse: Vec<Matrix3<f64>>,
    derivatives: DesiredDerivatives,
    max_substep_s: f64,
}

impl AttitudeModelParams {
    /// Drone `i`'s gains, vehicle and plant (resolved once, not per frame).
    pub fn drone(&self, i: usize) -> &DroneModel {
        &self.drones[i]
    }

    /// From the formation config and the substep rate.
    pub fn new(scenario: &Scenario, model_rate_hz: f64) -> Self {
        let drones: Vec<DroneModel> = (0..scenario.drones.len())
            .map(|i| scenario.drone_model(i))
            .collect();
        Self {
            inertia_inverse: drones.iter().map(|d| d.vehicle.inertia_inverse()).collect(),
            drones,
            derivatives: scenario.desired_derivatives,
            max_substep_s: 1.0 / model_rate_hz,
        }
    }
}

impl AttitudeModel {
    /// Drone `drone`'s model at rest in `world_from_body`, hovering.
    pub fn new(
        params: &AttitudeModelParams,
        drone: usize,
        world_from_body: UnitQuaternion<f64>,
    ) -> Self {
        Self {
            drone,
            body: RotationState::at_rest(world_from_body),
            filter: DesiredAttitudeFilter::new(params.derivatives),
            desired_rpy_rad: Vector3::zeros(),
            u_z_m_s2: 0.0,
        }
    }

    /// Restarts from a measured attitude, at rest, keeping the current set-point.
    pub fn reset(&mut self, params: &AttitudeModelParams, world_from_body: UnitQuaternion<f64>) {
        let (desired, u_z) = (self.desired_rpy_rad, self.u_z_m_s2);
        *self = Self::new(params, self.drone, world_from_body);
        self.desired_rpy_rad = desired;
        self.u_z_m_s2 = u_z;
    }

    /// New set-points from the outer loops, applied from now on.
    pub fn command(&mut self, desired_rpy_rad: Vector3<f64>, u_z_m_s2: f64) {
        self.desired_rpy_rad = desired_rpy_rad;
        self.u_z_m_s2 = u_z_m_s2;
    }

    /// Advances the model by `dt_s` in substeps no longer than the model rate's period.
    pub fn advance(&mut self, params: &AttitudeModelParams, dt_s: f64) {
        self.advance_with(params, dt_s, &PlantChange::NONE);
    }

    /// [`Self::advance`] with the plant changed as `change` says (a fault hypothesis of the
    /// diagnosis).
    pub fn advance_with(&mut self, params: &AttitudeModelParams, dt_s: f64, change: &PlantChange) {
        if dt_s <= 0.0 {
            return;
        }
        let steps = (dt_s / params.max_substep_s).ceil().max(1.0);
        let h = dt_s / steps;
        let own = &params.drones[self.drone];
        let inertia_inverse = &params.inertia_inverse[self.drone];
        for _ in 0..steps as u64 {
            let (torque_in_body_nm, _) = attitude_loop_step(
                &own.attitude,
                &own.vehicle.inertia_kg_m2,
                &mut self.filter,
                &self.body.world_from_body,
                &self.body.rate_in_body_rad_s,
                &self.desired_rpy_rad,
                h,
            );
            let torque_command_in_body_nm =
                torque_in_body_nm * change.torque_factor + change.torque_in_body_nm;
            self.body = step_rotation(
                &self.body,
                &own.vehicle.inertia_kg_m2,
                inertia_inverse,
                &own.plant,
                &torque_command_in_body_nm,
                h,
            );
        }
    }

    /// The predicted attitude.
    pub fn attitude(&self) -> UnitQuaternion<f64> {
        self.body.world_from_body
    }
}
