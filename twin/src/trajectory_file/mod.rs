//! Trajectory files named by `reference.file`: sampled tables ([`table`]) and Crazyswarm /
//! uav_trajectories piecewise polynomials ([`crazyswarm`]), read and checked here (every error
//! names the file, line and column) and handed to the model as typed data.

pub mod crazyswarm;
pub mod table;

use std::path::{Path, PathBuf};

use quadtwin_model::reference_config::{TrajectoryData, files_mut};
use quadtwin_model::scenario::{ReferenceKind, ScenarioConfig};
use thiserror::Error;

/// Why a trajectory file could not be used.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum TrajectoryFileError {
    /// The file could not be read.
    #[error("{key}.file = {path}: {error}")]
    Read {
        /// The config key naming it (`reference`, `reference.segments[1]`).
        key: String,
        /// The file.
        path: PathBuf,
        /// The IO error.
        error: std::io::Error,
    },
    /// The file's content is wrong at a line and column (both from 1; column = field number).
    #[error("{path}: line {line}, column {column}: {reason}")]
    At {
        /// The file.
        path: PathBuf,
        /// Line, from 1.
        line: u64,
        /// Field, from 1.
        column: usize,
        /// What is wrong.
        reason: String,
    },
    /// The file has no data row.
    #[error("{path}: {reason}")]
    Empty {
        /// The file.
        path: PathBuf,
        /// What is missing.
        reason: String,
    },
    /// `reference.kind` has no file format.
    #[error("{key}.file: only for kind = \"table\" or \"polynomial\" (kind is {kind:?})")]
    NotAFileKind {
        /// The config key.
        key: String,
        /// The kind given.
        kind: String,
    },
}

/// A problem at a line and column of the file, before the path is known.
#[derive(Debug, Clone, PartialEq)]
pub struct ParseError {
    /// Line, from 1 (0: the file as a whole).
    pub line: u64,
    /// Field, from 1.
    pub column: usize,
    /// What is wrong.
    pub reason: String,
}

impl ParseError {
    fn into_file_error(self, path: &Path) -> TrajectoryFileError {
        if self.line == 0 {
            TrajectoryFileError::Empty {
                path: path.to_owned(),
                reason: self.reason,
            }
        } else {
            TrajectoryFileError::At {
                path: path.to_owned(),
                line: self.line,
                column: self.column,
                reason: self.reason,
            }
        }
    }
}

/// Reads the trajectory files `config`'s reference names (relative to `base_dir`) into its
/// `loaded` fields, so that the model can build the reference.
pub fn load_into(config: &mut ScenarioConfig, base_dir: &Path) -> Result<(), TrajectoryFileError> {
    let Some(reference) = config.reference.as_mut() else {
        return Ok(());
    };
    for (key, reference) in files_mut(reference, "reference") {
        let Some(file) = reference.file.clone() else {
            continue;
        };
        let path = base_dir.join(&file);
        let read = |path: &Path| {
            std::fs::read_to_string(path).map_err(|error| TrajectoryFileError::Read {
                key: key.clone(),
                path: path.to_owned(),
                error,
            })
        };
        let data = match reference.kind {
            ReferenceKind::Table => TrajectoryData::Table(
                table::parse(&read(&path)?).map_err(|e| e.into_file_error(&path))?,
            ),
            ReferenceKind::Polynomial => TrajectoryData::Polynomial(
                crazyswarm::parse(&read(&path)?).map_err(|e| e.into_file_error(&path))?,
            ),
            other => {
                return Err(TrajectoryFileError::NotAFileKind {
                    key,
                    kind: other.name().to_owned(),
                });
            }
        };
        reference.loaded = Some(data);
    }
    Ok(())
}

/// One data line of a trajectory file: its fields, trimmed.
type Record = Vec<String>;

/// Numeric fields of one record: the values, or the first bad field's error.
fn numbers(record: &[String], line: u64, names: &[String]) -> Result<Vec<f64>, ParseError> {
    record
        .iter()
        .enumerate()
        .map(|(k, field)| {
            let at = |reason: String| ParseError {
                line,
                column: k + 1,
                reason,
            };
            let name = names.get(k).map_or("", String::as_str);
            let value: f64 = field
                .parse()
                .map_err(|_| at(format!("{name}: {field:?} is not a number")))?;
            if value.is_finite() {
                Ok(value)
            } else {
                Err(at(format!("{name}: {field} is not a finite number")))
            }
        })
        .collect()
}

/// The comma-separated records of `text` with their line numbers (from 1); blank lines and
/// `#` comment lines are skipped, fields trimmed. (Trajectory files hold numbers and column
/// names only: no quoting.)
fn records(text: &str) -> Vec<(u64, Record)> {
    text.lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty() && !l.trim_start().starts_with('#'))
        .map(|(i, l)| {
            (
                i as u64 + 1,
                l.split(',').map(|f| f.trim().to_owned()).collect(),
            )
        })
        .collect()
}
