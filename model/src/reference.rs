//! Reference formation trajectories r(t) with analytic ṙ and r̈.
//!
//! [`Reference`] is what the drones and the twin follow: analytic kinds (a fixed point, a
//! circle, a figure-eight, rest-to-rest waypoints), piecewise polynomials (Crazyswarm
//! trajectories, splines through sampled tables: [`piecewise`]) and sequences of those, shifted
//! in time when the trajectory starts later than the recording.

pub mod piecewise;
pub mod profile;

use nalgebra::Vector2;

use crate::formation::ReferenceSample;
pub use piecewise::{PiecewisePolynomial, PolynomialPiece, TableSample};
pub use profile::{PhaseProfile, SpeedProfile, Stop};

/// A planar reference trajectory of the formation.
#[derive(Debug, Clone, PartialEq)]
pub enum Reference {
    /// r(t) = point.
    Fixed {
        /// The point, m.
        point_m: Vector2<f64>,
    },
    /// A circle run counter-clockwise at the phase φ(t) of `phase` (a speed ramp from rest to
    /// the cruise, optionally a ramp-down and hold). Before the start it rests at the starting
    /// phase.
    Circle {
        /// Centre, m.
        centre_m: Vector2<f64>,
        /// Radius, m.
        radius_m: f64,
        /// Angle of the starting point on the circle, rad.
        phase_rad: f64,
        /// φ(t): cruise rate = speed / radius.
        phase: PhaseProfile,
    },
    /// A figure-eight (lemniscate of Gerono) x = a sin φ, y = b sin 2φ about the centre, from
    /// the centre towards +x, φ(t) from `phase` (cruise rate 2π / period).
    Lemniscate {
        /// Centre (where it starts and crosses itself), m.
        centre_m: Vector2<f64>,
        /// a: half its extent along x, m.
        half_length_m: f64,
        /// b: half its extent along y, m.
        half_width_m: f64,
        /// φ(t).
        phase: PhaseProfile,
    },
    /// Rest-to-rest segments between waypoints, each with a quintic smooth step (zero velocity
    /// and acceleration at every waypoint).
    Waypoints {
        /// The waypoints, m; held before the first and after the last time.
        points_m: Vec<Vector2<f64>>,
        /// Time of each waypoint, s, strictly increasing.
        times_s: Vec<f64>,
    },
    /// A piecewise polynomial (a Crazyswarm trajectory or a spline through a table).
    Piecewise(PiecewisePolynomial),
    /// References one after the other: segment k from its `start_s` on, run in its own time
    /// t − start_s (the first also before its start).
    Segments(Vec<Segment>),
    /// `inner` started `offset_s` later: r(t) = inner(t − offset_s) (`reference.start`).
    Shifted {
        /// Flight time of the inner reference's time 0, s.
        offset_s: f64,
        /// The reference.
        inner: Box<Reference>,
    },
}

/// One segment of [`Reference::Segments`].
#[derive(Debug, Clone, PartialEq)]
pub struct Segment {
    /// When the segment takes over, s.
    pub start_s: f64,
    /// Its reference, in its own time (0 at `start_s`).
    pub reference: Reference,
}

