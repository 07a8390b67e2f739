//! Faults injected into simulated drones, each active over a time window.

use nalgebra::Vector3;

use crate::dynamics::VehicleParams;

/// What goes wrong; `N` names a neighbour: its index in the simulator and the twin, its name in
/// a scenario file ([`crate::scenario::FaultConfig`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FaultKind<N = usize> {
    /// One rotor loses a fraction of its thrust: a thrust loss plus a roll/pitch/yaw torque.
    MotorThrustLoss {
        /// Rotor 1–4 (see [`crate::dynamics::rotor_position_in_body`]).
        motor: u8,
        /// Fraction of the rotor's thrust lost, in (0, 1].
        loss_fraction: f64,
    },
    /// The attitude loop's gain drops: the rotors produce `factor` × the torque the attitude
    /// controller commands (worn or mismatched propellers, a weak ESC, a mis-scaled firmware
    /// gain). Eq. (7)'s feed-forward terms are scaled too, so the drone no longer tracks Θ^d.
    AttitudeGainDegradation {
        /// Gain factor in (0, 1].
        factor: f64,
    },
    /// A wind gust: an external world-frame force with a 1 − cos profile over the window,
    /// peaking at `peak_force_n` mid-window.
    WindGust {
        /// Peak force, N.
        peak_force_n: Vector3<f64>,
    },
    /// The radio link from `neighbour` delivers its state and command `delay_s` late.
    NeighbourLinkDelay {
        /// The neighbour whose messages are delayed.
        neighbour: N,
        /// Extra delay, s.
        delay_s: f64,
    },
    /// The radio link from `neighbour` is lost: the drone keeps the last message it received.
    NeighbourLinkLoss {
        /// The neighbour whose messages are lost.
        neighbour: N,
    },
    /// A payload picked up (or a mass shift): the plant's mass grows by `added_mass_kg` and its
    /// inertia is `inertia_factor` × the nominal (all three axes), while the drone's
    /// controllers keep the nominal values.
    Payload {
        /// Mass added, kg (≥ 0).
        added_mass_kg: f64,
        /// The inertia's factor, > 0.
        inertia_factor: f64,
    },
    /// The rotors give at most `max_rotor_thrust_n` each (a sagging battery, a hot motor): the
    /// mixer clamps them ([`crate::mixer`]), below `[vehicle] max_rotor_thrust_n` if that is set.
    RotorLimit {
        /// The most thrust one rotor gives, N.
        max_rotor_thrust_n: f64,
    },
}

impl<N> FaultKind<N> {
    /// A short label, as used in configs and ground truth.
    pub fn label(&self) -> &'static str {
        match self {
            Self::MotorThrustLoss { .. } => "motor-thrust-loss",
            Self::AttitudeGainDegradation { .. } => "attitude-gain-degradation",
            Self::WindGust { .. } => "wind-gust",
            Self::NeighbourLinkDelay { .. } => "neighbour-link-delay",
            Self::NeighbourLinkLoss { .. } => "neighbour-link-loss",
            Self::Payload { .. } => "payload",
            Self::RotorLimit { .. } => "rotor-limit",
        }
    }
}

/// A fault on one drone over [start_s, end_s); `N` names the drones as in [`FaultKind`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fault<N = usize> {
    /// The faulty drone.
    pub drone: N,
    /// Onset, s.
    pub start_s: f64,
    /// End, s.
    pub end_s: f64,
    /// What goes wrong.
    pub kind: FaultKind<N>,
}

/// What the faults acting on a drone do to its plant at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantFaults {
    /// Mass added, kg, and the inertia's factor (payloads compound), if a payload acts.
    pub payload: Option<(f64, f64)>,
    /// The rotors' limit, N: the lowest of the vehicle's and the faults', if any.
    pub max_rotor_thrust_n: Option<f64>,
}

