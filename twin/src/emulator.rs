//! `quadtwin sim SCENARIO --natnet-serve`: a simulated flight streamed as OptiTrack Motive
//! streams one, so that the live workflow can be tried, and tested, without drones.
//!
//! The simulator's mocap frames (noise, latency, dropouts, glitches and tracking loss included)
//! become NatNet frames of data, one rigid body per drone (streaming ids 1, 2, … in scenario
//! order, named after the drones), sent at the wall-clock time the frame is delivered, scaled
//! by `speed`. A lost sample is sent as Motive sends one: the last pose again, with the
//! tracking-valid flag clear and a mean error of 0. Poses are converted to the up axis the
//! emulated Motive streams (Y up unless told otherwise, as Motive).
//! The network side (handshake, model definitions, packet faults) is
//! [`quadtwin_ingest::natnet::server`], which answers commands on its own task.

use std::net::SocketAddr;
use std::time::Duration;

use crate::TwinError;
use crate::error::Context as _;
use nalgebra::{Point3, UnitQuaternion};
use quadtwin_ingest::UpAxis;
use quadtwin_ingest::frame_convention::z_up_to_y_up;
use quadtwin_ingest::natnet::{
    EmulatorServer, FrameOfData, RigidBody, RigidBodyDescription, ServerConfig, ServerStats,
};
use quadtwin_model::scenario::Scenario;
use quadtwin_model::sim::{MocapFrame, Simulation};

/// Mean marker error reported for a tracked body, m (a well-calibrated volume).
const TRACKED_MEAN_ERROR_M: f32 = 0.000_3;

/// How the emulator streams.
#[derive(Debug, Clone)]
pub struct EmulatorOptions {
    /// The NatNet server: address, bitstream version, transport, packet faults.
    pub server: ServerConfig,
    /// Wall-clock speed-up: 1 streams in real time, 2 twice as fast.
    pub speed: f64,
    /// The up axis of the emulated Motive's stream (Motive's default is Y).
    pub up_axis: UpAxis,
    /// Wait this long for a client before the flight starts (`None`: start at once).
    pub wait_for_client_s: Option<f64>,
    /// Send r(t) as live reference datagrams (mocap clock, [`quadtwin_ingest::reference_stream`])
    /// to this address, before each frame of the same capture time.
    pub reference_to: Option<SocketAddr>,
    /// Stream only the frames from this flight time on, s (a monitor joining mid-flight: the
    /// flight is simulated from its start, the earlier frames are not sent).
    pub skip_s: f64,
    /// Stop streaming for a while (Motive paused, a cable pulled): the frames captured in
    /// `[at_s, at_s + for_s)` of flight time are simulated but not sent.
    pub pause: Option<Pause>,
}

/// A stretch of the flight the emulator does not stream, s of flight time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pause {
    /// Flight time of the first frame not sent, s.
    pub at_s: f64,
    /// How long no frame is sent, s of flight time (÷ `speed` on the wall clock).
    pub for_s: f64,
}

impl EmulatorOptions {
    /// Checks the options' numbers, naming the command-line option at fault.
    pub fn validate(&self) -> Result<(), TwinError> {
        let faults = &self.server.faults;
        for (name, p) in [
            ("--loss", faults.loss),
            ("--duplicate", faults.duplicate),
            ("--reorder", faults.reorder),
            ("--truncate", faults.truncate),
            ("--garbage", faults.garbage),
        ] {
            if !(0.0..=1.0).contains(&p) {
                return Err(TwinError::option(
                    name,
                    p,
                    "must be a probability in [0, 1]",
                ));
            }
        }
        let total =
            faults.loss + faults.duplicate + faults.reorder + faults.truncate + faults.garbage;
        if total > 1.0 {
            return Err(TwinError::option(
                "packet fault probabilities sum to",
                total,
                "at most one fault per datagram, so at most 1",
            ));
        }
        if !(self.speed.is_finite() && self.speed > 0.0) {
            return Err(TwinError::option("--speed", self.speed, "must be > 0"));
        }
        if !(self.skip_s.is_finite() && self.skip_s >= 0.0) {
            return Err(TwinError::option("--skip-s", self.skip_s, "must be ≥ 0"));
        }
        if let Some(p) = self.pause {
            if !(p.at_s.is_finite() && p.at_s >= 0.0) {
                return Err(TwinError::option("--pause-at-s", p.at_s, "must be ≥ 0"));
            }
            if !(p.for_s.is_finite() && p.for_s > 0.0) {
                return Err(TwinError::option("--pause-s", p.for_s, "must be > 0"));
            }
        }
        Ok(())
    }
}

