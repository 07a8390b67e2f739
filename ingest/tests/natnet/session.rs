use std::net::{Ipv4Addr, SocketAddr};

use nalgebra::Point3;
use quadtwin_ingest::UpAxis;
use quadtwin_ingest::natnet::session::FRAME_NUMBER_RESTART_WINDOW;
use quadtwin_ingest::natnet::*;

use crate::common::*;

const MS: u64 = 1_000_000;
const S: u64 = 1_000_000_000;

fn server() -> SocketAddr {
    SocketAddr::from((Ipv4Addr::LOCALHOST, 1510))
}

fn info(version: Version) -> Vec<u8> {
    encode(
        &Message::ServerInfo(ServerInfo {
            app_name: "Motive".into(),
            app_version: [3, 1, 0, 0],
            natnet_version: [version.major, version.minor, 0, 0],
            clock_hz: Some(10_000_000),
            data_port: 1511,
            multicast: false,
            multicast_group: Ipv4Addr::UNSPECIFIED,
        }),
        version,
    )
}

fn modeldef(names: &[(&str, i32)], version: Version) -> Vec<u8> {
    let defs = ModelDefinitions::from_rigid_bodies(
        names
            .iter()
            .map(|(n, id)| RigidBodyDescription::new(*n, *id)),
    );
    encode(&Message::ModelDef(defs), version)
}

fn frame_bytes(number: i32, ids: &[i32], params: i16, version: Version) -> Vec<u8> {
    let mut f = worked_example_frame();
    f.frame_number = number;
    f.rigid_bodies = ids
        .iter()
        .map(|&id| RigidBody {
            id,
            ..f.rigid_bodies[0]
        })
        .collect();
    f.params = FrameParams(params);
    encode(&Message::FrameOfData(f), version)
}

/// Everything the session wants to send at `now`, decoded.
fn sent(session: &mut Session, now: u64) -> Vec<Message> {
    std::iter::from_fn(|| session.poll_transmit(now))
        .map(|b| parse(&b, Version::V4_1).unwrap())
        .collect()
}

fn events(session: &mut Session) -> Vec<ClientEvent> {
    std::iter::from_fn(|| session.poll_event()).collect()
}

/// The frame numbers of the frames the session emitted since the last poll.
fn emitted_frame_numbers(session: &mut Session) -> Vec<i32> {
    events(session)
        .into_iter()
        .filter_map(|e| match e {
            ClientEvent::Frame(f) => Some(f.frame_number),
            _ => None,
        })
        .collect()
}

fn count(messages: &[Message], wanted: fn(&Message) -> bool) -> usize {
    messages.iter().filter(|m| wanted(m)).count()
}

/// A session connected at t = 0 with bodies uav1 (1) and uav2 (2).
fn connected(config: SessionConfig, version: Version) -> Session {
    let mut s = Session::new(config, 0);
    assert!(matches!(sent(&mut s, 0)[..], [Message::Connect(_)]));
    s.handle_datagram(server(), &info(version), 10 * MS);
    assert!(matches!(
        sent(&mut s, 10 * MS)[..],
        [Message::RequestModelDef]
    ));
    s.handle_datagram(
        server(),
        &modeldef(&[("uav1", 1), ("uav2", 2)], version),
        20 * MS,
    );
    let ev = events(&mut s);
    assert!(matches!(ev[0], ClientEvent::Connected { .. }), "{ev:?}");
    assert_eq!(
        ev[1],
        ClientEvent::ModelsUpdated {
            names: vec!["uav1".into(), "uav2".into()]
        }
    );
    s
}

