//! Each drone's own attitude loop: gains and motor lag. After the fleet's fit, k1Θ/ε² and
//! k2Θ/ε of every nominal drone and tilted axis, and its motor time constant, are fitted with
//! everything else fixed (one joint fit: a drone's values move only its own residuals). A
//! drone keeps values of its own only where one differs clearly from the fleet's — beyond its
//! 95 % interval and by more than [`MIN_DIFFERENCE`] ([`MIN_LAG_DIFFERENCE`] for the motor
//! lag); the others fly the fleet's.

use quadtwin_model::scenario::Scenario;

use super::{FleetFit, Search};
use crate::calibrate::CalibrateError;
use crate::calibrate::fit::Sample;
use crate::calibrate::knobs::{Knob, apply};
use crate::calibrate::samples;
use crate::engine::TwinParams;

/// Evaluations per knob (+1) of the own-gains fit at most (it starts from the fleet's fit).
const OWN_PATIENCE: usize = 6;
/// Least relative difference from the fleet's value for a drone to keep a gain of its own.
pub const MIN_DIFFERENCE: f64 = 0.05;
/// …a motor lag of its own: drones' lags scatter by ~10 % around the fleet's from one flight
/// (the lag trades against the gains), and a lag within 25 % of the truth fits as well.
pub const MIN_LAG_DIFFERENCE: f64 = 0.25;

/// The drones' own gains: the knobs, their internal values and 95 % half-widths.
#[derive(Debug, Clone, Default)]
pub struct OwnGains {
    /// `Knob::OwnStiffness` / `Knob::OwnDamping` / `Knob::OwnMotorTimeConstant` of the drones
    /// that keep their own.
    pub knobs: Vec<Knob>,
    /// Internal (log) values.
    pub x: Vec<f64>,
    /// 95 % half-widths in the knobs' units.
    pub intervals: Vec<Option<f64>>,
}

impl OwnGains {
    /// Sets them in `model`.
    pub fn apply_to(&self, model: &mut Scenario, params: &mut TwinParams) {
        apply(&self.knobs, &self.x, model, params);
    }

    /// The drones that have gains of their own.
    pub fn drones(&self) -> Vec<usize> {
        let mut d: Vec<usize> = self.knobs.iter().filter_map(|k| k.drone()).collect();
        d.dedup();
        d
    }
}

impl Search<'_> {
    /// The own gains of the nominal drones after the fleet's fit. When a drone has gains of its
    /// own, the fleet's values are refitted from the drones that fly them, and the own gains
    /// fitted again against those. Returns the fleet's model and twin settings (`config` with
    /// the fleet's latency) and the own gains (not applied).
    pub(super) fn own_gains_stage(
        &self,
        fleet: &mut FleetFit,
        config: &TwinParams,
        tilted: [bool; 2],
    ) -> Result<(Scenario, TwinParams, OwnGains), CalibrateError> {
        let nominal: Vec<usize> = (0..fleet.excluded.len())
            .filter(|&d| fleet.excluded[d].is_none())
            .collect();
        let (model, params) = fleet.applied(config);
        let own = self.with_params(&params).fit_own_gains(
            &model,
            &nominal,
            tilted,
            &samples::select(self.flights, &nominal),
        )?;
        let own_loops = own.drones();
        let shared: Vec<usize> = nominal
            .iter()
            .copied()
            .filter(|d| !own_loops.contains(d))
            .collect();
        if own_loops.is_empty() || shared.is_empty() {
            return Ok((model, params, own));
        }
        self.refit_fleet(fleet, &samples::select(self.flights, &shared))?;
        let (model, params) = fleet.applied(config);
        let own = self.with_params(&params).fit_own_gains(
            &model,
            &own_loops,
            tilted,
            &samples::select(self.flights, &own_loops),
        )?;
        Ok((model, params, own))
    }

    /// Fits the own gains of `drones` on the axes `tilted` in `model` (the fleet's fit applied,
    /// with `self.params` its twin settings); keeps those of the drones that differ clearly.
    pub(super) fn fit_own_gains(
        &self,
        model: &Scenario,
        drones: &[usize],
        tilted: [bool; 2],
        samples_used: &[Sample],
    ) -> Result<OwnGains, CalibrateError> {
        if !tilted.contains(&true) {
            return Ok(OwnGains::default());
        }
        let knobs: Vec<Knob> = drones
            .iter()
            .flat_map(|&d| {
                (0..2)
                    .filter(move |&a| tilted[a])
                    .flat_map(move |a| [Knob::OwnStiffness(d, a), Knob::OwnDamping(d, a)])
                    .chain([Knob::OwnMotorTimeConstant(d)])
            })
            .collect();
        self.progress
            .set_message("fitting each drone's own attitude loop");
        let fleet = super::prior_values(&knobs, model, self.params);
        let x = self.fit(model, &knobs, samples_used, &fleet, OWN_PATIENCE)?;
        let intervals = self.intervals(model, &knobs, samples_used, &x);
        let reference = reference_values(&knobs, &x, &fleet, drones.len());
        let differs = |j: usize| {
            let (own, of_fleet) = (knobs[j].from_internal(x[j]), reference[j]);
            let least = match knobs[j] {
                Knob::OwnMotorTimeConstant(_) => MIN_LAG_DIFFERENCE,
                _ => MIN_DIFFERENCE,
            };
            let margin = intervals[j].map_or(f64::INFINITY, |ci| ci.max(least * of_fleet));
            (own - of_fleet).abs() > margin
        };
        let keep: Vec<usize> = drones
            .iter()
            .copied()
            .filter(|&d| (0..knobs.len()).any(|j| knobs[j].drone() == Some(d) && differs(j)))
            .collect();
        let kept = |j: &usize| knobs[*j].drone().is_some_and(|d| keep.contains(&d));
        let chosen: Vec<usize> = (0..knobs.len()).filter(kept).collect();
        Ok(OwnGains {
            knobs: chosen.iter().map(|&j| knobs[j]).collect(),
            x: chosen.iter().map(|&j| x[j]).collect(),
            intervals: chosen.iter().map(|&j| intervals[j]).collect(),
        })
    }
}

/// What each own value is compared with: with three drones or more the median of the drones'
/// own fitted values of that kind (one odd drone pulls the fleet's fit towards it, not the
/// median), else the fleet's value `fleet` (internal).
fn reference_values(knobs: &[Knob], x: &[f64], fleet: &[f64], drones: usize) -> Vec<f64> {
    let kind = |k: Knob| match k {
        Knob::OwnStiffness(_, a) => Knob::OwnStiffness(0, a),
        Knob::OwnDamping(_, a) => Knob::OwnDamping(0, a),
        Knob::OwnMotorTimeConstant(_) => Knob::OwnMotorTimeConstant(0),
        other => other,
    };
    (0..knobs.len())
        .map(|j| {
            if drones < 3 {
                return knobs[j].from_internal(fleet[j]);
            }
            let mut same: Vec<f64> = (0..knobs.len())
                .filter(|&i| kind(knobs[i]) == kind(knobs[j]))
                .map(|i| knobs[i].from_internal(x[i]))
                .collect();
            same.sort_by(f64::total_cmp);
            same[same.len() / 2]
        })
        .collect()
}
