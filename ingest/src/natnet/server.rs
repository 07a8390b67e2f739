//! [`EmulatorServer`]: the network side of a Motive emulator, for tests and demos without a
//! mocap system.
//!
//! It answers commands on its command socket in a spawned tokio task (NAT_CONNECT →
//! NAT_SERVERINFO, NAT_REQUEST_MODELDEF → NAT_MODELDEF, the `NAT_REQUEST` commands below,
//! NAT_KEEPALIVE silently, anything else → NAT_UNRECOGNIZED_REQUEST) and sends the frames it
//! is given with [`EmulatorServer::send_frame`]: in unicast to every client that connected and
//! was heard from within [`UNICAST_CLIENT_TIMEOUT`], from the command socket; in multicast to
//! the group, with multicast loop on and `IP_MULTICAST_IF` set to the configured interface.
//!
//! Commands: `FrameRate` → `f32` [`ServerConfig::frame_rate_hz`]; `UnitsToMillimeters` →
//! `f32` 1000; `Bitstream` → text `Bitstream,M.m` (that client's version); `Bitstream,M.m` →
//! status 0 and, in unicast with a server version ≥ 4.0 and a supported target, that client's
//! frames and model definitions from then on use M.m; status 1 otherwise; `TimelinePlay`,
//! `TimelineStop`, `SubscribeToData…`, `SubscribeByID…` → status 0 (no effect).
//!
//! [`PacketFaults`] are applied per outgoing frame datagram with a seeded RNG, at most one
//! fault per frame: drop it, send it twice, hold it back and send it after the next frame,
//! cut it to a random shorter length, or replace it with random bytes of the same length.

use std::net::{Ipv4Addr, SocketAddr, SocketAddrV4};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use rand::{Rng, RngCore, SeedableRng};
use rand_pcg::Pcg64;
use socket2::{Domain, Protocol, Socket, Type};
use tokio::net::UdpSocket;
use tokio::task::JoinHandle;

use super::encode::try_encode;
use super::message::{
    FrameOfData, FrameParams, Message, ModelDefinitions, Response, RigidBodyDescription,
    ServerInfo, Version,
};
use super::parse::parse;
use super::{DEFAULT_DATA_PORT, DEFAULT_MULTICAST_GROUP};
use crate::error::{IngestError, Result};

/// A unicast client that sent nothing (no keep-alive, no command) for this long gets no more
/// frames. Motive's own timeout is not documented (protocol notes §11.4).
pub const UNICAST_CLIENT_TIMEOUT: Duration = Duration::from_secs(5);

/// How the emulator sends frames.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ServerTransport {
    /// To each connected client's command socket.
    Unicast,
    /// To a multicast group.
    Multicast {
        /// The group (239.255.42.99 by default).
        group: Ipv4Addr,
        /// The data port (1511 by default).
        data_port: u16,
        /// The interface to send on (`IP_MULTICAST_IF`), e.g. 127.0.0.1.
        interface: Ipv4Addr,
    },
}

impl ServerTransport {
    /// Motive's default group and port, sent on loopback.
    pub const LOOPBACK_MULTICAST: ServerTransport = ServerTransport::Multicast {
        group: DEFAULT_MULTICAST_GROUP,
        data_port: DEFAULT_DATA_PORT,
        interface: Ipv4Addr::LOCALHOST,
    };
}

/// Probabilities of faults applied to outgoing frame datagrams. Each must be in [0, 1] and
/// their sum at most 1: one uniform draw per frame picks at most one fault.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PacketFaults {
    /// Drop the datagram.
    pub loss: f64,
    /// Send it twice.
    pub duplicate: f64,
    /// Hold it back and send it after the next frame's datagram.
    pub reorder: f64,
    /// Cut it to a random shorter length (0 to len − 1 bytes).
    pub truncate: f64,
    /// Replace it with random bytes of the same length.
    pub garbage: f64,
    /// Seed of the fault RNG.
    pub seed: u64,
}

