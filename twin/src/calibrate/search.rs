//! The calibration's course: the continuous knobs fitted with the config's discrete options,
//! the feed-forward alternatives compared from there, drones that do not look nominal left
//! out, knobs the flights do not pin down put back to their prior; each drone's drag from the
//! disturbance estimate before (for which frames are fitted) and after (the values written).

mod discrete;
mod fleet;
mod own;

use std::sync::atomic::{AtomicUsize, Ordering};

use indicatif::ProgressBar;
use quadtwin_model::scenario::Scenario;

use super::fit::{self, Context, Sample};
use super::knobs::Knob;
use super::outcome::{AxisStats, Calibration, DroneFit, FittedKnob};
use super::recorded::RecordedFlight;
use super::samples;
use super::translational::{self, DragFit};
use super::{CalibrateError, CalibrateOptions};
use crate::engine::TwinParams;
use crate::twin_config::TwinConfig;

pub use self::discrete::{DiscreteOption, derivatives_name, feed_forward_name};
use self::own::OwnLoops;

/// Knobs left at their prior, with why.
type Notes = Vec<(Knob, String)>;

/// Evaluations per knob (+1) of the main fit at most.
const PATIENCE: usize = 12;
/// …of a discrete alternative's fit from the main fit's values.
const ALTERNATIVE_PATIENCE: usize = 3;
/// A drone whose RMS after the fit exceeds this multiple of the fleet's median…
const NOT_NOMINAL_RATIO: f64 = 2.5;
/// …and this, rad (0.3°), does not look nominal…
const NOT_NOMINAL_FLOOR_RAD: f64 = 0.3 * std::f64::consts::PI / 180.0;
/// …nor one whose 99th percentile stays over this fraction of the deviation threshold (a
/// fault the fleet's parameters cannot explain).
const NOT_NOMINAL_P99_FRACTION: f64 = 0.5;
/// Least Huber transition, rad (0.02°).
const MIN_HUBER_RAD: f64 = 0.02 * std::f64::consts::PI / 180.0;

/// Fits the twin of `config` to `flights` (recorded with that config), evaluating on
/// `options.jobs` threads: the fleet's parameters, then each drone's own attitude loop.
pub fn calibrate_flights(
    flights: &[RecordedFlight],
    config: &TwinConfig,
    options: CalibrateOptions,
    progress: &ProgressBar,
) -> Result<Calibration, CalibrateError> {
    let scenario = &config.scenario;
    let names: Vec<String> = scenario.drones.iter().map(|d| d.name.clone()).collect();
    check_data(flights, &names)?;
    // A drag the config gets wrong raises false external forces, which would leave the
    // drone's frames out of the attitude fit: they are found again with each drone's drag.
    let first_pass = translational::fit_drag(flights, scenario, &config.params)?;
    let flights = &translational::with_events(flights, &first_pass.events);
    let evaluations = AtomicUsize::new(0);
    let mut state = Search {
        flights,
        params: &config.params,
        evaluations: &evaluations,
        workers: options.jobs.max(1),
        progress,
        huber_rad: MIN_HUBER_RAD,
    };
    let all: Vec<usize> = (0..names.len()).collect();
    let every = samples::select(flights, &all);
    let (knobs, notes) = excited_knobs(scenario, flights, &every)?;
    let tilted = samples::max_tilt_rad(flights, &every).map(|t| t >= samples::MIN_TILT_RAD);
    let prior = prior_values(&knobs, scenario, &config.params);
    let before = state.stats(scenario, &knobs, &prior, names.len());
    state.huber_rad = huber_scale(&before).max(MIN_HUBER_RAD);

    let mut fleet = state.fit_fleet(scenario, knobs, notes, tilted)?;
    let (mut model, mut params, own) = state.own_loops_stage(&mut fleet, &config.params, tilted)?;
    progress.inc(1);
    let own_search = state.with_params(&params);
    let after = own_search.stats(&model, &own.knobs, &own.x, names.len());
    check_improved(&before, &after, &fleet.excluded)?;
    let threshold = super::threshold::advise(
        &after,
        &fleet.excluded,
        config.params.threshold_rad,
        options.keep_threshold,
    );
    // With the given config (no knob changed) and calibrated, for `--save`.
    let residuals = state
        .context(scenario, &[], &every)
        .raw(&[])
        .zip(own_search.context(&model, &own.knobs, &every).raw(&own.x))
        .map(|(b, a)| b.into_iter().zip(a).collect())
        .unwrap_or_default();
    own.apply_to(&mut model, &mut params);
    let mut knobs = results(&fleet, &own, (scenario, &config.params), (&model, &params));
    let drag = drag_stage(flights, &first_pass.drones, &mut model, &params)?;
    knobs.extend(drag.iter().map(|d| d.knob.clone()));
    knobs.extend(drag.iter().map(|d| d.thrust_scale.clone()));
    let drones = names
        .iter()
        .enumerate()
        .map(|(d, name)| DroneFit {
            name: name.clone(),
            before: before[d],
            after: after[d],
            excluded: fleet.excluded[d].clone(),
            own_gains: own.gain_drones().contains(&d),
            own_lag: own.lag_drones().contains(&d),
            force_rms_n: [drag[d].rms_before_n, drag[d].rms_after_n],
            thrust_rms_n: [drag[d].thrust_rms_before_n, drag[d].thrust_rms_after_n],
        })
        .collect();
    Ok(Calibration {
        scenario: model,
        params,
        knobs,
        drones,
        compared: fleet.compared,
        threshold,
        evaluations: evaluations.load(Ordering::Relaxed),
        flights: flights
            .iter()
            .map(|f| (f.label.clone(), f.duration_s()))
            .collect(),
        residuals,
    })
}

