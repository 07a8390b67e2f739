//! Velocity estimation from mocap positions, as a drone (and the twin) does it.

use nalgebra::Vector3;

/// First-order low-pass of the finite-difference velocity of successive mocap positions.
///
/// v_raw = (p_k − p_{k−1}) / (t_k − t_{k−1}); v ← v + α (v_raw − v), α = dt / (τ + dt),
/// τ = 1/(2π f_c), so irregular frame spacing (dropouts, jitter) is handled. The first sample
/// gives zero velocity. A sample whose time does not advance is ignored and counted.
#[derive(Debug, Clone, PartialEq)]
pub struct VelocityEstimator {
    cutoff_hz: f64,
    last: Option<(f64, Vector3<f64>)>,
    velocity_m_s: Vector3<f64>,
    non_advancing: u64,
}

impl VelocityEstimator {
    /// An estimator with low-pass cut-off `cutoff_hz`.
    pub fn new(cutoff_hz: f64) -> Self {
        Self {
            cutoff_hz,
            last: None,
            velocity_m_s: Vector3::zeros(),
            non_advancing: 0,
        }
    }

    /// Feeds the position `position_m` measured at `t_s`; returns the velocity estimate.
    pub fn update(&mut self, t_s: f64, position_m: Vector3<f64>) -> Vector3<f64> {
        match self.last {
            None => self.last = Some((t_s, position_m)),
            Some((t_prev, p_prev)) => {
                let dt = t_s - t_prev;
                if dt.is_nan() || dt <= 0.0 {
                    self.non_advancing += 1;
                    return self.velocity_m_s;
                }
                let raw = (position_m - p_prev) / dt;
                let tau = 1.0 / (std::f64::consts::TAU * self.cutoff_hz);
                let alpha = dt / (tau + dt);
                self.velocity_m_s += (raw - self.velocity_m_s) * alpha;
                self.last = Some((t_s, position_m));
            }
        }
        self.velocity_m_s
    }

    /// Restarts the estimate from the position `position_m` measured at `t_s` and the velocity
    /// `velocity_m_s` (a second twin started from a perturbed state, see the twin's judging).
    pub fn restart(&mut self, t_s: f64, position_m: Vector3<f64>, velocity_m_s: Vector3<f64>) {
        self.last = Some((t_s, position_m));
        self.velocity_m_s = velocity_m_s;
    }

    /// The latest velocity estimate, m/s.
    pub fn velocity_m_s(&self) -> Vector3<f64> {
        self.velocity_m_s
    }

    /// The latest position fed, if any.
    pub fn position_m(&self) -> Option<Vector3<f64>> {
        self.last.map(|(_, p)| p)
    }

    /// How many samples were ignored because their time did not advance.
    pub fn non_advancing_samples(&self) -> u64 {
        self.non_advancing
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn constant_velocity_is_recovered_at_any_rate() {
        for rate in [120.0, 240.0, 360.0] {
            let mut est = VelocityEstimator::new(20.0);
            let v = Vector3::new(1.0, -2.0, 0.5);
            for k in 0..200 {
                let t = k as f64 / rate;
                est.update(t, v * t);
            }
            assert!((est.velocity_m_s() - v).norm() < 1e-9, "rate {rate}");
        }
    }

    #[test]
    fn repeated_timestamp_is_ignored_and_counted() {
        let mut est = VelocityEstimator::new(20.0);
        est.update(0.0, Vector3::zeros());
        let v1 = est.update(0.01, Vector3::new(0.01, 0.0, 0.0));
        let v2 = est.update(0.01, Vector3::new(5.0, 0.0, 0.0));
        assert_eq!(v1, v2);
        assert_eq!(est.non_advancing_samples(), 1);
    }
}
