//! End to end over 127.0.0.1: `NatNetClient` ↔ `EmulatorServer`, every test bounded by
//! `tokio::time::timeout` and on ephemeral ports.
//!
//! Multicast on loopback needs the group to be deliverable on `lo` (joined on 127.0.0.1, sent
//! with `IP_MULTICAST_IF` = 127.0.0.1 and loop on). `multicast_available` probes that with plain
//! sockets first: if the machine cannot, the multicast tests fail with the reason, unless
//! `QUADTWIN_SKIP_MULTICAST=1` is set, in which case they print why and return.

use std::net::{Ipv4Addr, SocketAddrV4, UdpSocket as StdUdpSocket};
use std::time::Duration;

use nalgebra::{Point3, UnitQuaternion, Vector3};
use quadtwin_ingest::frame_convention::z_up_to_y_up;
use quadtwin_ingest::natnet::*;
use tokio::time::timeout;

const GROUP: Ipv4Addr = DEFAULT_MULTICAST_GROUP;
const BODIES: [(&str, i32); 3] = [("uav1", 1), ("uav2", 2), ("uav3", 3)];

fn bodies() -> Vec<RigidBodyDescription> {
    BODIES
        .iter()
        .map(|(n, id)| RigidBodyDescription::new(*n, *id))
        .collect()
}

/// A multicast data port for one test, held (with `SO_REUSEADDR`, so the client can bind it
/// too) until the returned socket is dropped: tests running at the same time cannot pick the
/// same port and see each other's frames.
fn reserve_data_port() -> (socket2::Socket, u16) {
    use socket2::{Domain, Protocol, Socket, Type};
    let socket = Socket::new(Domain::IPV4, Type::DGRAM, Some(Protocol::UDP)).unwrap();
    socket.set_reuse_address(true).unwrap();
    socket
        .bind(&SocketAddrV4::new(Ipv4Addr::UNSPECIFIED, 0).into())
        .unwrap();
    let port = socket.local_addr().unwrap().as_socket().unwrap().port();
    (socket, port)
}

/// A UDP port that was free a moment ago (for the multicast probe).
fn free_port() -> u16 {
    StdUdpSocket::bind("0.0.0.0:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// The Z-up truth of body `id` in frame `n`.
fn truth(n: i32, id: i32) -> (Point3<f64>, UnitQuaternion<f64>) {
    let t = f64::from(n) / 240.0;
    let p = Point3::new(f64::from(id) + t.cos(), t.sin(), 1.0 + 0.1 * f64::from(id));
    let q = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), t)
        * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), 0.2);
    (p, q)
}

/// Frame `n` as Motive (Y up) streams the truth.
fn motive_frame(n: i32) -> FrameOfData {
    let rigid_bodies = BODIES
        .iter()
        .map(|&(_, id)| {
            let (p, q) = truth(n, id);
            let (p, q) = z_up_to_y_up(p, q);
            RigidBody {
                id,
                position: [p.x as f32, p.y as f32, p.z as f32],
                orientation_xyzw: [q.i as f32, q.j as f32, q.k as f32, q.w as f32],
                mean_error_m: 0.0001,
                tracking_valid: true,
            }
        })
        .collect();
    let ticks = 10_000_000 + u64::try_from(n).unwrap() * 41_667;
    FrameOfData {
        frame_number: n,
        rigid_bodies,
        timestamp_s: f64::from(n) / 240.0,
        camera_mid_exposure_ticks: ticks,
        camera_data_received_ticks: ticks + 10_000,
        transmit_ticks: ticks + 30_000,
        ..FrameOfData::default()
    }
}

