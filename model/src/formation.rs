//! Formation errors: tracking error (eq. 2) and the neighbour-based formation error (eq. 5).

use nalgebra::Vector2;

use crate::graph::FormationGraph;

/// Planar position and velocity of one agent in the world frame (x, y).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PlanarState {
    /// Position x_i, metres.
    pub position_m: Vector2<f64>,
    /// Velocity ẋ_i, metres per second.
    pub velocity_m_s: Vector2<f64>,
}

/// The reference formation trajectory r(t) at one instant, with its derivatives.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ReferenceSample {
    /// r(t), metres.
    pub position_m: Vector2<f64>,
    /// ṙ(t), metres per second.
    pub velocity_m_s: Vector2<f64>,
    /// r̈(t), metres per second squared.
    pub acceleration_m_s2: Vector2<f64>,
}

/// Tracking error x_i − r − d_i0, eq. (2), and its rate ẋ_i − ṙ.
pub fn tracking_error(
    own: &PlanarState,
    offset_m: &Vector2<f64>,
    reference: &ReferenceSample,
) -> PlanarState {
    PlanarState {
        position_m: own.position_m - reference.position_m - offset_m,
        velocity_m_s: own.velocity_m_s - reference.velocity_m_s,
    }
}

/// Desired position X̄_i^d of agent `i` and its rate (proof of Proposition 4): the mean of the
/// neighbours' positions shifted by d_ij = d_i0 − d_j0, with r + d_i0 as one more term for a
/// leader.
///
/// `seen[j]` is agent j's state as agent i knows it; only i's neighbours are read.
pub fn desired_position(
    graph: &FormationGraph,
    i: usize,
    seen: &[PlanarState],
    offsets_m: &[Vector2<f64>],
    reference: &ReferenceSample,
) -> PlanarState {
    let mut position = Vector2::zeros();
    let mut velocity = Vector2::zeros();
    for &j in graph.neighbours(i) {
        let d_ij = offsets_m[i] - offsets_m[j];
        position += seen[j].position_m + d_ij;
        velocity += seen[j].velocity_m_s;
    }
    if graph.is_leader(i) {
        position += reference.position_m + offsets_m[i];
        velocity += reference.velocity_m_s;
    }
    let count = graph.normalizer(i);
    if count == 0.0 {
        // An isolated follower has no desired position; G would be singular (Corollary 1), which
        // scenario validation rejects. Holding the current state keeps the output finite.
        return seen[i];
    }
    PlanarState {
        position_m: position / count,
        velocity_m_s: velocity / count,
    }
}

/// Formation error e_i = x_i − X̄_i^d, eq. (5), and its rate ė_i, per axis.
pub fn formation_error(
    graph: &FormationGraph,
    i: usize,
    seen: &[PlanarState],
    offsets_m: &[Vector2<f64>],
    reference: &ReferenceSample,
) -> PlanarState {
    let desired = desired_position(graph, i, seen, offsets_m, reference);
    PlanarState {
        position_m: seen[i].position_m - desired.position_m,
        velocity_m_s: seen[i].velocity_m_s - desired.velocity_m_s,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::DMatrix;

    fn paper_offsets() -> Vec<Vector2<f64>> {
        let s = std::f64::consts::SQRT_2;
        vec![
            Vector2::new(0.0, s),
            Vector2::new(-s, 0.0),
            Vector2::new(0.0, -s),
            Vector2::new(s, 0.0),
        ]
    }

    #[test]
    fn follower_error_by_hand() {
        // UAV 3 (index 2) has neighbours UAV 2 and UAV 4.
        let graph = FormationGraph::paper_ring();
        let offsets = paper_offsets();
        let mut seen = vec![PlanarState::default(); 4];
        seen[1].position_m = Vector2::new(1.0, 0.0);
        seen[3].position_m = Vector2::new(3.0, 2.0);
        seen[2].position_m = Vector2::new(0.5, -1.0);
        seen[1].velocity_m_s = Vector2::new(0.2, 0.0);
        seen[3].velocity_m_s = Vector2::new(0.4, 0.0);
        let e = formation_error(&graph, 2, &seen, &offsets, &ReferenceSample::default());
        // d_32 = d_30 − d_20 = (√2, −√2); d_34 = (−√2, −√2).
        // X̄ = ((1 + √2) + (3 − √2))/2 = 2; Ȳ = ((0 − √2) + (2 − √2))/2 = 1 − √2.
        let s = std::f64::consts::SQRT_2;
        assert!((e.position_m.x - (0.5 - 2.0)).abs() < 1e-12);
        assert!((e.position_m.y - (-1.0 - (1.0 - s))).abs() < 1e-12);
        assert!((e.velocity_m_s.x - (0.0 - 0.3)).abs() < 1e-12);
    }

    #[test]
    fn leader_error_includes_the_reference() {
        let graph = FormationGraph::paper_ring();
        let offsets = paper_offsets();
        let seen = vec![PlanarState::default(); 4];
        let reference = ReferenceSample {
            position_m: Vector2::new(3.0, 0.0),
            velocity_m_s: Vector2::new(0.0, 3.0),
            ..Default::default()
        };
        let e = formation_error(&graph, 0, &seen, &offsets, &reference);
        // Leader UAV 1: neighbours 2 and 4; d_12 = (√2, √2), d_14 = (−√2, √2), r + d_10 = (3, √2).
        let s = std::f64::consts::SQRT_2;
        assert!((e.position_m.x - (-(s - s + 3.0) / 3.0)).abs() < 1e-12);
        assert!((e.position_m.y - (-(3.0 * s) / 3.0)).abs() < 1e-12);
        assert!((e.velocity_m_s.y + 1.0).abs() < 1e-12);
    }

    #[test]
    fn eq6_formation_error_is_normalized_matrix_times_tracking_error() {
        // ERRATA 3: e = (Ḡ ⊗ I2)(x − r − d0).
        let graph = FormationGraph::paper_ring();
        let offsets = paper_offsets();
        let reference = ReferenceSample {
            position_m: Vector2::new(0.7, -0.2),
            velocity_m_s: Vector2::new(0.1, 0.3),
            ..Default::default()
        };
        let seen: Vec<PlanarState> = (0..4)
            .map(|i| PlanarState {
                position_m: Vector2::new(i as f64 * 0.9 - 1.0, (i * i) as f64 * 0.3),
                velocity_m_s: Vector2::new(0.2 * i as f64, -0.1),
            })
            .collect();
        let gbar = graph.normalized_interaction_matrix().unwrap();
        for axis in 0..2 {
            let tracking = DMatrix::from_fn(4, 1, |i, _| {
                tracking_error(&seen[i], &offsets[i], &reference).position_m[axis]
            });
            let expected = &gbar * tracking;
            for i in 0..4 {
                let e = formation_error(&graph, i, &seen, &offsets, &reference);
                assert!((e.position_m[axis] - expected[i]).abs() < 1e-12);
            }
        }
    }
}