impl PacketFaults {
    fn validate(&self) -> Result<()> {
        let ps = [
            self.loss,
            self.duplicate,
            self.reorder,
            self.truncate,
            self.garbage,
        ];
        if ps.iter().any(|p| !(0.0..=1.0).contains(p)) || ps.iter().sum::<f64>() > 1.0 + 1e-12 {
            return Err(IngestError::NatNetConfig(format!(
                "packet fault probabilities must be in [0, 1] and sum to at most 1: {self:?}"
            )));
        }
        Ok(())
    }
}

/// Configuration of an [`EmulatorServer`]. [`ServerConfig::default`]: 127.0.0.1, ephemeral
/// command port, bitstream 4.1, unicast, 10 MHz clock, 240 Hz, no faults.
#[derive(Debug, Clone, PartialEq)]
pub struct ServerConfig {
    /// Address to bind the command socket to.
    pub bind_ip: Ipv4Addr,
    /// Command port; 0 = ephemeral (tests).
    pub command_port: u16,
    /// Bitstream version to encode with (3.0 – 4.1).
    pub version: Version,
    /// Unicast or multicast frames.
    pub transport: ServerTransport,
    /// Tick frequency announced in NAT_SERVERINFO, Hz.
    pub clock_hz: u64,
    /// Frame rate returned for `FrameRate`, Hz.
    pub frame_rate_hz: f32,
    /// Faults applied to frame datagrams.
    pub faults: PacketFaults,
}

impl Default for ServerConfig {
    fn default() -> Self {
        ServerConfig {
            bind_ip: Ipv4Addr::LOCALHOST,
            command_port: 0,
            version: Version::V4_1,
            transport: ServerTransport::Unicast,
            clock_hz: 10_000_000,
            frame_rate_hz: 240.0,
            faults: PacketFaults::default(),
        }
    }
}

/// The emulator's counters. Faults and datagrams count per destination (one per live client in
/// unicast, the group in multicast); `frames` counts the calls of `send_frame`.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct ServerStats {
    /// Frames given to [`EmulatorServer::send_frame`].
    pub frames: u64,
    /// Frame datagrams put on the wire (per destination), garbage and truncated included.
    pub frame_datagrams_sent: u64,
    /// Frames dropped by the loss fault.
    pub dropped: u64,
    /// Frames sent twice.
    pub duplicated: u64,
    /// Frames held back and sent after the next one.
    pub reordered: u64,
    /// Frames cut short.
    pub truncated: u64,
    /// Frames replaced by random bytes.
    pub garbage: u64,
    /// Send errors.
    pub send_errors: u64,
    /// Command datagrams received.
    pub commands_received: u64,
    /// Command datagrams that did not decode.
    pub bad_commands: u64,
    /// NAT_CONNECT answered.
    pub connects: u64,
    /// NAT_MODELDEF sent.
    pub modeldefs_sent: u64,
    /// NAT_KEEPALIVE received.
    pub keepalives: u64,
    /// NAT_UNRECOGNIZED_REQUEST sent.
    pub unrecognized: u64,
}

#[derive(Debug, Clone)]
struct ClientEntry {
    addr: SocketAddr,
    version: Version,
    last_heard: Instant,
}

#[derive(Debug)]
struct Shared {
    config: ServerConfig,
    models: ModelDefinitions,
    clients: Vec<ClientEntry>,
    stats: ServerStats,
}

fn lock(shared: &Mutex<Shared>) -> MutexGuard<'_, Shared> {
    // A panic while holding the lock cannot leave the counters inconsistent in a way that
    // matters; keep serving.
    shared
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// The emulator's network side. Dropping it stops the command task.
#[derive(Debug)]
pub struct EmulatorServer {
    shared: Arc<Mutex<Shared>>,
    command: Arc<UdpSocket>,
    multicast: Option<(UdpSocket, SocketAddr)>,
    task: JoinHandle<()>,
    rng: Pcg64,
    /// A frame held back by the reorder fault: (destination, bytes).
    held: Vec<(SocketAddr, Vec<u8>)>,
    models_changed: bool,
}

