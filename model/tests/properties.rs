//! Property tests of the paper's statements (Hou & Fantoni, Sections II–III).
//!
//! Each test names what it guards; its comment says which statement of the paper it checks.
//! Where a statement is stronger than what holds (Proposition 2's strict increase, Proposition 5
//! without its gain condition), a deterministic test keeps the counterexample.
//!
//! Run: `cargo test -p quadtwin-model --test properties` (add `-- --nocapture` for the numbers
//! the counterexample tests print). Measured:
//! - Proposition 2, not strict: the paper's ring has λmin = 0.186393497351669; with the chord
//!   UAV 2–UAV 4 it is 0.186393497351670 (with UAV 1–UAV 3 instead, 0.208712152522081).
//! - Proposition 5 without its condition (Table I row 4): max V̇ = 1.54e-3 on [−1, 1]² at
//!   (e, ė) = (−0.135, 0.040); V̇(−0.06, 0.01) = 3.05e-4.

// Test code: unwrap on values the test itself constructed, exact float comparisons where the
// claim is exact.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::float_cmp)]

use nalgebra::{DMatrix, DVector, Schur, SymmetricEigen, Vector2};
use proptest::prelude::*;
use proptest::test_runner::FileFailurePersistence;
use quadtwin_model::control::{AxisController, TABLE_I};
use quadtwin_model::feedforward::{JointFeedForward, neighbour_command_mean};
use quadtwin_model::formation::{PlanarState, ReferenceSample, formation_error, tracking_error};
use quadtwin_model::graph::FormationGraph;
use quadtwin_model::integrate::rk4;

/// Proptest's defaults (`PROPTEST_CASES` applies), with failing cases saved next to this file
/// (`*.proptest-regressions`, to be committed) — the default lookup wants a lib.rs or main.rs.
fn config() -> ProptestConfig {
    ProptestConfig {
        failure_persistence: Some(Box::new(FileFailurePersistence::WithSource(
            "proptest-regressions",
        ))),
        ..ProptestConfig::default()
    }
}

// ---------------------------------------------------------------------------------------------
// Strategies
// ---------------------------------------------------------------------------------------------

/// A graph as data: n, undirected edges (a < b), leaders.
#[derive(Debug, Clone)]
struct GraphSpec {
    n: usize,
    edges: Vec<(usize, usize)>,
    leaders: Vec<usize>,
}

impl GraphSpec {
    fn build(&self) -> FormationGraph {
        FormationGraph::new(self.n, &self.edges, &self.leaders).unwrap()
    }

    fn has_edge(&self, a: usize, b: usize) -> bool {
        self.edges
            .iter()
            .any(|&(x, y)| (x, y) == (a, b) || (x, y) == (b, a))
    }

    /// The same graph with the first member of every leaderless sub-group made a leader, so
    /// that G is positive-definite (Corollary 1).
    fn with_a_leader_per_group(mut self) -> Self {
        for group in self.build().leaderless_groups() {
            self.leaders.push(group[0]);
        }
        self
    }
}

/// All pairs (a, b), a < b, of `n` vertices, in a fixed order.
fn pairs(n: usize) -> Vec<(usize, usize)> {
    (0..n)
        .flat_map(|a| (a + 1..n).map(move |b| (a, b)))
        .collect()
}

/// Random simple undirected graphs of 1..=8 agents: a random density, random edge subset,
/// random leader subset (possibly empty).
fn arb_graph() -> impl Strategy<Value = GraphSpec> {
    (1usize..=8, 0.05f64..0.95, 0.0f64..0.6).prop_flat_map(|(n, p_edge, p_leader)| {
        let m = n * (n - 1) / 2;
        (
            prop::collection::vec(prop::bool::weighted(p_edge), m),
            prop::collection::vec(prop::bool::weighted(p_leader), n),
        )
            .prop_map(move |(edge_bits, leader_bits)| GraphSpec {
                n,
                edges: pairs(n)
                    .into_iter()
                    .zip(edge_bits)
                    .filter(|(_, b)| *b)
                    .map(|(e, _)| e)
                    .collect(),
                leaders: (0..n).filter(|&i| leader_bits[i]).collect(),
            })
    })
}

