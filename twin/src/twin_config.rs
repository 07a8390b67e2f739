//! The formation config of the twin (`--config`): the drones, their controllers and vehicle as
//! the lab configured them, and the `[twin]` section. Same format as scenario files, without
//! the simulator's sections: a twin must not know the faults it is there to find.

use std::collections::BTreeMap;
use std::path::Path;

use quadtwin_ingest::{OnboardChannel, ReaderOptions};
use quadtwin_model::reference::Reference;
use quadtwin_model::reference_config::ReferenceStart;
use quadtwin_model::scenario::{Scenario, ScenarioConfig};

use crate::engine::TwinParams;
use crate::error::TwinError;
use crate::scenario_file::{self, ConfigFile};
use crate::twin_section::{RecordedReferenceConfig, TwinSection};

/// The default formation config: the paper's circle set-up.
pub const DEFAULT_CONFIG: &str = include_str!("../../data/formation/paper-circle.toml");

/// A loaded, validated twin config.
#[derive(Debug, Clone)]
pub struct TwinConfig {
    /// Where it came from (a path, or `built-in paper-circle`).
    pub origin: String,
    /// The configuration, as TOML text (sent to the viewer).
    pub toml: String,
    /// The formation, controllers and vehicle.
    pub scenario: Scenario,
    /// Detector settings.
    pub params: TwinParams,
    /// How to read recordings.
    pub reader: ReaderOptions,
    /// The recorded reference channel, when `reference.kind = "channel"`.
    pub reference_channel: Option<ReferenceChannel>,
    /// `reference.start = "auto"`: the reference's start is estimated from the recording
    /// ([`crate::align`]); `scenario.reference` is then the unshifted trajectory.
    pub auto_start: bool,
}

/// `reference.kind = "channel"`: r(t) read from the recording.
#[derive(Debug, Clone, PartialEq)]
pub struct ReferenceChannel {
    /// The topic (`reference.topic`, default `/formation/reference`).
    pub topic: String,
    /// Window of the causal fit of r, ṙ, r̈ (`reference.window_s`, default 0.05), s.
    pub window_s: f64,
}

/// Default `reference.window_s` of a recorded reference, s.
pub const DEFAULT_REFERENCE_WINDOW_S: f64 = 0.05;
/// Largest `reference.window_s` accepted, s.
pub const MAX_REFERENCE_WINDOW_S: f64 = 60.0;

/// Loads `path`, or the built-in paper-circle config when `None`.
pub fn load(path: Option<&Path>) -> Result<TwinConfig, TwinError> {
    let (origin, config) = match path {
        Some(p) => (p.display().to_string(), scenario_file::load_config(p)?),
        None => {
            let origin = "built-in paper-circle".to_owned();
            let config =
                ConfigFile::from_toml(DEFAULT_CONFIG).map_err(|error| TwinError::Model {
                    origin: origin.clone(),
                    error,
                })?;
            (origin, config)
        }
    };
    from_config(origin, config)
}

fn from_config(origin: String, config: ConfigFile) -> Result<TwinConfig, TwinError> {
    let model = |error| TwinError::Model {
        origin: origin.clone(),
        error,
    };
    let ConfigFile {
        model: mut checked,
        twin,
    } = config.clone();
    let reference_channel = twin
        .recorded_reference
        .as_ref()
        .map(|r| reference_channel(&origin, r))
        .transpose()?;
    let auto_start = take_auto_start(&origin, &mut checked)?;
    if !checked.faults.is_empty() {
        return Err(TwinError::Config {
            origin: origin.clone(),
            reason: "faults: a twin config must not contain the simulator's faults (they are the \
                     ground truth the twin has to find); use the formation file, e.g. \
                     data/formation/"
                .into(),
        });
    }
    let scenario = match reference_channel {
        // Before its first sample a recorded reference is the origin at rest (the engine's
        // `use_recorded_reference`): the start positions are the slots about it.
        Some(_) => checked.validate_with_reference(Reference::Fixed {
            point_m: nalgebra::Vector2::zeros(),
        }),
        None => checked.validate(),
    }
    .map_err(model)?;
    let section = &twin.section;
    let params = TwinParams::from_section(section).map_err(model)?;
    let time_source = section.time_source.resolve().map_err(model)?;
    let up_axis = section.up_axis.resolve().map_err(model)?;
    let bodies: BTreeMap<String, String> = twin
        .sources
        .iter()
        .zip(&checked.drones)
        .filter_map(|(s, d)| s.clone().map(|s| (s, d.name.clone())))
        .collect();
    let onboard = onboard_channels(&origin, &checked, section)?;
    let reader = ReaderOptions {
        time_source,
        up_axis,
        bodies: (!bodies.is_empty()).then_some(bodies),
        onboard,
        reference_topic: reference_channel.as_ref().map(|r| r.topic.clone()),
        ..ReaderOptions::default()
    };
    Ok(TwinConfig {
        toml: shown_toml(&config),
        origin,
        scenario,
        params,
        reader,
        reference_channel,
        auto_start,
    })
}

