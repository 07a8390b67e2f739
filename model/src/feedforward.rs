//! Sources of the feed-forward term Ẍ_i^d of eqs. (15) and (23).
//!
//! The paper sets Ẍ^d = 0 for aggregation; a circle needs the neighbours' accelerations
//! (ERRATA 4). A drone knows them only as its neighbours' last broadcast commands; a lockstep
//! twin can also solve eq. (17) jointly for the current step.

use nalgebra::{Cholesky, DMatrix, DVector, Dyn, Vector2};

use crate::error::ModelError;
use crate::graph::FormationGraph;

/// How Ẍ_i^d is obtained.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FeedForward {
    /// Ẍ^d = 0 (the paper's aggregation experiments).
    Zero,
    /// The neighbours' commands u_j as broadcast at the previous control step: their mean over
    /// N_i for a follower, (Σ u_j + r̈)/(|N_i| + 1) for a leader (eq. 17), optionally through a
    /// first-order low-pass.
    NeighbourCommands {
        /// Cut-off of the low-pass in Hz; `None` uses the raw mean.
        lowpass_cutoff_hz: Option<f64>,
    },
    /// Eq. (17) solved jointly for the current step: G a = G^A c + G^L r̈, with c the feedback
    /// parts of all drones now. Needs every drone's state at once, so only a lockstep twin or a
    /// centralized simulator can run it.
    JointSolve,
}

/// Mean of the neighbours' last broadcast commands, eq. (17) read per drone: for a follower
/// (1/|N_i|) Σ u_j; for a leader (Σ u_j + r̈)/(|N_i| + 1).
///
/// `commands[j]` is u_j as drone i last received it; only i's neighbours are read.
pub fn neighbour_command_mean(
    graph: &FormationGraph,
    i: usize,
    commands: &[Vector2<f64>],
    reference_acceleration: &Vector2<f64>,
) -> Vector2<f64> {
    let mut sum: Vector2<f64> = graph.neighbours(i).iter().map(|&j| commands[j]).sum();
    if graph.is_leader(i) {
        sum += reference_acceleration;
    }
    let count = graph.normalizer(i);
    if count == 0.0 {
        Vector2::zeros()
    } else {
        sum / count
    }
}

/// Joint solution of eq. (17) for all drones at once, with a factorization made once.
///
/// With D = G^D + G^L the row normalizers, eq. (17) reads D a = G^A (c + a) + G^L r̈, so
/// G a = G^A c + G^L r̈, i.e. a = Ḡ⁻¹ D⁻¹ (G^A c + G^L r̈) (ERRATA 2: Ḡ⁻¹, not G⁻¹, when the
/// right-hand side carries the 1/|N_i| factors as printed).
#[derive(Debug, Clone)]
pub struct JointFeedForward {
    adjacency: DMatrix<f64>,
    leaders: DVector<f64>,
    cholesky: Cholesky<f64, Dyn>,
}

impl JointFeedForward {
    /// Factorizes G once; fails when G is not positive-definite (Corollary 1).
    pub fn new(graph: &FormationGraph) -> Result<Self, ModelError> {
        graph.check_invertible()?;
        let cholesky =
            Cholesky::new(graph.interaction_matrix()).ok_or_else(|| ModelError::Invalid {
                key: "formation".into(),
                reason: "interaction matrix G is not positive-definite".into(),
            })?;
        let n = graph.len();
        let leaders = DVector::from_fn(n, |i, _| if graph.is_leader(i) { 1.0 } else { 0.0 });
        Ok(Self {
            adjacency: graph.adjacency(),
            leaders,
            cholesky,
        })
    }

    /// The feed-forward a_i of every drone, from the feedback parts `feedback[j]` (u_j − a_j)
    /// of all drones at this step and r̈.
    pub fn solve(
        &self,
        feedback: &[Vector2<f64>],
        reference_acceleration: &Vector2<f64>,
    ) -> Vec<Vector2<f64>> {
        let n = feedback.len();
        let mut out = vec![Vector2::zeros(); n];
        for axis in 0..2 {
            let c = DVector::from_fn(n, |j, _| feedback[j][axis]);
            let rhs = &self.adjacency * c + &self.leaders * reference_acceleration[axis];
            let a = self.cholesky.solve(&rhs);
            for (i, value) in a.iter().enumerate() {
                out[i][axis] = *value;
            }
        }
        out
    }
}

