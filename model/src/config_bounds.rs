//! The documented range of every physical numeric config key, checked where the key is read
//! (the error names the key, the value and the range). Gains and other keys not listed here
//! are `(0, ∞)` or `[0, ∞)` as their section says.

use crate::error::Bounds;

/// `vehicle.mass_kg`: a 10 g micro drone to a 100 kg heavy lifter.
pub const MASS_KG: Bounds = Bounds::closed(0.01, 100.0);
/// `vehicle.inertia_kg_m2[i]` (each principal moment; they must also satisfy the triangle
/// inequality of a rigid body, J_a ≤ J_b + J_c).
pub const INERTIA_KG_M2: Bounds = Bounds::closed(1e-7, 100.0);
/// `vehicle.gravity_m_s2`: from the Moon's 1.6 to well past Jupiter's 25.
pub const GRAVITY_M_S2: Bounds = Bounds::closed(1.0, 30.0);
/// `vehicle.arm_length_m`.
pub const ARM_LENGTH_M: Bounds = Bounds::closed(0.01, 5.0);
/// `vehicle.yaw_torque_per_thrust_m`.
pub const YAW_TORQUE_PER_THRUST_M: Bounds = Bounds::closed(0.0, 1.0);
/// `vehicle.motor_time_constant_s`.
pub const MOTOR_TIME_CONSTANT_S: Bounds = Bounds::closed(0.0, 1.0);
/// `vehicle.linear_drag_n_s_m`.
pub const LINEAR_DRAG_N_S_M: Bounds = Bounds::closed(0.0, 100.0);
/// `sim.duration_s`: up to a day.
pub const SIM_DURATION_S: Bounds = Bounds::above(0.0, 86_400.0);
/// `sim.physics_rate_hz` (RK4 needs ≥ 500 Hz for the attitude loop's 20 rad/s).
pub const PHYSICS_RATE_HZ: Bounds = Bounds::closed(500.0, 100_000.0);
/// `twin.model_rate_hz`: the attitude model's substep rate.
pub const MODEL_RATE_HZ: Bounds = Bounds::closed(1.0, 20_000.0);
/// `twin.latency_s`.
pub const LATENCY_S: Bounds = Bounds::closed(0.0, 1.0);
/// `twin.threshold_deg`.
pub const THRESHOLD_DEG: Bounds = Bounds::above(0.0, 90.0);
/// `twin.persistence_s`, `twin.tracking_loss_s`, `twin.disturbance_persistence_s`,
/// `twin.disturbance_window_s`.
pub const TWIN_DURATION_S: Bounds = Bounds::above(0.0, 60.0);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bounds_name_the_key_value_and_range() {
        assert_eq!(MASS_KG.check("vehicle.mass_kg", 0.42), Ok(0.42));
        let e = MASS_KG
            .check("vehicle.mass_kg", 1e308)
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("vehicle.mass_kg = 1000"), "{e}");
        assert!(e.ends_with(": must be in [0.01, 100]"), "{e}");
        let e = MODEL_RATE_HZ
            .check("twin.model_rate_hz", 1e9)
            .unwrap_err()
            .to_string();
        assert_eq!(e, "twin.model_rate_hz = 1000000000: must be in [1, 20000]");
        assert!(THRESHOLD_DEG.check("twin.threshold_deg", 0.0).is_err());
        assert!(LATENCY_S.check("twin.latency_s", 0.0).is_ok());
        assert!(MASS_KG.check("vehicle.mass_kg", f64::NAN).is_err());
    }

    #[test]
    fn an_implausible_vehicle_is_refused_naming_the_key() {
        use crate::scenario::VehicleConfig;
        let heavy = VehicleConfig {
            mass_kg: 1e308,
            ..VehicleConfig::default()
        };
        let e = heavy.resolve().unwrap_err().to_string();
        assert!(e.starts_with("vehicle.mass_kg = "), "{e}");
        // No rigid body has J_z > J_x + J_y.
        let flat = VehicleConfig {
            inertia_kg_m2: [1e-3, 1e-3, 3e-3],
            ..VehicleConfig::default()
        };
        let e = flat.resolve().unwrap_err().to_string();
        assert!(
            e.contains("vehicle.inertia_kg_m2[2]") && e.contains("rigid body"),
            "{e}"
        );
        assert!(VehicleConfig::default().resolve().is_ok());
    }
}