/// Random connected graphs of 1..=8 agents: a random spanning tree plus random extra edges,
/// with a random leader subset (possibly empty).
fn arb_connected_graph() -> impl Strategy<Value = GraphSpec> {
    (1usize..=8, 0.0f64..0.7, 0.0f64..0.6).prop_flat_map(|(n, p_extra, p_leader)| {
        let parents = (1..n).map(|i| 0..i).collect::<Vec<_>>();
        (
            parents,
            prop::collection::vec(prop::bool::weighted(p_extra), n * (n - 1) / 2),
            prop::collection::vec(prop::bool::weighted(p_leader), n),
        )
            .prop_map(move |(parents, extra_bits, leader_bits)| {
                let mut edges: Vec<(usize, usize)> = parents
                    .iter()
                    .enumerate()
                    .map(|(k, &p)| (p, k + 1))
                    .collect();
                for ((a, b), bit) in pairs(n).into_iter().zip(extra_bits) {
                    if bit && !edges.contains(&(a, b)) {
                        edges.push((a, b));
                    }
                }
                GraphSpec {
                    n,
                    edges,
                    leaders: (0..n).filter(|&i| leader_bits[i]).collect(),
                }
            })
    })
}

/// A random positive-definite formation (every connected sub-group has a leader).
fn arb_pd_graph() -> impl Strategy<Value = GraphSpec> {
    arb_graph().prop_map(GraphSpec::with_a_leader_per_group)
}

fn arb_vec2(range: f64) -> impl Strategy<Value = Vector2<f64>> {
    (-range..range, -range..range).prop_map(|(x, y)| Vector2::new(x, y))
}

/// Moderate and huge magnitudes alike (Proposition 4 must hold for any finite error).
fn arb_any_magnitude() -> impl Strategy<Value = f64> {
    prop_oneof![-1.0f64..1.0, -1e3f64..1e3, -1e300f64..1e300, Just(0.0)]
}

/// Random CNF gains, η2 > 0, η1 ≥ 0 (eqs. 15–16); no condition between them.
fn arb_cnf() -> impl Strategy<Value = AxisController> {
    (
        0.01f64..20.0,
        0.001f64..50.0,
        0.001f64..50.0,
        0.0f64..20.0,
        0.001f64..100.0,
    )
        .prop_map(|(m, k1, k2, eta1, eta2)| AxisController::Cnf {
            m,
            k1,
            k2,
            eta1,
            eta2,
        })
}

/// Random CNF gains satisfying Proposition 5's condition k1 ≥ η1·k2·M: k1 is the bound times a
/// factor in [1, 10] (often exactly 1, the boundary case), plus an optional margin, and > 0.
fn arb_cnf_prop5() -> impl Strategy<Value = AxisController> {
    let factor = prop_oneof![Just(1.0), 1.0f64..10.0];
    let extra = prop_oneof![Just(0.0), 0.0f64..1.0];
    (
        0.1f64..10.0,
        0.01f64..5.0,
        0.0f64..5.0,
        0.1f64..50.0,
        factor,
        extra,
    )
        .prop_map(|(m, k2, eta1, eta2, factor, extra)| {
            let k1 = (eta1 * k2 * m * factor + extra).max(1e-3);
            AxisController::Cnf {
                m,
                k1,
                k2,
                eta1,
                eta2,
            }
        })
}

fn lambda_min(spec: &GraphSpec) -> f64 {
    spec.build().lambda_min()
}

// ---------------------------------------------------------------------------------------------
// Section II: the interaction matrix
// ---------------------------------------------------------------------------------------------