#[test]
fn handshake_resends_connect_every_second_until_server_info() {
    let mut s = Session::new(SessionConfig::new(Ipv4Addr::LOCALHOST), 0);
    assert!(matches!(sent(&mut s, 0)[..], [Message::Connect(_)]));
    assert!(sent(&mut s, 999 * MS).is_empty());
    assert_eq!(s.poll_timeout(), S);
    assert!(matches!(sent(&mut s, S)[..], [Message::Connect(_)]));
    assert!(matches!(
        sent(&mut s, 2 * S + MS)[..],
        [Message::Connect(_)]
    ));
    assert_eq!(s.stats().connect_requests, 3);
    assert!(!s.is_connected());
    s.handle_datagram(server(), &info(Version::V3_1), 2 * S + 2 * MS);
    assert!(s.is_connected());
    assert_eq!(s.stats().version, Some(Version::V3_1));
    let ev = events(&mut s);
    let [ClientEvent::Connected { server_info }] = &ev[..] else {
        panic!("{ev:?}")
    };
    assert_eq!(server_info.bitstream(), Version::V3_1);
    // Model definitions are requested, and re-requested each second until they come.
    assert!(matches!(
        sent(&mut s, 2 * S + 2 * MS)[..],
        [Message::RequestModelDef]
    ));
    let later = sent(&mut s, 3 * S + 3 * MS);
    assert_eq!(
        count(&later, |m| matches!(m, Message::RequestModelDef)),
        1,
        "{later:?}"
    );
    assert_eq!(count(&later, |m| matches!(m, Message::Connect(_))), 0);
    s.handle_datagram(
        server(),
        &modeldef(&[("uav1", 1)], Version::V3_1),
        3 * S + 4 * MS,
    );
    assert_eq!(
        events(&mut s),
        vec![ClientEvent::ModelsUpdated {
            names: vec!["uav1".into()]
        }]
    );
    let quiet = sent(&mut s, 4 * S + 5 * MS);
    assert_eq!(
        count(&quiet, |m| matches!(m, Message::RequestModelDef)),
        0,
        "{quiet:?}"
    );
}

#[test]
fn keepalive_every_interval_in_unicast_and_never_in_multicast() {
    let mut s = connected(SessionConfig::new(Ipv4Addr::LOCALHOST), Version::V4_1);
    let mut keepalives = Vec::new();
    // Frames keep the server alive; keep-alives go out every 1 s regardless.
    for step in 1..=50u64 {
        let now = step * 100 * MS;
        s.handle_datagram(
            server(),
            &frame_bytes(step as i32, &[1], 0, Version::V4_1),
            now,
        );
        for m in sent(&mut s, now) {
            assert_eq!(m, Message::KeepAlive);
            keepalives.push(now);
        }
    }
    // Connected at 10 ms, polled every 100 ms: due at 1.01 s, sent at 1.1, 2.1, 3.1, 4.1 s.
    assert_eq!(keepalives, [1100 * MS, 2100 * MS, 3100 * MS, 4100 * MS]);
    assert_eq!(s.stats().keepalives_sent, 4);
    assert_eq!(s.poll_timeout(), 5100 * MS);

    let config = SessionConfig {
        unicast: false,
        ..SessionConfig::new(Ipv4Addr::LOCALHOST)
    };
    let mut s = connected(config, Version::V4_1);
    for step in 1..=50u64 {
        let now = step * 100 * MS;
        s.handle_datagram(
            server(),
            &frame_bytes(step as i32, &[1], 0, Version::V4_1),
            now,
        );
        assert!(sent(&mut s, now).is_empty());
    }
}

#[test]
fn reconnects_after_the_timeout_and_requests_model_definitions_again() {
    let mut s = connected(SessionConfig::new(Ipv4Addr::LOCALHOST), Version::V4_1);
    s.handle_datagram(server(), &frame_bytes(5, &[1], 0, Version::V4_1), 100 * MS);
    events(&mut s);
    // Silence: keep-alives only, until 2 s after the last datagram.
    let before = sent(&mut s, 2 * S + 99 * MS);
    assert!(
        before.iter().all(|m| *m == Message::KeepAlive),
        "{before:?}"
    );
    assert!(events(&mut s).is_empty());
    let at = sent(&mut s, 2 * S + 100 * MS);
    assert!(matches!(at[..], [Message::Connect(_)]), "{at:?}");
    assert_eq!(events(&mut s), vec![ClientEvent::Disconnected]);
    assert!(!s.is_connected());
    assert_eq!(s.stats().disconnects, 1);
    // Still silent: CONNECT every second, Disconnected only once.
    assert!(matches!(
        sent(&mut s, 3 * S + 100 * MS)[..],
        [Message::Connect(_)]
    ));
    assert!(events(&mut s).is_empty());
    // The server is back (restarted: frame numbers start again).
    s.handle_datagram(server(), &info(Version::V4_1), 3 * S + 200 * MS);
    assert!(matches!(
        events(&mut s)[..],
        [ClientEvent::Connected { .. }]
    ));
    assert!(matches!(
        sent(&mut s, 3 * S + 200 * MS)[..],
        [Message::RequestModelDef]
    ));
    s.handle_datagram(
        server(),
        &modeldef(&[("uav1", 1)], Version::V4_1),
        3 * S + 210 * MS,
    );
    s.handle_datagram(
        server(),
        &frame_bytes(1, &[1], 0, Version::V4_1),
        3 * S + 220 * MS,
    );
    let ev = events(&mut s);
    assert!(
        matches!(&ev[..], [ClientEvent::ModelsUpdated { .. }, ClientEvent::Frame(f)] if f.frame_number == 1),
        "{ev:?}"
    );
    assert_eq!(s.stats().out_of_order_frames, 0);
}

