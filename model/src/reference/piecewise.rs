//! Piecewise-polynomial references: Crazyswarm / uav_trajectories polynomials as uploaded, and
//! sampled tables turned into splines with continuous r̈.
//!
//! A table of positions alone becomes the natural cubic spline through the samples (r̈ = 0 at
//! both ends; r̈ continuous and piecewise linear). Interpolation error on a smooth path sampled every h: at most
//! (3/8)·h²·max|r⁽⁴⁾| in r̈ away from the ends (and (5/384)·h⁴·max|r⁽⁴⁾| in r). Noise of
//! σ on the samples reaches r̈ at the knots as [`NOISE_GAIN_ACCELERATION`]·σ/h² (uniform h): a
//! noisy table wants a coarser sampling or its ṙ, r̈ columns. A table with
//! velocities and accelerations becomes a quintic Hermite spline through r, ṙ, r̈ at every
//! sample (exact there, C² everywhere); with velocities only, the accelerations at the samples
//! are those of the interpolating cubic spline through the velocities.

use nalgebra::Vector2;

use crate::error::ModelError;
use crate::formation::ReferenceSample;

/// Most coefficients of a piece (degree 7, the Crazyswarm format).
pub const MAX_COEFFICIENTS: usize = 8;

/// Standard deviation of r̈ at the knots of the interpolating cubic spline through samples
/// with white noise of σ = 1 m, spacing h = 1 s: r̈ noise = this × σ/h²
/// (r̈ at the knots is (6/h²)·(1, 4, 1)⁻¹ applied to the second differences, whose power gain
/// 36·(1/2π)∫(2 − 2 cos ω)²/(4 + 2 cos ω)² dω is 36; tested).
pub const NOISE_GAIN_ACCELERATION: f64 = 6.0;

/// One sample of a trajectory table: time, position and optionally velocity, acceleration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TableSample {
    /// Time, s.
    pub t_s: f64,
    /// r, m.
    pub position_m: Vector2<f64>,
    /// ṙ, m/s, when the table gives it.
    pub velocity_m_s: Option<Vector2<f64>>,
    /// r̈, m/s², when the table gives it.
    pub acceleration_m_s2: Option<Vector2<f64>>,
}

/// One piece of a piecewise polynomial: x(τ) = Σ cx[k] τᵏ, y likewise, τ ∈ [0, duration].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PolynomialPiece {
    /// Duration, s (> 0).
    pub duration_s: f64,
    /// Coefficients of x in ascending powers of the local time, m/sᵏ.
    pub x: [f64; MAX_COEFFICIENTS],
    /// Coefficients of y.
    pub y: [f64; MAX_COEFFICIENTS],
}

/// A planar piecewise polynomial r(t) from `breaks_s[0]`; held at rest outside its span.
#[derive(Debug, Clone, PartialEq)]
pub struct PiecewisePolynomial {
    /// Start of each piece, then the end of the last, s (strictly increasing).
    breaks_s: Vec<f64>,
    pieces: Vec<PolynomialPiece>,
}

impl PiecewisePolynomial {
    /// Pieces one after the other from `start_s` (the Crazyswarm format: durations, no times).
    pub fn from_pieces(start_s: f64, pieces: Vec<PolynomialPiece>) -> Result<Self, ModelError> {
        if pieces.is_empty() {
            return Err(ModelError::TrajectoryTooShort {
                what: "pieces".into(),
                needed: 1,
                found: 0,
            });
        }
        let mut breaks_s = vec![start_s];
        for (index, p) in pieces.iter().enumerate() {
            let bad = |reason: String| ModelError::TrajectoryEntry {
                what: "piece".into(),
                index,
                reason,
            };
            if !(p.duration_s.is_finite() && p.duration_s > 0.0) {
                return Err(bad(format!("duration {} s: must be > 0", p.duration_s)));
            }
            if p.x.iter().chain(&p.y).any(|c| !c.is_finite()) {
                return Err(bad("a coefficient is not a finite number".into()));
            }
            breaks_s.push(breaks_s[index] + p.duration_s);
        }
        Ok(Self { breaks_s, pieces })
    }