/// `spec` with one of its followers (chosen by `pick`) made a leader; `None` if all lead.
fn with_one_more_leader(spec: &GraphSpec, pick: prop::sample::Index) -> Option<GraphSpec> {
    let followers: Vec<_> = (0..spec.n).filter(|i| !spec.leaders.contains(i)).collect();
    if followers.is_empty() {
        return None;
    }
    let mut more = spec.clone();
    more.leaders.push(followers[pick.index(followers.len())]);
    Some(more)
}

proptest! {
    #![proptest_config(config())]

    /// Proposition 1, Corollary 1 and its converse: G is positive-definite exactly when every
    /// connected sub-group has a leader; otherwise λmin = 0 (G is always positive semi-definite).
    #[test]
    fn interaction_matrix_is_positive_definite_iff_every_group_has_a_leader(spec in arb_graph()) {
        let graph = spec.build();
        let lambda = graph.lambda_min();
        let leaderless = graph.leaderless_groups();
        prop_assert_eq!(leaderless.is_empty(), graph.check_invertible().is_ok());
        if leaderless.is_empty() {
            prop_assert!(lambda > 1e-9, "every group has a leader but λmin = {lambda}");
        } else {
            prop_assert!(lambda.abs() < 1e-9, "leaderless groups {leaderless:?} but λmin = {lambda}");
            // A leaderless group's indicator vector is in the kernel of G.
            let mut x = DVector::zeros(spec.n);
            for &i in &leaderless[0] {
                x[i] = 1.0;
            }
            prop_assert!((graph.interaction_matrix() * x).norm() < 1e-12);
        }
    }

    /// Eq. (1) and the remark after it: G = G^D − G^A + G^L is symmetric; follower rows sum to 0
    /// (Laplacian part), leader rows to 1; its eigenvalues are the symmetric eigenvalues.
    #[test]
    fn interaction_matrix_is_symmetric_with_laplacian_row_sums(spec in arb_graph()) {
        let graph = spec.build();
        let g = graph.interaction_matrix();
        prop_assert_eq!(&g, &g.transpose());
        for i in 0..spec.n {
            let expected = if graph.is_leader(i) { 1.0 } else { 0.0 };
            prop_assert_eq!(g.row(i).sum(), expected);
        }
        let mut direct: Vec<f64> = SymmetricEigen::new(g).eigenvalues.iter().copied().collect();
        direct.sort_by(f64::total_cmp);
        for (a, b) in direct.iter().zip(graph.eigenvalues()) {
            prop_assert!((a - b).abs() < 1e-12);
        }
    }

    /// Proposition 3: Ḡ = (G^D + G^L)⁻¹ G has real eigenvalues, equal to those of the symmetric
    /// similar matrix. Checked against a general (non-symmetric) Schur decomposition of Ḡ.
    #[test]
    fn normalized_eigenvalues_are_real_and_match_a_general_eigensolver(spec in arb_graph()) {
        let graph = spec.build();
        let isolated_follower = (0..spec.n).any(|i| graph.normalizer(i) == 0.0);
        if isolated_follower {
            // Ḡ is undefined: both constructors must say so.
            prop_assert!(graph.normalized_interaction_matrix().is_err());
            prop_assert!(graph.normalized_eigenvalues().is_err());
            return Ok(());
        }
        let gbar = graph.normalized_interaction_matrix().unwrap();
        let symmetric = graph.normalized_eigenvalues().unwrap();
        // The QR iteration may stall at a too strict threshold on highly degenerate spectra
        // (complete graphs): loosen it until it converges.
        let schur = [1e-14, 1e-13, 1e-12]
            .into_iter()
            .find_map(|eps| Schur::try_new(gbar.clone(), eps, 100_000))
            .expect("Schur decomposition converges");
        let mut general: Vec<_> = schur.complex_eigenvalues().iter().copied().collect();
        for z in &general {
            prop_assert!(z.im.abs() < 1e-8, "complex eigenvalue {z} of Ḡ");
        }
        general.sort_by(|a, b| a.re.total_cmp(&b.re));
        prop_assert_eq!(general.len(), symmetric.len());
        for (z, s) in general.iter().zip(&symmetric) {
            prop_assert!((z.re - s).abs() < 1e-8, "Ḡ eigenvalue {} vs symmetric form {s}", z.re);
        }
        // Ḡ is PD-similar iff G is: λmin(Ḡ) > 0 iff every group has a leader.
        prop_assert_eq!(symmetric[0] > 1e-9, graph.leaderless_groups().is_empty());
    }

    /// Proposition 2 (weak form): for a connected graph, adding an edge never lowers λmin(G).
    /// (The strict form fails; see `adding_an_edge_can_leave_lambda_min_unchanged`.)
    #[test]
    fn adding_an_edge_never_lowers_lambda_min(
        spec in arb_connected_graph(),
        pick in any::<prop::sample::Index>(),
    ) {
        let missing: Vec<_> = pairs(spec.n).into_iter().filter(|&(a, b)| !spec.has_edge(a, b)).collect();
        if missing.is_empty() {
            return Ok(()); // complete graph (or n = 1): nothing to add
        }
        let mut bigger = spec.clone();
        bigger.edges.push(missing[pick.index(missing.len())]);
        let (before, after) = (lambda_min(&spec), lambda_min(&bigger));
        prop_assert!(after >= before - 1e-12, "λmin {before} → {after} after adding an edge");
    }

    /// Corollary 2 (weak form): making one more agent a leader never lowers λmin(G), for any
    /// graph (G gains the positive semi-definite term e_k e_kᵀ).
    #[test]
    fn making_a_leader_never_lowers_lambda_min(spec in arb_graph(), pick in any::<prop::sample::Index>()) {
        let Some(more) = with_one_more_leader(&spec, pick) else {
            return Ok(()); // everyone leads already
        };
        let (before, after) = (lambda_min(&spec), lambda_min(&more));
        prop_assert!(after >= before - 1e-12, "λmin {before} → {after} after adding a leader");
    }

    /// Corollary 2 as printed ("will increase") does hold strictly for a *connected* graph: the
    /// λmin eigenvector of an irreducible M-matrix has no zero entry, so the new leader's term
    /// e_k e_kᵀ always bites. (Unlike Proposition 2: an added edge can be orthogonal to it.)
    #[test]
    fn making_a_leader_strictly_raises_lambda_min_of_a_connected_graph(
        spec in arb_connected_graph(),
        pick in any::<prop::sample::Index>(),
    ) {
        let Some(more) = with_one_more_leader(&spec, pick) else {
            return Ok(()); // everyone leads already
        };
        let (before, after) = (lambda_min(&spec), lambda_min(&more));
        prop_assert!(after > before + 1e-6, "λmin {before} → {after} after adding a leader");
    }
}

