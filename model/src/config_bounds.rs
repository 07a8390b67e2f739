//! The documented range of every numeric config key, checked where the key is read (the error
//! names the key, the value and the range). The ranges are wide — they refuse what no flight can
//! have (NaN, infinities, negative rates, 1e300 gains), not unusual tuning.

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
/// `vehicle.max_rotor_thrust_n`, `faults[k].max_rotor_thrust_n`.
pub const ROTOR_THRUST_N: Bounds = Bounds::above(0.0, 10_000.0);
/// `faults[k].added_mass_kg` (a payload).
pub const ADDED_MASS_KG: Bounds = Bounds::closed(0.0, 100.0);
/// `faults[k].inertia_factor` (a payload: the plant's inertia × this).
pub const INERTIA_FACTOR: Bounds = Bounds::above(0.0, 100.0);
/// `vehicle.thrust_scale`: a drone that gets under half or over twice its commanded thrust
/// does not fly its firmware's loops.
pub const THRUST_SCALE: Bounds = Bounds::closed(0.5, 2.0);
/// `vehicle.linear_drag_n_s_m`.
pub const LINEAR_DRAG_N_S_M: Bounds = Bounds::closed(0.0, 100.0);
/// `sim.duration_s`: up to a day.
pub const SIM_DURATION_S: Bounds = Bounds::above(0.0, 86_400.0);
/// `sim.physics_rate_hz` (RK4 needs ≥ 500 Hz for the attitude loop's 20 rad/s).
pub const PHYSICS_RATE_HZ: Bounds = Bounds::closed(500.0, 100_000.0);
/// `twin.model_rate_hz`: the attitude model's substep rate.
pub const MODEL_RATE_HZ: Bounds = Bounds::closed(1.0, 20_000.0);
/// `twin.latency_s`, `mocap.latency_s`.
pub const LATENCY_S: Bounds = Bounds::closed(0.0, 1.0);
/// `twin.threshold_deg`.
pub const THRESHOLD_DEG: Bounds = Bounds::above(0.0, 90.0);
/// `twin.persistence_s`, `tracking_loss_s`, `disturbance_persistence_s`,
/// `disturbance_window_s`, `judge_agree_s`, `stale_input_s`; `faults[k].delay_s`.
pub const TWIN_DURATION_S: Bounds = Bounds::above(0.0, 60.0);
/// `twin.release_fraction`, `twin.judge_agree_fraction`.
pub const FRACTION: Bounds = Bounds::above(0.0, 1.0);
/// `twin.warmup_s`.
pub const WARMUP_S: Bounds = Bounds::closed(0.0, 60.0);
/// `twin.glitch_speed_m_s`: no drone moves at 1 km/s.
pub const GLITCH_SPEED_M_S: Bounds = Bounds::above(0.0, 1000.0);
/// `twin.glitch_min_jump_m`.
pub const GLITCH_MIN_JUMP_M: Bounds = Bounds::above(0.0, 100.0);
/// `twin.disturbance_threshold_n`.
pub const DISTURBANCE_THRESHOLD_N: Bounds = Bounds::above(0.0, 1000.0);
/// `twin.dropout_min_frames` (0 is read as 1).
pub const DROPOUT_MIN_FRAMES: u32 = 100_000;
/// `controller.m`, `k1`, `k2`, `eta2`, `inner_gain`, `rate_gain` (eqs. 15–16, 23, Table I;
/// the paper's gains are 0.1–10).
pub const CONTROLLER_GAIN: Bounds = Bounds::above(0.0, 1000.0);
/// `controller.eta1` (eq. 23; 0 turns the CNF's nonlinear part off).
pub const CONTROLLER_ETA1: Bounds = Bounds::closed(0.0, 1000.0);
/// `attitude.k1[i]`, `attitude.k2[i]` (eqs. 7–8), `altitude.k1`, `altitude.k2` (eqs. 9–11).
pub const LOOP_GAIN: Bounds = Bounds::above(0.0, 1000.0);
/// `altitude.bound_m_s2`: the altitude loop's acceleration bound.
pub const ALTITUDE_BOUND_M_S2: Bounds = Bounds::above(0.0, 100.0);
/// `estimator.velocity_cutoff_hz`, `attitude.derivative_cutoff_hz`,
/// `controller.feed_forward.lowpass_cutoff_hz`.
pub const CUTOFF_HZ: Bounds = Bounds::above(0.0, 10_000.0);
/// Every position and offset (`drones[k].offset_m`, `initial_position_m`,
/// `altitude.target_m`, the reference's points and centres): within 10 km of the origin.
pub const POSITION_M: Bounds = Bounds::closed(-10_000.0, 10_000.0);
/// `faults[k].peak_force_n[i]`.
pub const FORCE_N: Bounds = Bounds::closed(-1000.0, 1000.0);
/// `mocap.position_noise_m` (standard deviation).
pub const POSITION_NOISE_M: Bounds = Bounds::closed(0.0, 1.0);
/// `reference.noise_m`: the noise of a sampled table's positions, m (above 0, at most 1 m).
pub const TABLE_NOISE_M: Bounds = Bounds::above(0.0, 1.0);
/// `mocap.orientation_noise_deg` (standard deviation).
pub const ORIENTATION_NOISE_DEG: Bounds = Bounds::closed(0.0, 90.0);
/// `reference.radius_m`, `half_length_m`, `half_width_m`.
pub const REFERENCE_SIZE_M: Bounds = Bounds::above(0.0, 10_000.0);
/// `reference.speed_m_s`.
pub const REFERENCE_SPEED_M_S: Bounds = Bounds::above(0.0, 100.0);
/// `reference.phase_deg`.
pub const PHASE_DEG: Bounds = Bounds::closed(-360.0, 360.0);
/// Times in a flight: `reference.start_s`, `ramp_s`, `stop_s`, `times_s[k]`, the windows of
/// faults and mocap events (`start_s`, `end_s`, `time_s`): within a day.
pub const TIME_S: Bounds = Bounds::closed(0.0, 86_400.0);
/// `reference.start.offset_s`: the reference's time shift, up to a day either way.
pub const REFERENCE_OFFSET_S: Bounds = Bounds::closed(-86_400.0, 86_400.0);
/// `reference.period_s`, `ramp_down_s`, `segments[k].duration_s`.
pub const REFERENCE_DURATION_S: Bounds = Bounds::above(0.0, 86_400.0);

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