    /// A spline through a table (see the module's documentation).
    pub fn from_table(samples: &[TableSample]) -> Result<Self, ModelError> {
        check_samples(samples)?;
        let with_velocity = samples.iter().all(|s| s.velocity_m_s.is_some());
        let with_acceleration = samples.iter().all(|s| s.acceleration_m_s2.is_some());
        let pieces = if !with_velocity {
            let t: Vec<f64> = samples.iter().map(|s| s.t_s).collect();
            let p: Vec<Vector2<f64>> = samples.iter().map(|s| s.position_m).collect();
            cubic_spline_pieces(&t, &p)
        } else {
            let v: Vec<Vector2<f64>> = samples.iter().filter_map(|s| s.velocity_m_s).collect();
            let a: Vec<Vector2<f64>> = if with_acceleration {
                samples.iter().filter_map(|s| s.acceleration_m_s2).collect()
            } else {
                let t: Vec<f64> = samples.iter().map(|s| s.t_s).collect();
                knot_derivatives(&t, &cubic_spline_pieces(&t, &v))
            };
            samples
                .windows(2)
                .enumerate()
                .map(|(k, w)| quintic_hermite(w[0], w[1], (v[k], a[k]), (v[k + 1], a[k + 1])))
                .collect()
        };
        Self::from_pieces(samples[0].t_s, pieces)
    }

    /// Start of the first piece, s.
    pub fn start_s(&self) -> f64 {
        self.breaks_s[0]
    }

    /// End of the last piece, s.
    pub fn end_s(&self) -> f64 {
        self.breaks_s[self.breaks_s.len() - 1]
    }

    /// Number of pieces.
    pub fn len(&self) -> usize {
        self.pieces.len()
    }

    /// Whether there is no piece (never, once built).
    pub fn is_empty(&self) -> bool {
        self.pieces.is_empty()
    }

    /// r, ṙ, r̈ at `t_s`; before the start and after the end, the end point at rest.
    pub fn sample(&self, t_s: f64) -> ReferenceSample {
        let last = self.pieces.len() - 1;
        if t_s <= self.start_s() {
            return at_rest(self.evaluate(0, 0.0).position_m);
        }
        if t_s >= self.end_s() {
            return at_rest(self.evaluate(last, self.pieces[last].duration_s).position_m);
        }
        // breaks[i] ≤ t < breaks[i + 1].
        let i = (self.breaks_s.partition_point(|&b| b <= t_s) - 1).min(last);
        self.evaluate(i, t_s - self.breaks_s[i])
    }

    fn evaluate(&self, index: usize, tau: f64) -> ReferenceSample {
        let p = &self.pieces[index];
        let (x, vx, ax) = horner(&p.x, tau);
        let (y, vy, ay) = horner(&p.y, tau);
        ReferenceSample {
            position_m: Vector2::new(x, y),
            velocity_m_s: Vector2::new(vx, vy),
            acceleration_m_s2: Vector2::new(ax, ay),
        }
    }
}

fn at_rest(position_m: Vector2<f64>) -> ReferenceSample {
    ReferenceSample {
        position_m,
        ..Default::default()
    }
}

/// p(τ), p′(τ), p″(τ) of Σ c[k] τᵏ.
fn horner(c: &[f64; MAX_COEFFICIENTS], tau: f64) -> (f64, f64, f64) {
    let (mut p, mut dp, mut ddp) = (0.0, 0.0, 0.0);
    for &ck in c.iter().rev() {
        ddp = ddp * tau + 2.0 * dp;
        dp = dp * tau + p;
        p = p * tau + ck;
    }
    (p, dp, ddp)
}

fn check_samples(samples: &[TableSample]) -> Result<(), ModelError> {
    if samples.len() < 2 {
        return Err(ModelError::TrajectoryTooShort {
            what: "samples".into(),
            needed: 2,
            found: samples.len(),
        });
    }
    for (index, s) in samples.iter().enumerate() {
        let bad = |reason: String| ModelError::TrajectoryEntry {
            what: "sample".into(),
            index,
            reason,
        };
        let values = [Some(s.position_m), s.velocity_m_s, s.acceleration_m_s2];
        if !s.t_s.is_finite()
            || values
                .iter()
                .flatten()
                .flat_map(|v| v.iter())
                .any(|v| !v.is_finite())
        {
            return Err(bad("a value is not a finite number".into()));
        }
        if index > 0 && s.t_s <= samples[index - 1].t_s {
            return Err(bad(format!(
                "time {} s is not after the previous sample's {} s",
                s.t_s,
                samples[index - 1].t_s
            )));
        }
        let first = &samples[0];
        if s.velocity_m_s.is_some() != first.velocity_m_s.is_some()
            || s.acceleration_m_s2.is_some() != first.acceleration_m_s2.is_some()
        {
            return Err(bad("gives other columns than the first sample".into()));
        }
    }
    Ok(())
}

