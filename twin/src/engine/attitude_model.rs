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
use quadtwin_model::altitude::thrust_with_tilt;
use quadtwin_model::attitude::{DesiredAttitudeFilter, DesiredDerivatives, attitude_loop_step};
use quadtwin_model::dynamics::{RotationState, step_rotation};
use quadtwin_model::mixer::Mixer;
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
    /// The plant's inertia × this (a payload), the attitude loop keeping the nominal one.
    pub inertia_factor: f64,
    /// Each rotor gives at most this, N (`None`: unlimited): the commanded thrust (eq. 9 at
    /// the model's tilt, u^Z = 0) and torque through the vehicle's mixer, clamped
    /// ([`quadtwin_model::mixer`]).
    pub max_rotor_thrust_n: Option<f64>,
}

impl PlantChange {
    /// The nominal plant.
    pub const NONE: Self = Self {
        torque_in_body_nm: Vector3::new(0.0, 0.0, 0.0),
        torque_factor: 1.0,
        inertia_factor: 1.0,
        max_rotor_thrust_n: None,
    };
}

/// How often a model run under a rotor limit asked the rotors for more than it.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SaturationCount {
    /// Substeps run under the limit.
    pub steps: u64,
    /// Of them, those where a rotor was clamped.
    pub saturated: u64,
    /// The largest rotor thrust asked for, N.
    pub peak_rotor_thrust_n: f64,
    /// The commanded thrust the clamp took away, integrated, N·s.
    pub thrust_deficit_n_s: f64,
    /// The time run under the limit, s.
    pub duration_s: f64,
}

impl SaturationCount {
    /// The count from `earlier` (a count of the same run) to this one; the peak is this one's.
    pub fn since(&self, earlier: &Self) -> Self {
        Self {
            steps: self.steps - earlier.steps,
            saturated: self.saturated - earlier.saturated,
            peak_rotor_thrust_n: self.peak_rotor_thrust_n,
            thrust_deficit_n_s: self.thrust_deficit_n_s - earlier.thrust_deficit_n_s,
            duration_s: self.duration_s - earlier.duration_s,
        }
    }

    /// The mean thrust the clamp took away, N (0 without any time run).
    pub fn mean_thrust_deficit_n(&self) -> f64 {
        if self.duration_s > 0.0 {
            self.thrust_deficit_n_s / self.duration_s
        } else {
            0.0
        }
    }

    /// The fraction of substeps saturated (0 without any).
    pub fn fraction(&self) -> f64 {
        if self.steps == 0 {
            0.0
        } else {
            self.saturated as f64 / self.steps as f64
        }
    }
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
    /// Saturation under [`PlantChange::max_rotor_thrust_n`] so far.
    saturation: SaturationCount,
}

/// The parameters of every drone's attitude model.
#[derive(Debug, Clone)]
pub struct AttitudeModelParams {
    /// Each drone's gains, vehicle and plant (the fleet's with its own values).
    drones: Vec<DroneModel>,
    inertia_inverse: Vec<Matrix3<f64>>,
    mixers: Vec<Mixer>,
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
            mixers: drones.iter().map(|d| Mixer::new(&d.vehicle)).collect(),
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
            saturation: SaturationCount::default(),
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
        // × 1 and / 1 are exact: the nominal plant's values bit for bit.
        let f = change.inertia_factor;
        let inertia = own.vehicle.inertia_kg_m2 * f;
        let inertia_inverse = params.inertia_inverse[self.drone] / f;
        for _ in 0..steps as u64 {
            let (torque_in_body_nm, trig) = attitude_loop_step(
                &own.attitude,
                &own.vehicle.inertia_kg_m2,
                &mut self.filter,
                &self.body.world_from_body,
                &self.body.rate_in_body_rad_s,
                &self.desired_rpy_rad,
                h,
            );
            let mut torque_command_in_body_nm =
                torque_in_body_nm * change.torque_factor + change.torque_in_body_nm;
            if let Some(max) = change.max_rotor_thrust_n {
                let thrust_n = thrust_with_tilt(
                    own.vehicle.mass_kg,
                    own.vehicle.gravity_m_s2,
                    self.u_z_m_s2,
                    trig.tilt_cos(),
                );
                let given =
                    params.mixers[self.drone].deliver(thrust_n, &torque_command_in_body_nm, max);
                torque_command_in_body_nm = given.torque_in_body_nm;
                let s = &mut self.saturation;
                s.steps += 1;
                s.saturated += u64::from(given.saturated);
                s.peak_rotor_thrust_n = s.peak_rotor_thrust_n.max(given.peak_rotor_thrust_n);
                s.thrust_deficit_n_s += (thrust_n - given.thrust_n) * h;
                s.duration_s += h;
            }
            self.body = step_rotation(
                &self.body,
                &inertia,
                &inertia_inverse,
                &own.plant,
                &torque_command_in_body_nm,
                h,
            );
        }
    }

    /// How often the rotors saturated since the model started (see [`SaturationCount`]).
    pub fn saturation(&self) -> SaturationCount {
        self.saturation
    }

    /// The predicted attitude.
    pub fn attitude(&self) -> UnitQuaternion<f64> {
        self.body.world_from_body
    }
}
