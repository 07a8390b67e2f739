//! The external-force estimate of one drone, the disturbance residual: the measured velocity
//! change against the one the model's thrust (eq. 9, F_T = m(g + u^Z)/(cos θ cos φ), with
//! motor lag, at the measured attitude, with drag) gives, over a sliding window; the part
//! across body z is an external push.

use std::collections::VecDeque;

use nalgebra::Vector3;
use quadtwin_model::estimator::VelocityEstimator;
use quadtwin_model::per_drone::DroneModel;
use quadtwin_model::scenario::Scenario;

use super::detect::{self, ThresholdDetector};
use super::{MeasuredPose, TwinParams};

/// Estimates the external force on one drone: measured velocity change against the velocity
/// change the model's thrust gives at the measured attitude, over a sliding window.
#[derive(Debug, Clone)]
pub(super) struct DisturbanceEstimator {
    velocity: VelocityEstimator,
    thrust_n: Option<f64>,
    filtered_acceleration: Option<Vector3<f64>>,
    integral: Vector3<f64>,
    last_t: Option<f64>,
    history: VecDeque<(f64, Vector3<f64>, Vector3<f64>)>,
    pub(super) detector: ThresholdDetector,
    pub(super) peak_force_n: Vector3<f64>,
    pub(super) force_n: Vector3<f64>,
    /// The estimate's part along body z, N (a thrust error, not flagged).
    pub(super) along_body_z_n: f64,
}

impl DisturbanceEstimator {
    /// An estimator before any sample, with the detector of `params`.
    pub(super) fn new(velocity_cutoff_hz: f64, params: &TwinParams) -> Self {
        Self {
            velocity: VelocityEstimator::new(velocity_cutoff_hz),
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
            along_body_z_n: 0.0,
        }
    }
}

/// What one frame gives a drone's disturbance estimate.
#[derive(Debug, Clone, Copy)]
pub(super) struct DisturbanceSample<'a> {
    /// Flight time of the frame, s.
    pub(super) t_s: f64,
    /// The drone's measured pose.
    pub(super) pose: &'a MeasuredPose,
    /// Its measured (roll, pitch, yaw), rad.
    pub(super) measured_rpy_rad: &'a Vector3<f64>,
    /// The altitude command u^Z in force (eq. 10), m/s².
    pub(super) u_z_m_s2: f64,
    /// Whether the drone is judged (else the detector is reset).
    pub(super) judged: bool,
}

/// The formation's vehicle and plant, and the twin's detector settings.
#[derive(Debug, Clone, Copy)]
pub(super) struct DisturbanceModel<'a> {
    /// The formation config (g, velocity estimator).
    pub(super) scenario: &'a Scenario,
    /// The drone's own vehicle and plant (mass, motor lag, drag).
    pub(super) own: &'a DroneModel,
    /// The twin's settings (window, threshold).
    pub(super) params: &'a TwinParams,
}

/// One step of the disturbance residual (eq. 9 against the measured velocity change); returns
/// a finished disturbance event.
pub(super) fn disturbance_update(
    est: &mut DisturbanceEstimator,
    model: &DisturbanceModel<'_>,
    sample: &DisturbanceSample<'_>,
) -> Option<detect::Span> {
    let DisturbanceModel {
        scenario,
        own,
        params,
    } = *model;
    let DisturbanceSample {
        t_s: t,
        pose,
        measured_rpy_rad,
        u_z_m_s2,
        judged: judge,
    } = *sample;
    let vehicle = &scenario.vehicle;
    let mass_kg = own.vehicle.mass_kg;
    let v = est.velocity.update(t, pose.position_in_world_m.coords);
    let dt = est.last_t.map_or(0.0, |t0| t - t0);
    est.last_t = Some(t);
    let rpy = measured_rpy_rad;
    let command_n =
        quadtwin_model::altitude::thrust(mass_kg, vehicle.gravity_m_s2, u_z_m_s2, rpy.x, rpy.y);
    let tau = own.plant.motor_time_constant_s;
    let thrust = est.thrust_n.get_or_insert(command_n);
    if tau > 0.0 {
        *thrust += (1.0 - (-dt / tau).exp()) * (command_n - *thrust);
    } else {
        *thrust = command_n;
    }
    let body_z = pose.world_from_body * Vector3::z();
    let a_model = body_z * (*thrust * own.plant.thrust_scale / mass_kg)
        - Vector3::new(0.0, 0.0, vehicle.gravity_m_s2)
        - v * (own.plant.linear_drag_n_s_m / mass_kg);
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
    let along_body_z_n = force.dot(&body_z);
    let lateral = force - body_z * along_body_z_n;
    est.force_n = lateral;
    est.along_body_z_n = along_body_z_n;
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
