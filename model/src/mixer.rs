//! The mixer: collective thrust and body torque → the four rotor thrusts of the frame
//! ([`crate::dynamics::rotor_position_in_body`]), and back, with each rotor clamped to what it
//! can give (`[vehicle] max_rotor_thrust_n`, or a `rotor-limit` fault).
//!
//! Allocation: rotor k at r_k in the body frame with thrust f_k along body z gives the torque
//! r_k × (0, 0, f_k) = (r_k,y f_k, −r_k,x f_k) and, from its drag, the yaw torque −s_k c f_k
//! (s_k = +1 for the counter-clockwise odd rotors, c = `yaw_torque_per_thrust_m`), so
//! (T, τ) = M f with M's column k = (1, r_k,y, −r_k,x, −s_k c). The commanded (T, τ) is
//! allocated with M's (pseudo-)inverse, every f_k is clamped to [0, max], and the rotors
//! deliver M f_clamped: a saturated rotor takes thrust and torque away together, as on a real
//! vehicle whose mixer does not prioritize.

use nalgebra::{Matrix4, Vector3, Vector4};

use crate::dynamics::{VehicleParams, rotor_position_in_body};

/// M of the module doc: (T, τ) = M (f_1 … f_4).
pub fn allocation_matrix(vehicle: &VehicleParams) -> Matrix4<f64> {
    let mut m = Matrix4::zeros();
    for k in 1..=4u8 {
        let r = rotor_position_in_body(vehicle, k);
        let spin = if k % 2 == 1 { 1.0 } else { -1.0 };
        let column = Vector4::new(1.0, r.y, -r.x, -spin * vehicle.yaw_torque_per_thrust_m);
        m.set_column(usize::from(k - 1), &column);
    }
    m
}

/// The mixer of one vehicle: M and the inverse that allocates with it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mixer {
    forward: Matrix4<f64>,
    /// M⁻¹ (the pseudo-inverse where c = 0 leaves yaw unreachable).
    allocate: Matrix4<f64>,
}

/// What the rotors deliver of a command.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Delivered {
    /// Collective thrust, N.
    pub thrust_n: f64,
    /// Body torque, N·m.
    pub torque_in_body_nm: Vector3<f64>,
    /// Whether a rotor was asked for more than its limit (or less than nothing).
    pub saturated: bool,
    /// The largest rotor thrust the command asked for, N.
    pub peak_rotor_thrust_n: f64,
}

impl Mixer {
    /// For `vehicle`'s frame geometry and rotor drag.
    pub fn new(vehicle: &VehicleParams) -> Self {
        let forward = allocation_matrix(vehicle);
        let allocate = forward
            .try_inverse()
            .or_else(|| forward.pseudo_inverse(1e-12).ok())
            .unwrap_or_else(Matrix4::zeros);
        Self { forward, allocate }
    }

    /// The four rotor thrusts that give `thrust_n` and `torque_in_body_nm`, N.
    pub fn rotor_thrusts_n(&self, thrust_n: f64, torque_in_body_nm: &Vector3<f64>) -> Vector4<f64> {
        let t = torque_in_body_nm;
        self.allocate * Vector4::new(thrust_n, t.x, t.y, t.z)
    }

    /// What rotors limited to `max_rotor_thrust_n` each deliver of the command.
    pub fn deliver(
        &self,
        thrust_n: f64,
        torque_in_body_nm: &Vector3<f64>,
        max_rotor_thrust_n: f64,
    ) -> Delivered {
        let asked = self.rotor_thrusts_n(thrust_n, torque_in_body_nm);
        let clamped = asked.map(|f| f.clamp(0.0, max_rotor_thrust_n));
        let given = self.forward * clamped;
        Delivered {
            thrust_n: given[0],
            torque_in_body_nm: Vector3::new(given[1], given[2], given[3]),
            saturated: clamped != asked,
            peak_rotor_thrust_n: asked.max(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn vehicle() -> VehicleParams {
        crate::scenario::VehicleConfig::default().resolve().unwrap()
    }

    #[test]
    fn allocation_inverts_the_mixer_and_agrees_with_a_rotor_loss() {
        let v = vehicle();
        let mixer = Mixer::new(&v);
        let torque = Vector3::new(0.01, -0.02, 0.003);
        let f = mixer.rotor_thrusts_n(4.2, &torque);
        let back = allocation_matrix(&v) * f;
        assert!((back - Vector4::new(4.2, 0.01, -0.02, 0.003)).norm() < 1e-12);
        // Hover: a quarter of the weight each.
        let hover = mixer.rotor_thrusts_n(4.2, &Vector3::zeros());
        assert!(hover.iter().all(|f| (f - 1.05).abs() < 1e-12), "{hover}");
        // Taking thrust off rotor 1 gives the torque motor_loss_disturbance says.
        let (lost, disturbance) = crate::dynamics::motor_loss_disturbance(&v, 1, 0.5, 4.2);
        let lost_torque = allocation_matrix(&v) * Vector4::new(-lost, 0.0, 0.0, 0.0);
        let expected = Vector4::new(-lost, disturbance.x, disturbance.y, disturbance.z);
        assert!((lost_torque - expected).norm() < 1e-15, "{lost_torque}");
    }

    #[test]
    fn clamped_rotors_deliver_less_and_say_so() {
        let mixer = Mixer::new(&vehicle());
        let torque = Vector3::new(0.02, 0.0, 0.0);
        let free = mixer.deliver(4.2, &torque, 10.0);
        assert!(!free.saturated);
        assert!((free.thrust_n - 4.2).abs() < 1e-12);
        assert!((free.torque_in_body_nm - torque).norm() < 1e-12);
        // +roll asks the left rotors (1, 2: +y) for more: at 1.1 N they stop short.
        let limited = mixer.deliver(4.2, &torque, 1.1);
        assert!(limited.saturated);
        assert!(limited.peak_rotor_thrust_n > 1.1);
        // Rotors 1, 2 stop at 1.1 N, 3, 4 still give 1.05 N − δ: less roll and less thrust.
        let a = 0.13 * std::f64::consts::FRAC_1_SQRT_2;
        let low = 1.05 - torque.x / (4.0 * a);
        let roll = a * (2.0 * 1.1 - 2.0 * low);
        assert!(
            (limited.torque_in_body_nm.x - roll).abs() < 1e-12,
            "{limited:?}"
        );
        assert!(roll < torque.x);
        assert!((limited.thrust_n - (2.2 + 2.0 * low)).abs() < 1e-12);
        // No rotor pulls: a negative thrust is clamped to 0.
        let down = mixer.deliver(-1.0, &Vector3::zeros(), 10.0);
        assert!(down.saturated && down.thrust_n == 0.0);
    }

    #[test]
    fn a_frame_without_rotor_drag_still_allocates_roll_pitch_and_thrust() {
        let v = VehicleParams {
            yaw_torque_per_thrust_m: 0.0,
            ..vehicle()
        };
        let mixer = Mixer::new(&v);
        let d = mixer.deliver(4.0, &Vector3::new(0.01, 0.02, 0.0), 10.0);
        assert!((d.thrust_n - 4.0).abs() < 1e-9 && (d.torque_in_body_nm.y - 0.02).abs() < 1e-9);
    }
}
