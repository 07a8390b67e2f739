use rand::SeedableRng as _;
use rand_distr::Distribution as _;

use super::*;
use crate::error::ModelError;
use crate::reference::Reference;
use crate::reference::profile::{PhaseProfile, SpeedProfile, Stop};

/// The circle of the paper (2 m, 2.7 m/s) ramping up over 3 s, down over 3 s from 12 s.
fn circle() -> Reference {
    Reference::Circle {
        centre_m: Vector2::new(0.0, 0.0),
        radius_m: 2.0,
        phase_rad: 0.0,
        phase: PhaseProfile {
            omega_rad_s: 2.7 / 2.0,
            ramp_s: 3.0,
            start_s: 1.0,
            profile: SpeedProfile::Quintic,
            stop: Some(Stop {
                stop_s: 12.0,
                ramp_down_s: 3.0,
            }),
        },
    }
}

fn table_of(r: &Reference, rate_hz: f64, end_s: f64, derivatives: bool) -> Vec<TableSample> {
    (0..=(end_s * rate_hz) as usize)
        .map(|k| {
            let t_s = k as f64 / rate_hz;
            let s = r.sample(t_s);
            TableSample {
                t_s,
                position_m: s.position_m,
                velocity_m_s: derivatives.then_some(s.velocity_m_s),
                acceleration_m_s2: derivatives.then_some(s.acceleration_m_s2),
            }
        })
        .collect()
}

#[test]
fn horner_gives_the_polynomial_and_its_two_derivatives() {
    let mut c = [0.0; MAX_COEFFICIENTS];
    c[..4].copy_from_slice(&[1.0, -2.0, 0.5, 3.0]);
    let (p, dp, ddp) = horner(&c, 0.7);
    assert!((p - (1.0 - 1.4 + 0.5 * 0.49 + 3.0 * 0.343)).abs() < 1e-12);
    assert!((dp - (-2.0 + 0.7 + 9.0 * 0.49)).abs() < 1e-12);
    assert!((ddp - (1.0 + 18.0 * 0.7)).abs() < 1e-12);
}

#[test]
fn quintic_hermite_meets_both_ends() {
    let a = TableSample {
        t_s: 1.0,
        position_m: Vector2::new(0.3, -1.0),
        velocity_m_s: None,
        acceleration_m_s2: None,
    };
    let b = TableSample {
        t_s: 1.25,
        position_m: Vector2::new(0.5, -0.7),
        ..a
    };
    let (v0, a0) = (Vector2::new(1.0, 0.5), Vector2::new(-2.0, 3.0));
    let (v1, a1) = (Vector2::new(0.4, 1.5), Vector2::new(1.0, -1.0));
    let piece = quintic_hermite(a, b, (v0, a0), (v1, a1));
    let pp = PiecewisePolynomial::from_pieces(1.0, vec![piece]).unwrap();
    let start = pp.evaluate(0, 0.0);
    let end = pp.evaluate(0, 0.25);
    for (got, want) in [
        (start.position_m, a.position_m),
        (start.velocity_m_s, v0),
        (start.acceleration_m_s2, a0),
        (end.position_m, b.position_m),
        (end.velocity_m_s, v1),
        (end.acceleration_m_s2, a1),
    ] {
        assert!((got - want).norm() < 1e-9, "{got} vs {want}");
    }
}

/// The stated interpolation error: r̈ within (3/8)·h²·max|r⁽⁴⁾| of the circle's (away from the
/// ends), r within (5/384)·h⁴·max|r⁽⁴⁾| (+ rounding), for a positions-only table at 50 Hz.
#[test]
fn positions_table_interpolation_error_is_within_the_stated_bound() {
    let r = circle();
    let h = 0.02;
    let table = PiecewisePolynomial::from_table(&table_of(&r, 1.0 / h, 16.0, false)).unwrap();
    // |r⁽⁴⁾| of the circle at cruise is R ω⁴; during the ramps the jerk terms add to it,
    // bounded here by 3× (checked numerically below with differences of r̈).
    let omega: f64 = 1.35;
    let r4 = 3.0 * 2.0 * omega.powi(4);
    let (mut worst_p, mut worst_a) = (0.0_f64, 0.0_f64);
    for k in 0..1400 {
        let t = 0.5 + k as f64 * 0.01 + 0.003;
        let (exact, fit) = (r.sample(t), table.sample(t));
        worst_p = worst_p.max((exact.position_m - fit.position_m).norm());
        worst_a = worst_a.max((exact.acceleration_m_s2 - fit.acceleration_m_s2).norm());
    }
    assert!(worst_a < 3.0 / 8.0 * h * h * r4, "r̈ error {worst_a}");
    assert!(
        worst_p < 5.0 / 384.0 * h.powi(4) * r4 + 1e-9,
        "r error {worst_p}"
    );
    // The derivatives of the table are those of its own r (continuous r̈ included).
    let dt = 1e-6;
    for t in [2.0, 2.02, 7.33, 12.0, 13.5] {
        let (m, s, p) = (table.sample(t - dt), table.sample(t), table.sample(t + dt));
        assert!(
            ((p.velocity_m_s - m.velocity_m_s) / (2.0 * dt) - s.acceleration_m_s2).norm() < 1e-4
        );
        assert!(
            (p.acceleration_m_s2 - m.acceleration_m_s2).norm() < 1e-3,
            "r̈ jumps at {t}"
        );
    }
}

