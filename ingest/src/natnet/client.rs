//! [`NatNetClient`]: the tokio adapter that drives a [`Session`] with real sockets.
//!
//! All protocol logic is in the sans-IO [`Session`]; this file only binds the sockets, moves
//! datagrams between them and the session, and sleeps until the session's next timer.

use std::net::{Ipv4Addr, SocketAddr, SocketAddrV4};
use std::time::{Instant, SystemTime, UNIX_EPOCH};

use socket2::{Domain, Protocol, Socket, Type};
use tokio::net::UdpSocket;

use super::message::Version;
use super::session::{ClientEvent, ClientStats, Session, SessionConfig};
use super::{DEFAULT_COMMAND_PORT, DEFAULT_DATA_PORT, DEFAULT_MULTICAST_GROUP};
use crate::error::Result;
use crate::frame_convention::UpAxis;

/// Receive buffer per datagram: a NatNet datagram is at most 65 507 bytes.
const RECV_BUFFER_BYTES: usize = 65_536;
/// Socket receive buffer asked of the kernel (it may grant less).
const SOCKET_RECV_BUFFER_BYTES: usize = 4 << 20;

/// How frames reach the client.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Transport {
    /// Frames come to the command socket; the client sends keep-alives.
    Unicast,
    /// Frames go to a multicast group (Motive's default).
    Multicast {
        /// The group, 239.255.42.99 by default.
        group: Ipv4Addr,
        /// The data port, 1511 by default.
        data_port: u16,
    },
}

impl Transport {
    /// Motive's default multicast: 239.255.42.99, port 1511.
    pub const DEFAULT_MULTICAST: Transport = Transport::Multicast {
        group: DEFAULT_MULTICAST_GROUP,
        data_port: DEFAULT_DATA_PORT,
    };
}

/// Configuration of a [`NatNetClient`]. [`ClientConfig::new`] gives the defaults.
#[derive(Debug, Clone, PartialEq)]
pub struct ClientConfig {
    /// Motive's IP. Datagrams from other IPs are dropped (and from its other ports, see
    /// [`super::session::SessionConfig::command_port`]).
    pub server_ip: Ipv4Addr,
    /// Motive's command port (1510).
    pub command_port: u16,
    /// The local interface that faces the server (127.0.0.1 for a local server).
    pub local_ip: Ipv4Addr,
    /// Unicast or multicast.
    pub transport: Transport,
    /// The up axis of Motive's streamed world (Y by default in Motive).
    pub up_axis: UpAxis,
    /// Interval between keep-alives in unicast, seconds (≤ 1 is safe).
    pub keepalive_interval_s: f64,
    /// Silence from the server after which the client reconnects, seconds.
    pub reconnect_timeout_s: f64,
    /// A bitstream to ask for after connecting (unicast, servers ≥ 4.0).
    pub requested_bitstream: Option<Version>,
}

impl ClientConfig {
    /// A client of the server at `server_ip` on port 1510, from 127.0.0.1 if the server is on
    /// loopback and from 0.0.0.0 otherwise, unicast, Y up, keep-alive every 1 s, reconnect
    /// after 2 s.
    pub fn new(server_ip: Ipv4Addr) -> Self {
        ClientConfig {
            server_ip,
            command_port: DEFAULT_COMMAND_PORT,
            local_ip: if server_ip.is_loopback() {
                Ipv4Addr::LOCALHOST
            } else {
                Ipv4Addr::UNSPECIFIED
            },
            transport: Transport::Unicast,
            up_axis: UpAxis::Y,
            keepalive_interval_s: 1.0,
            reconnect_timeout_s: 2.0,
            requested_bitstream: None,
        }
    }

    fn session_config(&self) -> SessionConfig {
        let ns = |s: f64| (s.max(0.001) * 1e9) as u64;
        SessionConfig {
            server_ip: self.server_ip,
            command_port: self.command_port,
            up_axis: self.up_axis,
            unicast: matches!(self.transport, Transport::Unicast),
            keepalive_interval_ns: ns(self.keepalive_interval_s),
            reconnect_timeout_ns: ns(self.reconnect_timeout_s),
            requested_bitstream: self.requested_bitstream,
            ..SessionConfig::new(self.server_ip)
        }
    }
}

/// A live NatNet client: a [`Session`] over a command socket and, for multicast, a data socket.
#[derive(Debug)]
pub struct NatNetClient {
    session: Session,
    server_command_addr: SocketAddr,
    command: UdpSocket,
    data: Option<UdpSocket>,
    command_buf: Vec<u8>,
    data_buf: Vec<u8>,
    start: Instant,
    start_unix_ns: u64,
}

fn udp_socket() -> std::io::Result<Socket> {
    let socket = Socket::new(Domain::IPV4, Type::DGRAM, Some(Protocol::UDP))?;
    // Best effort: the kernel caps the size; a smaller buffer only risks drops under load.
    let _ = socket.set_recv_buffer_size(SOCKET_RECV_BUFFER_BYTES);
    socket.set_nonblocking(true)?;
    Ok(socket)
}

