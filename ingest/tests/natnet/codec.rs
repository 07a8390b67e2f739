use proptest::prelude::*;
use quadtwin_ingest::NatNetError;
use quadtwin_ingest::natnet::*;

use crate::common::*;

/// `docs/natnet-protocol.md` §9, verbatim.
const WORKED_EXAMPLE_4_1: &str = "
07 00 c6 00 d2 04 00 00 00 00 00 00 00 00 00 00
00 00 00 00 00 00 00 00 02 00 00 00 4c 00 00 00
01 00 00 00 00 00 00 3f 00 00 a0 3f 00 00 40 bf
00 00 00 00 f3 04 35 3f 00 00 00 00 f3 04 35 3f
17 b7 51 39 01 00 02 00 00 00 00 00 80 bf 00 00
00 3f 00 00 00 40 00 00 00 00 00 00 00 00 00 00
00 00 00 00 80 3f 00 00 00 00 00 00 00 00 00 00
00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00
00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00
00 00 00 00 00 00 00 00 00 00 00 00 cd cc cc cc
cc 8c 24 40 f0 3a 1f 06 00 00 00 00 10 89 1f 06
00 00 00 00 30 d7 1f 06 00 00 00 00 00 00 00 00
00 00 00 00 00 00 00 00 00 00";

pub fn hex(s: &str) -> Vec<u8> {
    s.split_whitespace()
        .map(|b| u8::from_str_radix(b, 16).unwrap())
        .collect()
}

/// The 3.1 form of the same frame, derived from the 4.1 bytes as §9 describes it: no byte
/// counts, no assets section, no precision timestamp.
fn worked_example_3_1() -> Vec<u8> {
    let b = hex(WORKED_EXAMPLE_4_1);
    let mut out = vec![0x07, 0x00, 158 - 4, 0x00];
    out.extend_from_slice(&b[0x04..0x08]); // frame number
    out.extend_from_slice(&b[0x08..0x0c]); // marker sets: count
    out.extend_from_slice(&b[0x10..0x14]); // legacy markers: count
    out.extend_from_slice(&b[0x18..0x1c]); // rigid bodies: count
    out.extend_from_slice(&b[0x20..0x6c]); // two bodies
    for _ in 0..4 {
        out.extend_from_slice(&[0; 4]); // skeletons, labeled markers, force plates, devices
    }
    out.extend_from_slice(&b[0x94..0xbc]); // timecode … transmit
    out.extend_from_slice(&b[0xc4..0xca]); // params, end tag
    out
}

#[test]
fn worked_example_4_1_is_byte_exact() {
    let bytes = hex(WORKED_EXAMPLE_4_1);
    assert_eq!(bytes.len(), 202);
    let encoded = encode(&Message::FrameOfData(worked_example_frame()), Version::V4_1);
    assert_eq!(encoded, bytes);
    let Message::FrameOfData(frame) = parse(&bytes, Version::V4_1).unwrap() else {
        panic!("not a frame")
    };
    assert_eq!(frame, worked_example_frame());
    assert!(frame.rigid_bodies[0].tracking_valid);
    assert!(!frame.rigid_bodies[1].tracking_valid);
    assert!(!frame.params.models_changed() && !frame.params.recording());
}

/// The bytes of the worked example as the committed protocol notes print them (§9's hex dump,
/// offsets dropped): the test's copy and the document the code cites are the same frame.
#[test]
fn worked_example_4_1_is_the_protocol_notes_section_9() {
    let path = quadtwin_test_support::workspace_root().join("docs/natnet-protocol.md");
    let notes = std::fs::read_to_string(&path).unwrap();
    let section = notes
        .split("\n## 9.")
        .nth(1)
        .and_then(|s| s.split("\n## 10.").next())
        .unwrap_or_else(|| panic!("{}: no section 9", path.display()));
    let dump = section.split("```").nth(1).expect("§9's hex dump");
    let from_notes: Vec<u8> = dump
        .lines()
        .flat_map(|line| line.split_whitespace().skip(1))
        .map(|b| u8::from_str_radix(b, 16).unwrap())
        .collect();
    assert_eq!(from_notes, hex(WORKED_EXAMPLE_4_1));
}

#[test]
fn worked_example_3_1_is_158_bytes_and_byte_exact() {
    let bytes = worked_example_3_1();
    assert_eq!(bytes.len(), 158);
    for version in [Version::V3_0, Version::V3_1, Version::V4_0] {
        let encoded = encode(&Message::FrameOfData(worked_example_frame()), version);
        assert_eq!(encoded, bytes, "{version}");
        assert_eq!(
            parse(&bytes, version).unwrap(),
            Message::FrameOfData(worked_example_frame())
        );
    }
}

