//! The one error type of the twin library.

use thiserror::Error;

use crate::scenario_file::ScenarioFileError;

/// What a twin command can fail on, by kind: what the user gave (a config, a recording, an
/// option: [`TwinError::is_input`]) or producing the output.
///
/// Messages name the file, key or option and the value at fault; the causes are kept as the
/// error's sources (the CLI prints them as `outer: inner: …`).
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum TwinError {
    /// A config or scenario file is unreadable or does not fit the schema.
    #[error(transparent)]
    File(#[from] ScenarioFileError),
    /// A config's value is invalid for the model.
    #[error("{origin}: {error}")]
    Model {
        /// Where the config came from (a path, or the built-in default).
        origin: String,
        /// The model's error, naming key and value.
        #[source]
        error: quadtwin_model::ModelError,
    },
    /// The model refused what the twin gave it (a scenario, a window of the flight): the
    /// model's error, naming key and value.
    #[error(transparent)]
    Scenario(#[from] quadtwin_model::ModelError),
    /// A config is invalid for the twin (a key of its own, or one a twin must not have).
    #[error("{origin}: {reason}")]
    Config {
        /// Where the config came from.
        origin: String,
        /// What is wrong, naming the key and value.
        reason: String,
    },
    /// A command-line option's value is out of its range.
    #[error("{option} {value}: {reason}")]
    Option {
        /// The option, e.g. `--speed`.
        option: String,
        /// The value given.
        value: String,
        /// What it must be.
        reason: String,
    },
    /// Recording a simulation failed (writing the MCAP file).
    #[error(transparent)]
    Record(#[from] crate::record::RecordError),
    /// Calibrating failed: a flight could not be replayed, or the flights cannot identify the
    /// parameters.
    #[error(transparent)]
    Calibrate(#[from] crate::calibrate::CalibrateError),
    /// Reading or decoding a recording failed (the reader names the file and where).
    #[error(transparent)]
    Ingest(#[from] quadtwin_ingest::IngestError),
    /// The NatNet stream failed (the network).
    #[error(transparent)]
    NatNet(#[from] quadtwin_ingest::NatNetError),
    /// A file, socket or thread of the operating system failed.
    #[error(transparent)]
    Io(#[from] std::io::Error),
    /// The Rerun SDK failed (the `.rrd` file, the viewer, the stream).
    #[error(transparent)]
    Rerun(Box<dyn std::error::Error + Send + Sync + 'static>),
    /// Drawing a plot of the HTML report failed.
    #[error("drawing a plot of the HTML report: {0}")]
    Plot(String),
    /// The flight cannot be used as the config asks (a drone or channel missing, no
    /// formation left): what, naming the file and the drones.
    #[error("{0}")]
    Flight(String),
    /// A sink or a worker thread failed or was used out of order (a frame before setup, a
    /// thread that panicked).
    #[error("{0}")]
    Sink(String),
    /// What was being done when `source` failed; the kind is the source's.
    #[error("{context}")]
    Context {
        /// What was being done, e.g. `opening a.mcap`.
        context: String,
        /// What failed.
        #[source]
        source: Box<TwinError>,
    },
    /// Whatever failed while reading a flight into the twin (a replay) counts as the input's;
    /// the error itself as it was.
    #[error(transparent)]
    Input(Box<TwinError>),
    /// Whatever failed while producing an output (a live session, the emulator, a report
    /// file) counts as the output's; the error itself as it was.
    #[error(transparent)]
    Output(Box<TwinError>),
}

impl TwinError {
    /// Whether the error is in what the user gave (exit 3 in the CLI) rather than in producing
    /// the output (exit 1).
    pub fn is_input(&self) -> bool {
        match self {
            Self::File(_) | Self::Model { .. } | Self::Config { .. } | Self::Option { .. } => true,
            Self::Scenario(_) => true,
            Self::Ingest(_) | Self::Flight(_) | Self::Calibrate(_) | Self::Input(_) => true,
            Self::Context { source, .. } => source.is_input(),
            Self::Record(_)
            | Self::NatNet(_)
            | Self::Io(_)
            | Self::Rerun(_)
            | Self::Plot(_)
            | Self::Sink(_)
            | Self::Output(_) => false,
        }
    }

    /// `error`, counted as the input's whatever its kind (see [`TwinError::Input`]).
    pub fn input(error: impl Into<TwinError>) -> Self {
        match error.into() {
            already @ Self::Input(_) => already,
            error => Self::Input(Box::new(error)),
        }
    }

    /// `error`, counted as the output's whatever its kind (see [`TwinError::Output`]).
    pub fn output(error: impl Into<TwinError>) -> Self {
        match error.into() {
            already @ Self::Output(_) => already,
            error => Self::Output(Box::new(error)),
        }
    }

    /// A Rerun SDK error (its several error types as one kind).
    pub fn rerun(error: impl std::error::Error + Send + Sync + 'static) -> Self {
        Self::Rerun(Box::new(error))
    }

    /// An option out of range: `--speed 0: must be > 0`.
    pub fn option(option: &str, value: impl std::fmt::Display, reason: &str) -> Self {
        Self::Option {
            option: option.to_owned(),
            value: value.to_string(),
            reason: reason.to_owned(),
        }
    }
}

/// The Rerun SDK's errors (and the layout's, sent through it) are [`TwinError::Rerun`].
macro_rules! rerun_errors {
    ($($error:ty),* $(,)?) => {
        $(impl From<$error> for TwinError {
            fn from(error: $error) -> Self {
                Self::rerun(error)
            }
        })*
    };
}

rerun_errors!(
    rerun::RecordingStreamError,
    rerun::SerializationError,
    rerun::log::ChunkError,
    rerun::sink::FileSinkError,
    rerun::SpawnError,
    quadtwin_blueprints::BlueprintError,
);

/// Context on a result, as the CLI's errors have it: the error becomes the source of a
/// [`TwinError::Context`] that says what was being done.
pub trait Context<T> {
    /// Adds `context` to the error.
    fn context(self, context: impl std::fmt::Display) -> Result<T>;
    /// Adds the context `f` makes (only on error).
    fn with_context<C: std::fmt::Display>(self, f: impl FnOnce() -> C) -> Result<T>;
}

impl<T, E: Into<TwinError>> Context<T> for std::result::Result<T, E> {
    fn context(self, context: impl std::fmt::Display) -> Result<T> {
        self.map_err(|e| TwinError::Context {
            context: context.to_string(),
            source: Box::new(e.into()),
        })
    }

    fn with_context<C: std::fmt::Display>(self, f: impl FnOnce() -> C) -> Result<T> {
        self.map_err(|e| TwinError::Context {
            context: f().to_string(),
            source: Box::new(e.into()),
        })
    }
}

/// The twin library's result.
pub type Result<T, E = TwinError> = std::result::Result<T, E>;

#[cfg(test)]
mod tests {
    use super::*;

    /// `outer: inner: …`, as the CLI prints a chain of causes.
    fn chain(error: &(dyn std::error::Error + 'static)) -> String {
        let mut text = error.to_string();
        let mut source = error.source();
        while let Some(e) = source {
            text.push_str(": ");
            text.push_str(&e.to_string());
            source = e.source();
        }
        text
    }

    #[test]
    fn the_kind_decides_input_or_output_and_the_causes_are_kept_in_order() {
        let full: Result<()> = Err(std::io::Error::other("no space left on device").into());
        let output = TwinError::output(full.context("writing out.rrd").unwrap_err());
        assert!(!output.is_input());
        assert_eq!(chain(&output), "writing out.rrd: no space left on device");
        let option = TwinError::option("--speed", 0.0, "must be > 0");
        assert!(option.is_input());
        assert_eq!(option.to_string(), "--speed 0: must be > 0");
        let model = TwinError::Model {
            origin: "a.toml".into(),
            error: quadtwin_model::ModelError::NoDrones,
        };
        assert!(model.is_input());
        assert_eq!(model.to_string(), "a.toml: drones: no drone declared");
    }

    #[test]
    fn context_keeps_the_kind_of_its_source_and_a_command_can_claim_it() {
        let missing: Result<()> = Err(TwinError::Flight("uav3 has no pose".into()));
        let missing = missing.context("a.mcap").unwrap_err();
        assert!(missing.is_input());
        assert_eq!(chain(&missing), "a.mcap: uav3 has no pose");
        let broken = TwinError::Sink("frame before setup".into());
        assert!(!broken.is_input());
        let claimed = TwinError::input(TwinError::input(broken));
        assert!(claimed.is_input());
        assert!(matches!(&claimed, TwinError::Input(inner) if !inner.is_input()));
        assert_eq!(chain(&claimed), "frame before setup");
    }
}
