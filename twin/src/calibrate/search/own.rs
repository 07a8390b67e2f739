//! Each drone's own attitude loop: its k1Θ/ε², k2Θ/ε and motor lag, in two rounds after the
//! fleet's fit. Each round fits those of every nominal drone (gains on the tilted axes) with
//! everything else fixed (one joint fit: a drone's values move only its own residuals); a value
//! *differs* when it is beyond its 95 % interval and [`MIN_DIFFERENCE`] from the reference.
//! - [`Round::Screen`]: against the drones' median (one odd drone pulls the fleet's fit towards
//!   itself, so that against the fleet's value every drone could look different); the drones
//!   with a differing value are set aside and the fleet refitted from the others.
//! - [`Round::Decide`]: against the refitted fleet's values, from the first round's; a drone
//!   keeps its gains, its lag or both where they differ and lower its residuals (see
//!   [`choose`]); the others fly the fleet's.

use quadtwin_model::scenario::Scenario;

use super::{FleetFit, Search};
use crate::calibrate::CalibrateError;
use crate::calibrate::fit::Sample;
use crate::calibrate::knobs::{Knob, apply};
use crate::calibrate::samples;
use crate::engine::TwinParams;

/// Evaluations per knob (+1) of the own-loop fit at most (it starts from the fleet's fit).
const OWN_PATIENCE: usize = 6;
/// Least relative difference from the reference for a drone to keep a value of its own.
pub const MIN_DIFFERENCE: f64 = 0.05;
/// Drones fitted together from which on their median is the reference.
const MEDIAN_FROM_DRONES: usize = 3;
/// Gains or lag alone are preferred to both when they give all but this fraction of the
/// best option's improvement of the drone's RMS.
const TIE: f64 = 0.2;

/// What an own-loop fit is for, and what a drone's values are compared with.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Round {
    /// Which drones to set aside before the fleet is refitted: against the drones' median
    /// (three or more drones; the fleet's value otherwise), the fleet's fit still pulled by
    /// the odd drones.
    Screen,
    /// What the drones keep: against the refitted fleet's values, and only what lowers the
    /// drone's residuals.
    Decide,
}

/// A drone's own gains, or its own motor lag: what is kept or left together.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Group {
    drone: usize,
    lag: bool,
}

impl Group {
    fn of(knob: Knob) -> Self {
        Self {
            drone: knob.drone().unwrap_or(usize::MAX),
            lag: matches!(knob, Knob::OwnMotorTimeConstant(_)),
        }
    }
}

/// A drone's RMS over both axes, rad.
fn drone_rms(axes: &[crate::calibrate::outcome::AxisStats; 2]) -> f64 {
    (0.5 * (axes[0].rms_rad.powi(2) + axes[1].rms_rad.powi(2))).sqrt()
}

/// The drones' own attitude loops: the knobs, their internal values and 95 % half-widths.
#[derive(Debug, Clone, Default)]
pub struct OwnLoops {
    /// `Knob::OwnStiffness` / `OwnDamping` / `OwnMotorTimeConstant` of the drones that keep
    /// their own.
    pub knobs: Vec<Knob>,
    /// Internal (log) values.
    pub x: Vec<f64>,
    /// 95 % half-widths in the knobs' units.
    pub intervals: Vec<Option<f64>>,
}

impl OwnLoops {
    /// Sets them in `model`.
    pub fn apply_to(&self, model: &mut Scenario, params: &mut TwinParams) {
        apply(&self.knobs, &self.x, model, params);
    }

    /// The drones that have values of their own.
    pub fn drones(&self) -> Vec<usize> {
        self.drones_where(|_| true)
    }

    /// The drones that have attitude gains of their own.
    pub fn gain_drones(&self) -> Vec<usize> {
        self.drones_where(|k| !Group::of(k).lag)
    }

    /// The drones that have a motor lag of their own.
    pub fn lag_drones(&self) -> Vec<usize> {
        self.drones_where(|k| Group::of(k).lag)
    }

    fn drones_where(&self, keep: impl Fn(Knob) -> bool) -> Vec<usize> {
        let mut d: Vec<usize> = self
            .knobs
            .iter()
            .filter(|&&k| keep(k))
            .filter_map(|k| k.drone())
            .collect();
        d.sort_unstable();
        d.dedup();
        d
    }
}