impl Drop for EmulatorServer {
    fn drop(&mut self) {
        self.task.abort();
    }
}

impl EmulatorServer {
    /// Binds the command socket (and for multicast the sending socket) and starts answering
    /// commands. `bodies` are the rigid bodies of the model definitions. Must run inside a
    /// tokio runtime.
    pub async fn bind(config: ServerConfig, bodies: Vec<RigidBodyDescription>) -> Result<Self> {
        config.faults.validate()?;
        if !config.version.is_supported() {
            return Err(IngestError::NatNetConfig(format!(
                "bitstream {} is not supported (3.0 – 4.1)",
                config.version
            )));
        }
        let command =
            UdpSocket::bind(SocketAddrV4::new(config.bind_ip, config.command_port)).await?;
        let multicast = match config.transport {
            ServerTransport::Unicast => None,
            ServerTransport::Multicast {
                group,
                data_port,
                interface,
            } => {
                let socket = Socket::new(Domain::IPV4, Type::DGRAM, Some(Protocol::UDP))?;
                socket.set_multicast_loop_v4(true)?;
                socket.set_multicast_if_v4(&interface)?;
                socket.set_multicast_ttl_v4(1)?;
                socket.bind(&SocketAddrV4::new(interface, 0).into())?;
                socket.set_nonblocking(true)?;
                let dest = SocketAddr::V4(SocketAddrV4::new(group, data_port));
                Some((UdpSocket::from_std(socket.into())?, dest))
            }
        };
        let rng = Pcg64::seed_from_u64(config.faults.seed);
        let shared = Arc::new(Mutex::new(Shared {
            config,
            models: ModelDefinitions::from_rigid_bodies(bodies),
            clients: Vec::new(),
            stats: ServerStats::default(),
        }));
        let command = Arc::new(command);
        let task = tokio::spawn(serve_commands(Arc::clone(&command), Arc::clone(&shared)));
        Ok(EmulatorServer {
            shared,
            command,
            multicast,
            task,
            rng,
            held: Vec::new(),
            models_changed: false,
        })
    }

    /// The command socket's address (for a client's `server_ip` / `command_port`).
    pub fn local_command_addr(&self) -> Result<SocketAddr> {
        Ok(self.command.local_addr()?)
    }

    /// The counters so far.
    pub fn stats(&self) -> ServerStats {
        lock(&self.shared).stats.clone()
    }

    /// The unicast clients currently sent to.
    pub fn client_count(&self) -> usize {
        lock(&self.shared).clients.len()
    }

    /// Replaces the rigid bodies of the model definitions; the next frame has the "models
    /// changed" bit (0x02) set.
    pub fn set_bodies(&mut self, bodies: Vec<RigidBodyDescription>) {
        self.set_model_definitions(ModelDefinitions::from_rigid_bodies(bodies));
    }

    /// Replaces the whole model definitions; the next frame has the "models changed" bit set.
    pub fn set_model_definitions(&mut self, models: ModelDefinitions) {
        lock(&self.shared).models = models;
        self.models_changed = true;
    }

    /// Encodes `frame` with each destination's version and sends it (with the configured
    /// faults): unicast to every live client, multicast to the group. A frame with no client
    /// to go to is counted and not sent.
    pub async fn send_frame(&mut self, mut frame: FrameOfData) -> Result<()> {
        if std::mem::take(&mut self.models_changed) {
            frame.params = FrameParams(frame.params.0 | FrameParams::MODELS_CHANGED);
        }
        let (destinations, faults) = {
            let mut shared = lock(&self.shared);
            shared.stats.frames += 1;
            let now = Instant::now();
            shared
                .clients
                .retain(|c| now.duration_since(c.last_heard) < UNICAST_CLIENT_TIMEOUT);
            let destinations: Vec<(SocketAddr, Version)> = match &self.multicast {
                Some((_, group)) => vec![(*group, shared.config.version)],
                None => shared.clients.iter().map(|c| (c.addr, c.version)).collect(),
            };
            (destinations, shared.config.faults)
        };
        let message = Message::FrameOfData(frame);
        let held = std::mem::take(&mut self.held);
        let mut out: Vec<(SocketAddr, Vec<u8>)> = Vec::new();
        for (dest, version) in destinations {
            let bytes = try_encode(&message, version)?;
            out.extend(self.apply_fault(dest, bytes, &faults));
        }
        // Held-back datagrams go out after this frame's: they arrive late.
        out.extend(held);
        for (dest, bytes) in out {
            let sent = match &self.multicast {
                Some((socket, _)) => socket.send_to(&bytes, dest).await,
                None => self.command.send_to(&bytes, dest).await,
            };
            let mut shared = lock(&self.shared);
            match sent {
                Ok(_) => shared.stats.frame_datagrams_sent += 1,
                Err(_) => shared.stats.send_errors += 1,
            }
        }
        Ok(())
    }

