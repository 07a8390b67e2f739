//! The plant hypotheses: a payload (inertia and mass grown) and actuator saturation (rotors at
//! their limit).
//!
//! - **Payload**: the plant's inertia × a fitted factor f (LM on ln f), the attitude loop keeping
//!   the nominal one. From roll and pitch alone this is a gain degradation by 1/f (J f ω̇ = τ is
//!   J ω̇ = τ/f); what tells them apart is the mass a payload adds, which the disturbance
//!   estimate sees as a downward force: Δm = −F_z/g averaged over the window. A payload is
//!   plausible only with Δm ≥ 5 % of the vehicle's mass and 1.05 ≤ f ≤ 1 + Δm (2 l)²/J_xy (the
//!   most a mass Δm within two arm lengths l of the centre can add), and then ranks before a
//!   gain degradation that explains the attitude as well (within 2 %).
//! - **Saturation**: the model's commanded thrust (eq. 9 at the model's tilt) and torque through
//!   the mixer, every rotor clamped at the limit — `[vehicle] max_rotor_thrust_n` when given,
//!   else fitted: a grid over [1.02 × the hover share, the largest rotor thrust the model asks
//!   for], refined by LM. Reported only when a rotor is at the limit in ≥ 5 % of the window,
//!   it explains ≥ 5 % of the residual, and the thrust the clamp takes is seen missing in the
//!   disturbance estimate (its mean at most 2 × the missing thrust seen + 0.05 N).

use super::Explanation;
use super::hypotheses::least_squares;
use crate::engine::attitude_model::{PlantChange, SaturationCount};
use quadtwin_model::dynamics::VehicleParams;

use super::DiagnosisFrame;

/// A payload's added mass must be at least this fraction of the vehicle's.
const MIN_ADDED_MASS_FRACTION: f64 = 0.05;
/// A payload's inertia factor must be at least this.
const MIN_INERTIA_FACTOR: f64 = 1.05;
/// A payload lies within this many arm lengths of the centre.
const PAYLOAD_REACH_ARMS: f64 = 2.0;
/// A saturation must hold a rotor at its limit for at least this fraction of the window.
const MIN_SATURATED_FRACTION: f64 = 0.05;
/// The lowest limit fitted, × the hover share m g / 4 (below it the drone could not fly).
const LIMIT_MARGIN: f64 = 1.02;
/// Limits tried before the LM refines the best.
const LIMIT_GRID: usize = 8;
/// A saturation's mean thrust deficit must be seen in the disturbance estimate: at most this
/// much more than the missing thrust seen, plus [`DEFICIT_NOISE_N`].
const DEFICIT_SEEN: f64 = 2.0;
/// The disturbance estimate's noise on a window's mean vertical force, N.
const DEFICIT_NOISE_N: f64 = 0.05;
/// A saturation must explain at least this fraction of the residual.
const MIN_SATURATION_EXPLAINED: f64 = 0.05;
/// A payload ranks before a gain degradation that explains at most this much more.
const PAYLOAD_TIE: f64 = 0.02;

/// The model's residuals under a plant change.
pub(super) type Run<'a> = dyn Fn(&PlantChange) -> Option<Vec<f64>> + 'a;
/// The model's residuals and saturation under a plant change.
pub(super) type RunSaturating<'a> =
    dyn Fn(&PlantChange) -> Option<(Vec<f64>, SaturationCount)> + 'a;

/// The payload hypothesis fitted over the window's `frames`.
pub(super) fn payload(
    vehicle: &VehicleParams,
    frames: &[DiagnosisFrame],
    run: &Run<'_>,
    explained: &dyn Fn(f64) -> f64,
) -> (Explanation, PlantChange) {
    let change = |x: &[f64]| PlantChange {
        inertia_factor: x[0].exp(),
        ..PlantChange::NONE
    };
    let (x, cost) = least_squares(&[0.0], &|x| run(&change(x)));
    let explanation = Explanation {
        inertia_factor: Some(x[0].exp()),
        added_mass_kg: Some(added_mass_kg(vehicle, frames)),
        ..Explanation::new("payload", explained(cost))
    };
    (explanation, change(&x))
}

/// The mass the disturbance estimate says was added: −F_z/g over the frames, kg (F_z its part
/// along body z: the drone's own thrust law holds the altitude, so T ≈ (m + Δm) g, and the
/// estimate m (a − (T/m − g)) is −T Δm/(m + Δm) ≈ −Δm g).
fn added_mass_kg(vehicle: &VehicleParams, frames: &[DiagnosisFrame]) -> f64 {
    if frames.is_empty() {
        return 0.0;
    }
    let mean_n = frames.iter().map(|f| f.force_along_body_z_n).sum::<f64>() / frames.len() as f64;
    -mean_n / vehicle.gravity_m_s2
}

/// The saturation hypothesis, if the window's commands can reach a limit and the thrust it
/// takes away is no more than the disturbance estimate saw missing over the window's `frames`
/// (a clamp takes thrust and torque together).
pub(super) fn saturation(
    vehicle: &VehicleParams,
    frames: &[DiagnosisFrame],
    run: &RunSaturating<'_>,
    explained: &dyn Fn(f64) -> f64,
) -> Option<(Explanation, PlantChange)> {
    let (max, fitted) = match vehicle.max_rotor_thrust_n {
        Some(max) => (max, false),
        None => (fit_limit(vehicle, run)?, true),
    };
    let change = at_limit(max);
    let (r, count) = run(&change)?;
    let missing_n = added_mass_kg(vehicle, frames) * vehicle.gravity_m_s2;
    if count.mean_thrust_deficit_n() > DEFICIT_SEEN * missing_n + DEFICIT_NOISE_N {
        return None;
    }
    let explanation = Explanation {
        max_rotor_thrust_n: Some(max),
        limit_fitted: Some(fitted),
        saturated_fraction: Some(count.fraction()),
        ..Explanation::new("actuator-saturation", explained(sum_of_squares(&r)))
    };
    Some((explanation, change))
}