#[test]
fn a_4_1_frame_does_not_parse_as_3_1_and_vice_versa() {
    assert!(parse(&hex(WORKED_EXAMPLE_4_1), Version::V3_1).is_err());
    assert!(parse(&worked_example_3_1(), Version::V4_1).is_err());
}

#[test]
fn full_frames_and_model_definitions_round_trip_for_every_version() {
    for version in Version::SUPPORTED {
        let frame = Message::FrameOfData(full_frame(version, 77));
        assert_eq!(parse(&encode(&frame, version), version).unwrap(), frame);
        let defs = Message::ModelDef(full_model_definitions(version));
        assert_eq!(parse(&encode(&defs, version), version).unwrap(), defs);
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn every_message_round_trips_3_0(m in message(Version::V3_0)) {
        prop_assert_eq!(parse(&encode(&m, Version::V3_0), Version::V3_0).unwrap(), m);
    }

    #[test]
    fn every_message_round_trips_3_1(m in message(Version::V3_1)) {
        prop_assert_eq!(parse(&encode(&m, Version::V3_1), Version::V3_1).unwrap(), m);
    }

    #[test]
    fn every_message_round_trips_4_0(m in message(Version::V4_0)) {
        prop_assert_eq!(parse(&encode(&m, Version::V4_0), Version::V4_0).unwrap(), m);
    }

    #[test]
    fn every_message_round_trips_4_1(m in message(Version::V4_1)) {
        prop_assert_eq!(parse(&encode(&m, Version::V4_1), Version::V4_1).unwrap(), m);
    }

    #[test]
    fn frames_round_trip_4_1(f in frame(Version::V4_1)) {
        let m = Message::FrameOfData(f);
        prop_assert_eq!(parse(&encode(&m, Version::V4_1), Version::V4_1).unwrap(), m);
    }

    #[test]
    fn model_definitions_round_trip_4_0(d in model_definitions(Version::V4_0)) {
        let m = Message::ModelDef(d);
        prop_assert_eq!(parse(&encode(&m, Version::V4_0), Version::V4_0).unwrap(), m);
    }
}

#[test]
fn length_must_equal_header_plus_payload() {
    let mut bytes = hex(WORKED_EXAMPLE_4_1);
    bytes.push(0);
    assert_eq!(
        parse(&bytes, Version::V4_1),
        Err(NatNetError::LengthMismatch {
            message_id: 7,
            declared: 198,
            actual: 199
        })
    );
    assert_eq!(
        parse(&[7, 0, 0], Version::V4_1),
        Err(NatNetError::TooShort { len: 3 })
    );
    assert_eq!(
        parse(&[], Version::V4_1),
        Err(NatNetError::TooShort { len: 0 })
    );
}

/// Rewrites the payload length after editing a datagram.
fn fix_length(bytes: &mut [u8]) {
    let len = u16::try_from(bytes.len() - 4).unwrap();
    bytes[2..4].copy_from_slice(&len.to_le_bytes());
}

#[test]
fn a_huge_or_negative_count_is_bad_count_before_allocating() {
    let mut bytes = hex(WORKED_EXAMPLE_4_1);
    bytes[0x18..0x1c].copy_from_slice(&i32::MAX.to_le_bytes());
    let err = parse(&bytes, Version::V4_1).unwrap_err();
    assert!(
        matches!(
            err,
            NatNetError::BadCount {
                section: "rigid bodies",
                offset: 0x18,
                count: i32::MAX,
                ..
            }
        ),
        "{err}"
    );
    let mut bytes = worked_example_3_1();
    bytes[0x10..0x14].copy_from_slice(&(-1i32).to_le_bytes());
    let err = parse(&bytes, Version::V3_1).unwrap_err();
    assert!(
        matches!(err, NatNetError::BadCount { count: -1, .. }),
        "{err}"
    );
    assert!(err.to_string().contains("rigid bodies"), "{err}");
}

#[test]
fn a_4_1_byte_count_must_match_its_items() {
    let mut bytes = hex(WORKED_EXAMPLE_4_1);
    // Rigid-body byte count 76 → 75: the two bodies use 76.
    bytes[0x1c] = 75;
    let err = parse(&bytes, Version::V4_1).unwrap_err();
    assert!(
        matches!(
            err,
            NatNetError::BadCount {
                section: "rigid bodies",
                count: 2,
                remaining: 75,
                ..
            }
        ),
        "{err}"
    );
    // Marker sets: count 0 but byte count 4 (and 4 bytes of junk inserted).
    let mut bytes = hex(WORKED_EXAMPLE_4_1);
    bytes[0x0c] = 4;
    bytes.splice(0x10..0x10, [1, 2, 3, 4]);
    fix_length(&mut bytes);
    let err = parse(&bytes, Version::V4_1).unwrap_err();
    assert!(
        matches!(
            err,
            NatNetError::ByteCountMismatch {
                section: "marker sets",
                offset: 0x0c,
                declared: 4,
                ..
            }
        ),
        "{err}"
    );
    // A byte count past the end.
    let mut bytes = hex(WORKED_EXAMPLE_4_1);
    bytes[0x0c..0x10].copy_from_slice(&10_000i32.to_le_bytes());
    let err = parse(&bytes, Version::V4_1).unwrap_err();
    assert!(
        matches!(
            err,
            NatNetError::ByteCountMismatch {
                declared: 10_000,
                ..
            }
        ),
        "{err}"
    );
}

#[test]
fn the_end_of_data_tag_must_be_zero_and_nothing_may_follow() {
    let mut bytes = hex(WORKED_EXAMPLE_4_1);
    bytes[0xc6] = 1;
    assert_eq!(
        parse(&bytes, Version::V4_1),
        Err(NatNetError::BadEndTag {
            offset: 0xc6,
            found: 1
        })
    );
    let mut bytes = hex(WORKED_EXAMPLE_4_1);
    bytes.extend_from_slice(&[0, 0]);
    fix_length(&mut bytes);
    assert_eq!(
        parse(&bytes, Version::V4_1),
        Err(NatNetError::TrailingBytes {
            message_id: 7,
            offset: 202,
            extra: 2
        })
    );
}

/// §11.1: a 4.0 frame with the 8 precision-timestamp bytes (as OptiTrack's Python client
/// expects them) is told apart by its length and read; at 3.1 the same bytes are an error.
#[test]
fn a_4_0_frame_with_a_precision_timestamp_is_read_by_its_length() {
    let mut bytes = worked_example_3_1();
    let suffix_end = bytes.len() - 6; // before params + end tag
    bytes.splice(suffix_end..suffix_end, [9, 0, 0, 0, 10, 0, 0, 0]);
    fix_length(&mut bytes);
    let Ok(Message::FrameOfData(f)) = parse(&bytes, Version::V4_0) else {
        panic!("{:?}", parse(&bytes, Version::V4_0))
    };
    assert_eq!(
        (f.precision_timestamp_s, f.precision_timestamp_fraction),
        (9, 10)
    );
    assert_eq!(f.rigid_bodies, worked_example_frame().rigid_bodies);
    let err = parse(&bytes, Version::V3_1).unwrap_err();
    assert!(matches!(err, NatNetError::BadEndTag { .. }), "{err}");
    // Our encoder writes 4.0 as the C++ reference does: without the stamp.
    let mut with_stamp = worked_example_frame();
    with_stamp.precision_timestamp_s = 9;
    assert_eq!(
        encode(&Message::FrameOfData(with_stamp), Version::V4_0).len(),
        158
    );
}

#[test]
fn unknown_ids_are_not_errors() {
    assert_eq!(
        parse(&[42, 0, 0, 0], Version::V4_1),
        Ok(Message::Unknown { id: 42 })
    );
    assert_eq!(
        parse(&[200, 1, 2, 0, 9, 9], Version::V3_0),
        Ok(Message::Unknown { id: 456 })
    );
}

#[test]
fn unsupported_versions_are_refused_for_frames_only() {
    let frame = hex(WORKED_EXAMPLE_4_1);
    assert_eq!(
        parse(&frame, Version::new(2, 9)),
        Err(NatNetError::UnsupportedVersion { major: 2, minor: 9 })
    );
    let keepalive = encode(&Message::KeepAlive, Version::V4_1);
    assert_eq!(
        parse(&keepalive, Version::new(2, 9)),
        Ok(Message::KeepAlive)
    );
}

#[test]
fn connect_requests_of_every_sample_length_are_accepted() {
    // The C++ sample: 269 bytes + 4 zero bytes.
    let ours = encode(&Message::Connect(ConnectRequest::default()), Version::V4_1);
    assert_eq!(ours.len(), 4 + 273);
    // The Python sample (271) and a bare "Ping\0" (5).
    for payload in [vec![0u8; 271], b"Ping\0".to_vec()] {
        let mut bytes = vec![0, 0];
        bytes.extend_from_slice(&u16::try_from(payload.len()).unwrap().to_le_bytes());
        bytes.extend_from_slice(&payload);
        assert!(matches!(
            parse(&bytes, Version::V4_1),
            Ok(Message::Connect(_))
        ));
    }
    let Ok(Message::Connect(c)) = parse(&[0, 0, 5, 0, b'P', b'i', b'n', b'g', 0], Version::V3_0)
    else {
        panic!()
    };
    assert_eq!(c.client_name, "Ping");
}

#[test]
fn server_info_is_279_bytes_or_264_without_the_3_0_fields() {
    let info = ServerInfo {
        app_name: "Motive".into(),
        app_version: [3, 1, 0, 0],
        natnet_version: [4, 1, 0, 0],
        clock_hz: Some(10_000_000),
        data_port: 1511,
        multicast: true,
        multicast_group: std::net::Ipv4Addr::new(239, 255, 42, 99),
    };
    let bytes = encode(&Message::ServerInfo(info.clone()), Version::V4_1);
    assert_eq!(bytes.len(), 4 + 279);
    assert_eq!(info.bitstream(), Version::V4_1);
    let old = ServerInfo {
        clock_hz: None,
        data_port: 0,
        multicast: false,
        multicast_group: std::net::Ipv4Addr::UNSPECIFIED,
        ..info
    };
    let bytes = encode(&Message::ServerInfo(old.clone()), Version::V4_1);
    assert_eq!(bytes.len(), 4 + 264);
    assert_eq!(parse(&bytes, Version::V4_1), Ok(Message::ServerInfo(old)));
}

#[test]
fn responses_four_bytes_are_numbers_otherwise_text() {
    let value = encode(&Message::Response(Response::Value(240.0)), Version::V4_1);
    let Ok(Message::Response(r)) = parse(&value, Version::V4_1) else {
        panic!()
    };
    assert_eq!(r.value_f32(), Some(240.0));
    for text in ["", "ab", "abc", "Bitstream,4.1"] {
        let bytes = encode(
            &Message::Response(Response::Text(text.into())),
            Version::V4_1,
        );
        assert_eq!(
            parse(&bytes, Version::V4_1),
            Ok(Message::Response(Response::Text(text.into()))),
            "{text:?}"
        );
    }
}

#[test]
fn below_4_1_an_unknown_dataset_type_is_an_error_at_4_1_it_is_skipped() {
    // One dataset of type 9, body [1, 2, 3].
    let mut at_41 = vec![5, 0, 0, 0];
    at_41.extend_from_slice(&1i32.to_le_bytes());
    at_41.extend_from_slice(&9i32.to_le_bytes());
    at_41.extend_from_slice(&3i32.to_le_bytes());
    at_41.extend_from_slice(&[1, 2, 3]);
    fix_length(&mut at_41);
    assert_eq!(
        parse(&at_41, Version::V4_1),
        Ok(Message::ModelDef(ModelDefinitions {
            datasets: vec![DataDescription::Unknown {
                kind: 9,
                body: vec![1, 2, 3]
            }]
        }))
    );
    let mut at_31 = vec![5, 0, 0, 0];
    at_31.extend_from_slice(&1i32.to_le_bytes());
    at_31.extend_from_slice(&9i32.to_le_bytes());
    fix_length(&mut at_31);
    assert_eq!(
        parse(&at_31, Version::V3_1),
        Err(NatNetError::UnknownDatasetType { kind: 9, offset: 8 })
    );
}

#[test]
fn a_4_1_dataset_byte_count_is_verified() {
    let defs = Message::ModelDef(full_model_definitions(Version::V4_1));
    let mut bytes = encode(&defs, Version::V4_1);
    // First dataset (marker set) byte count at offset 12: one more than its body.
    let n = i32::from_le_bytes(bytes[12..16].try_into().unwrap());
    bytes[12..16].copy_from_slice(&(n + 1).to_le_bytes());
    let err = parse(&bytes, Version::V4_1).unwrap_err();
    assert!(
        matches!(
            err,
            NatNetError::ByteCountMismatch {
                section: "dataset",
                ..
            } | NatNetError::UnknownDatasetType { .. }
                | NatNetError::Truncated { .. }
                | NatNetError::BadCount { .. }
        ),
        "{err}"
    );
}

#[test]
fn rigid_body_description_marker_names_only_from_4_0() {
    let defs = full_model_definitions(Version::V4_0);
    let b40 = encode(&Message::ModelDef(defs.clone()), Version::V4_0);
    let b31 = encode(&Message::ModelDef(defs), Version::V3_1);
    let Ok(Message::ModelDef(back)) = parse(&b31, Version::V3_1) else {
        panic!()
    };
    let rb = back.rigid_bodies().next().unwrap();
    assert_eq!(rb.name, "uav1");
    assert!(rb.markers.iter().all(|m| m.name.is_empty()));
    assert!(b40.len() > b31.len());
}