/// The multicast data socket: bound to 0.0.0.0:`data_port` with `SO_REUSEADDR` (several clients
/// on one host share the port), the group joined on `local_ip`. A socket bound to a unicast
/// address would not receive group traffic on Linux (protocol notes §3).
fn multicast_socket(group: Ipv4Addr, data_port: u16, local_ip: Ipv4Addr) -> Result<UdpSocket> {
    let socket = udp_socket()?;
    socket.set_reuse_address(true)?;
    socket.bind(&SocketAddrV4::new(Ipv4Addr::UNSPECIFIED, data_port).into())?;
    if group != Ipv4Addr::BROADCAST {
        socket.join_multicast_v4(&group, &local_ip)?;
    } else {
        socket.set_broadcast(true)?;
    }
    Ok(UdpSocket::from_std(socket.into())?)
}

impl NatNetClient {
    /// Binds the sockets (the command socket on an ephemeral port of `local_ip`; for multicast
    /// the data socket too) and starts connecting. Must run inside a tokio runtime.
    pub async fn start(config: ClientConfig) -> Result<NatNetClient> {
        let command = udp_socket()?;
        command.bind(&SocketAddrV4::new(config.local_ip, 0).into())?;
        let command = UdpSocket::from_std(command.into())?;
        let data = match config.transport {
            Transport::Unicast => None,
            Transport::Multicast { group, data_port } => {
                Some(multicast_socket(group, data_port, config.local_ip)?)
            }
        };
        let start = Instant::now();
        let start_unix_ns = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map_or(0, |d| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX));
        let session = Session::new(config.session_config(), start_unix_ns);
        Ok(NatNetClient {
            session,
            server_command_addr: SocketAddr::V4(SocketAddrV4::new(
                config.server_ip,
                config.command_port,
            )),
            command,
            data,
            command_buf: vec![0; RECV_BUFFER_BYTES],
            data_buf: vec![0; RECV_BUFFER_BYTES],
            start,
            start_unix_ns,
        })
    }

    /// The clock handed to the session: monotonic nanoseconds, starting at the Unix time of
    /// [`NatNetClient::start`] (so `LiveFrame::received_ns` reads as a Unix time, but never
    /// jumps with the wall clock).
    pub fn now_ns(&self) -> u64 {
        let elapsed = u64::try_from(self.start.elapsed().as_nanos()).unwrap_or(u64::MAX);
        self.start_unix_ns.saturating_add(elapsed)
    }

    /// The local address of the command socket.
    pub fn local_command_addr(&self) -> Result<SocketAddr> {
        Ok(self.command.local_addr()?)
    }

    /// The counters so far.
    pub fn stats(&self) -> ClientStats {
        self.session.stats().clone()
    }

    /// The session (for its id → name map and state).
    pub fn session(&self) -> &Session {
        &self.session
    }

    /// Waits for the next event, driving both sockets and the timers. Socket errors are counted
    /// in [`ClientStats::io_errors`] and do not end the loop, so this returns `Err` only if
    /// something other than the network fails.
    ///
    /// Cancel-safe: events are queued in the session, so dropping the future (e.g. in a
    /// `select!`) loses none; at worst one outgoing request is lost, which the timers resend.
    pub async fn next_event(&mut self) -> Result<ClientEvent> {
        loop {
            if let Some(event) = self.session.poll_event() {
                return Ok(event);
            }
            let now = self.now_ns();
            while let Some(datagram) = self.session.poll_transmit(now) {
                if self
                    .command
                    .send_to(&datagram, self.server_command_addr)
                    .await
                    .is_err()
                {
                    self.session.note_io_error();
                }
            }
            if let Some(event) = self.session.poll_event() {
                return Ok(event);
            }
            let wait_ns = self.session.poll_timeout().saturating_sub(self.now_ns());
            let sleep = tokio::time::sleep(std::time::Duration::from_nanos(wait_ns));
            let data = self.data.as_ref();
            let command_buf = &mut self.command_buf;
            let data_buf = &mut self.data_buf;
            // Which socket a datagram came from; its bytes are in that socket's buffer.
            let received = tokio::select! {
                r = self.command.recv_from(command_buf) => Some((r, true)),
                r = async {
                    match data {
                        Some(socket) => socket.recv_from(data_buf).await,
                        None => std::future::pending().await,
                    }
                } => Some((r, false)),
                () = sleep => None,
            };
            let now = self.now_ns();
            match received {
                Some((Ok((n, from)), on_command)) => {
                    let buf = if on_command {
                        &self.command_buf
                    } else {
                        &self.data_buf
                    };
                    self.session.handle_datagram(from, &buf[..n], now);
                }
                Some((Err(_), _)) => {
                    self.session.note_io_error();
                    // A socket that keeps failing must not spin the loop.
                    tokio::time::sleep(std::time::Duration::from_millis(1)).await;
                }
                None => {}
            }
        }
    }
}