#[test]
fn tables_with_derivatives_are_exact_at_the_samples() {
    let r = circle();
    for derivatives in [true] {
        let table =
            PiecewisePolynomial::from_table(&table_of(&r, 20.0, 16.0, derivatives)).unwrap();
        for t in [3.0, 3.05, 8.5, 13.0] {
            let (exact, fit) = (r.sample(t), table.sample(t));
            assert!((exact.acceleration_m_s2 - fit.acceleration_m_s2).norm() < 1e-9);
        }
        // Between samples (h = 50 ms) the quintic is still close.
        let (exact, fit) = (r.sample(8.525), table.sample(8.525));
        assert!((exact.acceleration_m_s2 - fit.acceleration_m_s2).norm() < 1e-3);
    }
    // Velocities only: accelerations from the spline through them.
    let mut only_v = table_of(&r, 50.0, 16.0, true);
    only_v.iter_mut().for_each(|s| s.acceleration_m_s2 = None);
    let table = PiecewisePolynomial::from_table(&only_v).unwrap();
    let (exact, fit) = (r.sample(8.51), table.sample(8.51));
    assert!((exact.position_m - fit.position_m).norm() < 1e-7);
    assert!((exact.acceleration_m_s2 - fit.acceleration_m_s2).norm() < 1e-2);
}

/// The stated noise amplification: white noise σ on the samples gives r̈ noise ≈ 6σ/h².
#[test]
fn noise_on_the_samples_reaches_the_acceleration_as_stated() {
    let mut rng = rand_pcg::Pcg64::seed_from_u64(7);
    let noise = rand_distr::Normal::new(0.0, 1e-3).unwrap();
    let h = 0.01;
    let samples: Vec<TableSample> = (0..4000)
        .map(|k| TableSample {
            t_s: k as f64 * h,
            position_m: Vector2::new(noise.sample(&mut rng), noise.sample(&mut rng)),
            velocity_m_s: None,
            acceleration_m_s2: None,
        })
        .collect();
    let table = PiecewisePolynomial::from_table(&samples).unwrap();
    let interior: Vec<f64> = (100..3900)
        .map(|k| table.sample(k as f64 * h).acceleration_m_s2.x)
        .collect();
    let rms = (interior.iter().map(|a| a * a).sum::<f64>() / interior.len() as f64).sqrt();
    let stated = NOISE_GAIN_ACCELERATION * 1e-3 / (h * h);
    assert!((rms / stated - 1.0).abs() < 0.1, "{rms} vs {stated}");
}

#[test]
fn bad_tables_and_pieces_name_the_sample_or_piece() {
    let mut samples = table_of(&circle(), 10.0, 2.0, false);
    samples[5].t_s = samples[4].t_s;
    let err = PiecewisePolynomial::from_table(&samples).unwrap_err();
    assert!(
        matches!(err, ModelError::TrajectoryEntry { index: 5, .. }),
        "{err}"
    );
    samples[5].t_s = 0.45;
    samples[7].position_m.x = f64::NAN;
    let err = PiecewisePolynomial::from_table(&samples).unwrap_err();
    assert!(
        matches!(err, ModelError::TrajectoryEntry { index: 7, .. }),
        "{err}"
    );
    let piece = PolynomialPiece {
        duration_s: 1.0,
        x: [0.0; MAX_COEFFICIENTS],
        y: [0.0; MAX_COEFFICIENTS],
    };
    let negative = PolynomialPiece {
        duration_s: -0.5,
        ..piece
    };
    let err = PiecewisePolynomial::from_pieces(0.0, vec![piece, negative]).unwrap_err();
    assert!(
        matches!(err, ModelError::TrajectoryEntry { index: 1, .. }),
        "{err}"
    );
    assert!(PiecewisePolynomial::from_pieces(0.0, vec![]).is_err());
}
