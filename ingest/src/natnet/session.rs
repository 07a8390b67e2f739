//! The sans-IO NatNet client state machine: no sockets, no clock of its own.
//!
//! Feed it every datagram with [`Session::handle_datagram`], ask it what to send with
//! [`Session::poll_transmit`] (which also runs the timers), and take its output with
//! [`Session::poll_event`]. [`Session::poll_timeout`] says when the timers next need a call.
//! Times are nanoseconds of an injected monotonic clock, so tests drive it by hand.
//!
//! What it does (`docs/natnet-protocol.md` §4, §10):
//! - sends NAT_CONNECT, resending every [`SessionConfig::connect_retry_ns`] until NAT_SERVERINFO,
//!   whose bitstream version it then decodes with;
//! - requests the model definitions (resending until they come) and maps rigid-body ids to
//!   names; requests them again when a frame has the "models changed" bit or an unknown id;
//! - optionally asks for another bitstream (`Bitstream,M.m`, unicast, servers ≥ 4.0);
//! - sends NAT_KEEPALIVE every [`SessionConfig::keepalive_interval_ns`] (unicast);
//! - declares the server lost after [`SessionConfig::reconnect_timeout_ns`] without a datagram
//!   from it ([`ClientEvent::Disconnected`]) and connects again;
//! - accepts datagrams only from the server's IP (any port, §11.3); drops and counts the rest;
//! - counts decode errors by kind, duplicate, stale (out-of-order) frames and frame-number gaps,
//!   and emits each new frame once, poses converted to the Z-up world.

use std::collections::{HashMap, VecDeque};
use std::net::{Ipv4Addr, SocketAddr};

use nalgebra::{Point3, Quaternion, UnitQuaternion};
use quadtwin_model::MeasuredPose;

use super::encode::encode;
use super::message::{
    ConnectRequest, FrameOfData, Message, ModelDefinitions, Response, ServerInfo, Version,
};
use super::parse::parse;
use crate::frame_convention::{UpAxis, to_z_up};

mod output;
mod source;

pub use output::{ClientEvent, ClientStats, DecodeErrorCounts, LiveFrame, LivePose};

/// A frame this many numbers below the newest is taken as a restart of the numbering (Motive's
/// playback looping, a server restart), not as a stale datagram.
pub const FRAME_NUMBER_RESTART_WINDOW: i32 = 1000;

/// How the session behaves. [`SessionConfig::new`] gives the defaults.
#[derive(Debug, Clone, PartialEq)]
pub struct SessionConfig {
    /// Datagrams from any other IP are dropped and counted.
    pub server_ip: Ipv4Addr,
    /// The server's command port: replies to commands from any other port are dropped and
    /// counted (see `session::source`).
    pub command_port: u16,
    /// The up axis of the server's world; poses are converted to Z up.
    pub up_axis: UpAxis,
    /// Unicast: frames come to the command socket and keep-alives are sent.
    pub unicast: bool,
    /// Interval between keep-alives in unicast, nanoseconds.
    pub keepalive_interval_ns: u64,
    /// No datagram from the server for this long: disconnected, connect again. Nanoseconds.
    pub reconnect_timeout_ns: u64,
    /// Interval between NAT_CONNECT (and model-definition request) resends, nanoseconds.
    pub connect_retry_ns: u64,
    /// A bitstream to switch to after connecting (unicast, servers ≥ 4.0 only).
    pub requested_bitstream: Option<Version>,
    /// The client name sent in NAT_CONNECT.
    pub client_name: String,
}

