//! `reference.start = "auto"`: when did the reference start? Estimated from the frames of the
//! motion's first [`WINDOW_S`] seconds (replay and live alike, see `engine::auto_start`), in
//! two steps:
//!
//! 1. a first guess τ₀ from the leaders' reference error (the b_i term of eq. 5,
//!    [`estimate_start`]): fast, but biased early by the leader's tracking lag, which it
//!    absorbs into τ (~5 frames on the paper's circle);
//! 2. the closed-loop refinement: the twin itself (controllers, feed-forward, attitude models)
//!    is run over the window with r(t − τ) and the measured poses, and τ minimizes
//!    J(τ) = Σ_k Σ_i |θ_ik − θ̂_ik(τ)|², the squared pitch/roll residuals of every drone. At the
//!    true τ the twin predicts what the drones did, lag included, so the minimum is not
//!    biased by it: a grid of [`GRID_STEP_S`] over ±[`GRID_HALF_WIDTH_S`] around τ₀, then
//!    golden-section search to [`TOLERANCE_S`].
//!
//! The uncertainty is a jackknife over [`BLOCKS`] consecutive time blocks of the window: J is
//! evaluated per block at τ* and τ* ± [`CURVATURE_STEP_S`], each leave-one-block-out sum is
//! fitted by a parabola, and the spread of their minima gives σ_J (the residuals are correlated
//! in time, so a white-noise formula would understate it). The twin resolves time on its model
//! steps h = 1 / `model_rate_hz` (the drones, on their own control steps), so a timing within
//! one step is not resolved: the reported σ = √(σ_J² + h²/12), the jackknife and a uniform
//! distribution over one step. (On the simulator's flights the estimate is 0.45 ms early,
//! the mean of the simulator's delivery of each frame on its next 1 kHz physics step.)

use nalgebra::Vector2;
use quadtwin_ingest::Nanos;
use quadtwin_model::alignment::{LeaderTrack, estimate_start};
use quadtwin_model::reference::Reference;
use quadtwin_model::scenario::Scenario;
use serde::Serialize;

use crate::engine::{Engine, MeasuredPose, TwinEvent, TwinFrame, TwinParams, TwinSetup, TwinSink};
use crate::error::Context as _;

/// Seconds of motion after the leader's onset that the estimate uses.
pub const WINDOW_S: f64 = 5.0;
/// The twin's trial runs start this long before the onset (the drones are at rest there).
const LEAD_S: f64 = 1.0;
/// Residuals are summed from this long before the onset.
const COST_LEAD_S: f64 = 0.5;
/// Step of the grid around the first guess, s.
pub const GRID_STEP_S: f64 = 0.01;
/// Half-width of that grid, s.
pub const GRID_HALF_WIDTH_S: f64 = 0.08;
/// The golden-section search stops when the bracket is this narrow, s.
pub const TOLERANCE_S: f64 = 2e-5;
/// Step of the parabolas of the jackknife, s.
pub const CURVATURE_STEP_S: f64 = 0.002;
/// Blocks of the jackknife.
pub const BLOCKS: usize = 5;

/// The estimated start, as reported (`reference_alignment` of the JSON report).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct AlignmentReport {
    /// Flight time (from the first frame) of the reference's time 0, s.
    pub offset_s: f64,
    /// Its standard uncertainty, s: the jackknife's and the twin's time resolution.
    pub sigma_s: f64,
    /// RMS of the leaders' reference error (eq. 5's b_i term) at the first guess, m.
    pub rms_error_m: f64,
    /// Leader samples fitted.
    pub samples: usize,
    /// When the first leader started moving, s.
    pub onset_s: f64,
    /// The first guess from the leaders' reference error alone (step 1), s.
    pub first_guess_s: f64,
    /// RMS pitch/roll residual of the twin over the window at the estimate, degrees.
    pub residual_rms_deg: f64,
    /// Flight time at which the estimate was made (the end of the window), s.
    pub estimated_at_s: f64,
}

