//! Attitude: ZYX Euler helpers, the desired-attitude map (eq. 12) and the attitude controller
//! (eqs. 7 and 8).
//!
//! Θ = (φ, θ, ψ) = (roll, pitch, yaw), ZYX convention: world_from_body = Rz(ψ) Ry(θ) Rx(φ).
//! Body x forward, y left, z up; a positive pitch tilts the thrust towards +x.

use nalgebra::{Matrix3, UnitQuaternion, Vector2, Vector3};

/// ZYX Euler angles (φ, θ, ψ) of an attitude, radians: φ = atan2(R32, R33),
/// θ = asin(−R31), ψ = atan2(R21, R11), from the rotation matrix elements of the quaternion.
pub fn euler_zyx(world_from_body: &UnitQuaternion<f64>) -> Vector3<f64> {
    let q = world_from_body.quaternion();
    let (w, x, y, z) = (q.w, q.i, q.j, q.k);
    let r11 = w * w + x * x - y * y - z * z;
    let r21 = 2.0 * (x * y + w * z);
    let r31 = 2.0 * (x * z - w * y);
    let r32 = 2.0 * (y * z + w * x);
    let r33 = w * w - x * x - y * y + z * z;
    Vector3::new(
        r32.atan2(r33),
        (-r31).clamp(-1.0, 1.0).asin(),
        r21.atan2(r11),
    )
}

/// The attitude of ZYX Euler angles (φ, θ, ψ).
pub fn from_euler_zyx(rpy: &Vector3<f64>) -> UnitQuaternion<f64> {
    UnitQuaternion::from_euler_angles(rpy.x, rpy.y, rpy.z)
}

/// The trigonometry of an attitude's ZYX Euler angles, computed once per step and shared by
/// T_i, T_i⁻¹, T̃_i and the thrust of eq. (9).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EulerTrig {
    /// (φ, θ, ψ), rad.
    pub rpy: Vector3<f64>,
    sin_roll: f64,
    cos_roll: f64,
    sin_pitch: f64,
    cos_pitch: f64,
}

impl EulerTrig {
    /// From the angles (φ, θ, ψ).
    pub fn from_rpy(rpy: &Vector3<f64>) -> Self {
        let (sin_roll, cos_roll) = rpy.x.sin_cos();
        let (sin_pitch, cos_pitch) = rpy.y.sin_cos();
        Self {
            rpy: *rpy,
            sin_roll,
            cos_roll,
            sin_pitch,
            cos_pitch,
        }
    }

    /// From an attitude: the angles, and their sines and cosines read off the rotation matrix's
    /// last row (−sin θ, sin φ cos θ, cos φ cos θ) instead of calling sin and cos again. The
    /// angles are those of [`euler_zyx`], bit for bit, from the same matrix elements.
    #[inline]
    pub fn from_attitude(world_from_body: &UnitQuaternion<f64>) -> Self {
        let q = world_from_body.quaternion();
        let (w, x, y, z) = (q.w, q.i, q.j, q.k);
        let r11 = w * w + x * x - y * y - z * z;
        let r21 = 2.0 * (x * y + w * z);
        let r31 = 2.0 * (x * z - w * y);
        let r32 = 2.0 * (y * z + w * x);
        let r33 = w * w - x * x - y * y + z * z;
        let sin_pitch = (-r31).clamp(-1.0, 1.0);
        let rpy = Vector3::new(r32.atan2(r33), sin_pitch.asin(), r21.atan2(r11));
        let cos_pitch = (1.0 - sin_pitch * sin_pitch).sqrt();
        if cos_pitch < 1e-9 {
            return Self::from_rpy(&rpy);
        }
        Self {
            rpy,
            sin_roll: r32 / cos_pitch,
            cos_roll: r33 / cos_pitch,
            sin_pitch,
            cos_pitch,
        }
    }

    /// cos θ cos φ, the tilt factor of eq. (9).
    pub fn tilt_cos(&self) -> f64 {
        self.cos_pitch * self.cos_roll
    }

    /// T_i of eq. (7): maps Euler rates Θ̇ to the body angular velocity ω = T Θ̇.
    pub fn t(&self) -> Matrix3<f64> {
        let (sp, cp, st, ct) = (self.sin_roll, self.cos_roll, self.sin_pitch, self.cos_pitch);
        Matrix3::new(1.0, 0.0, -st, 0.0, cp, ct * sp, 0.0, -sp, ct * cp)
    }

