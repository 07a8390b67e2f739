//! Altitude control: thrust (eq. 9), the saturated altitude controller (eq. 10) and σ_b (eq. 11).

/// Standard saturation σ_b(a) = sgn(a) min{b, |a|}, eq. (11).
pub fn saturate(a: f64, b: f64) -> f64 {
    a.clamp(-b, b)
}

/// Gains and set-point of the altitude controller of eq. (10).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AltitudeController {
    /// Position gain k1Z, 1/s².
    pub k1: f64,
    /// Rate gain k2Z, 1/s.
    pub k2: f64,
    /// Saturation bound b of σ_b, m/s² (the paper selects b = 1).
    pub bound_m_s2: f64,
    /// Desired altitude Z^d, metres.
    pub target_m: f64,
}

impl AltitudeController {
    /// u^Z = σ_b(−k2Z Ż − k1Z (Z − Z^d)), eq. (10).
    pub fn command(&self, z_m: f64, z_rate_m_s: f64) -> f64 {
        saturate(
            -self.k2 * z_rate_m_s - self.k1 * (z_m - self.target_m),
            self.bound_m_s2,
        )
    }
}

/// Total thrust F = (m g + m u^Z) / (cos θ cos φ), eq. (9), in newtons.
///
/// The tilt compensation is limited to 80° so that a tumbling vehicle gets a finite command.
pub fn thrust(
    mass_kg: f64,
    gravity_m_s2: f64,
    u_z_m_s2: f64,
    roll_rad: f64,
    pitch_rad: f64,
) -> f64 {
    thrust_with_tilt(
        mass_kg,
        gravity_m_s2,
        u_z_m_s2,
        pitch_rad.cos() * roll_rad.cos(),
    )
}

/// Thrust of eq. (9), [`thrust`], from the tilt factor cos θ cos φ directly.
pub fn thrust_with_tilt(mass_kg: f64, gravity_m_s2: f64, u_z_m_s2: f64, tilt_cos: f64) -> f64 {
    // cos 80°: beyond that tilt the compensation is held.
    const MIN_TILT_COS: f64 = 0.173_648_177_666_930_4;
    mass_kg * (gravity_m_s2 + u_z_m_s2) / tilt_cos.max(MIN_TILT_COS)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn saturation_eq11() {
        assert!((saturate(0.4, 1.0) - 0.4).abs() < 1e-15);
        assert!((saturate(-3.0, 1.0) + 1.0).abs() < 1e-15);
        assert!((saturate(2.0, 1.0) - 1.0).abs() < 1e-15);
    }

    #[test]
    fn altitude_command_by_hand() {
        let c = AltitudeController {
            k1: 2.0,
            k2: 3.0,
            bound_m_s2: 1.0,
            target_m: 1.0,
        };
        // −3·0.1 − 2·(0.8 − 1) = 0.1
        assert!((c.command(0.8, 0.1) - 0.1).abs() < 1e-15);
        assert!((c.command(0.0, 0.0) - 1.0).abs() < 1e-15);
    }

    #[test]
    fn thrust_compensates_tilt_eq9() {
        let (m, g) = (0.5, 10.0);
        let (roll, pitch) = (10f64.to_radians(), 20f64.to_radians());
        let f = thrust(m, g, 0.0, roll, pitch);
        // The vertical component of the thrust equals the weight.
        assert!((f * pitch.cos() * roll.cos() - m * g).abs() < 1e-12);
        assert!((thrust(m, g, 0.5, 0.0, 0.0) - 5.25).abs() < 1e-12);
    }
}
