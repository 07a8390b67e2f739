//! `quadtwin live`: the lockstep twin of the replay, fed frame by frame from OptiTrack Motive
//! over NatNet, with alerts as they happen.
//!
//! One thread runs the network and the twin, with a bounded backlog between them:
//!
//! - the **network side** runs the NatNet client ([`quadtwin_ingest::natnet`], tokio on a
//!   current-thread runtime), maps each frame onto the twin's clock and drones
//!   ([`assemble`]), hands it to the raw recording ([`recorder`], `--record`, on a background
//!   thread of its own), and queues it
//!   for the twin; when `queue_frames` frames already wait (the twin fell behind), the new one
//!   is dropped and counted (the raw recording still has it);
//! - the **twin side** takes the queued frames in order, runs the same [`Engine`] as the
//!   replay, feeds the sinks (Rerun, report), prints events and alert onsets as they happen,
//!   measures latency from receipt to the sinks ([`metrics`]) and keeps a status line. Between
//!   two frames it takes whatever the client has received meanwhile, without waiting.
//!
//! The two sides share the thread because handing each frame to another thread cost a thread
//! wake-up, ~50 µs median and up to ~0.3 ms at p99 on a shared 2-core VM — more than the twin's
//! own work for 4 drones. The Rerun sink still runs on its own background thread
//! ([`offload`]).
//!
//! The session ends on Ctrl-C or SIGTERM, or after `duration_s`; every file is then finalized.
//! The client reconnects by itself when the server goes away and comes back.

pub mod assemble;
pub mod metrics;
pub mod offload;
pub mod recorder;
pub mod reference;
pub mod stall;

use std::collections::{BTreeMap, VecDeque};
use std::io::{IsTerminal as _, Write};
use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::Context as _;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use quadtwin_ingest::Nanos;
use quadtwin_ingest::natnet::{ClientConfig, ClientEvent, ClientStats, NatNetClient};
use serde::Serialize;

use self::assemble::{AssembledFrame, AssemblyCounts, FrameAssembler};
use self::metrics::{Meter, MeterSummary};
use self::recorder::{LiveRecorder, RecorderThread};
use self::reference::{ReferenceReceiver, ReferenceStreamReport};
use crate::check::formation_report;
use crate::diagnosis::sink::{Diagnoser, DiagnosisState};
use crate::engine::{ActiveAlert, Engine, TwinEvent, TwinFrame, TwinSetup, TwinSink};
use crate::twin_config::TwinConfig;

/// Frames that may wait for the twin before new ones are dropped.
pub const DEFAULT_QUEUE_FRAMES: usize = 1024;

/// Frames the twin takes from the backlog before the loop looks for a stop again.
const PROCESS_BATCH: usize = 64;

/// Client events taken at most between two frames of the twin.
const TAKE_BATCH: usize = 256;

/// How a live session runs.
#[derive(Debug, Clone)]
pub struct LiveOptions {
    /// The NatNet client: server, transport, up axis.
    pub client: ClientConfig,
    /// Stop after this long (`None`: until Ctrl-C).
    pub duration_s: Option<f64>,
    /// Capacity of the queue to the twin, frames.
    pub queue_frames: usize,
    /// Write every received pose to this MCAP file.
    pub record: Option<PathBuf>,
    /// Show the status line (on a terminal only).
    pub status_line: bool,
    /// Receive the reference r(t) on this UDP address ([`reference`]); `window_s` of the
    /// causal fit of r, ṙ, r̈ (`reference.window_s`).
    pub reference_udp: Option<(std::net::SocketAddr, f64)>,
}

/// What a live session saw, for the report and the terminal.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct LiveSessionReport {
    /// Frames the twin processed.
    pub frames_processed: u64,
    /// Frames dropped because the queue to the twin was full.
    pub frames_dropped_queue_full: u64,
    /// What the frame assembler counted (late frames, gaps, clock jumps, untracked poses…).
    pub assembly: AssemblyCounts,
    /// The NatNet client's counters.
    pub client: ClientStatsReport,
    /// Latency receipt → sinks and rate over the whole session.
    pub meter: MeterSummary,
    /// Poses written to the raw recording.
    pub poses_recorded: u64,
    /// Connections made to the server (more than one: it went away and came back).
    pub connections: u64,
    /// Frames left out of the Rerun output because its thread was too far behind (the twin
    /// processed them; see [`offload`]). Filled in by the caller that owns the Rerun sink.
    pub rerun_frames_skipped: u64,
    /// Times no frame came for `tracking_loss_s` after frames had come ("stream stalled").
    pub stream_stalls: u64,
    /// Each stall: the flight time of the frame before it and how long it lasted.
    pub stream_stall_intervals: Vec<stall::Stall>,
    /// The reference stream, with `--reference-udp`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reference: Option<ReferenceStreamReport>,
}

