//! quadtwin's engine side: loading scenario files, recording simulated flights to MCAP, and
//! the commands of the `quadtwin` CLI (which only parses arguments and calls in here).
//!
//! - [`scenario_file`]: reads a scenario TOML file, resolving `extends = "base.toml"`.
//! - [`trajectory_file`]: the trajectory files of `reference.file` (tables, Crazyswarm CSV).
//! - [`record`]: runs a simulation and writes what a lab would record to MCAP.
//! - [`calibrate`]: `quadtwin calibrate`, the twin's unknown parameters fitted from flights.
//! - [`diagnosis`]: what each deviation is (fault hypotheses fitted over the event).
//! - [`check`]: the formation report of `quadtwin check` (G, eigenvalues, Proposition 5).
//! - [`twin_config`]: the twin's formation config (`--config`, default the paper's circle).
//! - [`twin_section`]: the twin's own keys of a config file (`[twin]`, a drone's `source`, a
//!   recorded reference), taken out before the model reads the rest.
//! - [`engine`]: the lockstep twin, its detectors and its output types.
//! - [`error`]: [`TwinError`], the one error type of the library, by kind (input or output).
//! - [`frames`]: the frame pipeline of replay and live: poses onto drones, into frames,
//!   through the twin, out to the sinks.
//! - [`replay`]: a recording through the twin into the sinks; [`align`]: its
//!   `reference.start = "auto"`.
//! - [`flight_input`]: the flight's files opened for the replay, the configured drones without
//!   a pose (`--allow-missing-drones`), and the verdicts on channels that gave nothing.
//! - [`input_status`]: how much of a recording a replay read (`complete` / `partial`).
//! - [`onboard`]: the optional onboard attitude channels, paired with the twin's frames.
//! - [`report`]: the summary table, JSON report and JUnit file.
//! - [`html_report`]: the self-contained HTML flight report (`--html`), plots in inline SVG.
//! - [`rerun_sink`]: the Rerun output (entity tree, columnar batches, events, blueprint, the
//!   web viewer of `--serve-web`);
//!   [`rerun_onboard`] its onboard series.
//! - [`live`]: `quadtwin live`, the twin fed frame by frame from Motive over NatNet.
//! - [`emulator`]: `quadtwin sim --natnet-serve`, a simulated flight streamed as Motive would.

pub mod align;
pub mod calibrate;
pub mod check;
pub mod diagnosis;
pub mod emulator;
pub mod engine;
pub mod error;
pub mod flight_input;
pub mod frames;
pub mod html_report;
pub mod input_status;
pub mod least_squares;
pub mod live;
pub mod onboard;
pub mod record;
pub mod replay;
pub mod report;
pub mod rerun_onboard;
pub mod rerun_sink;
pub mod scenario_file;
pub mod trajectory_file;
pub mod twin_config;
pub mod twin_section;
pub use error::TwinError;
