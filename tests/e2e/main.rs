//! End-to-end tests: they run the `quadtwin` binary as a user would and check its outputs with
//! independent tools (the official Python MCAP reader).
//!
//! Run with `scripts/test.sh`, which installs the Python tools and runs
//! `cargo test --workspace` (that builds the binary these tests run).
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests: a panic is the failure report

/// Finding the binary, the Python tools and the bundled data.
mod support;

/// `quadtwin sim`: recordings read back by an independent MCAP reader.
mod sim;

/// `quadtwin replay`: deviations, mocap and disturbance events on simulated flights.
mod replay;

/// Optional onboard channels: recorded, read (also from the Python ROS 2 writer), plotted and
/// compared with the twin's desired attitude.
mod onboard;

/// The twin's reference read from a recorded reference channel.
mod reference;

/// Judging only what can be judged: joining mid-manoeuvre, gaps in the inputs.
mod judging;

/// Reference trajectories: every kind flown and replayed, tables, malformed trajectory files.
mod trajectories;

/// `replay --connect` and `--spawn`: streamed over gRPC to a Rerun server on loopback (and
/// with `--save`).
mod connect;

/// Bad scenario files: clear errors naming key and value, exit code 3, never a panic.
mod bad_input;

/// Every numeric key of the bundled formation config out of its range: exit 3 naming the key.
mod config_bounds;

/// Damaged recordings (partial reads, no false deviation) and output errors (exit codes).
mod damage;

/// `quadtwin calibrate`: the twin's unknown parameters fitted from a nominal flight.
mod calibrate;

/// `quadtwin calibrate` on four more firmware parameter sets.
mod calibrate_sets;

/// What each deviation is: fault hypotheses fitted over the event (diagnosis).
mod diagnosis;

/// `quadtwin check` and `quadtwin paper`: the reports users read.
mod reports;

/// Dependencies point one way: model ← ingest ← twin; the model stays pure math.
mod architecture;

/// The committed sample recordings are what the simulator produces now.
mod samples;

/// `quadtwin live` against the Motive emulator over NatNet on loopback.
mod live;

/// At a glance: the viewer's Overview (read back, and in the real web viewer in headless
/// Chromium), `live --serve-web`, the HTML flight report.
mod glance;

/// Recordings as ROS 2 and Foxglove users have them: rosbag2 bags (split, compressed) by
/// `rosbags`, Foxglove's SDK files, several files as one flight, and the errors that say what
/// happened.
mod inputs;

/// `quadtwin live --reference-udp`: the live reference stream.
mod live_reference;

/// `reference.start = "auto"` in replay and live.
mod auto_start;

/// `quadtwin live` under attack, outage and load: foreign datagrams, a spoofed server info,
/// escape codes in the server's name, a stalled stream, a 2 kHz stream.
mod live_robust;
