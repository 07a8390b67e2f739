//! Rigid-body quadrotor dynamics: translation with thrust along body z, full nonlinear rotation
//! J ω̇ = τ − ω × J ω, and the plant effects a twin would not know exactly (motor lag, drag,
//! external wrenches).

use nalgebra::{Matrix3, Quaternion, SVector, UnitQuaternion, Vector3};

use crate::integrate::rk4;

/// Physical parameters of one quadrotor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VehicleParams {
    /// Mass m, kg.
    pub mass_kg: f64,
    /// Inertia J in the body frame, kg·m².
    pub inertia_kg_m2: Matrix3<f64>,
    /// Gravity g, m/s² (the paper's simulations use 10).
    pub gravity_m_s2: f64,
    /// Distance from the centre to each rotor, m (X configuration).
    pub arm_length_m: f64,
    /// Yaw torque per newton of rotor thrust, m (rotor drag).
    pub yaw_torque_per_thrust_m: f64,
    /// The most thrust one rotor gives, N (`None`: unlimited); see [`crate::mixer`].
    pub max_rotor_thrust_n: Option<f64>,
}

impl VehicleParams {
    /// J⁻¹ (zero if J is singular, which validation rules out: J is a positive diagonal).
    pub fn inertia_inverse(&self) -> Matrix3<f64> {
        self.inertia_kg_m2
            .try_inverse()
            .unwrap_or_else(Matrix3::zeros)
    }
}

/// Effects of the real plant around the ideal rigid body.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantEffects {
    /// Time constant of the first-order lag from commanded to actual thrust and torque, s
    /// (0 = no lag).
    pub motor_time_constant_s: f64,
    /// Linear drag coefficient, N·s/m: F_drag = −c v in the world frame.
    pub linear_drag_n_s_m: f64,
    /// Collective thrust the drone gets per newton its firmware commands (1: as commanded).
    /// A payload Δm at the centre of mass that the firmware's m does not include acts as
    /// m/(m + Δm); so do a fleet's weaker propellers on the collective. Torques are not scaled.
    pub thrust_scale: f64,
}

impl Default for PlantEffects {
    /// No motor lag, no drag, thrust as commanded.
    fn default() -> Self {
        Self {
            motor_time_constant_s: 0.0,
            linear_drag_n_s_m: 0.0,
            thrust_scale: 1.0,
        }
    }
}

/// The state of one rigid body.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyState {
    /// Position in the world frame (Z up), m.
    pub position_m: Vector3<f64>,
    /// Velocity in the world frame, m/s.
    pub velocity_m_s: Vector3<f64>,
    /// Attitude: maps body vectors to world vectors.
    pub world_from_body: UnitQuaternion<f64>,
    /// Angular velocity in the body frame, rad/s.
    pub rate_in_body_rad_s: Vector3<f64>,
    /// Actual total thrust after the motor lag, N.
    pub thrust_n: f64,
    /// Actual body torque after the motor lag, N·m.
    pub torque_in_body_nm: Vector3<f64>,
}

impl BodyState {
    /// A body at rest at `position_m`, level, with the thrust that holds it (hover).
    pub fn hovering(position_m: Vector3<f64>, vehicle: &VehicleParams) -> Self {
        Self {
            position_m,
            velocity_m_s: Vector3::zeros(),
            world_from_body: UnitQuaternion::identity(),
            rate_in_body_rad_s: Vector3::zeros(),
            thrust_n: vehicle.mass_kg * vehicle.gravity_m_s2,
            torque_in_body_nm: Vector3::zeros(),
        }
    }
}

/// What acts on the body during one step (held constant over it).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Wrench {
    /// Commanded total thrust along body z, N.
    pub thrust_command_n: f64,
    /// Commanded body torque, N·m.
    pub torque_command_in_body_nm: Vector3<f64>,
    /// External force in the world frame (wind, contact), N.
    pub external_force_in_world_n: Vector3<f64>,
    /// External torque in the body frame, N·m.
    pub external_torque_in_body_nm: Vector3<f64>,
    /// Thrust removed after the lag (e.g. a failing motor), N.
    pub thrust_loss_n: f64,
}

