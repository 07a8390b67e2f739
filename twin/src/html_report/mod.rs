//! `--html report.html`: a flight report a CI job can keep as an artifact and a reviewer can open
//! in any browser — one self-contained file (no scripts, no network, inline SVG plots made with
//! `plotters`): the summary table, the events, and per drone the measured vs predicted pitch and
//! roll over the flight and the residual around each deviation and external force.
//!
//! [`HtmlSink`] collects what the plots need while the flight is replayed (memory bounded:
//! past [`MAX_SAMPLES`] samples per drone it keeps every other one and halves its rate); [`page`]
//! writes the file from it and the [`Report`](crate::report::Report).

mod page;
mod plot;

use crate::engine::output::{TwinEvent, TwinFrame, TwinSetup, TwinSink};

pub use page::write;

/// Most samples kept per drone; a longer flight is kept at a lower rate.
pub const MAX_SAMPLES: usize = 100_000;

/// One measured frame of one drone, degrees.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Sample {
    time_s: f64,
    pitch_measured: f32,
    pitch_predicted: f32,
    roll_measured: f32,
    roll_predicted: f32,
    residual_pitch: f32,
    residual_roll: f32,
}

/// Collects the flight for the HTML report.
#[derive(Debug, Default)]
pub struct HtmlSink {
    drones: Vec<String>,
    threshold_deg: f64,
    samples: Vec<Vec<Sample>>,
    /// Keep every `stride`-th measured frame.
    stride: usize,
    frames_seen: usize,
    events: Vec<TwinEvent>,
}

impl HtmlSink {
    /// An empty sink (filled by the replay or the live monitor).
    pub fn new() -> Self {
        Self {
            stride: 1,
            ..Self::default()
        }
    }

    fn keep(&mut self, frame: &TwinFrame) {
        #[allow(clippy::cast_possible_truncation)] // degrees, plotted
        let deg = |rad: f64| rad.to_degrees() as f32;
        for (samples, d) in self.samples.iter_mut().zip(&frame.drones) {
            if !d.measured {
                continue;
            }
            samples.push(Sample {
                time_s: frame.time_s,
                pitch_measured: deg(d.measured_rpy_rad.y),
                pitch_predicted: deg(d.predicted_rpy_rad.y),
                roll_measured: deg(d.measured_rpy_rad.x),
                roll_predicted: deg(d.predicted_rpy_rad.x),
                residual_pitch: deg(d.residual_rad.y),
                residual_roll: deg(d.residual_rad.x),
            });
        }
        if self.samples.iter().any(|s| s.len() > MAX_SAMPLES) {
            for samples in &mut self.samples {
                let mut k = 0;
                samples.retain(|_| {
                    k += 1;
                    k % 2 == 1
                });
            }
            self.stride *= 2;
        }
    }
}

impl TwinSink for HtmlSink {
    fn setup(&mut self, setup: &TwinSetup) -> crate::error::Result<()> {
        self.drones = setup.drones.clone();
        self.threshold_deg = setup.threshold_rad.to_degrees();
        self.samples = vec![Vec::new(); setup.drones.len()];
        Ok(())
    }

    fn frame(&mut self, frame: &TwinFrame) -> crate::error::Result<()> {
        if self.frames_seen.is_multiple_of(self.stride.max(1)) {
            self.keep(frame);
        }
        self.frames_seen += 1;
        Ok(())
    }

    fn event(&mut self, event: &TwinEvent) -> crate::error::Result<()> {
        self.events.push(event.clone());
        Ok(())
    }

    fn finish(&mut self) -> crate::error::Result<()> {
        Ok(())
    }
}