/// Whether 239.255.42.99 sent on 127.0.0.1 reaches a socket that joined it on 127.0.0.1.
fn multicast_available() -> Result<(), String> {
    use socket2::{Domain, Protocol, Socket, Type};
    let port = free_port();
    let rx =
        Socket::new(Domain::IPV4, Type::DGRAM, Some(Protocol::UDP)).map_err(|e| e.to_string())?;
    rx.set_reuse_address(true).map_err(|e| e.to_string())?;
    rx.bind(&SocketAddrV4::new(Ipv4Addr::UNSPECIFIED, port).into())
        .map_err(|e| format!("bind 0.0.0.0:{port}: {e}"))?;
    rx.join_multicast_v4(&GROUP, &Ipv4Addr::LOCALHOST)
        .map_err(|e| format!("IP_ADD_MEMBERSHIP {GROUP} on 127.0.0.1: {e}"))?;
    rx.set_read_timeout(Some(Duration::from_millis(500)))
        .map_err(|e| e.to_string())?;
    let tx =
        Socket::new(Domain::IPV4, Type::DGRAM, Some(Protocol::UDP)).map_err(|e| e.to_string())?;
    tx.set_multicast_loop_v4(true).map_err(|e| e.to_string())?;
    tx.set_multicast_if_v4(&Ipv4Addr::LOCALHOST)
        .map_err(|e| format!("IP_MULTICAST_IF 127.0.0.1: {e}"))?;
    tx.send_to(b"probe", &SocketAddrV4::new(GROUP, port).into())
        .map_err(|e| {
            format!("send to {GROUP}:{port} via 127.0.0.1: {e} (no multicast route on lo?)")
        })?;
    let rx: StdUdpSocket = rx.into();
    let mut buf = [0u8; 16];
    match rx.recv_from(&mut buf) {
        Ok((5, _)) => Ok(()),
        Ok((n, _)) => Err(format!("probe came back with {n} bytes")),
        Err(e) => Err(format!(
            "probe sent to {GROUP}:{port} via 127.0.0.1 never arrived: {e}"
        )),
    }
}

/// Returns false (after saying why) if the multicast tests must not run.
fn require_multicast() -> bool {
    match multicast_available() {
        Ok(()) => true,
        Err(reason) if std::env::var_os("QUADTWIN_SKIP_MULTICAST").is_some() => {
            eprintln!(
                "NOT RUN (QUADTWIN_SKIP_MULTICAST set): multicast on loopback unavailable: {reason}"
            );
            false
        }
        Err(reason) => panic!(
            "multicast on loopback is unavailable on this machine: {reason}. \
             Set QUADTWIN_SKIP_MULTICAST=1 to skip the multicast tests knowingly."
        ),
    }
}

struct Run {
    frames: Vec<LiveFrame>,
    client: ClientStats,
    server: ServerStats,
}

/// Waits for Connected and ModelsUpdated.
async fn wait_ready(client: &mut NatNetClient) {
    let mut connected = false;
    loop {
        match timeout(Duration::from_secs(5), client.next_event()).await {
            Ok(Ok(ClientEvent::Connected { .. })) => connected = true,
            Ok(Ok(ClientEvent::ModelsUpdated { names })) if connected => {
                assert_eq!(names, ["uav1", "uav2", "uav3"]);
                return;
            }
            Ok(Ok(other)) => panic!("unexpected before the models: {other:?}"),
            Ok(Err(e)) => panic!("client error: {e}"),
            Err(_) => panic!("no SERVERINFO + MODELDEF within 5 s: {:?}", client.stats()),
        }
    }
}

