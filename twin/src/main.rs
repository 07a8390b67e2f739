//! `quadtwin`: the command line. Parses arguments, calls the library, maps errors to exit codes.

use std::fs::File;
use std::io::BufWriter;
use std::io::Write as _;
use std::path::PathBuf;
use std::process::ExitCode;

use std::net::{IpAddr, Ipv4Addr};

use anyhow::Context as _;
use clap::{Parser, Subcommand};
use quadtwin_ingest::UpAxis;
use quadtwin_ingest::natnet;
use quadtwin_twin::html_report::HtmlSink;
use quadtwin_twin::{check, record, scenario_file};

/// Exit code for bad command-line usage (clap's own).
const EXIT_USAGE: u8 = 2;
/// Exit code for bad input: an unreadable or invalid scenario or recording.
const EXIT_INPUT: u8 = 3;
/// Exit code for a failure while producing output (e.g. disk full).
const EXIT_RUNTIME: u8 = 1;
/// Exit code of `replay --fail-on-deviation` when a deviation event occurred.
const EXIT_DEVIATION: u8 = 4;
/// Exit code of `replay --fail-on-partial` when part of the recording could not be read.
const EXIT_PARTIAL: u8 = 5;
/// Exit code when stdout is a closed pipe (`quadtwin … | head -1`): 128 + SIGPIPE, what a shell
/// reports for a program that SIGPIPE ended, and nothing more is written.
const EXIT_CLOSED_PIPE: u8 = 141;

/// `print!` that hands a failed write (disk full, closed pipe) to the caller as a [`Failure`].
macro_rules! say {
    ($($arg:tt)*) => { write_stdout(format_args!($($arg)*))? };
}

/// `println!` that hands a failed write to the caller as a [`Failure`].
macro_rules! sayln {
    ($($arg:tt)*) => { write_stdout(format_args!("{}\n", format_args!($($arg)*)))? };
}

#[derive(Parser)]
#[command(
    name = "quadtwin",
    version,
    about = "Digital twin of a leader-follower quadrotor formation (Hou & Fantoni CNF controller)"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Simulate a scenario and record it to MCAP as a lab would (poses + ground truth).
    Sim {
        /// Scenario file (TOML), e.g. data/scenarios/paper-circle.toml.
        scenario: PathBuf,
        /// Output MCAP file (required unless --natnet-serve).
        #[arg(long, required_unless_present = "natnet_serve")]
        out: Option<PathBuf>,
        /// Override the flight length, s.
        #[arg(long)]
        duration_s: Option<f64>,
        /// Override the mocap frame rate, Hz (e.g. 120, 240, 360).
        #[arg(long)]
        mocap_rate_hz: Option<f64>,
        /// Override the noise seed.
        #[arg(long)]
        seed: Option<u64>,
        /// Write ground truth every N frames (frames with mocap events or fault changes always).
        #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..))]
        truth_every: u32,
        /// Also record per drone the onboard attitude estimate and set-point
        /// (topics /NAME/onboard/attitude and /NAME/onboard/attitude_setpoint).
        #[arg(long)]
        record_onboard: bool,
        /// Also record the formation reference r(t) on /formation/reference
        /// (geometry_msgs/msg/PointStamped), for a twin config with reference.kind = "channel".
        #[arg(long)]
        record_reference: bool,
        /// Instead of writing a file, stream the flight as an OptiTrack Motive NatNet server
        /// (an emulator for trying `quadtwin live` without drones).
        #[arg(long)]
        natnet_serve: bool,
        #[command(flatten)]
        natnet: NatNetServeArgs,
    },
    /// Monitor a flight live from OptiTrack Motive (NatNet): the replay's twin, fed frame by
    /// frame, with alerts as they happen. Ends on Ctrl-C (every file is finalized).
    Live {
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
    },
    /// Validate a scenario and print its formation analysis (G, eigenvalues, Prop. 5).
    Check {
        /// Scenario file (TOML).
        scenario: PathBuf,
    },
    /// Reproduce the paper's Section IV-A comparison of the Table I controllers.
    Paper,
    /// Identify the parameters the twin cannot know (attitude-loop gains, motor lag, latency,
    /// the firmware's g and filters) from nominal flights, and write a config that extends
    /// the given one with them.
    Calibrate {
        /// Nominal flights (MCAP files or rosbag2 bags), each a flight of its own.
        #[arg(required = true)]
        flights: Vec<PathBuf>,
        /// The formation config (TOML) the lab has: formation, gains, reference.
        #[arg(long)]
        config: PathBuf,
        /// The calibrated config to write (it `extends` --config).
        #[arg(long)]
        out: PathBuf,
        /// Also write what was fitted, and how well, as JSON.
        #[arg(long)]
        report: Option<PathBuf>,
        /// Threads for the fit (default: every core).
        #[arg(long, value_parser = clap::value_parser!(u32).range(1..=256))]
        jobs: Option<u32>,
    },
    /// Write the quadtwin viewer layout as a Rerun blueprint file (.rbl), for people who open
    /// .rrd files in a stock viewer.
    Blueprint {
        /// Output .rbl file.
        #[arg(long)]
        out: PathBuf,
        /// Drone names, comma separated.
        #[arg(long, value_delimiter = ',', default_value = "uav1,uav2,uav3,uav4")]
        drones: Vec<String>,
    },
    /// Replay a recorded flight through the lockstep twin: predicted vs measured pitch/roll,
    /// deviation, mocap and disturbance events, a summary, and Rerun output.
    Replay {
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
    },
}

