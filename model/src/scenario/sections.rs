//! Resolution of the scenario's sections into the model's runtime types (controller,
//! feed-forward, attitude loop, vehicle, mocap emulation, faults).

use nalgebra::{Matrix3, Vector3};

use super::config::*;
use super::validate::{forbidden, required, vec3, window};
use crate::attitude::{AttitudeGains, DesiredDerivatives};
use crate::config_bounds as bounds;
use crate::control::AxisController;
use crate::dynamics::VehicleParams;
use crate::error::{ModelError, non_negative, positive};
use crate::faults::{Fault, FaultKind};
use crate::feedforward::FeedForward;
use crate::graph::FormationGraph;
use crate::mocap::{Glitch, MocapSettings, TrackingLoss};
use crate::reference::Reference;

impl ControllerConfig {
    /// The per-axis controller this section describes, every gain within its bounds.
    pub fn resolve(&self) -> Result<AxisController, ModelError> {
        let controller = match &self.law {
            ControllerLaw::Preset(preset) => {
                return AxisController::preset(preset).ok_or_else(|| ModelError::Invalid {
                    key: "controller.preset".into(),
                    reason: format!("unknown preset {preset:?} (table1-1 … table1-6)"),
                });
            }
            ControllerLaw::Variant(controller) => *controller,
        };
        for (key, value) in controller.gains() {
            let range = if key == "eta1" {
                bounds::CONTROLLER_ETA1
            } else {
                bounds::CONTROLLER_GAIN
            };
            range.check(&format!("controller.{key}"), value)?;
        }
        Ok(controller)
    }
}

