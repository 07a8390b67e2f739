//! Each drone's linear drag and thrust scale, from the translational residual the disturbance
//! detector judges.
//!
//! The twin's external-force estimate (`engine::disturbance`, eq. 9 against the measured
//! velocity change) is, for a fixed recording, exactly linear in the drone's drag d: every step
//! of it (the model's acceleration, its low-pass, the window's integral, the projection across
//! body z) is linear in the `−v·d/m` term. Two runs of the twin, at d = 0 and d = 1 N·s/m, give
//! F(d) = F₀ + d·G per frame, and d is the Huber-weighted least-squares solution of F(d) ≈ 0
//! (iteratively reweighted, closed form per iteration). G is the window's mean speed across
//! body z, so the flight excites drag only when that speed is large enough.
//!
//! The mass is not identifiable apart from the drag: the firmware's thrust command scales with
//! its own mass (eq. 9, F_T = m(g + u^Z)/(cos θ cos φ)), so the acceleration it gives is
//! independent of m and only d/m acts. The drag is fitted at the configured mass and written as
//! `[drone.<name>.vehicle] linear_drag_n_s_m`; `mass_kg` keeps its configured value.
//!
//! What the firmware's m does not know — a payload Δm, weaker propellers — acts as a thrust
//! scale s (collective thrust per newton commanded; m/(m + Δm) for a payload): the estimate's
//! part along body z is exactly linear in s as it is in d, so two more runs, at the prior s₀
//! and at s₀ + 1 (the fitted drags in both), give it, and s is the same Huber fit of that part.
//! The thrust acts in every frame, so the scale needs no manoeuvre (unlike the drag); it is
//! written as `[drone.<name>.vehicle] thrust_scale` only where it differs from the prior by
//! more than its interval and [`MIN_SCALE_CHANGE`].

use nalgebra::Vector3;
use quadtwin_model::scenario::Scenario;

use super::CalibrateError;
use super::knobs::Knob;
use super::outcome::FittedKnob;
use super::recorded::RecordedFlight;
use super::samples::EVENT_MARGIN_S;
use crate::engine::{TwinEvent, TwinFrame, TwinParams, TwinSetup, TwinSink};

/// The drag the second run uses, N·s/m (any non-zero value: the estimate is linear in it).
const PROBE_DRAG_N_S_M: f64 = 1.0;
/// Speed across body z (the window's mean) the flight must reach at its 95th percentile for
/// the drag to be identifiable, m/s.
pub const MIN_SPEED_M_S: f64 = 0.5;
/// Largest 95 % half-width of an identified drag: this fraction of its value…
const MAX_RELATIVE_CI: f64 = 0.25;
/// …or this, N·s/m, whichever is larger.
const MAX_ABSOLUTE_CI_N_S_M: f64 = 0.02;
/// Huber transition in robust σ of the force residual.
const HUBER_SIGMAS: f64 = 1.345;
/// Reweighting iterations.
const ITERATIONS: usize = 20;
/// The thrust-scale step of the second run (any non-zero value: the estimate is linear in it).
const PROBE_SCALE: f64 = 1.0;
/// Largest 95 % half-width of an identified thrust scale.
const MAX_SCALE_CI: f64 = 0.02;
/// The least change of the thrust scale from its prior that is written (1 %: a payload of
/// ~4 g on a 0.42 kg drone; less is within what the firmware's mass can be known to).
pub const MIN_SCALE_CHANGE: f64 = 0.01;

/// Per frame and drone, the disturbance estimate, N (`[drone][frame]`).
type Forces = Vec<Vec<Vector3<f64>>>;

/// One drone's drag fit.
#[derive(Debug, Clone, PartialEq)]
pub struct DragFit {
    /// The knob (its prior, the value written, its interval or why it was not identified).
    pub knob: FittedKnob,
    /// RMS of the external-force estimate with the drag the fit started from, N.
    pub rms_before_n: f64,
    /// …with the calibrated drag, N.
    pub rms_after_n: f64,
    /// The thrust scale (its prior, the value written, its interval or why it was kept).
    pub thrust_scale: FittedKnob,
    /// RMS of the estimate's part along body z with the prior thrust scale, N…
    pub thrust_rms_before_n: f64,
    /// …and with the calibrated one, N.
    pub thrust_rms_after_n: f64,
}

