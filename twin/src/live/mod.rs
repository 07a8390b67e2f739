//! `quadtwin live`: the lockstep twin of the replay, fed frame by frame from OptiTrack Motive
//! over NatNet, with alerts as they happen.
//!
//! Two threads and one bounded queue:
//!
//! - the **network thread** runs the NatNet client ([`quadtwin_ingest::natnet`], tokio on a
//!   current-thread runtime), maps each frame onto the twin's clock and drones
//!   ([`assemble`]), writes it to the raw recording ([`recorder`], `--record`), and offers it
//!   to the queue without ever blocking: when the twin falls behind, the frame is dropped and
//!   counted (the raw recording still has it);
//! - the **twin thread** (the caller's) takes frames off the queue, runs the same
//!   [`Engine`] as the replay, feeds the sinks (Rerun, report), prints events and alert
//!   onsets as they happen, measures latency from receipt to the sinks ([`metrics`]) and keeps
//!   a status line.
//!
//! The session ends on Ctrl-C or SIGTERM, or after `duration_s`; every file is then finalized.
//! The client reconnects by itself when the server goes away and comes back.

pub mod assemble;
pub mod metrics;
pub mod offload;
pub mod recorder;

use std::collections::BTreeMap;
use std::io::{IsTerminal as _, Write};
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{self, RecvTimeoutError, SyncSender, TrySendError};
use std::time::{Duration, Instant};

use anyhow::Context as _;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use quadtwin_ingest::natnet::{ClientConfig, ClientEvent, ClientStats, NatNetClient};
use serde::Serialize;

use self::assemble::{AssembledFrame, AssemblyCounts, FrameAssembler};
use self::metrics::{Meter, MeterSummary};
use self::recorder::LiveRecorder;
use crate::check::formation_report;
use crate::engine::{ActiveAlert, Engine, TwinEvent, TwinFrame, TwinSetup, TwinSink};
use crate::twin_config::TwinConfig;

/// Frames the queue between the network and the twin holds before new ones are dropped.
pub const DEFAULT_QUEUE_FRAMES: usize = 1024;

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

/// What the network thread hands the twin.
enum Inbound {
    Frame {
        frame: AssembledFrame,
        received: Instant,
        system_latency_s: Option<f64>,
    },
    Note(String),
}

/// Counters the network thread publishes for the status line.
#[derive(Debug, Default)]
struct SharedCounts {
    /// Set by the twin thread when it stops (e.g. a sink failed).
    stop: std::sync::atomic::AtomicBool,
    dropped: AtomicU64,
    late: AtomicU64,
    gaps: AtomicU64,
}

impl SharedCounts {
    fn publish(&self, dropped: u64, assembly: &AssemblyCounts) {
        self.dropped.store(dropped, Ordering::Relaxed);
        self.late.store(assembly.late_frames, Ordering::Relaxed);
        self.gaps
            .store(assembly.frame_number_gaps, Ordering::Relaxed);
    }

    fn text(&self) -> String {
        format!(
            "dropped {} late {} gaps {}",
            self.dropped.load(Ordering::Relaxed),
            self.late.load(Ordering::Relaxed),
            self.gaps.load(Ordering::Relaxed)
        )
    }
}

/// What the network thread reports when it ends.
#[derive(Debug, Default)]
struct NetworkSummary {
    assembly: AssemblyCounts,
    client: ClientStats,
    dropped: u64,
    recorded: u64,
}

