//! The tagged sections as the file writes them: `[controller]` and `[[faults]]` flat, the
//! variant named by `variant`/`kind`, every other key optional. The typed config
//! ([`ControllerConfig`], [`FaultConfig`]) is read through this form and written back as it,
//! so that the file format (and the scenario TOML a recording carries) stays as it was; the
//! conversion refuses a key the variant does not have and requires the ones it does, naming
//! the key.

use serde::{Deserialize, Serialize};

use super::config::{ControllerConfig, ControllerLaw, FaultConfig, FeedForwardConfig};
use super::validate::{forbidden, required};
use crate::control::AxisController;
use crate::error::ModelError;
use crate::faults::FaultKind;

/// `[controller]` as written.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct ControllerWire {
    preset: Option<String>,
    variant: Option<String>,
    m: Option<f64>,
    k1: Option<f64>,
    k2: Option<f64>,
    eta1: Option<f64>,
    eta2: Option<f64>,
    inner_gain: Option<f64>,
    rate_gain: Option<f64>,
    #[serde(default)]
    feed_forward: FeedForwardConfig,
}

impl ControllerWire {
    /// The typed section: a preset alone, or a variant with exactly its gains.
    pub(crate) fn typed(self) -> Result<ControllerConfig, ModelError> {
        let law = match &self.preset {
            Some(preset) => {
                let ctx = "with controller.preset (a preset fixes the variant and gains)";
                forbidden("controller.variant", &self.variant, ctx)?;
                for (key, v) in self.gains() {
                    forbidden(key, &v, ctx)?;
                }
                ControllerLaw::Preset(preset.clone())
            }
            None => ControllerLaw::Variant(self.variant()?),
        };
        Ok(ControllerConfig {
            law,
            feed_forward: self.feed_forward,
        })
    }

    /// `variant = …` with its gains: the gains it uses are required, the others refused.
    fn variant(&self) -> Result<AxisController, ModelError> {
        let Some(variant) = &self.variant else {
            return Err(ModelError::Invalid {
                key: "controller".into(),
                reason: "give either preset = \"table1-N\" or variant = \"cnf\" | \"bounded-pd\" | \"nested\" | \"added\"".into(),
            });
        };
        let ctx = format!("for controller.variant = {variant:?}");
        let get = |key: &str, v: Option<f64>| required(&format!("controller.{key}"), v, &ctx);
        let (m, k1, k2) = (get("m", self.m)?, get("k1", self.k1)?, get("k2", self.k2)?);
        let controller = match variant.as_str() {
            "bounded-pd" => AxisController::BoundedPd { m, k1, k2 },
            "cnf" => AxisController::Cnf {
                m,
                k1,
                k2,
                eta1: get("eta1", self.eta1)?,
                eta2: get("eta2", self.eta2)?,
            },
            "nested" => AxisController::Nested {
                m,
                k1,
                k2,
                inner_gain: get("inner_gain", self.inner_gain)?,
                rate_gain: get("rate_gain", self.rate_gain)?,
            },
            "added" => AxisController::Added {
                m,
                k1,
                k2,
                rate_gain: get("rate_gain", self.rate_gain)?,
            },
            other => {
                return Err(ModelError::Invalid {
                    key: "controller.variant".into(),
                    reason: format!("unknown variant {other:?} (bounded-pd, cnf, nested, added)"),
                });
            }
        };
        let used = Self::from(ControllerConfig {
            law: ControllerLaw::Variant(controller),
            feed_forward: FeedForwardConfig::default(),
        });
        for ((key, given), (_, is_used)) in self.gains().into_iter().zip(used.gains()) {
            if is_used.is_none() {
                forbidden(key, &given, &ctx)?;
            }
        }
        Ok(controller)
    }

    fn gains(&self) -> [(&'static str, Option<f64>); 7] {
        [
            ("controller.m", self.m),
            ("controller.k1", self.k1),
            ("controller.k2", self.k2),
            ("controller.eta1", self.eta1),
            ("controller.eta2", self.eta2),
            ("controller.inner_gain", self.inner_gain),
            ("controller.rate_gain", self.rate_gain),
        ]
    }
}

impl TryFrom<ControllerWire> for ControllerConfig {
    type Error = ModelError;