const STATE_LEN: usize = 17;
type StateVector = SVector<f64, STATE_LEN>;

fn pack(s: &BodyState) -> StateVector {
    let q = s.world_from_body.quaternion();
    let mut x = StateVector::zeros();
    x.fixed_rows_mut::<3>(0).copy_from(&s.position_m);
    x.fixed_rows_mut::<3>(3).copy_from(&s.velocity_m_s);
    x[6] = q.w;
    x[7] = q.i;
    x[8] = q.j;
    x[9] = q.k;
    x.fixed_rows_mut::<3>(10).copy_from(&s.rate_in_body_rad_s);
    x[13] = s.thrust_n;
    x.fixed_rows_mut::<3>(14).copy_from(&s.torque_in_body_nm);
    x
}

fn unpack(x: &StateVector) -> BodyState {
    BodyState {
        position_m: x.fixed_rows::<3>(0).into(),
        velocity_m_s: x.fixed_rows::<3>(3).into(),
        world_from_body: UnitQuaternion::from_quaternion(Quaternion::new(x[6], x[7], x[8], x[9])),
        rate_in_body_rad_s: x.fixed_rows::<3>(10).into(),
        thrust_n: x[13],
        torque_in_body_nm: x.fixed_rows::<3>(14).into(),
    }
}

/// What the derivative needs, with the divisions done once per step.
struct StepConstants<'a> {
    inertia: &'a Matrix3<f64>,
    inertia_inv: &'a Matrix3<f64>,
    inv_mass: f64,
    gravity: f64,
    drag: f64,
    /// 1/τ of the motor lag, or `None` without lag.
    inv_lag: Option<f64>,
}

/// Time derivative of the packed state under `wrench`.
fn derivative(x: &StateVector, c: &StepConstants, wrench: &Wrench) -> StateVector {
    let (w, qi, qj, qk) = (x[6], x[7], x[8], x[9]);
    // RK4 stages leave the unit sphere slightly: use the normalized rotation.
    let inv_norm_sq = 1.0 / (w * w + qi * qi + qj * qj + qk * qk);
    let velocity: Vector3<f64> = x.fixed_rows::<3>(3).into();
    let omega: Vector3<f64> = x.fixed_rows::<3>(10).into();
    let (thrust, torque) = if c.inv_lag.is_some() {
        (x[13], x.fixed_rows::<3>(14).into())
    } else {
        (wrench.thrust_command_n, wrench.torque_command_in_body_nm)
    };
    let thrust_effective = (thrust - wrench.thrust_loss_n).max(0.0);
    // Body z axis in the world frame, R e3, from the quaternion directly.
    let body_z = Vector3::new(
        2.0 * (qi * qk + w * qj),
        2.0 * (qj * qk - w * qi),
        w * w - qi * qi - qj * qj + qk * qk,
    ) * inv_norm_sq;
    let force = body_z * thrust_effective - velocity * c.drag + wrench.external_force_in_world_n;
    let acceleration = force * c.inv_mass - Vector3::new(0.0, 0.0, c.gravity);
    let total_torque: Vector3<f64> = torque + wrench.external_torque_in_body_nm;
    let omega_dot = c.inertia_inv * (total_torque - omega.cross(&(c.inertia * omega)));
    // q̇ = ½ q ⊗ (0, ω)
    let q_dot =
        Quaternion::new(w, qi, qj, qk) * Quaternion::new(0.0, omega.x, omega.y, omega.z) * 0.5;

    let mut dx = StateVector::zeros();
    dx.fixed_rows_mut::<3>(0).copy_from(&velocity);
    dx.fixed_rows_mut::<3>(3).copy_from(&acceleration);
    dx[6] = q_dot.w;
    dx[7] = q_dot.i;
    dx[8] = q_dot.j;
    dx[9] = q_dot.k;
    dx.fixed_rows_mut::<3>(10).copy_from(&omega_dot);
    if let Some(inv_lag) = c.inv_lag {
        dx[13] = (wrench.thrust_command_n - x[13]) * inv_lag;
        let torque_now: Vector3<f64> = x.fixed_rows::<3>(14).into();
        dx.fixed_rows_mut::<3>(14)
            .copy_from(&((wrench.torque_command_in_body_nm - torque_now) * inv_lag));
    }
    dx
}