#[test]
fn datagrams_from_another_ip_are_dropped_and_counted_any_port_is_fine() {
    let mut s = connected(SessionConfig::new(Ipv4Addr::LOCALHOST), Version::V4_1);
    let foreign = SocketAddr::from((Ipv4Addr::new(127, 0, 0, 2), 1510));
    s.handle_datagram(foreign, &frame_bytes(1, &[1], 0, Version::V4_1), MS);
    s.handle_datagram(foreign, &info(Version::V3_0), MS);
    assert!(events(&mut s).is_empty());
    assert_eq!(s.stats().foreign_datagrams, 2);
    assert_eq!(s.stats().version, Some(Version::V4_1));
    let other_port = SocketAddr::from((Ipv4Addr::LOCALHOST, 40_000));
    s.handle_datagram(other_port, &frame_bytes(2, &[1], 0, Version::V4_1), MS);
    assert!(matches!(events(&mut s)[..], [ClientEvent::Frame(_)]));
    // Foreign datagrams do not keep the connection alive.
    for t in 1..=30u64 {
        s.handle_datagram(
            foreign,
            &frame_bytes(3, &[1], 0, Version::V4_1),
            t * 100 * MS,
        );
    }
    let _ = sent(&mut s, 3 * S);
    assert!(events(&mut s).contains(&ClientEvent::Disconnected));
}

#[test]
fn models_changed_bit_requests_model_definitions_once() {
    let mut s = connected(SessionConfig::new(Ipv4Addr::LOCALHOST), Version::V4_1);
    s.handle_datagram(
        server(),
        &frame_bytes(1, &[1], FrameParams::MODELS_CHANGED, Version::V4_1),
        MS,
    );
    s.handle_datagram(
        server(),
        &frame_bytes(2, &[1], FrameParams::MODELS_CHANGED, Version::V4_1),
        2 * MS,
    );
    let out = sent(&mut s, 3 * MS);
    assert_eq!(
        count(&out, |m| matches!(m, Message::RequestModelDef)),
        1,
        "{out:?}"
    );
    s.handle_datagram(
        server(),
        &modeldef(&[("uav1", 1), ("uav3", 3)], Version::V4_1),
        4 * MS,
    );
    let ev = events(&mut s);
    assert_eq!(ev.len(), 3);
    assert_eq!(
        ev[2],
        ClientEvent::ModelsUpdated {
            names: vec!["uav1".into(), "uav3".into()]
        }
    );
    assert_eq!(s.stats().modeldef_requests, 2);
}

#[test]
fn an_unknown_body_id_is_counted_omitted_and_requests_model_definitions() {
    let mut s = connected(SessionConfig::new(Ipv4Addr::LOCALHOST), Version::V4_1);
    s.handle_datagram(server(), &frame_bytes(1, &[1, 9, 2], 0, Version::V4_1), MS);
    let ev = events(&mut s);
    let [ClientEvent::Frame(f)] = &ev[..] else {
        panic!("{ev:?}")
    };
    let names: Vec<&str> = f.bodies.iter().map(|b| b.name.as_str()).collect();
    assert_eq!(names, ["uav1", "uav2"]);
    assert_eq!(s.stats().unnamed_body_frames, 1);
    assert!(matches!(
        sent(&mut s, 2 * MS)[..],
        [Message::RequestModelDef]
    ));
    s.handle_datagram(
        server(),
        &modeldef(&[("uav1", 1), ("uav2", 2), ("uav9", 9)], Version::V4_1),
        3 * MS,
    );
    s.handle_datagram(
        server(),
        &frame_bytes(2, &[1, 9, 2], 0, Version::V4_1),
        4 * MS,
    );
    let ev = events(&mut s);
    let Some(ClientEvent::Frame(f)) = ev.last() else {
        panic!("{ev:?}")
    };
    assert_eq!(f.bodies.len(), 3);
    assert_eq!(s.stats().unnamed_body_frames, 1);
}