/// The summary files and the exit code on deviations.
#[derive(clap::Args, Debug, Clone, Default)]
struct ReportArgs {
    /// Write the summary as JSON.
    #[arg(long)]
    report: Option<PathBuf>,
    /// Write a JUnit XML file (one test case per drone and angle) for CI.
    #[arg(long)]
    junit: Option<PathBuf>,
    /// Exit with code 4 when a deviation event occurred.
    #[arg(long)]
    fail_on_deviation: bool,
    /// Write a self-contained HTML flight report (summary, events, plots per drone).
    #[arg(long)]
    html: Option<PathBuf>,
}

/// The emulated Motive server of `sim --natnet-serve`.
#[derive(clap::Args, Debug, Clone)]
struct NatNetServeArgs {
    /// NatNet bitstream version to stream: 3.0, 3.1, 4.0 or 4.1.
    #[arg(long, default_value = "4.1", value_parser = parse_version)]
    natnet_version: natnet::Version,
    /// Address the server binds (loopback unless you mean to serve a network).
    #[arg(long, default_value = "127.0.0.1")]
    bind: Ipv4Addr,
    /// Command port (0: any free port, printed at start).
    #[arg(long, default_value_t = 1510)]
    command_port: u16,
    #[command(flatten)]
    multicast: MulticastArgs,
    /// Wall-clock speed-up of the stream (1: real time).
    #[arg(long, default_value_t = 1.0)]
    speed: f64,
    /// Up axis of the stream: y (Motive's default) or z.
    #[arg(long, default_value = "y", value_parser = parse_up_axis)]
    up_axis: UpAxis,
    /// Wait this long for a client to connect before the flight starts, s (0: start at once).
    #[arg(long, default_value_t = 30.0)]
    wait_for_client_s: f64,
    /// Also send the reference r(t) as live reference datagrams (mocap clock) to this address,
    /// before each frame (for `quadtwin live --reference-udp`).
    #[arg(long, value_name = "IP:PORT")]
    reference_udp_to: Option<std::net::SocketAddr>,
    /// Start streaming this far into the flight, s (the flight is simulated from its start):
    /// a monitor that joins mid-flight.
    #[arg(long, default_value_t = 0.0)]
    skip_s: f64,
    /// Stop streaming at this flight time, s (Motive paused; with --pause-s).
    #[arg(long, requires = "pause_s")]
    pause_at_s: Option<f64>,
    /// ... for this long, s of flight time: the frames captured meanwhile are not sent.
    #[arg(long, requires = "pause_at_s")]
    pause_s: Option<f64>,
    /// Packet faults: probability that a frame datagram is lost.
    #[arg(long, default_value_t = 0.0)]
    loss: f64,
    /// ... sent twice.
    #[arg(long, default_value_t = 0.0)]
    duplicate: f64,
    /// ... held back and sent after the next one.
    #[arg(long, default_value_t = 0.0)]
    reorder: f64,
    /// ... cut short.
    #[arg(long, default_value_t = 0.0)]
    truncate: f64,
    /// ... replaced by random bytes.
    #[arg(long, default_value_t = 0.0)]
    garbage: f64,
    /// Seed of the packet faults.
    #[arg(long, default_value_t = 1)]
    fault_seed: u64,
}

