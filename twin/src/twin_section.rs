//! The twin's own keys of a config file: the `[twin]` section, a drone's `source` (its name in
//! recordings) and a recorded reference (`reference.kind = "channel"`). They are about reading
//! recordings, which the model knows nothing of: [`TwinKeys::take`] takes them out of the file's
//! table before the model reads the rest.
//!
//! The enums' `Unknown` variant holds a value outside the list, so that the twin refuses it
//! naming the key and the value (`twin.up_axis = "x": expected "z" or "y"`).

use std::collections::BTreeMap;

use quadtwin_ingest::{OnboardKind, TimeSource, UpAxis};
use quadtwin_model::ModelError;
use serde::{Deserialize, Serialize};

/// `twin.time_source`: which time orders the poses.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TimeSourceKey {
    /// `header-stamp`: the capture time in the message.
    #[default]
    HeaderStamp,
    /// `log-time`: when the recorder received it.
    LogTime,
    /// Any other value (refused by [`TimeSourceKey::resolve`]).
    #[serde(untagged)]
    Unknown(String),
}

impl TimeSourceKey {
    /// The reader's time source; an unknown value is an error naming `twin.time_source`.
    pub fn resolve(&self) -> Result<TimeSource, ModelError> {
        match self {
            Self::HeaderStamp => Ok(TimeSource::HeaderStamp),
            Self::LogTime => Ok(TimeSource::LogTime),
            Self::Unknown(other) => Err(ModelError::Invalid {
                key: format!("twin.time_source = {other:?}"),
                reason: "expected \"header-stamp\" or \"log-time\"".into(),
            }),
        }
    }
}

/// `twin.up_axis`: the recording's up axis.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum UpAxisKey {
    /// `z`: Z up (quadtwin, ROS).
    #[default]
    Z,
    /// `y`: Y up (Motive's default).
    Y,
    /// Any other value (refused by [`UpAxisKey::resolve`]).
    #[serde(untagged)]
    Unknown(String),
}

impl UpAxisKey {
    /// The reader's up axis; an unknown value is an error naming `twin.up_axis`.
    pub fn resolve(&self) -> Result<UpAxis, ModelError> {
        match self {
            Self::Z => Ok(UpAxis::Z),
            Self::Y => Ok(UpAxis::Y),
            Self::Unknown(other) => Err(ModelError::Invalid {
                key: format!("twin.up_axis = {other:?}"),
                reason: "expected \"z\" or \"y\"".into(),
            }),
        }
    }
}

/// `twin.onboard.<topic>.kind`: which onboard signal a topic carries.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum OnboardKindKey {
    /// `estimate`: the firmware's attitude estimate.
    Estimate,
    /// `setpoint`: the attitude it commands.
    Setpoint,
    /// Any other value (refused by [`OnboardKindKey::resolve`]).
    #[serde(untagged)]
    Unknown(String),
}

impl OnboardKindKey {
    /// The onboard kind; an unknown value is an error naming `key` (`twin.onboard."/t".kind`).
    pub fn resolve(&self, key: &str) -> Result<OnboardKind, ModelError> {
        match self {
            Self::Estimate => Ok(OnboardKind::Estimate),
            Self::Setpoint => Ok(OnboardKind::Setpoint),
            Self::Unknown(other) => Err(ModelError::Invalid {
                key: format!("{key} = {other:?}"),
                reason: "expected \"estimate\" or \"setpoint\"".into(),
            }),
        }
    }
}

