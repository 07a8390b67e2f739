//! The fleet's parameters: the main fit, the discrete options compared, the drones that do
//! not fit the fleet left out (those whose loop merely differs get values of their own later;
//! those that do not look nominal even so are excluded), the knobs the flights do not pin down
//! put back to their prior.

use quadtwin_model::scenario::Scenario;

use super::own::{Round, own_knobs};
use super::{DiscreteOption, Fitted, FleetFit, Notes, PATIENCE, Search, not_nominal, prior_values};
use crate::calibrate::CalibrateError;
use crate::calibrate::fit::Sample;
use crate::calibrate::knobs::Knob;
use crate::calibrate::samples;

impl Search<'_> {
    /// Fits the fleet's `knobs` (the others `notes`d at their prior) to every drone's samples.
    pub(super) fn fit_fleet(
        &self,
        scenario: &Scenario,
        mut knobs: Vec<Knob>,
        notes: Notes,
        tilted: [bool; 2],
    ) -> Result<FleetFit, CalibrateError> {
        let all: Vec<usize> = (0..scenario.drones.len()).collect();
        let mut samples_used = samples::select(self.flights, &all);
        let prior = prior_values(&knobs, scenario, self.params);
        self.progress
            .set_message("fitting the attitude loop, latency and filters");
        let mut model = scenario.clone();
        let mut x = self.fit(&model, &knobs, &samples_used, &prior, PATIENCE)?;
        let mut compared = Vec::new();
        for option in [DiscreteOption::FeedForward, DiscreteOption::Derivatives] {
            let forms = self.compare(option, &mut model, &mut knobs, &samples_used, &mut x)?;
            compared.push((option, forms));
        }
        let excluded = self.leave_out_misfits(&model, &knobs, &mut x, &mut samples_used, tilted)?;
        self.progress.set_message("confidence intervals");
        let mut fitted = Fitted {
            model,
            knobs,
            x,
            notes,
        };
        let intervals = self.drop_weak(&mut fitted, scenario, &samples_used)?;
        Ok(FleetFit {
            model: fitted.model,
            knobs: fitted.knobs,
            x: fitted.x,
            intervals,
            notes: fitted.notes,
            compared,
            excluded,
        })
    }

    /// Refits the fleet's knobs from their values on `samples_used` only (the drones that fly
    /// the fleet's values), with their intervals.
    pub(super) fn refit_fleet(
        &self,
        fleet: &mut FleetFit,
        samples_used: &[Sample],
    ) -> Result<(), CalibrateError> {
        self.progress
            .set_message("refitting the fleet without the drones with loops of their own");
        self.progress.inc_length(1);
        fleet.x = self.fit(
            &fleet.model,
            &fleet.knobs,
            samples_used,
            &fleet.x,
            PATIENCE / 2,
        )?;
        fleet.intervals = self.intervals(&fleet.model, &fleet.knobs, samples_used, &fleet.x);
        Ok(())
    }

    /// Leaves the drones that do not fit the fleet's parameters out of them and refits without
    /// them (from the config's values). A drone that fits with an attitude loop of its own stays
    /// nominal (its own values are fitted later); the others are excluded, with why.
    fn leave_out_misfits(
        &self,
        model: &Scenario,
        knobs: &[Knob],
        x: &mut Vec<f64>,
        samples_used: &mut Vec<Sample>,
        tilted: [bool; 2],
    ) -> Result<Vec<Option<String>>, CalibrateError> {
        let drones = model.drones.len();
        let mut after = self.stats(model, knobs, x, drones);
        let misfits: Vec<usize> = not_nominal(&after, self.params.threshold_rad)
            .iter()
            .enumerate()
            .filter_map(|(d, why)| why.as_ref().map(|_| d))
            .collect();
        if misfits.is_empty() {
            return Ok(vec![None; drones]);
        }
        let kept: Vec<usize> = (0..drones).filter(|d| !misfits.contains(d)).collect();
        if kept.is_empty() {
            return Err(CalibrateError::NotEnoughData(
                "no drone looks nominal after the fit: calibrate from a nominal flight".into(),
            ));
        }
        let (fleet_model, fleet_params) = self.context(model, knobs, samples_used).model(x);
        let own_search = self.with_params(&fleet_params);
        let own = own_search.fit_own_loops(
            &fleet_model,
            &own_knobs(&misfits, tilted),
            None,
            Round::Screen,
        )?;
        let with_own = own_search.stats(&fleet_model, &own.knobs, &own.x, drones);
        for &d in &misfits {
            after[d] = with_own[d];
        }
        let excluded = not_nominal(&after, self.params.threshold_rad);
        self.progress
            .set_message("refitting without the drones that do not fit the fleet");
        *samples_used = samples::select(self.flights, &kept);
        self.progress.inc_length(1);
        // The fit with those drones may sit anywhere.
        let restart = prior_values(knobs, model, self.params);
        *x = self.fit(model, knobs, samples_used, &restart, PATIENCE)?;
        Ok(excluded)
    }
}
