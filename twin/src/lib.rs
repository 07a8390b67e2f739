//! quadtwin's engine side: loading scenario files, recording simulated flights to MCAP, and
//! the commands of the `quadtwin` CLI (which only parses arguments and calls in here).
//!
//! - [`scenario_file`]: reads a scenario TOML file, resolving `extends = "base.toml"`.
//! - [`record`]: runs a simulation and writes what a lab would record to MCAP.
//! - [`check`]: the formation report of `quadtwin check` (G, eigenvalues, Proposition 5).

pub mod check;
pub mod record;
pub mod scenario_file;