    /// T_i⁻¹: Θ̇ = T⁻¹ ω (singular at θ = ±90°).
    pub fn t_inverse(&self) -> Matrix3<f64> {
        let (sp, cp, st, ct) = (self.sin_roll, self.cos_roll, self.sin_pitch, self.cos_pitch);
        let tt = st / ct;
        Matrix3::new(1.0, sp * tt, cp * tt, 0.0, cp, -sp, 0.0, sp / ct, cp / ct)
    }

    /// Θ̇ = T⁻¹ ω: [`Self::t_inverse`] applied to the body rate without forming the matrix
    /// (the same products and sums, in the same order, less the zero terms).
    #[inline]
    pub fn euler_rate(&self, rate_in_body_rad_s: &Vector3<f64>) -> Vector3<f64> {
        let (sp, cp, st, ct) = (self.sin_roll, self.cos_roll, self.sin_pitch, self.cos_pitch);
        let tt = st / ct;
        let w = rate_in_body_rad_s;
        Vector3::new(
            w.x + (sp * tt) * w.y + (cp * tt) * w.z,
            cp * w.y - sp * w.z,
            (sp / ct) * w.y + (cp / ct) * w.z,
        )
    }

    /// T v without forming the matrix (as [`Self::euler_rate`]).
    #[inline]
    fn t_times(&self, v: &Vector3<f64>) -> Vector3<f64> {
        let (sp, cp, st, ct) = (self.sin_roll, self.cos_roll, self.sin_pitch, self.cos_pitch);
        Vector3::new(
            v.x - st * v.z,
            cp * v.y + (ct * sp) * v.z,
            -sp * v.y + (ct * cp) * v.z,
        )
    }

    /// T̃ v without forming the matrix (as [`Self::euler_rate`]).
    #[inline]
    fn t_tilde_times(&self, v: &Vector3<f64>) -> Vector3<f64> {
        let (st, ct) = (self.sin_pitch, self.cos_pitch);
        let tt = st / ct;
        Vector3::new(
            tt * v.x + (ct + tt * st) * v.z,
            -ct * v.y,
            (1.0 / ct) * v.x + tt * v.z,
        )
    }

    /// T̃_i of eq. (7), the Coriolis-like term of the Euler kinematics.
    pub fn t_tilde(&self) -> Matrix3<f64> {
        let (st, ct) = (self.sin_pitch, self.cos_pitch);
        let tt = st / ct;
        Matrix3::new(tt, 0.0, ct + tt * st, 0.0, -ct, 0.0, 1.0 / ct, 0.0, tt)
    }
}

/// T_i of eq. (7): maps Euler rates Θ̇ to the body angular velocity ω = T Θ̇.
pub fn euler_rate_to_body_rate(rpy: &Vector3<f64>) -> Matrix3<f64> {
    EulerTrig::from_rpy(rpy).t()
}

/// T_i⁻¹: maps the body angular velocity to Euler rates, Θ̇ = T⁻¹ ω (singular at θ = ±90°).
pub fn body_rate_to_euler_rate(rpy: &Vector3<f64>) -> Matrix3<f64> {
    EulerTrig::from_rpy(rpy).t_inverse()
}

/// T̃_i of eq. (7), the Coriolis-like term of the Euler kinematics.
pub fn t_tilde(rpy: &Vector3<f64>) -> Matrix3<f64> {
    EulerTrig::from_rpy(rpy).t_tilde()
}

/// Desired attitude of eq. (12), exact (no small-angle approximation), from the formation
/// commands u^X, u^Y (m/s²) and gravity g: θ^d = atan(u^X/g), φ^d = atan(−u^Y cos θ^d / g),
/// ψ^d = 0. Returned as (φ^d, θ^d, ψ^d).
pub fn desired_attitude(u_m_s2: &Vector2<f64>, gravity_m_s2: f64) -> Vector3<f64> {
    let pitch = (u_m_s2.x / gravity_m_s2).atan();
    let roll = (-u_m_s2.y * pitch.cos() / gravity_m_s2).atan();
    Vector3::new(roll, pitch, 0.0)
}

/// Gains of the attitude loop of eq. (8).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AttitudeGains {
    /// Diagonal of k1Θ (roll, pitch, yaw).
    pub k1: Vector3<f64>,
    /// Diagonal of k2Θ (roll, pitch, yaw).
    pub k2: Vector3<f64>,
    /// Time-scale parameter ε ∈ (0, 1].
    pub epsilon: f64,
}