    fn try_from(wire: ControllerWire) -> Result<Self, ModelError> {
        wire.typed()
    }
}

impl From<ControllerConfig> for ControllerWire {
    fn from(config: ControllerConfig) -> Self {
        let controller = match config.law {
            ControllerLaw::Preset(preset) => {
                return Self {
                    preset: Some(preset),
                    feed_forward: config.feed_forward,
                    ..Self::default()
                };
            }
            ControllerLaw::Variant(controller) => controller,
        };
        let gains = controller.gains();
        let gain = |key: &str| gains.iter().find_map(|&(k, v)| (k == key).then_some(v));
        Self {
            preset: None,
            variant: Some(controller.variant().to_owned()),
            m: gain("m"),
            k1: gain("k1"),
            k2: gain("k2"),
            eta1: gain("eta1"),
            eta2: gain("eta2"),
            inner_gain: gain("inner_gain"),
            rate_gain: gain("rate_gain"),
            feed_forward: config.feed_forward,
        }
    }
}

/// `[[faults]]` as written.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct FaultWire {
    drone: String,
    kind: String,
    start_s: f64,
    end_s: f64,
    motor: Option<u8>,
    loss_fraction: Option<f64>,
    factor: Option<f64>,
    peak_force_n: Option<[f64; 3]>,
    neighbour: Option<String>,
    delay_s: Option<f64>,
    added_mass_kg: Option<f64>,
    inertia_factor: Option<f64>,
    max_rotor_thrust_n: Option<f64>,
}

impl FaultWire {
    /// The typed fault; `key` names it in errors (`faults[2]`).
    pub(crate) fn typed(self, key: &str) -> Result<FaultConfig, ModelError> {
        let ctx = format!("for kind = {:?}", self.kind);
        let field = |name: &str| format!("{key}.{name}");
        let neighbour = || {
            self.neighbour.clone().ok_or_else(|| ModelError::Invalid {
                key: field("neighbour"),
                reason: format!("required {ctx}"),
            })
        };
        let kind = match self.kind.as_str() {
            "motor-thrust-loss" => FaultKind::MotorThrustLoss {
                motor: required(&field("motor"), self.motor, &ctx)?,
                loss_fraction: required(&field("loss_fraction"), self.loss_fraction, &ctx)?,
            },
            "attitude-gain-degradation" => FaultKind::AttitudeGainDegradation {
                factor: required(&field("factor"), self.factor, &ctx)?,
            },
            "wind-gust" => FaultKind::WindGust {
                peak_force_n: required(&field("peak_force_n"), self.peak_force_n, &ctx)?.into(),
            },
            "neighbour-link-delay" => FaultKind::NeighbourLinkDelay {
                neighbour: neighbour()?,
                delay_s: required(&field("delay_s"), self.delay_s, &ctx)?,
            },
            "neighbour-link-loss" => FaultKind::NeighbourLinkLoss {
                neighbour: neighbour()?,
            },
            "payload" => self.payload(&field, &ctx)?,
            "rotor-limit" => FaultKind::RotorLimit {
                max_rotor_thrust_n: required(
                    &field("max_rotor_thrust_n"),
                    self.max_rotor_thrust_n,
                    &ctx,
                )?,
            },
            other => {
                return Err(ModelError::Invalid {
                    key: field("kind"),
                    reason: format!(
                        "unknown fault {other:?} (motor-thrust-loss, attitude-gain-degradation, \
                         wind-gust, neighbour-link-delay, neighbour-link-loss, payload, rotor-limit)"
                    ),
                });
            }
        };
        let typed = FaultConfig {
            drone: self.drone.clone(),
            start_s: self.start_s,
            end_s: self.end_s,
            kind,
        };
        let used = Self::from(typed.clone());
        for ((name, given), (_, is_used)) in self.present().into_iter().zip(used.present()) {
            if given && !is_used {
                return Err(ModelError::Invalid {
                    key: field(name),
                    reason: format!("not used {ctx}"),
                });
            }
        }
        Ok(typed)
    }