#[test]
fn duplicates_stale_frames_and_gaps_are_counted() {
    let mut s = connected(SessionConfig::new(Ipv4Addr::LOCALHOST), Version::V3_1);
    for (i, n) in [10, 11, 11, 13, 12, 14, 20, 19, 21].into_iter().enumerate() {
        s.handle_datagram(
            server(),
            &frame_bytes(n, &[1], 0, Version::V3_1),
            i as u64 * MS,
        );
    }
    assert_eq!(emitted_frame_numbers(&mut s), [10, 11, 13, 14, 20, 21]);
    let st = s.stats();
    assert_eq!(st.duplicate_frames, 1);
    assert_eq!(st.out_of_order_frames, 2);
    assert_eq!(st.frame_gaps, 2); // 11 → 13, 14 → 20
    assert_eq!(st.frames_missed, 1 + 5);
    assert_eq!(st.frames_decoded, 9);
    assert_eq!(st.frames_emitted, 6);
    // A jump far back is a restart (looping playback), not a stale frame.
    s.handle_datagram(server(), &frame_bytes(1, &[1], 0, Version::V3_1), 20 * MS);
    s.handle_datagram(
        server(),
        &frame_bytes(21 - FRAME_NUMBER_RESTART_WINDOW - 5, &[1], 0, Version::V3_1),
        21 * MS,
    );
    assert_eq!(s.stats().out_of_order_frames, 3); // 1 is 20 behind 21
    assert_eq!(s.stats().frame_number_restarts, 1); // −984 is 1005 behind
    assert_eq!(
        s.stats().last_frame_number,
        Some(21 - FRAME_NUMBER_RESTART_WINDOW - 5)
    );
}

#[test]
fn poses_are_converted_to_z_up_and_latency_comes_from_the_ticks() {
    let mut s = connected(SessionConfig::new(Ipv4Addr::LOCALHOST), Version::V4_1);
    let mut f = worked_example_frame();
    f.rigid_bodies[1].id = 2;
    s.handle_datagram(
        server(),
        &encode(&Message::FrameOfData(f), Version::V4_1),
        123 * MS,
    );
    let ev = events(&mut s);
    let [ClientEvent::Frame(frame)] = &ev[..] else {
        panic!("{ev:?}")
    };
    assert_eq!(frame.frame_number, 1234);
    assert_eq!(frame.received_ns, 123 * MS);
    assert_eq!(frame.server_timestamp_s, 10.275);
    // (102 750 000 − 102 710 000) ticks / 10 MHz.
    assert!((frame.latency_s.unwrap() - 0.004).abs() < 1e-12);
    let b = &frame.bodies[0];
    assert_eq!(b.name, "uav1");
    // Motive (0.5, 1.25, −0.75), Y up → (0.5, 0.75, 1.25), Z up.
    assert_eq!(b.pose.position_in_world_m, Point3::new(0.5, 0.75, 1.25));
    // 90° about Motive's +y (up) is 90° about +z (up).
    let (roll, pitch, yaw) = b.pose.world_from_body.euler_angles();
    assert!(roll.abs() < 1e-6 && pitch.abs() < 1e-6, "{roll} {pitch}");
    assert!((yaw - std::f64::consts::FRAC_PI_2).abs() < 1e-6, "{yaw}");
    assert!((b.mean_error_m - 0.0002).abs() < 1e-9);
    assert!(b.tracking_valid && !frame.bodies[1].tracking_valid);

    let z_up = SessionConfig {
        up_axis: UpAxis::Z,
        ..SessionConfig::new(Ipv4Addr::LOCALHOST)
    };
    let mut s = connected(z_up, Version::V4_1);
    s.handle_datagram(server(), &frame_bytes(1, &[1], 0, Version::V4_1), MS);
    let ev = events(&mut s);
    let [ClientEvent::Frame(frame)] = &ev[..] else {
        panic!("{ev:?}")
    };
    assert_eq!(
        frame.bodies[0].pose.position_in_world_m,
        Point3::new(0.5, 1.25, -0.75)
    );
}