/// A run's estimates and each drone's events (s): the mocap events alone, and with the
/// external forces.
struct Run {
    forces: Forces,
    /// The estimates' part along body z, N, as vectors (x only) for the same fit.
    along_body_z: Forces,
    mocap: Vec<Vec<(f64, f64)>>,
    events: Vec<Vec<(f64, f64)>>,
}

/// The disturbance estimate of every drone and frame of `flight` with `scenario`, and each
/// drone's events; `None` if the twin cannot be built or run.
fn run(flight: &RecordedFlight, scenario: &Scenario, params: &TwinParams) -> Option<Run> {
    let n = scenario.drones.len();
    let mut engine = flight.engine(scenario, params)?;
    let mut sink = Run {
        forces: vec![Vec::with_capacity(flight.frames.len()); n],
        along_body_z: vec![Vec::with_capacity(flight.frames.len()); n],
        mocap: vec![Vec::new(); n],
        events: vec![Vec::new(); n],
    };
    for frame in &flight.frames {
        let time = quadtwin_ingest::Nanos(frame.time_ns);
        engine.process_frame(time, &frame.poses, &mut sink).ok()?;
    }
    engine.finish(&mut sink).ok()?;
    let complete = sink.forces.iter().all(|f| f.len() == flight.frames.len());
    complete.then_some(sink)
}

impl Run {
    /// The estimates across body z (what the disturbance detector judges).
    fn lateral(&self) -> &Forces {
        &self.forces
    }

    /// Their part along body z.
    fn along_body_z(&self) -> &Forces {
        &self.along_body_z
    }
}

impl TwinSink for Run {
    fn setup(&mut self, _: &TwinSetup) -> crate::error::Result<()> {
        Ok(())
    }

    fn frame(&mut self, frame: &TwinFrame) -> crate::error::Result<()> {
        for (d, drone) in frame.drones.iter().enumerate() {
            self.forces[d].push(drone.disturbance_force_n);
            let along = Vector3::new(drone.disturbance_along_body_z_n, 0.0, 0.0);
            self.along_body_z[d].push(along);
        }
        Ok(())
    }

    fn event(&mut self, event: &TwinEvent) -> crate::error::Result<()> {
        let (drone, span, of_mocap) = match *event {
            TwinEvent::Mocap {
                drone,
                start_s,
                end_s,
                ..
            } => (drone, (start_s, end_s), true),
            TwinEvent::Disturbance {
                drone,
                start_s,
                end_s,
                ..
            } => (drone, (start_s, end_s), false),
            TwinEvent::Deviation { .. } => return Ok(()),
        };
        if of_mocap {
            self.mocap[drone].push(span);
        }
        self.events[drone].push(span);
        Ok(())
    }

    fn finish(&mut self) -> crate::error::Result<()> {
        Ok(())
    }
}

/// `scenario` with every drone's drag set to `drag_n_s_m`.
fn with_drag(scenario: &Scenario, drag_n_s_m: impl Fn(usize) -> f64) -> Scenario {
    let mut s = scenario.clone();
    for (d, drone) in s.drones.iter_mut().enumerate() {
        drone.overrides.linear_drag_n_s_m = Some(drag_n_s_m(d));
    }
    s
}

/// `scenario` with every drone's thrust scale set to `scale`.
fn with_scale(scenario: &Scenario, scale: impl Fn(usize) -> f64) -> Scenario {
    let mut s = scenario.clone();
    for (d, drone) in s.drones.iter_mut().enumerate() {
        drone.overrides.thrust_scale = Some(scale(d));
    }
    s
}

/// One drone's samples of an estimate linear in one parameter p: the estimate at p = 0 and
/// its change per unit of p (drag: p = d; thrust scale: p = s − s₀).
#[derive(Debug, Default)]
struct Linear {
    f0: Vec<Vector3<f64>>,
    g: Vec<Vector3<f64>>,
    /// Frame period over the disturbance window: the share of a sample that is independent.
    independence: f64,
    /// The least p.
    lower: f64,
}

impl Linear {
    fn residual_norm(&self, k: usize, drag: f64) -> f64 {
        (self.f0[k] + self.g[k] * drag).norm()
    }

    fn rms(&self, drag: f64) -> f64 {
        let sum: f64 = (0..self.f0.len())
            .map(|k| self.residual_norm(k, drag).powi(2))
            .sum();
        (sum / self.f0.len().max(1) as f64).sqrt()
    }

