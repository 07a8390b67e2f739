//! The one error type of the twin library.

use thiserror::Error;

use crate::scenario_file::ScenarioFileError;

/// What a twin command can fail on, by kind: what the user gave (a config, a recording, an
/// option: [`TwinError::is_input`]) or producing the output.
///
/// Messages name the file, key or option and the value at fault.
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
    /// The recording or the stream cannot be used as the config asks (unreadable, a drone or
    /// channel missing): the whole chain of causes, rendered.
    #[error("{0}")]
    Input(String),
    /// Producing an output failed (a file, the Rerun stream, the network): the chain of causes,
    /// rendered.
    #[error("{0}")]
    Output(String),
}

impl TwinError {
    /// Whether the error is in what the user gave (exit 3 in the CLI) rather than in producing
    /// the output (exit 1).
    pub fn is_input(&self) -> bool {
        match self {
            Self::File(_) | Self::Model { .. } | Self::Config { .. } | Self::Option { .. } => true,
            Self::Input(_) => true,
            Self::Output(_) | Self::Record(_) => false,
        }
    }

    /// An error in the input, from its chain of causes.
    pub fn input(error: &(dyn std::error::Error + 'static)) -> Self {
        Self::Input(chain(error))
    }

    /// An error producing the output, from its chain of causes.
    pub fn output(error: &(dyn std::error::Error + 'static)) -> Self {
        Self::Output(chain(error))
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

/// The twin library's result.
pub type Result<T, E = TwinError> = std::result::Result<T, E>;

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, Error)]
    #[error("writing out.rrd")]
    struct Outer(#[source] std::io::Error);

    #[test]
    fn the_kind_decides_input_or_output_and_the_causes_are_kept_in_order() {
        let full = Outer(std::io::Error::other("no space left on device"));
        let output = TwinError::output(&full);
        assert!(!output.is_input());
        assert_eq!(
            output.to_string(),
            "writing out.rrd: no space left on device"
        );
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
}
