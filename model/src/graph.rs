//! The formation graph and its interaction matrix (Section II of the paper).

use nalgebra::{DMatrix, DVector, SymmetricEigen};

use crate::error::ModelError;

/// An undirected simple graph over drones `0..n`, plus the set of leaders.
///
/// Agents are indices; names live in the scenario. Neighbour lists are sorted so every loop over
/// them runs in a fixed order.
#[derive(Debug, Clone, PartialEq)]
pub struct FormationGraph {
    neighbours: Vec<Vec<usize>>,
    leaders: Vec<bool>,
}

impl FormationGraph {
    /// Builds the graph of `n` agents from undirected `edges` and the `leaders`' indices.
    ///
    /// Rejects self-loops, repeated edges and indices out of range (the graph must be simple).
    /// It does not require G to be invertible: see [`FormationGraph::check_invertible`].
    pub fn new(n: usize, edges: &[(usize, usize)], leaders: &[usize]) -> Result<Self, ModelError> {
        if n == 0 {
            return Err(ModelError::NoDrones);
        }
        let name = |i: usize| format!("#{i}");
        let mut neighbours = vec![Vec::new(); n];
        for &(a, b) in edges {
            for v in [a, b] {
                if v >= n {
                    return Err(ModelError::UnknownDrone {
                        key: "formation.edges".into(),
                        name: name(v),
                        declared: format!("#0..#{}", n - 1),
                    });
                }
            }
            if a == b {
                return Err(ModelError::SelfLoop { name: name(a) });
            }
            if neighbours[a].contains(&b) {
                return Err(ModelError::DuplicateEdge {
                    a: name(a),
                    b: name(b),
                });
            }
            neighbours[a].push(b);
            neighbours[b].push(a);
        }
        for list in &mut neighbours {
            list.sort_unstable();
        }
        let mut is_leader = vec![false; n];
        for &l in leaders {
            if l >= n {
                return Err(ModelError::UnknownDrone {
                    key: "formation.leaders".into(),
                    name: name(l),
                    declared: format!("#0..#{}", n - 1),
                });
            }
            is_leader[l] = true;
        }
        Ok(Self {
            neighbours,
            leaders: is_leader,
        })
    }

    /// Number of agents n = |V|.
    pub fn len(&self) -> usize {
        self.neighbours.len()
    }

    /// Always false: a graph has at least one agent.
    pub fn is_empty(&self) -> bool {
        self.neighbours.is_empty()
    }

    /// The neighbour set N_i of agent `i`, sorted.
    pub fn neighbours(&self, i: usize) -> &[usize] {
        &self.neighbours[i]
    }

    /// Whether agent `i` is a leader (ω_i^l = 1).
    pub fn is_leader(&self, i: usize) -> bool {
        self.leaders[i]
    }

    /// The undirected edges, each once as `(a, b)` with `a < b`, in a fixed order.
    pub fn edges(&self) -> Vec<(usize, usize)> {
        let mut out = Vec::new();
        for (a, list) in self.neighbours.iter().enumerate() {
            out.extend(list.iter().filter(|&&b| b > a).map(|&b| (a, b)));
        }
        out
    }

    /// The diagonal of G^D + G^L: |N_i| for a follower, |N_i| + 1 for a leader.
    pub fn normalizer(&self, i: usize) -> f64 {
        self.neighbours[i].len() as f64 + if self.leaders[i] { 1.0 } else { 0.0 }
    }

    /// Adjacency matrix G^A.
    pub fn adjacency(&self) -> DMatrix<f64> {
        let n = self.len();
        let mut a = DMatrix::zeros(n, n);
        for (i, list) in self.neighbours.iter().enumerate() {
            for &j in list {
                a[(i, j)] = 1.0;
            }
        }
        a
    }

    /// Interaction matrix G = G^D − G^A + G^L, eq. (1).
    pub fn interaction_matrix(&self) -> DMatrix<f64> {
        let n = self.len();
        let mut g = -self.adjacency();
        for i in 0..n {
            g[(i, i)] = self.normalizer(i);
        }
        g
    }

    /// Normalized interaction matrix Ḡ = (G^D + G^L)⁻¹ G (before Proposition 3).
    ///
    /// Fails for an isolated follower, whose row of G^D + G^L is zero.
    pub fn normalized_interaction_matrix(&self) -> Result<DMatrix<f64>, ModelError> {
        let mut g = self.interaction_matrix();
        for i in 0..self.len() {
            let d = self.normalizer(i);
            if d == 0.0 {
                return Err(self.leaderless_error(vec![i]));
            }
            g.row_mut(i).scale_mut(1.0 / d);
        }
        Ok(g)
    }

    /// Eigenvalues of G, ascending (G is symmetric, so they are real).
    pub fn eigenvalues(&self) -> Vec<f64> {
        let eig = SymmetricEigen::new(self.interaction_matrix());
        let mut values: Vec<f64> = eig.eigenvalues.iter().copied().collect();
        values.sort_by(f64::total_cmp);
        values
    }

    /// Smallest eigenvalue λmin(G); G is positive-definite iff it is > 0.
    pub fn lambda_min(&self) -> f64 {
        self.eigenvalues().first().copied().unwrap_or(f64::NAN)
    }