/// The `[twin]` section: how the twin reads the recording and its detector thresholds.
/// Validated by the twin ([`crate::twin_config`]); the simulator ignores it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TwinSection {
    /// `header-stamp` (capture time, default) or `log-time`.
    pub time_source: TimeSourceKey,
    /// `z` (default) or `y` for Motive's Y-up stream.
    pub up_axis: UpAxisKey,
    /// Delay from mocap capture to the drones acting on it, s.
    pub latency_s: f64,
    /// Substep rate of the twin's attitude model, Hz.
    pub model_rate_hz: f64,
    /// Pitch/roll deviation threshold, degrees.
    pub threshold_deg: f64,
    /// A deviation ends when |residual| falls under this fraction of the threshold (hysteresis).
    pub release_fraction: f64,
    /// How long |residual| must stay over the threshold to raise a deviation, s.
    pub persistence_s: f64,
    /// After the start and after an input gap, residuals are not judged for at least this long
    /// (the judging rule decides when they are judged again: the twin's convergence), s.
    pub warmup_s: f64,
    /// The judging rule's two twins agree when they differ by less than this fraction of the
    /// threshold… (Left out of the written TOML at its default, like the two keys below, so
    /// that the scenario a recording carries reads as before these keys existed.)
    #[serde(skip_serializing_if = "is_default_agree_fraction")]
    pub judge_agree_fraction: f64,
    /// …for this long, s.
    #[serde(skip_serializing_if = "is_default_agree_s")]
    pub judge_agree_s: f64,
    /// An input (a drone's pose) missing this long makes the drones it reaches not judged, s;
    /// absent: the velocity estimator's plus the attitude loop's time constant.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub stale_input_s: Option<f64>,
    /// An implied speed above this between accepted samples is a mocap glitch, m/s.
    pub glitch_speed_m_s: f64,
    /// ...and only if the jump is larger than this, m.
    pub glitch_min_jump_m: f64,
    /// A gap of at least this many missing frames is a dropout event.
    pub dropout_min_frames: u32,
    /// A gap of at least this long is a tracking loss, s.
    pub tracking_loss_s: f64,
    /// Lateral external force that raises a disturbance event, N.
    pub disturbance_threshold_n: f64,
    /// How long the force must stay over the threshold, s.
    pub disturbance_persistence_s: f64,
    /// Window over which measured and modelled velocity changes are compared, s.
    pub disturbance_window_s: f64,
    /// Onboard attitude channels by topic, besides the `/<drone>/onboard/attitude` and
    /// `/<drone>/onboard/attitude_setpoint` convention: `"/cf1/est" = { drone = "uav1", kind =
    /// "estimate" }` (`kind` = `estimate` or `setpoint`).
    #[serde(skip_serializing_if = "BTreeMap::is_empty")]
    pub onboard: BTreeMap<String, OnboardTopicConfig>,
}

/// One entry of `[twin.onboard]`: which drone's onboard signal a topic carries.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OnboardTopicConfig {
    /// The drone, as named in `[[drones]]`.
    pub drone: String,
    /// `estimate` (the firmware's attitude estimate) or `setpoint` (the attitude it commands).
    pub kind: OnboardKindKey,
}

/// Default `twin.judge_agree_fraction`.
const DEFAULT_JUDGE_AGREE_FRACTION: f64 = 0.2;
/// Default `twin.judge_agree_s`, s.
const DEFAULT_JUDGE_AGREE_S: f64 = 0.1;

#[allow(clippy::trivially_copy_pass_by_ref)] // serde's skip_serializing_if passes a reference
fn is_default_agree_fraction(v: &f64) -> bool {
    v.to_bits() == DEFAULT_JUDGE_AGREE_FRACTION.to_bits()
}

#[allow(clippy::trivially_copy_pass_by_ref)]
fn is_default_agree_s(v: &f64) -> bool {
    v.to_bits() == DEFAULT_JUDGE_AGREE_S.to_bits()
}

impl Default for TwinSection {
    fn default() -> Self {
        Self {
            time_source: TimeSourceKey::HeaderStamp,
            up_axis: UpAxisKey::Z,
            latency_s: 0.005,
            model_rate_hz: 1000.0,
            threshold_deg: 1.5,
            release_fraction: 0.6,
            persistence_s: 0.2,
            warmup_s: 0.0,
            judge_agree_fraction: DEFAULT_JUDGE_AGREE_FRACTION,
            judge_agree_s: DEFAULT_JUDGE_AGREE_S,
            stale_input_s: None,
            glitch_speed_m_s: 10.0,
            glitch_min_jump_m: 0.05,
            dropout_min_frames: 1,
            tracking_loss_s: 0.1,
            disturbance_threshold_n: 0.12,
            disturbance_persistence_s: 0.3,
            disturbance_window_s: 0.25,
            onboard: BTreeMap::new(),
        }
    }
}

