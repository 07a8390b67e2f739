//! `quadtwin`: the command line. Parses arguments, calls the library, maps errors to exit codes.

use std::fs::File;
use std::io::BufWriter;
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context as _;
use clap::{Parser, Subcommand};
use quadtwin_twin::{check, record, scenario_file};

/// Exit code for bad command-line usage (clap's own).
const EXIT_USAGE: u8 = 2;
/// Exit code for bad input: an unreadable or invalid scenario or recording.
const EXIT_INPUT: u8 = 3;
/// Exit code for a failure while producing output (e.g. disk full).
const EXIT_RUNTIME: u8 = 1;
/// Exit code of `replay --fail-on-deviation` when a deviation event occurred.
const EXIT_DEVIATION: u8 = 4;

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
        /// Output MCAP file.
        #[arg(long)]
        out: PathBuf,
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
    },
    /// Validate a scenario and print its formation analysis (G, eigenvalues, Prop. 5).
    Check {
        /// Scenario file (TOML).
        scenario: PathBuf,
    },
    /// Reproduce the paper's Section IV-A comparison of the Table I controllers.
    Paper,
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
        /// The recording (MCAP).
        flight: PathBuf,
        /// Formation config (TOML, as in data/formation/); default: the paper's circle set-up.
        #[arg(long)]
        config: Option<PathBuf>,
        /// Override the pitch/roll deviation threshold, degrees.
        #[arg(long)]
        threshold_deg: Option<f64>,
        /// Write the summary as JSON.
        #[arg(long)]
        report: Option<PathBuf>,
        /// Write a JUnit XML file (one test case per drone and angle) for CI.
        #[arg(long)]
        junit: Option<PathBuf>,
        /// Exit with code 4 when a deviation event occurred.
        #[arg(long)]
        fail_on_deviation: bool,
        #[command(flatten)]
        rerun: RerunArgs,
    },
}

/// Where the Rerun output goes; several at once are fine.
#[derive(clap::Args, Debug, Clone, Default)]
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
            eprintln!("error: {error:#}");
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
        } => {
            let mut config = scenario_file::load(&scenario).map_err(input)?.config;
            if let Some(v) = duration_s {
                config.sim.duration_s = v;
            }
            if let Some(v) = mocap_rate_hz {
                config.mocap.rate_hz = v;
            }
            if let Some(v) = seed {
                config.sim.seed = v;
            }
            let scenario_model = config
                .validate()
                .with_context(|| format!("{} with command-line overrides", scenario.display()))
                .map_err(input)?;
            // What was simulated, overrides included, goes into the recording's metadata.
            let scenario_toml = toml::to_string(&config).map_err(runtime)?;
            if let Some(parent) = out.parent().filter(|p| !p.as_os_str().is_empty()) {
                std::fs::create_dir_all(parent)
                    .with_context(|| format!("creating {}", parent.display()))
                    .map_err(runtime)?;
            }
            let file = File::create(&out)
                .with_context(|| format!("creating {}", out.display()))
                .map_err(runtime)?;
            let started = std::time::Instant::now();
            let (summary, writer) = record::record_simulation(
                scenario_model,
                &scenario_toml,
                BufWriter::new(file),
                record::RecordOptions {
                    truth_every_frames: truth_every,
                    onboard: record_onboard,
                    reference: record_reference,
                    ..Default::default()
                },
            )
            .map_err(runtime)?;
            writer
                .into_inner()
                .map_err(|e| runtime(e.into_error()))?
                .sync_all()
                .map_err(runtime)?;
            print_sim_summary(&summary, &out, started.elapsed().as_secs_f64());
            Ok(())
        }
        Command::Check { scenario } => {
            let loaded = scenario_file::load(&scenario).map_err(input)?;
            print!("{}", check::formation_report(&loaded.scenario));
            Ok(())
        }
        Command::Replay {
            flight,
            config,
            threshold_deg,
            report,
            junit,
            fail_on_deviation,
            rerun,
        } => replay_command(
            &flight,
            config.as_deref(),
            threshold_deg,
            report.as_deref(),
            junit.as_deref(),
            fail_on_deviation,
            &rerun,
        ),
        Command::Blueprint { out, drones } => {
            create_parent(&out).map_err(runtime)?;
            quadtwin_blueprints::write_rbl(&out, &drones)
                .with_context(|| format!("writing {}", out.display()))
                .map_err(runtime)?;
            println!(
                "wrote {} (open it in the viewer next to a quadtwin .rrd)",
                out.display()
            );
            Ok(())
        }
        Command::Paper => {
            let rows = quadtwin_model::paper::reproduce_table_i().map_err(runtime)?;
            print!("{}", quadtwin_model::paper::format_table(&rows));
            Ok(())
        }
    }
}

