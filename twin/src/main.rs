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
    },
    /// Validate a scenario and print its formation analysis (G, eigenvalues, Prop. 5).
    Check {
        /// Scenario file (TOML).
        scenario: PathBuf,
    },
    /// Reproduce the paper's Section IV-A comparison of the Table I controllers.
    Paper,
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
        Command::Paper => {
            let rows = quadtwin_model::paper::reproduce_table_i().map_err(runtime)?;
            print!("{}", quadtwin_model::paper::format_table(&rows));
            Ok(())
        }
    }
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
