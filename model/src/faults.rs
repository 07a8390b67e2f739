//! Faults injected into simulated drones, each active over a time window.

use nalgebra::Vector3;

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
}
