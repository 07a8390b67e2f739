//! `quadtwin calibrate`: the twin's unknown parameters fitted from nominal flights.

use std::path::PathBuf;

use anyhow::Context as _;

use super::{Failure, create_parent, input, runtime};

/// The arguments of `quadtwin calibrate`.
#[derive(clap::Args)]
pub(crate) struct CalibrateArgs {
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
}

/// `quadtwin calibrate`: `--jobs` (default every core) and [`calibrate_command`].
pub(crate) fn run(args: CalibrateArgs) -> Result<(), Failure> {
    let CalibrateArgs {
        flights,
        config,
        out,
        report,
        jobs,
    } = args;
    let jobs = jobs.map_or_else(
        || std::thread::available_parallelism().map_or(1, |n| n.get()),
        |j| j as usize,
    );
    calibrate_command(&flights, &config, &out, report.as_deref(), jobs)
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
