//! The streaming pose reader (`PoseReader`), end to end over MCAP bytes.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests: a panic is the failure report
#![allow(clippy::float_cmp)] // values written and read back bit for bit

/// Truncation, corrupt chunks, unknown schemas, bad quaternions, duplicates, disorder, clock jumps.
mod bad_input;
/// Flights with known values, MCAP writers, read and compare helpers.
mod common;
/// Damaged copies of the bundled sample, against the official reader's recovery.
mod corruption;
/// Snapshots of the decoded poses of the bundled sample and the fixtures (insta).
mod decoded;
/// Pseudo-random and mutated files never panic.
mod fuzz;
/// Fixtures written by the official Python encoders (needs scripts/setup-test-tools.sh).
mod independent;
/// Bounded reads, incremental consumption, a reorder buffer of one window.
mod memory;
/// Every layout of file round-trips: RecordingWriter (zstd), mcap::Writer lz4 / zstd /
/// uncompressed / unchunked without index or summary, any time source.
mod roundtrip;
/// Every schema in one file, body discovery, the explicit mapping, the Y-up conversion.
mod schemas;
