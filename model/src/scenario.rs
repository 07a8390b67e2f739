//! Scenario files (TOML): the formation, the drones' onboard controllers, the vehicle, the
//! reference, the mocap system and the injected faults.
//!
//! [`ScenarioConfig`] mirrors the file, with names; [`Scenario`] is the validated, index-based
//! form the simulator runs. Every check names the key and the value it rejects.

use std::collections::BTreeMap;

use nalgebra::{Matrix3, Vector2, Vector3};
use serde::{Deserialize, Serialize};

use crate::altitude::AltitudeController;
use crate::attitude::{AttitudeGains, DesiredDerivatives};
use crate::config_bounds as bounds;
use crate::control::AxisController;
use crate::dynamics::{PlantEffects, VehicleParams};
use crate::error::{Bounds, ModelError, non_negative, positive};
use crate::faults::{Fault, FaultKind};
use crate::feedforward::FeedForward;
use crate::graph::FormationGraph;
use crate::mocap::{Glitch, MocapSettings, TrackingLoss};
use crate::per_drone::{DroneOverrides, DroneOverridesConfig};
use crate::reference::Reference;

/// A scenario file as written.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScenarioConfig {
    /// Short name, used in reports.
    pub name: String,
    /// One line on what the scenario shows.
    #[serde(default)]
    pub description: String,
    /// The drones, in order.
    pub drones: Vec<DroneConfig>,
    /// Topology and leaders.
    pub formation: FormationConfig,
    /// The formation controller every drone runs.
    pub controller: ControllerConfig,
    /// Attitude loop, eqs. (7)–(8).
    #[serde(default)]
    pub attitude: AttitudeConfig,
    /// Altitude loop, eqs. (9)–(10).
    #[serde(default)]
    pub altitude: AltitudeConfig,
    /// Vehicle and plant parameters.
    #[serde(default)]
    pub vehicle: VehicleConfig,
    /// Reference formation trajectory.
    pub reference: ReferenceConfig,
    /// The drones' velocity estimator.
    #[serde(default)]
    pub estimator: EstimatorConfig,
    /// Simulation length, step and seed.
    #[serde(default)]
    pub sim: SimConfig,
    /// Emulated motion capture.
    #[serde(default)]
    pub mocap: MocapConfig,
    /// Injected faults.
    #[serde(default)]
    pub faults: Vec<FaultConfig>,
    /// Drones' own attitude-loop and vehicle values, by name (`[drone.<name>.attitude]`,
    /// `[drone.<name>.vehicle]`).
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub drone: BTreeMap<String, DroneOverridesConfig>,
    /// How the twin reads the recording and when it flags deviations (ignored by the
    /// simulator).
    #[serde(default)]
    pub twin: TwinSection,
}

/// The `[twin]` section: how the twin reads the recording and its detector thresholds.
/// Validated by the twin (`quadtwin replay`); the simulator ignores it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TwinSection {
    /// `header-stamp` (capture time, default) or `log-time`.
    pub time_source: String,
    /// `z` (default) or `y` for Motive's Y-up stream.
    pub up_axis: String,
    /// Delay from mocap capture to the drones acting on it, s.
    pub latency_s: f64,
    /// Substep rate of the twin's attitude model, Hz.
    pub model_rate_hz: f64,
    /// Pitch/roll deviation threshold, degrees.
    pub threshold_deg: f64,
    /// A deviation ends when |residual| falls under this fraction of the threshold (hysteresis).
    pub release_fraction: f64,
    /// How long |residual| must stay over the threshold to raise a deviation, s.
    pub persistence_s: f64,
    /// After the start and after an input gap, residuals are not judged for at least this long
    /// (the judging rule decides when they are judged again: the twin's convergence), s.
    pub warmup_s: f64,
    /// The judging rule's two twins agree when they differ by less than this fraction of the
    /// threshold… (Left out of the written TOML at its default, like the two keys below, so
    /// that the scenario a recording carries reads as before these keys existed.)
    #[serde(skip_serializing_if = "is_default_agree_fraction")]
    pub judge_agree_fraction: f64,
    /// …for this long, s.
    #[serde(skip_serializing_if = "is_default_agree_s")]
    pub judge_agree_s: f64,
    /// An input (a drone's pose) missing this long makes the drones it reaches not judged, s;
    /// absent: the velocity estimator's plus the attitude loop's time constant.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub stale_input_s: Option<f64>,
    /// An implied speed above this between accepted samples is a mocap glitch, m/s.
    pub glitch_speed_m_s: f64,
    /// ...and only if the jump is larger than this, m.
    pub glitch_min_jump_m: f64,
    /// A gap of at least this many missing frames is a dropout event.
    pub dropout_min_frames: u32,
    /// A gap of at least this long is a tracking loss, s.
    pub tracking_loss_s: f64,
    /// Lateral external force that raises a disturbance event, N.
    pub disturbance_threshold_n: f64,
    /// How long the force must stay over the threshold, s.
    pub disturbance_persistence_s: f64,
    /// Window over which measured and modelled velocity changes are compared, s.
    pub disturbance_window_s: f64,
    /// Onboard attitude channels by topic, besides the `/<drone>/onboard/attitude` and
    /// `/<drone>/onboard/attitude_setpoint` convention: `"/cf1/est" = { drone = "uav1", kind =
    /// "estimate" }` (`kind` = `estimate` or `setpoint`).
    #[serde(skip_serializing_if = "BTreeMap::is_empty")]
    pub onboard: BTreeMap<String, OnboardTopicConfig>,
}

