//! The hypotheses fitted: the twin's attitude model, started from the measured attitude before
//! the event, driven by the set-points the twin computed, with the plant changed as each
//! hypothesis says; Levenberg–Marquardt over the hypothesis' parameters.

use nalgebra::Vector3;
use quadtwin_model::attitude::euler_zyx;
use quadtwin_model::dynamics::{VehicleParams, rotor_position_in_body};
use quadtwin_model::scenario::Scenario;

use super::{Diagnosis, DiagnosisFrame, Explanation, plant};
use crate::engine::attitude_model::{
    AttitudeModel, AttitudeModelParams, PlantChange, SaturationCount,
};
use crate::least_squares::DVector;

/// The model starts this long before the fitted window (its transient from rest dies out).
const LEAD_IN_S: f64 = 0.5;
/// The fitted window starts this long before the event's start (the fault began earlier).
const BEFORE_EVENT_S: f64 = 0.3;
/// The fitted window is at most this long.
const MAX_WINDOW_S: f64 = 4.0;
/// Evaluations per parameter (+1) of a hypothesis' fit at most.
const PATIENCE: usize = 20;
/// Finite-difference step on the fitted parameters (torque units, log gain).
const STEP: f64 = 1e-3;
/// Torques are fitted in these units, N·m.
const TORQUE_UNIT_NM: f64 = 1e-3;

/// What the fit needs of the twin.
pub struct Setting<'a> {
    /// The twin's model.
    pub scenario: &'a Scenario,
    /// Its attitude model parameters.
    pub model_params: &'a AttitudeModelParams,
    /// The drone diagnosed.
    pub drone: usize,
    /// Capture → drones acting, s.
    pub latency_s: f64,
}

/// Diagnoses a deviation of a drone that ended at `end_s`, part of an episode of deviations
/// that started at `episode_start_s`, from its frames; `None` if the frames do not cover it.
pub fn diagnose(
    setting: &Setting<'_>,
    frames: &[DiagnosisFrame],
    episode_start_s: f64,
    end_s: f64,
) -> Option<Diagnosis> {
    // The hypothesis holds from just before the episode; the fit looks at its last seconds.
    let change_from = episode_start_s - BEFORE_EVENT_S;
    let fit_from = change_from.max(end_s - MAX_WINDOW_S);
    let fit_to = end_s;
    let first = frames
        .iter()
        .position(|f| f.time_s >= fit_from - LEAD_IN_S && f.measured.is_some())?;
    let window = &frames[first..];
    let run =
        |change: &PlantChange| residuals(setting, window, change, (change_from, fit_from), fit_to);
    let nominal = run(&PlantChange::NONE)?;
    let base: f64 = nominal.iter().map(|r| r * r).sum();
    if !base.is_finite() || base <= 0.0 {
        return None;
    }
    let explained = |cost: f64| (1.0 - cost / base).clamp(0.0, 1.0);

    let vehicle = &setting.model_params.drone(setting.drone).vehicle;
    let torque = |x: &[f64]| PlantChange {
        torque_in_body_nm: Vector3::new(x[0], x[1], x[2]) * TORQUE_UNIT_NM,
        ..PlantChange::NONE
    };
    let (xt, cost_t) = least_squares(&[0.0; 3], &|x| run(&torque(x)));
    let gain = |x: &[f64]| PlantChange {
        torque_factor: x[0].exp(),
        ..PlantChange::NONE
    };
    let (xg, cost_g) = least_squares(&[0.0], &|x| run(&gain(x)));
    let mut candidates = vec![
        (
            rotor_loss(vehicle, &torque(&xt).torque_in_body_nm, explained(cost_t)),
            torque(&xt),
        ),
        (
            Explanation {
                gain_factor: Some(xg[0].exp()),
                ..Explanation::new("attitude-gain-degradation", explained(cost_g))
            },
            gain(&xg),
        ),
    ];
    let window_frames = in_window(window, (fit_from, fit_to));
    candidates.push(plant::payload(vehicle, &window_frames, &run, &explained));
    let run_saturating = |c: &PlantChange| {
        residuals_and_saturation(setting, window, c, (change_from, fit_from), fit_to)
    };
    candidates.extend(plant::saturation(
        vehicle,
        &window_frames,
        &run_saturating,
        &explained,
    ));
    let mut ranked: Vec<(Explanation, PlantChange)> = candidates
        .into_iter()
        .filter(|(e, _)| plausible(e, vehicle))
        .collect();
    plant::rank(&mut ranked);
    let mut it = ranked.into_iter();
    let (best, change) = it.next()?;
    let explained_rad = run(&change)
        .map(|remaining| explained_series(window, (fit_from, fit_to), &nominal, &remaining))
        .unwrap_or_default();
    Some(Diagnosis {
        best,
        runner_up: it.next().map(|(e, _)| e),
        window_s: (fit_from, fit_to),
        explained_rad,
    })
}

/// What the best hypothesis says the residual is — nominal residual − its remaining one, i.e.
/// its prediction − the nominal prediction — at the measured frames of the window:
/// (flight s, [roll, pitch] rad).
fn explained_series(
    frames: &[DiagnosisFrame],
    (fit_from, fit_to): (f64, f64),
    nominal: &[f64],
    remaining: &[f64],
) -> Vec<(f64, [f64; 2])> {
    let times = frames
        .iter()
        .take_while(|f| f.time_s <= fit_to)
        .filter(|f| f.time_s >= fit_from && f.measured.is_some())
        .map(|f| f.time_s);
    times
        .zip(nominal.chunks_exact(2).zip(remaining.chunks_exact(2)))
        .map(|(t, (n, r))| (t, [n[0] - r[0], n[1] - r[1]]))
        .collect()
}

