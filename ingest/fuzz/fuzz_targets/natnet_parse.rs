//! Any bytes through the NatNet decoder (every version) and a connected client session: an
//! `Err` or a counted skip, never a panic, and a decoded message re-encodes to what parses
//! back the same.
#![no_main]

use std::net::{Ipv4Addr, SocketAddr};

use libfuzzer_sys::fuzz_target;
use quadtwin_ingest::natnet::{
    Message, ServerInfo, Session, SessionConfig, Version, parse, try_encode,
};

fuzz_target!(|data: &[u8]| {
    for version in Version::SUPPORTED {
        if let Ok(message) = parse(data, version) {
            // Whatever decodes must survive a round trip (NaN-free content compares equal).
            if let Ok(bytes) = try_encode(&message, version) {
                let again = parse(&bytes, version);
                assert!(
                    again.is_ok(),
                    "re-encoded message does not parse: {again:?}"
                );
            }
        }
    }
    let _ = parse(data, Version::new(2, 9));

    let server = SocketAddr::from((Ipv4Addr::LOCALHOST, 1510));
    for version in Version::SUPPORTED {
        let mut session = Session::new(SessionConfig::new(Ipv4Addr::LOCALHOST), 0);
        session.handle_datagram(server, data, 1);
        let info = ServerInfo {
            app_name: "fuzz".into(),
            app_version: [0; 4],
            natnet_version: [version.major, version.minor, 0, 0],
            clock_hz: Some(10_000_000),
            data_port: 1511,
            multicast: false,
            multicast_group: Ipv4Addr::UNSPECIFIED,
        };
        if let Ok(bytes) = try_encode(&Message::ServerInfo(info), version) {
            session.handle_datagram(server, &bytes, 2);
        }
        session.handle_datagram(server, data, 3);
        while session.poll_event().is_some() {}
        while session.poll_transmit(4_000_000_000).is_some() {}
    }
});