/// One entry of `[twin.onboard]`: which drone's onboard signal a topic carries.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OnboardTopicConfig {
    /// The drone, as named in `[[drones]]`.
    pub drone: String,
    /// `estimate` (the firmware's attitude estimate) or `setpoint` (the attitude it commands).
    pub kind: String,
}

/// Default `twin.judge_agree_fraction`.
const DEFAULT_JUDGE_AGREE_FRACTION: f64 = 0.2;
/// Default `twin.judge_agree_s`, s.
const DEFAULT_JUDGE_AGREE_S: f64 = 0.1;

#[allow(clippy::trivially_copy_pass_by_ref)] // serde's skip_serializing_if passes a reference
fn is_default_agree_fraction(v: &f64) -> bool {
    v.to_bits() == DEFAULT_JUDGE_AGREE_FRACTION.to_bits()
}

#[allow(clippy::trivially_copy_pass_by_ref)]
fn is_default_agree_s(v: &f64) -> bool {
    v.to_bits() == DEFAULT_JUDGE_AGREE_S.to_bits()
}

impl Default for TwinSection {
    fn default() -> Self {
        Self {
            time_source: "header-stamp".into(),
            up_axis: "z".into(),
            latency_s: 0.005,
            model_rate_hz: 1000.0,
            threshold_deg: 1.5,
            release_fraction: 0.6,
            persistence_s: 0.2,
            warmup_s: 0.0,
            judge_agree_fraction: DEFAULT_JUDGE_AGREE_FRACTION,
            judge_agree_s: DEFAULT_JUDGE_AGREE_S,
            stale_input_s: None,
            glitch_speed_m_s: 10.0,
            glitch_min_jump_m: 0.05,
            dropout_min_frames: 1,
            tracking_loss_s: 0.1,
            disturbance_threshold_n: 0.12,
            disturbance_persistence_s: 0.3,
            disturbance_window_s: 0.25,
            onboard: BTreeMap::new(),
        }
    }
}

/// One drone.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DroneConfig {
    /// Name; also the rigid-body name and the MCAP topic prefix (`/<name>/pose`).
    pub name: String,
    /// Offset d_i0 from the reference, m (x, y).
    pub offset_m: [f64; 2],
    /// Start position, m; default: its slot r(0) + d_i0 at the target altitude.
    #[serde(default)]
    pub initial_position_m: Option<[f64; 3]>,
    /// For the twin: the topic, body or frame name of this drone in recordings
    /// (default: discovered, e.g. `/<name>/pose`).
    #[serde(default)]
    pub source: Option<String>,
}

/// Topology and leaders.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FormationConfig {
    /// Names of the leaders (the drones that know r(t)).
    pub leaders: Vec<String>,
    /// Undirected edges as pairs of names.
    pub edges: Vec<[String; 2]>,
}

/// The formation controller: a Table I preset, or a variant with gains.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct ControllerConfig {
    /// A row of Table I, `table1-1` … `table1-6`; excludes `variant` and gains.
    pub preset: Option<String>,
    /// `bounded-pd`, `cnf`, `nested` or `added`.
    pub variant: Option<String>,
    /// Bound M, m/s².
    pub m: Option<f64>,
    /// Position gain k1.
    pub k1: Option<f64>,
    /// Rate gain k2.
    pub k2: Option<f64>,
    /// CNF η1.
    pub eta1: Option<f64>,
    /// CNF η2.
    pub eta2: Option<f64>,
    /// Nested: inner weight.
    pub inner_gain: Option<f64>,
    /// Nested and added: rate weight.
    pub rate_gain: Option<f64>,
    /// Source of Ẍ^d.
    #[serde(default)]
    pub feed_forward: FeedForwardConfig,
}

/// Source of the feed-forward Ẍ^d.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FeedForwardConfig {
    /// `zero`, `neighbour-commands` or `joint`.
    pub source: String,
    /// Low-pass cut-off for `neighbour-commands`, Hz; absent = unfiltered.
    pub lowpass_cutoff_hz: Option<f64>,
}

impl Default for FeedForwardConfig {
    fn default() -> Self {
        Self {
            source: "zero".into(),
            lowpass_cutoff_hz: None,
        }
    }
}

/// Attitude-loop gains; defaults for an AR.Drone 2-class vehicle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AttitudeConfig {
    /// Diagonal of k1Θ (roll, pitch, yaw).
    pub k1: [f64; 3],
    /// Diagonal of k2Θ (roll, pitch, yaw).
    pub k2: [f64; 3],
    /// ε ∈ (0, 1].
    pub epsilon: f64,
    /// How Θ̇^d, Θ̈^d are formed: `zero` or `filtered`.
    pub derivatives: String,
    /// Natural frequency of the derivative filter, Hz (for `filtered`).
    pub derivative_cutoff_hz: Option<f64>,
}

impl Default for AttitudeConfig {
    fn default() -> Self {
        // ωn = √k1/ε = 20 rad/s, ζ = k2/(2√k1) = 0.7 for roll and pitch; a slower yaw.
        Self {
            k1: [4.0, 4.0, 1.0],
            k2: [2.8, 2.8, 1.4],
            epsilon: 0.1,
            derivatives: "filtered".into(),
            derivative_cutoff_hz: Some(8.0),
        }
    }
}