/// Multicast instead of unicast, on the emulator and the monitor alike.
#[derive(clap::Args, Debug, Clone)]
struct MulticastArgs {
    /// Frames go to a multicast group (Motive's default) instead of to each client (unicast).
    #[arg(long)]
    multicast: bool,
    /// Multicast group.
    #[arg(long, default_value = "239.255.42.99")]
    group: Ipv4Addr,
    /// Multicast data port.
    #[arg(long, default_value_t = 1511)]
    data_port: u16,
}

/// Where `quadtwin live` finds Motive.
#[derive(clap::Args, Debug, Clone)]
struct NatNetClientArgs {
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

fn parse_version(text: &str) -> Result<natnet::Version, String> {
    let (major, minor) = text
        .split_once('.')
        .ok_or_else(|| format!("{text:?}: expected MAJOR.MINOR, e.g. 4.1"))?;
    let part = |p: &str| p.parse::<u8>().map_err(|e| format!("{text:?}: {e}"));
    let version = natnet::Version::new(part(major)?, part(minor)?);
    if version.is_supported() {
        Ok(version)
    } else {
        Err(format!("{text}: supported are 3.0, 3.1, 4.0 and 4.1"))
    }
}

fn parse_up_axis(text: &str) -> Result<UpAxis, String> {
    match text {
        "y" | "Y" => Ok(UpAxis::Y),
        "z" | "Z" => Ok(UpAxis::Z),
        _ => Err(format!("{text:?}: expected y or z")),
    }
}

/// Where the Rerun output goes; several at once are fine.
#[derive(clap::Args, Debug, Clone)]
struct RerunArgs {
    /// Save the Rerun recording to this .rrd file.
    #[arg(long)]
    save: Option<PathBuf>,
    /// Spawn a local Rerun viewer (the `rerun` binary from `pip install rerun-sdk==0.36.3`).
    #[arg(long)]
    spawn: bool,
    /// Stream to a running viewer over gRPC, e.g. rerun+http://127.0.0.1:9876/proxy.
    #[arg(long, num_args = 0..=1, default_missing_value = "rerun+http://127.0.0.1:9876/proxy")]
    connect: Option<String>,
    /// Serve Rerun's web viewer with the session for browsers (the URL is printed at start;
    /// replay keeps serving until Ctrl-C).
    #[arg(long)]
    serve_web: bool,
    /// The web viewer's HTTP port; its data is served on the next port.
    #[arg(long, default_value_t = quadtwin_twin::rerun_sink::web::DEFAULT_WEB_PORT, requires = "serve_web")]
    web_port: u16,
    /// The address the web viewer binds: 127.0.0.1 serves this machine only; give the lab
    /// network's interface address (or 0.0.0.0 for every interface) to serve others.
    #[arg(long, default_value = "127.0.0.1", requires = "serve_web")]
    web_bind: IpAddr,
}

impl RerunArgs {
    /// The Rerun outputs asked for.
    fn sinks(&self) -> anyhow::Result<quadtwin_twin::rerun_sink::RerunSinks> {
        let serve_web = if self.serve_web {
            Some(quadtwin_twin::rerun_sink::WebServe::new(
                self.web_bind,
                self.web_port,
            )?)
        } else {
            None
        };
        Ok(quadtwin_twin::rerun_sink::RerunSinks {
            save: self.save.clone(),
            spawn: self.spawn,
            connect: self.connect.clone(),
            serve_web,
        })
    }
}

/// An error with the exit code it maps to.
struct Failure {
    code: u8,
    error: anyhow::Error,
}

fn input(error: impl Into<anyhow::Error>) -> Failure {
    Failure {
        code: EXIT_INPUT,
        error: error.into(),
    }
}

fn runtime(error: impl Into<anyhow::Error>) -> Failure {
    Failure {
        code: EXIT_RUNTIME,
        error: error.into(),
    }
}

/// Writes to stdout, flushed; a closed pipe ends the command quietly with
/// [`EXIT_CLOSED_PIPE`], any other failure (e.g. `> /dev/full`) is an output error.
fn write_stdout(text: std::fmt::Arguments<'_>) -> Result<(), Failure> {
    let mut out = std::io::stdout().lock();
    out.write_fmt(text)
        .and_then(|()| out.flush())
        .map_err(|e| match e.kind() {
            std::io::ErrorKind::BrokenPipe => Failure {
                code: EXIT_CLOSED_PIPE,
                error: anyhow::anyhow!("stdout is a closed pipe"),
            },
            _ => runtime(anyhow::Error::from(e).context("writing to stdout")),
        })
}

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            let _ = e.print();
            return ExitCode::from(if e.use_stderr() { EXIT_USAGE } else { 0 });
        }
    };
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(Failure { code, error }) => {
            if code != EXIT_CLOSED_PIPE {
                // Nowhere left to say it if stderr fails too: the exit code says it.
                let _ = writeln!(std::io::stderr(), "error: {error:#}");
            }
            ExitCode::from(code)
        }
    }
}