/// m v, by components when m is diagonal (J and J⁻¹ are: the zero products add nothing, so
/// the result is the full product's, bit for bit), else the full product.
#[inline(always)]
pub(crate) fn mul_maybe_diagonal(m: &Matrix3<f64>, v: &Vector3<f64>) -> Vector3<f64> {
    let off_diagonal_zero = m.m12 == 0.0
        && m.m13 == 0.0
        && m.m21 == 0.0
        && m.m23 == 0.0
        && m.m31 == 0.0
        && m.m32 == 0.0;
    if off_diagonal_zero {
        Vector3::new(m.m11 * v.x, m.m22 * v.y, m.m33 * v.z)
    } else {
        m * v
    }
}

/// Body angular acceleration J⁻¹(τ − ω × Jω) for a torque applied without lag.
pub fn angular_acceleration(
    inertia: &Matrix3<f64>,
    rate_in_body_rad_s: &Vector3<f64>,
    torque_in_body_nm: &Vector3<f64>,
) -> Vector3<f64> {
    let inv = inertia.try_inverse().unwrap_or_else(Matrix3::zeros);
    inv * (torque_in_body_nm - rate_in_body_rad_s.cross(&(inertia * rate_in_body_rad_s)))
}

/// Advances `state` by `dt_s` with RK4, holding `wrench` constant.
pub fn step(
    state: &BodyState,
    vehicle: &VehicleParams,
    plant: &PlantEffects,
    wrench: &Wrench,
    dt_s: f64,
) -> BodyState {
    step_with_inverse(
        state,
        vehicle,
        &vehicle.inertia_inverse(),
        plant,
        wrench,
        dt_s,
    )
}

/// [`step`] with J⁻¹ computed once by the caller.
pub fn step_with_inverse(
    state: &BodyState,
    vehicle: &VehicleParams,
    inertia_inv: &Matrix3<f64>,
    plant: &PlantEffects,
    wrench: &Wrench,
    dt_s: f64,
) -> BodyState {
    let x = pack(state);
    let constants = StepConstants {
        inertia: &vehicle.inertia_kg_m2,
        inertia_inv,
        inv_mass: 1.0 / vehicle.mass_kg,
        gravity: vehicle.gravity_m_s2,
        drag: plant.linear_drag_n_s_m,
        inv_lag: (plant.motor_time_constant_s > 0.0).then(|| 1.0 / plant.motor_time_constant_s),
    };
    let next = rk4(&x, dt_s, |x| derivative(x, &constants, wrench));
    let mut out = unpack(&next);
    if plant.motor_time_constant_s <= 0.0 {
        out.thrust_n = wrench.thrust_command_n;
        out.torque_in_body_nm = wrench.torque_command_in_body_nm;
    }
    out
}

/// The rotational part of a [`BodyState`]: what the attitude depends on. Neither translation
/// nor thrust enters the rotational dynamics, so stepping this alone gives the rotation a full
/// [`step`] would (same operations, same rounding) at about half the cost.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RotationState {
    /// Attitude: maps body vectors to world vectors.
    pub world_from_body: UnitQuaternion<f64>,
    /// Angular velocity in the body frame, rad/s.
    pub rate_in_body_rad_s: Vector3<f64>,
    /// Actual body torque after the motor lag, N·m.
    pub torque_in_body_nm: Vector3<f64>,
}

impl RotationState {
    /// At rest in `world_from_body`, no torque.
    pub fn at_rest(world_from_body: UnitQuaternion<f64>) -> Self {
        Self {
            world_from_body,
            rate_in_body_rad_s: Vector3::zeros(),
            torque_in_body_nm: Vector3::zeros(),
        }
    }
}