/// What the emulator sent.
#[derive(Debug, Clone, Default)]
pub struct EmulatorSummary {
    /// Frames of data handed to the server (before packet faults).
    pub frames: u64,
    /// Frames not sent because of [`EmulatorOptions::pause`].
    pub paused_frames: u64,
    /// Flight time streamed, s.
    pub duration_s: f64,
    /// The server's counters (clients, requests, packets dropped or damaged on purpose).
    pub server: ServerStats,
}

/// The rigid-body descriptions of a scenario's drones: ids 1, 2, … in scenario order.
pub fn rigid_bodies(scenario: &Scenario) -> Vec<RigidBodyDescription> {
    scenario
        .drones
        .iter()
        .enumerate()
        .map(|(i, d)| RigidBodyDescription::new(d.name.clone(), streaming_id(i)))
        .collect()
}

fn streaming_id(drone: usize) -> i32 {
    i32::try_from(drone + 1).unwrap_or(i32::MAX)
}

/// Converts one simulated mocap frame to a NatNet frame of data. `last` holds each drone's
/// last tracked pose (updated here), repeated with the tracking flag clear when a sample is
/// lost; `clock_hz` is the server's tick rate for the camera and transmit stamps.
pub fn natnet_frame(
    frame: &MocapFrame,
    last: &mut [Option<(Point3<f64>, UnitQuaternion<f64>)>],
    up_axis: UpAxis,
    clock_hz: u64,
) -> FrameOfData {
    let ticks = |t_s: f64| (t_s.max(0.0) * clock_hz as f64).round() as u64;
    let rigid_bodies = frame
        .samples
        .iter()
        .enumerate()
        .filter_map(|(i, sample)| {
            let tracked = sample
                .pose
                .as_ref()
                .map(|p| (p.position_in_world_m, p.world_from_body));
            if let (Some(pose), Some(slot)) = (tracked, last.get_mut(i)) {
                *slot = Some(pose);
            }
            // Before a body is first seen there is nothing to repeat: it is left out.
            let (position, attitude) = tracked.or_else(|| last.get(i).copied().flatten())?;
            let (position, attitude) = match up_axis {
                UpAxis::Z => (position, attitude),
                UpAxis::Y => z_up_to_y_up(position, attitude),
            };
            let q = attitude.quaternion();
            Some(RigidBody {
                id: streaming_id(i),
                position: [position.x as f32, position.y as f32, position.z as f32],
                orientation_xyzw: [q.i as f32, q.j as f32, q.k as f32, q.w as f32],
                mean_error_m: if tracked.is_some() {
                    TRACKED_MEAN_ERROR_M
                } else {
                    0.0
                },
                tracking_valid: tracked.is_some(),
            })
        })
        .collect();
    FrameOfData {
        frame_number: i32::try_from(frame.frame_number).unwrap_or(i32::MAX),
        rigid_bodies,
        timestamp_s: frame.capture_time_s,
        camera_mid_exposure_ticks: ticks(frame.capture_time_s),
        camera_data_received_ticks: ticks(0.5 * (frame.capture_time_s + frame.delivery_time_s)),
        transmit_ticks: ticks(frame.delivery_time_s),
        ..Default::default()
    }
}

