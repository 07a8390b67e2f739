//! A drone's own attitude-loop and vehicle values where it differs from the fleet's:
//! `[drone.<name>.attitude]` takes the keys `k1`, `k2` of `[attitude]`, and
//! `[drone.<name>.vehicle]` the keys `mass_kg`, `inertia_kg_m2`, `motor_time_constant_s`,
//! `linear_drag_n_s_m`, `thrust_scale` of `[vehicle]`; everything else stays the fleet's. A
//! simulation flies them (the drone and its firmware both), the twin models them, and
//! `quadtwin calibrate` writes them for drones that differ from the fleet.

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

use crate::attitude::AttitudeGains;
use crate::config_bounds as bounds;
use crate::dynamics::{PlantEffects, VehicleParams};
use crate::error::{Bounds, ModelError};
use crate::scenario::{AttitudeConfig, VehicleConfig};

/// `[drone.<name>]`: the drone's own values.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DroneOverridesConfig {
    /// Its attitude-loop gains.
    #[serde(default)]
    pub attitude: AttitudeOverridesConfig,
    /// Its vehicle and plant.
    #[serde(default)]
    pub vehicle: VehicleOverridesConfig,
}

/// `[drone.<name>.attitude]`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AttitudeOverridesConfig {
    /// Diagonal of k1Θ (roll, pitch, yaw).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub k1: Option<[f64; 3]>,
    /// Diagonal of k2Θ (roll, pitch, yaw).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub k2: Option<[f64; 3]>,
}

/// `[drone.<name>.vehicle]`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VehicleOverridesConfig {
    /// Mass, kg.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mass_kg: Option<f64>,
    /// Diagonal of the body inertia, kg·m².
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub inertia_kg_m2: Option<[f64; 3]>,
    /// First-order motor lag, s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub motor_time_constant_s: Option<f64>,
    /// Linear drag, N·s/m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub linear_drag_n_s_m: Option<f64>,
    /// Collective thrust per newton commanded (a payload its firmware does not know).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub thrust_scale: Option<f64>,
}

/// A drone's own values, validated (`None`: the fleet's).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct DroneOverrides {
    /// k1Θ.
    pub k1: Option<Vector3<f64>>,
    /// k2Θ.
    pub k2: Option<Vector3<f64>>,
    /// Mass, kg.
    pub mass_kg: Option<f64>,
    /// Inertia, kg·m².
    pub inertia_kg_m2: Option<Matrix3<f64>>,
    /// Motor lag, s.
    pub motor_time_constant_s: Option<f64>,
    /// Linear drag, N·s/m.
    pub linear_drag_n_s_m: Option<f64>,
    /// Collective thrust per newton commanded.
    pub thrust_scale: Option<f64>,
}

/// One drone's model: the fleet's values with its own over them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DroneModel {
    /// Attitude-loop gains (eq. 8).
    pub attitude: AttitudeGains,
    /// Rigid body.
    pub vehicle: VehicleParams,
    /// Motor lag and drag.
    pub plant: PlantEffects,
}

impl DroneOverridesConfig {
    /// Validates the drone's values against the fleet's sections (the same checks, keys named
    /// `drone.<name>.…`).
    pub fn resolve(
        &self,
        name: &str,
        attitude: &AttitudeConfig,
        vehicle: &VehicleConfig,
    ) -> Result<DroneOverrides, ModelError> {
        let prefix = format!("drone.{name}.");
        let named = |e: ModelError| prefixed(e, &prefix);
        let mut a = attitude.clone();
        a.k1 = self.attitude.k1.unwrap_or(a.k1);
        a.k2 = self.attitude.k2.unwrap_or(a.k2);
        let (gains, _) = a.resolve().map_err(named)?;
        let own = &self.vehicle;
        let mut v = vehicle.clone();
        v.mass_kg = own.mass_kg.unwrap_or(v.mass_kg);
        v.inertia_kg_m2 = own.inertia_kg_m2.unwrap_or(v.inertia_kg_m2);
        let params = v.resolve().map_err(named)?;
        let check = |key: &str, range: Bounds, value: Option<f64>| {
            value
                .map(|x| range.check(&format!("{prefix}vehicle.{key}"), x))
                .transpose()
        };
        Ok(DroneOverrides {
            k1: self.attitude.k1.map(|_| gains.k1),
            k2: self.attitude.k2.map(|_| gains.k2),
            mass_kg: own.mass_kg.map(|_| params.mass_kg),
            inertia_kg_m2: own.inertia_kg_m2.map(|_| params.inertia_kg_m2),
            motor_time_constant_s: check(
                "motor_time_constant_s",
                bounds::MOTOR_TIME_CONSTANT_S,
                own.motor_time_constant_s,
            )?,
            linear_drag_n_s_m: check(
                "linear_drag_n_s_m",
                bounds::LINEAR_DRAG_N_S_M,
                own.linear_drag_n_s_m,
            )?,
            thrust_scale: check("thrust_scale", bounds::THRUST_SCALE, own.thrust_scale)?,
        })
    }
}

