//! Whether the flights can identify the inertia ratio J_zz/J_xx, with the reason and numbers.
//!
//! J enters the gyroscopic term ω×Jω of eq. 7. The attitude law of eq. 7 computes its torque
//! with the same J the rigid body has (the twin's attitude model, like the firmware, cancels
//! ω×Jω with its own J), so the closed loop Θ̈ = τ̄ does not depend on J except through the
//! motor lag, which delays the cancelling torque: a drone's J then acts only as τ_m · d/dt of
//! (ω×Jω)/J, which needs yaw rate together with roll or pitch rate. The ratio is left at the
//! prior with the numbers that say how much the flight excited it.

use nalgebra::Vector3;

use super::fit::Sample;
use super::recorded::RecordedFlight;

/// Yaw rate a flight must reach for the gyroscopic term to show at all, rad/s.
pub const MIN_YAW_RATE_RAD_S: f64 = 0.5;

/// The largest |yaw rate| (rad/s) and |roll or pitch rate × yaw rate| (rad²/s²) over the
/// samples, from the measured attitudes of consecutive frames.
pub fn excitation(flights: &[RecordedFlight], samples: &[Sample]) -> (f64, f64) {
    let (mut yaw, mut product) = (0.0_f64, 0.0_f64);
    for s in samples {
        let Some(rate) = body_rate(&flights[s.flight], s.drone, s.frame) else {
            continue;
        };
        yaw = yaw.max(rate.z.abs());
        product = product.max((rate.x * rate.z).abs().max((rate.y * rate.z).abs()));
    }
    (yaw, product)
}

/// The body rate of `drone` between frame `k` and the next, rad/s, when both are measured.
fn body_rate(flight: &RecordedFlight, drone: usize, k: usize) -> Option<Vector3<f64>> {
    let (a, b) = (flight.frames.get(k)?, flight.frames.get(k + 1)?);
    let dt = b.time_s - a.time_s;
    let (pa, pb) = (a.poses[drone].as_ref()?, b.poses[drone].as_ref()?);
    (dt > 0.0).then(|| (pa.world_from_body.inverse() * pb.world_from_body).scaled_axis() / dt)
}

/// Why the inertia ratio is left at its prior, with the flight's excitation.
pub fn note(flights: &[RecordedFlight], samples: &[Sample]) -> String {
    let (yaw, product) = excitation(flights, samples);
    let cancelled = "eq. 7's torque cancels ω×Jω with the same J, so J reaches the prediction \
                     only through the motor lag";
    if yaw < MIN_YAW_RATE_RAD_S {
        format!(
            "inertia ratio not identifiable from this flight: the yaw rate stayed under \
             {MIN_YAW_RATE_RAD_S} rad/s (largest {yaw:.3} rad/s; largest |roll or pitch rate × \
             yaw rate| {product:.4} rad²/s²), and {cancelled}: kept at the prior"
        )
    } else {
        format!(
            "inertia ratio not identifiable from this flight: it turns (yaw rate up to {yaw:.2} \
             rad/s, |roll or pitch rate × yaw rate| up to {product:.3} rad²/s²), but \
             {cancelled}: kept at the prior"
        )
    }
}