/// Altitude-loop gains and set-point.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AltitudeConfig {
    /// k1Z, 1/s².
    pub k1: f64,
    /// k2Z, 1/s.
    pub k2: f64,
    /// Saturation b of σ_b, m/s².
    pub bound_m_s2: f64,
    /// Z^d, m.
    pub target_m: f64,
}

impl Default for AltitudeConfig {
    fn default() -> Self {
        Self {
            k1: 4.0,
            k2: 3.0,
            bound_m_s2: 1.0,
            target_m: 1.0,
        }
    }
}

/// Vehicle and plant; defaults for an AR.Drone 2 with indoor hull.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VehicleConfig {
    /// Mass, kg.
    pub mass_kg: f64,
    /// Diagonal of the body inertia, kg·m².
    pub inertia_kg_m2: [f64; 3],
    /// Gravity, m/s².
    pub gravity_m_s2: f64,
    /// Rotor arm, m.
    pub arm_length_m: f64,
    /// Rotor drag: yaw torque per newton of thrust, m.
    pub yaw_torque_per_thrust_m: f64,
    /// First-order motor lag, s.
    pub motor_time_constant_s: f64,
    /// Linear drag, N·s/m.
    pub linear_drag_n_s_m: f64,
}

impl Default for VehicleConfig {
    fn default() -> Self {
        Self {
            mass_kg: 0.42,
            inertia_kg_m2: [2.2e-3, 2.9e-3, 4.8e-3],
            gravity_m_s2: 10.0,
            arm_length_m: 0.13,
            yaw_torque_per_thrust_m: 0.016,
            motor_time_constant_s: 0.02,
            linear_drag_n_s_m: 0.05,
        }
    }
}

/// The reference formation trajectory (resolved by [`crate::reference_config`]).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReferenceConfig {
    /// `fixed`, `circle`, `lemniscate`, `waypoints`, `table`, `polynomial`, `segments`, or
    /// (the twin only) `channel`.
    pub kind: String,
    /// `fixed`: the point, m.
    pub point_m: Option<[f64; 2]>,
    /// `circle`, `lemniscate`: centre, m.
    pub centre_m: Option<[f64; 2]>,
    /// `circle`: radius, m.
    pub radius_m: Option<f64>,
    /// `circle`: cruise speed, m/s.
    pub speed_m_s: Option<f64>,
    /// `circle`, `lemniscate`: speed ramp duration, s.
    pub ramp_s: Option<f64>,
    /// `circle`, `lemniscate`: motion start, s.
    pub start_s: Option<f64>,
    /// `circle`: starting angle, degrees.
    pub phase_deg: Option<f64>,
    /// `waypoints`: points, m.
    pub points_m: Option<Vec<[f64; 2]>>,
    /// `waypoints`: times, s.
    pub times_s: Option<Vec<f64>>,
    /// `channel` (the twin only): the recorded reference topic, e.g. `/formation/reference`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub topic: Option<String>,
    /// `channel`: the window of the causal fit of r, ṙ, r̈ to the samples, s (default 0.05).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub window_s: Option<f64>,
    /// `circle`, `lemniscate`: `"cubic"` or `"quintic"` (default) smooth step of the ramps.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub speed_profile: Option<String>,
    /// `circle`, `lemniscate`: when the ramp-down starts, s (then held at rest).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stop_s: Option<f64>,
    /// `circle`, `lemniscate`: duration of the ramp-down, s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ramp_down_s: Option<f64>,
    /// `lemniscate`: half its extent along x, m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub half_length_m: Option<f64>,
    /// `lemniscate`: half its extent along y, m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub half_width_m: Option<f64>,
    /// `lemniscate`: time of one loop at cruise, s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub period_s: Option<f64>,
    /// `table`, `polynomial`: the trajectory file, relative to the config file.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub file: Option<String>,
    /// `table`, `polynomial`: added to the file's positions, m (default [0, 0]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub origin_m: Option<[f64; 2]>,
    /// `table` of positions only: the samples' noise σ per axis, m; given, the table is fitted
    /// by the cubic smoothing spline for that noise instead of interpolated
    /// (`reference::smoothing`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub noise_m: Option<f64>,
    /// `segments`: the trajectories one after the other.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub segments: Option<Vec<ReferenceConfig>>,
    /// A segment's duration, s (every segment but the last).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub duration_s: Option<f64>,
    /// When the reference's time 0 is: `"first-frame"` (default), `{ offset_s = … }`, `"auto"`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub start: Option<crate::reference_config::StartConfig>,
    /// The contents of `file`, filled by the caller that reads it (the model reads no files).
    #[serde(skip)]
    pub loaded: Option<crate::reference_config::TrajectoryData>,
}

/// Velocity estimator of the drones (and of the twin).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EstimatorConfig {
    /// Low-pass cut-off of the differentiated mocap positions, Hz.
    pub velocity_cutoff_hz: f64,
}

impl Default for EstimatorConfig {
    fn default() -> Self {
        Self {
            velocity_cutoff_hz: 15.0,
        }
    }
}

/// Simulation settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimConfig {
    /// Flight length, s.
    pub duration_s: f64,
    /// Physics and attitude-loop rate, Hz (≥ 500).
    pub physics_rate_hz: f64,
    /// Seed of the mocap noise and dropouts.
    pub seed: u64,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            duration_s: 30.0,
            physics_rate_hz: 1000.0,
            seed: 1,
        }
    }
}

