//! The onboard channels in the Rerun output (a part of [`crate::rerun_sink`], kept apart):
//! per drone and kind, the onboard roll and pitch beside the twin's.
//!
//! | entity | archetype | when | what |
//! |---|---|---|---|
//! | `plots/<drone>/{pitch,roll}/onboard_estimate` | Scalars | per sample of `/<drone>/onboard/attitude` | the firmware's attitude estimate, ° |
//! | `plots/<drone>/{pitch,roll}/onboard_setpoint` | Scalars | per sample of `/<drone>/onboard/attitude_setpoint` | the attitude set-point it commands, ° |
//!
//! Each with a static `SeriesLines`, logged with the series' first sample: a recording without
//! onboard channels gets none of these entities. Samples are buffered and sent column-wise like
//! the frames, [`MAX_BATCH`] per series at most.

use std::collections::BTreeMap;

use quadtwin_ingest::OnboardKind;
use rerun::{RecordingStream, Scalars, TimeColumn};

use crate::engine::{OnboardSample, TwinSetup};
use crate::rerun_sink::{
    FLIGHT_TIMELINE, LOG_TIMELINE, drone_color, secs_to_ns, series_style, shade, to_i64_ns,
};

/// Most samples buffered per drone and kind before they are sent.
pub const MAX_BATCH: usize = 4096;

/// The entity path of an onboard series: `plots/<drone>/<axis>/onboard_<kind>`.
pub fn path(drone: &str, axis: &str, kind: OnboardKind) -> String {
    format!("plots/{drone}/{axis}/onboard_{}", kind.name())
}

#[derive(Default)]
struct Columns {
    time_s: Vec<f64>,
    roll_deg: Vec<f64>,
    pitch_deg: Vec<f64>,
}

/// Buffers and sends the onboard series.
#[derive(Default)]
pub(crate) struct OnboardSeries {
    drones: Vec<String>,
    epoch_ns: u64,
    series: BTreeMap<(usize, OnboardKind), Columns>,
}

impl OnboardSeries {
    pub(crate) fn setup(&mut self, setup: &TwinSetup) {
        self.drones = setup.drones.clone();
        self.epoch_ns = setup.epoch_ns;
        self.series.clear();
    }

    pub(crate) fn push(
        &mut self,
        rec: &RecordingStream,
        sample: &OnboardSample,
    ) -> crate::error::Result<()> {
        let Some(drone) = self.drones.get(sample.drone) else {
            return Err(crate::TwinError::Sink(format!(
                "onboard sample of drone {} of {}",
                sample.drone,
                self.drones.len()
            )));
        };
        let key = (sample.drone, sample.kind);
        if !self.series.contains_key(&key) {
            let (name, color) = match sample.kind {
                OnboardKind::Estimate => {
                    ("onboard estimate", shade(drone_color(sample.drone), 0.8))
                }
                OnboardKind::Setpoint => {
                    ("onboard set-point", shade(drone_color(sample.drone), 0.3))
                }
            };
            for axis in ["pitch", "roll"] {
                rec.log_static(
                    path(drone, axis, sample.kind),
                    &series_style(format!("{drone} {name}"), color),
                )?;
            }
        }
        let columns = self.series.entry(key).or_default();
        columns.time_s.push(sample.time_s);
        columns.roll_deg.push(sample.rpy_rad.x.to_degrees());
        columns.pitch_deg.push(sample.rpy_rad.y.to_degrees());
        if columns.time_s.len() >= MAX_BATCH {
            self.flush(rec)?;
        }
        Ok(())
    }

    /// Sends every buffered sample.
    pub(crate) fn flush(&mut self, rec: &RecordingStream) -> crate::error::Result<()> {
        for ((drone, kind), columns) in &mut self.series {
            if columns.time_s.is_empty() {
                continue;
            }
            let name = self.drones.get(*drone).map_or("?", String::as_str);
            let times = [
                TimeColumn::new_duration_secs(FLIGHT_TIMELINE, columns.time_s.iter().copied()),
                TimeColumn::new_timestamp_nanos_since_epoch(
                    LOG_TIMELINE,
                    columns
                        .time_s
                        .iter()
                        .map(|&t| to_i64_ns(self.epoch_ns) + secs_to_ns(t)),
                ),
            ];
            for (axis, values) in [("pitch", &columns.pitch_deg), ("roll", &columns.roll_deg)] {
                rec.send_columns(
                    path(name, axis, *kind),
                    times.iter().cloned(),
                    Scalars::new(values.iter().copied()).columns_of_unit_batches()?,
                )?;
            }
            columns.time_s.clear();
            columns.roll_deg.clear();
            columns.pitch_deg.clear();
        }
        Ok(())
    }
}
