//! Which frames the fit uses, and what the flights excite.
//!
//! A sample is a drone's frame that the replay with the given config measured and judged
//! (so the warm-up and the intervals after input gaps are out), at least [`EVENT_MARGIN_S`]
//! from any mocap event or external force of that drone. Long flights are thinned to at most
//! [`MAX_SAMPLES_PER_DRONE`] samples per drone and flight: consecutive frames at 240 Hz carry
//! nearly the same information, and each evaluation costs a run of the twin anyway.

use super::fit::Sample;
use super::recorded::RecordedFlight;

/// Margin around mocap events and external forces left out of the fit, s.
pub const EVENT_MARGIN_S: f64 = 0.5;
/// Samples per drone and flight at most.
pub const MAX_SAMPLES_PER_DRONE: usize = 2400;
/// Least fitted time per drone over all flights, s.
pub const MIN_FITTED_S: f64 = 10.0;
/// Tilt an axis must reach for its attitude gains to be identifiable, rad (2°).
pub const MIN_TILT_RAD: f64 = 2.0 * std::f64::consts::PI / 180.0;

/// The samples of `drones` (indices) in `flights`.
pub fn select(flights: &[RecordedFlight], drones: &[usize]) -> Vec<Sample> {
    let mut out = Vec::new();
    for (f, flight) in flights.iter().enumerate() {
        for &d in drones {
            let usable: Vec<usize> = (0..flight.frames.len())
                .filter(|&k| usable(flight, d, k))
                .collect();
            let stride = usable.len().div_ceil(MAX_SAMPLES_PER_DRONE).max(1);
            out.extend(usable.into_iter().step_by(stride).map(|frame| Sample {
                flight: f,
                drone: d,
                frame,
            }));
        }
    }
    out
}

fn usable(flight: &RecordedFlight, drone: usize, frame: usize) -> bool {
    let t = flight.frames[frame].time_s;
    flight.judged[drone][frame]
        && !flight.excluded[drone]
            .iter()
            .any(|&(a, b)| t >= a - EVENT_MARGIN_S && t <= b + EVENT_MARGIN_S)
}

/// Fitted time per drone (index), s: samples × the flights' mean frame period × stride.
pub fn fitted_time_s(flights: &[RecordedFlight], drone: usize) -> f64 {
    flights
        .iter()
        .map(|flight| {
            let frames = flight.frames.len().max(2);
            let period = flight.duration_s() / (frames - 1) as f64;
            (0..flight.frames.len())
                .filter(|&k| usable(flight, drone, k))
                .count() as f64
                * period
        })
        .sum()
}

/// The largest measured |roll| and |pitch| over the samples, rad.
pub fn max_tilt_rad(flights: &[RecordedFlight], samples: &[Sample]) -> [f64; 2] {
    let mut max = [0.0_f64; 2];
    for s in samples {
        let rp = flights[s.flight].measured_rp_rad[s.drone][s.frame];
        for axis in 0..2 {
            max[axis] = max[axis].max(rp[axis].abs());
        }
    }
    max
}
