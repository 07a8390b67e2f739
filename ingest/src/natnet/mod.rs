//! OptiTrack NatNet (bitstreams 3.0 – 4.1): getting live poses from Motive.
//!
//! - the sans-IO codec (no sockets): [`message`] (the message types), [`mod@parse`]
//!   ([`parse()`]: one datagram into a [`Message`]), [`mod@encode`] ([`encode()`]: a [`Message`]
//!   into one datagram), over `wire` (the bounds-checked byte reader and the writer).
//! - [`session`]: the sans-IO client state machine ([`Session`]): handshake, model
//!   definitions, keep-alive, reconnect, frame bookkeeping, poses in the Z-up world.
//! - [`client`]: [`NatNetClient`], the thin tokio adapter that drives a [`Session`] with sockets.
//! - [`server`]: [`EmulatorServer`], the network side of a Motive emulator, with packet faults.
//!
//! The protocol reference is `docs/natnet-protocol.md`.
//!
//! The session is plain data in, data out, so it runs without sockets:
//!
//! ```
//! use std::net::{Ipv4Addr, SocketAddr};
//! use quadtwin_ingest::natnet::*;
//!
//! let server = SocketAddr::from((Ipv4Addr::LOCALHOST, DEFAULT_COMMAND_PORT));
//! let mut session = Session::new(SessionConfig::new(Ipv4Addr::LOCALHOST), 0);
//! // The session wants to send NAT_CONNECT.
//! let connect = session.poll_transmit(0).unwrap();
//! assert!(matches!(parse(&connect, Version::V4_1), Ok(Message::Connect(_))));
//!
//! // The server answers (these bytes would come from a socket).
//! let info = ServerInfo {
//!     app_name: "Motive".into(),
//!     app_version: [3, 1, 0, 0],
//!     natnet_version: [4, 1, 0, 0],
//!     clock_hz: Some(10_000_000),
//!     data_port: DEFAULT_DATA_PORT,
//!     multicast: false,
//!     multicast_group: Ipv4Addr::UNSPECIFIED,
//! };
//! session.handle_datagram(server, &encode(&Message::ServerInfo(info), Version::V4_1), 1_000);
//! let defs = ModelDefinitions::from_rigid_bodies([RigidBodyDescription::new("uav1", 1)]);
//! session.handle_datagram(server, &encode(&Message::ModelDef(defs), Version::V4_1), 2_000);
//! let frame = FrameOfData {
//!     frame_number: 7,
//!     rigid_bodies: vec![RigidBody {
//!         id: 1,
//!         position: [1.0, 1.5, -2.0], // Motive: Y up
//!         orientation_xyzw: [0.0, 0.0, 0.0, 1.0],
//!         mean_error_m: 0.0002,
//!         tracking_valid: true,
//!     }],
//!     ..FrameOfData::default()
//! };
//! session.handle_datagram(server, &encode(&Message::FrameOfData(frame), Version::V4_1), 3_000);
//!
//! let events: Vec<ClientEvent> = std::iter::from_fn(|| session.poll_event()).collect();
//! assert!(matches!(events[0], ClientEvent::Connected { .. }));
//! assert_eq!(events[1], ClientEvent::ModelsUpdated { names: vec!["uav1".into()] });
//! let ClientEvent::Frame(live) = &events[2] else { panic!() };
//! assert_eq!(live.bodies[0].name, "uav1");
//! assert_eq!(live.bodies[0].pose.position_in_world_m, nalgebra::Point3::new(1.0, 2.0, 1.5)); // Z up
//! ```

pub mod client;
pub mod encode;
pub mod message;
pub mod parse;
pub mod server;
pub mod session;
mod wire;

pub use crate::error::NatNetError;
pub use client::{ClientConfig, NatNetClient, Transport};
pub use encode::{encode, try_encode};
pub use message::{
    AnalogData, Asset, AssetDescription, AssetMarkerDescription, CameraDescription, ConnectRequest,
    DataDescription, DeviceDescription, ForcePlateDescription, FrameOfData, FrameParams,
    LabeledMarker, MarkerSet, MarkerSetDescription, Message, ModelDefinitions, Response, RigidBody,
    RigidBodyDescription, RigidBodyMarkerDescription, ServerInfo, Skeleton, SkeletonDescription,
    Version,
};
pub use parse::parse;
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

/// `text` from the network made safe to print: control characters (terminal escape codes
/// among them) are shown escaped (`\u{1b}`), everything else as it is.
pub fn printable(text: &str) -> String {
    text.chars()
        .map(|c| {
            if c.is_control() {
                c.escape_unicode().to_string()
            } else {
                c.to_string()
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    #[test]
    fn escape_codes_are_shown_not_sent_to_the_terminal() {
        assert_eq!(super::printable("Motive"), "Motive");
        assert_eq!(super::printable("M\u{1b}[2Jx\n"), "M\\u{1b}[2Jx\\u{a}");
    }
}
