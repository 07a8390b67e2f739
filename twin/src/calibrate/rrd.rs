//! `quadtwin calibrate --save calib.rrd`: each drone's roll and pitch residual with the given
//! config and with the calibrated one, on one plot per drone and axis and on the flight
//! timeline, for Rerun's viewer (`calibration/<flight>/<drone>/<axis>`, °; a frame the twin
//! did not judge is a gap).

use std::path::Path;

use rerun::{RecordingStreamBuilder, Scalars, SeriesLines, TimeColumn};

use crate::error::Context as _;

use super::outcome::Calibration;
use super::recorded::RecordedFlight;
use super::residuals::FlightResiduals;

const AXES: [&str; 2] = ["roll", "pitch"];

/// The entity of a drone's residual of an axis in flight `k`.
pub fn entity_path(flight: usize, drone: &str, axis: usize) -> String {
    format!("calibration/flight{}/{drone}/{}", flight + 1, AXES[axis])
}

/// Writes the residuals before and after of `calibration` over `flights` to `path`.
pub fn save(
    path: &Path,
    flights: &[RecordedFlight],
    calibration: &Calibration,
) -> crate::error::Result<()> {
    let rec = RecordingStreamBuilder::new(quadtwin_blueprints::APPLICATION_ID)
        .recording_name("quadtwin calibrate")
        .save(path)
        .with_context(|| format!("writing {}", path.display()))?;
    let residuals = calibration.residuals.iter().zip(flights).enumerate();
    for (k, ((before, after), flight)) in residuals {
        for (d, drone) in calibration.drones.iter().enumerate() {
            for axis in 0..2 {
                let path = entity_path(k, &drone.name, axis);
                rec.log_static(
                    path.as_str(),
                    &SeriesLines::new()
                        .with_names(["with the given config", "calibrated"])
                        .with_widths([1.0_f32, 1.5]),
                )?;
                let (times, values) = rows(flight, before, after, d, axis);
                let time =
                    TimeColumn::new_duration_secs(quadtwin_blueprints::FLIGHT_TIMELINE, times);
                let rows = values.len() / 2;
                rec.send_columns(
                    path.as_str(),
                    [time],
                    Scalars::new(values).columns(std::iter::repeat_n(2, rows))?,
                )?;
            }
        }
    }
    rec.flush_blocking().map_err(crate::TwinError::rerun)?;
    Ok(())
}

/// Flight times and (before, after) in degrees of the frames where both are finite.
fn rows(
    flight: &RecordedFlight,
    before: &FlightResiduals,
    after: &FlightResiduals,
    drone: usize,
    axis: usize,
) -> (Vec<f64>, Vec<f64>) {
    let mut times = Vec::new();
    let mut values = Vec::new();
    for (k, frame) in flight.frames.iter().enumerate() {
        let (b, a) = (before[drone][k][axis], after[drone][k][axis]);
        if flight.judged[drone][k] && b.is_finite() && a.is_finite() {
            times.push(frame.time_s);
            values.extend([b.to_degrees(), a.to_degrees()]);
        }
    }
    (times, values)
}