    /// The datagrams to send now for one destination; a held-back one goes to `self.held`.
    fn apply_fault(
        &mut self,
        dest: SocketAddr,
        mut bytes: Vec<u8>,
        faults: &PacketFaults,
    ) -> Vec<(SocketAddr, Vec<u8>)> {
        let draw: f64 = self.rng.random();
        let mut threshold = 0.0;
        let mut pick = |p: f64| {
            threshold += p;
            draw < threshold
        };
        let mut shared = lock(&self.shared);
        if pick(faults.loss) {
            shared.stats.dropped += 1;
            Vec::new()
        } else if pick(faults.duplicate) {
            shared.stats.duplicated += 1;
            vec![(dest, bytes.clone()), (dest, bytes)]
        } else if pick(faults.reorder) {
            shared.stats.reordered += 1;
            self.held.push((dest, bytes));
            Vec::new()
        } else if pick(faults.truncate) {
            shared.stats.truncated += 1;
            let len = self.rng.random_range(0..bytes.len().max(1));
            bytes.truncate(len);
            vec![(dest, bytes)]
        } else if pick(faults.garbage) {
            shared.stats.garbage += 1;
            self.rng.fill_bytes(&mut bytes);
            vec![(dest, bytes)]
        } else {
            vec![(dest, bytes)]
        }
    }

    /// Sends the frames held back by the reorder fault now (e.g. at the end of a test).
    pub async fn flush(&mut self) -> Result<()> {
        for (dest, bytes) in std::mem::take(&mut self.held) {
            let sent = match &self.multicast {
                Some((socket, _)) => socket.send_to(&bytes, dest).await,
                None => self.command.send_to(&bytes, dest).await,
            };
            let mut shared = lock(&self.shared);
            match sent {
                Ok(_) => shared.stats.frame_datagrams_sent += 1,
                Err(_) => shared.stats.send_errors += 1,
            }
        }
        Ok(())
    }
}

fn server_info(config: &ServerConfig, version: Version) -> ServerInfo {
    let (multicast, data_port, group) = match config.transport {
        ServerTransport::Unicast => (false, 0, Ipv4Addr::UNSPECIFIED),
        ServerTransport::Multicast {
            group, data_port, ..
        } => (true, data_port, group),
    };
    ServerInfo {
        app_name: "quadtwin Motive emulator".to_owned(),
        app_version: [3, 1, 0, 0],
        natnet_version: [version.major, version.minor, 0, 0],
        clock_hz: Some(config.clock_hz),
        data_port,
        multicast,
        multicast_group: group,
    }
}

/// Parses `Bitstream,M.m`.
fn parse_bitstream_arg(arg: &str) -> Option<Version> {
    let (major, minor) = arg.trim().split_once('.')?;
    Some(Version::new(major.parse().ok()?, minor.parse().ok()?))
}

