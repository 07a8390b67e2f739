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
mod network;
pub mod offload;
pub mod recorder;
pub mod reference;
pub mod stall;
mod terminal;
mod twin_side;

use std::collections::{BTreeMap, VecDeque};
use std::io::Write;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use quadtwin_ingest::Nanos;
use quadtwin_ingest::natnet::{ClientConfig, ClientStats, NatNetClient};
use serde::Serialize;

use self::assemble::{AssemblyCounts, FrameAssembler};
use self::metrics::MeterSummary;
use self::network::Network;
use self::recorder::{LiveRecorder, RecorderThread};
use self::reference::{ReferenceReceiver, ReferenceStreamReport};
pub use self::terminal::{session_table, status_text};
use self::twin_side::Twin;
use crate::engine::TwinSink;
use crate::error::Context as _;
use crate::frames::{DroneIndex, FramePipeline};
use crate::twin_config::TwinConfig;

/// Frames that may wait for the twin before new ones are dropped.
pub const DEFAULT_QUEUE_FRAMES: usize = 1024;

/// Frames the twin takes from the backlog before the loop looks for a stop again.
const PROCESS_BATCH: usize = 64;

/// Client events taken at most between two frames of the twin.
pub(crate) const TAKE_BATCH: usize = 256;

/// How long a stopped monitor keeps taking what is already in the socket's buffer.
const STOP_DRAIN: Duration = Duration::from_secs(2);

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
    run_session(config, options, sink, out).map_err(crate::TwinError::output)
}

fn run_session(
    config: &TwinConfig,
    options: &LiveOptions,
    sink: &mut dyn TwinSink,
    out: &mut dyn Write,
) -> crate::error::Result<LiveSessionReport> {
    let names: Vec<String> = config
        .scenario
        .drones
        .iter()
        .map(|d| d.name.clone())
        .collect();
    let drones = DroneIndex::new(names.clone(), config.reader.bodies.as_ref());
    let mut network = Network {
        assembler: FrameAssembler::new(drones),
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
        last_frame: Nanos(0),
    };
    let mut twin = Twin::new(config, options, names, out)?;
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .context("starting the network runtime")?;
    let mut client_stats = ClientStats::default();
    let mut reference_report = None;
    // On an error in the loop (a sink failed) the raw recording is still finalized below.
    let looped = runtime.block_on(session(
        &mut network,
        &mut twin,
        sink,
        options,
        (&mut client_stats, &mut reference_report),
    ));
    twin.status.finish();
    // The raw recording is finalized whatever happened in the loop: every frame handed over is
    // written, then the summary.
    let recorded = finalize_recording(&mut network, &client_stats);
    // The loop's error first: a recorder that failed gave its error there too.
    looped?;
    let poses_recorded = recorded.transpose()?.unwrap_or(0);
    twin.finish(sink)?;
    Ok(LiveSessionReport {
        frames_processed: twin.pipeline.frames(),
        frames_dropped_queue_full: network.dropped,
        assembly: network.assembler.counts().clone(),
        client: ClientStatsReport::from(&client_stats),
        meter: twin.session.summary(),
        poses_recorded,
        connections: client_stats.connects,
        stream_stalls: network.stall.stalls.len() as u64,
        stream_stall_intervals: network.stall.stalls.clone(),
        rerun_frames_skipped: 0,
        reference: reference_report,
    })
}

/// The session on the network runtime: the client started, the loop until a stop, the frames
/// already received through the twin; the client's counters and the reference stream's
/// report into `ended`.
async fn session(
    network: &mut Network,
    twin: &mut Twin<'_>,
    sink: &mut dyn TwinSink,
    options: &LiveOptions,
    ended: (&mut ClientStats, &mut Option<ReferenceStreamReport>),
) -> crate::error::Result<()> {
    let client_config = &options.client;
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
    if twin.pipeline.is_aligning() {
        notes.push(format!(
            "reference.start = \"auto\": the drones are not judged until the leader has moved \
             for {} s; then the start is estimated and the twin re-initialized from the first \
             frame",
            crate::align::WINDOW_S
        ));
    }
    let duration = options.duration_s.map(Duration::from_secs_f64);
    let result = turns(network, twin, sink, &mut client, &mut notes, duration).await;
    let result =
        result.and_then(|()| drain_after_stop(network, twin, sink, &mut client, &mut notes));
    twin.print(&mut notes);
    *ended.0 = client.stats();
    *ended.1 = network.reference.as_ref().map(ReferenceReceiver::report);
    result
}

