//! The subcommands of the `quadtwin` binary: each module holds one command's arguments and its
//! handler; here the pieces they share (output groups, stdout, exit codes).

use std::io::Write as _;
use std::net::{IpAddr, Ipv4Addr};
use std::path::PathBuf;

use anyhow::Context as _;
use quadtwin_ingest::UpAxis;
use quadtwin_ingest::natnet;
use quadtwin_twin::TwinError;
use quadtwin_twin::html_report::HtmlSink;

/// `print!` that hands a failed write (disk full, closed pipe) to the caller as a [`Failure`].
macro_rules! say {
    ($($arg:tt)*) => { $crate::cli::write_stdout(format_args!($($arg)*))? };
}

/// `println!` that hands a failed write to the caller as a [`Failure`].
macro_rules! sayln {
    ($($arg:tt)*) => { $crate::cli::write_stdout(format_args!("{}\n", format_args!($($arg)*)))? };
}

pub(crate) mod calibrate;
pub(crate) mod live;
pub(crate) mod replay;
pub(crate) mod sim;
pub(crate) mod tools;

/// Exit code for bad input: an unreadable or invalid scenario or recording.
pub(crate) const EXIT_INPUT: u8 = 3;
/// Exit code for a failure while producing output (e.g. disk full).
pub(crate) const EXIT_RUNTIME: u8 = 1;
/// Exit code of `replay --fail-on-deviation` when a deviation event occurred.
const EXIT_DEVIATION: u8 = 4;
/// Exit code of `replay --fail-on-partial` when part of the recording could not be read.
const EXIT_PARTIAL: u8 = 5;
/// Exit code when stdout is a closed pipe (`quadtwin … | head -1`): 128 + SIGPIPE, what a shell
/// reports for a program that SIGPIPE ended, and nothing more is written.
pub(crate) const EXIT_CLOSED_PIPE: u8 = 141;

/// The summary files and the exit code on deviations.
#[derive(clap::Args, Debug, Clone, Default)]
pub(crate) struct ReportArgs {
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

/// Multicast instead of unicast, on the emulator and the monitor alike.
#[derive(clap::Args, Debug, Clone)]
pub(crate) struct MulticastArgs {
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

pub(crate) fn parse_version(text: &str) -> Result<natnet::Version, String> {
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

pub(crate) fn parse_up_axis(text: &str) -> Result<UpAxis, String> {
    match text {
        "y" | "Y" => Ok(UpAxis::Y),
        "z" | "Z" => Ok(UpAxis::Z),
        _ => Err(format!("{text:?}: expected y or z")),
    }
}

/// Where the Rerun output goes; several at once are fine.
#[derive(clap::Args, Debug, Clone)]
pub(crate) struct RerunArgs {
    /// Save the Rerun recording to this .rrd file.
    #[arg(long)]
    save: Option<PathBuf>,
    /// How --save compresses the file's chunks: lz4 (Rerun's own), or off (a larger file,
    /// written with a third of the encoding work).
    #[arg(long, value_enum, default_value_t = SaveCompressionArg::Lz4, requires = "save")]
    save_compression: SaveCompressionArg,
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

/// `--save-compression`'s values.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub(crate) enum SaveCompressionArg {
    /// LZ4 (Rerun's own file sink's).
    Lz4,
    /// Uncompressed.
    Off,
}

impl RerunArgs {
    /// The Rerun outputs asked for.
    pub(crate) fn sinks(&self) -> Result<quadtwin_twin::rerun_sink::RerunSinks, TwinError> {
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
            save_compression: match self.save_compression {
                SaveCompressionArg::Lz4 => quadtwin_twin::rerun_sink::SaveCompression::Lz4,
                SaveCompressionArg::Off => quadtwin_twin::rerun_sink::SaveCompression::Off,
            },
            spawn: self.spawn,
            connect: self.connect.clone(),
            serve_web,
        })
    }
}

/// An error with the exit code it maps to.
pub(crate) struct Failure {
    pub(crate) code: u8,
    pub(crate) error: anyhow::Error,
}

/// A library error's exit code is its kind's: bad input 3, output 1.
impl From<TwinError> for Failure {
    fn from(error: TwinError) -> Self {
        Self {
            code: if error.is_input() {
                EXIT_INPUT
            } else {
                EXIT_RUNTIME
            },
            error: error.into(),
        }
    }
}

/// A failure in what the user gave (exit 3), for errors of other crates.
pub(crate) fn input(error: impl Into<anyhow::Error>) -> Failure {
    Failure {
        code: EXIT_INPUT,
        error: error.into(),
    }
}

/// A failure producing the output (exit 1), for errors of other crates.
pub(crate) fn runtime(error: impl Into<anyhow::Error>) -> Failure {
    Failure {
        code: EXIT_RUNTIME,
        error: error.into(),
    }
}

/// Writes to stdout, flushed; a closed pipe ends the command quietly with
/// [`EXIT_CLOSED_PIPE`], any other failure (e.g. `> /dev/full`) is an output error.
pub(crate) fn write_stdout(text: std::fmt::Arguments<'_>) -> Result<(), Failure> {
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

/// The twin config of `--config` (default built in), with `--threshold-deg` applied.
pub(crate) fn twin_config(
    config: Option<&std::path::Path>,
    threshold_deg: Option<f64>,
) -> Result<quadtwin_twin::twin_config::TwinConfig, Failure> {
    let mut config = quadtwin_twin::twin_config::load(config)?;
    if let Some(deg) = threshold_deg {
        if !(deg.is_finite() && deg > 0.0) {
            return Err(TwinError::option("--threshold-deg", deg, "must be > 0").into());
        }
        config.params.threshold_rad = deg.to_radians();
    }
    Ok(config)
}

/// Creates the folders of every output file.
pub(crate) fn create_output_parents(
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

/// The report, Rerun and HTML sinks as one.
pub(crate) fn fan_out<'a>(
    report: &'a mut quadtwin_twin::report::ReportSink,
    rerun: Option<&'a mut dyn quadtwin_twin::engine::TwinSink>,
    html: Option<&'a mut HtmlSink>,
) -> quadtwin_twin::replay::Fanout<Vec<&'a mut dyn quadtwin_twin::engine::TwinSink>> {
    let mut sinks: Vec<&'a mut dyn quadtwin_twin::engine::TwinSink> = vec![report];
    sinks.extend(rerun);
    if let Some(html) = html {
        sinks.push(html);
    }
    quadtwin_twin::replay::Fanout(sinks)
}

/// Prints where the web viewer is served, if it is.
pub(crate) fn print_web_url(sinks: &quadtwin_twin::rerun_sink::RerunSinks) -> Result<(), Failure> {
    if let Some(serve) = &sinks.serve_web {
        sayln!("web viewer: {}", serve.viewer_url());
    }
    Ok(())
}

/// Prints the summary table, writes the report files, and maps deviations to the exit code.
pub(crate) fn write_summary(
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
        quadtwin_twin::html_report::write(path, summary, html)?;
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

/// Creates the folder an output file goes into.
pub(crate) fn create_parent(path: &std::path::Path) -> anyhow::Result<()> {
    if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent)
            .with_context(|| format!("creating {}", parent.display()))?;
    }
    Ok(())
}
