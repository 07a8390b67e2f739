//! Scenario files on disk: TOML, optionally extending a base file.
//!
//! A file may start with `extends = "other.toml"` (relative to its own folder): the base is
//! loaded first and this file is merged over it key by key. Values and arrays (including
//! `[[drones]]` and `[[faults]]`) replace the base's; tables merge, except a table that names
//! its type (`variant`, `preset`, `kind` or `source`), which replaces the base's table whole,
//! since the other type's keys would not apply. Faulty variants of a scenario are written this
//! way.

use std::path::{Path, PathBuf};

use quadtwin_model::scenario::{Scenario, ScenarioConfig};
use serde::Serialize;
use thiserror::Error;

use crate::twin_section::{TwinKeys, TwinSection};

/// Why a scenario file could not be loaded.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum ScenarioFileError {
    /// The file could not be read.
    #[error("{path}: {error}")]
    Read {
        /// The file.
        path: PathBuf,
        /// The IO error.
        error: std::io::Error,
    },
    /// The file is not valid TOML.
    #[error("{path}: {message}")]
    Syntax {
        /// The file.
        path: PathBuf,
        /// What the TOML parser said (with line and column).
        message: String,
    },
    /// `extends` is not a string, or the chain is too deep (a cycle).
    #[error("{path}: extends: {reason}")]
    Extends {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// A trajectory file of `reference.file` is unreadable or malformed.
    #[error("{path}: {error}")]
    Trajectory {
        /// The scenario file.
        path: PathBuf,
        /// What is wrong with the trajectory file (naming its line and column).
        error: crate::trajectory_file::TrajectoryFileError,
    },
    /// The merged scenario does not fit the schema or fails validation.
    #[error("{path}: {error}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// The model's error, naming key and value.
        error: quadtwin_model::ModelError,
    },
}

const MAX_EXTENDS_DEPTH: usize = 8;

/// A config file as read: the model's part and the twin's keys.
#[derive(Debug, Clone)]
pub struct ConfigFile {
    /// The merged configuration the model reads, with names.
    pub model: ScenarioConfig,
    /// The twin's keys (`[twin]`, `drones[k].source`, a recorded reference).
    pub twin: TwinKeys,
}

impl ConfigFile {
    /// Reads a config from its text (no `extends`, no trajectory files).
    pub fn from_toml(text: &str) -> Result<Self, quadtwin_model::ModelError> {
        let table: toml::Table = text
            .parse()
            .map_err(|e: toml::de::Error| quadtwin_model::ModelError::Parse(e.to_string()))?;
        Self::from_table(table)
    }

    /// Splits a parsed (merged) table into the twin's keys and the model's config.
    pub fn from_table(mut table: toml::Table) -> Result<Self, quadtwin_model::ModelError> {
        let twin = TwinKeys::take(&mut table)?;
        let model = ScenarioConfig::from_table(table)?;
        Ok(Self { model, twin })
    }

    /// The file as TOML, every default written out: the model's sections in their order, then
    /// `[twin]` (what a simulated recording carries as its scenario).
    pub fn to_toml(&self) -> Result<String, toml::ser::Error> {
        /// The whole file in the order it is written.
        #[derive(Serialize)]
        struct Whole<'a> {
            #[serde(flatten)]
            model: &'a ScenarioConfig,
            twin: &'a TwinSection,
        }
        toml::to_string(&Whole {
            model: &self.model,
            twin: &self.twin.section,
        })
    }
}

/// A loaded scenario: its configuration and its validated model.
#[derive(Debug, Clone)]
pub struct LoadedScenario {
    /// The merged configuration, with names.
    pub config: ConfigFile,
    /// The validated, index-based scenario.
    pub scenario: Scenario,
}

/// Loads and validates the scenario at `path` for the simulator (its reference analytic).
pub fn load(path: &Path) -> Result<LoadedScenario, ScenarioFileError> {
    let config = load_config(path)?;
    let invalid = |error| ScenarioFileError::Invalid {
        path: path.to_owned(),
        error,
    };
    if config.twin.recorded_reference.is_some() {
        return Err(invalid(quadtwin_model::ModelError::Invalid {
            key: "reference.kind = \"channel\"".into(),
            reason: "a recorded reference is read by the twin from a recording; a simulation \
                     needs an analytic one or a trajectory file"
                .into(),
        }));
    }
    let scenario = config.model.validate().map_err(invalid)?;
    Ok(LoadedScenario { config, scenario })
}

