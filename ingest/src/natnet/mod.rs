//! OptiTrack NatNet (bitstreams 3.0 – 4.1): getting live poses from Motive.
//!
//! - [`codec`]: sans-IO [`parse`] / [`encode`] of every message (no sockets).
//! - [`session`]: the sans-IO client state machine ([`Session`]): handshake, model
//!   definitions, keep-alive, reconnect, frame bookkeeping, poses in the Z-up world.
//! - [`client`]: [`NatNetClient`], the thin tokio adapter that drives a [`Session`] with sockets.
//! - [`server`]: [`EmulatorServer`], the network side of a Motive emulator, with packet faults.
//!
//! The protocol reference is `shared/natnet-protocol.md`.

pub mod client;
pub mod codec;
pub mod server;
pub mod session;

pub use crate::error::NatNetError;
pub use client::{ClientConfig, NatNetClient, Transport};
pub use codec::{
    AnalogData, Asset, AssetDescription, AssetMarkerDescription, CameraDescription, ConnectRequest,
    DataDescription, DeviceDescription, ForcePlateDescription, FrameOfData, FrameParams,
    LabeledMarker, MarkerSet, MarkerSetDescription, Message, ModelDefinitions, Response, RigidBody,
    RigidBodyDescription, RigidBodyMarkerDescription, ServerInfo, Skeleton, SkeletonDescription,
    Version, encode, parse, try_encode,
};
pub use server::{EmulatorServer, PacketFaults, ServerConfig, ServerStats, ServerTransport};
pub use session::{
    ClientEvent, ClientStats, DecodeErrorCounts, LiveFrame, LivePose, Session, SessionConfig,
};

/// Default command port of Motive.
pub const DEFAULT_COMMAND_PORT: u16 = 1510;
/// Default data port of Motive.
pub const DEFAULT_DATA_PORT: u16 = 1511;
/// Default multicast group of Motive.
pub const DEFAULT_MULTICAST_GROUP: std::net::Ipv4Addr = std::net::Ipv4Addr::new(239, 255, 42, 99);