/// Mocap emulation settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MocapConfig {
    /// Frame rate, Hz.
    pub rate_hz: f64,
    /// Position noise σ per axis, m.
    pub position_noise_m: f64,
    /// Orientation noise σ per axis, degrees.
    pub orientation_noise_deg: f64,
    /// Capture-to-delivery latency, s.
    pub latency_s: f64,
    /// Probability of a missing sample.
    pub dropout_probability: f64,
    /// Single-frame glitches.
    #[serde(default)]
    pub glitches: Vec<GlitchConfig>,
    /// Tracking losses.
    #[serde(default)]
    pub tracking_loss: Vec<TrackingLossConfig>,
}

impl Default for MocapConfig {
    fn default() -> Self {
        Self {
            rate_hz: 240.0,
            position_noise_m: 0.0003,
            orientation_noise_deg: 0.05,
            latency_s: 0.005,
            dropout_probability: 0.0,
            glitches: Vec::new(),
            tracking_loss: Vec::new(),
        }
    }
}

/// A single-frame glitch.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GlitchConfig {
    /// Drone name.
    pub drone: String,
    /// Time, s.
    pub time_s: f64,
    /// Jump of the reported position, m.
    pub offset_m: [f64; 3],
}

/// A tracking loss.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrackingLossConfig {
    /// Drone name.
    pub drone: String,
    /// Start, s.
    pub start_s: f64,
    /// End, s.
    pub end_s: f64,
}

/// An injected fault; the fields used depend on `kind`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FaultConfig {
    /// Drone name.
    pub drone: String,
    /// `motor-thrust-loss`, `attitude-gain-degradation`, `wind-gust`,
    /// `neighbour-link-delay` or `neighbour-link-loss`.
    pub kind: String,
    /// Onset, s.
    pub start_s: f64,
    /// End, s.
    pub end_s: f64,
    /// `motor-thrust-loss`: rotor 1–4.
    pub motor: Option<u8>,
    /// `motor-thrust-loss`: fraction lost.
    pub loss_fraction: Option<f64>,
    /// `attitude-gain-degradation`: gain factor.
    pub factor: Option<f64>,
    /// `wind-gust`: peak force, N.
    pub peak_force_n: Option<[f64; 3]>,
    /// Link faults: the neighbour's name.
    pub neighbour: Option<String>,
    /// `neighbour-link-delay`: delay, s.
    pub delay_s: Option<f64>,
}

/// One drone of a validated scenario.
#[derive(Debug, Clone, PartialEq)]
pub struct DroneSpec {
    /// Name.
    pub name: String,
    /// d_i0, m.
    pub offset_m: Vector2<f64>,
    /// Start position, m.
    pub initial_position_m: Vector3<f64>,
    /// Its own attitude-loop and vehicle values ([`Scenario::drone_model`]).
    pub overrides: DroneOverrides,
}

/// A validated scenario, index-based, ready to simulate.
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    /// Name.
    pub name: String,
    /// Drones, in order.
    pub drones: Vec<DroneSpec>,
    /// Formation graph (G positive-definite).
    pub graph: FormationGraph,
    /// Per-axis formation controller.
    pub controller: AxisController,
    /// Source of Ẍ^d.
    pub feed_forward: FeedForward,
    /// Attitude gains.
    pub attitude: AttitudeGains,
    /// Source of Θ̇^d, Θ̈^d.
    pub desired_derivatives: DesiredDerivatives,
    /// Altitude controller.
    pub altitude: AltitudeController,
    /// Vehicle.
    pub vehicle: VehicleParams,
    /// Plant effects.
    pub plant: PlantEffects,
    /// r(t).
    pub reference: Reference,
    /// Velocity estimator cut-off, Hz.
    pub velocity_cutoff_hz: f64,
    /// Flight length, s.
    pub duration_s: f64,
    /// Physics rate, Hz.
    pub physics_rate_hz: f64,
    /// Seed.
    pub seed: u64,
    /// Mocap emulation.
    pub mocap: MocapSettings,
    /// Injected faults.
    pub faults: Vec<Fault>,
}

impl ScenarioConfig {
    /// Parses a scenario file; unknown keys and wrong types are errors with their location.
    pub fn from_toml(text: &str) -> Result<Self, ModelError> {
        toml::from_str(text).map_err(|e| ModelError::Parse(e.to_string()))
    }

    /// Reads a scenario from an already parsed TOML table (e.g. after merging a base file).
    pub fn from_table(table: toml::Table) -> Result<Self, ModelError> {
        table
            .try_into()
            .map_err(|e: toml::de::Error| ModelError::Parse(e.to_string()))
    }

    /// Parses and validates in one go.
    pub fn parse_scenario(text: &str) -> Result<Scenario, ModelError> {
        Self::from_toml(text)?.validate()
    }