/// A desired attitude with the derivatives eq. (8) needs.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct DesiredAttitude {
    /// Θ^d, radians.
    pub angle_rad: Vector3<f64>,
    /// Θ̇^d, rad/s.
    pub rate_rad_s: Vector3<f64>,
    /// Θ̈^d, rad/s².
    pub accel_rad_s2: Vector3<f64>,
}

/// Virtual input τ̄ = Θ̈^d − (k2Θ/ε)(Θ̇ − Θ̇^d) − (k1Θ/ε²)(Θ − Θ^d), eq. (8).
///
/// The yaw error is wrapped to (−π, π] so that a yaw near ±π does not command a full turn.
pub fn virtual_input(
    gains: &AttitudeGains,
    rpy: &Vector3<f64>,
    rpy_rate: &Vector3<f64>,
    desired: &DesiredAttitude,
) -> Vector3<f64> {
    let mut error = rpy - desired.angle_rad;
    error.z = wrap_angle(error.z);
    let eps = gains.epsilon;
    desired.accel_rad_s2
        - (gains.k2 / eps).component_mul(&(rpy_rate - desired.rate_rad_s))
        - (gains.k1 / (eps * eps)).component_mul(&error)
}

/// Body torque of eq. (7): τ = J T τ̄ − J T T̃ [φ̇θ̇, φ̇ψ̇, θ̇ψ̇]ᵀ − Sᵀ(T Θ̇) J T Θ̇.
///
/// With the vehicle's true inertia this makes the closed loop Θ̈ = τ̄ exactly.
pub fn torque(
    inertia: &Matrix3<f64>,
    rpy: &Vector3<f64>,
    rpy_rate: &Vector3<f64>,
    tau_bar: &Vector3<f64>,
) -> Vector3<f64> {
    torque_with(inertia, &EulerTrig::from_rpy(rpy), rpy_rate, tau_bar)
}

/// [`torque`] with the attitude's trigonometry already computed.
#[inline]
pub fn torque_with(
    inertia: &Matrix3<f64>,
    trig: &EulerTrig,
    rpy_rate: &Vector3<f64>,
    tau_bar: &Vector3<f64>,
) -> Vector3<f64> {
    let products = Vector3::new(
        rpy_rate.x * rpy_rate.y,
        rpy_rate.x * rpy_rate.z,
        rpy_rate.y * rpy_rate.z,
    );
    let omega = trig.t_times(rpy_rate);
    // −Sᵀ(ω) Jω = ω × Jω.
    let j = |v: &Vector3<f64>| crate::dynamics::mul_maybe_diagonal(inertia, v);
    j(&trig.t_times(&(tau_bar - trig.t_tilde_times(&products)))) + omega.cross(&j(&omega))
}

/// One step of a drone's attitude loop, eqs. (7)–(8), as its firmware runs it: the commanded
/// Θ^d through the derivative `filter` (Θ̇^d, Θ̈^d), the virtual input τ̄ of eq. (8) from the
/// attitude `world_from_body` and body rate, and the body torque τ of eq. (7) for the nominal
/// `inertia`. The simulator and the twin's attitude model both step with this; the attitude's
/// trigonometry comes back too (the thrust's tilt compensation, eq. 9, uses it).
pub fn attitude_loop_step(
    gains: &AttitudeGains,
    inertia: &Matrix3<f64>,
    filter: &mut DesiredAttitudeFilter,
    world_from_body: &UnitQuaternion<f64>,
    rate_in_body_rad_s: &Vector3<f64>,
    desired_rpy_rad: &Vector3<f64>,
    dt_s: f64,
) -> (Vector3<f64>, EulerTrig) {
    let trig = EulerTrig::from_attitude(world_from_body);
    let rpy_rate = trig.euler_rate(rate_in_body_rad_s);
    let desired = filter.update(desired_rpy_rad, dt_s);
    let tau_bar = virtual_input(gains, &trig.rpy, &rpy_rate, &desired);
    (torque_with(inertia, &trig, &rpy_rate, &tau_bar), trig)
}

/// Wraps an angle to (−π, π].
pub fn wrap_angle(a: f64) -> f64 {
    let two_pi = std::f64::consts::TAU;
    let w = a.rem_euclid(two_pi);
    if w > std::f64::consts::PI {
        w - two_pi
    } else {
        w
    }
}