impl Reference {
    /// r(t), ṙ(t), r̈(t) at flight time `t_s`.
    pub fn sample(&self, t_s: f64) -> ReferenceSample {
        match self {
            Self::Fixed { point_m } => ReferenceSample {
                position_m: *point_m,
                ..Default::default()
            },
            Self::Circle {
                centre_m,
                radius_m,
                phase_rad,
                phase,
            } => {
                let (phi, phi_dot, phi_ddot) = phase.phase(t_s);
                let angle = phase_rad + phi;
                let (sin, cos) = angle.sin_cos();
                let radial = Vector2::new(cos, sin);
                let tangent = Vector2::new(-sin, cos);
                ReferenceSample {
                    position_m: centre_m + radial * *radius_m,
                    velocity_m_s: tangent * (radius_m * phi_dot),
                    acceleration_m_s2: tangent * (radius_m * phi_ddot)
                        - radial * (radius_m * phi_dot * phi_dot),
                }
            }
            Self::Lemniscate {
                centre_m,
                half_length_m: a,
                half_width_m: b,
                phase,
            } => lemniscate_sample(centre_m, *a, *b, phase.phase(t_s)),
            Self::Waypoints { points_m, times_s } => waypoint_sample(points_m, times_s, t_s),
            Self::Piecewise(p) => p.sample(t_s),
            Self::Segments(segments) => {
                let k = segments
                    .partition_point(|s| s.start_s <= t_s)
                    .saturating_sub(1);
                segments.get(k).map_or_else(ReferenceSample::default, |s| {
                    s.reference.sample(t_s - s.start_s)
                })
            }
            Self::Shifted { offset_s, inner } => inner.sample(t_s - offset_s),
        }
    }

    /// One line on the reference (for `quadtwin check` and the viewer's config page): the
    /// analytic kinds in full, piecewise ones by their span.
    pub fn describe(&self) -> String {
        match self {
            Self::Piecewise(p) => format!(
                "Piecewise {{ pieces: {}, from {:.3} s to {:.3} s }}",
                p.len(),
                p.start_s(),
                p.end_s()
            ),
            Self::Segments(segments) => {
                let parts: Vec<String> = segments
                    .iter()
                    .map(|s| format!("from {:.3} s: {}", s.start_s, s.reference.describe()))
                    .collect();
                format!("Segments [{}]", parts.join("; "))
            }
            Self::Shifted { offset_s, inner } => {
                format!("{}, started at {offset_s:.3} s", inner.describe())
            }
            other => format!("{other:?}"),
        }
    }
}

/// x = a sin φ, y = b sin 2φ about `centre` with its two derivatives.
fn lemniscate_sample(
    centre: &Vector2<f64>,
    a: f64,
    b: f64,
    (phi, dphi, ddphi): (f64, f64, f64),
) -> ReferenceSample {
    let (s1, c1) = phi.sin_cos();
    let (s2, c2) = (2.0 * phi).sin_cos();
    ReferenceSample {
        position_m: centre + Vector2::new(a * s1, b * s2),
        velocity_m_s: Vector2::new(a * c1 * dphi, 2.0 * b * c2 * dphi),
        acceleration_m_s2: Vector2::new(
            a * (c1 * ddphi - s1 * dphi * dphi),
            b * (2.0 * c2 * ddphi - 4.0 * s2 * dphi * dphi),
        ),
    }
}

/// A reference known only from recorded samples of r(t) (the twin's `reference.kind =
/// "channel"`): r, ṙ and r̈ from a causal local polynomial fit.
///
/// At a query time t, a cubic is fitted by least squares to the samples of the last `window_s`
/// (fewer than four samples: the highest degree they determine) and evaluated, with its first
/// two derivatives, at t — extrapolated when t is after the last sample. No sample after the
/// last [`SampledReference::push`] is used, so the estimate is causal. Its error on a smooth
/// trajectory is of the order of r⁽⁴⁾·window² for r̈; measurement noise on the samples is
/// passed to r̈ amplified by about 1/window²: a longer window for noisy channels.
#[derive(Debug, Clone, PartialEq)]
pub struct SampledReference {
    window_s: f64,
    samples: std::collections::VecDeque<(f64, Vector2<f64>)>,
}

impl SampledReference {
    /// Most samples kept (whatever the window and rate).
    pub const MAX_SAMPLES: usize = 4096;

    /// A fit over the last `window_s` of samples (at least 1 ms).
    pub fn new(window_s: f64) -> Self {
        Self {
            window_s: window_s.max(1e-3),
            samples: std::collections::VecDeque::new(),
        }
    }