    /// Checks every value and resolves names to indices.
    pub fn validate(&self) -> Result<Scenario, ModelError> {
        let names = self.drone_names()?;
        let index = |key: &str, name: &str| -> Result<usize, ModelError> {
            names
                .iter()
                .position(|n| n == name)
                .ok_or_else(|| ModelError::UnknownDrone {
                    key: key.to_owned(),
                    name: name.to_owned(),
                    declared: names.join(", "),
                })
        };

        let mut edges = Vec::new();
        for (k, [a, b]) in self.formation.edges.iter().enumerate() {
            let key = format!("formation.edges[{k}]");
            edges.push((index(&key, a)?, index(&key, b)?));
        }
        let mut leaders = Vec::new();
        for (k, l) in self.formation.leaders.iter().enumerate() {
            leaders.push(index(&format!("formation.leaders[{k}]"), l)?);
        }
        let graph =
            FormationGraph::new(names.len(), &edges, &leaders).map_err(|e| rename(e, &names))?;
        graph.check_invertible().map_err(|e| rename(e, &names))?;

        let controller = self.controller.resolve()?;
        let feed_forward = self.controller.feed_forward.resolve()?;
        let (attitude, desired_derivatives) = self.attitude.resolve()?;
        let vehicle_cfg = &self.vehicle;
        let vehicle = vehicle_cfg.resolve()?;
        let plant = PlantEffects {
            motor_time_constant_s: bounds::MOTOR_TIME_CONSTANT_S.check(
                "vehicle.motor_time_constant_s",
                vehicle_cfg.motor_time_constant_s,
            )?,
            linear_drag_n_s_m: bounds::LINEAR_DRAG_N_S_M
                .check("vehicle.linear_drag_n_s_m", vehicle_cfg.linear_drag_n_s_m)?,
        };
        let altitude = AltitudeController {
            k1: bounds::LOOP_GAIN.check("altitude.k1", self.altitude.k1)?,
            k2: bounds::LOOP_GAIN.check("altitude.k2", self.altitude.k2)?,
            bound_m_s2: bounds::ALTITUDE_BOUND_M_S2
                .check("altitude.bound_m_s2", self.altitude.bound_m_s2)?,
            target_m: bounds::POSITION_M.check("altitude.target_m", self.altitude.target_m)?,
        };
        let reference = self.reference.resolve()?;
        let r0 = reference.sample(0.0).position_m;

        let mut drones = Vec::new();
        for (k, d) in self.drones.iter().enumerate() {
            let offset = vec2(&format!("drones[{k}].offset_m"), d.offset_m)?;
            let initial = match d.initial_position_m {
                Some(p) => vec3(
                    &format!("drones[{k}].initial_position_m"),
                    p,
                    bounds::POSITION_M,
                )?,
                None => Vector3::new(r0.x + offset.x, r0.y + offset.y, altitude.target_m),
            };
            drones.push(DroneSpec {
                name: d.name.clone(),
                offset_m: offset,
                initial_position_m: initial,
                overrides: DroneOverrides::default(),
            });
        }
        for (name, own) in &self.drone {
            let i = index(&format!("drone.{name}"), name)?;
            drones[i].overrides = own.resolve(name, &self.attitude, &self.vehicle)?;
        }

        let sim = &self.sim;
        let duration_s = bounds::SIM_DURATION_S.check("sim.duration_s", sim.duration_s)?;
        let physics_rate_hz =
            bounds::PHYSICS_RATE_HZ.check("sim.physics_rate_hz", sim.physics_rate_hz)?;
        let mocap = self.mocap.resolve(&index, physics_rate_hz)?;

        let mut faults = Vec::new();
        for (k, f) in self.faults.iter().enumerate() {
            faults.push(f.resolve(&format!("faults[{k}]"), &index, &graph)?);
        }

        Ok(Scenario {
            name: self.name.clone(),
            drones,
            graph,
            controller,
            feed_forward,
            attitude,
            desired_derivatives,
            altitude,
            vehicle,
            plant,
            reference,
            velocity_cutoff_hz: bounds::CUTOFF_HZ.check(
                "estimator.velocity_cutoff_hz",
                self.estimator.velocity_cutoff_hz,
            )?,
            duration_s,
            physics_rate_hz,
            seed: sim.seed,
            mocap,
            faults,
        })
    }

    fn drone_names(&self) -> Result<Vec<String>, ModelError> {
        if self.drones.is_empty() {
            return Err(ModelError::NoDrones);
        }
        let mut names: Vec<String> = Vec::new();
        for (k, d) in self.drones.iter().enumerate() {
            let valid = d
                .name
                .chars()
                .next()
                .is_some_and(|c| c.is_ascii_alphabetic())
                && d.name
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || c == '_');
            if !valid {
                return Err(ModelError::Invalid {
                    key: format!("drones[{k}].name"),
                    reason: format!(
                        "{:?} must start with a letter and hold only letters, digits and _ \
                         (it names the topic /<name>/pose)",
                        d.name
                    ),
                });
            }
            if names.contains(&d.name) {
                return Err(ModelError::DuplicateDrone {
                    name: d.name.clone(),
                });
            }
            names.push(d.name.clone());
        }
        Ok(names)
    }
}

/// Replaces `#i` placeholders of graph errors by drone names.
fn rename(error: ModelError, names: &[String]) -> ModelError {
    let name_of = |s: &str| {
        s.strip_prefix('#')
            .and_then(|i| i.parse::<usize>().ok())
            .and_then(|i| names.get(i).cloned())
            .unwrap_or_else(|| s.to_owned())
    };
    match error {
        ModelError::LeaderlessGroup { members } => ModelError::LeaderlessGroup {
            members: members.iter().map(|m| name_of(m)).collect(),
        },
        ModelError::SelfLoop { name } => ModelError::SelfLoop {
            name: name_of(&name),
        },
        ModelError::DuplicateEdge { a, b } => ModelError::DuplicateEdge {
            a: name_of(&a),
            b: name_of(&b),
        },
        other => other,
    }
}

pub(crate) fn vec2(key: &str, v: [f64; 2]) -> Result<Vector2<f64>, ModelError> {
    Ok(Vector2::new(
        bounds::POSITION_M.check(&format!("{key}[0]"), v[0])?,
        bounds::POSITION_M.check(&format!("{key}[1]"), v[1])?,
    ))
}

