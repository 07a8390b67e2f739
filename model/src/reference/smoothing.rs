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