    /// The 95th percentile of the window's mean speed across body z, m/s.
    fn speed_p95_m_s(&self) -> f64 {
        let mut speeds: Vec<f64> = self.g.iter().map(|g| g.norm()).collect();
        speeds.sort_by(f64::total_cmp);
        speeds
            .get((speeds.len().saturating_sub(1) as f64 * 0.95).round() as usize)
            .copied()
            .unwrap_or(0.0)
    }

    /// The Huber fit from `start`: the drag and its 95 % half-width, N·s/m.
    fn fit(&self, start: f64) -> (f64, Option<f64>) {
        let mut drag = start;
        let mut weights = vec![1.0; self.f0.len()];
        for _ in 0..ITERATIONS {
            let mut norms: Vec<f64> = (0..self.f0.len())
                .map(|k| self.residual_norm(k, drag))
                .collect();
            let scale = HUBER_SIGMAS * 1.4826 * median(&mut norms.clone()).max(1e-9);
            for (w, r) in weights.iter_mut().zip(&mut norms) {
                *w = if *r <= scale { 1.0 } else { scale / *r };
            }
            let (mut num, mut den) = (0.0, 0.0);
            for (k, w) in weights.iter().enumerate() {
                num += w * self.f0[k].dot(&self.g[k]);
                den += w * self.g[k].norm_squared();
            }
            if den <= 0.0 || !num.is_finite() {
                return (drag, None);
            }
            drag = (-num / den).max(self.lower);
        }
        (drag, self.half_width(drag, &weights))
    }

    /// 95 % half-width of the weighted fit at `drag`, the samples' correlation over the
    /// disturbance window accounted for.
    fn half_width(&self, drag: f64, weights: &[f64]) -> Option<f64> {
        let n = self.f0.len() as f64;
        let (mut sse, mut info, mut wsum) = (0.0, 0.0, 0.0);
        for (k, w) in weights.iter().enumerate() {
            sse += w * self.residual_norm(k, drag).powi(2);
            info += w * self.g[k].norm_squared();
            wsum += w;
        }
        let independent = n * self.independence;
        if info <= 0.0 || independent < 3.0 {
            return None;
        }
        let variance = sse / wsum * n / (independent - 1.0) / info;
        let ci = 1.96 * variance.sqrt();
        ci.is_finite().then_some(ci)
    }
}

fn median(values: &mut [f64]) -> f64 {
    values.sort_by(f64::total_cmp);
    values.get(values.len() / 2).copied().unwrap_or(0.0)
}

/// What a pass over the flights finds: each drone's fit, and each flight's mocap events and
/// external forces (per drone, s) with the fitted drag.
#[derive(Debug, Clone)]
pub struct DragPass {
    /// Per drone.
    pub drones: Vec<DragFit>,
    /// Per flight and drone.
    pub events: Vec<Vec<Vec<(f64, f64)>>>,
}

/// Fits each drone's drag in `scenario` (its other values fixed) from its judged frames of
/// `flights` away from mocap events, then its thrust scale with the fitted drag; the events
/// are those of the twin with the fitted drags.
pub fn fit_drag(
    flights: &[RecordedFlight],
    scenario: &Scenario,
    params: &TwinParams,
) -> Result<DragPass, CalibrateError> {
    let n = scenario.drones.len();
    let zero = with_drag(scenario, |_| 0.0);
    let probe = with_drag(scenario, |_| PROBE_DRAG_N_S_M);
    let mut drag: Vec<Linear> = (0..n).map(|_| Linear::default()).collect();
    sample(
        flights,
        [&zero, &probe],
        PROBE_DRAG_N_S_M,
        params,
        Run::lateral,
        &mut drag,
    )?;
    let drags: Vec<(FittedKnob, [f64; 2])> = (0..n)
        .map(|d| drone_fit(d, &drag[d], scenario, params))
        .collect();
    let fitted = with_drag(scenario, |d| drags[d].0.value);
    let prior_scale = |d: usize| fitted.drone_model(d).plant.thrust_scale;
    let stepped = with_scale(&fitted, |d| prior_scale(d) + PROBE_SCALE);
    let mut scale: Vec<Linear> = (0..n)
        .map(|d| Linear {
            lower: Knob::OwnThrustScale(d).bounds(1.0).0 - prior_scale(d),
            ..Linear::default()
        })
        .collect();
    let along = Run::along_body_z;
    let at_prior = sample(
        flights,
        [&fitted, &stepped],
        PROBE_SCALE,
        params,
        along,
        &mut scale,
    )?;
    let events = at_prior.into_iter().map(|r| r.events).collect();
    let drones = drags
        .into_iter()
        .enumerate()
        .map(|(d, (knob, [rms_before_n, rms_after_n]))| {
            let (thrust_scale, [thrust_rms_before_n, thrust_rms_after_n]) =
                scale_fit(d, &scale[d], &fitted, params);
            DragFit {
                knob,
                rms_before_n,
                rms_after_n,
                thrust_scale,
                thrust_rms_before_n,
                thrust_rms_after_n,
            }
        })
        .collect();
    Ok(DragPass { drones, events })
}

