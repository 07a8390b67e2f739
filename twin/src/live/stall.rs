//! The "stream stalled" alert: no frame for `tracking_loss_s` (the time after which a drone's
//! missing samples are a tracking loss) raises it once, and the next frame says the stream
//! resumed and after how long.

use std::time::{Duration, Instant};

use serde::Serialize;

/// One stall of the stream, for the report.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Stall {
    /// Flight time of the last frame before the stall, s.
    pub after_frame_s: f64,
    /// Wall-clock time without a frame, s; `None` if the session ended stalled.
    pub lasted_s: Option<f64>,
}

/// Watches the time since the last frame; see the [module docs](self).
#[derive(Debug, Clone)]
pub(crate) struct StallWatch {
    after: Duration,
    last_frame: Option<Instant>,
    stalled_since: Option<Instant>,
    /// Stalls raised so far.
    pub stalls: Vec<Stall>,
}

impl StallWatch {
    /// A watch that raises the alert after `after_s` without a frame.
    pub fn new(after_s: f64) -> Self {
        Self {
            after: Duration::from_secs_f64(after_s.max(0.001)),
            last_frame: None,
            stalled_since: None,
            stalls: Vec::new(),
        }
    }

    /// A frame arrived at `now`: the recovery line, if the stream had stalled.
    pub fn frame(&mut self, now: Instant) -> Option<String> {
        self.last_frame = Some(now);
        let since = self.stalled_since.take()?;
        let lasted_s = now.duration_since(since).as_secs_f64() + self.after.as_secs_f64();
        if let Some(stall) = self.stalls.last_mut() {
            stall.lasted_s = Some(lasted_s);
        }
        Some(format!(
            "stream resumed: frames again after {lasted_s:.1} s without one"
        ))
    }

    /// The alert line, once, when no frame has come for the threshold by `now` (only after a
    /// first frame: before it the client is still connecting). `last_frame_s` is the flight
    /// time of the last frame, for the report.
    pub fn check(&mut self, now: Instant, last_frame_s: f64) -> Option<String> {
        let last = self.last_frame?;
        if self.stalled_since.is_some() || now.duration_since(last) < self.after {
            return None;
        }
        self.stalled_since = Some(last + self.after);
        self.stalls.push(Stall {
            after_frame_s: last_frame_s,
            lasted_s: None,
        });
        Some(format!(
            "ALERT stream stalled: no frame for {:.1} s (tracking_loss_s)",
            self.after.as_secs_f64()
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_stall_is_raised_once_and_its_end_said() {
        let t0 = Instant::now();
        let at = |ms| t0 + Duration::from_millis(ms);
        let mut watch = StallWatch::new(0.5);
        assert_eq!(
            watch.check(at(10_000), 0.0),
            None,
            "no alert before the first frame"
        );
        assert_eq!(watch.frame(at(0)), None);
        assert_eq!(watch.check(at(400), 3.0), None);
        assert!(
            watch
                .check(at(600), 3.0)
                .is_some_and(|l| l.contains("stalled"))
        );
        assert_eq!(watch.check(at(900), 3.0), None, "raised once");
        let resumed = watch.frame(at(1_500)).unwrap_or_default();
        assert!(
            resumed.contains("resumed") && resumed.contains("1.5 s"),
            "{resumed}"
        );
        assert_eq!(
            watch.stalls,
            [Stall {
                after_frame_s: 3.0,
                lasted_s: Some(1.5)
            }]
        );
        assert_eq!(watch.check(at(1_800), 4.0), None);
    }
}