/// The config as the viewer shows it: the file with every default, without the simulator's
/// sections (they mean nothing to the twin).
fn shown_toml(config: &ConfigFile) -> String {
    let Ok(mut table) = toml::Table::try_from(&config.model) else {
        return String::new();
    };
    if config.twin.insert_into(&mut table).is_err() {
        return String::new();
    }
    for key in ["sim", "mocap", "faults"] {
        table.remove(key);
    }
    toml::to_string(&table).unwrap_or_default()
}

/// Takes `reference.start = "auto"` out of `config` (the model resolves the other starts).
fn take_auto_start(origin: &str, config: &mut ScenarioConfig) -> Result<bool, TwinError> {
    let Some(r) = config.reference.as_mut() else {
        return Ok(false);
    };
    let Some(start) = &r.start else {
        return Ok(false);
    };
    let start = start
        .resolve("reference.start")
        .map_err(|error| TwinError::Model {
            origin: origin.to_owned(),
            error,
        })?;
    if start == ReferenceStart::Auto {
        r.start = None;
        return Ok(true);
    }
    Ok(false)
}

/// `reference.kind = "channel"`, validated: its topic and fit window; a recorded channel has
/// its own clock and takes no start.
fn reference_channel(
    origin: &str,
    r: &RecordedReferenceConfig,
) -> Result<ReferenceChannel, TwinError> {
    let invalid = |reason: String| TwinError::Config {
        origin: origin.to_owned(),
        reason,
    };
    if r.start.is_some() {
        return Err(invalid(
            "reference.start: not for kind = \"channel\" (its samples carry their own times)"
                .into(),
        ));
    }
    let topic = r
        .topic
        .clone()
        .unwrap_or_else(|| quadtwin_ingest::DEFAULT_REFERENCE_TOPIC.to_owned());
    if topic.is_empty() {
        return Err(invalid(
            "reference.topic = \"\": must name the recorded topic".into(),
        ));
    }
    let window_s = r.window_s.unwrap_or(DEFAULT_REFERENCE_WINDOW_S);
    if !(window_s.is_finite() && window_s > 0.0) {
        return Err(invalid(format!(
            "reference.window_s = {window_s}: must be > 0"
        )));
    }
    if window_s > MAX_REFERENCE_WINDOW_S {
        return Err(invalid(format!(
            "reference.window_s = {window_s}: must be in (0, {MAX_REFERENCE_WINDOW_S}]"
        )));
    }
    Ok(ReferenceChannel { topic, window_s })
}

/// `[twin.onboard]`: topic → the drone and kind of onboard signal it carries.
fn onboard_channels(
    origin: &str,
    config: &ScenarioConfig,
    section: &TwinSection,
) -> Result<BTreeMap<String, OnboardChannel>, TwinError> {
    let names: Vec<&str> = config.drones.iter().map(|d| d.name.as_str()).collect();
    section
        .onboard
        .iter()
        .map(|(topic, entry)| {
            let key = format!("twin.onboard.{topic:?}");
            if !names.contains(&entry.drone.as_str()) {
                return Err(TwinError::Config {
                    origin: origin.to_owned(),
                    reason: format!(
                        "{key}.drone = {:?}: not a drone of this config ({})",
                        entry.drone,
                        names.join(", ")
                    ),
                });
            }
            let kind = entry
                .kind
                .resolve(&format!("{key}.kind"))
                .map_err(|error| TwinError::Model {
                    origin: origin.to_owned(),
                    error,
                })?;
            Ok((
                topic.clone(),
                OnboardChannel {
                    drone: entry.drone.clone(),
                    kind,
                },
            ))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_unbounded_model_rate_or_mass_is_refused_naming_the_key() {
        for (section, key, named) in [
            (
                "[twin]\n",
                "model_rate_hz = 1e9",
                "twin.model_rate_hz = 1000000000: must be in [1, 20000]",
            ),
            ("[vehicle]\n", "mass_kg = 1e308", "vehicle.mass_kg = "),
        ] {
            let name = key.split(' ').next().unwrap_or_default();
            // The key replaces the file's own line, if it has one.
            let text: String = DEFAULT_CONFIG
                .lines()
                .filter(|l| !l.starts_with(&format!("{name} ")))
                .map(|l| format!("{l}\n"))
                .collect::<String>()
                .replace(section, &format!("{section}{key}\n"));
            let config = ConfigFile::from_toml(&text);
            let error = match config {
                Ok(c) => from_config("test".to_owned(), c).map(|_| ()).unwrap_err(),
                Err(error) => TwinError::Model {
                    origin: "test".to_owned(),
                    error,
                },
            };
            let text = error.to_string();
            assert!(text.contains(named), "{key}: {text}");
        }
    }
}
