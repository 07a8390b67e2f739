//! The cubic smoothing spline of a noisy table of positions (`reference.noise_m`), by
//! Reinsch's algorithm (Numer. Math. 10, 1967; Green & Silverman, *Nonparametric Regression
//! and Generalized Linear Models*, ch. 2), over nalgebra vectors with a banded Cholesky solve.
//!
//! Of all C² functions, g minimizes Σ_k |r_k − g(t_k)|² + λ ∫ |g''|² dt: a natural cubic spline
//! with knots at the samples (order 4: r̈ continuous and piecewise linear, r̈ = 0 at both
//! ends), no longer through them. With γ the second derivatives at the interior knots,
//! (R + λ QᵀQ) γ = Qᵀ r and g = r − λ Q γ, Q and R the band matrices of the knot spacings.
//! λ is chosen, as Reinsch does, so that the fit leaves the residual the noise explains:
//! Σ_k |r_k − g(t_k)|² = 2 n σ² (two axes, n samples; bisection on log λ).
//!
//! What it does to the table (uniform spacing h, the spline's equivalent kernel, Silverman
//! 1984): a low-pass of bandwidth b = (λ h)^¼, transfer 1 / (1 + (b ω)⁴). Hence
//! - white noise σ on the samples reaches r, ṙ, r̈ with standard deviations
//!   σ √(c₀ h / b), σ √(c₁ h / b³), σ √(c₂ h / b⁵), c₀ = 3/(8√2), c₁ = c₂ = 1/(8√2)
//!   ([`NoiseGains`]; the interpolating spline's r̈ noise is 6σ/h² instead);
//! - a motion at angular frequency ω (the circle's ω = v / R) is attenuated by
//!   (b ω)⁴ / (1 + (b ω)⁴) of itself: r̈'s error is that fraction of |r̈|.

use nalgebra::Vector2;

use super::piecewise::{PolynomialPiece, pieces_from_knots};

/// Bracket of the bisection on λ, s³ (scaled by h³ of the table).
const LOG_LAMBDA_RANGE: (f64, f64) = (-12.0, 12.0);
const BISECTIONS: usize = 60;

/// The factors of the noise reaching r, ṙ, r̈ (see the module docs): noise σ on the samples,
/// spacing h, bandwidth b give σ √(c h / b^(2k+1)) on the k-th derivative.
pub struct NoiseGains;

impl NoiseGains {
    /// c₀ (position).
    pub const POSITION: f64 = 0.265_165_042_944_955_3;
    /// c₁ (velocity).
    pub const VELOCITY: f64 = 0.088_388_347_648_318_4;
    /// c₂ (acceleration).
    pub const ACCELERATION: f64 = 0.088_388_347_648_318_4;
}

/// The smoothing spline's fit: its pieces, λ, the bandwidth b and the RMS residual.
#[derive(Debug, Clone, PartialEq)]
pub struct SmoothingFit {
    /// The spline, one piece per interval.
    pub pieces: Vec<PolynomialPiece>,
    /// The smoothing parameter λ, s³.
    pub lambda_s3: f64,
    /// The equivalent kernel's bandwidth (λ h̄)^¼ with h̄ the mean spacing, s.
    pub bandwidth_s: f64,
    /// RMS of |r_k − g(t_k)| (per axis), m.
    pub residual_rms_m: f64,
}

/// The smoothing spline through `values` at times `t` (strictly increasing, at least 3) for
/// white noise of `noise_m` per axis (> 0).
pub fn smoothing_spline(t: &[f64], values: &[Vector2<f64>], noise_m: f64) -> SmoothingFit {
    let n = t.len();
    let h: Vec<f64> = t.windows(2).map(|w| w[1] - w[0]).collect();
    let mean_h = (t[n - 1] - t[0]) / (n - 1) as f64;
    let target = 2.0 * n as f64 * noise_m * noise_m;
    let rss = |knots: &[Vector2<f64>]| -> f64 {
        knots
            .iter()
            .zip(values)
            .map(|(g, r)| (g - r).norm_squared())
            .sum()
    };
    let scale = mean_h.powi(3);
    let lambda = |log: f64| scale * 10f64.powf(log);
    // RSS grows with λ: keep RSS(lo) ≤ target < RSS(hi); when even the smoothest fit (nearly
    // the straight line) leaves less than the noise, take it.
    let (mut lo, mut hi) = LOG_LAMBDA_RANGE;
    if rss(&solve(&h, values, lambda(hi)).0) > target {
        for _ in 0..BISECTIONS {
            let mid = 0.5 * (lo + hi);
            if rss(&solve(&h, values, lambda(mid)).0) > target {
                hi = mid;
            } else {
                lo = mid;
            }
        }
    } else {
        lo = hi;
    }
    let lambda_s3 = lambda(lo);
    let (knots, second) = solve(&h, values, lambda_s3);
    SmoothingFit {
        residual_rms_m: (rss(&knots) / (2 * n) as f64).sqrt(),
        pieces: pieces_from_knots(&h, &knots, &second),
        lambda_s3,
        bandwidth_s: (lambda_s3 * mean_h).powf(0.25),
    }
}