    /// `payload`: the mass added (default 0) and the inertia's factor (default 1), at least one
    /// of them given.
    fn payload(
        &self,
        field: &dyn Fn(&str) -> String,
        ctx: &str,
    ) -> Result<FaultKind<String>, ModelError> {
        if self.added_mass_kg.is_none() && self.inertia_factor.is_none() {
            return Err(ModelError::Invalid {
                key: field("added_mass_kg"),
                reason: format!("give added_mass_kg and/or inertia_factor {ctx}"),
            });
        }
        Ok(FaultKind::Payload {
            added_mass_kg: self.added_mass_kg.unwrap_or(0.0),
            inertia_factor: self.inertia_factor.unwrap_or(1.0),
        })
    }

    /// Which of the kinds' keys are set.
    fn present(&self) -> [(&'static str, bool); 9] {
        [
            ("motor", self.motor.is_some()),
            ("loss_fraction", self.loss_fraction.is_some()),
            ("factor", self.factor.is_some()),
            ("peak_force_n", self.peak_force_n.is_some()),
            ("neighbour", self.neighbour.is_some()),
            ("delay_s", self.delay_s.is_some()),
            ("added_mass_kg", self.added_mass_kg.is_some()),
            ("inertia_factor", self.inertia_factor.is_some()),
            ("max_rotor_thrust_n", self.max_rotor_thrust_n.is_some()),
        ]
    }
}

/// Read as [`FaultWire`]; errors name the key without the fault's index, which serde does not
/// give ([`ScenarioConfig::from_table`] converts the faults with it first).
///
/// [`ScenarioConfig::from_table`]: super::ScenarioConfig::from_table
impl<'de> Deserialize<'de> for FaultConfig {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        FaultWire::deserialize(deserializer)?
            .typed("faults")
            .map_err(serde::de::Error::custom)
    }
}

/// Written as [`FaultWire`].
impl Serialize for FaultConfig {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        FaultWire::from(self.clone()).serialize(serializer)
    }
}

impl From<FaultConfig> for FaultWire {
    fn from(config: FaultConfig) -> Self {
        let mut wire = Self {
            drone: config.drone,
            kind: config.kind.label().to_owned(),
            start_s: config.start_s,
            end_s: config.end_s,
            ..Self::default()
        };
        match config.kind {
            FaultKind::MotorThrustLoss {
                motor,
                loss_fraction,
            } => (wire.motor, wire.loss_fraction) = (Some(motor), Some(loss_fraction)),
            FaultKind::AttitudeGainDegradation { factor } => wire.factor = Some(factor),
            FaultKind::WindGust { peak_force_n } => wire.peak_force_n = Some(peak_force_n.into()),
            FaultKind::NeighbourLinkDelay { neighbour, delay_s } => {
                (wire.neighbour, wire.delay_s) = (Some(neighbour), Some(delay_s));
            }
            FaultKind::NeighbourLinkLoss { neighbour } => wire.neighbour = Some(neighbour),
            FaultKind::Payload {
                added_mass_kg,
                inertia_factor,
            } => {
                (wire.added_mass_kg, wire.inertia_factor) =
                    (Some(added_mass_kg), Some(inertia_factor))
            }
            FaultKind::RotorLimit { max_rotor_thrust_n } => {
                wire.max_rotor_thrust_n = Some(max_rotor_thrust_n);
            }
        }
        wire
    }
}

