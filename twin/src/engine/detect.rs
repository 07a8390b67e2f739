//! Event detectors: a threshold with persistence and hysteresis for residuals, and the
//! bookkeeping of missing mocap samples.

/// A threshold detector with persistence and hysteresis on a signed signal.
///
/// An event starts when |x| has stayed at or over `threshold` for `persistence_s` (its start
/// is the first crossing); it ends at the first sample under `release_fraction · threshold`.
#[derive(Debug, Clone, PartialEq)]
pub struct ThresholdDetector {
    threshold: f64,
    release: f64,
    persistence_s: f64,
    state: State,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum State {
    Idle,
    Pending { since_s: f64, peak: f64 },
    Active { since_s: f64, peak: f64 },
}

/// A finished (or, at the end of the flight, cut) event of a [`ThresholdDetector`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Span {
    /// First crossing, s.
    pub start_s: f64,
    /// Release, s.
    pub end_s: f64,
    /// Signed value of largest magnitude.
    pub peak: f64,
}

impl ThresholdDetector {
    /// A detector for |x| ≥ `threshold` held for `persistence_s`, released under
    /// `release_fraction · threshold`.
    pub fn new(threshold: f64, release_fraction: f64, persistence_s: f64) -> Self {
        Self {
            threshold,
            release: threshold * release_fraction,
            persistence_s,
            state: State::Idle,
        }
    }

    /// Feeds `x` at `t_s`; returns the event that this sample ends, if any.
    pub fn update(&mut self, t_s: f64, x: f64) -> Option<Span> {
        let bigger = |peak: f64| if x.abs() > peak.abs() { x } else { peak };
        match self.state {
            State::Idle => {
                if x.abs() >= self.threshold {
                    self.state = State::Pending {
                        since_s: t_s,
                        peak: x,
                    };
                }
                None
            }
            State::Pending { since_s, peak } => {
                if x.abs() < self.threshold {
                    self.state = State::Idle;
                } else if t_s - since_s >= self.persistence_s {
                    self.state = State::Active {
                        since_s,
                        peak: bigger(peak),
                    };
                } else {
                    self.state = State::Pending {
                        since_s,
                        peak: bigger(peak),
                    };
                }
                None
            }
            State::Active { since_s, peak } => {
                if x.abs() < self.release {
                    self.state = State::Idle;
                    Some(Span {
                        start_s: since_s,
                        end_s: t_s,
                        peak,
                    })
                } else {
                    self.state = State::Active {
                        since_s,
                        peak: bigger(peak),
                    };
                    None
                }
            }
        }
    }

    /// Whether nothing is under way (no excursion pending or active).
    pub fn is_idle(&self) -> bool {
        matches!(self.state, State::Idle)
    }

    /// Whether an event is under way (past its persistence time).
    pub fn is_active(&self) -> bool {
        matches!(self.state, State::Active { .. })
    }

    /// Ends the flight at `t_s`: an active event is returned, a pending one dropped.
    pub fn finish(&mut self, t_s: f64) -> Option<Span> {
        let out = match self.state {
            State::Active { since_s, peak } => Some(Span {
                start_s: since_s,
                end_s: t_s,
                peak,
            }),
            _ => None,
        };
        self.state = State::Idle;
        out
    }

    /// Stops judging from `at_s`: an event under way since before `at_s` is returned, ended
    /// there; one pending, or one that started at or after `at_s`, is dropped.
    pub fn cut(&mut self, at_s: f64) -> Option<Span> {
        let out = match self.state {
            State::Active { since_s, peak } if since_s < at_s => Some(Span {
                start_s: since_s,
                end_s: at_s,
                peak,
            }),
            _ => None,
        };
        self.state = State::Idle;
        out
    }

    /// Forgets a pending or active excursion without reporting it (e.g. during warm-up).
    pub fn reset(&mut self) {
        self.state = State::Idle;
    }
}

/// A run of missing samples of one drone.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct MissingRun {
    /// Time of the first missing frame, s.
    pub start_s: f64,
    /// Missing frames so far.
    pub frames: u32,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn persistence_and_hysteresis() {
        let mut d = ThresholdDetector::new(1.0, 0.5, 0.1);
        // A 0.05 s excursion is too short.
        assert_eq!(d.update(0.0, 1.5), None);
        assert_eq!(d.update(0.05, 1.5), None);
        assert_eq!(d.update(0.06, 0.2), None);
        assert!(!d.is_active());
        // A long one starts at its first crossing and ends under half the threshold.
        for k in 0..30 {
            assert_eq!(
                d.update(1.0 + k as f64 * 0.01, -1.2 - 0.01 * k as f64),
                None
            );
        }
        assert!(d.is_active());
        assert_eq!(d.update(1.35, 0.7), None, "0.7 is above the release level");
        let span = d.update(1.4, 0.4).unwrap();
        assert!((span.start_s - 1.0).abs() < 1e-12 && (span.end_s - 1.4).abs() < 1e-12);
        assert!((span.peak + 1.49).abs() < 1e-12, "{span:?}");
    }

    #[test]
    fn a_cut_ends_an_event_begun_before_it_and_drops_one_begun_after() {
        let mut d = ThresholdDetector::new(1.0, 0.5, 0.1);
        d.update(1.0, 2.0);
        d.update(1.2, 2.5);
        let span = d.cut(1.5).unwrap();
        assert!((span.end_s - 1.5).abs() < 1e-12 && (span.peak - 2.5).abs() < 1e-12);
        assert!(d.is_idle());
        d.update(2.0, 2.0);
        d.update(2.2, 2.0);
        assert!(d.is_active());
        assert_eq!(d.cut(1.9), None, "began after the cut");
        assert!(d.is_idle());
    }

    #[test]
    fn finish_reports_an_active_event_only() {
        let mut d = ThresholdDetector::new(1.0, 0.5, 0.1);
        d.update(0.0, 2.0);
        assert_eq!(d.finish(0.05), None);
        d.update(1.0, 2.0);
        d.update(1.2, 2.0);
        assert_eq!(d.finish(2.0).map(|s| s.end_s), Some(2.0));
    }
}