/// The reply to one command datagram (None = no reply).
fn answer(shared: &mut Shared, from: SocketAddr, datagram: &[u8]) -> Option<Message> {
    shared.stats.commands_received += 1;
    let unicast = matches!(shared.config.transport, ServerTransport::Unicast);
    let now = Instant::now();
    let server_version = shared.config.version;
    if let Some(c) = shared.clients.iter_mut().find(|c| c.addr == from) {
        c.last_heard = now;
    }
    let client_version = shared
        .clients
        .iter()
        .find(|c| c.addr == from)
        .map_or(server_version, |c| c.version);
    // Requests carry nothing version-dependent.
    let Ok(message) = parse(datagram, server_version) else {
        shared.stats.bad_commands += 1;
        return None;
    };
    match message {
        Message::Connect(_) => {
            shared.stats.connects += 1;
            if unicast && !shared.clients.iter().any(|c| c.addr == from) {
                shared.clients.push(ClientEntry {
                    addr: from,
                    version: server_version,
                    last_heard: now,
                });
            }
            Some(Message::ServerInfo(server_info(
                &shared.config,
                client_version,
            )))
        }
        Message::RequestModelDef => {
            shared.stats.modeldefs_sent += 1;
            Some(Message::ModelDef(shared.models.clone()))
        }
        Message::KeepAlive => {
            shared.stats.keepalives += 1;
            None
        }
        Message::Disconnect => {
            shared.clients.retain(|c| c.addr != from);
            None
        }
        Message::Request(text) => Some(answer_request(shared, from, &text, client_version)),
        Message::RequestFrameOfData | Message::EchoRequest(_) => None,
        _ => {
            shared.stats.unrecognized += 1;
            Some(Message::UnrecognizedRequest)
        }
    }
}

/// The reply to a NAT_REQUEST command (`FrameRate`, `UnitsToMillimeters`, `Bitstream[,M.m]`,
/// the timeline and subscription commands); an unknown command is unrecognized.
fn answer_request(
    shared: &mut Shared,
    from: SocketAddr,
    text: &str,
    client_version: Version,
) -> Message {
    let unicast = matches!(shared.config.transport, ServerTransport::Unicast);
    let server_version = shared.config.version;
    let (command, arg) = match text.split_once(',') {
        Some((c, a)) => (c, Some(a)),
        None => (text, None),
    };
    let reply = match (command, arg) {
        ("FrameRate", _) => Response::Value(shared.config.frame_rate_hz),
        ("UnitsToMillimeters", _) => Response::Value(1000.0),
        ("Bitstream", None) => Response::Text(format!("Bitstream,{client_version}")),
        ("Bitstream", Some(arg)) => {
            let target = parse_bitstream_arg(arg).filter(|v| v.is_supported());
            let entry = shared.clients.iter_mut().find(|c| c.addr == from);
            match (target, entry) {
                (Some(v), Some(entry)) if unicast && server_version >= Version::V4_0 => {
                    entry.version = v;
                    Response::Status(0)
                }
                _ => Response::Status(1),
            }
        }
        ("TimelinePlay" | "TimelineStop" | "SubscribeToData" | "SubscribeByID", _) => {
            Response::Status(0)
        }
        _ => {
            shared.stats.unrecognized += 1;
            return Message::UnrecognizedRequest;
        }
    };
    Message::Response(reply)
}

async fn serve_commands(socket: Arc<UdpSocket>, shared: Arc<Mutex<Shared>>) {
    let mut buf = vec![0u8; 65_536];
    loop {
        let Ok((n, from)) = socket.recv_from(&mut buf).await else {
            // A transient error (e.g. an ICMP report on some systems): keep serving.
            tokio::task::yield_now().await;
            continue;
        };
        let reply = {
            let mut shared = lock(&shared);
            answer(&mut shared, from, &buf[..n]).map(|m| {
                let version = shared
                    .clients
                    .iter()
                    .find(|c| c.addr == from)
                    .map_or(shared.config.version, |c| c.version);
                (m, version)
            })
        };
        if let Some((message, version)) = reply {
            // Model definitions too large for one datagram cannot be sent: counted.
            let sent = match try_encode(&message, version) {
                Ok(bytes) => socket.send_to(&bytes, from).await.is_ok(),
                Err(_) => false,
            };
            if !sent {
                lock(&shared).stats.send_errors += 1;
            }
        }
    }
}