    /// Eigenvalues of Ḡ, ascending: real by Proposition 3, computed through the symmetric
    /// similar matrix (G^D + G^L)^{-1/2} G (G^D + G^L)^{-1/2}.
    pub fn normalized_eigenvalues(&self) -> Result<Vec<f64>, ModelError> {
        let n = self.len();
        let mut s = self.interaction_matrix();
        let mut scale = DVector::zeros(n);
        for i in 0..n {
            let d = self.normalizer(i);
            if d == 0.0 {
                return Err(self.leaderless_error(vec![i]));
            }
            scale[i] = 1.0 / d.sqrt();
        }
        for i in 0..n {
            for j in 0..n {
                s[(i, j)] *= scale[i] * scale[j];
            }
        }
        let mut values: Vec<f64> = SymmetricEigen::new(s).eigenvalues.iter().copied().collect();
        values.sort_by(f64::total_cmp);
        Ok(values)
    }

    /// The connected sub-groups, each sorted, in order of their smallest member.
    pub fn connected_components(&self) -> Vec<Vec<usize>> {
        let n = self.len();
        let mut seen = vec![false; n];
        let mut groups = Vec::new();
        for start in 0..n {
            if seen[start] {
                continue;
            }
            seen[start] = true;
            let mut stack = vec![start];
            let mut group = Vec::new();
            while let Some(v) = stack.pop() {
                group.push(v);
                for &w in &self.neighbours[v] {
                    if !seen[w] {
                        seen[w] = true;
                        stack.push(w);
                    }
                }
            }
            group.sort_unstable();
            groups.push(group);
        }
        groups
    }

    /// Connected sub-groups with no leader: by Corollary 1 (and its converse) these are exactly
    /// what makes G singular.
    pub fn leaderless_groups(&self) -> Vec<Vec<usize>> {
        self.connected_components()
            .into_iter()
            .filter(|g| !g.iter().any(|&i| self.leaders[i]))
            .collect()
    }

    /// Corollary 1 as a check: `Ok` when every connected sub-group has a leader (then G is
    /// positive-definite), otherwise the first leaderless sub-group as an error.
    pub fn check_invertible(&self) -> Result<(), ModelError> {
        match self.leaderless_groups().into_iter().next() {
            None => Ok(()),
            Some(group) => Err(self.leaderless_error(group)),
        }
    }

    fn leaderless_error(&self, members: Vec<usize>) -> ModelError {
        ModelError::LeaderlessGroup {
            members: members.iter().map(|i| format!("#{i}")).collect(),
        }
    }

    /// The paper's topology of Fig. 1(b): ring 1-2-3-4-1, UAV 1 the only leader (indices 0..4).
    pub fn paper_ring() -> Self {
        // Fixed, valid input: construction cannot fail.
        match Self::new(4, &[(0, 1), (1, 2), (2, 3), (3, 0)], &[0]) {
            Ok(g) => g,
            Err(e) => unreachable!("the paper's ring is a valid graph: {e}"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_ring_interaction_matrix_by_hand() {
        let g = FormationGraph::paper_ring().interaction_matrix();
        #[rustfmt::skip]
        let expected = DMatrix::from_row_slice(4, 4, &[
             3.0, -1.0,  0.0, -1.0,
            -1.0,  2.0, -1.0,  0.0,
             0.0, -1.0,  2.0, -1.0,
            -1.0,  0.0, -1.0,  2.0,
        ]);
        assert_eq!(g, expected);
    }

    #[test]
    fn paper_ring_is_positive_definite_and_uav3_is_not_adjacent_to_the_leader() {
        let graph = FormationGraph::paper_ring();
        assert!(graph.lambda_min() > 0.0);
        assert!(!graph.neighbours(2).contains(&0));
        // By the 2↔4 symmetry the eigenvalues are 2 (on (0, 1, 0, −1)) and the roots of
        // λ³ − 7λ² + 12λ − 2 (by hand); λmin ≈ 0.1864 is the smallest root.
        let l = graph.lambda_min();
        assert!((l * l * l - 7.0 * l * l + 12.0 * l - 2.0).abs() < 1e-12);
        assert!((l - 0.1864).abs() < 1e-3, "{l}");
        assert!(graph.eigenvalues().iter().any(|&v| (v - 2.0).abs() < 1e-12));
    }

    #[test]
    fn normalized_matrix_rows_divide_by_degree_plus_leader() {
        let graph = FormationGraph::paper_ring();
        let gbar = graph.normalized_interaction_matrix().unwrap();
        assert!((gbar[(0, 0)] - 1.0).abs() < 1e-15);
        assert!((gbar[(0, 1)] + 1.0 / 3.0).abs() < 1e-15);
        assert!((gbar[(2, 1)] + 0.5).abs() < 1e-15);
        // Follower rows of Ḡ sum to zero (the Laplacian part), leader rows to 1/(|N|+1).
        assert!(gbar.row(2).sum().abs() < 1e-15);
        assert!((gbar.row(0).sum() - 1.0 / 3.0).abs() < 1e-15);
    }

    #[test]
    fn leaderless_subgroup_is_diagnosed() {
        let graph = FormationGraph::new(5, &[(0, 1), (2, 3), (3, 4)], &[1]).unwrap();
        assert_eq!(graph.leaderless_groups(), vec![vec![2, 3, 4]]);
        let err = graph.check_invertible().unwrap_err();
        assert!(err.to_string().contains("#2, #3, #4"), "{err}");
        assert!(graph.lambda_min().abs() < 1e-12);
    }

    #[test]
    fn simple_graph_is_enforced() {
        assert!(matches!(
            FormationGraph::new(2, &[(0, 0)], &[0]),
            Err(ModelError::SelfLoop { .. })
        ));
        assert!(matches!(
            FormationGraph::new(2, &[(0, 1), (1, 0)], &[0]),
            Err(ModelError::DuplicateEdge { .. })
        ));
        assert!(matches!(
            FormationGraph::new(2, &[(0, 2)], &[0]),
            Err(ModelError::UnknownDrone { .. })
        ));
    }
}