/// Proposition 2 claims λmin(G) "will increase" when an edge is added; its proof's strict
/// inequality is wrong (Courant–Fischer gives only ≥). Counterexamples, with the numbers:
/// - the paper's ring (UAV 1 leader) plus the chord UAV 2–UAV 4: by the 2↔4 symmetry the λmin
///   eigenvector v has v₂ = v₄, so (e₂ − e₄)ᵀ v = 0 and v stays an eigenvector, λmin ≈ 0.18639;
/// - any connected leaderless graph: λmin = 0 before and after (kernel 𝟙 is orthogonal to every
///   edge term).
#[test]
fn adding_an_edge_can_leave_lambda_min_unchanged() {
    let ring = FormationGraph::paper_ring();
    let chorded = FormationGraph::new(4, &[(0, 1), (1, 2), (2, 3), (3, 0), (1, 3)], &[0]).unwrap();
    let (before, after) = (ring.lambda_min(), chorded.lambda_min());
    eprintln!("paper ring λmin = {before:.15}, with chord UAV2–UAV4 λmin = {after:.15}");
    assert!((after - before).abs() < 1e-12, "{before} vs {after}");
    // The mechanism: the λmin eigenvector has equal entries at UAV 2 and UAV 4.
    let eig = SymmetricEigen::new(ring.interaction_matrix());
    let k = eig.eigenvalues.imin();
    let v = eig.eigenvectors.column(k);
    eprintln!("λmin eigenvector of the ring: {:.6?}", v.as_slice());
    assert!((v[1] - v[3]).abs() < 1e-12);
    // A chord that breaks the symmetry (UAV 1–UAV 3) does raise it.
    let other = FormationGraph::new(4, &[(0, 1), (1, 2), (2, 3), (3, 0), (0, 2)], &[0]).unwrap();
    eprintln!("with chord UAV1–UAV3 λmin = {:.15}", other.lambda_min());
    assert!(other.lambda_min() > before + 1e-3);

    let leaderless_path = FormationGraph::new(3, &[(0, 1), (1, 2)], &[]).unwrap();
    let leaderless_triangle = FormationGraph::new(3, &[(0, 1), (1, 2), (0, 2)], &[]).unwrap();
    assert!(leaderless_path.lambda_min().abs() < 1e-12);
    assert!(leaderless_triangle.lambda_min().abs() < 1e-12);
}