/// `reference` with `kind = "channel"`: r(t) read from the recording (validated into
/// [`crate::twin_config::ReferenceChannel`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RecordedReferenceConfig {
    /// `"channel"`.
    pub kind: String,
    /// The recorded reference topic (default `/formation/reference`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub topic: Option<String>,
    /// The window of the causal fit of r, ṙ, r̈ to the samples, s (default 0.05).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub window_s: Option<f64>,
    /// Refused: the samples carry their own times.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub start: Option<toml::Value>,
}

/// The twin's keys of one config file.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TwinKeys {
    /// `[twin]`.
    pub section: TwinSection,
    /// `drones[k].source`, by drone: its topic, body or frame name in recordings (default:
    /// discovered, e.g. `/<name>/pose`).
    pub sources: Vec<Option<String>>,
    /// `reference`, when its `kind` is `"channel"`.
    pub recorded_reference: Option<RecordedReferenceConfig>,
}

/// The `[twin]` table alone, so that TOML errors name `twin.<key>`.
#[derive(Deserialize)]
struct TwinTable {
    #[serde(default)]
    twin: TwinSection,
}

/// The recorded `reference` table alone, so that TOML errors name `reference.<key>`.
#[derive(Deserialize)]
struct ReferenceTable {
    reference: RecordedReferenceConfig,
}

impl TwinKeys {
    /// Takes the twin's keys out of a config file's `table` (after `extends`), leaving what
    /// the model reads.
    pub fn take(table: &mut toml::Table) -> Result<Self, ModelError> {
        let mut twin = toml::Table::new();
        if let Some(section) = table.remove("twin") {
            twin.insert("twin".into(), section);
        }
        let section = parse::<TwinTable>(twin)?.twin;
        Ok(Self {
            section,
            sources: take_sources(table)?,
            recorded_reference: take_recorded_reference(table)?,
        })
    }

    /// Puts the keys back into `table` (a config as the model wrote it): the file as read.
    pub fn insert_into(&self, table: &mut toml::Table) -> Result<(), toml::ser::Error> {
        table.insert("twin".into(), toml::Value::try_from(&self.section)?);
        if let Some(reference) = &self.recorded_reference {
            table.insert("reference".into(), toml::Value::try_from(reference)?);
        }
        if let Some(toml::Value::Array(drones)) = table.get_mut("drones") {
            for (drone, source) in drones.iter_mut().zip(&self.sources) {
                if let (toml::Value::Table(d), Some(source)) = (drone, source) {
                    d.insert("source".into(), toml::Value::String(source.clone()));
                }
            }
        }
        Ok(())
    }
}

fn parse<T: serde::de::DeserializeOwned>(table: toml::Table) -> Result<T, ModelError> {
    table
        .try_into()
        .map_err(|e: toml::de::Error| ModelError::Parse(e.to_string()))
}

/// `drones[k].source`, taken out of each drone's table.
fn take_sources(table: &mut toml::Table) -> Result<Vec<Option<String>>, ModelError> {
    let Some(toml::Value::Array(drones)) = table.get_mut("drones") else {
        return Ok(Vec::new());
    };
    let mut sources = Vec::with_capacity(drones.len());
    for (k, drone) in drones.iter_mut().enumerate() {
        let source = match drone.as_table_mut().and_then(|d| d.remove("source")) {
            None => None,
            Some(toml::Value::String(s)) => Some(s),
            Some(other) => {
                return Err(ModelError::Invalid {
                    key: format!("drones[{k}].source"),
                    reason: format!("expected a topic, body or frame name, found {other}"),
                });
            }
        };
        sources.push(source);
    }
    Ok(sources)
}

/// `reference` when its kind is `"channel"`; a channel's keys under another kind are errors.
fn take_recorded_reference(
    table: &mut toml::Table,
) -> Result<Option<RecordedReferenceConfig>, ModelError> {
    let Some(toml::Value::Table(reference)) = table.get("reference") else {
        return Ok(None);
    };
    let kind = reference.get("kind").and_then(toml::Value::as_str);
    if kind != Some("channel") {
        for key in ["topic", "window_s"] {
            if reference.contains_key(key) {
                return Err(ModelError::Invalid {
                    key: format!("reference.{key}"),
                    reason: format!(
                        "only for reference.kind = \"channel\" (kind is {:?})",
                        kind.unwrap_or_default()
                    ),
                });
            }
        }
        return Ok(None);
    }
    let mut only = toml::Table::new();
    if let Some(reference) = table.remove("reference") {
        only.insert("reference".into(), reference);
    }
    Ok(Some(parse::<ReferenceTable>(only)?.reference))
}