    /// Adds r(`t_s`) = `position_m`; a sample not after the last one is ignored.
    pub fn push(&mut self, t_s: f64, position_m: Vector2<f64>) {
        if self.samples.back().is_some_and(|(t, _)| t_s <= *t) {
            return;
        }
        self.samples.push_back((t_s, position_m));
        while self.samples.len() > Self::MAX_SAMPLES
            || self
                .samples
                .front()
                .is_some_and(|(t, _)| *t < t_s - self.window_s)
        {
            self.samples.pop_front();
        }
    }

    /// Whether no sample has come yet.
    pub fn is_empty(&self) -> bool {
        self.samples.is_empty()
    }

    /// r, ṙ, r̈ at `t_s` from the samples so far; `None` before the first.
    pub fn sample(&self, t_s: f64) -> Option<ReferenceSample> {
        let &(t_last, p_last) = self.samples.back()?;
        let degree = (self.samples.len() - 1).min(3);
        let hold = ReferenceSample {
            position_m: p_last,
            ..Default::default()
        };
        if degree == 0 {
            return Some(hold);
        }
        // Normalised time x = (t − t_last)/h keeps the normal equations well conditioned.
        let h = self.window_s;
        let m = degree + 1;
        let mut normal = nalgebra::DMatrix::<f64>::zeros(m, m);
        let mut rhs = nalgebra::DMatrix::<f64>::zeros(m, 2);
        for &(t, p) in &self.samples {
            let x = (t - t_last) / h;
            let powers: Vec<f64> = (0..m).map(|j| x.powi(j as i32)).collect();
            for a in 0..m {
                for b in 0..m {
                    normal[(a, b)] += powers[a] * powers[b];
                }
                rhs[(a, 0)] += powers[a] * p.x;
                rhs[(a, 1)] += powers[a] * p.y;
            }
        }
        let Some(coefficients) = normal.lu().solve(&rhs) else {
            return Some(hold);
        };
        let x = (t_s - t_last) / h;
        let mut out = ReferenceSample::default();
        for j in 0..m {
            let c = Vector2::new(coefficients[(j, 0)], coefficients[(j, 1)]);
            let jf = j as f64;
            out.position_m += c * x.powi(j as i32);
            if j >= 1 {
                out.velocity_m_s += c * (jf * x.powi(j as i32 - 1) / h);
            }
            if j >= 2 {
                out.acceleration_m_s2 += c * (jf * (jf - 1.0) * x.powi(j as i32 - 2) / (h * h));
            }
        }
        let finite = out
            .position_m
            .iter()
            .chain(out.velocity_m_s.iter())
            .chain(out.acceleration_m_s2.iter())
            .all(|v| v.is_finite());
        Some(if finite { out } else { hold })
    }
}

