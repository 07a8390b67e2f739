//! The report's running statistics: a fine histogram of |residual| (0.01° bins) for the
//! percentiles, running sums for everything else, so memory is bounded whatever the flight
//! length.

use super::SetpointAgreement;
use super::judging;

/// Histogram bin width of |residual|, degrees.
const BIN_DEG: f64 = 0.01;
/// Residuals at or above this land in the last bin, degrees.
const MAX_DEG: f64 = 90.0;

/// Running statistics of one |residual| series.
#[derive(Debug, Clone)]
pub(super) struct ResidualStats {
    count: u64,
    sum_sq: f64,
    pub(super) max_abs_deg: f64,
    bins: Vec<u32>,
}

impl Default for ResidualStats {
    fn default() -> Self {
        Self {
            count: 0,
            sum_sq: 0.0,
            max_abs_deg: 0.0,
            bins: vec![0; (MAX_DEG / BIN_DEG) as usize + 1],
        }
    }
}

impl ResidualStats {
    /// Adds one residual, rad.
    pub(super) fn add(&mut self, residual_rad: f64) {
        let deg = residual_rad.to_degrees().abs();
        self.count += 1;
        self.sum_sq += deg * deg;
        self.max_abs_deg = self.max_abs_deg.max(deg);
        let bin = ((deg / BIN_DEG) as usize).min(self.bins.len() - 1);
        self.bins[bin] += 1;
    }

    /// RMS of the residuals, degrees.
    pub(super) fn rms_deg(&self) -> f64 {
        if self.count == 0 {
            0.0
        } else {
            (self.sum_sq / self.count as f64).sqrt()
        }
    }

    /// The `q` quantile of |residual| (upper edge of its bin), degrees.
    pub(super) fn quantile_deg(&self, q: f64) -> f64 {
        let target = (q * self.count as f64).ceil() as u64;
        let mut seen = 0u64;
        for (i, &c) in self.bins.iter().enumerate() {
            seen += u64::from(c);
            if seen >= target.max(1) {
                return ((i + 1) as f64 * BIN_DEG).min(self.max_abs_deg);
            }
        }
        self.max_abs_deg
    }
}

/// Per-drone running totals.
#[derive(Debug, Clone, Default)]
pub(super) struct DroneTotals {
    pub(super) roll: ResidualStats,
    pub(super) pitch: ResidualStats,
    pub(super) formation_sum_sq: f64,
    pub(super) formation_max_m: f64,
    pub(super) frames: u64,
    pub(super) measured: u64,
    pub(super) setpoint: SetpointTotals,
    pub(super) judging: judging::JudgingTotals,
}

/// Running sums of onboard set-point − twin desired.
#[derive(Debug, Clone, Default)]
pub(super) struct SetpointTotals {
    pub(super) samples: u64,
    pub(super) unpaired: u64,
    pub(super) sum_sq_deg2: [f64; 2],
    pub(super) max_abs_deg: f64,
}

impl SetpointTotals {
    /// The agreement of the set-points summed so far (`None`: no set-point sample).
    pub(super) fn agreement(&self) -> Option<SetpointAgreement> {
        if self.samples == 0 && self.unpaired == 0 {
            return None;
        }
        let rms = |sum: f64| {
            if self.samples == 0 {
                0.0
            } else {
                (sum / self.samples as f64).sqrt()
            }
        };
        Some(SetpointAgreement {
            samples: self.samples,
            unpaired: self.unpaired,
            roll_rms_deg: rms(self.sum_sq_deg2[0]),
            pitch_rms_deg: rms(self.sum_sq_deg2[1]),
            max_deg: self.max_abs_deg,
        })
    }
}
