//! The least-squares fit: Levenberg–Marquardt (the `levenberg-marquardt` crate) over the twin's
//! residuals, with a Huber loss so that a short anomaly does not bias the fit, a
//! finite-difference Jacobian whose columns are evaluated in parallel, and the covariance of
//! the estimate for the confidence intervals.

use std::sync::atomic::{AtomicUsize, Ordering};

use levenberg_marquardt::TerminationReason;
use quadtwin_model::scenario::Scenario;

use super::knobs::{Knob, apply};
use super::recorded::RecordedFlight;
use super::residuals::{self, FlightResiduals};
use crate::engine::TwinParams;
use crate::least_squares::{self, DMatrix, DVector, Until};

/// The scaled residual given to a sample whose prediction is not finite (and to every sample
/// of a candidate out of bounds).
const NOT_FINITE_Z: f64 = 1e6;

/// One residual sample: flight, drone and frame indices (both axes are used).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Sample {
    /// Index into the flights.
    pub flight: usize,
    /// Drone index.
    pub drone: usize,
    /// Frame index.
    pub frame: usize,
}

/// What every evaluation shares.
#[derive(Debug)]
pub struct Context<'a> {
    /// The recorded flights.
    pub flights: &'a [RecordedFlight],
    /// The model the knobs are set in.
    pub scenario: &'a Scenario,
    /// The twin's settings the latency is set in.
    pub params: &'a TwinParams,
    /// What is fitted.
    pub knobs: &'a [Knob],
    /// The samples fitted.
    pub samples: &'a [Sample],
    /// Huber transition, rad: residuals beyond it count linearly.
    pub huber_rad: f64,
    /// Evaluations so far (each is a run of the twin over every flight).
    pub evaluations: &'a AtomicUsize,
    /// Threads the Jacobian's columns are evaluated on.
    pub workers: usize,
}

impl Context<'_> {
    /// The model with the knobs at the internal values `x`.
    pub fn model(&self, x: &[f64]) -> (Scenario, TwinParams) {
        let mut scenario = self.scenario.clone();
        let mut params = self.params.clone();
        apply(self.knobs, x, &mut scenario, &mut params);
        (scenario, params)
    }

    /// The twin's raw residuals of every flight at `x`.
    pub fn raw(&self, x: &[f64]) -> Option<Vec<FlightResiduals>> {
        self.evaluations.fetch_add(1, Ordering::Relaxed);
        let (scenario, params) = self.model(x);
        self.flights
            .iter()
            .map(|f| residuals::run(f, &scenario, &params))
            .collect()
    }

    /// Whether every knob at `x` is within its bounds around its value in the base model.
    fn within_bounds(&self, x: &[f64]) -> bool {
        self.knobs.iter().zip(x).all(|(k, &xi)| {
            let (lo, hi) = k.bounds(k.value(self.scenario, self.params));
            (lo..=hi).contains(&k.from_internal(xi))
        })
    }

    /// The fit's residual vector at `x`: per sample and axis ψ(r/δ) with the Huber ψ.
    pub fn vector(&self, x: &[f64]) -> Option<DVector<f64>> {
        if !self.within_bounds(x) {
            let rejected = huber_psi(NOT_FINITE_Z);
            return Some(DVector::from_element(self.samples.len() * 2, rejected));
        }
        let raw = self.raw(x)?;
        let mut out = Vec::with_capacity(self.samples.len() * 2);
        for s in self.samples {
            let r = raw[s.flight][s.drone][s.frame];
            for value in r {
                // A candidate whose model blows up gets a large residual, not none: the
                // optimizer then shrinks its step instead of giving up.
                let z = if value.is_finite() {
                    value / self.huber_rad
                } else {
                    NOT_FINITE_Z
                };
                out.push(huber_psi(z));
            }
        }
        Some(DVector::from_vec(out))
    }

    /// Forward-difference Jacobian at `x` (given the residuals `r0` there), groups of columns
    /// in parallel. A drone's own gains move only that drone's residuals, so the same gain of
    /// every drone is perturbed in one evaluation ([`column_groups`]) and each drone's rows
    /// are taken from it.
    pub fn jacobian(&self, x: &[f64], r0: &DVector<f64>) -> Option<DMatrix<f64>> {
        let n = x.len();
        if n == 0 {
            return Some(DMatrix::zeros(r0.len(), 0));
        }
        let groups = column_groups(self.knobs);
        let workers = self.workers.clamp(1, groups.len());
        let group_columns = |g: &[usize]| -> Option<Columns> {
            let mut xg = x.to_vec();
            for &j in g {
                xg[j] += self.knobs[j].step();
            }
            let delta = self.vector(&xg)? - r0;
            Some(g.iter().map(|&j| (j, self.column_of(j, &delta))).collect())
        };
        let found: Vec<Option<Columns>> = std::thread::scope(|scope| {
            let handles: Vec<_> = (0..workers)
                .map(|w| {
                    let (groups, group_columns) = (&groups, &group_columns);
                    scope.spawn(move || {
                        (w..groups.len())
                            .step_by(workers)
                            .map(|k| group_columns(&groups[k]))
                            .collect::<Vec<_>>()
                    })
                })
                .collect();
            handles
                .into_iter()
                .flat_map(|h| h.join().unwrap_or_else(|_| vec![None]))
                .collect()
        });
        let mut columns = vec![None; n];
        for (j, column) in found
            .into_iter()
            .collect::<Option<Vec<_>>>()?
            .into_iter()
            .flatten()
        {
            columns[j] = Some(column);
        }
        let columns: Option<Vec<DVector<f64>>> = columns.into_iter().collect();
        Some(DMatrix::from_columns(&columns?))
    }

    /// Knob `j`'s column from the residual change of its group's perturbation: all rows for a
    /// fleet knob, its drone's rows only for a drone's own gain.
    fn column_of(&self, j: usize, delta: &DVector<f64>) -> DVector<f64> {
        let knob = self.knobs[j];
        let mut column = delta / knob.step();
        if let Some(d) = knob.drone() {
            for (k, s) in self.samples.iter().enumerate() {
                if s.drone != d {
                    column[2 * k] = 0.0;
                    column[2 * k + 1] = 0.0;
                }
            }
        }
        column
    }
}

