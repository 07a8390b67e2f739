//! `reference.start = "auto"`: when did the reference start? The time shift τ that minimizes
//! the leaders' reference error (the b_i term of eq. 5): J(τ) = Σ_k |x_k − d_i0 − r(t_k − τ)|²
//! over the measured leader positions x_k from the motion's onset on.
//!
//! τ is first placed by the onsets of motion (the reference's and the leader's first
//! departure by more than [`ONSET_M`] from rest), then searched on a 10 ms grid ±2 s around
//! that, then refined by golden-section search to 10 µs. Its uncertainty is a jackknife over
//! five consecutive blocks of the samples (the residuals are the drones' tracking error,
//! correlated in time, so the white-noise formula would understate it).

use nalgebra::Vector2;

use crate::error::ModelError;
use crate::reference::Reference;

/// Departure from rest that marks the onset of motion, m.
pub const ONSET_M: f64 = 0.05;
/// How long after its time 0 the reference is searched for its onset, s.
const REFERENCE_SEARCH_S: f64 = 600.0;
/// Half-width of the coarse search around the onsets' shift, s.
const COARSE_HALF_WIDTH_S: f64 = 2.0;
const COARSE_STEP_S: f64 = 0.01;
const JACKKNIFE_BLOCKS: usize = 5;

/// The measured positions of one leader.
#[derive(Debug, Clone, PartialEq)]
pub struct LeaderTrack {
    /// The leader's name (for messages).
    pub name: String,
    /// Its offset d_i0 from the reference, m.
    pub offset_m: Vector2<f64>,
    /// (flight time s, measured x–y position m), in time order.
    pub samples: Vec<(f64, Vector2<f64>)>,
}

/// The estimated start of the reference.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TimeShift {
    /// Flight time of the reference's time 0, s.
    pub offset_s: f64,
    /// Its standard uncertainty (jackknife), s.
    pub sigma_s: f64,
    /// RMS of the leaders' reference error at the estimate, m.
    pub rms_error_m: f64,
    /// Samples used.
    pub samples: usize,
    /// The measured onset of motion of the first leader, s.
    pub onset_s: f64,
}

/// Estimates the start of `reference` from the leaders' tracks; `window_s` limits the fit to
/// that long after the leader's onset (`None`: every later sample).
pub fn estimate_start(
    reference: &Reference,
    tracks: &[LeaderTrack],
    window_s: Option<f64>,
) -> Result<TimeShift, ModelError> {
    let invalid = |reason: String| ModelError::Invalid {
        key: "reference.start".into(),
        reason: format!("\"auto\": {reason}"),
    };
    let reference_onset = reference_onset(reference).ok_or_else(|| {
        invalid(format!(
            "the reference does not move by {ONSET_M} m in its first {REFERENCE_SEARCH_S} s"
        ))
    })?;
    let first = tracks
        .first()
        .ok_or_else(|| invalid("no leader to align".into()))?;
    let onset_s = measured_onset(&first.samples).ok_or_else(|| {
        invalid(format!(
            "the leader {} does not move by {ONSET_M} m in the recording",
            first.name
        ))
    })?;
    let until = window_s.map_or(f64::INFINITY, |w| onset_s + w);
    let points: Vec<Point> = tracks
        .iter()
        .flat_map(|track| {
            track
                .samples
                .iter()
                .filter(|(t, _)| *t >= onset_s - 0.5 && *t <= until)
                .map(|&(t, p)| Point {
                    t_s: t,
                    target_m: p - track.offset_m,
                })
        })
        .collect();
    let guess = onset_s - reference_onset;
    let best = search(reference, &points, guess);
    let n = points.len();
    let block = n.div_ceil(JACKKNIFE_BLOCKS).max(1);
    let leave_out: Vec<f64> = (0..JACKKNIFE_BLOCKS)
        .filter(|k| k * block < n)
        .map(|k| {
            let kept: Vec<Point> = points
                .iter()
                .enumerate()
                .filter(|(i, _)| i / block != k)
                .map(|(_, p)| *p)
                .collect();
            search(reference, &kept, best)
        })
        .collect();
    let k = leave_out.len() as f64;
    let mean = leave_out.iter().sum::<f64>() / k;
    let variance = (k - 1.0) / k * leave_out.iter().map(|x| (x - mean).powi(2)).sum::<f64>();
    Ok(TimeShift {
        offset_s: best,
        sigma_s: variance.sqrt(),
        rms_error_m: (cost(reference, &points, best, 1) / n.max(1) as f64).sqrt(),
        samples: n,
        onset_s,
    })
}

#[derive(Debug, Clone, Copy)]
struct Point {
    t_s: f64,
    /// x_k − d_i0: where r(t_k − τ) should be.
    target_m: Vector2<f64>,
}

