//! `quadtwin live`: the twin fed frame by frame from Motive over NatNet.

use std::net::Ipv4Addr;
use std::path::PathBuf;

use quadtwin_ingest::UpAxis;
use quadtwin_ingest::natnet;
use quadtwin_twin::TwinError;
use quadtwin_twin::html_report::HtmlSink;

use super::{
    Failure, MulticastArgs, ReportArgs, RerunArgs, create_output_parents, fan_out, parse_up_axis,
    parse_version, print_web_url, runtime, twin_config, write_summary,
};

/// The arguments of `quadtwin live`.
#[derive(clap::Args)]
pub(crate) struct LiveArgs {
    /// Formation config (TOML, as in data/formation/); default: the paper's circle set-up.
    #[arg(long)]
    config: Option<PathBuf>,
    #[command(flatten)]
    natnet: NatNetClientArgs,
    /// Stop after this long, s (default: run until Ctrl-C).
    #[arg(long)]
    duration_s: Option<f64>,
    /// Write every received pose to this MCAP file (replayable with `quadtwin replay`).
    #[arg(long)]
    record: Option<PathBuf>,
    /// Frames queued between the network and the twin before new ones are dropped.
    #[arg(long, default_value_t = quadtwin_twin::live::DEFAULT_QUEUE_FRAMES)]
    queue_frames: usize,
    /// Receive the reference r(t) as UDP datagrams on this address (IP:PORT; see the
    /// README's "Live reference stream"); for a config with reference.kind = "channel".
    #[arg(long, value_name = "IP:PORT")]
    reference_udp: Option<std::net::SocketAddr>,
    /// Override the pitch/roll deviation threshold, degrees.
    #[arg(long)]
    threshold_deg: Option<f64>,
    #[command(flatten)]
    report: ReportArgs,
    #[command(flatten)]
    rerun: RerunArgs,
}

/// `quadtwin live`: the arguments' groups handed to [`live_command`].
pub(crate) fn run(args: LiveArgs) -> Result<(), Failure> {
    let LiveArgs {
        config,
        natnet,
        duration_s,
        record,
        queue_frames,
        reference_udp,
        threshold_deg,
        report,
        rerun,
    } = args;
    let options = LiveOptions {
        config: config.as_deref(),
        duration_s,
        record,
        queue_frames,
        reference_udp,
        threshold_deg,
    };
    live_command(options, &natnet, &report, &rerun)
}

/// Where `quadtwin live` finds Motive.
#[derive(clap::Args, Debug, Clone)]
pub(crate) struct NatNetClientArgs {
    /// The Motive host.
    #[arg(long, default_value = "127.0.0.1")]
    server: Ipv4Addr,
    /// Its command port.
    #[arg(long, default_value_t = 1510)]
    command_port: u16,
    /// This machine's address on the interface that faces the server.
    #[arg(long, default_value = "127.0.0.1")]
    local: Ipv4Addr,
    #[command(flatten)]
    multicast: MulticastArgs,
    /// Up axis Motive streams: y (its default) or z.
    #[arg(long, default_value = "y", value_parser = parse_up_axis)]
    up_axis: UpAxis,
    /// Ask the server for this bitstream version (unicast, servers ≥ 4.0).
    #[arg(long, value_parser = parse_version)]
    bitstream: Option<natnet::Version>,
}

/// The options of `live` besides the NatNet and output groups.
struct LiveOptions<'a> {
    config: Option<&'a std::path::Path>,
    duration_s: Option<f64>,
    record: Option<PathBuf>,
    queue_frames: usize,
    reference_udp: Option<std::net::SocketAddr>,
    threshold_deg: Option<f64>,
}

fn live_command(
    options: LiveOptions<'_>,
    natnet_args: &NatNetClientArgs,
    report_args: &ReportArgs,
    rerun_args: &RerunArgs,
) -> Result<(), Failure> {
    let LiveOptions {
        config,
        duration_s,
        record,
        queue_frames,
        reference_udp,
        threshold_deg,
    } = options;
    use quadtwin_twin::{live, report};
    if let Some(d) = duration_s.filter(|d| !(d.is_finite() && *d > 0.0)) {
        return Err(TwinError::option("--duration-s", d, "must be > 0").into());
    }
    let config = twin_config(config, threshold_deg)?;
    let reference_udp = live::reference::live_reference(&config, reference_udp)?;
    create_output_parents(report_args, rerun_args, record.as_deref())?;
    let client = client_config(natnet_args);
    let options = live::LiveOptions {
        client,
        duration_s,
        queue_frames,
        record: record.clone(),
        status_line: true,
        reference_udp,
    };
    let source = format!("NatNet {}:{}", natnet_args.server, natnet_args.command_port);
    let mut report_sink = report::ReportSink::new(source);
    // Small batches even to a file (a second of flight each), built and encoded on a thread of
    // the lowest priority (with Rerun's own threads), so that the twin never waits for Rerun.
    let rerun_sinks = rerun_args.sinks()?;
    let web = rerun_sinks.clone();
    let mut rerun_sink = if rerun_sinks.is_empty() {
        None
    } else {
        let make = move || -> Result<Box<dyn quadtwin_twin::engine::TwinSink + Send>, TwinError> {
            let sink = quadtwin_twin::rerun_sink::RerunSink::new(&rerun_sinks, "live")?
                .with_batch_limits(quadtwin_twin::rerun_sink::BatchLimits::LIVE);
            Ok(Box::new(sink))
        };
        Some(live::offload::OffloadedSink::spawn_background("rerun-sink", make).map_err(runtime)?)
    };
    print_web_url(&web)?;
    let mut html_sink = report_args.html.as_ref().map(|_| HtmlSink::new());
    let rerun = rerun_sink
        .as_mut()
        .map(|s| s as &mut dyn quadtwin_twin::engine::TwinSink);
    let mut fanout = fan_out(&mut report_sink, rerun, html_sink.as_mut());
    let mut stdout = std::io::stdout();
    let mut session = live::run(&config, &options, &mut fanout, &mut stdout)?;
    drop(fanout);
    session.rerun_frames_skipped = rerun_sink
        .as_ref()
        .map_or(0, live::offload::OffloadedSink::frames_skipped);
    let mut summary = report_sink.report();
    say!("{}", live::session_table(&session));
    if let Some(path) = &record {
        sayln!(
            "wrote {} ({} poses) — replay it with: quadtwin replay {}",
            path.display(),
            session.poses_recorded,
            path.display()
        );
    }
    summary.live = Some(session);
    write_summary(&summary, report_args, rerun_args, html_sink.as_ref())
}

/// The NatNet client's configuration from the arguments.
fn client_config(natnet_args: &NatNetClientArgs) -> natnet::ClientConfig {
    natnet::ClientConfig {
        server_ip: natnet_args.server,
        command_port: natnet_args.command_port,
        local_ip: natnet_args.local,
        transport: if natnet_args.multicast.multicast {
            natnet::Transport::Multicast {
                group: natnet_args.multicast.group,
                data_port: natnet_args.multicast.data_port,
            }
        } else {
            natnet::Transport::Unicast
        },
        up_axis: natnet_args.up_axis,
        requested_bitstream: natnet_args.bitstream,
        ..natnet::ClientConfig::new(natnet_args.server)
    }
}