/// Runs the twin over `flights` with `base` and with `stepped` (one parameter `probe` higher
/// in every drone) and adds `part` of both runs' estimates to each drone's samples; returns the
/// runs with `base`.
fn sample(
    flights: &[RecordedFlight],
    [base, stepped]: [&Scenario; 2],
    probe: f64,
    params: &TwinParams,
    part: fn(&Run) -> &Forces,
    linear: &mut [Linear],
) -> Result<Vec<Run>, CalibrateError> {
    let failed =
        || CalibrateError::NotConverged("the twin's disturbance estimate could not be run".into());
    let mut runs = Vec::with_capacity(flights.len());
    for flight in flights {
        let at_base = run(flight, base, params).ok_or_else(failed)?;
        let at_step = run(flight, stepped, params).ok_or_else(failed)?;
        let estimates = [part(&at_base), part(&at_step)];
        collect(flight, estimates, probe, &at_base.mocap, params, linear);
        runs.push(at_base);
    }
    Ok(runs)
}

/// Adds `flight`'s usable frames to each drone's samples of an estimate run at p and at
/// p + `probe` (`f0`, `f1`): judged, the window full, away from mocap events (an external
/// force is left in: the Huber loss bounds it, and a drag the config gets wrong shows as one).
fn collect(
    flight: &RecordedFlight,
    [f0, f1]: [&Forces; 2],
    probe: f64,
    mocap: &[Vec<(f64, f64)>],
    params: &TwinParams,
    linear: &mut [Linear],
) {
    let frames = flight.frames.len().max(2);
    let period_s = flight.duration_s() / (frames - 1) as f64;
    for (d, samples) in linear.iter_mut().enumerate() {
        samples.independence = (period_s / params.disturbance_window_s).min(1.0);
        for (k, frame) in flight.frames.iter().enumerate() {
            let t = frame.time_s;
            let near_event = mocap[d]
                .iter()
                .any(|&(a, b)| t >= a - EVENT_MARGIN_S && t <= b + EVENT_MARGIN_S);
            let g = (f1[d][k] - f0[d][k]) / probe;
            let estimated = f0[d][k] != Vector3::zeros() || g != Vector3::zeros();
            let finite = f0[d][k].iter().chain(&g).all(|x| x.is_finite());
            if flight.judged[d][k] && !near_event && estimated && finite {
                samples.f0.push(f0[d][k]);
                samples.g.push(g);
            }
        }
    }
}

/// Drone `d`'s thrust scale from its samples (p = s − s₀), and the RMS of the estimate's part
/// along body z at the prior and at the value written, N.
fn scale_fit(
    d: usize,
    samples: &Linear,
    scenario: &Scenario,
    params: &TwinParams,
) -> (FittedKnob, [f64; 2]) {
    let knob = Knob::OwnThrustScale(d);
    let prior = knob.value(scenario, params);
    let (step, ci95) = samples.fit(0.0);
    let fitted = prior + step;
    let note = match ci95 {
        _ if samples.f0.is_empty() => {
            Some("not identifiable from these flights: no judged frame".to_owned())
        }
        Some(ci) if ci <= MAX_SCALE_CI => (step.abs() <= ci.max(MIN_SCALE_CHANGE)).then(|| {
            format!(
                "kept at the prior {prior}: the fit, {fitted:.4} ± {ci:.4}, is within its \
                 interval or {:.0} % of it",
                MIN_SCALE_CHANGE * 100.0
            )
        }),
        _ => Some(too_wide(ci95)),
    };
    let knob = judged(knob, prior, fitted, ci95, note);
    let rms = [samples.rms(0.0), samples.rms(knob.value - prior)];
    (knob, rms)
}