impl AlignmentReport {
    /// One line for the terminal and the viewer's event log.
    pub fn describe(&self) -> String {
        format!(
            "reference start (auto): {:.4} s after the first frame ± {:.2} ms (leaders moved at \
             {:.2} s; first guess {:.4} s from {} leader samples; twin residual {:.3}° rms over \
             the window); the twin was re-initialized with it at {:.2} s",
            self.offset_s,
            self.sigma_s * 1e3,
            self.onset_s,
            self.first_guess_s,
            self.samples,
            self.residual_rms_deg,
            self.estimated_at_s
        )
    }
}

/// The frames an estimate is made from: recording time and each drone's pose.
pub type Frames = [(Nanos, Vec<Option<MeasuredPose>>)];

/// Estimates the start of the reference of `scenario` from `frames` (flight time 0 at
/// `origin`), which must reach [`WINDOW_S`] past the leader's onset of motion or the end of
/// the flight. Returns the shifted reference and the estimate.
pub fn estimate(
    scenario: &Scenario,
    params: &TwinParams,
    origin: Nanos,
    frames: &Frames,
) -> crate::error::Result<(Reference, AlignmentReport)> {
    let seconds = |at: Nanos| (i128::from(at.0) - i128::from(origin.0)) as f64 * 1e-9;
    let graph = &scenario.graph;
    let tracks: Vec<LeaderTrack> = (0..graph.len())
        .filter(|&i| graph.is_leader(i))
        .map(|i| LeaderTrack {
            name: scenario.drones[i].name.clone(),
            offset_m: scenario.drones[i].offset_m,
            samples: frames
                .iter()
                .filter_map(|(ns, poses)| {
                    let p = poses.get(i).copied().flatten()?.position_in_world_m;
                    Some((seconds(*ns), Vector2::new(p.x, p.y)))
                })
                .collect(),
        })
        .collect();
    let guess = estimate_start(&scenario.reference, &tracks, Some(WINDOW_S))?;
    let from_s = guess.onset_s - LEAD_S;
    let until_s = guess.onset_s + WINDOW_S;
    let window: Vec<_> = frames
        .iter()
        .filter(|(ns, _)| (from_s..=until_s).contains(&seconds(*ns)))
        .cloned()
        .collect();
    let trial = Trial {
        scenario,
        params,
        origin,
        frames: &window,
        from_s: guess.onset_s - COST_LEAD_S,
        until_s,
    };
    let best = trial.search(guess.offset_s)?;
    let (jackknife_s, residual_rms_deg) = trial.jackknife(best)?;
    let step_s = 1.0 / params.model_rate_hz;
    let sigma_s = (jackknife_s.powi(2) + step_s.powi(2) / 12.0).sqrt();
    let shifted = Reference::Shifted {
        offset_s: best,
        inner: Box::new(scenario.reference.clone()),
    };
    let report = AlignmentReport {
        offset_s: best,
        sigma_s,
        rms_error_m: guess.rms_error_m,
        samples: guess.samples,
        onset_s: guess.onset_s,
        first_guess_s: guess.offset_s,
        residual_rms_deg,
        estimated_at_s: frames.last().map_or(0.0, |(ns, _)| seconds(*ns)),
    };
    Ok((shifted, report))
}

/// The twin run over the window with a trial start τ.
struct Trial<'a> {
    scenario: &'a Scenario,
    params: &'a TwinParams,
    origin: Nanos,
    frames: &'a Frames,
    /// Residuals are summed over this span of flight time, s.
    from_s: f64,
    until_s: f64,
}