/// Streams `n` frames at ~1 kHz from a server of `version`/`transport` with `faults` to a
/// client, then drains the client until 300 ms of quiet.
async fn stream(version: Version, multicast: bool, faults: PacketFaults, n: i32) -> Run {
    let (_reservation, data_port) = reserve_data_port();
    let server_transport = if multicast {
        ServerTransport::Multicast {
            group: GROUP,
            data_port,
            interface: Ipv4Addr::LOCALHOST,
        }
    } else {
        ServerTransport::Unicast
    };
    let mut server = EmulatorServer::bind(
        ServerConfig {
            version,
            transport: server_transport,
            faults,
            ..ServerConfig::default()
        },
        bodies(),
    )
    .await
    .unwrap();
    let addr = server.local_command_addr().unwrap();
    let config = ClientConfig {
        command_port: addr.port(),
        transport: if multicast {
            Transport::Multicast {
                group: GROUP,
                data_port,
            }
        } else {
            Transport::Unicast
        },
        ..ClientConfig::new(Ipv4Addr::LOCALHOST)
    };
    let mut client = NatNetClient::start(config).await.unwrap();
    wait_ready(&mut client).await;
    assert_eq!(client.stats().version, Some(version));

    let (done_tx, mut done_rx) = tokio::sync::oneshot::channel::<()>();
    let receiver = tokio::spawn(async move {
        let mut frames = Vec::new();
        let mut sender_done = false;
        loop {
            let wait = if sender_done {
                Duration::from_millis(300)
            } else {
                Duration::from_secs(10)
            };
            tokio::select! {
                r = timeout(wait, client.next_event()) => match r {
                    Ok(Ok(ClientEvent::Frame(f))) => frames.push(f),
                    Ok(Ok(ClientEvent::ModelsUpdated { .. } | ClientEvent::Connected { .. })) => {}
                    Ok(Ok(ClientEvent::Disconnected)) => panic!("disconnected while streaming"),
                    Ok(Err(e)) => panic!("client error: {e}"),
                    Err(_) => break,
                },
                _ = &mut done_rx, if !sender_done => sender_done = true,
            }
        }
        (frames, client.stats())
    });
    for i in 1..=n {
        server.send_frame(motive_frame(i)).await.unwrap();
        tokio::time::sleep(Duration::from_millis(1)).await;
    }
    server.flush().await.unwrap();
    done_tx.send(()).unwrap();
    let (frames, client) = timeout(Duration::from_secs(30), receiver)
        .await
        .unwrap()
        .unwrap();
    Run {
        frames,
        client,
        server: server.stats(),
    }
}

/// Every frame arrived, in order, once, with the poses converted back to the Z-up truth.
fn assert_clean(run: &Run, n: i32) {
    let numbers: Vec<i32> = run.frames.iter().map(|f| f.frame_number).collect();
    assert_eq!(numbers, (1..=n).collect::<Vec<_>>(), "{:?}", run.client);
    for f in &run.frames {
        assert_eq!(f.bodies.len(), 3);
        assert!((f.latency_s.unwrap() - 0.003).abs() < 1e-9);
        for b in &f.bodies {
            let (p, q) = truth(f.frame_number, b.id);
            assert!(
                (b.pose.position_in_world_m - p).norm() < 1e-5,
                "{b:?} vs {p}"
            );
            assert!(b.pose.world_from_body.angle_to(&q) < 1e-5);
            assert_eq!(b.name, format!("uav{}", b.id));
        }
    }
    assert_eq!(run.client.decode_errors.total(), 0);
    assert_eq!(run.client.frames_emitted, u64::try_from(n).unwrap());
    assert_eq!(run.server.frame_datagrams_sent, u64::try_from(n).unwrap());
}

/// Counts balance: every datagram sent was decoded or counted as an error, every decoded frame
/// was emitted or counted as a duplicate / stale, and every frame not lost, cut or garbled
/// came through once.
fn assert_counts_balance(run: &Run, n: i32) {
    let (c, s) = (&run.client, &run.server);
    assert_eq!(s.frames, u64::try_from(n).unwrap());
    assert_eq!(
        c.frames_decoded + c.decode_errors.total() + c.ignored_messages,
        s.frame_datagrams_sent,
        "client {c:?}\nserver {s:?}"
    );
    assert_eq!(s.frame_datagrams_sent, s.frames - s.dropped + s.duplicated);
    assert_eq!(
        c.frames_emitted + c.duplicate_frames + c.out_of_order_frames,
        c.frames_decoded
    );
    assert_eq!(
        c.duplicate_frames, s.duplicated,
        "client {c:?}\nserver {s:?}"
    );
    assert_eq!(
        c.frames_emitted + c.out_of_order_frames,
        s.frames - s.dropped - s.truncated - s.garbage,
        "client {c:?}\nserver {s:?}"
    );
    assert_eq!(c.frames_emitted, run.frames.len() as u64);
    assert!(
        run.frames
            .windows(2)
            .all(|w| w[0].frame_number < w[1].frame_number)
    );
}