/// Converts the tagged sections of `table` as resolution names them (`faults[2].motor`), so
/// that a key a variant does not have is refused with its fault's index; what does not parse
/// is left to the deserializer, which reports it as before.
pub(crate) fn check_tagged_sections(table: &toml::Table) -> Result<(), ModelError> {
    if let Some(Ok(wire)) = table
        .get("controller")
        .map(|c| c.clone().try_into::<ControllerWire>())
    {
        wire.typed()?;
    }
    if let Some(toml::Value::Array(faults)) = table.get("faults") {
        for (k, fault) in faults.iter().enumerate() {
            if let Ok(wire) = fault.clone().try_into::<FaultWire>() {
                wire.typed(&format!("faults[{k}]"))?;
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::ScenarioConfig;

    fn refused(text: &str) -> String {
        ScenarioConfig::from_table(text.parse().unwrap())
            .unwrap_err()
            .to_string()
    }

    /// A wind gust on uav1, then a fault on uav2 with `rest` (its kind and keys).
    fn faults(rest: &str) -> String {
        let window = "start_s = 1.0\nend_s = 2.0\n";
        format!(
            "[[faults]]\ndrone = \"uav1\"\nkind = \"wind-gust\"\n{window}peak_force_n = [1.0, 0.0, \
             0.0]\n[[faults]]\ndrone = \"uav2\"\n{window}{rest}"
        )
    }

    #[test]
    fn a_key_its_variant_does_not_have_or_lacks_is_refused_naming_it_with_the_faults_index() {
        assert_eq!(
            refused(&faults(
                "kind = \"wind-gust\"\npeak_force_n = [1.0, 0.0, 0.0]\nfactor = 0.5\n"
            )),
            "faults[1].factor: not used for kind = \"wind-gust\""
        );
        assert_eq!(
            refused(&faults("kind = \"motor-thrust-loss\"\nmotor = 2\n")),
            "faults[1].loss_fraction: required for kind = \"motor-thrust-loss\""
        );
        assert_eq!(
            refused(&faults("kind = \"ice\"\n")),
            "faults[1].kind: unknown fault \"ice\" (motor-thrust-loss, attitude-gain-degradation, \
             wind-gust, neighbour-link-delay, neighbour-link-loss, payload, rotor-limit)"
        );
        assert_eq!(
            refused("[controller]\npreset = \"table1-3\"\nk1 = 1.0\n"),
            "controller.k1: not used with controller.preset (a preset fixes the variant and gains)"
        );
        assert_eq!(
            refused(
                "[controller]\nvariant = \"bounded-pd\"\nm = 3.0\nk1 = 1.0\nk2 = 1.0\neta1 = 2.0\n"
            ),
            "controller.eta1: not used for controller.variant = \"bounded-pd\""
        );
    }

    #[test]
    fn every_variant_is_written_back_as_it_was_read() {
        for rest in [
            "kind = \"motor-thrust-loss\"\nmotor = 2\nloss_fraction = 0.5\n",
            "kind = \"attitude-gain-degradation\"\nfactor = 0.2\n",
            "kind = \"neighbour-link-delay\"\nneighbour = \"uav1\"\ndelay_s = 0.3\n",
            "kind = \"neighbour-link-loss\"\nneighbour = \"uav1\"\n",
        ] {
            let text = faults(rest);
            let table: toml::Table = text.parse().unwrap();
            let typed: Vec<FaultConfig> = table["faults"].clone().try_into().unwrap();
            assert!(matches!(typed[0].kind, FaultKind::WindGust { .. }));
            let written: toml::Table = toml::to_string(&toml::Table::from_iter([(
                "faults".to_owned(),
                toml::Value::try_from(&typed).unwrap(),
            )]))
            .unwrap()
            .parse()
            .unwrap();
            assert_eq!(written, table, "{rest}");
        }
        for text in [
            "preset = \"table1-2\"\n",
            "variant = \"cnf\"\nm = 3.0\nk1 = 1.5\nk2 = 0.1\neta1 = 1.0\neta2 = 10.0\n",
            "variant = \"nested\"\nm = 3.0\nk1 = 1.5\nk2 = 0.1\ninner_gain = 0.5\nrate_gain = 2.0\n",
            "variant = \"added\"\nm = 3.0\nk1 = 1.5\nk2 = 0.1\nrate_gain = 4.5\n",
        ] {
            let typed: ControllerConfig = toml::from_str(text).unwrap();
            let written = toml::to_string(&typed).unwrap();
            let default_ff = toml::to_string(&ControllerConfig {
                law: ControllerLaw::Preset(String::new()),
                feed_forward: FeedForwardConfig::default(),
            })
            .unwrap();
            let ff = &default_ff[default_ff.find("\n[").unwrap()..];
            assert_eq!(written, format!("{text}{ff}"), "{text}");
        }
    }
}