/// Each drone's drag and thrust scale fitted in the calibrated `model` (and set there where
/// identified); the residuals before are `first`'s, with the given config.
fn drag_stage(
    flights: &[RecordedFlight],
    first: &[DragFit],
    model: &mut Scenario,
    params: &TwinParams,
) -> Result<Vec<DragFit>, CalibrateError> {
    let mut drag = translational::fit_drag(flights, model, params)?.drones;
    let mut scratch = params.clone();
    for (fit, given) in drag.iter_mut().zip(first) {
        fit.rms_before_n = given.rms_before_n;
        fit.thrust_rms_before_n = given.thrust_rms_before_n;
        for knob in [&fit.knob, &fit.thrust_scale] {
            if knob.note.is_none() {
                knob.knob.set(model, &mut scratch, knob.value);
            }
        }
    }
    Ok(drag)
}

/// The fleet's fit: the model with the discrete options chosen (the continuous knobs not yet
/// applied), the knobs fitted with their values and intervals, those left at the prior, the
/// forms compared, and why each drone was excluded.
struct FleetFit {
    model: Scenario,
    knobs: Vec<Knob>,
    x: Vec<f64>,
    intervals: Vec<Option<f64>>,
    notes: Notes,
    compared: Vec<(DiscreteOption, Vec<(String, f64)>)>,
    excluded: Vec<Option<String>>,
}

impl FleetFit {
    /// The model and twin settings with the fleet's values.
    fn applied(&self, config: &TwinParams) -> (Scenario, TwinParams) {
        let mut model = self.model.clone();
        let mut params = config.clone();
        super::knobs::apply(&self.knobs, &self.x, &mut model, &mut params);
        (model, params)
    }
}

/// The knobs fitted, their intervals and the knobs left at the prior.
struct Fitted {
    model: Scenario,
    knobs: Vec<Knob>,
    x: Vec<f64>,
    notes: Notes,
}