// ---------------------------------------------------------------------------------------------
// Section III-C: the CNF controller
// ---------------------------------------------------------------------------------------------

proptest! {
    #![proptest_config(config())]

    /// Proposition 4: the CNF command is bounded, |feedback(e, ė) + Ẍ^d| ≤ 2M + |Ẍ^d|, for any
    /// positive gains and any finite error, however large.
    #[test]
    fn cnf_command_is_bounded_by_2m_plus_feed_forward(
        controller in arb_cnf(),
        e in arb_any_magnitude(),
        e_dot in arb_any_magnitude(),
        a in -100.0f64..100.0,
    ) {
        let AxisController::Cnf { m, .. } = controller else { unreachable!() };
        let c = controller.feedback(e, e_dot);
        prop_assert!(c.is_finite(), "feedback({e}, {e_dot}) = {c}");
        prop_assert!((c + a).abs() <= 2.0 * m + a.abs(), "|{c} + {a}| > 2·{m} + |{a}|");
        prop_assert!(c.abs() <= controller.feedback_bound());
    }

    /// Proposition 4 for every Table I row: |feedback| ≤ feedback_bound() (M or 2M).
    #[test]
    fn table_i_feedback_is_within_its_bound(e in arb_any_magnitude(), e_dot in arb_any_magnitude()) {
        for preset in TABLE_I {
            let controller = AxisController::table_i(preset.row).unwrap();
            let c = controller.feedback(e, e_dot);
            prop_assert!(c.abs() <= controller.feedback_bound(), "{}: |{c}| at ({e}, {e_dot})", preset.name);
        }
    }

    /// Eq. (20) is the derivative of eq. (19) along eq. (18), ë = feedback(e, ė): checks
    /// `lyapunov_rate` against a central difference of `lyapunov` (guards sign and factor slips
    /// between V, V̇ and the controller).
    #[test]
    fn lyapunov_rate_is_the_derivative_of_lyapunov_along_eq18(
        controller in arb_cnf(),
        e in -2.0f64..2.0,
        e_dot in -2.0f64..2.0,
    ) {
        let v = |e: f64, ed: f64| controller.lyapunov(e, ed).unwrap();
        let h = 1e-6;
        let e_ddot = controller.feedback(e, e_dot);
        // dV/dt = ∂V/∂e · ė + ∂V/∂ė · ë, each partial by a central difference.
        let dv_de = (v(e + h, e_dot) - v(e - h, e_dot)) / (2.0 * h);
        let dv_dedot = (v(e, e_dot + h) - v(e, e_dot - h)) / (2.0 * h);
        let numeric = dv_de * e_dot + dv_dedot * e_ddot;
        let analytic = controller.lyapunov_rate(e, e_dot).unwrap();
        let AxisController::Cnf { m, k1, k2, .. } = controller else { unreachable!() };
        let scale = 1.0 + k2 * m + k1 * e_dot.abs() + (k1 + k2) * (k1 + k2 + k1 / m);
        prop_assert!((numeric - analytic).abs() < 1e-5 * scale, "numeric {numeric} vs eq. 20 {analytic}");
    }

    /// Proposition 5, eq. (20)–(22): with k1 ≥ η1·k2·M, V̇ ≤ 0 everywhere. The tolerance is
    /// 1e-12 scaled by the size of the terms that cancel (k2·M + k1·|ė|).
    #[test]
    fn lyapunov_rate_is_non_positive_when_prop5_condition_holds(
        controller in arb_cnf_prop5(),
        e in prop_oneof![-0.5f64..0.5, -20.0f64..20.0, -1e6f64..1e6],
        e_dot in prop_oneof![-0.5f64..0.5, -20.0f64..20.0, -1e6f64..1e6],
    ) {
        prop_assert!(controller.proposition5().unwrap().holds());
        let AxisController::Cnf { m, k1, k2, .. } = controller else { unreachable!() };
        let rate = controller.lyapunov_rate(e, e_dot).unwrap();
        let scale = 1.0 + k2 * m + k1 * e_dot.abs();
        prop_assert!(rate <= 1e-12 * scale, "V̇({e}, {e_dot}) = {rate} > 0 with {controller:?}");
    }

    /// Proposition 5: V of eq. (19) never increases along RK4 trajectories of eq. (18) (allowing
    /// 1e-9 per step of integration error), and the trajectory ends closer to the origin.
    #[test]
    fn lyapunov_function_never_increases_along_eq18_trajectories(
        controller in arb_cnf_prop5(),
        e0 in -5.0f64..5.0,
        e_dot0 in -5.0f64..5.0,
    ) {
        let f = |x: &Vector2<f64>| Vector2::new(x.y, controller.feedback(x.x, x.y));
        let dt = 1e-3;
        let mut x = Vector2::new(e0, e_dot0);
        let v0 = controller.lyapunov(e0, e_dot0).unwrap();
        let mut v = v0;
        for k in 0..2000 {
            x = rk4(&x, dt, f);
            let v_next = controller.lyapunov(x.x, x.y).unwrap();
            prop_assert!(v_next <= v + 1e-9, "step {k}: V {v} → {v_next} at {x:?}");
            v = v_next;
        }
        prop_assert!(v <= v0);
    }
}