/// Largest torque factor a degradation may have (above 1 the loop would be stronger).
const MAX_GAIN_FACTOR: f64 = 1.2;

/// Whether a fitted hypothesis is physically possible: a rotor cannot lose more than its
/// thrust, a degraded loop cannot be stronger than nominal; a payload and a saturation as
/// [`plant::plausible`] says.
fn plausible(e: &Explanation, vehicle: &VehicleParams) -> bool {
    e.loss_fraction.is_none_or(|l| l <= 1.0)
        && e.gain_factor.is_none_or(|g| g <= MAX_GAIN_FACTOR)
        && plant::plausible(e, vehicle)
}

/// The frames of the fitted window.
fn in_window(frames: &[DiagnosisFrame], (fit_from, fit_to): (f64, f64)) -> Vec<DiagnosisFrame> {
    frames
        .iter()
        .filter(|f| f.time_s >= fit_from && f.time_s <= fit_to)
        .copied()
        .collect()
}

/// The rotor whose lost lift gives the torque's roll/pitch direction, and how much it lost
/// (hover thrust shared by four rotors).
fn rotor_loss(vehicle: &VehicleParams, torque_nm: &Vector3<f64>, explained: f64) -> Explanation {
    // Rotor k's lost lift L at r_k gives r_k × (0, 0, −L) = L (−r_y, r_x, ·).
    let direction = |k: u8| {
        let r = rotor_position_in_body(vehicle, k);
        nalgebra::Vector2::new(-r.y, r.x)
    };
    let xy = torque_nm.xy();
    let rotor = (1..=4u8)
        .max_by(|&a, &b| xy.dot(&direction(a)).total_cmp(&xy.dot(&direction(b))))
        .unwrap_or(1);
    let lost_n = xy.norm() / direction(rotor).norm().max(f64::EPSILON);
    let share_n = vehicle.mass_kg * vehicle.gravity_m_s2 / 4.0;
    Explanation {
        rotor: Some(rotor),
        loss_fraction: Some(lost_n / share_n),
        torque_in_body_nm: Some([torque_nm.x, torque_nm.y, torque_nm.z]),
        ..Explanation::new("rotor-thrust-loss", explained)
    }
}

/// Measured − predicted (roll, pitch) from `fit_from` to `fit_to`, the model run from the first
/// frame with the plant changed from `change_from` on.
fn residuals(
    setting: &Setting<'_>,
    frames: &[DiagnosisFrame],
    change: &PlantChange,
    window: (f64, f64),
    fit_to: f64,
) -> Option<Vec<f64>> {
    residuals_and_saturation(setting, frames, change, window, fit_to).map(|(r, _)| r)
}

/// [`residuals`] and how often the rotors saturated from `fit_from` to `fit_to`.
fn residuals_and_saturation(
    setting: &Setting<'_>,
    frames: &[DiagnosisFrame],
    change: &PlantChange,
    (change_from, fit_from): (f64, f64),
    fit_to: f64,
) -> Option<(Vec<f64>, SaturationCount)> {
    let first = frames.first()?;
    let mut before_fit: Option<SaturationCount> = None;
    let mut model = AttitudeModel::new(setting.model_params, setting.drone, first.measured?);
    let mut now = first.time_s;
    let mut next_command = 0;
    let mut out = Vec::new();
    for frame in frames.iter().take_while(|f| f.time_s <= fit_to) {
        // Set-points reach the drone latency_s after their frame.
        while let Some(c) = frames.get(next_command)
            && c.time_s + setting.latency_s <= frame.time_s
        {
            let act = c.time_s + setting.latency_s;
            step(&mut model, setting, now, act, change, change_from);
            now = now.max(act);
            model.command(c.desired_rpy_rad, 0.0);
            next_command += 1;
        }
        step(&mut model, setting, now, frame.time_s, change, change_from);
        now = frame.time_s;
        if frame.time_s >= fit_from {
            before_fit.get_or_insert(model.saturation());
        }
        if frame.time_s >= fit_from
            && let Some(measured) = frame.measured
        {
            let m = euler_zyx(&measured);
            let p = euler_zyx(&model.attitude());
            out.extend([m.x - p.x, m.y - p.y]);
        }
    }
    let saturation = model.saturation().since(&before_fit.unwrap_or_default());
    out.iter()
        .all(|v| v.is_finite())
        .then_some((out, saturation))
}

/// Advances from `from` to `to`, with the change from `change_from` on.
fn step(
    model: &mut AttitudeModel,
    setting: &Setting<'_>,
    from: f64,
    to: f64,
    change: &PlantChange,
    change_from: f64,
) {
    if to <= from {
        return;
    }
    if from < change_from && to > change_from {
        model.advance(setting.model_params, change_from - from);
        model.advance_with(setting.model_params, to - change_from, change);
    } else if from >= change_from {
        model.advance_with(setting.model_params, to - from, change);
    } else {
        model.advance(setting.model_params, to - from);
    }
}

/// Least squares of `f` from `x0` (forward differences); returns the parameters and Σr²
/// (∞ when the fit fails).
pub(super) fn least_squares(x0: &[f64], f: &dyn Fn(&[f64]) -> Option<Vec<f64>>) -> (Vec<f64>, f64) {
    let residuals = |x: &[f64]| f(x).map(DVector::from_vec);
    let (x, report) = crate::least_squares::minimize(x0, PATIENCE, &residuals, &|x, r0| {
        crate::least_squares::forward_differences(&residuals, x, r0, STEP)
    });
    let cost = f(&x).map_or(f64::INFINITY, |r| r.iter().map(|v| v * v).sum());
    let cost = if report.objective_function.is_finite() {
        cost
    } else {
        f64::INFINITY
    };
    (x, cost)
}
