//! Judging only what can be judged: a drone's residuals are compared with the threshold only
//! once the twin's prediction of it no longer depends on the state the twin started from, and
//! not while the inputs its commands depend on are missing.
//!
//! **Convergence.** While a drone is not judged, a shadow twin runs beside the engine's: the
//! same chain of models ([`Pipeline`]) started from a perturbed state — its attitude models
//! tilted by the perturbation angle in roll and pitch, its velocity estimates restarted from
//! the finite difference of two samples where the engine's starts cold (at the start) or
//! carries the gap's stale value (after a gap), its feed-forward (the broadcast commands of
//! eq. 17 and their low-pass) restarted from zero where the engine's carries what it has.
//! The feed-forward is the slowest of these states: the neighbours' commands feed each other
//! round after round (eq. 17), so an error there fades with the graph's slowest mode, a few
//! tenths of a second on the paper's ring. The outer and attitude loops are contracting,
//! so two twins fed the same measurements forget their initial states together; the drone is
//! judged once both predictions (and their desired attitudes) agree within
//! `agree_fraction` × the threshold for `agree_s`. The shadow stops once every drone is judged.
//!
//! **Stale inputs.** A drone's commands (eqs. 5, 15, 23) depend on its own and its neighbours'
//! broadcast states and, with a neighbour-command or joint feed-forward (eq. 17), on the
//! commands of its whole connected group. When one of these inputs has been missing for
//! `stale_input_s` — by default the velocity estimator's time constant 1/(2π f_c) plus the
//! attitude loop's 1/(ζω_n) = 2ε/k2Θ, the time over which a held input stops being a fair
//! guess of what the drones received — the drones it reaches are not judged from the start of
//! the gap (an excursion that began in the gap is dropped, one under way before it is ended
//! at the gap's start) until the input is back and the twin has re-converged.

use nalgebra::{Point3, UnitQuaternion};
use quadtwin_model::feedforward::FeedForward;
use quadtwin_model::formation::ReferenceSample;
use quadtwin_model::scenario::Scenario;

use super::MeasuredPose;
use super::attitude_model::AttitudeModelParams;
use super::output::{Judgement, NotJudgedReason};
use super::pipeline::Pipeline;

/// The judging rule's settings.
#[derive(Debug, Clone, PartialEq)]
pub struct JudgingParams {
    /// The two twins agree when roll, pitch and their set-points differ by less than this, rad.
    pub agree_rad: f64,
    /// …for at least this long, s.
    pub agree_s: f64,
    /// An input missing this long makes the drones it reaches not judged, s.
    pub stale_input_s: f64,
    /// Roll and pitch tilt of the shadow's initial attitude, rad.
    pub perturbation_rad: f64,
    /// Least time a drone stays not judged, s (`twin.warmup_s`).
    pub min_not_judged_s: f64,
}

impl JudgingParams {
    /// The default stale-input time of `scenario`: 1/(2π f_c) of the velocity estimator plus
    /// the slower roll/pitch envelope time constant 2ε/k2Θ of the attitude loop, s.
    pub fn default_stale_input_s(scenario: &Scenario) -> f64 {
        let estimator_s = 1.0 / (std::f64::consts::TAU * scenario.velocity_cutoff_hz);
        let gains = &scenario.attitude;
        let attitude_s = (0..2)
            .map(|axis| 2.0 * gains.epsilon / gains.k2[axis])
            .fold(0.0, f64::max);
        estimator_s + attitude_s
    }
}

#[derive(Debug, Clone)]
struct DroneJudging {
    judgement: Judgement,
    agree_since_s: Option<f64>,
    /// The last sample fed to the twins: (time, position).
    last_sample: Option<(f64, Point3<f64>)>,
    /// The shadow's velocity estimate is restarted from a finite difference at the next sample.
    seed_velocity: bool,
}

/// What the engine's twin did with a frame, for [`Judging::end_frame`].
#[derive(Debug, Clone, Copy)]
pub struct EngineRound<'a> {
    /// Flight time of the frame, s.
    pub t: f64,
    /// When the frame's set-points act at the drones, s.
    pub act_s: f64,
    /// r, ṙ, r̈ at `act_s`.
    pub reference: &'a ReferenceSample,
    /// The frame's poses, per drone.
    pub poses: &'a [Option<MeasuredPose>],
    /// The engine's twin after its round.
    pub primary: &'a Pipeline,
    /// The attitude models' parameters.
    pub model_params: &'a AttitudeModelParams,
}