/// Drone `d`'s drag from its samples, or its prior with why not, and the RMS of the estimate
/// at the prior and at the value written, N.
fn drone_fit(
    d: usize,
    samples: &Linear,
    scenario: &Scenario,
    params: &TwinParams,
) -> (FittedKnob, [f64; 2]) {
    let knob = Knob::OwnLinearDrag(d);
    let prior = knob.value(scenario, params);
    let speed = samples.speed_p95_m_s();
    let (drag, ci95) = samples.fit(prior);
    let note = if samples.f0.is_empty() {
        Some("not identifiable from these flights: no judged frame".to_owned())
    } else if speed < MIN_SPEED_M_S {
        Some(format!(
            "not identifiable from these flights: the speed across body z stayed under \
             {MIN_SPEED_M_S} m/s (95th percentile {speed:.2} m/s); kept at the prior"
        ))
    } else {
        match ci95 {
            Some(ci) if ci <= MAX_ABSOLUTE_CI_N_S_M.max(MAX_RELATIVE_CI * drag) => None,
            _ => Some(too_wide(ci95)),
        }
    };
    let knob = judged(knob, prior, drag, ci95, note);
    let rms = [samples.rms(prior), samples.rms(knob.value)];
    (knob, rms)
}

/// `knob` at `fitted` with its interval when there is no `note` (identified), else at its
/// `prior` with the note.
fn judged(
    knob: Knob,
    prior: f64,
    fitted: f64,
    ci95: Option<f64>,
    note: Option<String>,
) -> FittedKnob {
    let identified = note.is_none();
    FittedKnob {
        knob,
        prior,
        value: if identified { fitted } else { prior },
        ci95: ci95.filter(|_| identified),
        note,
    }
}

/// The note of a value whose 95 % interval is too wide (or undetermined).
fn too_wide(ci95: Option<f64>) -> String {
    format!(
        "not identifiable from these flights (±{}): kept at the prior",
        ci95.map_or("∞".into(), |ci| format!("{ci:.3}"))
    )
}

/// `flights` with each drone's left-out intervals replaced by `events` (one per flight).
pub fn with_events(
    flights: &[RecordedFlight],
    events: &[Vec<Vec<(f64, f64)>>],
) -> Vec<RecordedFlight> {
    flights
        .iter()
        .zip(events)
        .map(|(flight, events)| RecordedFlight {
            excluded: events.clone(),
            ..flight.clone()
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A circle at `speed` m/s: the window's mean velocity across body z, and the force a drag
    /// `drag` N·s/m more than zero leaves, with a deterministic ripple and a few large pushes.
    fn circle(speed: f64, drag: f64, pushes: bool) -> Linear {
        let mut samples = Linear {
            independence: 1.0 / 60.0,
            ..Linear::default()
        };
        for k in 0..7200 {
            let phase = k as f64 / 240.0 * 1.35;
            let g = Vector3::new(phase.cos(), phase.sin(), 0.0) * speed;
            let ripple = Vector3::new((k as f64 * 0.7).sin(), (k as f64 * 1.3).cos(), 0.0) * 0.02;
            let push = if pushes && k % 1000 < 40 {
                Vector3::new(0.5, 0.0, 0.0)
            } else {
                Vector3::zeros()
            };
            samples.f0.push(-g * drag + ripple + push);
            samples.g.push(g);
        }
        samples
    }

    #[test]
    fn the_huber_fit_recovers_the_drag_despite_short_pushes() {
        let samples = circle(2.7, 0.175, true);
        let (drag, ci) = samples.fit(0.05);
        assert!((drag - 0.175).abs() < 0.002, "{drag}");
        let ci = ci.unwrap();
        assert!(ci > 0.0 && ci < 0.01, "{ci}");
        assert!(samples.rms(drag) < 0.5 * samples.rms(0.05));
        assert!((samples.speed_p95_m_s() - 2.7).abs() < 1e-9);
    }

    #[test]
    fn a_slow_flight_gives_a_wide_interval() {
        let fast = circle(2.7, 0.05, false).fit(0.05).1.unwrap();
        let slow = circle(0.1, 0.05, false).fit(0.05).1.unwrap();
        assert!(slow > 20.0 * fast, "{slow} vs {fast}");
        assert!(circle(0.1, 0.05, false).speed_p95_m_s() < MIN_SPEED_M_S);
    }
}