#[cfg(test)]
mod tests {
    use super::*;

    const CONFIG: &str = r#"
name = "t"
[[drones]]
name = "uav1"
offset_m = [0.0, 0.0]
source = "/cf1/pose"
[[drones]]
name = "uav2"
offset_m = [1.0, 0.0]
[reference]
kind = "channel"
window_s = 0.1
[twin]
up_axis = "y"
time_source = "log-time"
[twin.onboard]
"/cf1/est" = { drone = "uav1", kind = "estimate" }
"#;

    #[test]
    fn the_twin_keys_are_taken_out_and_put_back_as_they_were() {
        let original: toml::Table = CONFIG.parse().unwrap();
        let mut table = original.clone();
        let keys = TwinKeys::take(&mut table).unwrap();
        assert_eq!(keys.sources, vec![Some("/cf1/pose".to_owned()), None]);
        assert_eq!(keys.section.up_axis, UpAxisKey::Y);
        assert_eq!(keys.section.time_source, TimeSourceKey::LogTime);
        assert_eq!(
            keys.section.onboard["/cf1/est"].kind,
            OnboardKindKey::Estimate
        );
        let reference = keys.recorded_reference.clone().unwrap();
        assert_eq!((reference.topic, reference.window_s), (None, Some(0.1)));
        // What is left is the model's: no twin key in it.
        assert!(!table.contains_key("twin") && !table.contains_key("reference"));
        assert!(table["drones"][0].get("source").is_none());
        keys.insert_into(&mut table).unwrap();
        let twin = |t: &toml::Table| t["twin"].as_table().unwrap().clone();
        assert_eq!(table["reference"], original["reference"]);
        assert_eq!(table["drones"], original["drones"]);
        for (key, value) in twin(&original) {
            assert_eq!(twin(&table)[&key], value, "{key}");
        }
    }

    #[test]
    fn a_value_outside_a_list_is_refused_naming_key_and_value() {
        let mut table: toml::Table =
            "[twin]\nup_axis = \"x\"\ntime_source = \"gps\"\n[twin.onboard]\n\"/a\" = { drone = \"uav1\", kind = \"desired\" }\n"
                .parse()
                .unwrap();
        let keys = TwinKeys::take(&mut table).unwrap();
        let s = &keys.section;
        let text = |e: ModelError| e.to_string();
        assert_eq!(
            s.up_axis.resolve().map_err(text).unwrap_err(),
            "twin.up_axis = \"x\": expected \"z\" or \"y\""
        );
        assert_eq!(
            s.time_source.resolve().map_err(text).unwrap_err(),
            "twin.time_source = \"gps\": expected \"header-stamp\" or \"log-time\""
        );
        assert_eq!(
            s.onboard["/a"].kind.resolve("k").map_err(text).unwrap_err(),
            "k = \"desired\": expected \"estimate\" or \"setpoint\""
        );
    }

    #[test]
    fn channel_keys_under_another_kind_and_unknown_keys_are_errors() {
        let mut table: toml::Table = "[reference]\nkind = \"fixed\"\ntopic = \"/r\"\n"
            .parse()
            .unwrap();
        let error = TwinKeys::take(&mut table).unwrap_err().to_string();
        assert!(
            error.contains(
                "reference.topic: only for reference.kind = \"channel\" (kind is \"fixed\")"
            ),
            "{error}"
        );
        let mut table: toml::Table = "[reference]\nkind = \"channel\"\nradius_m = 1.0\n"
            .parse()
            .unwrap();
        let error = TwinKeys::take(&mut table).unwrap_err().to_string();
        assert!(error.contains("radius_m"), "{error}");
        let mut table: toml::Table = "[twin]\nthreshold_deg = \"big\"\n".parse().unwrap();
        let error = TwinKeys::take(&mut table).unwrap_err().to_string();
        assert!(error.contains("twin.threshold_deg"), "{error}");
        let mut table: toml::Table = "[[drones]]\nname = \"a\"\nsource = 3\n".parse().unwrap();
        let error = TwinKeys::take(&mut table).unwrap_err().to_string();
        assert!(error.contains("drones[0].source"), "{error}");
    }
}