impl Search<'_> {
    /// The own loops of the nominal drones after the fleet's fit. The drones that look
    /// different (their values against the drones' median) are set aside and the fleet's
    /// values refitted from the others — one odd drone pulls the first fit towards itself —
    /// then every nominal drone's own values are fitted again against those and kept where
    /// they also explain the drone's residuals better (the fleet refitted once more if a drone
    /// it was refitted from keeps values of its own). Returns the fleet's model and twin
    /// settings (`config` with the fleet's latency) and the own loops (not applied).
    pub(super) fn own_loops_stage(
        &self,
        fleet: &mut FleetFit,
        config: &TwinParams,
        tilted: [bool; 2],
    ) -> Result<(Scenario, TwinParams, OwnLoops), CalibrateError> {
        let nominal: Vec<usize> = (0..fleet.excluded.len())
            .filter(|&d| fleet.excluded[d].is_none())
            .collect();
        let knobs = own_knobs(&nominal, tilted);
        let (model, params) = fleet.applied(config);
        let first = self
            .with_params(&params)
            .fit_own_loops(&model, &knobs, None, Round::Screen)?;
        let shared = without(&nominal, &first.drones());
        if first.knobs.is_empty() || shared.is_empty() {
            return Ok((model, params, first));
        }
        self.refit_fleet(fleet, &samples::select(self.flights, &shared))?;
        let (model, params) = fleet.applied(config);
        // From the first round's values where it had them: a slow drone's lag fitted from the
        // fleet's can stop where its gains make up for part of it.
        let mut start = super::prior_values(&knobs, &model, &params);
        for (k, &x) in first.knobs.iter().zip(&first.x) {
            if let Some(j) = knobs.iter().position(|o| o == k) {
                start[j] = x;
            }
        }
        let own =
            self.with_params(&params)
                .fit_own_loops(&model, &knobs, Some(&start), Round::Decide)?;
        let flying_the_fleets = without(&nominal, &own.drones());
        // The fleet was refitted from `shared`: only a drone of those that now keeps values of
        // its own makes it refit again (one set aside that keeps none merely lent no data).
        if !own.drones().iter().any(|d| shared.contains(d)) || flying_the_fleets.is_empty() {
            return Ok((model, params, own));
        }
        self.refit_fleet(fleet, &samples::select(self.flights, &flying_the_fleets))?;
        let (model, params) = fleet.applied(config);
        if own.knobs.is_empty() {
            return Ok((model, params, own));
        }
        self.progress.inc_length(1);
        let (x, intervals) =
            self.with_params(&params)
                .fit_values(&model, &own.knobs, &own.drones(), &own.x)?;
        Ok((
            model,
            params,
            OwnLoops {
                knobs: own.knobs,
                x,
                intervals,
            },
        ))
    }

    /// Fits `knobs` (own values of some drones) in `model` (the fleet's fit applied, with
    /// `self.params` its twin settings) from `start` (`None`: the fleet's values); keeps those
    /// that differ clearly and, in the [`Round::Decide`], also explain their drone's residuals
    /// better ([`Self::worth_keeping`]).
    pub(super) fn fit_own_loops(
        &self,
        model: &Scenario,
        knobs: &[Knob],
        start: Option<&[f64]>,
        round: Round,
    ) -> Result<OwnLoops, CalibrateError> {
        let mut drones: Vec<usize> = knobs.iter().filter_map(|k| k.drone()).collect();
        drones.dedup();
        if knobs.is_empty() {
            return Ok(OwnLoops::default());
        }
        self.progress
            .set_message("fitting each drone's own attitude loop");
        let fleet = super::prior_values(knobs, model, self.params);
        let (x, intervals) = self.fit_values(model, knobs, &drones, start.unwrap_or(&fleet))?;
        let values: Vec<f64> = (0..knobs.len())
            .map(|j| knobs[j].from_internal(x[j]))
            .collect();
        let differs = |j: usize| {
            let median = match round {
                Round::Screen => reference(knobs, &values, j, drones.len()),
                Round::Decide => None,
            };
            // The median is an estimate as uncertain as the value: their difference's interval
            // is √2 times the value's.
            let widen = if median.is_some() {
                std::f64::consts::SQRT_2
            } else {
                1.0
            };
            let reference = median.unwrap_or_else(|| knobs[j].from_internal(fleet[j]));
            let margin = intervals[j].map_or(f64::INFINITY, |ci| {
                (widen * ci).max(MIN_DIFFERENCE * reference)
            });
            (values[j] - reference).abs() > margin
        };
        let mut differing: Vec<Group> = (0..knobs.len())
            .filter(|&j| differs(j))
            .map(|j| Group::of(knobs[j]))
            .collect();
        differing.dedup();
        let kept = match round {
            Round::Screen => differing,
            Round::Decide => self.worth_keeping(model, knobs, &x, &differing),
        };
        let chosen: Vec<usize> = (0..knobs.len())
            .filter(|&j| kept.contains(&Group::of(knobs[j])))
            .collect();
        Ok(OwnLoops {
            knobs: chosen.iter().map(|&j| knobs[j]).collect(),
            x: chosen.iter().map(|&j| x[j]).collect(),
            intervals: chosen.iter().map(|&j| intervals[j]).collect(),
        })
    }

    /// Of the `differing` groups (values `x` of `knobs`), those that explain their drone's
    /// residuals better: the fleet's values, the own gains, the own lags and both are
    /// each run once over the flights ([`choose`] then picks per drone).
    fn worth_keeping(
        &self,
        model: &Scenario,
        knobs: &[Knob],
        x: &[f64],
        differing: &[Group],
    ) -> Vec<Group> {
        if differing.is_empty() {
            return Vec::new();
        }
        let rms_with = |take: &dyn Fn(Group) -> bool| -> Vec<f64> {
            let chosen: Vec<usize> = (0..knobs.len())
                .filter(|&j| differing.contains(&Group::of(knobs[j])) && take(Group::of(knobs[j])))
                .collect();
            let subset: Vec<Knob> = chosen.iter().map(|&j| knobs[j]).collect();
            let values: Vec<f64> = chosen.iter().map(|&j| x[j]).collect();
            self.stats(model, &subset, &values, model.drones.len())
                .iter()
                .map(drone_rms)
                .collect()
        };
        let rms = Alternatives {
            fleet: rms_with(&|_| false),
            gains: rms_with(&|g| !g.lag),
            lag: rms_with(&|g| g.lag),
            both: rms_with(&|_| true),
        };
        (0..model.drones.len())
            .flat_map(|d| choose(d, differing, &rms))
            .collect()
    }

    /// `knobs` fitted on the samples of `drones` from the internal values `x0`, with their
    /// intervals.
    fn fit_values(
        &self,
        model: &Scenario,
        knobs: &[Knob],
        drones: &[usize],
        x0: &[f64],
    ) -> Result<(Vec<f64>, Vec<Option<f64>>), CalibrateError> {
        let samples_used: Vec<Sample> = samples::select(self.flights, drones);
        let x = self.fit(model, knobs, &samples_used, x0, OWN_PATIENCE)?;
        let intervals = self.intervals(model, knobs, &samples_used, &x);
        Ok((x, intervals))
    }
}

