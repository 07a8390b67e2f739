//! `quadtwin calibrate`: the twin's unknown parameters fitted from nominal flights.

use std::path::{Path, PathBuf};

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
    /// Also save each drone's pitch/roll residual before and after as a Rerun recording.
    #[arg(long)]
    save: Option<PathBuf>,
    /// Keep the config's deviation threshold (by default the calibrated config lowers it
    /// to 3.5× the largest healthy 99th percentile after the fit, at least 0.5°).
    #[arg(long)]
    keep_threshold: bool,
}

/// Where a calibration writes: the config, the JSON report, the `.rrd`.
struct Outputs<'a> {
    out: &'a Path,
    report: Option<&'a Path>,
    save: Option<&'a Path>,
}

/// `quadtwin calibrate`: `--jobs` (default every core) and [`calibrate_command`].
pub(crate) fn run(args: CalibrateArgs) -> Result<(), Failure> {
    let CalibrateArgs {
        flights,
        config,
        out,
        report,
        jobs,
        save,
        keep_threshold,
    } = args;
    let jobs = jobs.map_or_else(
        || std::thread::available_parallelism().map_or(1, |n| n.get()),
        |j| j as usize,
    );
    let options = quadtwin_twin::calibrate::CalibrateOptions {
        jobs,
        keep_threshold,
    };
    let outputs = Outputs {
        out: &out,
        report: report.as_deref(),
        save: save.as_deref(),
    };
    calibrate_command(&flights, &config, &outputs, options)
}

/// `quadtwin calibrate`: fits, prints the summary, writes the config (and the report). Nothing
/// is written unless the fit succeeded.
fn calibrate_command(
    flights: &[PathBuf],
    config_path: &Path,
    outputs: &Outputs<'_>,
    options: quadtwin_twin::calibrate::CalibrateOptions,
) -> Result<(), Failure> {
    use quadtwin_twin::calibrate;
    let Outputs { out, report, save } = *outputs;
    let started = std::time::Instant::now();
    let config = quadtwin_twin::twin_config::load(Some(config_path)).map_err(input)?;
    let bar = calibrate::progress_bar(flights.len());
    let recorded = calibrate::record_flights(flights, &config, &bar).map_err(input)?;
    let calibration =
        calibrate::calibrate_flights(&recorded, &config, options, &bar).map_err(input)?;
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
    if let Some(path) = save {
        create_parent(path).map_err(runtime)?;
        calibrate::rrd::save(path, &recorded, &calibration).map_err(runtime)?;
        sayln!("wrote {}", path.display());
    }
    Ok(())
}