/// The time derivative of a [`RotationState`]'s quaternion, rate and lagged torque.
#[derive(Clone, Copy)]
struct RotationRate {
    q: Quaternion<f64>,
    omega: Vector3<f64>,
    torque: Vector3<f64>,
}

/// The rotational rows of `derivative`, in the same order of operations.
#[inline(always)]
fn rotation_derivative(
    inertia: &Matrix3<f64>,
    inertia_inv: &Matrix3<f64>,
    inv_lag: Option<f64>,
    command: &Vector3<f64>,
    q: &Quaternion<f64>,
    omega: &Vector3<f64>,
    torque: &Vector3<f64>,
) -> RotationRate {
    let applied = if inv_lag.is_some() { *torque } else { *command };
    let total_torque = applied + Vector3::zeros();
    let omega_dot = mul_maybe_diagonal(
        inertia_inv,
        &(total_torque - omega.cross(&mul_maybe_diagonal(inertia, omega))),
    );
    // q ⊗ (0, ω) · ½, the quaternion product less its zero terms (the same sums otherwise).
    let q_dot = Quaternion::new(
        -q.i * omega.x - q.j * omega.y - q.k * omega.z,
        q.w * omega.x + q.j * omega.z - q.k * omega.y,
        q.w * omega.y - q.i * omega.z + q.k * omega.x,
        q.w * omega.z + q.i * omega.y - q.j * omega.x,
    ) * 0.5;
    RotationRate {
        q: q_dot,
        omega: omega_dot,
        torque: match inv_lag {
            Some(inv_lag) => (command - torque) * inv_lag,
            None => Vector3::zeros(),
        },
    }
}

/// Advances the rotation of a body under `torque_command_in_body_nm` (no external torque) by
/// `dt_s` with RK4, like [`step_with_inverse`] does for the whole state: the same operations on
/// the same components, written on the parts instead of a packed vector (about twice as fast).
pub fn step_rotation(
    state: &RotationState,
    inertia: &Matrix3<f64>,
    inertia_inv: &Matrix3<f64>,
    plant: &PlantEffects,
    torque_command_in_body_nm: &Vector3<f64>,
    dt_s: f64,
) -> RotationState {
    let lag = plant.motor_time_constant_s > 0.0;
    let inv_lag = 1.0 / plant.motor_time_constant_s;
    let inv_lag = lag.then_some(inv_lag);
    let command = torque_command_in_body_nm;
    // Plain calls rather than closures, so that the four stages inline.
    let q0 = *state.world_from_body.quaternion();
    let (w0, t0) = (state.rate_in_body_rad_s, state.torque_in_body_nm);
    let k1 = rotation_derivative(inertia, inertia_inv, inv_lag, command, &q0, &w0, &t0);
    let h = dt_s / 2.0;
    let k2 = rotation_derivative(
        inertia,
        inertia_inv,
        inv_lag,
        command,
        &(q0 + k1.q * h),
        &(w0 + k1.omega * h),
        &(t0 + k1.torque * h),
    );
    let k3 = rotation_derivative(
        inertia,
        inertia_inv,
        inv_lag,
        command,
        &(q0 + k2.q * h),
        &(w0 + k2.omega * h),
        &(t0 + k2.torque * h),
    );
    let k4 = rotation_derivative(
        inertia,
        inertia_inv,
        inv_lag,
        command,
        &(q0 + k3.q * dt_s),
        &(w0 + k3.omega * dt_s),
        &(t0 + k3.torque * dt_s),
    );
    let sixth = dt_s / 6.0;
    let q = q0 + (k1.q + k2.q * 2.0 + k3.q * 2.0 + k4.q) * sixth;
    RotationState {
        world_from_body: UnitQuaternion::from_quaternion(q),
        rate_in_body_rad_s: w0 + (k1.omega + k2.omega * 2.0 + k3.omega * 2.0 + k4.omega) * sixth,
        torque_in_body_nm: if lag {
            t0 + (k1.torque + k2.torque * 2.0 + k3.torque * 2.0 + k4.torque) * sixth
        } else {
            *command
        },
    }
}