/// Proposition 5 needs its condition k1 ≥ η1·k2·M. Table I row 4 (M = 2, k1 = 0.5, k2 = 0.5,
/// η1 = 5, η2 = 20) violates it (bound 5 > 0.5); a deterministic grid search finds points with
/// V̇ > 0, and one RK4 step from the worst one raises V. V is then not a Lyapunov function
/// for these gains (the origin may still be stable: this only shows the proof does not apply).
#[test]
fn lyapunov_rate_can_be_positive_when_prop5_condition_fails() {
    let row4 = AxisController::table_i(4).unwrap();
    assert!(!row4.proposition5().unwrap().holds());
    let (mut worst, mut at) = (f64::NEG_INFINITY, (0.0, 0.0));
    let steps = 400;
    for i in 0..=steps {
        for j in 0..=steps {
            let e = -1.0 + 2.0 * f64::from(i) / f64::from(steps);
            let e_dot = -1.0 + 2.0 * f64::from(j) / f64::from(steps);
            let rate = row4.lyapunov_rate(e, e_dot).unwrap();
            if rate > worst {
                (worst, at) = (rate, (e, e_dot));
            }
        }
    }
    eprintln!(
        "Table I row 4: max V̇ = {worst:.6e} at (e, ė) = ({:.3}, {:.3})",
        at.0, at.1
    );
    assert!(worst > 1e-3, "no point with V̇ > 0 found: max {worst}");
    // V grows along the true trajectory from that point.
    let f = |x: &Vector2<f64>| Vector2::new(x.y, row4.feedback(x.x, x.y));
    let x0 = Vector2::new(at.0, at.1);
    let x1 = rk4(&x0, 1e-3, f);
    let (v0, v1) = (
        row4.lyapunov(x0.x, x0.y).unwrap(),
        row4.lyapunov(x1.x, x1.y).unwrap(),
    );
    eprintln!("one 1 ms RK4 step: V {v0:.9e} → {v1:.9e}");
    assert!(v1 > v0 + 1e-7);
    // A small hand-checkable point: e = −0.06, ė = 0.01 (ū = −0.025, k_N ≈ 4.65, ρ ≈ 0.0465).
    let small = row4.lyapunov_rate(-0.06, 0.01).unwrap();
    eprintln!("V̇(−0.06, 0.01) = {small:.6e}");
    assert!(small > 0.0);
    // The paper's circle gains satisfy the condition: the same grid has no V̇ > 0.
    let circle = AxisController::paper_circle();
    for i in 0..=100 {
        for j in 0..=100 {
            let (e, e_dot) = (-1.0 + 0.02 * f64::from(i), -1.0 + 0.02 * f64::from(j));
            assert!(circle.lyapunov_rate(e, e_dot).unwrap() <= 1e-12);
        }
    }
}