/// Discrete first-order low-pass y ← y + α (x − y), α = dt / (τ + dt), τ = 1 / (2π f_c).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LowPass {
    alpha: f64,
    state: Option<f64>,
}

impl LowPass {
    /// A low-pass with cut-off `cutoff_hz`, updated every `dt_s`.
    pub fn new(cutoff_hz: f64, dt_s: f64) -> Self {
        let tau = 1.0 / (2.0 * std::f64::consts::PI * cutoff_hz);
        Self {
            alpha: dt_s / (tau + dt_s),
            state: None,
        }
    }

    /// Feeds `x`; the first sample initializes the state.
    pub fn update(&mut self, x: f64) -> f64 {
        let y = match self.state {
            None => x,
            Some(y) => y + self.alpha * (x - y),
        };
        self.state = Some(y);
        y
    }

    /// Feeds `x` with a step `dt_s` other than the nominal one (irregular samples).
    pub fn update_with_dt(&mut self, x: f64, dt_s: f64, cutoff_hz: f64) -> f64 {
        let tau = 1.0 / (2.0 * std::f64::consts::PI * cutoff_hz);
        self.alpha = dt_s / (tau + dt_s);
        self.update(x)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn follower_and_leader_means() {
        let graph = FormationGraph::paper_ring();
        let commands = vec![
            Vector2::new(1.0, 0.0),
            Vector2::new(2.0, 1.0),
            Vector2::new(0.0, 0.0),
            Vector2::new(4.0, -1.0),
        ];
        let r_dd = Vector2::new(3.0, 3.0);
        // Follower UAV 3: mean of UAV 2 and 4.
        let f = neighbour_command_mean(&graph, 2, &commands, &r_dd);
        assert!((f - Vector2::new(3.0, 0.0)).norm() < 1e-15);
        // Leader UAV 1: (u2 + u4 + r̈)/3.
        let l = neighbour_command_mean(&graph, 0, &commands, &r_dd);
        assert!((l - Vector2::new(3.0, 1.0)).norm() < 1e-15);
    }

    #[test]
    fn joint_solution_satisfies_eq17_row_by_row() {
        let graph = FormationGraph::paper_ring();
        let joint = JointFeedForward::new(&graph).unwrap();
        let c = vec![
            Vector2::new(0.3, -0.1),
            Vector2::new(-0.2, 0.5),
            Vector2::new(0.1, 0.0),
            Vector2::new(0.0, 0.2),
        ];
        let r_dd = Vector2::new(-1.5, 2.0);
        let a = joint.solve(&c, &r_dd);
        let u: Vec<_> = c.iter().zip(&a).map(|(c, a)| c + a).collect();
        for (i, a_i) in a.iter().enumerate() {
            // a_i is the neighbour mean of the *current* commands u_j = c_j + a_j.
            let mean = neighbour_command_mean(&graph, i, &u, &r_dd);
            assert!((a_i - mean).norm() < 1e-12, "drone {i}: {a_i} vs {mean}");
        }
    }

    #[test]
    fn rigid_translation_feed_forward_equals_reference_acceleration() {
        // With zero feedback everywhere, every drone must accelerate like r̈ (formation moves rigidly).
        let graph = FormationGraph::paper_ring();
        let joint = JointFeedForward::new(&graph).unwrap();
        let r_dd = Vector2::new(-3.6, 0.4);
        for a in joint.solve(&[Vector2::zeros(); 4], &r_dd) {
            assert!((a - r_dd).norm() < 1e-12);
        }
    }

    #[test]
    fn lowpass_step_response_reaches_63_percent_after_tau() {
        let dt = 1e-4;
        let mut lp = LowPass::new(1.0, dt);
        lp.update(0.0);
        let tau = 1.0 / (2.0 * std::f64::consts::PI);
        let steps = (tau / dt).round() as usize;
        let mut y = 0.0;
        for _ in 0..steps {
            y = lp.update(1.0);
        }
        assert!((y - (1.0 - (-1.0f64).exp())).abs() < 1e-3, "{y}");
    }
}
