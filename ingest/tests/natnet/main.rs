//! The NatNet protocol (`quadtwin_ingest::natnet`): codec, session, client ↔ emulator.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests: a panic is the failure report
#![allow(clippy::float_cmp)] // values encoded and decoded bit for bit

/// The §9 worked example byte for byte, round trips for every version, descriptive errors.
mod codec;
/// proptest strategies for every message type, and small fixed frames.
mod common;
/// OptiTrack's Python depacketizer (natnetsdk, needs scripts/setup-test-tools.sh) decodes what
/// our encoder writes.
mod independent;
/// NatNetClient ↔ EmulatorServer over 127.0.0.1: unicast and multicast, 3.1 and 4.1, faults.
mod loopback;
/// Random bytes and every truncation of valid datagrams: Err or Ok, never a panic.
mod robustness;
/// The session state machine with a hand-driven clock: handshake, keep-alive, reconnect,
/// foreign senders, model re-requests, frame bookkeeping.
mod session;