impl FeedForwardConfig {
    /// The feed-forward source this section describes.
    pub fn resolve(&self) -> Result<FeedForward, ModelError> {
        let key = "controller.feed_forward.lowpass_cutoff_hz";
        match &self.source {
            FeedForwardSource::Zero => {
                forbidden(key, &self.lowpass_cutoff_hz, "with source = \"zero\"")?;
                Ok(FeedForward::Zero)
            }
            FeedForwardSource::Joint => {
                forbidden(key, &self.lowpass_cutoff_hz, "with source = \"joint\"")?;
                Ok(FeedForward::JointSolve)
            }
            FeedForwardSource::NeighbourCommands => Ok(FeedForward::NeighbourCommands {
                lowpass_cutoff_hz: self
                    .lowpass_cutoff_hz
                    .map(|f| bounds::CUTOFF_HZ.check(key, f))
                    .transpose()?,
            }),
            FeedForwardSource::Unknown(other) => Err(ModelError::Invalid {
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
        let derivatives = match &self.derivatives {
            DerivativesMode::Zero => {
                forbidden(
                    key,
                    &self.derivative_cutoff_hz,
                    "with derivatives = \"zero\"",
                )?;
                DesiredDerivatives::Zero
            }
            DerivativesMode::Filtered => DesiredDerivatives::Filtered {
                cutoff_hz: bounds::CUTOFF_HZ.check(
                    key,
                    required(
                        key,
                        self.derivative_cutoff_hz,
                        "with derivatives = \"filtered\"",
                    )?,
                )?,
            },
            DerivativesMode::Unknown(other) => {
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
        let mass_kg = bounds::MASS_KG.check("vehicle.mass_kg", self.mass_kg)?;
        let gravity_m_s2 = bounds::GRAVITY_M_S2.check("vehicle.gravity_m_s2", self.gravity_m_s2)?;
        Ok(VehicleParams {
            mass_kg,
            inertia_kg_m2: Matrix3::from_diagonal(&inertia),
            gravity_m_s2,
            arm_length_m: bounds::ARM_LENGTH_M.check("vehicle.arm_length_m", self.arm_length_m)?,
            yaw_torque_per_thrust_m: bounds::YAW_TORQUE_PER_THRUST_M.check(
                "vehicle.yaw_torque_per_thrust_m",
                self.yaw_torque_per_thrust_m,
            )?,
            max_rotor_thrust_n: self
                .max_rotor_thrust_n
                .map(|max| rotor_limit_lifts(max, mass_kg * gravity_m_s2))
                .transpose()?,
        })
    }
}

/// `vehicle.max_rotor_thrust_n`, if four rotors at it lift the vehicle's weight.
fn rotor_limit_lifts(max_n: f64, weight_n: f64) -> Result<f64, ModelError> {
    let key = "vehicle.max_rotor_thrust_n";
    let max_n = bounds::ROTOR_THRUST_N.check(key, max_n)?;
    if 4.0 * max_n <= weight_n {
        return Err(ModelError::OutOfRange {
            key: key.into(),
            value: max_n,
            range: format!(
                "({}, 10000]: four rotors at {max_n} N cannot lift the vehicle's weight of {weight_n} N",
                weight_n / 4.0
            ),
        });
    }
    Ok(max_n)
}

impl ReferenceConfig {
    /// A reference fixed at `point_m` (x, y), every other key unset.
    pub fn fixed(point_m: [f64; 2]) -> Self {
        Self {
            kind: ReferenceKind::Fixed,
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
    pub(super) fn resolve(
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

impl FaultConfig {
    /// The fault with drones as indices, every value within its bounds.
    pub(super) fn resolve(
        &self,
        key: &str,
        index: &dyn Fn(&str, &str) -> Result<usize, ModelError>,
        graph: &FormationGraph,
    ) -> Result<Fault, ModelError> {
        let drone = index(&format!("{key}.drone"), &self.drone)?;
        let (start_s, end_s) = window(key, self.start_s, self.end_s)?;
        let field = |name: &str| format!("{key}.{name}");
        let fraction = |name: &str, value: f64| -> Result<f64, ModelError> {
            let value = positive(&field(name), value)?;
            if value > 1.0 {
                return Err(ModelError::OutOfRange {
                    key: field(name),
                    value,
                    range: "(0, 1]".into(),
                });
            }
            Ok(value)
        };
        let neighbour = |name: &str| self.neighbour_of(drone, name, &field, index, graph);
        let kind = match &self.kind {
            &FaultKind::MotorThrustLoss {
                motor,
                loss_fraction,
            } => {
                if !(1..=4).contains(&motor) {
                    return Err(ModelError::OutOfRange {
                        key: field("motor"),
                        value: f64::from(motor),
                        range: "1..=4".into(),
                    });
                }
                FaultKind::MotorThrustLoss {
                    motor,
                    loss_fraction: fraction("loss_fraction", loss_fraction)?,
                }
            }
            &FaultKind::AttitudeGainDegradation { factor } => FaultKind::AttitudeGainDegradation {
                factor: fraction("factor", factor)?,
            },
            &FaultKind::WindGust { peak_force_n } => FaultKind::WindGust {
                peak_force_n: vec3(&field("peak_force_n"), peak_force_n.into(), bounds::FORCE_N)?,
            },
            FaultKind::NeighbourLinkDelay {
                neighbour: name,
                delay_s,
            } => FaultKind::NeighbourLinkDelay {
                neighbour: neighbour(name)?,
                delay_s: bounds::TWIN_DURATION_S.check(&field("delay_s"), *delay_s)?,
            },
            FaultKind::NeighbourLinkLoss { neighbour: name } => FaultKind::NeighbourLinkLoss {
                neighbour: neighbour(name)?,
            },
            &FaultKind::Payload {
                added_mass_kg,
                inertia_factor,
            } => FaultKind::Payload {
                added_mass_kg: bounds::ADDED_MASS_KG
                    .check(&field("added_mass_kg"), added_mass_kg)?,
                inertia_factor: bounds::INERTIA_FACTOR
                    .check(&field("inertia_factor"), inertia_factor)?,
            },
            &FaultKind::RotorLimit { max_rotor_thrust_n } => FaultKind::RotorLimit {
                max_rotor_thrust_n: bounds::ROTOR_THRUST_N
                    .check(&field("max_rotor_thrust_n"), max_rotor_thrust_n)?,
            },
        };
        Ok(Fault {
            drone,
            start_s,
            end_s,
            kind,
        })
    }

    /// A link fault's neighbour: a drone linked to `drone` in the graph.
    fn neighbour_of(
        &self,
        drone: usize,
        name: &str,
        field: &dyn Fn(&str) -> String,
        index: &dyn Fn(&str, &str) -> Result<usize, ModelError>,
        graph: &FormationGraph,
    ) -> Result<usize, ModelError> {
        let neighbour = index(&field("neighbour"), name)?;
        if !graph.neighbours(drone).contains(&neighbour) {
            return Err(ModelError::Invalid {
                key: field("neighbour"),
                reason: format!("{name:?} is not a neighbour of {:?}", self.drone),
            });
        }
        Ok(neighbour)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn feed_forward_and_derivative_modes_are_typed_and_unknown_ones_named() {
        let ff: FeedForwardConfig = toml::from_str("source = \"joint\"").unwrap();
        assert_eq!(ff.source, FeedForwardSource::Joint);
        assert_eq!(ff.resolve(), Ok(FeedForward::JointSolve));
        let ff: FeedForwardConfig = toml::from_str("source = \"psychic\"").unwrap();
        assert_eq!(
            ff.resolve().unwrap_err().to_string(),
            "controller.feed_forward.source: unknown source \"psychic\" (zero, neighbour-commands, joint)"
        );
        let mut attitude = AttitudeConfig::default();
        assert_eq!(
            toml::to_string(&attitude).unwrap().lines().nth(3),
            Some("derivatives = \"filtered\"")
        );
        attitude.derivatives = DerivativesMode::Unknown("later".into());
        assert_eq!(
            attitude.resolve().unwrap_err().to_string(),
            "attitude.derivatives: unknown mode \"later\" (zero, filtered)"
        );
    }
}