/// Σ |target − r(t − τ)|² over every `stride`-th point.
fn cost(reference: &Reference, points: &[Point], tau: f64, stride: usize) -> f64 {
    points
        .iter()
        .step_by(stride)
        .map(|p| (p.target_m - reference.sample(p.t_s - tau).position_m).norm_squared())
        .sum()
}

/// The τ minimizing the cost near `guess`: a coarse grid, then golden-section search.
fn search(reference: &Reference, points: &[Point], guess: f64) -> f64 {
    let steps = (2.0 * COARSE_HALF_WIDTH_S / COARSE_STEP_S).round() as i64;
    let coarse = (0..=steps)
        .map(|k| guess - COARSE_HALF_WIDTH_S + k as f64 * COARSE_STEP_S)
        .map(|tau| (tau, cost(reference, points, tau, 4)))
        .fold(
            (guess, f64::INFINITY),
            |best, c| if c.1 < best.1 { c } else { best },
        )
        .0;
    let (mut a, mut b) = (coarse - COARSE_STEP_S, coarse + COARSE_STEP_S);
    let ratio = (5.0_f64.sqrt() - 1.0) / 2.0;
    let (mut c, mut d) = (b - ratio * (b - a), a + ratio * (b - a));
    let (mut fc, mut fd) = (cost(reference, points, c, 1), cost(reference, points, d, 1));
    while b - a > 1e-5 {
        if fc < fd {
            (b, d, fd) = (d, c, fc);
            c = b - ratio * (b - a);
            fc = cost(reference, points, c, 1);
        } else {
            (a, c, fc) = (c, d, fd);
            d = a + ratio * (b - a);
            fd = cost(reference, points, d, 1);
        }
    }
    0.5 * (a + b)
}

/// The first reference time (1 ms grid) at which r has left r(0) by [`ONSET_M`].
fn reference_onset(reference: &Reference) -> Option<f64> {
    let rest = reference.sample(0.0).position_m;
    (0..(REFERENCE_SEARCH_S * 1000.0) as usize)
        .map(|k| k as f64 * 1e-3)
        .find(|&t| (reference.sample(t).position_m - rest).norm() > ONSET_M)
}

/// The first sample at which the track has left its starting point (the mean of its first
/// ten samples) by [`ONSET_M`].
fn measured_onset(samples: &[(f64, Vector2<f64>)]) -> Option<f64> {
    let head = &samples[..samples.len().min(10)];
    if head.is_empty() {
        return None;
    }
    let rest = head.iter().map(|(_, p)| p).sum::<Vector2<f64>>() / head.len() as f64;
    samples
        .iter()
        .find(|(_, p)| (p - rest).norm() > ONSET_M)
        .map(|(t, _)| *t)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::reference::{PhaseProfile, SpeedProfile};

    #[test]
    fn a_lagging_noisy_track_is_aligned_and_the_uncertainty_covers_it() {
        let reference = Reference::Circle {
            centre_m: Vector2::zeros(),
            radius_m: 2.0,
            phase_rad: 0.0,
            phase: PhaseProfile {
                omega_rad_s: 1.35,
                ramp_s: 3.0,
                start_s: 0.5,
                profile: SpeedProfile::Quintic,
                stop: None,
            },
        };
        let offset = Vector2::new(0.5, 0.0);
        // Shifted by 7.3 s, with a wobble of 5 mm and a deterministic "noise".
        let samples = (0..(15.0 * 240.0) as usize)
            .map(|k| {
                let t = k as f64 / 240.0;
                let wobble = Vector2::new((7.0 * t).sin(), (3.0 * t).cos()) * 0.005;
                let noise = Vector2::new(((k * 7919) % 13) as f64 - 6.0, 0.0) * 1e-4;
                (
                    t,
                    reference.sample(t - 7.3).position_m + offset + wobble + noise,
                )
            })
            .collect();
        let track = LeaderTrack {
            name: "uav1".into(),
            offset_m: offset,
            samples,
        };
        let shift = estimate_start(&reference, std::slice::from_ref(&track), None).unwrap();
        assert!((shift.offset_s - 7.3).abs() < 1.0 / 240.0, "{shift:?}");
        assert!(
            shift.sigma_s < 0.01 && shift.rms_error_m < 0.01,
            "{shift:?}"
        );
        // A leader that never moves is an error naming it.
        let still = LeaderTrack {
            samples: vec![(0.0, Vector2::zeros()); 20],
            ..track
        };
        let err = estimate_start(&reference, &[still], None).unwrap_err();
        assert!(err.to_string().contains("uav1"), "{err}");
    }
}