fn vec3(key: &str, v: [f64; 3], range: Bounds) -> Result<Vector3<f64>, ModelError> {
    let mut out = Vector3::zeros();
    for (i, x) in v.iter().enumerate() {
        out[i] = range.check(&format!("{key}[{i}]"), *x)?;
    }
    Ok(out)
}

pub(crate) fn required<T: Copy>(
    key: &str,
    value: Option<T>,
    context: &str,
) -> Result<T, ModelError> {
    value.ok_or_else(|| ModelError::Invalid {
        key: key.to_owned(),
        reason: format!("required {context}"),
    })
}

fn forbidden<T>(key: &str, value: &Option<T>, context: &str) -> Result<(), ModelError> {
    match value {
        Some(_) => Err(ModelError::Invalid {
            key: key.to_owned(),
            reason: format!("not used {context}"),
        }),
        None => Ok(()),
    }
}

impl ControllerConfig {
    /// The per-axis controller this section describes.
    pub fn resolve(&self) -> Result<AxisController, ModelError> {
        if let Some(preset) = &self.preset {
            let ctx = "with controller.preset (a preset fixes the variant and gains)";
            forbidden("controller.variant", &self.variant, ctx)?;
            for (key, v) in self.gain_fields() {
                forbidden(key, &v, ctx)?;
            }
            return AxisController::preset(preset).ok_or_else(|| ModelError::Invalid {
                key: "controller.preset".into(),
                reason: format!("unknown preset {preset:?} (table1-1 … table1-6)"),
            });
        }
        let Some(variant) = &self.variant else {
            return Err(ModelError::Invalid {
                key: "controller".into(),
                reason: "give either preset = \"table1-N\" or variant = \"cnf\" | \"bounded-pd\" | \"nested\" | \"added\"".into(),
            });
        };
        let ctx = format!("for controller.variant = {variant:?}");
        let get = |key: &str, v: Option<f64>| -> Result<f64, ModelError> {
            bounds::CONTROLLER_GAIN.check(
                &format!("controller.{key}"),
                required(&format!("controller.{key}"), v, &ctx)?,
            )
        };
        let m = get("m", self.m)?;
        let k1 = get("k1", self.k1)?;
        let k2 = get("k2", self.k2)?;
        let controller = match variant.as_str() {
            "bounded-pd" => AxisController::BoundedPd { m, k1, k2 },
            "cnf" => {
                let eta1 = bounds::CONTROLLER_ETA1.check(
                    "controller.eta1",
                    required("controller.eta1", self.eta1, &ctx)?,
                )?;
                AxisController::Cnf {
                    m,
                    k1,
                    k2,
                    eta1,
                    eta2: get("eta2", self.eta2)?,
                }
            }
            "nested" => AxisController::Nested {
                m,
                k1,
                k2,
                inner_gain: get("inner_gain", self.inner_gain)?,
                rate_gain: get("rate_gain", self.rate_gain)?,
            },
            "added" => AxisController::Added {
                m,
                k1,
                k2,
                rate_gain: get("rate_gain", self.rate_gain)?,
            },
            other => {
                return Err(ModelError::Invalid {
                    key: "controller.variant".into(),
                    reason: format!("unknown variant {other:?} (bounded-pd, cnf, nested, added)"),
                });
            }
        };
        let unused: &[(&str, Option<f64>)] = match variant.as_str() {
            "bounded-pd" => &[
                ("controller.eta1", self.eta1),
                ("controller.eta2", self.eta2),
                ("controller.inner_gain", self.inner_gain),
                ("controller.rate_gain", self.rate_gain),
            ],
            "cnf" => &[
                ("controller.inner_gain", self.inner_gain),
                ("controller.rate_gain", self.rate_gain),
            ],
            "added" => &[
                ("controller.eta1", self.eta1),
                ("controller.eta2", self.eta2),
                ("controller.inner_gain", self.inner_gain),
            ],
            _ => &[
                ("controller.eta1", self.eta1),
                ("controller.eta2", self.eta2),
            ],
        };
        for (key, v) in unused {
            forbidden(key, v, &ctx)?;
        }
        Ok(controller)
    }

