//! `quadtwin calibrate`: identifies, from flights the lab believes nominal, the parameters the
//! twin cannot know (the attitude loop's closed-loop gains, motor lag, latency, the firmware's
//! g, filter cut-offs, the feed-forward source, each drone's drag), and writes them as a config that `extends` the
//! given one.
//!
//! - [`recorded`]: each flight replayed once with the given config, its frames kept in memory;
//! - [`knobs`]: the identifiable parameters and where they live in the model;
//! - [`residuals`]: one evaluation — the twin's own engine over the flights;
//! - [`fit`]: Levenberg–Marquardt with a Huber loss, the covariance;
//! - [`inertia`]: why the inertia ratio stays at its prior, with the flight's yaw excitation;
//! - [`samples`]: which frames are fitted (warm-up, mocap events, gaps left out) and what the
//!   flights excite;
//! - [`rrd`]: `--save calib.rrd`, the residuals before and after;
//! - [`threshold`]: the deviation threshold the calibrated twin can afford;
//! - [`translational`]: each drone's linear drag from the disturbance estimate;
//! - [`outcome`]: the fitted values, the per-drone residuals before and after, the written
//!   config and the JSON report.

pub mod fit;
pub mod inertia;
pub mod knobs;
pub mod outcome;
pub mod recorded;
pub mod residuals;
pub mod rrd;
pub mod samples;
mod search;
pub mod threshold;
pub mod translational;

use std::path::{Path, PathBuf};

use indicatif::{ProgressBar, ProgressStyle};
use quadtwin_ingest::FlightSource;

use crate::replay::{ReplayOptions, replay};
use crate::twin_config::TwinConfig;

pub use self::outcome::{Calibration, CalibrationReport};
pub use self::search::calibrate_flights;

/// How a calibration runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CalibrateOptions {
    /// Threads for the fit.
    pub jobs: usize,
    /// Leave the deviation threshold as configured instead of advising one from the healthy
    /// residuals after the fit.
    pub keep_threshold: bool,
}

/// Why a calibration gave no config.
#[derive(Debug, thiserror::Error)]
pub enum CalibrateError {
    /// A flight could not be read or replayed.
    #[error("{flight}")]
    Flight {
        /// The flight.
        flight: String,
        /// What went wrong.
        #[source]
        error: Box<crate::TwinError>,
    },
    /// The flights cannot identify the twin's parameters (too short, no motion).
    #[error("{0}")]
    NotEnoughData(String),
    /// The config uses something calibration does not handle yet.
    #[error("{0}")]
    Unsupported(String),
    /// The fit did not converge or gave a non-finite value: no config is written.
    #[error("the fit did not converge ({0}); no config written")]
    NotConverged(String),
}

/// The calibration's progress bar, measured in steps: each flight's replay, then each fit
/// (the main fit, the discrete alternatives, the intervals); a refit the course needs adds a
/// step. Hidden when the terminal is not interactive.
pub fn progress_bar(flights: usize) -> ProgressBar {
    // Main fit, the two feed-forward forms, the other derivative mode, the intervals.
    const FITS: u64 = 5;
    let bar = ProgressBar::new(flights as u64 + FITS);
    if let Ok(style) = ProgressStyle::with_template(
        "{spinner} calibrating [{bar:30}] {pos}/{len} {msg} ({elapsed}, ~{eta} left)",
    ) {
        bar.set_style(style.progress_chars("=> "));
    }
    bar.enable_steady_tick(std::time::Duration::from_millis(200));
    bar
}

/// Replays each flight once with `config` and keeps its frames for the fit.
pub fn record_flights(
    flights: &[PathBuf],
    config: &TwinConfig,
    progress: &ProgressBar,
) -> Result<Vec<recorded::RecordedFlight>, CalibrateError> {
    if config.reference_channel.is_some() {
        return Err(CalibrateError::Unsupported(
            "calibrate does not take a recorded reference (reference.kind = \"channel\") yet: \
             give the reference as a trajectory (reference.file or an analytic kind)"
                .into(),
        ));
    }
    progress.set_message("replaying the flights");
    flights
        .iter()
        .map(|path| {
            let flight = record_flight(path, config);
            progress.inc(1);
            flight
        })
        .collect()
}

fn record_flight(
    path: &Path,
    config: &TwinConfig,
) -> Result<recorded::RecordedFlight, CalibrateError> {
    let label = path.display().to_string();
    let failed = |error: crate::TwinError| CalibrateError::Flight {
        flight: label.clone(),
        error: Box::new(error),
    };
    let source = FlightSource::resolve(&[path.to_owned()]).map_err(|e| failed(e.into()))?;
    let mut recorder = recorded::Recorder::default();
    let options = ReplayOptions {
        skip_diagnosis: true,
        ..ReplayOptions::default()
    };
    replay(&source, config, &mut recorder, options).map_err(failed)?;
    let mut flight = recorder.flight;
    flight.label = path.display().to_string();
    Ok(flight)
}