fn run(cli: Cli) -> Result<(), Failure> {
    match cli.command {
        Command::Sim {
            scenario,
            out,
            duration_s,
            mocap_rate_hz,
            seed,
            truth_every,
            record_onboard,
            record_reference,
            natnet_serve,
            natnet,
        } => {
            let mut config = scenario_file::load(&scenario).map_err(input)?.config;
            if let Some(v) = duration_s {
                config.model.sim.duration_s = v;
            }
            if let Some(v) = mocap_rate_hz {
                config.model.mocap.rate_hz = v;
            }
            if let Some(v) = seed {
                config.model.sim.seed = v;
            }
            let scenario_model = config
                .model
                .validate()
                .with_context(|| format!("{} with command-line overrides", scenario.display()))
                .map_err(input)?;
            match out {
                Some(out) if !natnet_serve => {
                    // What was simulated, overrides included, goes into the recording's metadata.
                    let scenario_toml = config.to_toml().map_err(runtime)?;
                    let options = record::RecordOptions {
                        truth_every_frames: truth_every,
                        onboard: record_onboard,
                        reference: record_reference,
                        ..Default::default()
                    };
                    sim_to_file(scenario_model, &scenario_toml, &out, options)
                }
                _ => serve_natnet(scenario_model, &natnet),
            }
        }
        Command::Live {
            config,
            natnet,
            duration_s,
            record,
            queue_frames,
            reference_udp,
            threshold_deg,
            report,
            rerun,
        } => {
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
        Command::Check { scenario } => {
            let loaded = scenario_file::load(&scenario).map_err(input)?;
            say!("{}", check::formation_report(&loaded.scenario));
            Ok(())
        }
        Command::Replay {
            flight,
            allow_missing_drones,
            config,
            threshold_deg,
            fail_on_partial,
            report,
            rerun,
        } => {
            let options = ReplayOptions {
                config: config.as_deref(),
                threshold_deg,
                fail_on_partial,
                allow_missing_drones,
            };
            replay_command(&flight, &options, &report, &rerun)
        }
        Command::Calibrate {
            flights,
            config,
            out,
            report,
            jobs,
        } => {
            let jobs = jobs.map_or_else(
                || std::thread::available_parallelism().map_or(1, |n| n.get()),
                |j| j as usize,
            );
            calibrate_command(&flights, &config, &out, report.as_deref(), jobs)
        }
        Command::Blueprint { out, drones } => {
            create_parent(&out).map_err(runtime)?;
            quadtwin_blueprints::write_rbl(&out, &drones)
                .with_context(|| format!("writing {}", out.display()))
                .map_err(runtime)?;
            sayln!(
                "wrote {} (open it in the viewer next to a quadtwin .rrd)",
                out.display()
            );
            Ok(())
        }
        Command::Paper => {
            let rows = quadtwin_model::paper::reproduce_table_i().map_err(runtime)?;
            say!("{}", quadtwin_model::paper::format_table(&rows));
            Ok(())
        }
    }
}

/// `quadtwin calibrate`: fits, prints the summary, writes the config (and the report). Nothing
/// is written unless the fit succeeded.
fn calibrate_command(
    flights: &[PathBuf],
    config_path: &std::path::Path,
    out: &std::path::Path,
    report: Option<&std::path::Path>,
    jobs: usize,
) -> Result<(), Failure> {
    use quadtwin_twin::calibrate;
    let started = std::time::Instant::now();
    let config = quadtwin_twin::twin_config::load(Some(config_path)).map_err(input)?;
    let bar = indicatif::ProgressBar::new_spinner();
    bar.enable_steady_tick(std::time::Duration::from_millis(200));
    bar.set_message("replaying the flights");
    let recorded = calibrate::record_flights(flights, &config).map_err(input)?;
    let calibration =
        calibrate::calibrate_flights(&recorded, &config, jobs, &bar).map_err(input)?;
    bar.finish_and_clear();
    say!("{}", calibration.summary());
    create_parent(out).map_err(runtime)?;
    std::fs::write(out, calibration.config_toml(config_path, out))
        .with_context(|| format!("writing {}", out.display()))
        .map_err(runtime)?;
    sayln!("wrote {}", out.display());
    if let Some(path) = report {
        let json =
            serde_json::to_string_pretty(&calibration.report(started.elapsed().as_secs_f64()))
                .map_err(runtime)?;
        create_parent(path).map_err(runtime)?;
        std::fs::write(path, json)
            .with_context(|| format!("writing {}", path.display()))
            .map_err(runtime)?;
        sayln!("wrote {}", path.display());
    }
    Ok(())
}

/// The twin config of `--config` (default built in), with `--threshold-deg` applied.
fn twin_config(
    config: Option<&std::path::Path>,
    threshold_deg: Option<f64>,
) -> Result<quadtwin_twin::twin_config::TwinConfig, Failure> {
    let mut config = quadtwin_twin::twin_config::load(config).map_err(input)?;
    if let Some(deg) = threshold_deg {
        if !(deg.is_finite() && deg > 0.0) {
            return Err(input(anyhow::anyhow!("--threshold-deg {deg}: must be > 0")));
        }
        config.params.threshold_rad = deg.to_radians();
    }
    Ok(config)
}

/// Creates the folders of every output file.
fn create_output_parents(
    report: &ReportArgs,
    rerun_args: &RerunArgs,
    more: Option<&std::path::Path>,
) -> Result<(), Failure> {
    for path in [
        report.report.as_deref(),
        report.junit.as_deref(),
        report.html.as_deref(),
        rerun_args.save.as_deref(),
        more,
    ]
    .into_iter()
    .flatten()
    {
        create_parent(path).map_err(runtime)?;
    }
    Ok(())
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
    let rerun_sinks = rerun_args.sinks().map_err(input)?;
    let mut rerun_sink = rerun_sink(&name, &rerun_sinks).map_err(runtime)?;
    print_web_url(&rerun_sinks)?;
    let mut html_sink = report_args.html.as_ref().map(|_| HtmlSink::new());
    let mut sinks: Vec<&mut dyn quadtwin_twin::engine::TwinSink> = vec![&mut report_sink];
    if let Some(s) = rerun_sink.as_mut() {
        sinks.push(s);
    }
    if let Some(s) = html_sink.as_mut() {
        sinks.push(s);
    }
    let mut fanout = replay::Fanout(sinks);
    let stats = replay::replay(&source, &config, &mut fanout, replay_options).map_err(input)?;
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

/// Prints where the web viewer is served, if it is.
fn print_web_url(sinks: &quadtwin_twin::rerun_sink::RerunSinks) -> Result<(), Failure> {
    if let Some(serve) = &sinks.serve_web {
        sayln!("web viewer: {}", serve.viewer_url());
    }
    Ok(())
}

/// Prints the summary table, writes the report files, and maps deviations to the exit code.
fn write_summary(
    summary: &quadtwin_twin::report::Report,
    report_args: &ReportArgs,
    rerun_args: &RerunArgs,
    html: Option<&HtmlSink>,
) -> Result<(), Failure> {
    use quadtwin_twin::report;
    say!("{}", report::terminal_table(summary));
    if let Some(path) = &report_args.report {
        let json = serde_json::to_string_pretty(summary).map_err(runtime)?;
        std::fs::write(path, json)
            .with_context(|| format!("writing {}", path.display()))
            .map_err(runtime)?;
        sayln!("wrote {}", path.display());
    }
    if let Some(path) = &report_args.junit {
        std::fs::write(path, report::junit_xml(summary))
            .with_context(|| format!("writing {}", path.display()))
            .map_err(runtime)?;
        sayln!("wrote {}", path.display());
    }
    if let (Some(path), Some(html)) = (&report_args.html, html) {
        quadtwin_twin::html_report::write(path, summary, html).map_err(runtime)?;
        sayln!("wrote {}", path.display());
    }
    if let Some(path) = &rerun_args.save {
        sayln!(
            "wrote {} — open it with: rerun {} (pip install rerun-sdk==0.36.3)",
            path.display(),
            path.display()
        );
    }
    if report_args.fail_on_deviation && summary.deviation_count() > 0 {
        return Err(Failure {
            code: EXIT_DEVIATION,
            error: anyhow::anyhow!("{} deviation event(s)", summary.deviation_count()),
        });
    }
    Ok(())
}

#[allow(clippy::too_many_arguments)] // one per command-line option group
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
    use quadtwin_twin::{live, replay, report};
    if let Some(d) = duration_s.filter(|d| !(d.is_finite() && *d > 0.0)) {
        return Err(input(anyhow::anyhow!("--duration-s {d}: must be > 0")));
    }
    let config = twin_config(config, threshold_deg)?;
    let reference_udp = live::reference::live_reference(&config, reference_udp).map_err(input)?;
    create_output_parents(report_args, rerun_args, record.as_deref())?;
    let client = natnet::ClientConfig {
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
    };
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
    let rerun_sinks = rerun_args.sinks().map_err(input)?;
    let web = rerun_sinks.clone();
    let mut rerun_sink = if rerun_sinks.is_empty() {
        None
    } else {
        let make = move || -> anyhow::Result<Box<dyn quadtwin_twin::engine::TwinSink + Send>> {
            let sink = quadtwin_twin::rerun_sink::RerunSink::new(&rerun_sinks, "live")?
                .with_batch_limits(quadtwin_twin::rerun_sink::BatchLimits::LIVE);
            Ok(Box::new(sink))
        };
        Some(live::offload::OffloadedSink::spawn_background("rerun-sink", make).map_err(runtime)?)
    };
    print_web_url(&web)?;
    let mut html_sink = report_args.html.as_ref().map(|_| HtmlSink::new());
    let mut sinks: Vec<&mut dyn quadtwin_twin::engine::TwinSink> = vec![&mut report_sink];
    if let Some(s) = rerun_sink.as_mut() {
        sinks.push(s);
    }
    if let Some(s) = html_sink.as_mut() {
        sinks.push(s);
    }
    let mut fanout = replay::Fanout(sinks);
    let mut stdout = std::io::stdout();
    let mut session = live::run(&config, &options, &mut fanout, &mut stdout).map_err(runtime)?;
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

fn serve_natnet(
    scenario: quadtwin_model::scenario::Scenario,
    args: &NatNetServeArgs,
) -> Result<(), Failure> {
    use quadtwin_twin::emulator;
    let faults = natnet::PacketFaults {
        loss: args.loss,
        duplicate: args.duplicate,
        reorder: args.reorder,
        truncate: args.truncate,
        garbage: args.garbage,
        seed: args.fault_seed,
    };
    for (name, p) in [
        ("--loss", faults.loss),
        ("--duplicate", faults.duplicate),
        ("--reorder", faults.reorder),
        ("--truncate", faults.truncate),
        ("--garbage", faults.garbage),
    ] {
        if !(0.0..=1.0).contains(&p) {
            return Err(input(anyhow::anyhow!(
                "{name} {p}: must be a probability in [0, 1]"
            )));
        }
    }
    let total = faults.loss + faults.duplicate + faults.reorder + faults.truncate + faults.garbage;
    if total > 1.0 {
        return Err(input(anyhow::anyhow!(
            "packet fault probabilities sum to {total}: at most one fault per datagram, so at most 1"
        )));
    }
    let server = natnet::ServerConfig {
        bind_ip: args.bind,
        command_port: args.command_port,
        version: args.natnet_version,
        transport: if args.multicast.multicast {
            natnet::ServerTransport::Multicast {
                group: args.multicast.group,
                data_port: args.multicast.data_port,
                interface: args.bind,
            }
        } else {
            natnet::ServerTransport::Unicast
        },
        faults,
        ..natnet::ServerConfig::default()
    };
    let options = emulator::EmulatorOptions {
        server,
        speed: args.speed,
        up_axis: args.up_axis,
        wait_for_client_s: (args.wait_for_client_s > 0.0).then_some(args.wait_for_client_s),
        reference_to: args.reference_udp_to,
        skip_s: args.skip_s,
        pause: args
            .pause_at_s
            .zip(args.pause_s)
            .map(|(at_s, for_s)| emulator::Pause { at_s, for_s }),
    };
    options.validate().map_err(input)?;
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .map_err(runtime)?;
    let version = args.natnet_version;
    let mode = if args.multicast.multicast {
        format!(
            "multicast {}:{}",
            args.multicast.group, args.multicast.data_port
        )
    } else {
        "unicast".to_owned()
    };
    let summary = rt
        .block_on(emulator::serve(scenario, options, |addr| {
            // A failed write here shows at the summary's, after the flight.
            let _ = write_stdout(format_args!(
                "NatNet server (emulated Motive) on {addr}, NatNet {}.{}, {mode}; waiting for a client\n",
                version.major, version.minor
            ));
        }))
        .map_err(runtime)?;
    let s = &summary.server;
    let json = serde_json::json!({
        "frames": summary.frames,
        "paused_frames": summary.paused_frames,
        "duration_s": summary.duration_s,
        "datagrams_sent": s.frame_datagrams_sent,
        "dropped": s.dropped,
        "duplicated": s.duplicated,
        "reordered": s.reordered,
        "truncated": s.truncated,
        "garbage": s.garbage,
        "connects": s.connects,
        "modeldefs_sent": s.modeldefs_sent,
    });
    sayln!(
        "streamed {:.1} s of flight, {} frames",
        summary.duration_s,
        summary.frames
    );
    sayln!("emulator summary: {json}");
    Ok(())
}

fn sim_to_file(
    scenario: quadtwin_model::scenario::Scenario,
    scenario_toml: &str,
    out: &std::path::Path,
    options: record::RecordOptions,
) -> Result<(), Failure> {
    create_parent(out).map_err(runtime)?;
    let file = File::create(out)
        .with_context(|| format!("creating {}", out.display()))
        .map_err(runtime)?;
    let started = std::time::Instant::now();
    let (summary, writer) =
        record::record_simulation(scenario, scenario_toml, BufWriter::new(file), options)
            .map_err(runtime)?;
    writer
        .into_inner()
        .map_err(|e| runtime(e.into_error()))?
        .sync_all()
        .map_err(runtime)?;
    print_sim_summary(&summary, out, started.elapsed().as_secs_f64())?;
    Ok(())
}

/// A recording's name in the viewer: the file's stem.
fn recording_name(flight: &std::path::Path) -> String {
    flight
        .file_stem()
        .map_or_else(|| "flight".to_owned(), |s| s.to_string_lossy().into_owned())
}

/// Creates the folder an output file goes into.
fn create_parent(path: &std::path::Path) -> anyhow::Result<()> {
    if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent)
            .with_context(|| format!("creating {}", parent.display()))?;
    }
    Ok(())
}