#[test]
fn a_zero_quaternion_omits_the_body_and_is_counted() {
    let mut s = connected(SessionConfig::new(Ipv4Addr::LOCALHOST), Version::V4_1);
    let mut f = worked_example_frame();
    f.rigid_bodies[0].orientation_xyzw = [0.0; 4];
    s.handle_datagram(
        server(),
        &encode(&Message::FrameOfData(f), Version::V4_1),
        MS,
    );
    let ev = events(&mut s);
    let [ClientEvent::Frame(frame)] = &ev[..] else {
        panic!("{ev:?}")
    };
    assert_eq!(frame.bodies.len(), 1);
    assert_eq!(s.stats().invalid_orientations, 1);
}

#[test]
fn decode_errors_are_counted_by_kind_and_the_session_goes_on() {
    let mut s = connected(SessionConfig::new(Ipv4Addr::LOCALHOST), Version::V4_1);
    let good = frame_bytes(1, &[1], 0, Version::V4_1);
    s.handle_datagram(server(), &good[..3], MS);
    s.handle_datagram(server(), &good[..100], MS);
    let mut bad_tag = good.clone();
    let n = bad_tag.len();
    bad_tag[n - 4] = 7;
    s.handle_datagram(server(), &bad_tag, MS);
    s.handle_datagram(server(), &[], MS);
    s.handle_datagram(server(), &good, MS);
    let st = s.stats();
    assert_eq!(st.decode_errors.too_short, 2);
    assert_eq!(st.decode_errors.length_mismatch, 1);
    assert_eq!(st.decode_errors.bad_end_tag, 1);
    assert_eq!(st.decode_errors.total(), 4);
    assert_eq!(st.frames_emitted, 1);
}

#[test]
fn frames_before_server_info_are_counted_not_decoded() {
    let mut s = Session::new(SessionConfig::new(Ipv4Addr::LOCALHOST), 0);
    s.handle_datagram(server(), &frame_bytes(1, &[1], 0, Version::V4_1), MS);
    assert_eq!(s.stats().frames_before_connect, 1);
    assert!(events(&mut s).is_empty());
}

#[test]
fn a_requested_bitstream_is_asked_for_and_used_once_accepted() {
    let config = SessionConfig {
        requested_bitstream: Some(Version::V3_1),
        ..SessionConfig::new(Ipv4Addr::LOCALHOST)
    };
    let mut s = Session::new(config, 0);
    let _ = sent(&mut s, 0);
    s.handle_datagram(server(), &info(Version::V4_1), MS);
    let out = sent(&mut s, MS);
    assert_eq!(out, vec![Message::Request("Bitstream,3.1".into())]);
    s.handle_datagram(
        server(),
        &encode(&Message::Response(Response::Status(0)), Version::V4_1),
        2 * MS,
    );
    assert_eq!(s.stats().version, Some(Version::V3_1));
    assert!(matches!(
        sent(&mut s, 2 * MS)[..],
        [Message::RequestModelDef]
    ));
    s.handle_datagram(server(), &modeldef(&[("uav1", 1)], Version::V3_1), 3 * MS);
    s.handle_datagram(server(), &frame_bytes(1, &[1], 0, Version::V3_1), 4 * MS);
    assert!(matches!(events(&mut s).last(), Some(ClientEvent::Frame(_))));
}