/// How the firmware forms Θ̇^d and Θ̈^d for eq. (8) (the paper does not say; ERRATA 5).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum DesiredDerivatives {
    /// Θ̇^d = Θ̈^d = 0.
    Zero,
    /// A command filter: a critically damped second-order filter of Θ^d with natural frequency
    /// 2π·`cutoff_hz`, ÿ = ω²(Θ^d − y) − 2ω ẏ, stepped by semi-implicit Euler at the
    /// attitude-loop rate; eq. (8) tracks its output y with ẏ and ÿ as Θ̇^d and Θ̈^d. Using the
    /// filtered angle with its own derivatives keeps the reference consistent (an unfiltered
    /// angle with filtered derivatives would kick Θ̈^d by ω² on every step of Θ^d).
    Filtered {
        /// Natural frequency of the filter, Hz.
        cutoff_hz: f64,
    },
}

/// State of the desired-attitude derivative source (one per drone).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DesiredAttitudeFilter {
    mode: DesiredDerivatives,
    angle: Option<Vector3<f64>>,
    rate: Vector3<f64>,
}

impl DesiredAttitudeFilter {
    /// A filter in `mode`, empty until the first sample.
    pub fn new(mode: DesiredDerivatives) -> Self {
        Self {
            mode,
            angle: None,
            rate: Vector3::zeros(),
        }
    }