impl DroneOverrides {
    /// The drone's model: these values over the fleet's.
    pub fn over(
        &self,
        attitude: &AttitudeGains,
        vehicle: &VehicleParams,
        plant: &PlantEffects,
    ) -> DroneModel {
        let mut m = DroneModel {
            attitude: *attitude,
            vehicle: *vehicle,
            plant: *plant,
        };
        m.attitude.k1 = self.k1.unwrap_or(m.attitude.k1);
        m.attitude.k2 = self.k2.unwrap_or(m.attitude.k2);
        m.vehicle.mass_kg = self.mass_kg.unwrap_or(m.vehicle.mass_kg);
        m.vehicle.inertia_kg_m2 = self.inertia_kg_m2.unwrap_or(m.vehicle.inertia_kg_m2);
        m.plant.motor_time_constant_s = self
            .motor_time_constant_s
            .unwrap_or(m.plant.motor_time_constant_s);
        m.plant.linear_drag_n_s_m = self.linear_drag_n_s_m.unwrap_or(m.plant.linear_drag_n_s_m);
        m.plant.thrust_scale = self.thrust_scale.unwrap_or(m.plant.thrust_scale);
        m
    }
}

/// `error` with `prefix` before the key it names.
fn prefixed(error: ModelError, prefix: &str) -> ModelError {
    match error {
        ModelError::NotFinite { key, value } => ModelError::NotFinite {
            key: format!("{prefix}{key}"),
            value,
        },
        ModelError::NotPositive { key, value } => ModelError::NotPositive {
            key: format!("{prefix}{key}"),
            value,
        },
        ModelError::OutOfRange { key, value, range } => ModelError::OutOfRange {
            key: format!("{prefix}{key}"),
            value,
            range,
        },
        ModelError::Invalid { key, reason } => ModelError::Invalid {
            key: format!("{prefix}{key}"),
            reason,
        },
        other => other,
    }
}

impl crate::scenario::Scenario {
    /// Drone `i`'s model: the fleet's values with its own over them.
    pub fn drone_model(&self, i: usize) -> DroneModel {
        self.drones[i]
            .overrides
            .over(&self.attitude, &self.vehicle, &self.plant)
    }
}

#[cfg(test)]
mod tests {
    use crate::scenario::ScenarioConfig;

    const BASE: &str = include_str!("../../data/formation/paper-circle.toml");

    /// The formation file with `extra`, without the twin's own section.
    fn parse(extra: &str) -> Result<crate::scenario::Scenario, crate::ModelError> {
        ScenarioConfig::from_toml_without(&format!("{BASE}{extra}"), &["twin"])?.validate()
    }

    #[test]
    fn a_drone_flies_its_own_values_over_the_fleets() {
        let s = parse(
            "[drone.uav2.attitude]\nk1 = [2.0, 2.5, 1.0]\n[drone.uav2.vehicle]\nmass_kg = 0.5\n",
        )
        .unwrap();
        let (a, b) = (s.drone_model(0), s.drone_model(1));
        assert_eq!(a.attitude, s.attitude);
        assert_eq!(a.vehicle, s.vehicle);
        assert!((b.attitude.k1.y - 2.5).abs() < 1e-12);
        assert_eq!(b.attitude.k2, s.attitude.k2);
        assert!((b.vehicle.mass_kg - 0.5).abs() < 1e-12);
        assert_eq!(b.plant, s.plant);
    }

    #[test]
    fn bad_own_values_are_errors_naming_the_drone_and_key() {
        let err = parse("[drone.uav9.attitude]\nk1 = [2.0, 2.5, 1.0]\n").unwrap_err();
        let err = err.to_string();
        assert!(
            err.contains("drone.uav9") && err.contains("unknown drone"),
            "{err}"
        );
        let err = parse("[drone.uav2.vehicle]\nmass_kg = -1.0\n").unwrap_err();
        assert!(
            err.to_string().contains("drone.uav2.vehicle.mass_kg"),
            "{err}"
        );
        assert!(parse("[drone.uav2.vehicle]\nmas_kg = 1.0\n").is_err());
        let err = parse("[drone.uav2.vehicle]\nthrust_scale = 0.1\n").unwrap_err();
        assert!(
            err.to_string().contains("drone.uav2.vehicle.thrust_scale"),
            "{err}"
        );
    }

    #[test]
    fn a_thrust_scale_is_the_fleets_unless_a_drone_has_its_own() {
        let own = format!("{BASE}[drone.uav2.vehicle]\nthrust_scale = 0.9\n");
        let mut config = ScenarioConfig::from_toml_without(&own, &["twin"]).unwrap();
        assert!((config.clone().validate().unwrap().plant.thrust_scale - 1.0).abs() < 1e-12);
        config.vehicle.thrust_scale = Some(0.98);
        let s = config.clone().validate().unwrap();
        assert!((s.drone_model(0).plant.thrust_scale - 0.98).abs() < 1e-12);
        assert!((s.drone_model(1).plant.thrust_scale - 0.9).abs() < 1e-12);
        config.vehicle.thrust_scale = Some(f64::NAN);
        let err = config.validate().unwrap_err().to_string();
        assert!(err.contains("vehicle.thrust_scale"), "{err}");
    }
}