fn faults(seed: u64) -> PacketFaults {
    PacketFaults {
        loss: 0.05,
        duplicate: 0.05,
        reorder: 0.05,
        truncate: 0.05,
        garbage: 0.05,
        seed,
    }
}

#[tokio::test]
async fn unicast_3_1_streams_every_frame() {
    let run = stream(Version::V3_1, false, PacketFaults::default(), 200).await;
    assert_clean(&run, 200);
    assert!(run.client.keepalives_sent <= 2);
}

#[tokio::test]
async fn unicast_4_1_streams_every_frame() {
    let run = stream(Version::V4_1, false, PacketFaults::default(), 200).await;
    assert_clean(&run, 200);
}

#[tokio::test]
async fn multicast_3_1_streams_every_frame() {
    if !require_multicast() {
        return;
    }
    let run = stream(Version::V3_1, true, PacketFaults::default(), 200).await;
    assert_clean(&run, 200);
    assert_eq!(run.client.keepalives_sent, 0);
}

#[tokio::test]
async fn multicast_4_1_streams_every_frame() {
    if !require_multicast() {
        return;
    }
    let run = stream(Version::V4_1, true, PacketFaults::default(), 200).await;
    assert_clean(&run, 200);
}

#[tokio::test]
async fn unicast_4_1_with_packet_faults_counts_balance() {
    let run = stream(Version::V4_1, false, faults(7), 400).await;
    let s = &run.server;
    assert!(
        s.dropped > 0 && s.duplicated > 0 && s.reordered > 0 && s.truncated > 0 && s.garbage > 0,
        "{s:?}"
    );
    assert_counts_balance(&run, 400);
    assert!(run.client.out_of_order_frames > 0 && run.client.frame_gaps > 0);
}

#[tokio::test]
async fn unicast_3_1_with_packet_faults_counts_balance() {
    let run = stream(Version::V3_1, false, faults(11), 400).await;
    assert_counts_balance(&run, 400);
}

#[tokio::test]
async fn multicast_4_1_with_packet_faults_counts_balance() {
    if !require_multicast() {
        return;
    }
    let run = stream(Version::V4_1, true, faults(3), 400).await;
    assert_counts_balance(&run, 400);
}