    /// Feeds Θ^d for an attitude-loop step of `dt_s` and returns Θ^d with its derivatives.
    pub fn update(&mut self, desired_rad: &Vector3<f64>, dt_s: f64) -> DesiredAttitude {
        match self.mode {
            DesiredDerivatives::Zero => DesiredAttitude {
                angle_rad: *desired_rad,
                ..Default::default()
            },
            DesiredDerivatives::Filtered { cutoff_hz } => {
                let w = std::f64::consts::TAU * cutoff_hz;
                let y = *self.angle.get_or_insert(*desired_rad);
                let accel = (desired_rad - y) * (w * w) - self.rate * (2.0 * w);
                self.rate += accel * dt_s;
                let angle = y + self.rate * dt_s;
                self.angle = Some(angle);
                DesiredAttitude {
                    angle_rad: angle,
                    rate_rad_s: self.rate,
                    accel_rad_s2: accel,
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn trig_from_attitude_matches_trig_from_angles() {
        let rpy = Vector3::new(0.4, -0.7, 2.5);
        let a = EulerTrig::from_attitude(&from_euler_zyx(&rpy));
        let b = EulerTrig::from_rpy(&rpy);
        assert!((a.t() - b.t()).norm() < 1e-12);
        assert!((a.t_tilde() - b.t_tilde()).norm() < 1e-12);
        assert!((a.tilt_cos() - 0.4f64.cos() * 0.7f64.cos()).abs() < 1e-12);
    }

    /// The matrix-free forms are the matrix products bit for bit (the simulator's golden
    /// digest depends on it).
    #[test]
    fn matrix_free_products_equal_the_matrix_forms_bitwise() {
        let mut seed = 0x2545_f491_4f6c_dd1du64;
        let mut next = || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        let diagonal = Matrix3::from_diagonal(&Vector3::new(2.2e-3, 2.9e-3, 4.8e-3));
        let full = Matrix3::new(2.2e-3, 1e-5, -2e-5, 1e-5, 2.9e-3, 3e-5, -2e-5, 3e-5, 4.8e-3);
        for _ in 0..2000 {
            let rpy = Vector3::new(1.5 * next(), 1.4 * next(), 3.1 * next());
            let q = from_euler_zyx(&rpy);
            let trig = EulerTrig::from_attitude(&q);
            assert_eq!(trig.rpy, euler_zyx(&q));
            let omega = Vector3::new(next(), next(), next()) * 5.0;
            let rate = trig.euler_rate(&omega);
            assert_eq!(rate, trig.t_inverse() * omega);
            let tau_bar = Vector3::new(next(), next(), next()) * 50.0;
            for inertia in [diagonal, full] {
                let products = Vector3::new(rate.x * rate.y, rate.x * rate.z, rate.y * rate.z);
                let t = trig.t();
                let w = t * rate;
                let by_matrices =
                    inertia * (t * (tau_bar - trig.t_tilde() * products)) + w.cross(&(inertia * w));
                assert_eq!(torque_with(&inertia, &trig, &rate, &tau_bar), by_matrices);
            }
        }
    }

    #[test]
    fn euler_angles_round_trip_and_match_nalgebra() {
        for rpy in [
            Vector3::new(0.3, -0.2, 2.9),
            Vector3::new(-1.2, 1.1, -0.4),
            Vector3::zeros(),
        ] {
            let q = from_euler_zyx(&rpy);
            assert!((euler_zyx(&q) - rpy).norm() < 1e-12);
            let (r, p, y) = q.euler_angles();
            assert!((euler_zyx(&q) - Vector3::new(r, p, y)).norm() < 1e-12);
        }
    }

    #[test]
    fn t_and_its_inverse() {
        let rpy = Vector3::new(0.3, -0.25, 1.2);
        let product = euler_rate_to_body_rate(&rpy) * body_rate_to_euler_rate(&rpy);
        assert!((product - Matrix3::identity()).norm() < 1e-12);
    }

    #[test]
    fn t_maps_euler_rates_to_body_rates_like_quaternion_differentiation() {
        // ω from finite differences of the rotation must equal T Θ̇.
        let rpy = Vector3::new(0.2, 0.35, -0.7);
        let rate = Vector3::new(0.5, -0.3, 0.9);
        let h = 1e-6;
        let q0 = from_euler_zyx(&(rpy - rate * h));
        let q1 = from_euler_zyx(&(rpy + rate * h));
        let omega_body = (q0.inverse() * q1).scaled_axis() / (2.0 * h);
        assert!((omega_body - euler_rate_to_body_rate(&rpy) * rate).norm() < 1e-6);
    }

    #[test]
    fn desired_attitude_by_hand_and_exact() {
        let g = 10.0;
        let u = Vector2::new(3.6, -2.0);
        let d = desired_attitude(&u, g);
        assert!((d.y - (0.36f64).atan()).abs() < 1e-15);
        assert!((d.x - (2.0 * (0.36f64).atan().cos() / g).atan()).abs() < 1e-15);
        // Exactness: thrust g/(cosθ cosφ) along body z gives horizontal acceleration u.
        let body_z = from_euler_zyx(&d) * Vector3::z();
        let acc = body_z * (g / (d.x.cos() * d.y.cos()));
        assert!((acc.x - u.x).abs() < 1e-12 && (acc.y - u.y).abs() < 1e-12);
        assert!((acc.z - g).abs() < 1e-12);
    }

    #[test]
    fn virtual_input_by_hand() {
        let gains = AttitudeGains {
            k1: Vector3::new(1.0, 2.0, 3.0),
            k2: Vector3::new(0.5, 0.5, 1.0),
            epsilon: 0.5,
        };
        let desired = DesiredAttitude {
            angle_rad: Vector3::new(0.1, 0.0, 0.0),
            rate_rad_s: Vector3::zeros(),
            accel_rad_s2: Vector3::new(0.0, 1.0, 0.0),
        };
        let tb = virtual_input(
            &gains,
            &Vector3::new(0.0, 0.1, 0.0),
            &Vector3::new(0.2, 0.0, 0.0),
            &desired,
        );
        // roll: −(0.5/0.5)·0.2 − (1/0.25)·(−0.1) = 0.2; pitch: 1 − (2/0.25)·0.1 = 0.2; yaw 0.
        assert!((tb - Vector3::new(0.2, 0.2, 0.0)).norm() < 1e-14, "{tb}");
    }

    #[test]
    fn wrap_angle_range() {
        assert!((wrap_angle(3.0 * std::f64::consts::PI) - std::f64::consts::PI).abs() < 1e-12);
        assert!((wrap_angle(-0.5) + 0.5).abs() < 1e-15);
        assert!((wrap_angle(7.0) - (7.0 - std::f64::consts::TAU)).abs() < 1e-12);
    }

    #[test]
    fn filtered_derivatives_track_a_ramp() {
        let mut f = DesiredAttitudeFilter::new(DesiredDerivatives::Filtered { cutoff_hz: 5.0 });
        let dt = 1e-3;
        let mut out = DesiredAttitude::default();
        for k in 0..3000 {
            let angle = Vector3::new(0.0, 0.2 * k as f64 * dt, 0.0);
            out = f.update(&angle, dt);
        }
        assert!((out.rate_rad_s.y - 0.2).abs() < 1e-3, "{}", out.rate_rad_s);
        assert!(out.accel_rad_s2.y.abs() < 1e-2);
        // The filtered angle lags the ramp by 2/ω (critically damped): 0.2 · 2/(2π·5) rad.
        let lag = 0.2 * 2999.0 * dt - out.angle_rad.y;
        assert!(
            (lag - 0.2 * 2.0 / (std::f64::consts::TAU * 5.0)).abs() < 1e-3,
            "{lag}"
        );
        let mut zero = DesiredAttitudeFilter::new(DesiredDerivatives::Zero);
        assert_eq!(
            zero.update(&Vector3::new(0.1, 0.2, 0.0), dt).rate_rad_s,
            Vector3::zeros()
        );
    }
}