/// Runs a live session of the twin of `config` into `sink`, printing events and alerts to
/// `out` as they happen. Returns when the session ends (Ctrl-C, SIGTERM or `duration_s`).
pub fn run(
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
    let assembler = FrameAssembler::new(&names, config.reader.bodies.as_ref());
    let recorder = options
        .record
        .as_deref()
        .map(LiveRecorder::create)
        .transpose()?;
    let (tx, rx) = mpsc::sync_channel::<Inbound>(options.queue_frames.max(1));
    let client_config = options.client.clone();
    let duration = options.duration_s.map(Duration::from_secs_f64);
    let counts = Arc::new(SharedCounts::default());
    let shared = Arc::clone(&counts);
    let network = std::thread::Builder::new()
        .name("natnet".into())
        .spawn(move || network_thread(client_config, assembler, recorder, tx, duration, &shared))
        .context("starting the network thread")?;

    let mut engine = Engine::new(config.scenario.clone(), config.params.clone())?;
    let mut printer = EventPrinter {
        drones: names.clone(),
        out,
    };
    let status = StatusLine::new(options.status_line);
    let mut session = Meter::new();
    let mut period = Meter::new();
    let mut last_status = Instant::now();
    let mut alerts: Vec<ActiveAlert> = Vec::new();
    let mut now_active: Vec<ActiveAlert> = Vec::new();
    let mut set_up = false;
    let mut frames_processed = 0u64;
    let started = Instant::now();
    // On an error here (a sink failed) the network thread is still stopped and joined below,
    // so that the raw recording is finalized.
    let mut twin_loop = || -> anyhow::Result<()> {
        loop {
            match rx.recv_timeout(Duration::from_millis(100)) {
                Ok(Inbound::Frame {
                    frame,
                    received,
                    system_latency_s,
                }) => {
                    if !set_up {
                        sink.setup(&engine.setup(
                            config.toml.clone(),
                            formation_report(&config.scenario),
                            frame.time_ns,
                        ))?;
                        set_up = true;
                    }
                    let mut both = Both(sink, &mut printer);
                    if engine.process_frame(frame.time_ns, &frame.poses, &mut both)? {
                        frames_processed += 1;
                        let latency = received.elapsed();
                        let receipt_ns = nanos_since(started, received);
                        session.record(receipt_ns, latency, system_latency_s);
                        period.record(receipt_ns, latency, system_latency_s);
                        engine.active_alerts_into(&mut now_active);
                        for a in now_active.iter().filter(|a| !alerts.contains(a)) {
                            status.println(
                                &mut printer.out,
                                &format!("ALERT {}", a.describe(&names)),
                            );
                        }
                        std::mem::swap(&mut alerts, &mut now_active);
                    }
                }
                Ok(Inbound::Note(text)) => status.println(&mut printer.out, &text),
                Err(RecvTimeoutError::Timeout) => {}
                Err(RecvTimeoutError::Disconnected) => break,
            }
            if last_status.elapsed() >= Duration::from_secs(1) {
                status.update(&period.summary(), &counts.text(), &alerts, &names);
                period.reset();
                last_status = Instant::now();
            }
        }
        Ok(())
    };
    let looped = twin_loop();
    counts.stop.store(true, Ordering::Relaxed);
    drop(rx);
    status.finish();
    let net = network
        .join()
        .map_err(|_| anyhow::anyhow!("the network thread panicked"))?;
    looped?;
    let net = net?;
    if set_up {
        let mut both = Both(sink, &mut printer);
        engine.finish(&mut both)?;
    } else {
        sink.finish()?;
    }
    Ok(LiveSessionReport {
        frames_processed,
        frames_dropped_queue_full: net.dropped,
        assembly: net.assembly,
        client: ClientStatsReport::from(&net.client),
        meter: session.summary(),
        poses_recorded: net.recorded,
        connections: net.client.connects,
    })
}

fn nanos_since(origin: Instant, t: Instant) -> u64 {
    u64::try_from(t.saturating_duration_since(origin).as_nanos()).unwrap_or(u64::MAX)
}

