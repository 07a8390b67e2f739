//! The judging record in Rerun: an entry on `events/judging` each time a drone starts or stops
//! being judged (see `engine::judging`), at the time it does, and a grey bar on the drone's
//! Overview lane over each span it was not judged.

use quadtwin_blueprints::paths;
use rerun::RecordingStream;

use super::batch::SinkLayout;
use super::events::{log_bar, log_text};
use crate::engine::{Judgement, NotJudgedReason, TwinFrame};

/// Per drone, since when it has not been judged (`None`: judged), to log the changes.
#[derive(Debug, Default)]
pub(super) struct JudgingLog {
    not_judged_since_s: Vec<Option<f64>>,
    last_time_s: Option<f64>,
}

impl JudgingLog {
    /// `n` drones. Taken as judged before the first frame: a replay's first frame says they
    /// are not (joining), and a stream judged throughout logs nothing.
    pub(super) fn setup(&mut self, n: usize) {
        self.not_judged_since_s = vec![None; n];
        self.last_time_s = None;
    }

    /// Logs the drones whose judgement changed at `frame`.
    pub(super) fn frame(
        &mut self,
        rec: &RecordingStream,
        frame: &TwinFrame,
        layout: &SinkLayout,
    ) -> crate::error::Result<()> {
        self.last_time_s = Some(frame.time_s);
        let names = &layout.drones;
        for (i, (since, d)) in self
            .not_judged_since_s
            .iter_mut()
            .zip(&frame.drones)
            .enumerate()
        {
            let name = names.get(i).map_or("?", String::as_str);
            let (time_s, text) = match (d.judgement, *since) {
                (Judgement::Judged, None) | (Judgement::NotJudged { .. }, Some(_)) => continue,
                (Judgement::Judged, Some(from_s)) => {
                    *since = None;
                    log_not_judged(rec, layout, i, from_s, frame.time_s)?;
                    (frame.time_s, format!("{name}: judged from here"))
                }
                (Judgement::NotJudged { since_s, reason }, None) => {
                    *since = Some(since_s);
                    let why = match reason {
                        NotJudgedReason::Joining => "the twin is converging".to_owned(),
                        NotJudgedReason::InputGap { drone } => format!(
                            "input of {} missing",
                            names.get(drone).map_or("?", String::as_str)
                        ),
                    };
                    (since_s, format!("{name}: not judged from here ({why})"))
                }
            };
            let color = layout.drone_colors.get(i).copied();
            log_text(
                rec,
                layout,
                paths::EVENTS_JUDGING,
                time_s,
                &text,
                "INFO",
                color,
            )?;
        }
        Ok(())
    }

    /// The end of the flight: the bars of the drones still not judged, to the last frame.
    pub(super) fn finish(
        &mut self,
        rec: &RecordingStream,
        layout: &SinkLayout,
    ) -> crate::error::Result<()> {
        let Some(end_s) = self.last_time_s else {
            return Ok(());
        };
        for (i, since) in self.not_judged_since_s.iter_mut().enumerate() {
            if let Some(from_s) = since.take() {
                log_not_judged(rec, layout, i, from_s, end_s)?;
            }
        }
        Ok(())
    }
}

fn log_not_judged(
    rec: &RecordingStream,
    layout: &SinkLayout,
    drone: usize,
    start_s: f64,
    end_s: f64,
) -> crate::error::Result<()> {
    let level = quadtwin_blueprints::deviation_lane(drone, layout.drones.len());
    log_bar(
        rec,
        layout,
        paths::OVERVIEW_NOT_JUDGED,
        level,
        start_s,
        end_s,
    )
}