/// Proposition 4's bound is tight, so `feedback_bound()` is not a loose over-estimate: at a huge
/// rate (and zero error, where k_N peaks) every row saturates to within 1e-9.
#[test]
fn feedback_bound_is_attained() {
    for preset in TABLE_I {
        let controller = AxisController::table_i(preset.row).unwrap();
        let c = controller.feedback(0.0, 1e6);
        assert!(
            (c.abs() - controller.feedback_bound()).abs() < 1e-9,
            "{}: |{c}| vs bound {}",
            preset.name,
            controller.feedback_bound()
        );
    }
}

// ---------------------------------------------------------------------------------------------
// Section III-A: formation error; eq. (17): the joint feed-forward
// ---------------------------------------------------------------------------------------------

#[derive(Debug, Clone)]
struct Formation {
    spec: GraphSpec,
    states: Vec<PlanarState>,
    offsets: Vec<Vector2<f64>>,
    reference: ReferenceSample,
}

fn arb_formation() -> impl Strategy<Value = Formation> {
    arb_pd_graph().prop_flat_map(|spec| {
        let n = spec.n;
        (
            Just(spec),
            prop::collection::vec((arb_vec2(50.0), arb_vec2(10.0)), n),
            prop::collection::vec(arb_vec2(5.0), n),
            (arb_vec2(50.0), arb_vec2(10.0), arb_vec2(10.0)),
        )
            .prop_map(|(spec, states, offsets, (r, r_dot, r_ddot))| Formation {
                spec,
                states: states
                    .into_iter()
                    .map(|(p, v)| PlanarState {
                        position_m: p,
                        velocity_m_s: v,
                    })
                    .collect(),
                offsets,
                reference: ReferenceSample {
                    position_m: r,
                    velocity_m_s: r_dot,
                    acceleration_m_s2: r_ddot,
                },
            })
    })
}