#[tokio::test]
async fn client_reconnects_when_the_server_restarts_and_sees_new_models() {
    let mut server = EmulatorServer::bind(ServerConfig::default(), bodies())
        .await
        .unwrap();
    let addr = server.local_command_addr().unwrap();
    let config = ClientConfig {
        command_port: addr.port(),
        reconnect_timeout_s: 0.3,
        keepalive_interval_s: 0.1,
        ..ClientConfig::new(Ipv4Addr::LOCALHOST)
    };
    let mut client = NatNetClient::start(config).await.unwrap();
    wait_ready(&mut client).await;
    server.send_frame(motive_frame(1)).await.unwrap();
    let ev = timeout(Duration::from_secs(5), client.next_event())
        .await
        .unwrap()
        .unwrap();
    assert!(
        matches!(ev, ClientEvent::Frame(ref f) if f.frame_number == 1),
        "{ev:?}"
    );

    drop(server);
    let ev = timeout(Duration::from_secs(5), client.next_event())
        .await
        .unwrap()
        .unwrap();
    assert_eq!(ev, ClientEvent::Disconnected);

    // A new server on the same port, with one more body.
    let mut server = loop {
        let config = ServerConfig {
            command_port: addr.port(),
            ..ServerConfig::default()
        };
        let mut more = bodies();
        more.push(RigidBodyDescription::new("uav4", 4));
        match EmulatorServer::bind(config, more).await {
            Ok(s) => break s,
            Err(_) => tokio::time::sleep(Duration::from_millis(20)).await,
        }
    };
    let mut names = None;
    while names.is_none() {
        match timeout(Duration::from_secs(5), client.next_event())
            .await
            .unwrap()
            .unwrap()
        {
            ClientEvent::Connected { .. } => {}
            ClientEvent::ModelsUpdated { names: n } => names = Some(n),
            other => panic!("{other:?}"),
        }
    }
    assert_eq!(names.unwrap(), ["uav1", "uav2", "uav3", "uav4"]);
    server.send_frame(motive_frame(1)).await.unwrap();
    let ev = timeout(Duration::from_secs(5), client.next_event())
        .await
        .unwrap()
        .unwrap();
    assert!(
        matches!(ev, ClientEvent::Frame(ref f) if f.frame_number == 1),
        "{ev:?}"
    );
    let stats = client.stats();
    assert_eq!((stats.connects, stats.disconnects), (2, 1));
    assert!(stats.keepalives_sent > 0);
}

#[tokio::test]
async fn changing_the_model_list_sets_the_bit_and_the_client_learns_the_new_names() {
    let mut server = EmulatorServer::bind(ServerConfig::default(), bodies())
        .await
        .unwrap();
    let addr = server.local_command_addr().unwrap();
    let config = ClientConfig {
        command_port: addr.port(),
        ..ClientConfig::new(Ipv4Addr::LOCALHOST)
    };
    let mut client = NatNetClient::start(config).await.unwrap();
    wait_ready(&mut client).await;
    server.set_bodies(vec![RigidBodyDescription::new("leader", 1)]);
    server.send_frame(motive_frame(1)).await.unwrap();
    let mut saw_frame = false;
    loop {
        match timeout(Duration::from_secs(5), client.next_event())
            .await
            .unwrap()
            .unwrap()
        {
            ClientEvent::Frame(f) => {
                saw_frame = true;
                assert_eq!(f.bodies[0].name, "uav1"); // decoded before the new definitions
            }
            ClientEvent::ModelsUpdated { names } => {
                assert_eq!(names, ["leader"]);
                break;
            }
            other => panic!("{other:?}"),
        }
    }
    assert!(saw_frame);
    server.send_frame(motive_frame(2)).await.unwrap();
    let ClientEvent::Frame(f) = timeout(Duration::from_secs(5), client.next_event())
        .await
        .unwrap()
        .unwrap()
    else {
        panic!()
    };
    assert_eq!(f.bodies.len(), 1);
    assert_eq!(f.bodies[0].name, "leader");
    assert_eq!(client.stats().unnamed_body_frames, 1);
}