/// Jacobian columns by knob index.
type Columns = Vec<(usize, DVector<f64>)>;

/// The Jacobian's columns perturbed together: each fleet knob alone; the drones' own gains by
/// kind (the k-th own gain of every drone in one group), since they move disjoint rows.
fn column_groups(knobs: &[Knob]) -> Vec<Vec<usize>> {
    let mut groups: Vec<Vec<usize>> = Vec::new();
    let mut own: Vec<(Knob, Vec<usize>)> = Vec::new();
    for (j, &k) in knobs.iter().enumerate() {
        let Some(kind) = k.kind() else {
            groups.push(vec![j]);
            continue;
        };
        match own.iter_mut().find(|(o, _)| *o == kind) {
            Some((_, g)) => g.push(j),
            None => own.push((kind, vec![j])),
        }
    }
    groups.extend(own.into_iter().map(|(_, g)| g));
    groups
}

/// Huber's ψ written so that ψ(z)² is twice Huber's ρ(z): z inside ±1, √(2|z| − 1) outside.
fn huber_psi(z: f64) -> f64 {
    if z.abs() <= 1.0 {
        z
    } else {
        z.signum() * (2.0 * z.abs() - 1.0).sqrt()
    }
}

/// The result of one fit.
#[derive(Debug)]
pub struct Outcome {
    /// The internal knob values at the end.
    pub x: Vec<f64>,
    /// Σψ² / 2 at the end.
    pub cost: f64,
    /// Why the optimizer stopped.
    pub termination: TerminationReason,
}

impl Outcome {
    /// Whether the optimizer ended at a usable point: a minimum, or the evaluation limit; not
    /// a model that could not be evaluated (NaN) or a numerical failure.
    pub fn usable(&self) -> bool {
        let stopped_well = self.termination.was_successful()
            || matches!(
                self.termination,
                TerminationReason::LostPatience | TerminationReason::NoImprovementPossible(_)
            );
        stopped_well && self.cost.is_finite() && self.x.iter().all(|v| v.is_finite())
    }
}

/// Fits the knobs of `context` from the internal start `x0`, with at most `patience` × (knobs
/// + 1) evaluations.
pub fn fit(context: &Context<'_>, x0: &[f64], patience: usize) -> Outcome {
    let until = Until {
        patience,
        ftol: least_squares::FTOL,
        max_steps: None,
    };
    fit_until(context, x0, until)
}

