//! The firmware's discrete options — the feed-forward source and how Θ̇^d/Θ̈^d are formed —
//! chosen by comparing fits: each alternative is fitted briefly from the current values, and
//! the best replaces the config's option only if it lowers the cost clearly.

use quadtwin_model::attitude::DesiredDerivatives;
use quadtwin_model::feedforward::FeedForward;
use quadtwin_model::scenario::Scenario;

use super::{ALTERNATIVE_PATIENCE, PATIENCE, Search, prior_values};
use crate::calibrate::CalibrateError;
use crate::calibrate::fit::{self, Outcome, Sample};
use crate::calibrate::knobs::Knob;

/// An alternative replaces the config's option only if it lowers the cost by this fraction.
const SWITCH_GAIN: f64 = 0.03;

/// A firmware option chosen by comparing fits.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DiscreteOption {
    /// The feed-forward source of eq. 15/23 and its low-pass.
    FeedForward,
    /// How the attitude loop's Θ̇^d and Θ̈^d are formed (eq. 8): zero, or a command filter.
    Derivatives,
}

impl DiscreteOption {
    /// What the terminal calls it.
    pub fn label(self) -> &'static str {
        match self {
            Self::FeedForward => "feed-forward",
            Self::Derivatives => "Θ̇^d/Θ̈^d",
        }
    }

    /// The model's choice, as the config names it.
    pub fn name(self, s: &Scenario) -> String {
        match self {
            Self::FeedForward => feed_forward_name(&s.feed_forward),
            Self::Derivatives => derivatives_name(&s.desired_derivatives),
        }
    }

    /// The models with each other form of this option (its continuous knob at a default).
    fn alternatives(self, s: &Scenario) -> Vec<Scenario> {
        let with = |f: &dyn Fn(&mut Scenario)| {
            let mut c = s.clone();
            f(&mut c);
            c
        };
        match self {
            Self::FeedForward => feed_forward_alternatives(&s.feed_forward)
                .into_iter()
                .map(|ff| with(&|c| c.feed_forward = ff))
                .collect(),
            Self::Derivatives => {
                let other = match s.desired_derivatives {
                    DesiredDerivatives::Zero => DesiredDerivatives::Filtered { cutoff_hz: 8.0 },
                    DesiredDerivatives::Filtered { .. } => DesiredDerivatives::Zero,
                };
                vec![with(&|c| c.desired_derivatives = other)]
            }
        }
    }

    /// The continuous knob only some of its forms have.
    fn own_knob(self) -> Knob {
        match self {
            Self::FeedForward => Knob::FeedForwardCutoff,
            Self::Derivatives => Knob::DerivativeCutoff,
        }
    }
}

impl Search<'_> {
    /// Tries the other forms of `option` from the fitted values and from the config's (the fit
    /// made with the other form may sit in a minimum of its own); keeps the best, refitted to
    /// convergence.
    /// Returns each form compared with its cost, the config's first.
    pub(super) fn compare(
        &self,
        option: DiscreteOption,
        model: &mut Scenario,
        knobs: &mut Vec<Knob>,
        samples_used: &[Sample],
        x: &mut Vec<f64>,
    ) -> Result<Vec<(String, f64)>, CalibrateError> {
        self.progress
            .set_message(format!("comparing {} forms", option.label()));
        let current_cost = fit::cost_at(&self.context(model, knobs, samples_used), x);
        let mut compared = vec![(option.name(model), current_cost)];
        let mut best: Option<(Scenario, Vec<Knob>, Outcome)> = None;
        for candidate in option.alternatives(model) {
            let candidate_knobs: Vec<Knob> = Knob::applicable(&candidate)
                .into_iter()
                .filter(|k| knobs.contains(k) || *k == option.own_knob())
                .collect();
            let from_fit: Vec<f64> = candidate_knobs
                .iter()
                .map(|k| match knobs.iter().position(|o| o == k) {
                    Some(j) => x[j],
                    None => k.to_internal(k.value(&candidate, self.params)),
                })
                .collect();
            // The fitted values may have absorbed what the other form explains (a slow
            // command filter mimics a loop without derivative feed-forward): try from the
            // config's values too.
            let from_prior = prior_values(&candidate_knobs, &candidate, self.params);
            let context = self.context(&candidate, &candidate_knobs, samples_used);
            let outcome = probe_then_fit(&context, [from_fit, from_prior], current_cost);
            self.progress.inc(1);
            compared.push((option.name(&candidate), outcome.cost));
            if outcome.usable()
                && outcome.cost < current_cost * (1.0 - SWITCH_GAIN)
                && best.as_ref().is_none_or(|(_, _, b)| outcome.cost < b.cost)
            {
                best = Some((candidate, candidate_knobs, outcome));
            }
        }
        if let Some((candidate, candidate_knobs, outcome)) = best {
            // Its fit already chose the better of two starts: go on from there to convergence.
            self.progress.inc_length(1);
            *x = self.fit(
                &candidate,
                &candidate_knobs,
                samples_used,
                &outcome.x,
                PATIENCE,
            )?;
            *model = candidate;
            *knobs = candidate_knobs;
        }
        Ok(compared)
    }
}