/// The network side: client → assembler → recorder → queue, until stopped.
fn network_thread(
    client_config: ClientConfig,
    mut assembler: FrameAssembler,
    mut recorder: Option<LiveRecorder>,
    tx: SyncSender<Inbound>,
    duration: Option<Duration>,
    counts: &SharedCounts,
) -> anyhow::Result<NetworkSummary> {
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .context("starting the network runtime")?;
    let mut summary = NetworkSummary::default();
    let result: anyhow::Result<ClientStats> = runtime.block_on(async {
        let mut client = NatNetClient::start(client_config.clone())
            .await
            .context("starting the NatNet client")?;
        let _ = tx.try_send(Inbound::Note(format!(
            "connecting to NatNet server {}:{} ({})",
            client_config.server_ip,
            client_config.command_port,
            describe_transport(&client_config)
        )));
        let stop = stop_signal(duration);
        tokio::pin!(stop);
        let mut flush = tokio::time::interval(recorder::FLUSH_CHECK);
        loop {
            tokio::select! {
                () = &mut stop => break,
                _ = flush.tick() => {
                    if counts.stop.load(Ordering::Relaxed) {
                        break;
                    }
                    if let Some(r) = recorder.as_mut() {
                        r.flush_if_due()?;
                    }
                }
                event = client.next_event() => {
                    match event? {
                        ClientEvent::Frame(frame) => {
                            // Receipt as the client stamped it, on our monotonic clock.
                            let waited = client.now_ns().saturating_sub(frame.received_ns);
                            let now = Instant::now();
                            let received = now
                                .checked_sub(Duration::from_nanos(waited))
                                .unwrap_or(now);
                            let wall = frame.received_ns;
                            let Some(assembled) = assembler.accept(&frame, wall) else {
                                continue;
                            };
                            if let Some(r) = recorder.as_mut() {
                                r.write(&frame, assembled.time_ns, wall)?;
                            }
                            let inbound = Inbound::Frame {
                                frame: assembled,
                                received,
                                system_latency_s: frame.latency_s,
                            };
                            match tx.try_send(inbound) {
                                Ok(()) => {}
                                Err(TrySendError::Full(_)) => summary.dropped += 1,
                                Err(TrySendError::Disconnected(_)) => break,
                            }
                            counts.publish(summary.dropped, assembler.counts());
                        }
                        ClientEvent::Connected { server_info } => {
                            let v = server_info.app_version;
                            let _ = tx.try_send(Inbound::Note(format!(
                                "connected: {} {}.{}.{}, NatNet {}",
                                server_info.app_name,
                                v[0],
                                v[1],
                                v[2],
                                server_info.bitstream()
                            )));
                        }
                        ClientEvent::ModelsUpdated { names } => {
                            let _ = tx.try_send(Inbound::Note(format!(
                                "rigid bodies: {}",
                                names.join(", ")
                            )));
                        }
                        ClientEvent::Disconnected => {
                            let _ = tx.try_send(Inbound::Note(
                                "server silent: reconnecting".to_owned(),
                            ));
                        }
                    }
                }
            }
        }
        Ok(client.stats())
    });
    summary.client = result?;
    summary.assembly = assembler.counts().clone();
    if let Some(r) = recorder {
        summary.recorded = r.poses();
        let mut metadata = BTreeMap::new();
        metadata.insert("source".to_owned(), "quadtwin live (NatNet)".to_owned());
        metadata.insert(
            "frame".to_owned(),
            "world Z up (converted from the server's up axis)".to_owned(),
        );
        metadata.insert(
            "assembly".to_owned(),
            serde_json::to_string(&summary.assembly).unwrap_or_default(),
        );
        metadata.insert(
            "client".to_owned(),
            serde_json::to_string(&ClientStatsReport::from(&summary.client)).unwrap_or_default(),
        );
        r.finish("quadtwin_live", metadata)?;
    }
    Ok(summary)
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
    for (body, n) in &a.unknown_bodies {
        out.push_str(&format!(
            "rigid body {body:?} is no configured drone: {n} poses ignored\n"
        ));
    }
    let c = &report.client;
    out.push_str(&format!(
        "NatNet {}: {} datagrams, {} decode errors, {} duplicate and {} out-of-order frames, {} from other hosts\n",
        c.stats
            .version
            .map_or_else(|| "?".to_owned(), |v| v.to_string()),
        c.stats.datagrams_received,
        c.decode_errors_total,
        c.stats.duplicate_frames,
        c.stats.out_of_order_frames,
        c.stats.foreign_datagrams
    ));
    out
}