/// The NatNet client's counters ([`ClientStats`]), with the decode errors' total.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct ClientStatsReport {
    /// Every counter of the client.
    #[serde(flatten)]
    pub stats: ClientStats,
    /// Datagrams from the server that did not decode, all kinds.
    pub decode_errors_total: u64,
}

impl From<&ClientStats> for ClientStatsReport {
    fn from(stats: &ClientStats) -> Self {
        Self {
            decode_errors_total: stats.decode_errors.total(),
            stats: stats.clone(),
        }
    }
}

/// A frame waiting for the twin.
struct Pending {
    frame: AssembledFrame,
    /// When the client received its datagram, on our monotonic clock.
    received: Instant,
    system_latency_s: Option<f64>,
}

/// The network side: client events → assembler → recorder → the bounded backlog of frames
/// waiting for the twin.
struct Network {
    assembler: FrameAssembler,
    recorder: Option<RecorderThread>,
    backlog: VecDeque<Pending>,
    capacity: usize,
    /// Frames dropped because the backlog was full.
    dropped: u64,
    /// The "stream stalled" alert.
    stall: stall::StallWatch,
    /// Stall alerts and recoveries not yet given to the sinks (text, whether an alert).
    stall_notes: Vec<(String, bool)>,
    /// The live reference stream (`--reference-udp`), and its samples mapped to twin time
    /// and recorded, waiting for the twin.
    reference: Option<ReferenceReceiver>,
    reference_ready: VecDeque<(u64, nalgebra::Vector2<f64>)>,
    /// Twin time of the last frame taken, ns.
    last_frame_ns: u64,
}

impl Network {
    /// Takes one client event: a frame is assembled, recorded and queued (or dropped, counted,
    /// when `capacity` frames already wait); the others become lines for the terminal.
    /// `now_ns` is the client's clock now (`NatNetClient::now_ns`).
    fn take(
        &mut self,
        event: ClientEvent,
        now_ns: u64,
        notes: &mut Vec<String>,
    ) -> anyhow::Result<()> {
        match event {
            ClientEvent::Frame(frame) => {
                // Receipt as the client stamped it, on our monotonic clock.
                let waited = now_ns.saturating_sub(frame.received_ns);
                let now = Instant::now();
                let received = now.checked_sub(Duration::from_nanos(waited)).unwrap_or(now);
                if let Some(resumed) = self.stall.frame(now) {
                    notes.push(resumed.clone());
                    self.stall_notes.push((resumed, false));
                }
                let wall = frame.received_ns;
                let Some(assembled) = self.assembler.accept(&frame, wall) else {
                    return Ok(());
                };
                self.last_frame_ns = assembled.time_ns;
                let system_latency_s = frame.latency_s;
                if let Some(r) = self.recorder.as_mut() {
                    r.write(frame, assembled.time_ns, wall)?;
                }
                // The reference samples sent before this frame, recorded right after its poses.
                self.take_reference(now_ns)?;
                if self.backlog.len() >= self.capacity {
                    self.dropped += 1;
                } else {
                    self.backlog.push_back(Pending {
                        frame: assembled,
                        received,
                        system_latency_s,
                    });
                }
            }
            ClientEvent::Connected { server_info } => {
                let v = server_info.app_version;
                notes.push(format!(
                    "connected: {} {}.{}.{}, NatNet {}",
                    quadtwin_ingest::natnet::printable(&server_info.app_name),
                    v[0],
                    v[1],
                    v[2],
                    server_info.bitstream()
                ));
            }
            ClientEvent::ModelsUpdated { names } => {
                let names = quadtwin_ingest::natnet::printable(&names.join(", "));
                notes.push(format!("rigid bodies: {names}"));
            }
            ClientEvent::Disconnected => notes.push("server silent: reconnecting".to_owned()),
        }
        Ok(())
    }