/// The loop until Ctrl-C, SIGTERM or `duration`: events taken, frames through the twin,
/// stalls noted, the status line refreshed.
async fn turns(
    network: &mut Network,
    twin: &mut Twin<'_>,
    sink: &mut dyn TwinSink,
    client: &mut NatNetClient,
    notes: &mut Vec<String>,
    duration: Option<Duration>,
) -> crate::error::Result<()> {
    let stop = stop_signal(duration);
    tokio::pin!(stop);
    // Wakes the loop when no frames come, for the status line.
    let mut tick = tokio::time::interval(Duration::from_millis(250));
    loop {
        twin.print(notes);
        tokio::select! {
            // Polled first, so that a stop is seen even while frames keep the twin busy.
            biased;
            () = &mut stop => return Ok(()),
            _ = tick.tick() => {}
            event = client.next_event() => {
                network.take(event?, client.now_ns(), notes)?;
            }
            () = readable(network.reference.as_ref()) => {
                network.take_reference(client.now_ns())?;
            }
            // Frames wait: do not wait for the next event before running the twin.
            () = std::future::ready(()), if !network.backlog.is_empty() => {}
        }
        // The twin runs here, on the thread that received the frame: handing it to another
        // thread cost a wake-up of ~50 µs (median) on this kind of machine. Whatever arrived
        // meanwhile is taken after each frame, so the backlog stays bounded and drops
        // counted. At most PROCESS_BATCH frames per turn, so that the loop keeps checking
        // for a stop and refreshing the status line when the twin cannot keep up.
        for _ in 0..PROCESS_BATCH {
            pass_reference(network, &mut twin.pipeline);
            let Some(pending) = network.backlog.pop_front() else {
                break;
            };
            twin.process(pending, sink)?;
            network.take_ready(client, notes)?;
        }
        let last_frame_s = twin.pipeline.engine().last_frame_s().unwrap_or(0.0);
        if let Some(alert) = network.stall.check(Instant::now(), last_frame_s) {
            notes.push(alert.clone());
            network.stall_notes.push((alert, true));
        }
        if twin.pipeline.is_set_up() {
            for (text, warning) in network.stall_notes.drain(..) {
                sink.monitor_note(last_frame_s, &text, warning)?;
            }
        }
        twin.update_status(&network.counts_text());
    }
}

/// Stopped: the frames already received go through the twin, those in the backlog and those
/// still in the socket's buffer (a monitor behind the stream when Ctrl-C came would otherwise
/// leave the flight's last frames out of the report), for at most [`STOP_DRAIN`]: a stream that
/// goes on is cut there.
fn drain_after_stop(
    network: &mut Network,
    twin: &mut Twin<'_>,
    sink: &mut dyn TwinSink,
    client: &mut NatNetClient,
    notes: &mut Vec<String>,
) -> crate::error::Result<()> {
    let deadline = Instant::now() + STOP_DRAIN;
    loop {
        network.take_ready(client, notes)?;
        network.take_reference(client.now_ns())?;
        if network.backlog.is_empty() {
            return Ok(());
        }
        while let Some(pending) = network.backlog.pop_front() {
            pass_reference(network, &mut twin.pipeline);
            twin.process(pending, sink)?;
        }
        if Instant::now() > deadline {
            return Ok(());
        }
    }
}

/// Stops the raw recording's thread and writes the file's summary with the session's
/// counters; the poses recorded (`None`: no `--record`).
fn finalize_recording(
    network: &mut Network,
    client_stats: &ClientStats,
) -> Option<crate::error::Result<u64>> {
    let assembly = network.assembler.counts();
    network.recorder.take().map(|mut thread| {
        let r = thread.stop()?;
        let mut metadata = BTreeMap::new();
        metadata.insert("source".to_owned(), "quadtwin live (NatNet)".to_owned());
        metadata.insert(
            "frame".to_owned(),
            "world Z up (converted from the server's up axis)".to_owned(),
        );
        metadata.insert(
            "assembly".to_owned(),
            serde_json::to_string(assembly).unwrap_or_default(),
        );
        metadata.insert(
            "client".to_owned(),
            serde_json::to_string(&ClientStatsReport::from(client_stats)).unwrap_or_default(),
        );
        let poses = r.poses();
        r.finish("quadtwin_live", metadata)?;
        Ok(poses)
    })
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
fn pass_reference(network: &mut Network, pipeline: &mut FramePipeline) {
    for (time, xy_m) in network.reference_ready.drain(..) {
        pipeline.push_reference(time, xy_m);
    }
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