impl Trial<'_> {
    /// Per block, the sum of the squared residuals (rad²) and their count, with start `tau`.
    fn blocks(&self, tau: f64) -> crate::error::Result<[(f64, usize); BLOCKS]> {
        let mut scenario = self.scenario.clone();
        scenario.reference = Reference::Shifted {
            offset_s: tau,
            inner: Box::new(self.scenario.reference.clone()),
        };
        let mut engine = Engine::new(scenario, self.params.clone())
            .context("reference.start = \"auto\": the twin's trial run")?;
        engine.set_time_origin(self.origin);
        let mut sink = CostSink {
            from_s: self.from_s,
            block_s: (self.until_s - self.from_s) / BLOCKS as f64,
            blocks: [(0.0, 0); BLOCKS],
        };
        for (ns, poses) in self.frames {
            engine.process_frame(*ns, poses, &mut sink)?;
        }
        Ok(sink.blocks)
    }

    fn cost(&self, tau: f64) -> crate::error::Result<f64> {
        Ok(self.blocks(tau)?.iter().map(|b| b.0).sum())
    }

    /// The τ minimizing the cost near `guess`: a grid, then golden-section search.
    fn search(&self, guess: f64) -> crate::error::Result<f64> {
        let steps = (2.0 * GRID_HALF_WIDTH_S / GRID_STEP_S).round() as i64;
        let mut coarse = (guess, f64::INFINITY);
        for k in 0..=steps {
            let tau = guess - GRID_HALF_WIDTH_S + k as f64 * GRID_STEP_S;
            let c = self.cost(tau)?;
            if c < coarse.1 {
                coarse = (tau, c);
            }
        }
        let (mut a, mut b) = (coarse.0 - GRID_STEP_S, coarse.0 + GRID_STEP_S);
        let ratio = (5.0_f64.sqrt() - 1.0) / 2.0;
        let (mut c, mut d) = (b - ratio * (b - a), a + ratio * (b - a));
        let (mut fc, mut fd) = (self.cost(c)?, self.cost(d)?);
        while b - a > TOLERANCE_S {
            if fc < fd {
                (b, d, fd) = (d, c, fc);
                c = b - ratio * (b - a);
                fc = self.cost(c)?;
            } else {
                (a, c, fc) = (c, d, fd);
                d = a + ratio * (b - a);
                fd = self.cost(d)?;
            }
        }
        Ok(0.5 * (a + b))
    }

    /// (σ of τ by the jackknife over the blocks, RMS residual at `best` in degrees).
    fn jackknife(&self, best: f64) -> crate::error::Result<(f64, f64)> {
        let h = CURVATURE_STEP_S;
        let [low, mid, high] = [best - h, best, best + h].map(|tau| self.blocks(tau));
        let (low, mid, high) = (low?, mid?, high?);
        let total = |blocks: &[(f64, usize); BLOCKS]| blocks.iter().map(|b| b.0).sum::<f64>();
        let (tl, tm, th) = (total(&low), total(&mid), total(&high));
        let minima: Vec<f64> = (0..BLOCKS)
            .filter(|&k| mid[k].1 > 0)
            .filter_map(|k| {
                let (l, m, u) = (tl - low[k].0, tm - mid[k].0, th - high[k].0);
                let curvature = l - 2.0 * m + u;
                (curvature > 0.0).then(|| best + 0.5 * h * (l - u) / curvature)
            })
            .collect();
        let k = minima.len() as f64;
        let sigma = if minima.len() < 2 {
            f64::INFINITY
        } else {
            let mean = minima.iter().sum::<f64>() / k;
            ((k - 1.0) / k * minima.iter().map(|x| (x - mean).powi(2)).sum::<f64>()).sqrt()
        };
        let count: usize = mid.iter().map(|b| b.1).sum();
        let rms_deg = (tm / count.max(1) as f64).sqrt().to_degrees();
        Ok((sigma, rms_deg))
    }
}

/// Sums the squared pitch/roll residuals of the measured drones per time block.
struct CostSink {
    from_s: f64,
    block_s: f64,
    blocks: [(f64, usize); BLOCKS],
}

impl TwinSink for CostSink {
    fn setup(&mut self, _: &TwinSetup) -> crate::error::Result<()> {
        Ok(())
    }

    fn frame(&mut self, frame: &TwinFrame) -> crate::error::Result<()> {
        if frame.time_s < self.from_s {
            return Ok(());
        }
        let k = ((frame.time_s - self.from_s) / self.block_s) as usize;
        let block = &mut self.blocks[k.min(BLOCKS - 1)];
        for d in frame.drones.iter().filter(|d| d.measured) {
            block.0 += d.residual_rad.norm_squared();
            block.1 += 2;
        }
        Ok(())
    }

    fn event(&mut self, _: &TwinEvent) -> crate::error::Result<()> {
        Ok(())
    }

    fn finish(&mut self) -> crate::error::Result<()> {
        Ok(())
    }
}