/// A probe's cost must be below this multiple of the current form's for the fit to go on.
const PROBE_LIMIT: f64 = 1.02;

/// Fits an alternative form from two starts: a short probe from each (side by side, each on one
/// thread, when there are two workers), then, if the better probe comes near `current_cost`, a longer fit from it. An
/// alternative whose short fit stays far above the current form's cost cannot lower it by
/// [`SWITCH_GAIN`]: its probe's cost is what is compared (an upper bound of its minimum).
fn probe_then_fit(context: &fit::Context<'_>, starts: [Vec<f64>; 2], current_cost: f64) -> Outcome {
    let [first, second] = if context.workers < 2 {
        starts.map(|x0| fit::probe(context, &x0))
    } else {
        let alone = fit::Context {
            workers: 1,
            ..*context
        };
        std::thread::scope(|scope| {
            let alone = &alone;
            starts
                .map(|x0| scope.spawn(move || fit::probe(alone, &x0)))
                .map(|h| h.join().unwrap_or_else(|e| std::panic::resume_unwind(e)))
        })
    };
    let best = if second.cost < first.cost {
        second
    } else {
        first
    };
    if !best.usable() || best.cost >= current_cost * PROBE_LIMIT {
        return best;
    }
    fit::fit(context, &best.x, ALTERNATIVE_PATIENCE)
}

/// The feed-forward forms other than `current`'s: zero, neighbour commands raw, low-passed.
fn feed_forward_alternatives(current: &FeedForward) -> Vec<FeedForward> {
    let form = |f: &FeedForward| match f {
        FeedForward::NeighbourCommands { lowpass_cutoff_hz } => Some(lowpass_cutoff_hz.is_some()),
        _ => None,
    };
    let same_form = |f: &FeedForward| {
        std::mem::discriminant(f) == std::mem::discriminant(current) && form(f) == form(current)
    };
    [
        FeedForward::Zero,
        FeedForward::NeighbourCommands {
            lowpass_cutoff_hz: None,
        },
        FeedForward::NeighbourCommands {
            lowpass_cutoff_hz: Some(10.0),
        },
    ]
    .into_iter()
    .filter(|f| !same_form(f))
    .collect()
}

/// The config's name of a feed-forward source, with its low-pass.
pub fn feed_forward_name(f: &FeedForward) -> String {
    match f {
        FeedForward::Zero => "zero".into(),
        FeedForward::JointSolve => "joint".into(),
        FeedForward::NeighbourCommands {
            lowpass_cutoff_hz: None,
        } => "neighbour-commands".into(),
        FeedForward::NeighbourCommands {
            lowpass_cutoff_hz: Some(hz),
        } => format!("neighbour-commands, low-pass {hz:.1} Hz"),
    }
}

/// The config's name of a Θ̇^d/Θ̈^d mode, with its cut-off.
pub fn derivatives_name(d: &DesiredDerivatives) -> String {
    match d {
        DesiredDerivatives::Zero => "zero".into(),
        DesiredDerivatives::Filtered { cutoff_hz } => format!("filtered, {cutoff_hz:.1} Hz"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_alternatives_are_the_two_other_feed_forward_forms() {
        let low_passed = FeedForward::NeighbourCommands {
            lowpass_cutoff_hz: Some(5.0),
        };
        let names = |f: &FeedForward| {
            feed_forward_alternatives(f)
                .iter()
                .map(feed_forward_name)
                .collect::<Vec<_>>()
        };
        assert_eq!(names(&low_passed), ["zero", "neighbour-commands"]);
        assert_eq!(
            names(&FeedForward::Zero),
            ["neighbour-commands", "neighbour-commands, low-pass 10.0 Hz"]
        );
    }

    #[test]
    fn the_derivative_modes_are_each_others_alternative() {
        let s = crate::twin_config::load(None).unwrap().scenario;
        let option = DiscreteOption::Derivatives;
        let other = option.alternatives(&s);
        assert_eq!(other.len(), 1);
        assert_ne!(option.name(&other[0]), option.name(&s));
        let back = option.alternatives(&other[0]);
        assert_eq!(
            option.name(&back[0]).starts_with("filtered"),
            option.name(&other[0]) == "zero"
        );
    }
}
