//! Never panic: random bytes, random payloads behind a valid header, every truncation and
//! byte flips of valid datagrams, for every version, through `parse` and `Session`.
//! (The same in a libFuzzer target: ingest/fuzz, scripts/fuzz.sh natnet_parse.)

use std::net::{Ipv4Addr, SocketAddr};

use proptest::prelude::*;
use quadtwin_ingest::natnet::*;

use crate::common::*;

fn versions() -> [Version; 6] {
    [
        Version::V3_0,
        Version::V3_1,
        Version::V4_0,
        Version::V4_1,
        Version::new(2, 9),
        Version::new(4, 2),
    ]
}

/// Parses with every version and feeds a connected session; only checks it returns.
fn feed(bytes: &[u8]) {
    for v in versions() {
        let _ = parse(bytes, v);
    }
    let server = SocketAddr::from((Ipv4Addr::LOCALHOST, 1510));
    let mut session = Session::new(SessionConfig::new(Ipv4Addr::LOCALHOST), 0);
    session.handle_datagram(server, bytes, 1);
    let info = encode(
        &Message::ServerInfo(ServerInfo {
            app_name: "m".into(),
            app_version: [0; 4],
            natnet_version: [4, 1, 0, 0],
            clock_hz: Some(1),
            data_port: 0,
            multicast: false,
            multicast_group: Ipv4Addr::UNSPECIFIED,
        }),
        Version::V4_1,
    );
    session.handle_datagram(server, &info, 2);
    session.handle_datagram(server, bytes, 3);
    while session.poll_event().is_some() {}
    while session.poll_transmit(4).is_some() {}
}

/// A datagram with a correct header around `payload`.
fn with_header(id: u16, payload: &[u8]) -> Vec<u8> {
    let mut out = id.to_le_bytes().to_vec();
    out.extend_from_slice(
        &u16::try_from(payload.len().min(65_535))
            .unwrap()
            .to_le_bytes(),
    );
    out.extend_from_slice(&payload[..payload.len().min(65_535)]);
    out
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    #[test]
    fn random_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..600)) {
        feed(&bytes);
    }

    #[test]
    fn random_payloads_behind_a_valid_header_never_panic(
        id in prop_oneof![Just(0u16), Just(1), Just(3), Just(5), Just(7), 0u16..16],
        payload in proptest::collection::vec(any::<u8>(), 0..600),
    ) {
        feed(&with_header(id, &payload));
    }

    /// Small counts and byte counts make the random walk reach deep into the sections.
    #[test]
    fn mostly_zero_payloads_never_panic(
        id in prop_oneof![Just(5u16), Just(7)],
        payload in proptest::collection::vec(prop_oneof![8 => Just(0u8), 1 => 0u8..4, 1 => any::<u8>()], 0..400),
    ) {
        feed(&with_header(id, &payload));
    }

    #[test]
    fn flipped_bytes_of_valid_datagrams_never_panic(
        at in any::<prop::sample::Index>(),
        value in any::<u8>(),
        which in 0usize..8,
    ) {
        let v = Version::SUPPORTED[which % 4];
        let mut bytes = if which < 4 {
            encode(&Message::FrameOfData(full_frame(v, 3)), v)
        } else {
            encode(&Message::ModelDef(full_model_definitions(v)), v)
        };
        let i = at.index(bytes.len());
        bytes[i] = value;
        feed(&bytes);
    }
}

/// Every prefix of valid frames and model definitions, with the original header (a length
/// mismatch) and with the length rewritten (so the section parsers see the cut): always `Err`.
#[test]
fn every_truncation_of_valid_datagrams_is_an_error() {
    for v in Version::SUPPORTED {
        let datagrams = [
            encode(&Message::FrameOfData(full_frame(v, 3)), v),
            encode(&Message::ModelDef(full_model_definitions(v)), v),
            encode(&Message::FrameOfData(worked_example_frame()), v),
        ];
        for bytes in datagrams {
            assert!(parse(&bytes, v).is_ok());
            for len in 0..bytes.len() {
                let cut = &bytes[..len];
                assert!(parse(cut, v).is_err(), "{v} prefix {len}");
                feed(cut);
                if len >= 4 {
                    let relabelled = with_header(u16::from_le_bytes([cut[0], cut[1]]), &cut[4..]);
                    assert!(
                        parse(&relabelled, v).is_err(),
                        "{v} relabelled prefix {len}"
                    );
                    feed(&relabelled);
                }
            }
        }
    }
}