impl PlantFaults {
    /// Folds one active fault's kind into the plant.
    pub fn add(&mut self, kind: &FaultKind) {
        match *kind {
            FaultKind::Payload {
                added_mass_kg,
                inertia_factor,
            } => {
                let (m, f) = self.payload.unwrap_or((0.0, 1.0));
                self.payload = Some((m + added_mass_kg, f * inertia_factor));
            }
            FaultKind::RotorLimit { max_rotor_thrust_n } => {
                let limit = self
                    .max_rotor_thrust_n
                    .map_or(max_rotor_thrust_n, |m| m.min(max_rotor_thrust_n));
                self.max_rotor_thrust_n = Some(limit);
            }
            _ => {}
        }
    }

    /// The plant's vehicle: `nominal` with the payload's mass and inertia.
    pub fn plant_vehicle(&self, nominal: &VehicleParams) -> Option<VehicleParams> {
        self.payload
            .map(|(added_mass_kg, inertia_factor)| VehicleParams {
                mass_kg: nominal.mass_kg + added_mass_kg,
                inertia_kg_m2: nominal.inertia_kg_m2 * inertia_factor,
                ..*nominal
            })
    }
}

impl Fault {
    /// Whether the fault acts at `t_s`.
    pub fn is_active(&self, t_s: f64) -> bool {
        t_s >= self.start_s && t_s < self.end_s
    }

    /// The gust force at `t_s` (zero outside the window and for other kinds).
    pub fn gust_force_n(&self, t_s: f64) -> Vector3<f64> {
        match self.kind {
            FaultKind::WindGust { peak_force_n } if self.is_active(t_s) => {
                let phase = (t_s - self.start_s) / (self.end_s - self.start_s);
                peak_force_n * (0.5 * (1.0 - (std::f64::consts::TAU * phase).cos()))
            }
            _ => Vector3::zeros(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gust_profile_peaks_mid_window_and_vanishes_outside() {
        let f = Fault {
            drone: 0,
            start_s: 10.0,
            end_s: 12.0,
            kind: FaultKind::WindGust {
                peak_force_n: Vector3::new(1.0, 0.0, 0.0),
            },
        };
        assert!((f.gust_force_n(11.0).x - 1.0).abs() < 1e-12);
        assert!(f.gust_force_n(10.0).x.abs() < 1e-12);
        assert_eq!(f.gust_force_n(12.5), Vector3::zeros());
        assert_eq!(f.kind.label(), "wind-gust");
    }

    #[test]
    fn payloads_compound_and_the_lowest_rotor_limit_holds() {
        let nominal = VehicleParams {
            mass_kg: 0.4,
            inertia_kg_m2: nalgebra::Matrix3::from_diagonal(&Vector3::new(2e-3, 3e-3, 4e-3)),
            gravity_m_s2: 10.0,
            arm_length_m: 0.13,
            yaw_torque_per_thrust_m: 0.016,
            max_rotor_thrust_n: Some(2.0),
        };
        let mut plant = PlantFaults {
            payload: None,
            max_rotor_thrust_n: nominal.max_rotor_thrust_n,
        };
        assert_eq!(plant.plant_vehicle(&nominal), None);
        for kind in [
            FaultKind::Payload {
                added_mass_kg: 0.1,
                inertia_factor: 1.5,
            },
            FaultKind::Payload {
                added_mass_kg: 0.05,
                inertia_factor: 2.0,
            },
            FaultKind::RotorLimit {
                max_rotor_thrust_n: 1.2,
            },
            FaultKind::RotorLimit {
                max_rotor_thrust_n: 1.5,
            },
        ] {
            plant.add(&kind);
        }
        let v = plant.plant_vehicle(&nominal).unwrap();
        assert!((v.mass_kg - 0.55).abs() < 1e-12);
        assert!((v.inertia_kg_m2.m22 - 9e-3).abs() < 1e-15);
        assert_eq!(plant.max_rotor_thrust_n, Some(1.2));
        assert_eq!(
            FaultKind::<usize>::RotorLimit {
                max_rotor_thrust_n: 1.0
            }
            .label(),
            "rotor-limit"
        );
    }
}
