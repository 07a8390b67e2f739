//! The scenario file as written: serde types with names, defaults and `deny_unknown_fields`
//! (validated into a [`super::Scenario`]).

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use super::wire::ControllerWire;
use crate::control::AxisController;
use crate::faults::Fault;
use crate::per_drone::DroneOverridesConfig;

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
    /// Reference formation trajectory; required by [`ScenarioConfig::validate`], absent when
    /// the caller supplies r(t) itself ([`ScenarioConfig::validate_with_reference`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reference: Option<ReferenceConfig>,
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

/// The formation controller: a Table I preset, or a variant with exactly its gains. Written
/// flat, as `preset = …` or `variant = …` with the gains (see `wire`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "ControllerWire", into = "ControllerWire")]
pub struct ControllerConfig {
    /// The control law and its gains.
    pub law: ControllerLaw,
    /// Source of Ẍ^d.
    pub feed_forward: FeedForwardConfig,
}

/// `controller.preset`, or `controller.variant` with its gains.
#[derive(Debug, Clone, PartialEq)]
pub enum ControllerLaw {
    /// A row of Table I, `table1-1` … `table1-6`.
    Preset(String),
    /// A variant with exactly its gains, as written (their bounds are checked by
    /// [`ControllerConfig::resolve`]).
    Variant(AxisController),
}

/// `controller.feed_forward.source`. `Unknown` holds a value outside the list, refused by the
/// validation naming key and value.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FeedForwardSource {
    /// No feed-forward.
    Zero,
    /// The neighbours' commands of the previous round.
    NeighbourCommands,
    /// Eq. (17) solved jointly for the current round.
    Joint,
    /// Any other value.
    #[serde(untagged)]
    Unknown(String),
}

/// `attitude.derivatives`: how Θ̇^d, Θ̈^d are formed (`Unknown`: as in [`FeedForwardSource`]).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum DerivativesMode {
    /// Θ^d raw, derivatives 0.
    Zero,
    /// Through the desired-attitude filter.
    Filtered,
    /// Any other value.
    #[serde(untagged)]
    Unknown(String),
}

/// Source of the feed-forward Ẍ^d.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FeedForwardConfig {
    /// `zero`, `neighbour-commands` or `joint`.
    pub source: FeedForwardSource,
    /// Low-pass cut-off for `neighbour-commands`, Hz; absent = unfiltered.
    pub lowpass_cutoff_hz: Option<f64>,
}

impl Default for FeedForwardConfig {
    fn default() -> Self {
        Self {
            source: FeedForwardSource::Zero,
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
    pub derivatives: DerivativesMode,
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
            derivatives: DerivativesMode::Filtered,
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
    /// The most thrust one rotor gives, N (absent: unlimited); the simulator's mixer clamps
    /// each rotor to it (`quadtwin_model::mixer`), the diagnosis tests saturation against it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_rotor_thrust_n: Option<f64>,
    /// Collective thrust the drones get per newton their firmware commands (absent: 1); see
    /// [`crate::dynamics::PlantEffects::thrust_scale`]. The simulator flies it; the twin's
    /// disturbance estimate models it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub thrust_scale: Option<f64>,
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
            max_rotor_thrust_n: None,
            thrust_scale: None,
        }
    }
}

/// `reference.kind`: which trajectory (`fixed`, `circle`, `lemniscate`, `waypoints`, `table`,
/// `polynomial` or `segments`); an unknown name is refused where the file is read.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ReferenceKind {
    /// A fixed point (`point_m`).
    #[default]
    Fixed,
    /// A circle (`centre_m`, `radius_m`, `speed_m_s`, ramps).
    Circle,
    /// A figure-eight (`half_length_m`, `half_width_m`, `period_s`, ramps).
    Lemniscate,
    /// Straight legs through `points_m` at `times_s`.
    Waypoints,
    /// A sampled table from `file`.
    Table,
    /// Crazyswarm / uav_trajectories polynomial pieces from `file`.
    Polynomial,
    /// Trajectories one after the other (`segments`).
    Segments,
}

impl ReferenceKind {
    /// Its name in the file.
    pub fn name(self) -> &'static str {
        match self {
            Self::Fixed => "fixed",
            Self::Circle => "circle",
            Self::Lemniscate => "lemniscate",
            Self::Waypoints => "waypoints",
            Self::Table => "table",
            Self::Polynomial => "polynomial",
            Self::Segments => "segments",
        }
    }
}

/// The reference formation trajectory (resolved by [`crate::reference_config`]).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReferenceConfig {
    /// Which trajectory; the keys below apply to the kinds they name.
    pub kind: ReferenceKind,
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

/// An injected fault, drones by name. Written flat, the kind named by `kind = …` with its
/// keys (see `wire`); a key its kind does not have is refused.
pub type FaultConfig = Fault<String>;