/// A drone's inputs this frame, as the engine saw them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InputState {
    /// The start of the drone's run of missing samples, if it is missing now or its run ends
    /// with this frame.
    pub gap_start_s: Option<f64>,
    /// Whether the drone's pose is in this frame.
    pub present: bool,
}

/// The judging state of a formation.
#[derive(Debug, Clone)]
pub struct Judging {
    params: JudgingParams,
    drones: Vec<DroneJudging>,
    /// Per drone, the drones whose inputs reach its commands (itself included).
    inputs_of: Vec<Vec<usize>>,
    /// Per drone, whether its input is stale at this frame.
    stale: Vec<bool>,
    /// Whether a stale input came back with this frame (the shadow then restarts).
    returned: bool,
    shadow: Option<Pipeline>,
}

impl Judging {
    /// Every drone of `scenario` starts not judged (joining).
    pub fn new(scenario: &Scenario, params: JudgingParams) -> Self {
        let n = scenario.drones.len();
        let drone = DroneJudging {
            judgement: Judgement::NotJudged {
                since_s: 0.0,
                reason: NotJudgedReason::Joining,
            },
            agree_since_s: None,
            last_sample: None,
            seed_velocity: false,
        };
        Self {
            params,
            drones: vec![drone; n],
            inputs_of: inputs_of(scenario),
            stale: vec![false; n],
            returned: false,
            shadow: None,
        }
    }

    /// Drone `i`'s judgement at this frame.
    pub fn judgement(&self, i: usize) -> Judgement {
        self.drones[i].judgement
    }

    /// Whether the shadow twin is running.
    pub fn shadow_running(&self) -> bool {
        self.shadow.is_some()
    }

    /// Advances the shadow's attitude models to `t`.
    pub fn advance_to(&mut self, params: &AttitudeModelParams, t: f64) {
        if let Some(s) = self.shadow.as_mut() {
            s.advance_to(params, t);
        }
    }

    /// Notes which inputs are stale at `t` (before the residuals are judged): the drones they
    /// reach stop being judged from the gap's start. Pushes `(drone, cut_at_s)` for every drone
    /// that was judged until now, whose detectors are to be cut at `cut_at_s`.
    pub fn note_inputs(&mut self, t: f64, inputs: &[InputState], cuts: &mut Vec<(usize, f64)>) {
        self.returned = false;
        for (j, input) in inputs.iter().enumerate() {
            let stale = input
                .gap_start_s
                .is_some_and(|start| t - start >= self.params.stale_input_s);
            self.stale[j] = stale;
            if stale && input.present {
                self.returned = true;
            }
        }
        if !self.stale.contains(&true) {
            return;
        }
        for i in 0..self.drones.len() {
            let Some(&j) = self.inputs_of[i].iter().find(|&&j| self.stale[j]) else {
                continue;
            };
            let since_s = inputs[j].gap_start_s.unwrap_or(t);
            let d = &mut self.drones[i];
            d.agree_since_s = None;
            if d.judgement.is_judged() {
                cuts.push((i, since_s));
                d.judgement = Judgement::NotJudged {
                    since_s,
                    reason: NotJudgedReason::InputGap { drone: j },
                };
            }
        }
    }

    /// After the engine's round: feeds the shadow the frame's poses, (re)starts it from the
    /// engine's twin when needed, and judges again the drones whose two twins agree.
    pub fn end_frame(&mut self, round: &EngineRound<'_>) {
        let &EngineRound {
            t,
            poses,
            primary,
            model_params,
            ..
        } = round;
        let any_not_judged = self.drones.iter().any(|d| !d.judgement.is_judged());
        if !any_not_judged {
            self.shadow = None;
            self.note_samples(t, poses);
            return;
        }
        self.feed_shadow(round);
        let no_stale = !self.stale.iter().any(|&s| s);
        if self.returned || (self.shadow.is_none() && no_stale) {
            self.restart_shadow(poses, primary, model_params);
        }
        self.note_samples(t, poses);
        if let Some(shadow) = self.shadow.as_ref() {
            for (i, d) in self.drones.iter_mut().enumerate() {
                if d.judgement.is_judged() || self.inputs_of[i].iter().any(|&j| self.stale[j]) {
                    continue;
                }
                let agree = agreement_rad(primary, shadow, i)
                    .is_some_and(|diff| diff < self.params.agree_rad);
                if !agree {
                    d.agree_since_s = None;
                    continue;
                }
                let since = *d.agree_since_s.get_or_insert(t);
                let not_judged_since_s = match d.judgement {
                    Judgement::NotJudged { since_s, .. } => since_s,
                    Judgement::Judged => t,
                };
                if t - since >= self.params.agree_s
                    && t - not_judged_since_s >= self.params.min_not_judged_s
                {
                    d.judgement = Judgement::Judged;
                    d.agree_since_s = None;
                }
            }
        }
    }

