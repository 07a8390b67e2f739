//! One evaluation of the fit: the twin's own engine re-run over the recorded flights with a
//! candidate model, giving each drone's pitch/roll residual (measured − predicted) per frame.

use quadtwin_model::scenario::Scenario;

use super::recorded::RecordedFlight;
use crate::engine::{TwinEvent, TwinFrame, TwinParams, TwinSetup, TwinSink};

/// Residuals of one flight: `[drone][frame]` = (roll, pitch), rad.
pub type FlightResiduals = Vec<Vec<[f64; 2]>>;

/// Runs the twin of `scenario`/`params` over `flight`; `None` if the model cannot be built or a
/// residual is not finite (a candidate the optimizer must reject).
pub fn run(
    flight: &RecordedFlight,
    scenario: &Scenario,
    params: &TwinParams,
) -> Option<FlightResiduals> {
    let n = scenario.drones.len();
    let mut engine = flight.engine(scenario, params)?;
    let mut sink = Collect {
        frame: 0,
        residuals: vec![vec![[f64::NAN; 2]; flight.frames.len()]; n],
    };
    for (k, frame) in flight.frames.iter().enumerate() {
        sink.frame = k;
        engine
            .process_frame(
                quadtwin_ingest::Nanos(frame.time_ns),
                &frame.poses,
                &mut sink,
            )
            .ok()?;
    }
    Some(sink.residuals)
}

/// Writes each frame's residuals at the frame's index (the engine skips no recorded frame: they
/// are the frames it accepted when they were recorded).
struct Collect {
    frame: usize,
    residuals: FlightResiduals,
}

impl TwinSink for Collect {
    fn setup(&mut self, _: &TwinSetup) -> crate::error::Result<()> {
        Ok(())
    }

    fn frame(&mut self, frame: &TwinFrame) -> crate::error::Result<()> {
        for (per_drone, d) in self.residuals.iter_mut().zip(&frame.drones) {
            if let Some(slot) = per_drone.get_mut(self.frame) {
                *slot = [d.residual_rad.x, d.residual_rad.y];
            }
        }
        Ok(())
    }

    fn event(&mut self, _: &TwinEvent) -> crate::error::Result<()> {
        Ok(())
    }

    fn finish(&mut self) -> crate::error::Result<()> {
        Ok(())
    }
}