impl SessionConfig {
    /// Defaults: unicast, Y up (Motive's default), keep-alive every 1 s, reconnect after 2 s of
    /// silence, resend every 1 s, the server's own bitstream.
    pub fn new(server_ip: Ipv4Addr) -> Self {
        SessionConfig {
            server_ip,
            command_port: super::DEFAULT_COMMAND_PORT,
            up_axis: UpAxis::Y,
            unicast: true,
            keepalive_interval_ns: 1_000_000_000,
            reconnect_timeout_ns: 2_000_000_000,
            connect_retry_ns: 1_000_000_000,
            requested_bitstream: None,
            client_name: "quadtwin".to_owned(),
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum State {
    /// Waiting for NAT_SERVERINFO; `last_sent_ns` = when NAT_CONNECT was last sent.
    Connecting { last_sent_ns: Option<u64> },
    /// Connected with this bitstream.
    Connected { version: Version },
}

/// The client state machine. See the [module docs](self).
#[derive(Debug)]
pub struct Session {
    config: SessionConfig,
    state: State,
    names: HashMap<i32, String>,
    stats: ClientStats,
    events: VecDeque<ClientEvent>,
    transmits: VecDeque<Vec<u8>>,
    last_rx_ns: u64,
    last_keepalive_ns: u64,
    /// When NAT_REQUEST_MODELDEF was last sent while a reply is outstanding.
    modeldef_pending_since_ns: Option<u64>,
    /// A `Bitstream,M.m` request awaiting its reply.
    bitstream_pending: Option<Version>,
    /// The server's tick frequency, from NAT_SERVERINFO.
    clock_hz: Option<u64>,
    /// Which datagrams come from the server.
    source: source::SourceFilter,
    /// The NAT_SERVERINFO of the current connection.
    server_info: Option<ServerInfo>,
}

impl Session {
    /// A session that starts connecting at `now_ns`.
    pub fn new(config: SessionConfig, now_ns: u64) -> Self {
        Session {
            state: State::Connecting { last_sent_ns: None },
            names: HashMap::new(),
            stats: ClientStats::default(),
            events: VecDeque::new(),
            transmits: VecDeque::new(),
            last_rx_ns: now_ns,
            last_keepalive_ns: now_ns,
            modeldef_pending_since_ns: None,
            bitstream_pending: None,
            clock_hz: None,
            source: source::SourceFilter::new(config.server_ip, config.command_port),
            server_info: None,
            config,
        }
    }

    /// The configuration.
    pub fn config(&self) -> &SessionConfig {
        &self.config
    }

    /// The counters.
    pub fn stats(&self) -> &ClientStats {
        &self.stats
    }

    /// Whether NAT_SERVERINFO has arrived since the last (re)connect.
    pub fn is_connected(&self) -> bool {
        matches!(self.state, State::Connected { .. })
    }

    /// The current id → name map.
    pub fn body_names(&self) -> &HashMap<i32, String> {
        &self.names
    }

    /// For the IO adapter: a send or receive failed.
    pub fn note_io_error(&mut self) {
        self.stats.io_errors += 1;
    }

    /// The next event, if any.
    pub fn poll_event(&mut self) -> Option<ClientEvent> {
        self.events.pop_front()
    }

    /// Runs the timers at `now_ns` and returns the next datagram to send to the server's
    /// command port, if any. Call until it returns `None`.
    pub fn poll_transmit(&mut self, now_ns: u64) -> Option<Vec<u8>> {
        self.handle_timers(now_ns);
        self.transmits.pop_front()
    }

    /// When the timers next need [`Session::poll_transmit`], nanoseconds.
    pub fn poll_timeout(&self) -> u64 {
        match self.state {
            State::Connecting { last_sent_ns } => match last_sent_ns {
                None => self.last_rx_ns,
                Some(t) => t.saturating_add(self.config.connect_retry_ns),
            },
            State::Connected { .. } => {
                let mut next = self
                    .last_rx_ns
                    .saturating_add(self.config.reconnect_timeout_ns);
                if self.config.unicast {
                    next = next.min(
                        self.last_keepalive_ns
                            .saturating_add(self.config.keepalive_interval_ns),
                    );
                }
                if let Some(t) = self.modeldef_pending_since_ns {
                    next = next.min(t.saturating_add(self.config.connect_retry_ns));
                }
                next
            }
        }
    }

    fn send(&mut self, message: &Message) {
        // Only requests without version-dependent content are sent: the version is irrelevant.
        self.transmits.push_back(encode(message, Version::V4_1));
    }

    fn send_connect(&mut self, now_ns: u64) {
        let c = ConnectRequest {
            client_name: self.config.client_name.clone(),
            client_natnet_version: [4, 1, 0, 0],
            ..ConnectRequest::default()
        };
        self.send(&Message::Connect(c));
        self.stats.connect_requests += 1;
        self.state = State::Connecting {
            last_sent_ns: Some(now_ns),
        };
        self.source.reset();
    }

    fn request_modeldef(&mut self, now_ns: u64) {
        self.send(&Message::RequestModelDef);
        self.stats.modeldef_requests += 1;
        self.modeldef_pending_since_ns = Some(now_ns);
    }

    /// Requests the model definitions unless a request is already outstanding.
    fn want_modeldef(&mut self, now_ns: u64) {
        if self.modeldef_pending_since_ns.is_none() {
            self.request_modeldef(now_ns);
        }
    }

    fn handle_timers(&mut self, now_ns: u64) {
        match self.state {
            State::Connecting { last_sent_ns } => {
                let due = last_sent_ns
                    .is_none_or(|t| now_ns >= t.saturating_add(self.config.connect_retry_ns));
                if due {
                    self.send_connect(now_ns);
                }
            }
            State::Connected { .. } => {
                if now_ns
                    >= self
                        .last_rx_ns
                        .saturating_add(self.config.reconnect_timeout_ns)
                {
                    self.stats.disconnects += 1;
                    self.events.push_back(ClientEvent::Disconnected);
                    self.modeldef_pending_since_ns = None;
                    self.bitstream_pending = None;
                    self.stats.last_frame_number = None;
                    self.send_connect(now_ns);
                    return;
                }
                if let Some(t) = self.modeldef_pending_since_ns
                    && now_ns >= t.saturating_add(self.config.connect_retry_ns)
                {
                    self.request_modeldef(now_ns);
                }
                if self.config.unicast
                    && now_ns
                        >= self
                            .last_keepalive_ns
                            .saturating_add(self.config.keepalive_interval_ns)
                {
                    self.send(&Message::KeepAlive);
                    self.stats.keepalives_sent += 1;
                    self.last_keepalive_ns = now_ns;
                }
            }
        }
    }

    /// Handles one received datagram from `from` at `now_ns`. Never fails: bad datagrams are
    /// counted in [`ClientStats`].
    pub fn handle_datagram(&mut self, from: SocketAddr, bytes: &[u8], now_ns: u64) {
        self.stats.datagrams_received += 1;
        let candidate = match self.source.admit(from, bytes) {
            source::Source::Server => false,
            source::Source::FrameCandidate => true,
            source::Source::ForeignIp => {
                self.stats.foreign_datagrams += 1;
                return;
            }
            source::Source::ForeignPort => {
                self.stats.foreign_port_datagrams += 1;
                return;
            }
        };
        if !candidate {
            self.last_rx_ns = self.last_rx_ns.max(now_ns);
        }
        let version = match self.state {
            State::Connected { version } => version,
            // Until NAT_SERVERINFO only version-independent messages matter; a frame cannot be
            // decoded yet.
            State::Connecting { .. } => {
                if bytes.len() >= 2 && u16::from_le_bytes([bytes[0], bytes[1]]) == 7 {
                    self.stats.frames_before_connect += 1;
                    return;
                }
                Version::V4_1
            }
        };
        match parse(bytes, version) {
            Ok(message @ Message::FrameOfData(_)) if candidate => {
                self.source.pin_frame_port(from.port());
                self.last_rx_ns = self.last_rx_ns.max(now_ns);
                self.handle_message(message, now_ns);
            }
            // Not a frame from another port: not the server's.
            _ if candidate => self.stats.foreign_port_datagrams += 1,
            Ok(message) => self.handle_message(message, now_ns),
            Err(e) => self.stats.decode_errors.count(&e),
        }
    }

    fn handle_message(&mut self, message: Message, now_ns: u64) {
        match message {
            Message::ServerInfo(info) => self.on_server_info(info, now_ns),
            Message::ModelDef(defs) if self.is_connected() => self.on_model_definitions(&defs),
            Message::FrameOfData(frame) if self.is_connected() => self.on_frame(frame, now_ns),
            Message::Response(r) if self.bitstream_pending.is_some() => {
                self.on_bitstream_response(&r, now_ns)
            }
            _ => self.stats.ignored_messages += 1,
        }
    }

    fn on_server_info(&mut self, info: ServerInfo, now_ns: u64) {
        let same_server = |a: &ServerInfo| {
            a.app_name == info.app_name
                && a.app_version == info.app_version
                && a.natnet_version == info.natnet_version
        };
        if self.is_connected() && self.server_info.as_ref().is_some_and(|s| !same_server(s)) {
            self.stats.contradicting_server_info += 1;
            return;
        }
        self.server_info = Some(info.clone());
        let version = info.bitstream();
        self.stats.connects += 1;
        self.stats.version = Some(version);
        self.clock_hz = info.clock_hz;
        self.state = State::Connected { version };
        self.last_keepalive_ns = now_ns;
        self.modeldef_pending_since_ns = None;
        self.events
            .push_back(ClientEvent::Connected { server_info: info });
        match self.config.requested_bitstream {
            Some(wanted)
                if self.config.unicast && version >= Version::V4_0 && wanted != version =>
            {
                self.send(&Message::Request(format!(
                    "Bitstream,{}.{}",
                    wanted.major, wanted.minor
                )));
                self.bitstream_pending = Some(wanted);
                // The model definitions are requested once the switch is answered.
                self.modeldef_pending_since_ns = Some(now_ns);
            }
            _ => self.request_modeldef(now_ns),
        }
    }

    fn on_bitstream_response(&mut self, response: &Response, now_ns: u64) {
        if let (Some(wanted), Some(0)) = (self.bitstream_pending.take(), response.status()) {
            self.state = State::Connected { version: wanted };
            self.stats.version = Some(wanted);
        }
        self.request_modeldef(now_ns);
    }

    fn on_model_definitions(&mut self, defs: &ModelDefinitions) {
        self.stats.modeldefs_received += 1;
        self.modeldef_pending_since_ns = None;
        self.names = defs
            .rigid_bodies()
            .map(|rb| (rb.id, rb.name.clone()))
            .collect();
        let mut by_id: Vec<(&i32, &String)> = self.names.iter().collect();
        by_id.sort();
        let names = by_id.into_iter().map(|(_, n)| n.clone()).collect();
        self.events.push_back(ClientEvent::ModelsUpdated { names });
    }

    fn on_frame(&mut self, frame: FrameOfData, now_ns: u64) {
        self.stats.frames_decoded += 1;
        let n = frame.frame_number;
        if let Some(last) = self.stats.last_frame_number {
            let back = i64::from(last) - i64::from(n);
            if back == 0 {
                self.stats.duplicate_frames += 1;
                return;
            }
            if back > 0 && back <= i64::from(FRAME_NUMBER_RESTART_WINDOW) {
                self.stats.out_of_order_frames += 1;
                return;
            }
            if back > 0 {
                self.stats.frame_number_restarts += 1;
            } else if back < -1 {
                self.stats.frame_gaps += 1;
                self.stats.frames_missed += u64::try_from(-back - 1).unwrap_or(0);
            }
        }
        self.stats.last_frame_number = Some(n);

        if frame.params.models_changed() {
            self.want_modeldef(now_ns);
        }
        let mut bodies = Vec::with_capacity(frame.rigid_bodies.len());
        let mut unnamed = false;
        for rb in &frame.rigid_bodies {
            let Some(name) = self.names.get(&rb.id) else {
                unnamed = true;
                continue;
            };
            let [x, y, z, w] = rb.orientation_xyzw.map(f64::from);
            let Some(world_from_body) = UnitQuaternion::try_new(Quaternion::new(w, x, y, z), 1e-6)
            else {
                self.stats.invalid_orientations += 1;
                continue;
            };
            let position = Point3::from(rb.position.map(f64::from));
            let (position_in_world_m, world_from_body) =
                to_z_up(self.config.up_axis, position, world_from_body);
            bodies.push(LivePose {
                name: name.clone(),
                id: rb.id,
                pose: MeasuredPose::new(position_in_world_m, world_from_body),
                mean_error_m: f64::from(rb.mean_error_m),
                tracking_valid: rb.tracking_valid,
            });
        }
        if unnamed {
            self.stats.unnamed_body_frames += 1;
            self.want_modeldef(now_ns);
        }
        let latency_s = match self.clock_hz {
            Some(hz)
                if hz > 0
                    && frame.camera_mid_exposure_ticks != 0
                    && frame.transmit_ticks >= frame.camera_mid_exposure_ticks =>
            {
                Some((frame.transmit_ticks - frame.camera_mid_exposure_ticks) as f64 / hz as f64)
            }
            _ => None,
        };
        self.stats.frames_emitted += 1;
        self.events.push_back(ClientEvent::Frame(LiveFrame {
            frame_number: n,
            received_ns: now_ns,
            server_timestamp_s: frame.timestamp_s,
            latency_s,
            bodies,
        }));
    }
}