    /// Runs the shadow on this frame as the engine's twin ran: measurements, models of drones
    /// first seen (perturbed), the velocity restarts due, the round.
    fn feed_shadow(&mut self, round: &EngineRound<'_>) {
        let &EngineRound {
            t,
            act_s,
            reference,
            poses,
            primary,
            model_params,
        } = round;
        let Some(shadow) = self.shadow.as_mut() else {
            return;
        };
        for (i, pose) in poses.iter().enumerate() {
            if let Some(p) = pose {
                shadow.outer_mut().measure(i, t, p.position_in_world_m);
                if !shadow.has_model(i) && primary.has_model(i) {
                    shadow.start_model(i, model_params, tilted(p, &self.params));
                }
            }
        }
        for (i, d) in self.drones.iter_mut().enumerate() {
            let (Some(p), Some((t0, p0))) = (poses.get(i).copied().flatten(), d.last_sample) else {
                continue;
            };
            if d.seed_velocity && t > t0 {
                let v = (p.position_in_world_m - p0) / (t - t0);
                shadow
                    .outer_mut()
                    .restart_estimate(i, t, p.position_in_world_m, v);
                d.seed_velocity = false;
            }
        }
        shadow.round(act_s, reference);
    }

    /// The shadow from the engine's twin as it is now, every drone not judged perturbed.
    fn restart_shadow(
        &mut self,
        poses: &[Option<MeasuredPose>],
        primary: &Pipeline,
        model_params: &AttitudeModelParams,
    ) {
        let mut shadow = primary.clone();
        for (i, d) in self.drones.iter_mut().enumerate() {
            if d.judgement.is_judged() {
                continue;
            }
            d.agree_since_s = None;
            d.seed_velocity = true;
            shadow
                .outer_mut()
                .restart_feed_forward(i, nalgebra::Vector2::zeros());
            if let Some(p) = poses.get(i).copied().flatten()
                && primary.has_model(i)
            {
                shadow.start_model(i, model_params, tilted(&p, &self.params));
            }
        }
        self.shadow = Some(shadow);
    }

    fn note_samples(&mut self, t: f64, poses: &[Option<MeasuredPose>]) {
        for (d, pose) in self.drones.iter_mut().zip(poses) {
            if let Some(p) = pose {
                d.last_sample = Some((t, p.position_in_world_m));
            }
        }
    }
}

/// The measured attitude tilted by the perturbation in roll and pitch.
fn tilted(pose: &MeasuredPose, params: &JudgingParams) -> UnitQuaternion<f64> {
    let a = params.perturbation_rad;
    pose.world_from_body * UnitQuaternion::from_euler_angles(a, a, 0.0)
}

/// The largest difference of roll, pitch and their set-points between the two twins, rad.
fn agreement_rad(primary: &Pipeline, shadow: &Pipeline, i: usize) -> Option<f64> {
    let a = primary.predicted_rpy_rad(i)?;
    let b = shadow.predicted_rpy_rad(i)?;
    let da = primary.output(i).desired_rpy_rad;
    let db = shadow.output(i).desired_rpy_rad;
    let wrap = quadtwin_model::attitude::wrap_angle;
    Some(
        [
            wrap(a.x - b.x),
            wrap(a.y - b.y),
            wrap(da.x - db.x),
            wrap(da.y - db.y),
        ]
        .iter()
        .fold(0.0, |m, x| m.max(x.abs())),
    )
}

/// Per drone, the drones whose inputs reach its commands: itself and its neighbours, and with
/// a feed-forward built from the neighbours' commands (or solved jointly), every drone
/// connected to it.
fn inputs_of(scenario: &Scenario) -> Vec<Vec<usize>> {
    let graph = &scenario.graph;
    let n = graph.len();
    let transitive = !matches!(scenario.feed_forward, FeedForward::Zero);
    (0..n)
        .map(|i| {
            let mut reached = vec![false; n];
            reached[i] = true;
            let mut frontier = vec![i];
            while let Some(k) = frontier.pop() {
                for &j in graph.neighbours(k) {
                    if !reached[j] {
                        reached[j] = true;
                        if transitive {
                            frontier.push(j);
                        }
                    }
                }
            }
            (0..n).filter(|&j| reached[j]).collect()
        })
        .collect()
}