/// Streams the simulated flight of `scenario` over NatNet until it ends. `ready` is called
/// with the command address once the server listens (before waiting for a client). What fails
/// is the output's ([`TwinError::Output`]: the network).
pub async fn serve(
    scenario: Scenario,
    options: EmulatorOptions,
    ready: impl FnOnce(SocketAddr),
) -> Result<EmulatorSummary, TwinError> {
    options.validate()?;
    stream_flight(scenario, options, ready)
        .await
        .map_err(TwinError::output)
}

async fn stream_flight(
    scenario: Scenario,
    options: EmulatorOptions,
    ready: impl FnOnce(SocketAddr),
) -> crate::error::Result<EmulatorSummary> {
    let clock_hz = options.server.clock_hz;
    let mut server = EmulatorServer::bind(options.server.clone(), rigid_bodies(&scenario))
        .await
        .context("starting the NatNet server")?;
    ready(server.local_command_addr()?);
    if let Some(wait_s) = options.wait_for_client_s {
        let deadline = tokio::time::Instant::now() + Duration::from_secs_f64(wait_s.max(0.0));
        // Until a client has the model definitions, it could not name the bodies of a frame.
        while server.stats().modeldefs_sent == 0 && tokio::time::Instant::now() < deadline {
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
    }
    let reference = match options.reference_to {
        Some(to) => Some(ReferenceSender::bind(to, &scenario).await?),
        None => None,
    };
    let mut sim = Simulation::new(scenario.clone())?;
    let mut last = vec![None; scenario.drones.len()];
    let mut summary = EmulatorSummary::default();
    let started = tokio::time::Instant::now();
    while let Some(frame) = sim.next_frame() {
        let t_s = frame.mocap.capture_time_s;
        if t_s < options.skip_s {
            continue;
        }
        if let Some(p) = options.pause
            && (p.at_s..p.at_s + p.for_s).contains(&t_s)
        {
            summary.paused_frames += 1;
            continue;
        }
        let streamed_s = (frame.mocap.delivery_time_s - options.skip_s).max(0.0);
        let due = started + Duration::from_secs_f64(streamed_s / options.speed);
        // The server answers commands on its own task meanwhile.
        tokio::time::sleep_until(due).await;
        if let Some(r) = reference.as_ref() {
            r.send(frame.mocap.capture_time_s).await;
        }
        let natnet = natnet_frame(&frame.mocap, &mut last, options.up_axis, clock_hz);
        server.send_frame(natnet).await?;
        summary.frames += 1;
        summary.duration_s = frame.mocap.capture_time_s;
    }
    summary.server = server.stats();
    Ok(summary)
}

/// The emulator's live reference stream: r(t) of the scenario, one datagram per frame.
struct ReferenceSender {
    socket: tokio::net::UdpSocket,
    to: SocketAddr,
    reference: quadtwin_model::reference::Reference,
    altitude_m: f64,
}

impl ReferenceSender {
    async fn bind(to: SocketAddr, scenario: &Scenario) -> crate::error::Result<Self> {
        let local: SocketAddr = if to.is_ipv4() {
            (std::net::Ipv4Addr::UNSPECIFIED, 0).into()
        } else {
            (std::net::Ipv6Addr::UNSPECIFIED, 0).into()
        };
        let socket = tokio::net::UdpSocket::bind(local)
            .await
            .context("binding the reference stream's socket")?;
        Ok(Self {
            socket,
            to,
            reference: scenario.reference.clone(),
            altitude_m: scenario.altitude.target_m,
        })
    }

    /// Sends r at capture time `t_s` (mocap clock: the frames' timestamp).
    async fn send(&self, t_s: f64) {
        use quadtwin_ingest::reference_stream::{ReferenceClock, ReferenceDatagram, encode};
        let r = self.reference.sample(t_s).position_m;
        let datagram = encode(&ReferenceDatagram {
            clock: ReferenceClock::Mocap,
            time_ns: (t_s.max(0.0) * 1e9).round() as u64,
            position_m: nalgebra::Vector3::new(r.x, r.y, self.altitude_m),
        });
        // Best effort, as a ground station's: a receiver not listening yet is no error.
        let _ = self.socket.send_to(&datagram, self.to).await;
    }
}
