//! `quadtwin replay`: a recorded flight through the lockstep twin.

use std::path::PathBuf;

use quadtwin_twin::html_report::HtmlSink;

use quadtwin_twin::engine::TwinSink;

use super::{
    EXIT_PARTIAL, Failure, ReportArgs, RerunArgs, create_output_parents, fan_out, input,
    print_web_url, runtime, twin_config, write_summary,
};

/// The arguments of `quadtwin replay`.
#[derive(clap::Args)]
pub(crate) struct ReplayArgs {
    /// The recording: an MCAP file, several MCAP files of one flight in time order
    /// (`.mcap.zstd`/`.lz4` decompressed on the fly), or a rosbag2 bag directory.
    #[arg(required = true, num_args = 1..)]
    flight: Vec<PathBuf>,
    /// Leave configured drones without a pose in the recording out of the twin (its
    /// formation without them) instead of failing; every output says so.
    #[arg(long)]
    allow_missing_drones: bool,
    /// Formation config (TOML, as in data/formation/); default: the paper's circle set-up.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Override the pitch/roll deviation threshold, degrees.
    #[arg(long)]
    threshold_deg: Option<f64>,
    /// Exit with code 5 when part of the recording could not be read (damaged or cut).
    #[arg(long)]
    fail_on_partial: bool,
    #[command(flatten)]
    report: ReportArgs,
    #[command(flatten)]
    rerun: RerunArgs,
}

/// `quadtwin replay`: the arguments' groups handed to [`replay_command`].
pub(crate) fn run(args: ReplayArgs) -> Result<(), Failure> {
    let options = ReplayOptions {
        config: args.config.as_deref(),
        threshold_deg: args.threshold_deg,
        fail_on_partial: args.fail_on_partial,
        allow_missing_drones: args.allow_missing_drones,
    };
    replay_command(&args.flight, &options, &args.report, &args.rerun)
}

/// The options of `replay` besides the output groups.
struct ReplayOptions<'a> {
    config: Option<&'a std::path::Path>,
    threshold_deg: Option<f64>,
    fail_on_partial: bool,
    allow_missing_drones: bool,
}

fn replay_command(
    flight: &[PathBuf],
    options: &ReplayOptions<'_>,
    report_args: &ReportArgs,
    rerun_args: &RerunArgs,
) -> Result<(), Failure> {
    use quadtwin_twin::{replay, report};
    let config = twin_config(options.config, options.threshold_deg)?;
    let source = quadtwin_ingest::FlightSource::resolve(flight).map_err(input)?;
    let replay_options = replay::ReplayOptions {
        progress: true,
        allow_missing_drones: options.allow_missing_drones,
        skip_diagnosis: false,
    };
    create_output_parents(report_args, rerun_args, None)?;
    let mut report_sink = report::ReportSink::new(source.label());
    let name = flight
        .first()
        .map_or_else(|| "flight".to_owned(), |f| recording_name(f));
    let rerun_sinks = rerun_args.sinks()?;
    let mut rerun_sink = rerun_sink(&name, &rerun_sinks)?;
    print_web_url(&rerun_sinks)?;
    let mut html_sink = report_args.html.as_ref().map(|_| HtmlSink::new());
    let rerun = rerun_sink.as_deref_mut().map(|s| s as &mut dyn TwinSink);
    let mut fanout = fan_out(&mut report_sink, rerun, html_sink.as_mut());
    let stats = replay::replay(&source, &config, &mut fanout, replay_options)?;
    drop(fanout);
    let mut summary = report_sink.report();
    stats.fill_report(&mut summary, &source);
    write_summary(&summary, report_args, rerun_args, html_sink.as_ref())?;
    say!("{}", stats.input_read.terminal_lines());
    if options.fail_on_partial && stats.input_read.is_partial() {
        return Err(Failure {
            code: EXIT_PARTIAL,
            error: anyhow::anyhow!(
                "{}: only part of the recording could be read ({} range(s), {} bytes not read)",
                source.label(),
                stats.input_read.unread.len(),
                stats.input_read.unread_bytes
            ),
        });
    }
    if let Some(serve) = &rerun_sinks.serve_web {
        sayln!(
            "serving the replay at {} — Ctrl-C to stop",
            serve.viewer_url()
        );
        quadtwin_twin::rerun_sink::web::wait_for_ctrl_c().map_err(runtime)?;
    }
    drop(rerun_sink);
    Ok(())
}

/// A recording's name in the viewer: the file's stem.
fn recording_name(flight: &std::path::Path) -> String {
    flight
        .file_stem()
        .map_or_else(|| "flight".to_owned(), |s| s.to_string_lossy().into_owned())
}

/// The Rerun sink for the requested outputs, if any; `name` names the recording. With a file
/// as the only output, the sink runs on a thread of its own (`OffloadedSink::spawn_lossless`:
/// every frame reaches it, in order), so that building Rerun's chunks overlaps the twin; a
/// viewer's sink stays here (`--serve-web` keeps serving after the replay).
fn rerun_sink(
    name: &str,
    sinks: &quadtwin_twin::rerun_sink::RerunSinks,
) -> Result<Option<Box<dyn TwinSink>>, quadtwin_twin::TwinError> {
    use quadtwin_twin::rerun_sink::RerunSink;
    if sinks.is_empty() {
        return Ok(None);
    }
    if !sinks.live() {
        let (sinks, name) = (sinks.clone(), name.to_owned());
        let make = move || -> Result<Box<dyn TwinSink + Send>, quadtwin_twin::TwinError> {
            Ok(Box::new(RerunSink::new(&sinks, &name)?))
        };
        let offloaded =
            quadtwin_twin::live::offload::OffloadedSink::spawn_lossless("rerun-sink", make)?;
        return Ok(Some(Box::new(offloaded)));
    }
    Ok(Some(Box::new(RerunSink::new(sinks, name)?)))
}