    /// Takes every event that is ready now, without waiting. Outside tokio's cooperative
    /// budget: while frames keep the twin busy the loop does not yield to the runtime, and an
    /// exhausted budget would make the socket look empty, leaving the datagrams to overflow
    /// the kernel's buffer uncounted instead of being taken and dropped, counted, here.
    fn take_ready(
        &mut self,
        client: &mut NatNetClient,
        notes: &mut Vec<String>,
    ) -> anyhow::Result<()> {
        // Bounded, so that a flood faster than this side can take it still leaves the twin
        // (and the stop check) their turn; the rest waits in the socket's buffer.
        for _ in 0..TAKE_BATCH {
            let Some(event) = ready_now(tokio::task::unconstrained(client.next_event())) else {
                break;
            };
            self.take(event?, client.now_ns(), notes)?;
        }
        Ok(())
    }

    /// Takes the reference datagrams received so far: those that can be mapped to twin time
    /// are recorded and wait for the twin in `reference_ready`.
    fn take_reference(&mut self, now_ns: u64) -> anyhow::Result<()> {
        let Some(r) = self.reference.as_mut() else {
            return Ok(());
        };
        r.take_ready();
        let assembler = &self.assembler;
        let recorder = &mut self.recorder;
        let ready = &mut self.reference_ready;
        r.drain(
            self.last_frame_ns,
            |ns| assembler.mocap_to_twin_ns(ns),
            |time_ns, position_m| {
                if let Some(rec) = recorder.as_mut() {
                    rec.write_reference(time_ns, now_ns, nalgebra::Point3::from(position_m))?;
                }
                ready.push_back((time_ns, position_m.xy()));
                Ok(())
            },
        )
    }

    fn counts_text(&self) -> String {
        let a = self.assembler.counts();
        format!(
            "dropped {} late {} gaps {}",
            self.dropped, a.late_frames, a.frame_number_gaps
        )
    }
}

/// Polls `future` once: its output if it is ready now, `None` if it would wait (it is then
/// dropped, which the NatNet client's `next_event` allows: it is cancel-safe).
fn ready_now<F: std::future::Future>(future: F) -> Option<F::Output> {
    let mut future = std::pin::pin!(future);
    let mut cx = std::task::Context::from_waker(std::task::Waker::noop());
    match future.as_mut().poll(&mut cx) {
        std::task::Poll::Ready(output) => Some(output),
        std::task::Poll::Pending => None,
    }
}

/// The twin side: the engine, the sinks' bookkeeping, the meters, alerts and status line.
struct Twin<'o> {
    engine: Engine,
    config: &'o TwinConfig,
    /// Made before the first frame arrives (an eigen-decomposition of G: milliseconds for 100
    /// drones, which the first frame would otherwise wait for).
    formation_report: String,
    printer: EventPrinter<'o>,
    /// The frames kept for diagnosing deviations as they end.
    diagnosis: DiagnosisState,
    names: Vec<String>,
    status: StatusLine,
    session: Meter,
    period: Meter,
    last_status: Instant,
    started: Instant,
    alerts: Vec<ActiveAlert>,
    now_active: Vec<ActiveAlert>,
    set_up: bool,
    frames_processed: u64,
}

impl Twin<'_> {
    /// Runs the engine on one frame, records its latency, prints new alerts.
    fn process(&mut self, pending: Pending, sink: &mut dyn TwinSink) -> anyhow::Result<()> {
        let Pending {
            frame,
            received,
            system_latency_s,
        } = pending;
        if !self.set_up {
            let report = std::mem::take(&mut self.formation_report);
            sink.setup(
                &self
                    .engine
                    .setup(self.config.toml.clone(), report, frame.time_ns),
            )?;
            self.set_up = true;
        }
        let mut both = Both(sink, &mut self.printer);
        let mut diagnoser = Diagnoser {
            inner: &mut both,
            state: &mut self.diagnosis,
        };
        if self
            .engine
            .process_frame(Nanos(frame.time_ns), &frame.poses, &mut diagnoser)?
        {
            self.frames_processed += 1;
            let latency = received.elapsed();
            let receipt_ns = nanos_since(self.started, received);
            self.session.record(receipt_ns, latency, system_latency_s);
            self.period.record(receipt_ns, latency, system_latency_s);
            self.engine.active_alerts_into(&mut self.now_active);
            for a in self.now_active.iter().filter(|a| !self.alerts.contains(a)) {
                self.status.println(
                    &mut self.printer.out,
                    &format!("ALERT {}", a.describe(&self.names)),
                );
            }
            std::mem::swap(&mut self.alerts, &mut self.now_active);
        }
        Ok(())
    }

    /// Prints the lines the network side collected.
    fn print(&mut self, notes: &mut Vec<String>) {
        for note in notes.drain(..) {
            self.status.println(&mut self.printer.out, &note);
        }
    }

    /// Refreshes the status line once a second.
    fn update_status(&mut self, counts: &str) {
        if self.last_status.elapsed() >= Duration::from_secs(1) {
            self.status
                .update(&self.period.summary(), counts, &self.alerts, &self.names);
            self.period.reset();
            self.last_status = Instant::now();
        }
    }
}