/// (knot values g, second derivatives M with M₀ = M_{n−1} = 0) for smoothing `lambda`.
fn solve(
    h: &[f64],
    values: &[Vector2<f64>],
    lambda: f64,
) -> (Vec<Vector2<f64>>, Vec<Vector2<f64>>) {
    let n = values.len();
    let m = n - 2;
    // Q (n × m): column j (interior knot j + 1) has 1/h_j, −1/h_j − 1/h_{j+1}, 1/h_{j+1} in
    // rows j, j + 1, j + 2. Row r of Q as (column, value) pairs.
    let q_row = |r: usize| -> [(usize, f64); 3] {
        let mut out = [(usize::MAX, 0.0); 3];
        if r >= 2 {
            out[0] = (r - 2, 1.0 / h[r - 1]);
        }
        if (1..=m).contains(&r) {
            out[1] = (r - 1, -1.0 / h[r - 1] - 1.0 / h[r]);
        }
        if r < m {
            out[2] = (r, 1.0 / h[r]);
        }
        out
    };
    // A = R + λ QᵀQ in band storage: band[j][d] = A[j][j + d], d = 0, 1, 2.
    let mut band = vec![[0.0; 3]; m];
    for j in 0..m {
        band[j][0] = (h[j] + h[j + 1]) / 3.0;
        if j + 1 < m {
            band[j][1] = h[j + 1] / 6.0;
        }
    }
    let mut rhs = vec![Vector2::zeros(); m];
    for (r, value) in values.iter().enumerate() {
        let row = q_row(r);
        for &(a, qa) in row.iter().filter(|e| e.0 != usize::MAX) {
            rhs[a] += value * qa;
            for &(b, qb) in row.iter().filter(|e| e.0 != usize::MAX && e.0 >= a) {
                band[a][b - a] += lambda * qa * qb;
            }
        }
    }
    let gamma = band_cholesky_solve(&band, rhs);
    let mut second = vec![Vector2::zeros(); n];
    second[1..=m].copy_from_slice(&gamma);
    let knots = (0..n)
        .map(|r| {
            let qg: Vector2<f64> = q_row(r)
                .iter()
                .filter(|e| e.0 != usize::MAX)
                .map(|&(c, q)| gamma[c] * q)
                .sum();
            values[r] - qg * lambda
        })
        .collect();
    (knots, second)
}

/// Solves A x = b for symmetric positive definite A of half-bandwidth 2 (`band[j][d]` =
/// A[j][j + d]) by Cholesky factorization L Lᵀ.
fn band_cholesky_solve(band: &[[f64; 3]], mut b: Vec<Vector2<f64>>) -> Vec<Vector2<f64>> {
    let m = band.len();
    let a = |i: usize, j: usize| -> f64 {
        let (lo, hi) = (i.min(j), i.max(j));
        if hi - lo > 2 { 0.0 } else { band[lo][hi - lo] }
    };
    // l[i][k] = L[i][i − 2 + k], k = 0, 1, 2.
    let mut l = vec![[0.0; 3]; m];
    let at = |l: &[[f64; 3]], i: usize, j: usize| -> f64 {
        if j + 2 < i || j > i {
            0.0
        } else {
            l[i][j + 2 - i]
        }
    };
    for i in 0..m {
        for j in i.saturating_sub(2)..=i {
            let mut sum = a(i, j);
            for k in i.saturating_sub(2)..j {
                sum -= at(&l, i, k) * at(&l, j, k);
            }
            l[i][j + 2 - i] = if i == j {
                sum.max(f64::MIN_POSITIVE).sqrt()
            } else {
                sum / at(&l, j, j)
            };
        }
    }
    for i in 0..m {
        for k in i.saturating_sub(2)..i {
            b[i] = b[i] - b[k] * at(&l, i, k);
        }
        b[i] /= at(&l, i, i);
    }
    for i in (0..m).rev() {
        for k in i + 1..(i + 3).min(m) {
            b[i] = b[i] - b[k] * at(&l, k, i);
        }
        b[i] /= at(&l, i, i);
    }
    b
}

#[cfg(test)]
mod tests {
    use rand::SeedableRng as _;
    use rand_distr::Distribution as _;

    use super::*;
    use crate::reference::profile::{PhaseProfile, SpeedProfile, Stop};
    use crate::reference::{PiecewisePolynomial, Reference, TableSample};