/// Position of rotor `motor` (1–4) in the body frame: X configuration, 1 front-left,
/// 2 rear-left, 3 rear-right, 4 front-right; odd rotors spin counter-clockwise.
pub fn rotor_position_in_body(vehicle: &VehicleParams, motor: u8) -> Vector3<f64> {
    let a = vehicle.arm_length_m * std::f64::consts::FRAC_1_SQRT_2;
    match motor {
        1 => Vector3::new(a, a, 0.0),
        2 => Vector3::new(-a, a, 0.0),
        3 => Vector3::new(-a, -a, 0.0),
        _ => Vector3::new(a, -a, 0.0),
    }
}

/// Thrust and body torque disturbance when rotor `motor` loses `loss_fraction` of its share
/// (a quarter) of the total thrust `thrust_n`: the lost lift at the rotor's arm gives a roll and
/// pitch torque, and the missing rotor drag a yaw torque.
pub fn motor_loss_disturbance(
    vehicle: &VehicleParams,
    motor: u8,
    loss_fraction: f64,
    thrust_n: f64,
) -> (f64, Vector3<f64>) {
    let lost = loss_fraction * thrust_n / 4.0;
    let arm = rotor_position_in_body(vehicle, motor);
    let mut torque = arm.cross(&Vector3::new(0.0, 0.0, -lost));
    // A counter-clockwise rotor (seen from above) pushes the body clockwise: losing it adds +yaw.
    let spin = if motor % 2 == 1 { 1.0 } else { -1.0 };
    torque.z = spin * vehicle.yaw_torque_per_thrust_m * lost;
    (lost, torque)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn vehicle() -> VehicleParams {
        VehicleParams {
            mass_kg: 0.45,
            inertia_kg_m2: Matrix3::from_diagonal(&Vector3::new(2.4e-3, 2.9e-3, 4.8e-3)),
            gravity_m_s2: 10.0,
            arm_length_m: 0.13,
            yaw_torque_per_thrust_m: 0.016,
            max_rotor_thrust_n: None,
        }
    }

    #[test]
    fn hover_is_an_equilibrium() {
        let v = vehicle();
        let plant = PlantEffects {
            motor_time_constant_s: 0.02,
            linear_drag_n_s_m: 0.1,
            ..PlantEffects::default()
        };
        let s0 = BodyState::hovering(Vector3::new(1.0, 2.0, 1.0), &v);
        let wrench = Wrench {
            thrust_command_n: v.mass_kg * v.gravity_m_s2,
            ..Default::default()
        };
        let mut s = s0;
        for _ in 0..10_000 {
            s = step(&s, &v, &plant, &wrench, 1e-3);
        }
        assert!((s.position_m - s0.position_m).norm() < 1e-9);
        assert!(s.velocity_m_s.norm() < 1e-9);
        assert!(s.world_from_body.angle() < 1e-12);
    }

    #[test]
    fn free_fall_and_tilted_thrust() {
        let v = vehicle();
        let plant = PlantEffects::default();
        let mut s = BodyState::hovering(Vector3::zeros(), &v);
        s.world_from_body = UnitQuaternion::from_euler_angles(0.0, 0.3, 0.0);
        let thrust = v.mass_kg * v.gravity_m_s2 / 0.3f64.cos();
        let wrench = Wrench {
            thrust_command_n: thrust,
            ..Default::default()
        };
        let s1 = step(&s, &v, &plant, &wrench, 0.01);
        // Positive pitch accelerates towards +x with g·tanθ and holds altitude.
        let ax = s1.velocity_m_s.x / 0.01;
        assert!((ax - 10.0 * 0.3f64.tan()).abs() < 1e-9, "{ax}");
        assert!(s1.velocity_m_s.z.abs() < 1e-12);
    }

    #[test]
    fn torque_free_rotation_conserves_angular_momentum() {
        let v = vehicle();
        let mut s = BodyState::hovering(Vector3::zeros(), &v);
        s.rate_in_body_rad_s = Vector3::new(1.0, 2.0, 3.0);
        let plant = PlantEffects::default();
        let wrench = Wrench::default();
        let momentum = |s: &BodyState| s.world_from_body * (v.inertia_kg_m2 * s.rate_in_body_rad_s);
        let h0 = momentum(&s);
        for _ in 0..2000 {
            s = step(&s, &v, &plant, &wrench, 1e-3);
        }
        assert!((momentum(&s) - h0).norm() < 1e-9 * h0.norm().max(1.0) * 1e3);
    }

    #[test]
    fn motor_loss_torque_points_down_the_failed_arm() {
        let v = vehicle();
        // Losing front-left rotor 1 (at +x, +y) drops that corner.
        let (lost, torque) = motor_loss_disturbance(&v, 1, 0.5, 4.0);
        assert!((lost - 0.5).abs() < 1e-15);
        let a = 0.13 * std::f64::consts::FRAC_1_SQRT_2;
        // r × (0,0,−lost) = (−r_y·lost, r_x·lost, 0)
        assert!((torque.x + a * lost).abs() < 1e-15 && (torque.y - a * lost).abs() < 1e-15);
        assert!(torque.z > 0.0);
    }

    #[test]
    fn motor_lag_is_first_order() {
        let v = vehicle();
        let plant = PlantEffects {
            motor_time_constant_s: 0.05,
            linear_drag_n_s_m: 0.0,
            ..PlantEffects::default()
        };
        let mut s = BodyState::hovering(Vector3::zeros(), &v);
        s.thrust_n = 0.0;
        let wrench = Wrench {
            thrust_command_n: 1.0,
            ..Default::default()
        };
        for _ in 0..50 {
            s = step(&s, &v, &plant, &wrench, 1e-3);
        }
        assert!(
            (s.thrust_n - (1.0 - (-1.0f64).exp())).abs() < 1e-6,
            "{}",
            s.thrust_n
        );
    }

    #[test]
    fn rotation_step_gives_the_full_step_rotation_exactly() {
        let v = vehicle();
        let inverse = v.inertia_inverse();
        for lag_s in [0.0, 0.02] {
            let plant = PlantEffects {
                motor_time_constant_s: lag_s,
                linear_drag_n_s_m: 0.1,
                ..PlantEffects::default()
            };
            let mut full = BodyState::hovering(Vector3::new(1.0, 2.0, 1.0), &v);
            full.world_from_body = UnitQuaternion::from_euler_angles(0.2, -0.3, 1.0);
            full.rate_in_body_rad_s = Vector3::new(0.5, -1.0, 0.3);
            let mut rotation = RotationState {
                world_from_body: full.world_from_body,
                rate_in_body_rad_s: full.rate_in_body_rad_s,
                torque_in_body_nm: full.torque_in_body_nm,
            };
            for k in 0..500 {
                let wrench = Wrench {
                    thrust_command_n: 4.0 + 0.001 * f64::from(k),
                    torque_command_in_body_nm: Vector3::new(1e-3, -2e-3, 5e-4)
                        * (f64::from(k) * 0.01).sin(),
                    ..Default::default()
                };
                full = step_with_inverse(&full, &v, &inverse, &plant, &wrench, 1e-3);
                rotation = step_rotation(
                    &rotation,
                    &v.inertia_kg_m2,
                    &inverse,
                    &plant,
                    &wrench.torque_command_in_body_nm,
                    1e-3,
                );
            }
            assert_eq!(rotation.world_from_body, full.world_from_body);
            assert_eq!(rotation.rate_in_body_rad_s, full.rate_in_body_rad_s);
            assert_eq!(rotation.torque_in_body_nm, full.torque_in_body_nm);
        }
    }
}
