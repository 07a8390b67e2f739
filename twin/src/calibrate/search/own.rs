//! Each drone's own attitude-loop gains. After the fleet's fit, k1Θ/ε² and k2Θ/ε of every
//! nominal drone and tilted axis are fitted with everything else fixed (one joint fit: a
//! drone's gains move only its own residuals). A drone keeps gains of its own only where they
//! differ clearly from the fleet's — beyond their 95 % interval and by more than
//! [`MIN_DIFFERENCE`]; the others fly the fleet's.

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

/// The drones' own gains: the knobs, their internal values and 95 % half-widths.
#[derive(Debug, Clone, Default)]
pub struct OwnGains {
    /// `Knob::OwnStiffness` / `Knob::OwnDamping` of the drones that keep their own.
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
        if own_loops.is_empty() {
            return Ok((model, params, own));
        }
        let shared: Vec<usize> = nominal
            .into_iter()
            .filter(|d| !own_loops.contains(d))
            .collect();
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
        let knobs: Vec<Knob> = drones
            .iter()
            .flat_map(|&d| {
                (0..2)
                    .filter(move |&a| tilted[a])
                    .flat_map(move |a| [Knob::OwnStiffness(d, a), Knob::OwnDamping(d, a)])
            })
            .collect();
        if knobs.is_empty() {
            return Ok(OwnGains::default());
        }
        self.progress
            .set_message("fitting each drone's own attitude loop");
        let fleet = super::prior_values(&knobs, model, self.params);
        let x = self.fit(model, &knobs, samples_used, &fleet, OWN_PATIENCE)?;
        let intervals = self.intervals(model, &knobs, samples_used, &x);
        let differs = |j: usize| {
            let (own, of_fleet) = (
                knobs[j].from_internal(x[j]),
                knobs[j].from_internal(fleet[j]),
            );
            let margin = intervals[j].map_or(f64::INFINITY, |ci| ci.max(MIN_DIFFERENCE * of_fleet));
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
