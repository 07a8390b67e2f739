//! Speed profiles of the analytic references: a phase φ(t) that ramps its rate up from rest to
//! a cruise rate ω, and optionally back down to rest, where it is held.

/// The smooth step s(τ) of a speed ramp on [0, 1], s(0) = 0, s(1) = 1.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SpeedProfile {
    /// s = 3τ² − 2τ³: zero acceleration at both ends, so r̈ is continuous (jerk is not).
    Cubic,
    /// s = 10τ³ − 15τ⁴ + 6τ⁵: zero acceleration and jerk at both ends.
    #[default]
    Quintic,
}

impl SpeedProfile {
    /// The name used in config files.
    pub fn name(self) -> &'static str {
        match self {
            Self::Cubic => "cubic",
            Self::Quintic => "quintic",
        }
    }

    /// From a config name (`"cubic"`, `"quintic"`).
    pub fn from_name(name: &str) -> Option<Self> {
        match name {
            "cubic" => Some(Self::Cubic),
            "quintic" => Some(Self::Quintic),
            _ => None,
        }
    }

    /// s(τ), s′(τ), s″(τ) (per unit τ), τ clamped to [0, 1].
    pub fn step(self, tau: f64) -> (f64, f64, f64) {
        let t = tau.clamp(0.0, 1.0);
        let t2 = t * t;
        match self {
            Self::Cubic => (t2 * (3.0 - 2.0 * t), 6.0 * t * (1.0 - t), 6.0 - 12.0 * t),
            Self::Quintic => {
                let t3 = t2 * t;
                (
                    t3 * (10.0 - 15.0 * t + 6.0 * t2),
                    30.0 * t2 * (1.0 - 2.0 * t + t2),
                    60.0 * t * (1.0 - 3.0 * t + 2.0 * t2),
                )
            }
        }
    }

    /// ∫₀^τ s(σ) dσ for τ ∈ [0, 1] (= 1/2 at τ = 1 for both profiles).
    pub fn integral(self, tau: f64) -> f64 {
        let t = tau.clamp(0.0, 1.0);
        match self {
            Self::Cubic => t * t * t * (1.0 - 0.5 * t),
            Self::Quintic => {
                let t4 = t * t * t * t;
                t4 * (2.5 - 3.0 * t + t * t)
            }
        }
    }
}

/// The ramp-down at the end of a motion: the rate falls from ω to 0 over `ramp_down_s` from
/// `stop_s`, and the phase is held from then on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stop {
    /// Time at which the ramp-down starts, s (reference time, like `start_s`).
    pub stop_s: f64,
    /// Duration of the ramp-down, s (> 0).
    pub ramp_down_s: f64,
}

/// A phase φ(t) run at rate ω after a ramp-up, optionally followed by a ramp-down and hold.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PhaseProfile {
    /// Cruise rate ω, rad/s.
    pub omega_rad_s: f64,
    /// Ramp-up duration T, s (0 = start at full rate).
    pub ramp_s: f64,
    /// Start of the motion, s; the phase is 0 before it.
    pub start_s: f64,
    /// The shape of both ramps.
    pub profile: SpeedProfile,
    /// The ramp-down, if the motion ends (`stop_s` ≥ `start_s` + `ramp_s`).
    pub stop: Option<Stop>,
}

impl PhaseProfile {
    /// φ, φ̇, φ̈ at `t_s`.
    pub fn phase(&self, t_s: f64) -> (f64, f64, f64) {
        if let Some(stop) = self.stop
            && t_s >= stop.stop_s
        {
            let (phi_stop, _, _) = self.running(stop.stop_s);
            let omega = self.omega_rad_s;
            let big_t = stop.ramp_down_s;
            let u = t_s - stop.stop_s;
            if u >= big_t {
                return (phi_stop + omega * big_t * 0.5, 0.0, 0.0);
            }
            // Rate ω (1 − s(u/T)): the ramp-up mirrored.
            let tau = u / big_t;
            let (s, ds, _) = self.profile.step(tau);
            return (
                phi_stop + omega * big_t * (tau - self.profile.integral(tau)),
                omega * (1.0 - s),
                -omega * ds / big_t,
            );
        }
        self.running(t_s)
    }

    /// The phase of the ramp-up and cruise (no stop).
    fn running(&self, t_s: f64) -> (f64, f64, f64) {
        let omega = self.omega_rad_s;
        let ramp_s = self.ramp_s;
        let t = (t_s - self.start_s).max(0.0);
        // Phase φ(t), angular rate φ̇ = ω s(t/T), angular acceleration φ̈ = ω s′/T.
        if ramp_s <= 0.0 {
            (omega * t, omega, 0.0)
        } else if t < ramp_s {
            let tau = t / ramp_s;
            let (s, ds, _) = self.profile.step(tau);
            (
                omega * ramp_s * self.profile.integral(tau),
                omega * s,
                omega * ds / ramp_s,
            )
        } else {
            (omega * (ramp_s / 2.0 + (t - ramp_s)), omega, 0.0)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn steps_and_integrals_agree_with_their_derivatives() {
        for profile in [SpeedProfile::Cubic, SpeedProfile::Quintic] {
            let h = 1e-6;
            for k in 1..20 {
                let tau = k as f64 / 20.0;
                let (s, ds, dds) = profile.step(tau);
                let (sp, dsp, _) = profile.step(tau + h);
                let (sm, dsm, _) = profile.step(tau - h);
                assert!(((sp - sm) / (2.0 * h) - ds).abs() < 1e-6, "{profile:?}");
                assert!(((dsp - dsm) / (2.0 * h) - dds).abs() < 1e-5, "{profile:?}");
                let di = (profile.integral(tau + h) - profile.integral(tau - h)) / (2.0 * h);
                assert!((di - s).abs() < 1e-6, "{profile:?}");
            }
            assert!((profile.step(1.0).0 - 1.0).abs() < 1e-15);
            assert!((profile.integral(1.0) - 0.5).abs() < 1e-15);
            // Zero acceleration at both ends: r̈ continuous where the ramps join the cruise.
            assert!(profile.step(0.0).1.abs() < 1e-15 && profile.step(1.0).1.abs() < 1e-15);
        }
    }

    #[test]
    fn ramp_down_is_continuous_and_holds() {
        for profile in [SpeedProfile::Cubic, SpeedProfile::Quintic] {
            let p = PhaseProfile {
                omega_rad_s: 1.35,
                ramp_s: 3.0,
                start_s: 1.0,
                profile,
                stop: Some(Stop {
                    stop_s: 10.0,
                    ramp_down_s: 2.5,
                }),
            };
            for t in [10.0, 12.5] {
                let (a, b) = (p.phase(t - 1e-9), p.phase(t + 1e-9));
                assert!((a.0 - b.0).abs() < 1e-8 && (a.1 - b.1).abs() < 1e-8, "{t}");
                assert!((a.2 - b.2).abs() < 1e-6, "{t}: {a:?} {b:?}");
            }
            let held = p.phase(20.0);
            assert_eq!((held.1, held.2), (0.0, 0.0));
            // Travelled: ω (T_up/2 + cruise + T_down/2).
            let expected = 1.35 * (1.5 + (10.0 - 4.0) + 1.25);
            assert!((held.0 - expected).abs() < 1e-12, "{held:?}");
        }
    }
}