/// Each knob's prior (from `config`) and calibrated value (from `calibrated`): the fleet's
/// fitted ones, those left at the prior, then the drones' own gains.
fn results(
    fleet: &FleetFit,
    own: &OwnLoops,
    config: (&Scenario, &TwinParams),
    calibrated: (&Scenario, &TwinParams),
) -> Vec<FittedKnob> {
    let knob = |k: Knob, ci95: Option<f64>, note: Option<String>| FittedKnob {
        knob: k,
        prior: k.value(config.0, config.1),
        value: k.value(calibrated.0, calibrated.1),
        ci95,
        note,
    };
    let fitted = fleet.knobs.iter().zip(&fleet.intervals);
    let kept = fleet
        .notes
        .iter()
        .map(|(k, note)| (k, None, Some(note.clone())));
    let own_gains = own.knobs.iter().zip(&own.intervals);
    fitted
        .map(|(&k, &ci)| knob(k, ci, None))
        .chain(kept.map(|(&k, ci, note)| knob(k, ci, note)))
        .chain(own_gains.map(|(&k, &ci)| knob(k, ci, None)))
        .collect()
}

/// Refuses a result that fits the nominal drones worse than the config did.
fn check_improved(
    before: &[[AxisStats; 2]],
    after: &[[AxisStats; 2]],
    excluded: &[Option<String>],
) -> Result<(), CalibrateError> {
    let fleet_rms = |stats: &[[AxisStats; 2]]| {
        let kept: Vec<f64> = stats
            .iter()
            .zip(excluded)
            .filter(|(_, e)| e.is_none())
            .flat_map(|(axes, _)| axes.iter().map(|s| s.rms_rad.powi(2)))
            .collect();
        (kept.iter().sum::<f64>() / kept.len().max(1) as f64).sqrt()
    };
    let (b, a) = (fleet_rms(before), fleet_rms(after));
    if a.is_finite() && a <= b {
        Ok(())
    } else {
        Err(CalibrateError::NotConverged(format!(
            "the nominal drones' residual RMS would go from {:.3}° to {:.3}°",
            b.to_degrees(),
            a.to_degrees()
        )))
    }
}

/// Refuses flights that cannot identify anything.
fn check_data(flights: &[RecordedFlight], names: &[String]) -> Result<(), CalibrateError> {
    let best = (0..names.len())
        .map(|d| samples::fitted_time_s(flights, d))
        .fold(0.0_f64, f64::max);
    if best < samples::MIN_FITTED_S {
        return Err(CalibrateError::NotEnoughData(format!(
            "too little flight to calibrate from: {best:.1} s of judged, event-free data on the \
             best drone, at least {} s needed (fly a nominal flight of 30–40 s)",
            samples::MIN_FITTED_S
        )));
    }
    Ok(())
}

/// The knobs of the config's model, minus the attitude gains of axes the flights do not tilt;
/// the inertia ratio noted as left at its prior, with why.
fn excited_knobs(
    scenario: &Scenario,
    flights: &[RecordedFlight],
    samples_used: &[Sample],
) -> Result<(Vec<Knob>, Notes), CalibrateError> {
    let tilt = samples::max_tilt_rad(flights, samples_used);
    if tilt.iter().all(|&t| t < samples::MIN_TILT_RAD) {
        return Err(CalibrateError::NotEnoughData(format!(
            "no motion to calibrate from: roll and pitch stayed under {:.0}° (largest {:.2}°, \
             {:.2}°); fly the formation's manoeuvre, not a hover",
            samples::MIN_TILT_RAD.to_degrees(),
            tilt[0].to_degrees(),
            tilt[1].to_degrees()
        )));
    }
    let mut notes = Vec::new();
    let knobs = Knob::applicable(scenario)
        .into_iter()
        .filter(|k| match k {
            Knob::StiffnessPerEpsilonSq(a) | Knob::DampingPerEpsilon(a)
                if tilt[*a] < samples::MIN_TILT_RAD =>
            {
                notes.push((
                    *k,
                    format!(
                        "not identifiable from these flights: {} stayed under {:.0}° ({:.2}°)",
                        ["roll", "pitch"][*a],
                        samples::MIN_TILT_RAD.to_degrees(),
                        tilt[*a].to_degrees()
                    ),
                ));
                false
            }
            _ => true,
        })
        .collect();
    notes.push((
        Knob::InertiaRatio,
        super::inertia::note(flights, samples_used),
    ));
    Ok((knobs, notes))
}