proptest! {
    #![proptest_config(config())]

    /// Eq. (5) in matrix form (eq. 6 read as in ERRATA 3): e = (Ḡ ⊗ I₂)(x − r − d₀), and the
    /// same for the rates, ė = (Ḡ ⊗ I₂)(ẋ − ṙ).
    #[test]
    fn formation_error_is_normalized_matrix_times_tracking_error(f in arb_formation()) {
        let graph = f.spec.build();
        let n = f.spec.n;
        let gbar = graph.normalized_interaction_matrix().unwrap();
        for axis in 0..2 {
            let tracking = |pick: fn(&PlanarState) -> Vector2<f64>| {
                DVector::from_fn(n, |i, _| {
                    pick(&tracking_error(&f.states[i], &f.offsets[i], &f.reference))[axis]
                })
            };
            let expected_e = &gbar * tracking(|s| s.position_m);
            let expected_rate = &gbar * tracking(|s| s.velocity_m_s);
            for i in 0..n {
                let e = formation_error(&graph, i, &f.states, &f.offsets, &f.reference);
                prop_assert!((e.position_m[axis] - expected_e[i]).abs() < 1e-9, "drone {i} axis {axis}");
                prop_assert!((e.velocity_m_s[axis] - expected_rate[i]).abs() < 1e-9);
            }
        }
    }

    /// Eq. (17) solved jointly: the feed-forward a is a fixed point of the per-drone rule,
    /// a_i = neighbour_command_mean of the current commands u = c + a.
    #[test]
    fn joint_feed_forward_is_a_fixed_point_of_the_neighbour_mean(
        spec in arb_pd_graph(),
        feedback in prop::collection::vec(arb_vec2(6.0), 8),
        r_ddot in arb_vec2(10.0),
    ) {
        let graph = spec.build();
        let feedback = &feedback[..spec.n];
        let joint = JointFeedForward::new(&graph).unwrap();
        let a = joint.solve(feedback, &r_ddot);
        let u: Vec<Vector2<f64>> = feedback.iter().zip(&a).map(|(c, a)| c + a).collect();
        for (i, a_i) in a.iter().enumerate() {
            let mean = neighbour_command_mean(&graph, i, &u, &r_ddot);
            prop_assert!((a_i - mean).norm() < 1e-9, "drone {i}: a = {a_i} vs mean {mean}");
        }
    }

    /// Eq. (17) with zero feedback: every drone gets a_i = r̈ (the formation translates rigidly
    /// with the reference).
    #[test]
    fn joint_feed_forward_of_zero_feedback_is_the_reference_acceleration(
        spec in arb_pd_graph(),
        r_ddot in arb_vec2(10.0),
    ) {
        let graph = spec.build();
        let joint = JointFeedForward::new(&graph).unwrap();
        for (i, a) in joint.solve(&vec![Vector2::zeros(); spec.n], &r_ddot).iter().enumerate() {
            prop_assert!((a - r_ddot).norm() < 1e-9, "drone {i}: {a} vs r̈ = {r_ddot}");
        }
    }

    /// Corollary 1 as a precondition of eq. (17): the joint solver refuses a singular G.
    #[test]
    fn joint_feed_forward_rejects_leaderless_groups(spec in arb_graph()) {
        let graph = spec.build();
        prop_assert_eq!(JointFeedForward::new(&graph).is_ok(), graph.leaderless_groups().is_empty());
    }
}

/// A direct check of eq. (17)'s linear system, independent of the fixed-point reading: the
/// joint feed-forward solves G a = G^A c + G^L r̈ on the paper's ring.
#[test]
fn joint_feed_forward_solves_the_interaction_matrix_system() {
    let graph = FormationGraph::paper_ring();
    let joint = JointFeedForward::new(&graph).unwrap();
    let c = [
        Vector2::new(0.5, -1.0),
        Vector2::new(0.0, 2.0),
        Vector2::new(-1.5, 0.25),
        Vector2::new(1.0, 1.0),
    ];
    let r_ddot = Vector2::new(-3.645, 0.5);
    let a = joint.solve(&c, &r_ddot);
    let g = graph.interaction_matrix();
    let adjacency = graph.adjacency();
    let leaders = DMatrix::from_fn(4, 4, |i, j| {
        if i == j && graph.is_leader(i) {
            1.0
        } else {
            0.0
        }
    });
    for axis in 0..2 {
        let a_axis = DVector::from_fn(4, |i, _| a[i][axis]);
        let c_axis = DVector::from_fn(4, |i, _| c[i][axis]);
        let rhs = &adjacency * c_axis + leaders.column_sum() * r_ddot[axis];
        assert!((g.clone() * a_axis - rhs).norm() < 1e-12);
    }
}
