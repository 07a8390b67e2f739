//! The judging record in Rerun: an entry on the `judging` TextLog each time a drone starts or
//! stops being judged (see `engine::judging`), at the time it does.

use rerun::{Color, RecordingStream, TextLog, TimeColumn};

use crate::engine::{Judgement, NotJudgedReason, TwinFrame};

/// The entity of the judging entries.
pub const ENTITY: &str = "judging";

/// Whether each drone was judged at the last frame, to log the changes.
#[derive(Debug, Default)]
pub(crate) struct JudgingLog {
    judged: Vec<bool>,
}

impl JudgingLog {
    /// `n` drones. Taken as judged before the first frame: a replay's first frame says they
    /// are not (joining), and a stream judged throughout logs nothing.
    pub(crate) fn setup(&mut self, n: usize) {
        self.judged = vec![true; n];
    }

    /// Logs the drones whose judgement changed at `frame`; `times` makes the time columns.
    pub(crate) fn frame(
        &mut self,
        rec: &RecordingStream,
        frame: &TwinFrame,
        names: &[String],
        colors: &[Color],
        times: impl Fn(&[f64]) -> [TimeColumn; 2],
    ) -> anyhow::Result<()> {
        for (i, (judged, d)) in self.judged.iter_mut().zip(&frame.drones).enumerate() {
            let now = d.judgement.is_judged();
            if now == *judged {
                continue;
            }
            *judged = now;
            let name = names.get(i).map_or("?", String::as_str);
            let (time_s, text) = match d.judgement {
                Judgement::Judged => (frame.time_s, format!("{name}: judged from here")),
                Judgement::NotJudged { since_s, reason } => {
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
            let mut log = TextLog::new(text).with_level("INFO");
            if let Some(color) = colors.get(i) {
                log = log.with_color(*color);
            }
            rec.send_columns(ENTITY, times(&[time_s]), log.columns_of_unit_batches()?)?;
        }
        Ok(())
    }
}