    /// The circle of the paper (2 m, 2.7 m/s): up over 3 s from 1 s, down over 3 s from 12 s.
    fn circle() -> Reference {
        Reference::Circle {
            centre_m: Vector2::zeros(),
            radius_m: 2.0,
            phase_rad: 0.0,
            phase: PhaseProfile {
                omega_rad_s: 1.35,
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

    /// RMS over the cruise (4.5–11.5 s, every 10 ms) of the error of r, ṙ, r̈.
    fn cruise_rms(fit: &PiecewisePolynomial, exact: &Reference) -> [f64; 3] {
        let mut sums = [0.0; 3];
        let times: Vec<f64> = (0..700).map(|k| 4.5 + k as f64 * 0.01 + 0.003).collect();
        for &t in &times {
            let (a, b) = (fit.sample(t), exact.sample(t));
            sums[0] += (a.position_m - b.position_m).norm_squared() / 2.0;
            sums[1] += (a.velocity_m_s - b.velocity_m_s).norm_squared() / 2.0;
            sums[2] += (a.acceleration_m_s2 - b.acceleration_m_s2).norm_squared() / 2.0;
        }
        sums.map(|s| (s / times.len() as f64).sqrt())
    }

    /// 1 mm of noise on a 50 Hz table of the circle: the interpolating spline's r̈ noise is
    /// 6σ/h² = 15 m/s²; the smoothing spline's r, ṙ, r̈ errors are the stated noise and
    /// attenuation of its bandwidth (within a factor 1.3; measured: within 7 %), r̈ to
    /// 0.016 m/s² RMS per axis (b = 0.09 s).
    #[test]
    fn a_noisy_table_is_smoothed_with_the_stated_noise_and_bias() {
        let exact = circle();
        let (h, sigma) = (0.02, 1e-3);
        let mut rng = rand_pcg::Pcg64::seed_from_u64(11);
        let noise = rand_distr::Normal::new(0.0, sigma).unwrap();
        let samples: Vec<TableSample> = (0..=800)
            .map(|k| {
                let t_s = k as f64 * h;
                let n = Vector2::new(noise.sample(&mut rng), noise.sample(&mut rng));
                TableSample {
                    t_s,
                    position_m: exact.sample(t_s).position_m + n,
                    velocity_m_s: None,
                    acceleration_m_s2: None,
                }
            })
            .collect();
        let (smooth, fit) = PiecewisePolynomial::from_noisy_table(&samples, sigma).unwrap();
        let interpolated = PiecewisePolynomial::from_table(&samples).unwrap();
        let b = fit.bandwidth_s;
        let attenuation = (b * 1.35_f64).powi(4) / (1.0 + (b * 1.35_f64).powi(4));
        // |r|, |ṙ|, |r̈| at cruise: R, Rω, Rω² (per axis RMS: /√2).
        let motion = [2.0, 2.7, 2.7 * 1.35].map(|m| m / 2.0_f64.sqrt());
        let stated: Vec<f64> = [
            NoiseGains::POSITION * h / b,
            NoiseGains::VELOCITY * h / b.powi(3),
            NoiseGains::ACCELERATION * h / b.powi(5),
        ]
        .iter()
        .zip(motion)
        .map(|(gain, m)| ((sigma * sigma * gain) + (attenuation * m).powi(2)).sqrt())
        .collect();
        let got = cruise_rms(&smooth, &exact);
        for k in 0..3 {
            assert!(
                got[k] < 1.3 * stated[k] && got[k] > stated[k] / 1.3,
                "derivative {k}: {} vs stated {} (b = {b} s, {fit:?})",
                got[k],
                stated[k]
            );
        }
        assert!(got[2] < 0.05, "r̈ error {} m/s²", got[2]);
        let raw = cruise_rms(&interpolated, &exact)[2];
        assert!(
            raw > 100.0 * got[2],
            "interpolated {raw}, smoothed {}",
            got[2]
        );
        assert!((fit.residual_rms_m / sigma - 1.0).abs() < 0.05, "{fit:?}");
        // r̈ stays continuous.
        let dt = 1e-7;
        for t in [3.0, 7.33, 12.5] {
            let jump =
                smooth.sample(t + dt).acceleration_m_s2 - smooth.sample(t - dt).acceleration_m_s2;
            assert!(jump.norm() < 1e-4, "r̈ jumps at {t}");
        }
    }

    #[test]
    fn a_clean_straight_line_is_kept() {
        let samples: Vec<TableSample> = (0..50)
            .map(|k| TableSample {
                t_s: k as f64 * 0.1,
                position_m: Vector2::new(0.3 * k as f64, -0.1 * k as f64),
                velocity_m_s: None,
                acceleration_m_s2: None,
            })
            .collect();
        let (line, fit) = PiecewisePolynomial::from_noisy_table(&samples, 1e-3).unwrap();
        assert!(fit.residual_rms_m < 1e-9, "{fit:?}");
        let s = line.sample(2.05);
        assert!((s.velocity_m_s - Vector2::new(3.0, -1.0)).norm() < 1e-9);
        assert!(s.acceleration_m_s2.norm() < 1e-9);
    }
}