    fn gain_fields(&self) -> [(&'static str, Option<f64>); 7] {
        [
            ("controller.m", self.m),
            ("controller.k1", self.k1),
            ("controller.k2", self.k2),
            ("controller.eta1", self.eta1),
            ("controller.eta2", self.eta2),
            ("controller.inner_gain", self.inner_gain),
            ("controller.rate_gain", self.rate_gain),
        ]
    }
}

impl FeedForwardConfig {
    /// The feed-forward source this section describes.
    pub fn resolve(&self) -> Result<FeedForward, ModelError> {
        let key = "controller.feed_forward.lowpass_cutoff_hz";
        match self.source.as_str() {
            "zero" => {
                forbidden(key, &self.lowpass_cutoff_hz, "with source = \"zero\"")?;
                Ok(FeedForward::Zero)
            }
            "joint" => {
                forbidden(key, &self.lowpass_cutoff_hz, "with source = \"joint\"")?;
                Ok(FeedForward::JointSolve)
            }
            "neighbour-commands" => Ok(FeedForward::NeighbourCommands {
                lowpass_cutoff_hz: self
                    .lowpass_cutoff_hz
                    .map(|f| bounds::CUTOFF_HZ.check(key, f))
                    .transpose()?,
            }),
            other => Err(ModelError::Invalid {
                key: "controller.feed_forward.source".into(),
                reason: format!("unknown source {other:?} (zero, neighbour-commands, joint)"),
            }),
        }
    }
}

impl AttitudeConfig {
    /// Gains and derivative source.
    pub fn resolve(&self) -> Result<(AttitudeGains, DesiredDerivatives), ModelError> {
        let mut k1 = Vector3::zeros();
        let mut k2 = Vector3::zeros();
        for i in 0..3 {
            k1[i] = bounds::LOOP_GAIN.check(&format!("attitude.k1[{i}]"), self.k1[i])?;
            k2[i] = bounds::LOOP_GAIN.check(&format!("attitude.k2[{i}]"), self.k2[i])?;
        }
        let epsilon = positive("attitude.epsilon", self.epsilon)?;
        if epsilon > 1.0 {
            return Err(ModelError::OutOfRange {
                key: "attitude.epsilon".into(),
                value: epsilon,
                range: "(0, 1]".into(),
            });
        }
        let key = "attitude.derivative_cutoff_hz";
        let derivatives = match self.derivatives.as_str() {
            "zero" => {
                forbidden(
                    key,
                    &self.derivative_cutoff_hz,
                    "with derivatives = \"zero\"",
                )?;
                DesiredDerivatives::Zero
            }
            "filtered" => DesiredDerivatives::Filtered {
                cutoff_hz: bounds::CUTOFF_HZ.check(
                    key,
                    required(
                        key,
                        self.derivative_cutoff_hz,
                        "with derivatives = \"filtered\"",
                    )?,
                )?,
            },
            other => {
                return Err(ModelError::Invalid {
                    key: "attitude.derivatives".into(),
                    reason: format!("unknown mode {other:?} (zero, filtered)"),
                });
            }
        };
        Ok((AttitudeGains { k1, k2, epsilon }, derivatives))
    }
}

impl VehicleConfig {
    /// Vehicle parameters.
    pub fn resolve(&self) -> Result<VehicleParams, ModelError> {
        let mut inertia = Vector3::zeros();
        for i in 0..3 {
            inertia[i] = bounds::INERTIA_KG_M2.check(
                &format!("vehicle.inertia_kg_m2[{i}]"),
                self.inertia_kg_m2[i],
            )?;
        }
        for i in 0..3 {
            let others = inertia[(i + 1) % 3] + inertia[(i + 2) % 3];
            if inertia[i] > others {
                return Err(ModelError::OutOfRange {
                    key: format!("vehicle.inertia_kg_m2[{i}]"),
                    value: inertia[i],
                    range: format!(
                        "(0, {others}]: no rigid body has a principal moment larger than the sum of the other two"
                    ),
                });
            }
        }
        Ok(VehicleParams {
            mass_kg: bounds::MASS_KG.check("vehicle.mass_kg", self.mass_kg)?,
            inertia_kg_m2: Matrix3::from_diagonal(&inertia),
            gravity_m_s2: bounds::GRAVITY_M_S2.check("vehicle.gravity_m_s2", self.gravity_m_s2)?,
            arm_length_m: bounds::ARM_LENGTH_M.check("vehicle.arm_length_m", self.arm_length_m)?,
            yaw_torque_per_thrust_m: bounds::YAW_TORQUE_PER_THRUST_M.check(
                "vehicle.yaw_torque_per_thrust_m",
                self.yaw_torque_per_thrust_m,
            )?,
        })
    }
}

impl ReferenceConfig {
    /// A reference fixed at `point_m` (x, y), every other key unset.
    pub fn fixed(point_m: [f64; 2]) -> Self {
        Self {
            kind: "fixed".to_owned(),
            point_m: Some(point_m),
            ..Self::default()
        }
    }