/// Runs a live session of the twin of `config` into `sink`, printing events and alerts to
/// `out` as they happen. Returns when the session ends (Ctrl-C, SIGTERM or `duration_s`).
///
/// What fails is the session's output ([`TwinError::Output`]: the network, the recording).
pub fn run(
    config: &TwinConfig,
    options: &LiveOptions,
    sink: &mut dyn TwinSink,
    out: &mut dyn Write,
) -> Result<LiveSessionReport, crate::TwinError> {
    run_session(config, options, sink, out).map_err(|e| crate::TwinError::output(&*e))
}

fn run_session(
    config: &TwinConfig,
    options: &LiveOptions,
    sink: &mut dyn TwinSink,
    out: &mut dyn Write,
) -> anyhow::Result<LiveSessionReport> {
    let names: Vec<String> = config
        .scenario
        .drones
        .iter()
        .map(|d| d.name.clone())
        .collect();
    let mut network = Network {
        assembler: FrameAssembler::new(&names, config.reader.bodies.as_ref()),
        recorder: options
            .record
            .as_deref()
            .map(|path| LiveRecorder::create(path).and_then(RecorderThread::spawn))
            .transpose()?,
        backlog: VecDeque::new(),
        capacity: options.queue_frames.max(1),
        dropped: 0,
        stall: stall::StallWatch::new(config.params.tracking_loss_s),
        stall_notes: Vec::new(),
        reference: None,
        reference_ready: VecDeque::new(),
        last_frame_ns: 0,
    };
    let mut twin = Twin {
        engine: Engine::new(config.scenario.clone(), config.params.clone())?,
        diagnosis: DiagnosisState::new(&config.scenario, &config.params),
        config,
        formation_report: formation_report(&config.scenario),
        printer: EventPrinter {
            drones: names.clone(),
            out,
        },
        names,
        status: StatusLine::new(options.status_line),
        session: Meter::new(),
        period: Meter::new(),
        last_status: Instant::now(),
        started: Instant::now(),
        alerts: Vec::new(),
        now_active: Vec::new(),
        set_up: false,
        frames_processed: 0,
    };
    if let Some((_, window_s)) = options.reference_udp {
        twin.engine.use_recorded_reference(window_s);
    }
    if config.auto_start {
        // Frames are held until the leader has moved; then the twin re-initializes and says so.
        twin.engine.align_start_automatically();
    }
    let mut reference_report = None;
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .context("starting the network runtime")?;
    let client_config = &options.client;
    let duration = options.duration_s.map(Duration::from_secs_f64);
    let mut client_stats = ClientStats::default();
    // On an error in the loop (a sink failed) the raw recording is still finalized below.
    let looped: anyhow::Result<()> = runtime.block_on(async {
        let mut client = NatNetClient::start(client_config.clone())
            .await
            .context("starting the NatNet client")?;
        network.reference = match options.reference_udp {
            Some((address, _)) => Some(ReferenceReceiver::bind(address).await?),
            None => None,
        };
        let local = client
            .local_command_addr()
            .map_or_else(|_| "?".to_owned(), |a| a.to_string());
        let mut notes = vec![format!(
            "connecting to NatNet server {}:{} ({}) from {local}",
            client_config.server_ip,
            client_config.command_port,
            describe_transport(client_config)
        )];
        if twin.engine.is_aligning() {
            notes.push(format!(
                "reference.start = \"auto\": the drones are not judged until the leader has moved \
                 for {} s; then the start is estimated and the twin re-initialized from the first \
                 frame",
                crate::align::WINDOW_S
            ));
        }
        let stop = stop_signal(duration);
        tokio::pin!(stop);
        // Wakes the loop when no frames come, for the status line.
        let mut tick = tokio::time::interval(Duration::from_millis(250));
        let result = loop {
            twin.print(&mut notes);
            tokio::select! {
                // Polled first, so that a stop is seen even while frames keep the twin busy.
                biased;
                () = &mut stop => break Ok(()),
                _ = tick.tick() => {}
                event = client.next_event() => {
                    let taken = event
                        .map_err(anyhow::Error::from)
                        .and_then(|event| network.take(event, client.now_ns(), &mut notes));
                    if let Err(e) = taken {
                        break Err(e);
                    }
                }
                () = readable(network.reference.as_ref()) => {
                    if let Err(e) = network.take_reference(client.now_ns()) {
                        break Err(e);
                    }
                }
                // Frames wait: do not wait for the next event before running the twin.
                () = std::future::ready(()), if !network.backlog.is_empty() => {}
            }
            // The twin runs here, on the thread that received the frame: handing it to another
            // thread cost a wake-up of ~50 µs (median) on this kind of machine. Whatever arrived
            // meanwhile is taken after each frame, so the backlog stays bounded and drops
            // counted. At most PROCESS_BATCH frames per turn, so that the loop keeps checking
            // for a stop and refreshing the status line when the twin cannot keep up.
            let processed = (|| -> anyhow::Result<()> {
                for _ in 0..PROCESS_BATCH {
                    pass_reference(&mut network, &mut twin.engine);
                    let Some(pending) = network.backlog.pop_front() else {
                        break;
                    };
                    twin.process(pending, sink)?;
                    network.take_ready(&mut client, &mut notes)?;
                }
                Ok(())
            })();
            if let Err(e) = processed {
                break Err(e);
            }
            let last_frame_s = twin.engine.last_frame_s().unwrap_or(0.0);
            if let Some(alert) = network.stall.check(Instant::now(), last_frame_s) {
                notes.push(alert.clone());
                network.stall_notes.push((alert, true));
            }
            if twin.set_up {
                let given = network
                    .stall_notes
                    .drain(..)
                    .try_for_each(|(text, warning)| {
                        sink.monitor_note(last_frame_s, &text, warning)
                    });
                if let Err(e) = given {
                    break Err(e);
                }
            }
            twin.update_status(&network.counts_text());
        };
        // Stopped: the frames already received still go through the twin.
        let result = result.and_then(|()| {
            while let Some(pending) = network.backlog.pop_front() {
                pass_reference(&mut network, &mut twin.engine);
                twin.process(pending, sink)?;
            }
            Ok(())
        });
        twin.print(&mut notes);
        client_stats = client.stats();
        reference_report = network.reference.as_ref().map(ReferenceReceiver::report);
        result
    });
    twin.status.finish();
    // The raw recording is finalized whatever happened in the loop: every frame handed over is
    // written, then the summary.
    let recorded = network
        .recorder
        .take()
        .map(|mut thread| -> anyhow::Result<u64> {
            let r = thread.stop()?;
            let mut metadata = BTreeMap::new();
            metadata.insert("source".to_owned(), "quadtwin live (NatNet)".to_owned());
            metadata.insert(
                "frame".to_owned(),
                "world Z up (converted from the server's up axis)".to_owned(),
            );
            metadata.insert(
                "assembly".to_owned(),
                serde_json::to_string(network.assembler.counts()).unwrap_or_default(),
            );
            metadata.insert(
                "client".to_owned(),
                serde_json::to_string(&ClientStatsReport::from(&client_stats)).unwrap_or_default(),
            );
            let poses = r.poses();
            r.finish("quadtwin_live", metadata)?;
            Ok(poses)
        });
    // The loop's error first: a recorder that failed gave its error there too.
    looped?;
    let poses_recorded = recorded.transpose()?.unwrap_or(0);
    let mut report = finish(twin, network, sink, client_stats, poses_recorded)?;
    report.reference = reference_report;
    Ok(report)
}

