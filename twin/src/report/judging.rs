//! When each drone was judged: the report's `judged_from_s` and `not_judged` spans, made from
//! the frames' [`Judgement`]s.

use serde::Serialize;

use crate::engine::{Judgement, NotJudgedReason};

/// An interval in which a drone's residuals were not judged.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct NotJudgedSpan {
    /// Start, s (for an input gap, the gap's start).
    pub start_s: f64,
    /// End: the frame the drone was judged again, or the end of the flight, s.
    pub end_s: f64,
    /// `joining` (the twin's start) or `input-gap`.
    pub reason: String,
    /// For an input gap, the drone whose input was missing.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub input_of: Option<String>,
    /// Whether the twin re-converged (false: the flight ended first).
    pub converged: bool,
}

/// The running judging record of one drone.
#[derive(Debug, Clone, Default)]
pub(super) struct JudgingTotals {
    open: Option<(f64, NotJudgedReason)>,
    closed: Vec<(f64, f64, NotJudgedReason)>,
    judged_from_s: Option<f64>,
}

impl JudgingTotals {
    /// One frame's judgement of the drone at flight time `time_s`.
    pub(super) fn frame(&mut self, time_s: f64, judgement: Judgement) {
        match judgement {
            Judgement::NotJudged { since_s, reason } => {
                if self.open.is_none() {
                    self.open = Some((since_s, reason));
                }
            }
            Judgement::Judged => {
                if let Some((start_s, reason)) = self.open.take() {
                    self.closed.push((start_s, time_s, reason));
                }
                self.judged_from_s.get_or_insert(time_s);
            }
        }
    }

    /// The first frame judged, if any.
    pub(super) fn judged_from_s(&self) -> Option<f64> {
        self.judged_from_s
    }

    /// Every span, the open one ended at `end_s`; drone names from `names`.
    pub(super) fn spans(&self, end_s: f64, names: &[String]) -> Vec<NotJudgedSpan> {
        let span =
            |start_s: f64, end_s: f64, reason: NotJudgedReason, converged: bool| NotJudgedSpan {
                start_s,
                end_s,
                reason: reason.name().into(),
                input_of: match reason {
                    NotJudgedReason::InputGap { drone } => names.get(drone).cloned(),
                    NotJudgedReason::Joining => None,
                },
                converged,
            };
        self.closed
            .iter()
            .map(|&(start_s, end_s, reason)| span(start_s, end_s, reason, true))
            .chain(
                self.open
                    .map(|(start_s, reason)| span(start_s, end_s.max(start_s), reason, false)),
            )
            .collect()
    }
}

/// One line for the terminal: from when the drone was judged and the spans it was not.
pub(super) fn describe(name: &str, judged_from_s: Option<f64>, spans: &[NotJudgedSpan]) -> String {
    let mut out = match judged_from_s {
        Some(t) => format!("{name}: judged from {t:.2} s"),
        None => format!("{name}: never judged (the twin did not converge)"),
    };
    for s in spans.iter().filter(|s| s.reason != "joining") {
        out.push_str(&format!(
            "; not judged {:.2}–{:.2} s ({}{}{})",
            s.start_s,
            s.end_s,
            s.reason,
            s.input_of
                .as_deref()
                .map(|d| format!(" of {d}"))
                .unwrap_or_default(),
            if s.converged { "" } else { ", until the end" }
        ));
    }
    out
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn spans_follow_the_frames() {
        let mut t = JudgingTotals::default();
        let joining = Judgement::NotJudged {
            since_s: 0.0,
            reason: NotJudgedReason::Joining,
        };
        t.frame(0.0, joining);
        t.frame(0.1, joining);
        t.frame(0.2, Judgement::Judged);
        let gap = Judgement::NotJudged {
            since_s: 1.0,
            reason: NotJudgedReason::InputGap { drone: 1 },
        };
        t.frame(1.1, gap);
        t.frame(1.5, Judgement::Judged);
        t.frame(
            2.0,
            Judgement::NotJudged {
                since_s: 1.9,
                reason: NotJudgedReason::InputGap { drone: 1 },
            },
        );
        let names = ["a".to_owned(), "b".to_owned()];
        let spans = t.spans(3.0, &names);
        assert_eq!(t.judged_from_s(), Some(0.2));
        assert_eq!(spans.len(), 3);
        assert_eq!((spans[0].start_s, spans[0].end_s), (0.0, 0.2));
        assert_eq!(spans[1].input_of.as_deref(), Some("b"));
        assert_eq!((spans[1].start_s, spans[1].end_s), (1.0, 1.5));
        assert!(!spans[2].converged && (spans[2].end_s - 3.0).abs() < 1e-12);
        let line = describe("a", t.judged_from_s(), &spans);
        assert!(line.contains("judged from 0.20 s"), "{line}");
        assert!(line.contains("1.00–1.50 s (input-gap of b)"), "{line}");
    }
}
