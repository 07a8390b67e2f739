//! What the live monitor measures about itself: frame rate, inter-arrival jitter and the
//! latency from datagram receipt to the frame handed to the sinks (deviation decided, Rerun
//! log enqueued), as percentiles over the whole session and over the last status period.

use std::time::Duration;

use hdrhistogram::Histogram;
use serde::Serialize;

/// Latency and rate over a span of the session.
#[derive(Debug, Clone)]
pub struct Meter {
    latency_ns: Histogram<u64>,
    interval_ns: Histogram<u64>,
    system_latency_ns: Histogram<u64>,
    last_receipt_ns: Option<u64>,
    frames: u64,
}

/// Percentiles of a [`Meter`], for the status line and the report.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct MeterSummary {
    /// Frames measured.
    pub frames: u64,
    /// Median latency receipt → sinks, ms.
    pub latency_p50_ms: f64,
    /// 99th percentile of it, ms.
    pub latency_p99_ms: f64,
    /// Largest, ms.
    pub latency_max_ms: f64,
    /// Frame rate from the median inter-arrival time, Hz.
    pub rate_hz: f64,
    /// Inter-arrival jitter: p99 − p1 of the inter-arrival time, ms.
    pub jitter_ms: f64,
    /// Median of Motive's own latency (camera mid-exposure → transmit), ms; `None` when the
    /// server sends no such stamps.
    pub system_latency_p50_ms: Option<f64>,
    /// 99th percentile of it, ms.
    pub system_latency_p99_ms: Option<f64>,
}

impl Default for Meter {
    fn default() -> Self {
        Self::new()
    }
}

impl Meter {
    /// An empty meter (1 ns to 60 s, 3 significant digits).
    pub fn new() -> Self {
        #[allow(clippy::expect_used)] // constant bounds, valid
        let histogram =
            || Histogram::new_with_bounds(1, 60_000_000_000, 3).expect("valid histogram bounds");
        Self {
            latency_ns: histogram(),
            interval_ns: histogram(),
            system_latency_ns: histogram(),
            last_receipt_ns: None,
            frames: 0,
        }
    }

    /// Records a frame received at `receipt_ns` (monotonic) that took `latency` to reach the
    /// sinks; `system_latency_s` is the server's own latency for the frame, if it gave one.
    pub fn record(&mut self, receipt_ns: u64, latency: Duration, system_latency_s: Option<f64>) {
        if let Some(s) = system_latency_s.filter(|s| s.is_finite() && *s >= 0.0) {
            self.system_latency_ns
                .saturating_record(((s * 1e9) as u64).max(1));
        }
        let ns = u64::try_from(latency.as_nanos()).unwrap_or(u64::MAX);
        self.latency_ns.saturating_record(ns.max(1));
        if let Some(last) = self.last_receipt_ns.filter(|&last| receipt_ns > last) {
            self.interval_ns.saturating_record(receipt_ns - last);
        }
        self.last_receipt_ns = Some(receipt_ns);
        self.frames += 1;
    }

    /// Percentiles so far.
    pub fn summary(&self) -> MeterSummary {
        let ms = |ns: u64| ns as f64 * 1e-6;
        let median_interval = self.interval_ns.value_at_quantile(0.5);
        MeterSummary {
            frames: self.frames,
            latency_p50_ms: ms(self.latency_ns.value_at_quantile(0.5)),
            latency_p99_ms: ms(self.latency_ns.value_at_quantile(0.99)),
            latency_max_ms: ms(self.latency_ns.max()),
            rate_hz: if median_interval > 0 {
                1e9 / median_interval as f64
            } else {
                0.0
            },
            system_latency_p50_ms: (!self.system_latency_ns.is_empty())
                .then(|| ms(self.system_latency_ns.value_at_quantile(0.5))),
            system_latency_p99_ms: (!self.system_latency_ns.is_empty())
                .then(|| ms(self.system_latency_ns.value_at_quantile(0.99))),
            jitter_ms: ms(self
                .interval_ns
                .value_at_quantile(0.99)
                .saturating_sub(self.interval_ns.value_at_quantile(0.01))),
        }
    }

    /// Starts a new span (the status line's period), keeping the last receipt for the rate.
    pub fn reset(&mut self) {
        self.latency_ns.reset();
        self.interval_ns.reset();
        self.system_latency_ns.reset();
        self.frames = 0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_and_rate_of_a_regular_stream() {
        let mut m = Meter::new();
        // 1000 frames at 240 Hz, latency 100 µs except 1 % at 2 ms.
        let period_ns = 1_000_000_000 / 240;
        for k in 0..1000u64 {
            let latency = if k % 100 == 7 { 2_000_000 } else { 100_000 };
            m.record(k * period_ns, Duration::from_nanos(latency), Some(0.004));
        }
        let s = m.summary();
        assert_eq!(s.frames, 1000);
        assert!((s.latency_p50_ms - 0.1).abs() < 0.001, "{s:?}");
        assert!((s.latency_max_ms - 2.0).abs() < 0.01, "{s:?}");
        assert!((s.rate_hz - 240.0).abs() < 0.5, "{s:?}");
        assert!(s.jitter_ms < 0.01, "{s:?}");
        assert!(
            (s.system_latency_p50_ms.unwrap() - 4.0).abs() < 0.01,
            "{s:?}"
        );
        m.reset();
        assert_eq!(m.summary().frames, 0);
    }
}