/// Completes when the reference stream has a datagram (never without one).
async fn readable(reference: Option<&ReferenceReceiver>) {
    match reference {
        Some(r) => r.readable().await,
        None => std::future::pending().await,
    }
}

/// Hands the reference samples taken so far to the twin (before each frame: the socket is read
/// after each frame is taken, so the twin has every sample sent before the frame).
fn pass_reference(network: &mut Network, engine: &mut Engine) {
    for (time_ns, xy_m) in network.reference_ready.drain(..) {
        engine.push_reference(Nanos(time_ns), xy_m);
    }
}

/// Ends the engine and the sinks; the session's report.
fn finish(
    mut twin: Twin<'_>,
    network: Network,
    sink: &mut dyn TwinSink,
    client: ClientStats,
    poses_recorded: u64,
) -> anyhow::Result<LiveSessionReport> {
    if twin.set_up {
        let mut both = Both(sink, &mut twin.printer);
        let mut diagnoser = Diagnoser {
            inner: &mut both,
            state: &mut twin.diagnosis,
        };
        twin.engine.finish(&mut diagnoser)?;
    } else {
        sink.finish()?;
    }
    Ok(LiveSessionReport {
        frames_processed: twin.frames_processed,
        frames_dropped_queue_full: network.dropped,
        assembly: network.assembler.counts().clone(),
        client: ClientStatsReport::from(&client),
        meter: twin.session.summary(),
        poses_recorded,
        connections: client.connects,
        stream_stalls: network.stall.stalls.len() as u64,
        stream_stall_intervals: network.stall.stalls.clone(),
        rerun_frames_skipped: 0,
        reference: None,
    })
}