/// The natural cubic spline through `values` at `t` (r̈ = 0 at both ends), as pieces in
/// ascending local powers: the knots' second derivatives M from the tridiagonal system
/// h₋M₋ + 2(h₋ + h)M + hM₊ = 6(Δ/h − Δ₋/h₋), solved by the Thomas algorithm.
fn cubic_spline_pieces(t: &[f64], values: &[Vector2<f64>]) -> Vec<PolynomialPiece> {
    let n = t.len();
    let h: Vec<f64> = t.windows(2).map(|w| w[1] - w[0]).collect();
    let slope: Vec<Vector2<f64>> = (0..n - 1)
        .map(|i| (values[i + 1] - values[i]) / h[i])
        .collect();
    let mut m = vec![Vector2::zeros(); n];
    if n > 2 {
        // Forward sweep over the interior knots 1..n−1, then back substitution.
        let mut diag = vec![0.0; n];
        let mut rhs = vec![Vector2::zeros(); n];
        for i in 1..n - 1 {
            diag[i] = 2.0 * (h[i - 1] + h[i]);
            rhs[i] = (slope[i] - slope[i - 1]) * 6.0;
            if i > 1 {
                let w = h[i - 1] / diag[i - 1];
                diag[i] -= w * h[i - 1];
                rhs[i] = rhs[i] - rhs[i - 1] * w;
            }
        }
        for i in (1..n - 1).rev() {
            m[i] = (rhs[i] - m[i + 1] * h[i]) / diag[i];
        }
    }
    (0..n - 1)
        .map(|i| {
            let b = slope[i] - (m[i] * 2.0 + m[i + 1]) * (h[i] / 6.0);
            let c3 = (m[i + 1] - m[i]) / (6.0 * h[i]);
            let mut piece = PolynomialPiece {
                duration_s: h[i],
                x: [0.0; MAX_COEFFICIENTS],
                y: [0.0; MAX_COEFFICIENTS],
            };
            for (k, c) in [values[i], b, m[i] / 2.0, c3].into_iter().enumerate() {
                piece.x[k] = c.x;
                piece.y[k] = c.y;
            }
            piece
        })
        .collect()
}

/// The first derivative of a spline at each knot (the last piece's end for the last).
fn knot_derivatives(t: &[f64], pieces: &[PolynomialPiece]) -> Vec<Vector2<f64>> {
    let derivative =
        |p: &PolynomialPiece, tau: f64| Vector2::new(horner(&p.x, tau).1, horner(&p.y, tau).1);
    let mut out: Vec<Vector2<f64>> = pieces.iter().map(|p| derivative(p, 0.0)).collect();
    if let Some(last) = pieces.last() {
        out.push(derivative(last, t[t.len() - 1] - t[t.len() - 2]));
    }
    out
}

type Derivatives = (Vector2<f64>, Vector2<f64>);

/// The quintic through r, ṙ, r̈ at both ends of [0, h].
fn quintic_hermite(
    a: TableSample,
    b: TableSample,
    (v0, a0): Derivatives,
    (v1, a1): Derivatives,
) -> PolynomialPiece {
    let h = b.t_s - a.t_s;
    let axis = |p0: f64, p1: f64, v0: f64, v1: f64, a0: f64, a1: f64| {
        let dp = p1 - p0;
        let mut c = [0.0; MAX_COEFFICIENTS];
        c[0] = p0;
        c[1] = v0;
        c[2] = a0 / 2.0;
        c[3] =
            (20.0 * dp - (8.0 * v1 + 12.0 * v0) * h - (3.0 * a0 - a1) * h * h) / (2.0 * h.powi(3));
        c[4] = (-30.0 * dp + (14.0 * v1 + 16.0 * v0) * h + (3.0 * a0 - 2.0 * a1) * h * h)
            / (2.0 * h.powi(4));
        c[5] = (12.0 * dp - 6.0 * (v1 + v0) * h - (a0 - a1) * h * h) / (2.0 * h.powi(5));
        c
    };
    let (p0, p1) = (a.position_m, b.position_m);
    PolynomialPiece {
        duration_s: h,
        x: axis(p0.x, p1.x, v0.x, v1.x, a0.x, a1.x),
        y: axis(p0.y, p1.y, v0.y, v1.y, a0.y, a1.y),
    }
}

#[cfg(test)]
mod tests;
