//! Deterministic fixed-step integration.

use nalgebra::SVector;

/// One classic fourth-order Runge–Kutta step of ẋ = f(x) over `dt_s`.
///
/// Inputs held constant over the step (zero-order hold) belong inside `f`.
pub fn rk4<const N: usize>(
    x: &SVector<f64, N>,
    dt_s: f64,
    f: impl Fn(&SVector<f64, N>) -> SVector<f64, N>,
) -> SVector<f64, N> {
    let k1 = f(x);
    let k2 = f(&(x + k1 * (dt_s / 2.0)));
    let k3 = f(&(x + k2 * (dt_s / 2.0)));
    let k4 = f(&(x + k3 * dt_s));
    x + (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (dt_s / 6.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector2;

    #[test]
    fn harmonic_oscillator_error_is_fourth_order() {
        let f = |x: &Vector2<f64>| Vector2::new(x.y, -x.x);
        let run = |dt: f64| {
            let steps = (1.0 / dt).round() as usize;
            let mut x = Vector2::new(1.0, 0.0);
            for _ in 0..steps {
                x = rk4(&x, dt, f);
            }
            (x - Vector2::new(1f64.cos(), -1f64.sin())).norm()
        };
        let ratio = run(0.02) / run(0.01);
        // Halving the step divides the global error by 2⁴.
        assert!((ratio - 16.0).abs() < 1.0, "{ratio}");
    }
}