    /// The reference trajectory (with its `start` offset).
    pub fn resolve(&self) -> Result<Reference, ModelError> {
        crate::reference_config::resolve(self, "reference")
    }
}

impl MocapConfig {
    fn resolve(
        &self,
        index: &dyn Fn(&str, &str) -> Result<usize, ModelError>,
        physics_rate_hz: f64,
    ) -> Result<MocapSettings, ModelError> {
        let rate_hz = positive("mocap.rate_hz", self.rate_hz)?;
        if rate_hz > physics_rate_hz {
            return Err(ModelError::OutOfRange {
                key: "mocap.rate_hz".into(),
                value: rate_hz,
                range: format!("(0, sim.physics_rate_hz = {physics_rate_hz}]"),
            });
        }
        let p = non_negative("mocap.dropout_probability", self.dropout_probability)?;
        if p >= 1.0 {
            return Err(ModelError::OutOfRange {
                key: "mocap.dropout_probability".into(),
                value: p,
                range: "[0, 1)".into(),
            });
        }
        let mut glitches = Vec::new();
        for (k, g) in self.glitches.iter().enumerate() {
            let key = format!("mocap.glitches[{k}]");
            glitches.push(Glitch {
                drone: index(&format!("{key}.drone"), &g.drone)?,
                time_s: bounds::TIME_S.check(&format!("{key}.time_s"), g.time_s)?,
                offset_m: vec3(&format!("{key}.offset_m"), g.offset_m, bounds::POSITION_M)?,
            });
        }
        let mut tracking_losses = Vec::new();
        for (k, l) in self.tracking_loss.iter().enumerate() {
            let key = format!("mocap.tracking_loss[{k}]");
            let (start_s, end_s) = window(&key, l.start_s, l.end_s)?;
            tracking_losses.push(TrackingLoss {
                drone: index(&format!("{key}.drone"), &l.drone)?,
                start_s,
                end_s,
            });
        }
        Ok(MocapSettings {
            rate_hz,
            position_noise_m: bounds::POSITION_NOISE_M
                .check("mocap.position_noise_m", self.position_noise_m)?,
            orientation_noise_rad: bounds::ORIENTATION_NOISE_DEG
                .check("mocap.orientation_noise_deg", self.orientation_noise_deg)?
                .to_radians(),
            latency_s: bounds::LATENCY_S.check("mocap.latency_s", self.latency_s)?,
            dropout_probability: p,
            glitches,
            tracking_losses,
        })
    }
}

fn window(key: &str, start_s: f64, end_s: f64) -> Result<(f64, f64), ModelError> {
    let start = bounds::TIME_S.check(&format!("{key}.start_s"), start_s)?;
    let end = bounds::TIME_S.check(&format!("{key}.end_s"), end_s)?;
    if end <= start {
        return Err(ModelError::Invalid {
            key: format!("{key}.end_s"),
            reason: format!("{end} must be after start_s = {start}"),
        });
    }
    Ok((start, end))
}

impl FaultConfig {
    fn resolve(
        &self,
        key: &str,
        index: &dyn Fn(&str, &str) -> Result<usize, ModelError>,
        graph: &FormationGraph,
    ) -> Result<Fault, ModelError> {
        let drone = index(&format!("{key}.drone"), &self.drone)?;
        let (start_s, end_s) = window(key, self.start_s, self.end_s)?;
        let ctx = format!("for kind = {:?}", self.kind);
        let field = |name: &str| format!("{key}.{name}");
        let mut used: Vec<&str> = Vec::new();
        let kind = match self.kind.as_str() {
            "motor-thrust-loss" => {
                used.extend(["motor", "loss_fraction"]);
                let motor = required(&field("motor"), self.motor, &ctx)?;
                if !(1..=4).contains(&motor) {
                    return Err(ModelError::OutOfRange {
                        key: field("motor"),
                        value: f64::from(motor),
                        range: "1..=4".into(),
                    });
                }
                let loss = positive(
                    &field("loss_fraction"),
                    required(&field("loss_fraction"), self.loss_fraction, &ctx)?,
                )?;
                if loss > 1.0 {
                    return Err(ModelError::OutOfRange {
                        key: field("loss_fraction"),
                        value: loss,
                        range: "(0, 1]".into(),
                    });
                }
                FaultKind::MotorThrustLoss {
                    motor,
                    loss_fraction: loss,
                }
            }
            "attitude-gain-degradation" => {
                used.push("factor");
                let factor = positive(
                    &field("factor"),
                    required(&field("factor"), self.factor, &ctx)?,
                )?;
                if factor > 1.0 {
                    return Err(ModelError::OutOfRange {
                        key: field("factor"),
                        value: factor,
                        range: "(0, 1]".into(),
                    });
                }
                FaultKind::AttitudeGainDegradation { factor }
            }
            "wind-gust" => {
                used.push("peak_force_n");
                let f = required(&field("peak_force_n"), self.peak_force_n, &ctx)?;
                FaultKind::WindGust {
                    peak_force_n: vec3(&field("peak_force_n"), f, bounds::FORCE_N)?,
                }
            }
            "neighbour-link-delay" | "neighbour-link-loss" => {
                used.push("neighbour");
                let name = self
                    .neighbour
                    .as_deref()
                    .ok_or_else(|| ModelError::Invalid {
                        key: field("neighbour"),
                        reason: format!("required {ctx}"),
                    })?;
                let neighbour = index(&field("neighbour"), name)?;
                if !graph.neighbours(drone).contains(&neighbour) {
                    return Err(ModelError::Invalid {
                        key: field("neighbour"),
                        reason: format!("{name:?} is not a neighbour of {:?}", self.drone),
                    });
                }
                if self.kind == "neighbour-link-delay" {
                    used.push("delay_s");
                    let delay = bounds::TWIN_DURATION_S.check(
                        &field("delay_s"),
                        required(&field("delay_s"), self.delay_s, &ctx)?,
                    )?;
                    FaultKind::NeighbourLinkDelay {
                        neighbour,
                        delay_s: delay,
                    }
                } else {
                    FaultKind::NeighbourLinkLoss { neighbour }
                }
            }
            other => {
                return Err(ModelError::Invalid {
                    key: field("kind"),
                    reason: format!(
                        "unknown fault {other:?} (motor-thrust-loss, attitude-gain-degradation, \
                         wind-gust, neighbour-link-delay, neighbour-link-loss)"
                    ),
                });
            }
        };
        let present = [
            ("motor", self.motor.is_some()),
            ("loss_fraction", self.loss_fraction.is_some()),
            ("factor", self.factor.is_some()),
            ("peak_force_n", self.peak_force_n.is_some()),
            ("neighbour", self.neighbour.is_some()),
            ("delay_s", self.delay_s.is_some()),
        ];
        for (name, is_set) in present {
            if is_set && !used.contains(&name) {
                return Err(ModelError::Invalid {
                    key: field(name),
                    reason: format!("not used {ctx}"),
                });
            }
        }
        Ok(Fault {
            drone,
            start_s,
            end_s,
            kind,
        })
    }
}
