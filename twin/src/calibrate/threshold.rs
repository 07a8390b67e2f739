//! The deviation threshold a calibrated twin can afford.
//!
//! With the config's defaults a healthy drone's pitch/roll residual is ~1°, so the threshold
//! must sit well above that; once calibrated it is ~0.05–0.2°, and a threshold [`HEADROOM`]
//! times the largest healthy 99th percentile (~7.7σ of a normal residual) still leaves a wide
//! margin (the detector also asks for persistence) while a fault crosses it much sooner: a
//! degraded attitude loop shows only as the drone manoeuvres, its residual growing at a few
//! degrees per second, so every tenth of a degree is ~0.04 s of detection. It is never raised,
//! and never set under [`FLOOR_DEG`] (several times a real rig's orientation noise).

use super::outcome::AxisStats;

/// The threshold as a multiple of the largest healthy 99th percentile after the fit (~7.7σ
/// of a normal residual).
pub const HEADROOM: f64 = 3.0;
/// The lowest threshold written, degrees.
pub const FLOOR_DEG: f64 = 0.4;

/// The threshold a calibration advises.
#[derive(Debug, Clone, PartialEq)]
pub struct ThresholdAdvice {
    /// The config's threshold, rad.
    pub prior_rad: f64,
    /// The advised one, rad (the prior when it cannot be lowered, or was kept on request).
    pub value_rad: f64,
    /// How it was chosen, in words.
    pub basis: String,
}

impl ThresholdAdvice {
    /// Whether the advice changes the config.
    pub fn lowered(&self) -> bool {
        self.value_rad < self.prior_rad
    }
}

/// The advice from the residuals after the fit of the drones not `excluded`; `keep` leaves
/// the config's threshold as it is.
pub fn advise(
    after: &[[AxisStats; 2]],
    excluded: &[Option<String>],
    prior_rad: f64,
    keep: bool,
) -> ThresholdAdvice {
    let worst_p99 = after
        .iter()
        .zip(excluded)
        .filter(|(_, e)| e.is_none())
        .flat_map(|(axes, _)| axes.iter().map(|s| s.p99_rad))
        .filter(|p| p.is_finite())
        .fold(f64::NAN, f64::max);
    let keep_prior = |basis: String| ThresholdAdvice {
        prior_rad,
        value_rad: prior_rad,
        basis,
    };
    if keep {
        return keep_prior("kept as configured (--keep-threshold)".into());
    }
    if !worst_p99.is_finite() {
        return keep_prior("kept as configured (no healthy residual to base it on)".into());
    }
    let advised = (HEADROOM * worst_p99).max(FLOOR_DEG.to_radians());
    if advised >= prior_rad {
        return keep_prior(format!(
            "kept as configured ({HEADROOM}× the largest healthy p99, {:.2}°, is not lower)",
            worst_p99.to_degrees()
        ));
    }
    // Written with two decimals of a degree.
    let value_deg = (advised.to_degrees() * 100.0).ceil() / 100.0;
    ThresholdAdvice {
        prior_rad,
        value_rad: value_deg.to_radians(),
        basis: format!(
            "{HEADROOM}× the largest healthy p99 after the fit ({:.3}°), at least {FLOOR_DEG}°",
            worst_p99.to_degrees()
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stats(p99_deg: f64) -> [AxisStats; 2] {
        let s = AxisStats {
            rms_rad: 0.0,
            p99_rad: p99_deg.to_radians(),
            median_abs_rad: 0.0,
        };
        [s, s]
    }

    #[test]
    fn the_threshold_follows_the_healthy_drones_and_is_never_raised() {
        let prior = 1.5_f64.to_radians();
        // 3 × 0.205° = 0.615°, written as 0.62°.
        let after = [stats(0.205), stats(0.18), stats(2.0)];
        let excluded = [None, None, Some("faulty".to_owned())];
        let advice = advise(&after, &excluded, prior, false);
        assert!(advice.lowered());
        assert!(
            (advice.value_rad.to_degrees() - 0.62).abs() < 1e-9,
            "{advice:?}"
        );
        // Floor, and never above the config's.
        let tiny = advise(&[stats(0.01)], &[None], prior, false);
        assert!((tiny.value_rad.to_degrees() - FLOOR_DEG).abs() < 1e-9);
        let noisy = advise(&[stats(0.5)], &[None], prior, false);
        assert!(!noisy.lowered());
        assert!(!advise(&after, &excluded, prior, true).lowered());
    }
}