/// Each drone's RMS over both axes with the fleet's values, its own gains, its own lag, both.
struct Alternatives {
    fleet: Vec<f64>,
    gains: Vec<f64>,
    lag: Vec<f64>,
    both: Vec<f64>,
}

/// What drone `d` keeps of its `differing` groups: nothing if none lowers its RMS below the
/// fleet's values'; else its gains or its lag alone if that gives at least `1 − TIE` of the
/// best option's improvement, else both. (Improvements, not RMS ratios: at the mocap noise
/// floor a real difference in the gains may lower the RMS by well under 1 %.)
fn choose(d: usize, differing: &[Group], rms: &Alternatives) -> Vec<Group> {
    let gains = Group {
        drone: d,
        lag: false,
    };
    let lag = Group {
        drone: d,
        lag: true,
    };
    let options: Vec<(Vec<Group>, f64)> = [
        (vec![gains], rms.gains[d]),
        (vec![lag], rms.lag[d]),
        (vec![gains, lag], rms.both[d]),
    ]
    .into_iter()
    .filter(|(groups, r)| groups.iter().all(|g| differing.contains(g)) && r.is_finite())
    .collect();
    let best = options
        .iter()
        .map(|(_, r)| *r)
        .fold(f64::INFINITY, f64::min);
    let fleet = rms.fleet[d];
    if fleet.partial_cmp(&best) != Some(std::cmp::Ordering::Greater) {
        return Vec::new();
    }
    let alone = options
        .iter()
        .filter(|(groups, r)| groups.len() == 1 && fleet - *r >= (1.0 - TIE) * (fleet - best))
        .min_by(|a, b| a.1.total_cmp(&b.1));
    alone
        .or_else(|| options.last())
        .map(|(groups, _)| groups.clone())
        .unwrap_or_default()
}