fn at_limit(max_rotor_thrust_n: f64) -> PlantChange {
    PlantChange {
        max_rotor_thrust_n: Some(max_rotor_thrust_n),
        ..PlantChange::NONE
    }
}

fn sum_of_squares(r: &[f64]) -> f64 {
    r.iter().map(|v| v * v).sum()
}

/// The rotor limit that explains the window best: a grid between the hover share (× margin)
/// and the most the model asks of a rotor, then LM from the grid's best; `None` if the model
/// never asks for more than the lowest limit a flying drone can have.
fn fit_limit(vehicle: &VehicleParams, run: &RunSaturating<'_>) -> Option<f64> {
    let (_, free) = run(&at_limit(f64::INFINITY))?;
    let lo = LIMIT_MARGIN * vehicle.mass_kg * vehicle.gravity_m_s2 / 4.0;
    let hi = free.peak_rotor_thrust_n;
    if !hi.is_finite() || hi <= lo {
        return None;
    }
    let cost = |max: f64| run(&at_limit(max)).map_or(f64::INFINITY, |(r, _)| sum_of_squares(&r));
    let grid = (0..LIMIT_GRID).map(|k| lo + (hi - lo) * k as f64 / (LIMIT_GRID - 1) as f64);
    let start = grid
        .map(|max| (max, cost(max)))
        .min_by(|a, b| a.1.total_cmp(&b.1))?;
    let (x, refined) = least_squares(&[start.0], &|x| {
        run(&at_limit(x[0].clamp(lo, hi))).map(|(r, _)| r)
    });
    let best = if refined < start.1 { x[0] } else { start.0 };
    Some(best.clamp(lo, hi))
}

/// Whether a payload or a saturation is physically possible (other kinds pass): see the
/// module doc.
pub(super) fn plausible(e: &Explanation, vehicle: &VehicleParams) -> bool {
    let payload = match (e.inertia_factor, e.added_mass_kg) {
        (Some(f), Some(m)) => {
            let j_min = vehicle.inertia_kg_m2.m11.min(vehicle.inertia_kg_m2.m22);
            let reach_m = PAYLOAD_REACH_ARMS * vehicle.arm_length_m;
            m >= MIN_ADDED_MASS_FRACTION * vehicle.mass_kg
                && f >= MIN_INERTIA_FACTOR
                && f <= 1.0 + m * reach_m * reach_m / j_min
        }
        _ => true,
    };
    payload
        && e.saturated_fraction.is_none_or(|s| {
            s >= MIN_SATURATED_FRACTION && e.explained_fraction >= MIN_SATURATION_EXPLAINED
        })
}

/// Orders the hypotheses by explained fraction, best first; a payload goes before a gain
/// degradation that explains the attitude at most [`PAYLOAD_TIE`] better (the two change the
/// attitude alike; the payload also explains the mass seen).
pub(super) fn rank<T>(ranked: &mut [(Explanation, T)]) {
    ranked.sort_by(|a, b| b.0.explained_fraction.total_cmp(&a.0.explained_fraction));
    for i in 1..ranked.len() {
        let (ahead, this) = (&ranked[i - 1].0, &ranked[i].0);
        if ahead.kind == "attitude-gain-degradation"
            && this.kind == "payload"
            && ahead.explained_fraction - this.explained_fraction <= PAYLOAD_TIE
        {
            ranked.swap(i - 1, i);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn vehicle() -> VehicleParams {
        quadtwin_model::scenario::VehicleConfig::default()
            .resolve()
            .unwrap()
    }

    fn payload(f: f64, m: f64, explained: f64) -> Explanation {
        Explanation {
            inertia_factor: Some(f),
            added_mass_kg: Some(m),
            ..Explanation::new("payload", explained)
        }
    }

    #[test]
    fn a_payload_needs_its_mass_and_an_inertia_it_can_have() {
        let v = vehicle();
        assert!(plausible(&payload(1.6, 0.1, 0.9), &v));
        // No mass seen: a gain degradation, not a payload.
        assert!(!plausible(&payload(1.6, 0.005, 0.9), &v));
        // 0.1 kg within 0.26 m adds at most 6.8e-3 kg·m², 3.1 × J_xx.
        assert!(!plausible(&payload(12.0, 0.1, 0.9), &v));
        assert!(!plausible(&payload(0.8, 0.1, 0.9), &v));
        let mut s = Explanation::new("actuator-saturation", 0.9);
        s.saturated_fraction = Some(0.01);
        assert!(!plausible(&s, &v));
        s.saturated_fraction = Some(0.4);
        assert!(plausible(&s, &v));
    }

    #[test]
    fn a_payload_goes_before_an_equal_gain_degradation_only() {
        let gain = |e| Explanation::new("attitude-gain-degradation", e);
        let mut r = vec![(gain(0.91), ()), (payload(1.6, 0.1, 0.90), ())];
        rank(&mut r);
        assert_eq!(r[0].0.kind, "payload");
        let mut r = vec![(payload(1.6, 0.1, 0.80), ()), (gain(0.91), ())];
        rank(&mut r);
        assert_eq!(r[0].0.kind, "attitude-gain-degradation");
    }
}