#[tokio::test]
async fn the_emulator_answers_requests() {
    let server = EmulatorServer::bind(ServerConfig::default(), bodies())
        .await
        .unwrap();
    let addr = server.local_command_addr().unwrap();
    let socket = tokio::net::UdpSocket::bind("127.0.0.1:0").await.unwrap();
    let mut buf = vec![0u8; 65_536];
    let mut ask = async |m: Message| {
        socket
            .send_to(&encode(&m, Version::V4_1), addr)
            .await
            .unwrap();
        let (n, _) = timeout(Duration::from_secs(5), socket.recv_from(&mut buf))
            .await
            .unwrap()
            .unwrap();
        parse(&buf[..n], Version::V4_1).unwrap()
    };
    let Message::ServerInfo(info) = ask(Message::Connect(ConnectRequest::default())).await else {
        panic!()
    };
    assert_eq!(info.bitstream(), Version::V4_1);
    assert_eq!(info.clock_hz, Some(10_000_000));
    let Message::Response(r) = ask(Message::Request("FrameRate".into())).await else {
        panic!()
    };
    assert_eq!(r.value_f32(), Some(240.0));
    let Message::Response(r) = ask(Message::Request("UnitsToMillimeters".into())).await else {
        panic!()
    };
    assert_eq!(r.value_f32(), Some(1000.0));
    assert_eq!(
        ask(Message::Request("Bitstream".into())).await,
        Message::Response(Response::Text("Bitstream,4.1".into()))
    );
    assert_eq!(
        ask(Message::Request("Bitstream,3.1".into())).await,
        Message::Response(Response::Status(0))
    );
    assert_eq!(
        ask(Message::Request("Bitstream".into())).await,
        Message::Response(Response::Text("Bitstream,3.1".into()))
    );
    assert_eq!(
        ask(Message::Request("Bitstream,2.5".into())).await,
        Message::Response(Response::Status(1))
    );
    assert_eq!(
        ask(Message::Request("Fly".into())).await,
        Message::UnrecognizedRequest
    );
    // Model definitions now come as 3.1 to this client.
    socket
        .send_to(&encode(&Message::RequestModelDef, Version::V4_1), addr)
        .await
        .unwrap();
    let (n, _) = timeout(Duration::from_secs(5), socket.recv_from(&mut buf))
        .await
        .unwrap()
        .unwrap();
    let Message::ModelDef(defs) = parse(&buf[..n], Version::V3_1).unwrap() else {
        panic!()
    };
    assert_eq!(defs.rigid_bodies().count(), 3);
    assert_eq!(server.client_count(), 1);
}

#[tokio::test]
async fn client_asks_for_another_bitstream_and_decodes_it() {
    let mut server = EmulatorServer::bind(ServerConfig::default(), bodies())
        .await
        .unwrap();
    let addr = server.local_command_addr().unwrap();
    let config = ClientConfig {
        command_port: addr.port(),
        requested_bitstream: Some(Version::V3_1),
        ..ClientConfig::new(Ipv4Addr::LOCALHOST)
    };
    let mut client = NatNetClient::start(config).await.unwrap();
    wait_ready(&mut client).await;
    assert_eq!(client.stats().version, Some(Version::V3_1));
    server.send_frame(motive_frame(9)).await.unwrap();
    let ev = timeout(Duration::from_secs(5), client.next_event())
        .await
        .unwrap()
        .unwrap();
    assert!(
        matches!(ev, ClientEvent::Frame(ref f) if f.frame_number == 9 && f.bodies.len() == 3),
        "{ev:?}"
    );
}

#[tokio::test]
async fn bad_fault_probabilities_are_refused() {
    let config = ServerConfig {
        faults: PacketFaults {
            loss: 0.7,
            garbage: 0.5,
            ..PacketFaults::default()
        },
        ..ServerConfig::default()
    };
    assert!(EmulatorServer::bind(config, bodies()).await.is_err());
}

/// The live engine spawns the client and the emulator on tokio tasks.
#[test]
fn client_server_and_their_futures_are_send() {
    fn send<T: Send>(_: &T) {}
    fn send_type<T: Send + 'static>() {}
    send_type::<NatNetClient>();
    send_type::<EmulatorServer>();
    send_type::<ClientStats>();
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    rt.block_on(async {
        let mut server = EmulatorServer::bind(ServerConfig::default(), bodies())
            .await
            .unwrap();
        let config = ClientConfig {
            command_port: server.local_command_addr().unwrap().port(),
            ..ClientConfig::new(Ipv4Addr::LOCALHOST)
        };
        let mut client = NatNetClient::start(config).await.unwrap();
        send(&client.next_event());
        send(&server.send_frame(FrameOfData::default()));
    });
}
