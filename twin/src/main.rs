//! `quadtwin`: the command line. Parses arguments, calls the library, maps errors to exit codes.
//! Each subcommand's arguments and handler live in [`cli`].

use std::io::Write as _;
use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

#[macro_use]
mod cli;

use cli::{EXIT_CLOSED_PIPE, Failure};

/// Exit code for bad command-line usage (clap's own).
const EXIT_USAGE: u8 = 2;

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
    Sim(cli::sim::SimArgs),
    /// Monitor a flight live from OptiTrack Motive (NatNet): the replay's twin, fed frame by
    /// frame, with alerts as they happen. Ends on Ctrl-C (every file is finalized).
    Live(cli::live::LiveArgs),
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
    Calibrate(cli::calibrate::CalibrateArgs),
    /// Write the quadtwin viewer layout as a Rerun blueprint file (.rbl), for people who open
    /// .rrd files in a stock viewer.
    Blueprint(cli::tools::BlueprintArgs),
    /// Replay a recorded flight through the lockstep twin: predicted vs measured pitch/roll,
    /// deviation, mocap and disturbance events, a summary, and Rerun output.
    Replay(cli::replay::ReplayArgs),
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
        Command::Sim(args) => cli::sim::run(args),
        Command::Live(args) => cli::live::run(args),
        Command::Check { scenario } => cli::tools::check(&scenario),
        Command::Replay(args) => cli::replay::run(args),
        Command::Calibrate(args) => cli::calibrate::run(args),
        Command::Blueprint(args) => cli::tools::blueprint(&args),
        Command::Paper => cli::tools::paper(),
    }
}
