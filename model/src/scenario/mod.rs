//! Scenario files (TOML): the formation, the drones' onboard controllers, the vehicle, the
//! reference, the mocap system and the injected faults.
//!
//! [`ScenarioConfig`] ([`config`]) mirrors the file, with names; [`Scenario`] is the validated,
//! index-based form the simulator runs, resolved by [`ScenarioConfig::validate`] (the sections'
//! resolution in `sections`). Every check names the key and the value it rejects. The twin's
//! own keys (`[twin]`, a drone's recorded `source`, a recorded reference) are not here: the
//! twin takes them out of the file before the model reads it.

use nalgebra::{Vector2, Vector3};

use crate::altitude::AltitudeController;
use crate::attitude::{AttitudeGains, DesiredDerivatives};
use crate::control::AxisController;
use crate::dynamics::{PlantEffects, VehicleParams};
use crate::faults::Fault;
use crate::feedforward::FeedForward;
use crate::graph::FormationGraph;
use crate::mocap::MocapSettings;
use crate::per_drone::DroneOverrides;
use crate::reference::Reference;

pub mod config;
mod sections;
mod validate;
mod wire;

pub use config::*;
pub(crate) use validate::{required, vec2};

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