fn nanos_since(origin: Instant, t: Instant) -> u64 {
    u64::try_from(t.saturating_duration_since(origin).as_nanos()).unwrap_or(u64::MAX)
}

fn describe_transport(config: &ClientConfig) -> String {
    match config.transport {
        quadtwin_ingest::natnet::Transport::Unicast => "unicast".to_owned(),
        quadtwin_ingest::natnet::Transport::Multicast { group, data_port } => {
            format!("multicast {group}:{data_port}")
        }
    }
}

/// Completes on Ctrl-C, SIGTERM or after `duration`.
async fn stop_signal(duration: Option<Duration>) {
    let timer = async {
        match duration {
            Some(d) => tokio::time::sleep(d).await,
            None => std::future::pending().await,
        }
    };
    #[cfg(unix)]
    let terminate = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending().await,
        }
    };
    #[cfg(not(unix))]
    let terminate = std::future::pending::<()>();
    tokio::select! {
        () = timer => {}
        _ = tokio::signal::ctrl_c() => {}
        () = terminate => {}
    }
}

/// Prints each event when it ends, as one line.
struct EventPrinter<'a> {
    drones: Vec<String>,
    out: &'a mut dyn Write,
}

impl TwinSink for EventPrinter<'_> {
    fn setup(&mut self, _: &TwinSetup) -> anyhow::Result<()> {
        Ok(())
    }
    fn frame(&mut self, _: &TwinFrame) -> anyhow::Result<()> {
        Ok(())
    }
    fn event(&mut self, event: &TwinEvent) -> anyhow::Result<()> {
        writeln!(
            self.out,
            "EVENT {} {}",
            event.kind(),
            event.describe(&self.drones)
        )?;
        Ok(())
    }
    fn diagnosis(
        &mut self,
        event: &TwinEvent,
        diagnosis: &crate::diagnosis::Diagnosis,
    ) -> anyhow::Result<()> {
        let drone = self.drones.get(event.drone()).cloned().unwrap_or_default();
        writeln!(self.out, "DIAGNOSIS {drone}: {}", diagnosis.text())?;
        self.out.flush()?;
        Ok(())
    }
    fn aligned(&mut self, alignment: &crate::align::AlignmentReport) -> anyhow::Result<()> {
        writeln!(self.out, "ALIGNED {}", alignment.describe())?;
        self.out.flush()?;
        Ok(())
    }
    fn finish(&mut self) -> anyhow::Result<()> {
        self.out.flush()?;
        Ok(())
    }
}