/// The Rerun sink for the requested outputs, if any; `name` names the recording.
fn rerun_sink(
    name: &str,
    sinks: &quadtwin_twin::rerun_sink::RerunSinks,
) -> anyhow::Result<Option<quadtwin_twin::rerun_sink::RerunSink>> {
    if sinks.is_empty() {
        return Ok(None);
    }
    quadtwin_twin::rerun_sink::RerunSink::new(sinks, name).map(Some)
}

fn print_sim_summary(
    summary: &record::RecordSummary,
    out: &std::path::Path,
    wall_s: f64,
) -> Result<(), Failure> {
    sayln!(
        "simulated {:.1} s, {} mocap frames, in {:.2} s ({:.0}x real time)",
        summary.duration_s,
        summary.frames,
        wall_s,
        summary.duration_s / wall_s.max(1e-9)
    );
    sayln!(
        "{:<8} {:>7} {:>7} {:>7} {:>13} {:>12} {:>12}",
        "drone",
        "poses",
        "missing",
        "glitch",
        "max |pitch|",
        "max |roll|",
        "|e| rms/max"
    );
    for d in &summary.drones {
        sayln!(
            "{:<8} {:>7} {:>7} {:>7} {:>12.1}° {:>11.1}° {:>5.3}/{:.3} m",
            d.name,
            d.poses,
            d.missing,
            d.glitches,
            d.max_abs_pitch_rad.to_degrees(),
            d.max_abs_roll_rad.to_degrees(),
            d.formation_error_rms_m,
            d.formation_error_max_m
        );
    }
    sayln!("wrote {}", out.display());
    Ok(())
}
