//! The one error type of the model crate.

use thiserror::Error;

/// Everything that can be wrong with a formation, a controller or a scenario given to the model.
///
/// Messages name the offending key and value so that a user can fix a config file from the
/// message alone.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum ModelError {
    /// A numeric parameter is NaN or infinite.
    #[error("{key} = {value}: must be a finite number")]
    NotFinite {
        /// Dotted config key, e.g. `controller.k1`.
        key: String,
        /// The value found.
        value: f64,
    },
    /// A parameter that must be strictly positive is zero or negative.
    #[error("{key} = {value}: must be > 0")]
    NotPositive {
        /// Dotted config key.
        key: String,
        /// The value found.
        value: f64,
    },
    /// A parameter is outside its allowed range.
    #[error("{key} = {value}: must be in {range}")]
    OutOfRange {
        /// Dotted config key.
        key: String,
        /// The value found.
        value: f64,
        /// The allowed range, as text (e.g. `(0, 1]`).
        range: String,
    },
    /// A drone name is referenced (edge, leader, fault) but not declared.
    #[error("{key}: unknown drone {name:?} (declared: {declared})")]
    UnknownDrone {
        /// Dotted config key where the name appeared.
        key: String,
        /// The unknown name.
        name: String,
        /// The declared drone names, comma separated.
        declared: String,
    },
    /// The same drone is declared twice.
    #[error("drones: {name:?} is declared twice")]
    DuplicateDrone {
        /// The repeated name.
        name: String,
    },
    /// A formation needs at least one drone.
    #[error("drones: no drone declared")]
    NoDrones,
    /// An edge joins a drone to itself (the graph must be simple).
    #[error("formation.edges: self-loop on {name:?} (the graph must be simple)")]
    SelfLoop {
        /// The drone of the self-loop.
        name: String,
    },
    /// An edge is listed twice (the graph must be simple).
    #[error("formation.edges: edge {a:?}-{b:?} is listed twice (the graph must be simple)")]
    DuplicateEdge {
        /// One end.
        a: String,
        /// The other end.
        b: String,
    },
    /// Corollary 1: a connected sub-group without a leader makes G singular.
    #[error(
        "formation: the connected sub-group {{{}}} has no leader, so the interaction matrix G is \
         singular (Corollary 1); make one of them a leader or connect it to a group with one",
        members.join(", ")
    )]
    LeaderlessGroup {
        /// The names of the drones of that sub-group.
        members: Vec<String>,
    },
    /// A parameter that needs a specific size got another one.
    #[error("{key}: expected {expected} values, found {found}")]
    WrongLength {
        /// Dotted config key.
        key: String,
        /// How many values are needed.
        expected: usize,
        /// How many were given.
        found: usize,
    },
    /// A fault, reference or other item is inconsistent (e.g. end before start).
    #[error("{key}: {reason}")]
    Invalid {
        /// Dotted config key.
        key: String,
        /// What is wrong, in words.
        reason: String,
    },
    /// A trajectory has fewer samples or pieces than it needs.
    #[error("needs at least {needed} {what}, found {found}")]
    TrajectoryTooShort {
        /// `samples` or `pieces`.
        what: String,
        /// The minimum.
        needed: usize,
        /// What was given.
        found: usize,
    },
    /// A sample or piece of a trajectory is wrong.
    #[error("{what} {index}: {reason}")]
    TrajectoryEntry {
        /// `sample` or `piece`.
        what: String,
        /// Its index, from 0.
        index: usize,
        /// What is wrong.
        reason: String,
    },
    /// A spline could not be fitted to a trajectory table.
    #[error("spline fit: {0}")]
    SplineFit(String),
    /// The scenario text is not valid TOML or does not fit the schema (unknown key, wrong type).
    #[error("scenario: {0}")]
    Parse(String),
}

/// Checks that `value` is finite, naming `key` otherwise.
pub(crate) fn finite(key: &str, value: f64) -> Result<f64, ModelError> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(ModelError::NotFinite {
            key: key.to_owned(),
            value,
        })
    }
}

/// Checks that `value` is finite and strictly positive, naming `key` otherwise.
pub(crate) fn positive(key: &str, value: f64) -> Result<f64, ModelError> {
    finite(key, value)?;
    if value > 0.0 {
        Ok(value)
    } else {
        Err(ModelError::NotPositive {
            key: key.to_owned(),
            value,
        })
    }
}

/// Checks that `value` is finite and `>= 0`, naming `key` otherwise.
pub(crate) fn non_negative(key: &str, value: f64) -> Result<f64, ModelError> {
    finite(key, value)?;
    if value >= 0.0 {
        Ok(value)
    } else {
        Err(ModelError::OutOfRange {
            key: key.to_owned(),
            value,
            range: "[0, ∞)".to_owned(),
        })
    }
}

/// The documented range of a numeric config key: `(lo, hi]` when `lo_open`, else `[lo, hi]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bounds {
    /// Lower end.
    pub lo: f64,
    /// Whether the lower end is excluded.
    pub lo_open: bool,
    /// Upper end (included).
    pub hi: f64,
}

impl Bounds {
    /// `(lo, hi]`.
    pub const fn above(lo: f64, hi: f64) -> Self {
        Self {
            lo,
            lo_open: true,
            hi,
        }
    }

    /// `[lo, hi]`.
    pub const fn closed(lo: f64, hi: f64) -> Self {
        Self {
            lo,
            lo_open: false,
            hi,
        }
    }

    /// `value` if finite and within the bounds, else the error naming `key`, the value and the
    /// range.
    pub fn check(&self, key: &str, value: f64) -> Result<f64, ModelError> {
        finite(key, value)?;
        let above = if self.lo_open {
            value > self.lo
        } else {
            value >= self.lo
        };
        if above && value <= self.hi {
            return Ok(value);
        }
        let open = if self.lo_open { '(' } else { '[' };
        Err(ModelError::OutOfRange {
            key: key.to_owned(),
            value,
            range: format!("{open}{}, {}]", self.lo, self.hi),
        })
    }
}