/// Loads the configuration at `path` (with its `extends`) and the trajectory files its
/// reference names, checking its keys but not validating it as a simulation (the twin's config
/// does that itself: its reference may be a recorded channel).
pub fn load_config(path: &Path) -> Result<ConfigFile, ScenarioFileError> {
    let table = load_table(path, 0)?;
    let mut config = ConfigFile::from_table(table).map_err(|error| ScenarioFileError::Invalid {
        path: path.to_owned(),
        error,
    })?;
    // Paths were made relative to the files that name them while loading (below).
    crate::trajectory_file::load_into(&mut config.model, Path::new("")).map_err(|error| {
        ScenarioFileError::Trajectory {
            path: path.to_owned(),
            error,
        }
    })?;
    Ok(config)
}

/// Makes `reference.file` (and its segments') relative to the folder of the file naming it.
fn resolve_trajectory_paths(table: &mut toml::Table, dir: &Path) {
    let Some(toml::Value::Table(reference)) = table.get_mut("reference") else {
        return;
    };
    let rebase = |t: &mut toml::Table| {
        if let Some(toml::Value::String(file)) = t.get_mut("file")
            && Path::new(file.as_str()).is_relative()
        {
            *file = dir.join(&*file).to_string_lossy().into_owned();
        }
    };
    rebase(reference);
    if let Some(toml::Value::Array(segments)) = reference.get_mut("segments") {
        segments
            .iter_mut()
            .filter_map(toml::Value::as_table_mut)
            .for_each(rebase);
    }
}

fn load_table(path: &Path, depth: usize) -> Result<toml::Table, ScenarioFileError> {
    let text = std::fs::read_to_string(path).map_err(|error| ScenarioFileError::Read {
        path: path.to_owned(),
        error,
    })?;
    let mut table: toml::Table =
        text.parse()
            .map_err(|e: toml::de::Error| ScenarioFileError::Syntax {
                path: path.to_owned(),
                message: e.to_string(),
            })?;
    resolve_trajectory_paths(&mut table, path.parent().unwrap_or(Path::new("")));
    let Some(base) = table.remove("extends") else {
        return Ok(table);
    };
    let extends_error = |reason: String| ScenarioFileError::Extends {
        path: path.to_owned(),
        reason,
    };
    let toml::Value::String(base) = base else {
        return Err(extends_error(format!("expected a file name, found {base}")));
    };
    if depth >= MAX_EXTENDS_DEPTH {
        return Err(extends_error(format!(
            "more than {MAX_EXTENDS_DEPTH} levels (a cycle?)"
        )));
    }
    let base_path = path.parent().unwrap_or(Path::new(".")).join(base);
    let mut merged = load_table(&base_path, depth + 1)?;
    merge(&mut merged, table);
    Ok(merged)
}

/// Keys that give a table's type: a table holding one replaces the base's table whole.
const TYPE_KEYS: [&str; 4] = ["variant", "preset", "kind", "source"];

/// Merges `over` into `base`: tables merge recursively unless they name their type,
/// everything else replaces.
fn merge(base: &mut toml::Table, over: toml::Table) {
    for (key, value) in over {
        match (base.get_mut(&key), value) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o))
                if !TYPE_KEYS.iter().any(|k| o.contains_key(*k)) =>
            {
                merge(b, o)
            }
            (_, value) => {
                base.insert(key, value);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn merge_replaces_values_and_arrays_and_merges_tables() {
        let mut base: toml::Table = "a = 1\nlist = [1, 2]\n[t]\nx = 1\ny = 2\n".parse().unwrap();
        let over: toml::Table = "list = [3]\n[t]\ny = 5\n".parse().unwrap();
        merge(&mut base, over);
        assert_eq!(base["a"].as_integer(), Some(1));
        assert_eq!(base["list"].as_array().map(Vec::len), Some(1));
        assert_eq!(base["t"]["x"].as_integer(), Some(1));
        assert_eq!(base["t"]["y"].as_integer(), Some(5));
    }

    #[test]
    fn a_table_naming_its_type_replaces_the_base_table() {
        let mut base: toml::Table = "[controller]\nvariant = \"cnf\"\neta1 = 1.0\n"
            .parse()
            .unwrap();
        let over: toml::Table = "[controller]\nvariant = \"bounded-pd\"\nm = 4.0\n"
            .parse()
            .unwrap();
        merge(&mut base, over);
        assert!(base["controller"].get("eta1").is_none());
        assert_eq!(base["controller"]["variant"].as_str(), Some("bounded-pd"));
    }

    #[test]
    fn extends_cycle_is_an_error_not_a_stack_overflow() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("a.toml"), "extends = \"b.toml\"\n").unwrap();
        std::fs::write(dir.path().join("b.toml"), "extends = \"a.toml\"\n").unwrap();
        let err = load(&dir.path().join("a.toml")).unwrap_err();
        assert!(matches!(err, ScenarioFileError::Extends { .. }), "{err}");
    }
}