fn replay_command(
    flight: &std::path::Path,
    config: Option<&std::path::Path>,
    threshold_deg: Option<f64>,
    report_path: Option<&std::path::Path>,
    junit_path: Option<&std::path::Path>,
    fail_on_deviation: bool,
    rerun_args: &RerunArgs,
) -> Result<(), Failure> {
    use quadtwin_twin::{replay, report, twin_config};
    let mut config = twin_config::load(config).map_err(input)?;
    if let Some(deg) = threshold_deg {
        if !(deg.is_finite() && deg > 0.0) {
            return Err(input(anyhow::anyhow!("--threshold-deg {deg}: must be > 0")));
        }
        config.params.threshold_rad = deg.to_radians();
    }
    for path in [report_path, junit_path, rerun_args.save.as_deref()]
        .into_iter()
        .flatten()
    {
        create_parent(path).map_err(runtime)?;
    }
    let mut report_sink = report::ReportSink::new(flight.display().to_string());
    let mut rerun_sink = rerun_sink(flight, rerun_args).map_err(runtime)?;
    let mut sinks: Vec<&mut dyn quadtwin_twin::engine::TwinSink> = vec![&mut report_sink];
    if let Some(s) = rerun_sink.as_mut() {
        sinks.push(s);
    }
    let mut fanout = replay::Fanout(sinks);
    let stats = replay::replay(flight, &config, &mut fanout, true).map_err(input)?;
    drop(fanout);
    let mut summary = report_sink.report();
    summary.input_skips = stats.skips.clone();
    if let Some(offset) = stats.truncated_at_offset {
        summary.input_skips.insert(
            format!("truncated file: the last record, at byte {offset}, is cut off"),
            1,
        );
    }
    print!("{}", report::terminal_table(&summary));
    if let Some(path) = report_path {
        let json = serde_json::to_string_pretty(&summary).map_err(runtime)?;
        std::fs::write(path, json)
            .with_context(|| format!("writing {}", path.display()))
            .map_err(runtime)?;
        println!("wrote {}", path.display());
    }
    if let Some(path) = junit_path {
        std::fs::write(path, report::junit_xml(&summary))
            .with_context(|| format!("writing {}", path.display()))
            .map_err(runtime)?;
        println!("wrote {}", path.display());
    }
    if let Some(path) = &rerun_args.save {
        println!(
            "wrote {} — open it with: rerun {} (pip install rerun-sdk==0.36.3)",
            path.display(),
            path.display()
        );
    }
    if fail_on_deviation && summary.deviation_count() > 0 {
        return Err(Failure {
            code: EXIT_DEVIATION,
            error: anyhow::anyhow!("{} deviation event(s)", summary.deviation_count()),
        });
    }
    Ok(())
}

/// Creates the folder an output file goes into.
fn create_parent(path: &std::path::Path) -> anyhow::Result<()> {
    if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent)
            .with_context(|| format!("creating {}", parent.display()))?;
    }
    Ok(())
}

/// The Rerun sink for the requested outputs, if any.
fn rerun_sink(
    flight: &std::path::Path,
    args: &RerunArgs,
) -> anyhow::Result<Option<quadtwin_twin::rerun_sink::RerunSink>> {
    let sinks = quadtwin_twin::rerun_sink::RerunSinks {
        save: args.save.clone(),
        spawn: args.spawn,
        connect: args.connect.clone(),
    };
    if sinks.is_empty() {
        return Ok(None);
    }
    let name = flight
        .file_stem()
        .map_or_else(|| "flight".to_owned(), |s| s.to_string_lossy().into_owned());
    quadtwin_twin::rerun_sink::RerunSink::new(&sinks, &name).map(Some)
}

fn print_sim_summary(summary: &record::RecordSummary, out: &std::path::Path, wall_s: f64) {
    println!(
        "simulated {:.1} s, {} mocap frames, in {:.2} s ({:.0}x real time)",
        summary.duration_s,
        summary.frames,
        wall_s,
        summary.duration_s / wall_s.max(1e-9)
    );
    println!(
        "{:<8} {:>7} {:>7} {:>7} {:>13} {:>12} {:>12}",
        "drone", "poses", "missing", "glitch", "max |pitch|", "max |roll|", "|e| rms/max"
    );
    for d in &summary.drones {
        println!(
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
    println!("wrote {}", out.display());
}