/// `drones` without `these`.
fn without(drones: &[usize], these: &[usize]) -> Vec<usize> {
    drones
        .iter()
        .copied()
        .filter(|d| !these.contains(d))
        .collect()
}

/// Each of `drones`' own values: the gains of the tilted axes and the motor lag.
pub(super) fn own_knobs(drones: &[usize], tilted: [bool; 2]) -> Vec<Knob> {
    if !tilted.iter().any(|&t| t) {
        return Vec::new();
    }
    drones
        .iter()
        .flat_map(|&d| {
            (0..2)
                .filter(move |&a| tilted[a])
                .flat_map(move |a| [Knob::OwnStiffness(d, a), Knob::OwnDamping(d, a)])
                .chain([Knob::OwnMotorTimeConstant(d)])
        })
        .collect()
}

/// The median over the drones of the value of the kind of `knobs[j]` (`None`: fewer than
/// [`MEDIAN_FROM_DRONES`] drones fitted).
fn reference(knobs: &[Knob], values: &[f64], j: usize, drones: usize) -> Option<f64> {
    if drones < MEDIAN_FROM_DRONES {
        return None;
    }
    let mut same: Vec<f64> = (0..knobs.len())
        .filter(|&i| knobs[i].kind() == knobs[j].kind())
        .map(|i| values[i])
        .collect();
    same.sort_by(f64::total_cmp);
    let n = same.len();
    Some(if n % 2 == 1 {
        same[n / 2]
    } else {
        0.5 * (same[n / 2 - 1] + same[n / 2])
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_median_of_four_drones_ignores_the_odd_one() {
        let knobs = own_knobs(&[0, 1, 2, 3], [true, false]);
        assert_eq!(knobs.len(), 12);
        // Per drone: roll k1/ε², roll k2/ε, lag; drone 3 has a slow motor.
        let values = [
            400.0, 20.0, 0.010, 404.0, 20.2, 0.011, 398.0, 19.9, 0.010, 430.0, 22.0, 0.030,
        ];
        let lag_of_3 = 11;
        assert_eq!(knobs[lag_of_3], Knob::OwnMotorTimeConstant(3));
        assert!((reference(&knobs, &values, lag_of_3, 4).unwrap() - 0.0105).abs() < 1e-12);
        assert!((reference(&knobs, &values, 0, 4).unwrap() - 402.0).abs() < 1e-12);
        assert_eq!(reference(&knobs, &values, 0, 2), None);
    }

    #[test]
    fn a_drone_keeps_the_simplest_own_values_that_explain_its_residuals() {
        let both = [
            Group {
                drone: 0,
                lag: false,
            },
            Group {
                drone: 0,
                lag: true,
            },
        ];
        let rms = |fleet: f64, gains: f64, lag: f64, both: f64| Alternatives {
            fleet: vec![fleet],
            gains: vec![gains],
            lag: vec![lag],
            both: vec![both],
        };
        // A slow motor: the lag alone explains it.
        assert_eq!(
            choose(0, &both, &rms(0.064, 0.060, 0.0516, 0.0512)),
            vec![both[1]]
        );
        // Neither alone comes close: both.
        assert_eq!(
            choose(0, &both, &rms(0.065, 0.0625, 0.0574, 0.0545)),
            both.to_vec()
        );
        // Own values that do not help are not kept.
        assert!(choose(0, &both, &rms(0.0520, 0.0521, 0.0525, 0.0522)).is_empty());
        // A small improvement at the noise floor is one still.
        assert_eq!(
            choose(0, &both[..1], &rms(0.05213, 0.05189, f64::NAN, f64::NAN)),
            vec![both[0]]
        );
        // Only what differs can be kept.
        assert_eq!(
            choose(0, &both[..1], &rms(0.064, 0.050, 0.040, 0.039)),
            vec![both[0]]
        );
    }

    #[test]
    fn untilted_flights_give_no_own_values() {
        assert!(own_knobs(&[0, 1], [false, false]).is_empty());
    }
}