fn waypoint_sample(points: &[Vector2<f64>], times: &[f64], t_s: f64) -> ReferenceSample {
    let (Some(first), Some(last)) = (points.first(), points.last()) else {
        return ReferenceSample::default();
    };
    let at_rest = |p: &Vector2<f64>| ReferenceSample {
        position_m: *p,
        ..Default::default()
    };
    let Some(segment) = times.windows(2).position(|w| t_s >= w[0] && t_s < w[1]) else {
        return if times.first().is_some_and(|&t0| t_s < t0) {
            at_rest(first)
        } else {
            at_rest(last)
        };
    };
    let (t0, t1) = (times[segment], times[segment + 1]);
    let (p0, p1) = (points[segment], points[segment + 1]);
    let span = t1 - t0;
    let (s, ds, dds) = SpeedProfile::Quintic.step((t_s - t0) / span);
    let delta = p1 - p0;
    ReferenceSample {
        position_m: p0 + delta * s,
        velocity_m_s: delta * (ds / span),
        acceleration_m_s2: delta * (dds / (span * span)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn circle() -> Reference {
        Reference::Circle {
            centre_m: Vector2::new(0.5, -0.5),
            radius_m: 2.0,
            phase_rad: 0.3,
            phase: PhaseProfile {
                omega_rad_s: 2.7 / 2.0,
                ramp_s: 6.0,
                start_s: 1.0,
                profile: SpeedProfile::Quintic,
                stop: None,
            },
        }
    }

    /// Checks ṙ and r̈ against central differences of r and ṙ.
    fn assert_derivatives_consistent(r: &Reference, times: &[f64]) {
        let h = 1e-5;
        for &t in times {
            let s = r.sample(t);
            let dr = (r.sample(t + h).position_m - r.sample(t - h).position_m) / (2.0 * h);
            let ddr = (r.sample(t + h).velocity_m_s - r.sample(t - h).velocity_m_s) / (2.0 * h);
            assert!(
                (dr - s.velocity_m_s).norm() < 1e-6,
                "t={t}: ṙ {dr} vs {}",
                s.velocity_m_s
            );
            assert!(
                (ddr - s.acceleration_m_s2).norm() < 1e-5,
                "t={t}: r̈ {ddr} vs {}",
                s.acceleration_m_s2
            );
        }
    }

    #[test]
    fn circle_derivatives_are_analytic_and_consistent() {
        assert_derivatives_consistent(&circle(), &[0.5, 1.3, 3.0, 6.9, 7.5, 20.0]);
    }

    #[test]
    fn circle_cruise_speed_and_centripetal_acceleration() {
        let s = circle().sample(30.0);
        assert!((s.velocity_m_s.norm() - 2.7).abs() < 1e-12);
        // v²/R = 3.645 m/s², the tilt atan(3.645/10) ≈ 20° of the paper's Fig. 14.
        assert!((s.acceleration_m_s2.norm() - 2.7 * 2.7 / 2.0).abs() < 1e-12);
        assert!(((s.position_m - Vector2::new(0.5, -0.5)).norm() - 2.0).abs() < 1e-12);
    }

    #[test]
    fn sampled_reference_recovers_the_circle_causally() {
        let r = circle();
        let mut sampled = SampledReference::new(0.05);
        assert!(sampled.sample(0.0).is_none());
        let rate_hz = 240.0;
        let mut worst = [0.0_f64; 3];
        for k in 0..(12.0 * rate_hz) as usize {
            let t = k as f64 / rate_hz;
            sampled.push(t, r.sample(t).position_m);
            if t < 8.0 {
                continue; // past the speed ramp: the cruise
            }
            // 5 ms ahead of the last sample, as the twin asks it (capture + latency).
            let (exact, fit) = (r.sample(t + 0.005), sampled.sample(t + 0.005).unwrap());
            worst[0] = worst[0].max((exact.position_m - fit.position_m).norm());
            worst[1] = worst[1].max((exact.velocity_m_s - fit.velocity_m_s).norm());
            worst[2] = worst[2].max((exact.acceleration_m_s2 - fit.acceleration_m_s2).norm());
        }
        assert!(
            worst[0] < 1e-6 && worst[1] < 1e-4 && worst[2] < 0.02,
            "{worst:?}"
        );
        // Fewer than four samples: lower degrees; a repeated time is ignored.
        let mut two = SampledReference::new(0.05);
        two.push(1.0, Vector2::new(0.0, 0.0));
        two.push(1.0, Vector2::new(9.0, 9.0));
        two.push(1.01, Vector2::new(0.01, 0.0));
        let s = two.sample(1.02).unwrap();
        assert!((s.position_m - Vector2::new(0.02, 0.0)).norm() < 1e-12);
        assert!((s.velocity_m_s - Vector2::new(1.0, 0.0)).norm() < 1e-9);
        assert!(s.acceleration_m_s2.norm() < 1e-12);
    }

    #[test]
    fn circle_with_ramp_down_holds_at_rest() {
        let Reference::Circle { phase, .. } = circle() else {
            unreachable!()
        };
        for profile in [SpeedProfile::Cubic, SpeedProfile::Quintic] {
            let r = Reference::Circle {
                centre_m: Vector2::new(0.5, -0.5),
                radius_m: 2.0,
                phase_rad: 0.3,
                phase: PhaseProfile {
                    profile,
                    stop: Some(Stop {
                        stop_s: 10.0,
                        ramp_down_s: 4.0,
                    }),
                    ..phase
                },
            };
            assert_derivatives_consistent(&r, &[3.0, 9.0, 10.5, 12.0, 13.9, 15.0]);
            let held = r.sample(20.0);
            assert!(held.velocity_m_s.norm() < 1e-12 && held.acceleration_m_s2.norm() < 1e-12);
            assert!((held.position_m - r.sample(14.0).position_m).norm() < 1e-12);
        }
    }

    #[test]
    fn lemniscate_is_a_figure_eight_through_its_centre() {
        let r = Reference::Lemniscate {
            centre_m: Vector2::new(1.0, 2.0),
            half_length_m: 1.5,
            half_width_m: 0.5,
            phase: PhaseProfile {
                omega_rad_s: std::f64::consts::TAU / 8.0,
                ramp_s: 2.0,
                start_s: 0.5,
                profile: SpeedProfile::Quintic,
                stop: None,
            },
        };
        assert_derivatives_consistent(&r, &[0.2, 1.0, 2.4, 5.0, 9.7]);
        assert!((r.sample(0.0).position_m - Vector2::new(1.0, 2.0)).norm() < 1e-12);
        let (mut max_x, mut max_y) = (0.0_f64, 0.0_f64);
        for k in 0..2000 {
            let p = r.sample(3.0 + k as f64 * 0.005).position_m - Vector2::new(1.0, 2.0);
            max_x = max_x.max(p.x.abs());
            max_y = max_y.max(p.y.abs());
        }
        assert!((max_x - 1.5).abs() < 1e-3 && (max_y - 0.5).abs() < 1e-3);
    }

    #[test]
    fn segments_and_shifts_run_in_their_own_time() {
        let first = Reference::Waypoints {
            points_m: vec![Vector2::new(0.0, 0.0), Vector2::new(1.0, 0.0)],
            times_s: vec![0.0, 2.0],
        };
        let second = Reference::Waypoints {
            points_m: vec![Vector2::new(1.0, 0.0), Vector2::new(1.0, 3.0)],
            times_s: vec![0.0, 3.0],
        };
        let r = Reference::Shifted {
            offset_s: 7.3,
            inner: Box::new(Reference::Segments(vec![
                Segment {
                    start_s: 0.0,
                    reference: first.clone(),
                },
                Segment {
                    start_s: 2.0,
                    reference: second.clone(),
                },
            ])),
        };
        let close = |a: ReferenceSample, b: ReferenceSample| {
            (a.position_m - b.position_m).norm() < 1e-12
                && (a.velocity_m_s - b.velocity_m_s).norm() < 1e-12
                && (a.acceleration_m_s2 - b.acceleration_m_s2).norm() < 1e-12
        };
        assert!(close(r.sample(8.3), first.sample(1.0)));
        assert!(close(r.sample(10.8), second.sample(1.5)));
        assert_eq!(r.sample(0.0).position_m, Vector2::new(0.0, 0.0));
        assert!(
            r.describe().contains("started at 7.300 s"),
            "{}",
            r.describe()
        );
    }

    #[test]
    fn waypoints_rest_to_rest() {
        let r = Reference::Waypoints {
            points_m: vec![
                Vector2::new(0.0, 0.0),
                Vector2::new(2.0, 1.0),
                Vector2::new(2.0, -1.0),
            ],
            times_s: vec![1.0, 4.0, 6.0],
        };
        assert_derivatives_consistent(&r, &[1.5, 2.5, 3.9, 4.5, 5.5]);
        assert!((r.sample(4.0).position_m - Vector2::new(2.0, 1.0)).norm() < 1e-12);
        assert!(r.sample(4.0).velocity_m_s.norm() < 1e-12);
        assert!((r.sample(9.0).position_m - Vector2::new(2.0, -1.0)).norm() < 1e-12);
        assert!((r.sample(0.0).position_m).norm() < 1e-12);
    }
}