fn prior_values(knobs: &[Knob], scenario: &Scenario, params: &TwinParams) -> Vec<f64> {
    knobs
        .iter()
        .map(|k| k.to_internal(k.value(scenario, params)))
        .collect()
}

/// Puts the knobs of `notes` back to their value in `prior`.
fn apply_priors(
    model: &mut Scenario,
    prior: &Scenario,
    params: &TwinParams,
    notes: &[(Knob, String)],
) {
    let mut scratch = params.clone();
    for (k, _) in notes {
        let v = k.value(prior, params);
        if v.is_finite() {
            k.set(model, &mut scratch, v);
        }
    }
}

/// Whether a fitted value is pinned down by the flights: its 95 % interval is narrow.
fn pinned_down(knob: Knob, value: f64, ci95: Option<f64>) -> bool {
    let Some(ci) = ci95 else {
        return false;
    };
    match knob {
        Knob::Latency => ci < 0.003,
        Knob::Gravity => ci < 0.3,
        _ => ci < 0.25 * value.abs(),
    }
}

/// 1.4826 × the median |residual| of the fleet before the fit (a robust σ).
fn huber_scale(before: &[[AxisStats; 2]]) -> f64 {
    let mut medians: Vec<f64> = before
        .iter()
        .flatten()
        .map(|s| s.median_abs_rad)
        .filter(|m| m.is_finite())
        .collect();
    medians.sort_by(f64::total_cmp);
    medians.get(medians.len() / 2).copied().unwrap_or(0.0) * 1.4826
}

/// The drones whose residuals stay large after the fit, with why.
fn not_nominal(after: &[[AxisStats; 2]], threshold_rad: f64) -> Vec<Option<String>> {
    let rms: Vec<f64> = after
        .iter()
        .map(|axes| axes.iter().map(|s| s.rms_rad).fold(0.0, f64::max))
        .collect();
    let p99: Vec<f64> = after
        .iter()
        .map(|axes| axes.iter().map(|s| s.p99_rad).fold(0.0, f64::max))
        .collect();
    let mut sorted: Vec<f64> = rms.iter().copied().filter(|v| v.is_finite()).collect();
    sorted.sort_by(f64::total_cmp);
    let median = sorted.get(sorted.len() / 2).copied().unwrap_or(0.0);
    rms.iter()
        .zip(&p99)
        .map(|(&r, &p)| {
            let outlier = r > NOT_NOMINAL_RATIO * median && r > NOT_NOMINAL_FLOOR_RAD;
            let large = p > NOT_NOMINAL_P99_FRACTION * threshold_rad;
            (outlier || large).then(|| {
                format!(
                    "does not look nominal (after the fit residual RMS {:.2}°, p99 {:.2}°; \
                     fleet median RMS {:.2}°): excluded from the fleet parameters",
                    r.to_degrees(),
                    p.to_degrees(),
                    median.to_degrees()
                )
            })
        })
        .collect()
}

/// The pieces every fit of one calibration shares.
struct Search<'a> {
    flights: &'a [RecordedFlight],
    params: &'a TwinParams,
    evaluations: &'a AtomicUsize,
    workers: usize,
    progress: &'a ProgressBar,
    huber_rad: f64,
}