/// A quick first fit from `x0`, at most [`PROBE.max_steps`](PROBE) steps: its cost is above
/// the minimum's, near it once a step lowers the cost by less than 1 %.
pub fn probe(context: &Context<'_>, x0: &[f64]) -> Outcome {
    fit_until(context, x0, PROBE)
}

/// When a [`probe`] stops.
const PROBE: Until = Until {
    patience: 1,
    ftol: 1e-2,
    max_steps: Some(3),
};

fn fit_until(context: &Context<'_>, x0: &[f64], until: Until) -> Outcome {
    if x0.is_empty() {
        return Outcome {
            x: Vec::new(),
            cost: cost_at(context, x0),
            termination: TerminationReason::NoParameters,
        };
    }
    let (x, report) = least_squares::minimize_until(x0, until, &|x| context.vector(x), &|x, r0| {
        context.jacobian(x, r0)
    });
    Outcome {
        x,
        cost: report.objective_function,
        termination: report.termination,
    }
}

/// ½Σψ² at `x` (NaN if the twin cannot be run there).
pub fn cost_at(context: &Context<'_>, x: &[f64]) -> f64 {
    context
        .vector(x)
        .map_or(f64::NAN, |r| r.norm_squared() / 2.0)
}

/// The covariance of the internal knob values at `x`: s² (JᵀJ)⁻¹, s² the residual variance per
/// degree of freedom, inflated for the residuals' correlation in time (lag-one
/// autocorrelation ρ: the effective sample count is n(1 − ρ)/(1 + ρ)); in units of the huber
/// scale (ψ is linear near the optimum).
pub fn covariance(context: &Context<'_>, x: &[f64]) -> Option<DMatrix<f64>> {
    let r = context.vector(x)?;
    let j = context.jacobian(x, &r)?;
    let (m, n) = j.shape();
    if m <= n {
        return None;
    }
    let s2 = r.norm_squared() / (m - n) as f64;
    let rho = lag_one_autocorrelation(r.as_slice()).clamp(0.0, 0.99);
    let inflation = (1.0 + rho) / (1.0 - rho);
    let information = j.transpose() * &j;
    information
        .try_inverse()
        .map(|inverse| inverse * (s2 * inflation))
}

/// Lag-one autocorrelation of a residual series (samples alternate roll, pitch: lag 2).
fn lag_one_autocorrelation(r: &[f64]) -> f64 {
    let lag = 2;
    if r.len() <= lag {
        return 0.0;
    }
    let mean = r.iter().sum::<f64>() / r.len() as f64;
    let var: f64 = r.iter().map(|v| (v - mean).powi(2)).sum();
    if var <= 0.0 {
        return 0.0;
    }
    let cov: f64 = r
        .iter()
        .zip(&r[lag..])
        .map(|(a, b)| (a - mean) * (b - mean))
        .sum();
    cov / var
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn own_gains_of_different_drones_share_a_group_and_fleet_knobs_stand_alone() {
        let knobs = [
            Knob::Latency,
            Knob::OwnStiffness(0, 0),
            Knob::OwnDamping(0, 0),
            Knob::OwnStiffness(2, 0),
            Knob::OwnDamping(2, 0),
            Knob::OwnStiffness(2, 1),
        ];
        assert_eq!(
            column_groups(&knobs),
            vec![vec![0], vec![1, 3], vec![2, 4], vec![5]]
        );
    }

    #[test]
    fn huber_psi_squared_is_twice_huber_rho() {
        for z in [-3.0_f64, -1.0, -0.5, 0.0, 0.2, 1.0, 2.5] {
            let rho = if z.abs() <= 1.0 {
                0.5 * z * z
            } else {
                z.abs() - 0.5
            };
            assert!((huber_psi(z).powi(2) - 2.0 * rho).abs() < 1e-12, "{z}");
        }
    }

    #[test]
    fn autocorrelation_of_a_smooth_series_is_near_one_and_of_alternating_signs_negative() {
        let smooth: Vec<f64> = (0..400).map(|k| ((k / 2) as f64 * 0.01).sin()).collect();
        assert!(lag_one_autocorrelation(&smooth) > 0.9);
        let alternating: Vec<f64> = (0..400)
            .map(|k| if (k / 2) % 2 == 0 { 1.0 } else { -1.0 })
            .collect();
        assert!(lag_one_autocorrelation(&alternating) < -0.9);
    }
}