#[test]
fn random_datagrams_before_the_first_frame_do_not_take_the_frame_port() {
    use rand::{Rng, SeedableRng};
    let mut s = connected(SessionConfig::new(Ipv4Addr::LOCALHOST), Version::V4_1);
    let attacker = SocketAddr::from((Ipv4Addr::LOCALHOST, 40_002));
    // Before the server's first frame: random bytes with a frame's message id do not decode as
    // a frame, so they pin nothing and are dropped as foreign.
    let mut rng = rand_pcg::Pcg64::seed_from_u64(14);
    for _ in 0..1000 {
        let len = rng.random_range(2..300);
        let mut bytes: Vec<u8> = (0..len).map(|_| rng.random()).collect();
        bytes[..2].copy_from_slice(&7u16.to_le_bytes());
        s.handle_datagram(attacker, &bytes, 30 * MS);
    }
    assert_eq!(s.stats().foreign_port_datagrams, 1000);
    assert_eq!(s.stats().decode_errors.total(), 0);
    // A forged frame that decodes pins the attacker's port, until the server's own frame from
    // the command port takes it back.
    s.handle_datagram(
        attacker,
        &frame_bytes(1, &[1, 2], 0, Version::V4_1),
        31 * MS,
    );
    s.handle_datagram(
        server(),
        &frame_bytes(2, &[1, 2], 0, Version::V4_1),
        32 * MS,
    );
    s.handle_datagram(
        attacker,
        &frame_bytes(3, &[1, 2], 0, Version::V4_1),
        33 * MS,
    );
    assert_eq!(s.stats().foreign_port_datagrams, 1001);
    s.handle_datagram(
        server(),
        &frame_bytes(3, &[1, 2], 0, Version::V4_1),
        34 * MS,
    );
    assert_eq!(emitted_frame_numbers(&mut s), [1, 2, 3]);
}

#[test]
fn a_spoofed_server_info_and_100_000_random_datagrams_from_another_port_change_nothing() {
    use rand::{Rng, SeedableRng};
    let mut s = connected(SessionConfig::new(Ipv4Addr::LOCALHOST), Version::V4_1);
    // Frames come from the server's data-sending port; the first pins it.
    let frames_from = SocketAddr::from((Ipv4Addr::LOCALHOST, 1510));
    s.handle_datagram(
        frames_from,
        &frame_bytes(1, &[1, 2], 0, Version::V4_1),
        30 * MS,
    );
    assert!(matches!(events(&mut s)[..], [ClientEvent::Frame(_)]));
    let attacker = SocketAddr::from((Ipv4Addr::LOCALHOST, 40_001));
    // A NAT_SERVERINFO announcing bitstream 3.0, from the server's IP but another port.
    s.handle_datagram(attacker, &info(Version::V3_0), 31 * MS);
    // One from the command port that contradicts the session (another bitstream): ignored.
    s.handle_datagram(server(), &info(Version::V3_0), 32 * MS);
    assert_eq!(s.stats().version, Some(Version::V4_1));
    assert_eq!(s.stats().contradicting_server_info, 1);
    // 100 000 random datagrams, a tenth of them with a frame's message id.
    let mut rng = rand_pcg::Pcg64::seed_from_u64(13);
    for k in 0..100_000u64 {
        let len = rng.random_range(0..600);
        let mut bytes: Vec<u8> = (0..len).map(|_| rng.random()).collect();
        if k % 10 == 0 && bytes.len() >= 2 {
            bytes[..2].copy_from_slice(&7u16.to_le_bytes());
        }
        s.handle_datagram(attacker, &bytes, 33 * MS);
    }
    assert!(events(&mut s).is_empty());
    let stats = s.stats().clone();
    assert_eq!(stats.foreign_port_datagrams, 100_001);
    assert_eq!(stats.decode_errors.total(), 0);
    assert_eq!(stats.connects, 1);
    // The server's frames go on decoding with the session's bitstream.
    s.handle_datagram(
        frames_from,
        &frame_bytes(2, &[1, 2], 0, Version::V4_1),
        40 * MS,
    );
    assert!(matches!(&events(&mut s)[..], [ClientEvent::Frame(f)] if f.frame_number == 2));
    // After a reconnect, a new server (another version) is taken.
    let _ = sent(&mut s, 3 * S);
    assert!(events(&mut s).contains(&ClientEvent::Disconnected));
    s.handle_datagram(server(), &info(Version::V3_0), 3 * S + MS);
    assert_eq!(s.stats().version, Some(Version::V3_0));
}