/// Two sinks, in order.
struct Both<'a, 'b>(&'a mut dyn TwinSink, &'a mut EventPrinter<'b>);

impl TwinSink for Both<'_, '_> {
    fn setup(&mut self, setup: &TwinSetup) -> anyhow::Result<()> {
        self.0.setup(setup)?;
        self.1.setup(setup)
    }
    fn frame(&mut self, frame: &TwinFrame) -> anyhow::Result<()> {
        self.0.frame(frame)?;
        self.1.frame(frame)
    }
    fn event(&mut self, event: &TwinEvent) -> anyhow::Result<()> {
        self.0.event(event)?;
        self.1.event(event)
    }
    fn onboard(&mut self, sample: &crate::engine::OnboardSample) -> anyhow::Result<()> {
        self.0.onboard(sample)
    }
    fn aligned(&mut self, alignment: &crate::align::AlignmentReport) -> anyhow::Result<()> {
        self.0.aligned(alignment)?;
        self.1.aligned(alignment)
    }
    fn diagnosis(
        &mut self,
        event: &TwinEvent,
        diagnosis: &crate::diagnosis::Diagnosis,
    ) -> anyhow::Result<()> {
        self.0.diagnosis(event, diagnosis)?;
        self.1.diagnosis(event, diagnosis)
    }
    fn monitor_note(&mut self, time_s: f64, text: &str, warning: bool) -> anyhow::Result<()> {
        self.0.monitor_note(time_s, text, warning)
    }
    fn finish(&mut self) -> anyhow::Result<()> {
        self.0.finish()?;
        self.1.finish()
    }
}

/// The terminal status line (stderr, hidden off a terminal); lines printed through it do not
/// tear it.
struct StatusLine {
    bar: Option<ProgressBar>,
}

impl StatusLine {
    fn new(enabled: bool) -> Self {
        let bar = (enabled && std::io::stderr().is_terminal()).then(|| {
            let bar = ProgressBar::with_draw_target(None, ProgressDrawTarget::stderr());
            bar.set_style(
                ProgressStyle::with_template("{spinner} {msg}")
                    .unwrap_or_else(|_| ProgressStyle::default_spinner()),
            );
            bar.set_message("waiting for frames");
            bar
        });
        Self { bar }
    }

    fn println(&self, out: &mut dyn Write, line: &str) {
        match &self.bar {
            Some(bar) => bar.suspend(|| {
                let _ = writeln!(out, "{line}");
                let _ = out.flush();
            }),
            None => {
                let _ = writeln!(out, "{line}");
                let _ = out.flush();
            }
        }
    }

    fn update(
        &self,
        period: &MeterSummary,
        counts: &str,
        alerts: &[ActiveAlert],
        drones: &[String],
    ) {
        if let Some(bar) = &self.bar {
            bar.set_message(status_text(period, counts, alerts, drones));
            bar.tick();
        }
    }

    fn finish(&self) {
        if let Some(bar) = &self.bar {
            bar.finish_and_clear();
        }
    }
}

/// The status line's text for one period; `counts` are the stream's drops, late frames, gaps.
pub fn status_text(
    period: &MeterSummary,
    counts: &str,
    alerts: &[ActiveAlert],
    drones: &[String],
) -> String {
    let alerts = if alerts.is_empty() {
        "none".to_owned()
    } else {
        alerts
            .iter()
            .map(|a| a.describe(drones))
            .collect::<Vec<_>>()
            .join(", ")
    };
    format!(
        "{:.0} Hz (jitter {:.2} ms) | latency p50 {:.3} ms p99 {:.3} ms | {counts} | alerts: {alerts}",
        period.rate_hz, period.jitter_ms, period.latency_p50_ms, period.latency_p99_ms
    )
}

/// The session's counters as a short table for the terminal.
pub fn session_table(report: &LiveSessionReport) -> String {
    let a = &report.assembly;
    let m = &report.meter;
    let mut out = String::new();
    out.push_str(&format!(
        "live session: {} frames processed ({:.0} Hz, jitter {:.2} ms), {} connection(s)\n",
        report.frames_processed, m.rate_hz, m.jitter_ms, report.connections
    ));
    out.push_str(&format!(
        "latency receipt → sinks: p50 {:.3} ms, p99 {:.3} ms, max {:.3} ms\n",
        m.latency_p50_ms, m.latency_p99_ms, m.latency_max_ms
    ));
    if let (Some(p50), Some(p99)) = (m.system_latency_p50_ms, m.system_latency_p99_ms) {
        out.push_str(&format!(
            "Motive latency (mid-exposure → transmit): p50 {p50:.3} ms, p99 {p99:.3} ms\n"
        ));
    }
    out.push_str(&format!(
        "dropped (queue full) {}, late {}, frame-number gaps {}, clock jumps {}, bad timestamps {}, untracked poses {}, duplicate poses {}\n",
        report.frames_dropped_queue_full,
        a.late_frames,
        a.frame_number_gaps,
        a.clock_jumps,
        a.bad_timestamps,
        a.untracked_poses,
        a.duplicate_poses
    ));
    if report.rerun_frames_skipped > 0 {
        out.push_str(&format!(
            "Rerun output fell behind: {} frames left out of it (the twin processed them)\n",
            report.rerun_frames_skipped
        ));
    }
    for (body, n) in &a.unknown_bodies {
        out.push_str(&format!(
            "rigid body {body:?} is no configured drone: {n} poses ignored\n"
        ));
    }
    let c = &report.client;
    out.push_str(&format!(
        "NatNet {}: {} datagrams, {} decode errors, {} duplicate and {} out-of-order frames, {} from other hosts and {} from other ports of the server dropped, {} contradicting server infos ignored\n",
        c.stats
            .version
            .map_or_else(|| "?".to_owned(), |v| v.to_string()),
        c.stats.datagrams_received,
        c.decode_errors_total,
        c.stats.duplicate_frames,
        c.stats.out_of_order_frames,
        c.stats.foreign_datagrams,
        c.stats.foreign_port_datagrams,
        c.stats.contradicting_server_info
    ));
    out
}

#[cfg(test)]
mod tests {
    use nalgebra::{Point3, UnitQuaternion};
    use quadtwin_ingest::natnet::{LiveFrame, LivePose};

    use super::*;

    fn frame(number: i32) -> ClientEvent {
        ClientEvent::Frame(LiveFrame {
            frame_number: number,
            received_ns: 1_000_000_000 + u64::from(number.unsigned_abs()) * 4_000_000,
            server_timestamp_s: f64::from(number) * 0.004,
            latency_s: None,
            bodies: vec![LivePose {
                name: "uav1".to_owned(),
                id: 1,
                pose: quadtwin_model::MeasuredPose::new(
                    Point3::new(0.0, 0.0, 1.0),
                    UnitQuaternion::identity(),
                ),
                mean_error_m: 0.0,
                tracking_valid: true,
            }],
        })
    }

    #[test]
    fn frames_beyond_the_backlog_are_dropped_and_counted_the_first_wait_in_order() {
        let mut network = Network {
            assembler: FrameAssembler::new(&["uav1".to_owned()], None),
            recorder: None,
            backlog: VecDeque::new(),
            capacity: 3,
            dropped: 0,
            stall: stall::StallWatch::new(0.5),
            stall_notes: Vec::new(),
            reference: None,
            reference_ready: VecDeque::new(),
            last_frame_ns: 0,
        };
        let mut notes = Vec::new();
        for k in 1..=5 {
            network.take(frame(k), 2_000_000_000, &mut notes).unwrap();
        }
        assert_eq!(network.backlog.len(), 3);
        assert_eq!(network.dropped, 2);
        let times: Vec<u64> = network.backlog.iter().map(|p| p.frame.time_ns).collect();
        assert!(
            times.windows(2).all(|w| w[1] - w[0] == 4_000_000),
            "{times:?}"
        );
        assert_eq!(network.counts_text(), "dropped 2 late 0 gaps 0");
        // Taking one makes room for one.
        network.backlog.pop_front();
        network.take(frame(6), 2_000_000_000, &mut notes).unwrap();
        assert_eq!((network.backlog.len(), network.dropped), (3, 2));
        network
            .take(ClientEvent::Disconnected, 0, &mut notes)
            .unwrap();
        assert_eq!(notes, ["server silent: reconnecting"]);
        // A dropped frame was assembled (and recorded) first: counted once, as dropped, not
        // as a gap in the stream.
        let counts = network.assembler.counts();
        assert_eq!((counts.frames_in, counts.frame_number_gaps), (6, 0));
    }

    #[test]
    fn a_future_that_is_ready_now_gives_its_output_and_one_that_waits_gives_none() {
        assert_eq!(ready_now(async { 7 }), Some(7));
        assert_eq!(ready_now(std::future::pending::<u8>()), None);
    }
}