impl Search<'_> {
    /// The same search with other twin settings (the fleet's fitted latency).
    fn with_params<'b>(&'b self, params: &'b TwinParams) -> Search<'b> {
        Search {
            flights: self.flights,
            params,
            evaluations: self.evaluations,
            workers: self.workers,
            progress: self.progress,
            huber_rad: self.huber_rad,
        }
    }

    fn context<'b>(
        &'b self,
        model: &'b Scenario,
        knobs: &'b [Knob],
        samples_used: &'b [Sample],
    ) -> Context<'b> {
        Context {
            flights: self.flights,
            scenario: model,
            params: self.params,
            knobs,
            samples: samples_used,
            huber_rad: self.huber_rad,
            evaluations: self.evaluations,
            workers: self.workers,
        }
    }

    fn fit(
        &self,
        model: &Scenario,
        knobs: &[Knob],
        samples_used: &[Sample],
        x0: &[f64],
        patience: usize,
    ) -> Result<Vec<f64>, CalibrateError> {
        let outcome = fit::fit(&self.context(model, knobs, samples_used), x0, patience);
        self.progress.inc(1);
        if !outcome.usable() {
            return Err(CalibrateError::NotConverged(format!(
                "{:?}, cost {}",
                outcome.termination, outcome.cost
            )));
        }
        Ok(outcome.x)
    }

    /// Puts the knobs the flights do not pin down back to their prior (noted) and refits the
    /// others; returns the intervals of those.
    fn drop_weak(
        &self,
        fitted: &mut Fitted,
        prior: &Scenario,
        samples_used: &[Sample],
    ) -> Result<Vec<Option<f64>>, CalibrateError> {
        let Fitted {
            model,
            knobs,
            x,
            notes,
        } = fitted;
        let intervals = self.intervals(model, knobs, samples_used, x);
        let weak: Vec<usize> = (0..knobs.len())
            .filter(|&j| !pinned_down(knobs[j], knobs[j].from_internal(x[j]), intervals[j]))
            .collect();
        if weak.is_empty() {
            return Ok(intervals);
        }
        for &j in weak.iter().rev() {
            let k = knobs.remove(j);
            let ci = intervals[j].map_or("∞".into(), |ci| format!("{ci:.3}"));
            notes.push((
                k,
                format!("not identifiable from these flights (±{ci}): kept at the prior"),
            ));
            x.remove(j);
        }
        apply_priors(model, prior, self.params, notes);
        self.progress.inc_length(1);
        self.progress
            .set_message("refitting the identifiable parameters");
        *x = self.fit(model, knobs, samples_used, x, PATIENCE)?;
        Ok(self.intervals(model, knobs, samples_used, x))
    }

    /// 95 % half-widths of the knobs in their own units (`None`: not determined).
    fn intervals(
        &self,
        model: &Scenario,
        knobs: &[Knob],
        samples_used: &[Sample],
        x: &[f64],
    ) -> Vec<Option<f64>> {
        let context = self.context(model, knobs, samples_used);
        let covariance = fit::covariance(&context, x);
        knobs
            .iter()
            .enumerate()
            .map(|(j, k)| {
                let sd_internal = covariance.as_ref()?[(j, j)].sqrt();
                let value = k.from_internal(x[j]);
                // Log knobs: d(value) = value · d(x).
                let sd = if k.logarithmic() {
                    value * sd_internal
                } else {
                    sd_internal
                };
                (sd.is_finite()).then_some(1.96 * sd)
            })
            .collect()
    }

    /// Per drone and axis, the residual statistics over the drone's usable frames.
    fn stats(
        &self,
        model: &Scenario,
        knobs: &[Knob],
        x: &[f64],
        drones: usize,
    ) -> Vec<[AxisStats; 2]> {
        let all: Vec<usize> = (0..drones).collect();
        let every = samples::select(self.flights, &all);
        let context = self.context(model, knobs, &every);
        let raw = context.raw(x);
        (0..drones)
            .map(|d| {
                [0, 1].map(|axis| {
                    let values: Vec<f64> = every
                        .iter()
                        .filter(|s| s.drone == d)
                        .filter_map(|s| raw.as_ref().map(|r| r[s.flight][s.drone][s.frame][axis]))
                        .collect();
                    AxisStats::of(&values)
                })
            })
            .collect()
    }
}
