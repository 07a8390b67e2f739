//! Validation of a [`ScenarioConfig`] into a [`Scenario`]: names resolved to indices, every
//! value checked against its bounds.

use nalgebra::{Vector2, Vector3};

use super::wire::check_tagged_sections;
use super::{DroneSpec, Scenario, ScenarioConfig};
use crate::altitude::AltitudeController;
use crate::config_bounds as bounds;
use crate::dynamics::PlantEffects;
use crate::error::{Bounds, ModelError};
use crate::graph::FormationGraph;
use crate::per_drone::DroneOverrides;
use crate::reference::Reference;

/// The index of drone `name`, or an error naming `key` and the declared drones.
fn drone_index(names: &[String], key: &str, name: &str) -> Result<usize, ModelError> {
    names
        .iter()
        .position(|n| n == name)
        .ok_or_else(|| ModelError::UnknownDrone {
            key: key.to_owned(),
            name: name.to_owned(),
            declared: names.join(", "),
        })
}

impl ScenarioConfig {
    /// Parses a scenario file; unknown keys and wrong types are errors with their location.
    pub fn from_toml(text: &str) -> Result<Self, ModelError> {
        if let Ok(table) = text.parse::<toml::Table>() {
            check_tagged_sections(&table)?;
        }
        toml::from_str(text).map_err(|e| ModelError::Parse(e.to_string()))
    }

    /// Reads a scenario from an already parsed TOML table (e.g. after merging a base file).
    pub fn from_table(table: toml::Table) -> Result<Self, ModelError> {
        check_tagged_sections(&table)?;
        table
            .try_into()
            .map_err(|e: toml::de::Error| ModelError::Parse(e.to_string()))
    }

    /// Parses a scenario from a file that also holds other programs' sections (`foreign`, e.g.
    /// the twin's `[twin]`), leaving those out.
    pub fn from_toml_without(text: &str, foreign: &[&str]) -> Result<Self, ModelError> {
        let mut table: toml::Table = text
            .parse()
            .map_err(|e: toml::de::Error| ModelError::Parse(e.to_string()))?;
        for section in foreign {
            table.remove(*section);
        }
        Self::from_table(table)
    }

    /// Parses and validates in one go.
    pub fn parse_scenario(text: &str) -> Result<Scenario, ModelError> {
        Self::from_toml(text)?.validate()
    }

    /// Checks every value and resolves names to indices; the config's `reference` is required.
    pub fn validate(&self) -> Result<Scenario, ModelError> {
        self.resolve(None)
    }

    /// [`Self::validate`] with r(t) given by the caller (the twin's recorded reference): the
    /// config must then name no reference of its own.
    pub fn validate_with_reference(&self, reference: Reference) -> Result<Scenario, ModelError> {
        if self.reference.is_some() {
            return Err(ModelError::Invalid {
                key: "reference".into(),
                reason: "not used: the reference is given by the caller".into(),
            });
        }
        self.resolve(Some(reference))
    }

    fn resolve(&self, given_reference: Option<Reference>) -> Result<Scenario, ModelError> {
        let names = self.drone_names()?;
        let index = |key: &str, name: &str| drone_index(&names, key, name);
        let graph = self.graph(&names)?;
        let controller = self.controller.resolve()?;
        let feed_forward = self.controller.feed_forward.resolve()?;
        let (attitude, desired_derivatives) = self.attitude.resolve()?;
        let vehicle = self.vehicle.resolve()?;
        let plant = self.plant()?;
        let altitude = self.altitude_controller()?;
        let reference = match given_reference {
            Some(r) => r,
            None => self
                .reference
                .as_ref()
                .ok_or_else(|| ModelError::Invalid {
                    key: "reference".into(),
                    reason: "required: the formation's reference trajectory r(t)".into(),
                })?
                .resolve()?,
        };
        let drones = self.drone_specs(&reference, altitude.target_m)?;

        let sim = &self.sim;
        let duration_s = bounds::SIM_DURATION_S.check("sim.duration_s", sim.duration_s)?;
        let physics_rate_hz =
            bounds::PHYSICS_RATE_HZ.check("sim.physics_rate_hz", sim.physics_rate_hz)?;
        let mocap = self.mocap.resolve(&index, physics_rate_hz)?;

        let mut faults = Vec::new();
        for (k, f) in self.faults.iter().enumerate() {
            faults.push(f.resolve(&format!("faults[{k}]"), &index, &graph)?);
        }

        Ok(Scenario {
            name: self.name.clone(),
            drones,
            graph,
            controller,
            feed_forward,
            attitude,
            desired_derivatives,
            altitude,
            vehicle,
            plant,
            reference,
            velocity_cutoff_hz: bounds::CUTOFF_HZ.check(
                "estimator.velocity_cutoff_hz",
                self.estimator.velocity_cutoff_hz,
            )?,
            duration_s,
            physics_rate_hz,
            seed: sim.seed,
            mocap,
            faults,
        })
    }

    /// The formation graph of `formation.edges` and `formation.leaders` (G invertible).
    fn graph(&self, names: &[String]) -> Result<FormationGraph, ModelError> {
        let index = |key: &str, name: &str| drone_index(names, key, name);
        let mut edges = Vec::new();
        for (k, [a, b]) in self.formation.edges.iter().enumerate() {
            let key = format!("formation.edges[{k}]");
            edges.push((index(&key, a)?, index(&key, b)?));
        }
        let mut leaders = Vec::new();
        for (k, l) in self.formation.leaders.iter().enumerate() {
            leaders.push(index(&format!("formation.leaders[{k}]"), l)?);
        }
        let graph =
            FormationGraph::new(names.len(), &edges, &leaders).map_err(|e| rename(e, names))?;
        graph.check_invertible().map_err(|e| rename(e, names))?;
        Ok(graph)
    }

    /// The plant effects of `[vehicle]` (motor lag, drag, thrust scale).
    fn plant(&self) -> Result<PlantEffects, ModelError> {
        let v = &self.vehicle;
        Ok(PlantEffects {
            motor_time_constant_s: bounds::MOTOR_TIME_CONSTANT_S
                .check("vehicle.motor_time_constant_s", v.motor_time_constant_s)?,
            linear_drag_n_s_m: bounds::LINEAR_DRAG_N_S_M
                .check("vehicle.linear_drag_n_s_m", v.linear_drag_n_s_m)?,
            thrust_scale: v
                .thrust_scale
                .map(|s| bounds::THRUST_SCALE.check("vehicle.thrust_scale", s))
                .transpose()?
                .unwrap_or(1.0),
        })
    }

    /// The altitude loop of `[altitude]`, eqs. (9)–(10).
    fn altitude_controller(&self) -> Result<AltitudeController, ModelError> {
        let a = &self.altitude;
        Ok(AltitudeController {
            k1: bounds::LOOP_GAIN.check("altitude.k1", a.k1)?,
            k2: bounds::LOOP_GAIN.check("altitude.k2", a.k2)?,
            bound_m_s2: bounds::ALTITUDE_BOUND_M_S2.check("altitude.bound_m_s2", a.bound_m_s2)?,
            target_m: bounds::POSITION_M.check("altitude.target_m", a.target_m)?,
        })
    }

    /// The drones: offsets, and start positions (default: the slot r(0) + d_i0 at `target_m`).
    fn drone_specs(
        &self,
        reference: &Reference,
        target_m: f64,
    ) -> Result<Vec<DroneSpec>, ModelError> {
        let r0 = reference.sample(0.0).position_m;
        let mut drones = Vec::new();
        for (k, d) in self.drones.iter().enumerate() {
            let offset = vec2(&format!("drones[{k}].offset_m"), d.offset_m)?;
            let initial = match d.initial_position_m {
                Some(p) => vec3(
                    &format!("drones[{k}].initial_position_m"),
                    p,
                    bounds::POSITION_M,
                )?,
                None => Vector3::new(r0.x + offset.x, r0.y + offset.y, target_m),
            };
            drones.push(DroneSpec {
                name: d.name.clone(),
                offset_m: offset,
                initial_position_m: initial,
                overrides: DroneOverrides::default(),
            });
        }
        let names: Vec<String> = self.drones.iter().map(|d| d.name.clone()).collect();
        for (name, own) in &self.drone {
            let i = drone_index(&names, &format!("drone.{name}"), name)?;
            drones[i].overrides = own.resolve(name, &self.attitude, &self.vehicle)?;
        }
        Ok(drones)
    }

    fn drone_names(&self) -> Result<Vec<String>, ModelError> {
        if self.drones.is_empty() {
            return Err(ModelError::NoDrones);
        }
        let mut names: Vec<String> = Vec::new();
        for (k, d) in self.drones.iter().enumerate() {
            let valid = d
                .name
                .chars()
                .next()
                .is_some_and(|c| c.is_ascii_alphabetic())
                && d.name
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || c == '_');
            if !valid {
                return Err(ModelError::Invalid {
                    key: format!("drones[{k}].name"),
                    reason: format!(
                        "{:?} must start with a letter and hold only letters, digits and _ \
                         (it names the topic /<name>/pose)",
                        d.name
                    ),
                });
            }
            if names.contains(&d.name) {
                return Err(ModelError::DuplicateDrone {
                    name: d.name.clone(),
                });
            }
            names.push(d.name.clone());
        }
        Ok(names)
    }
}

/// Replaces `#i` placeholders of graph errors by drone names.
fn rename(error: ModelError, names: &[String]) -> ModelError {
    let name_of = |s: &str| {
        s.strip_prefix('#')
            .and_then(|i| i.parse::<usize>().ok())
            .and_then(|i| names.get(i).cloned())
            .unwrap_or_else(|| s.to_owned())
    };
    match error {
        ModelError::LeaderlessGroup { members } => ModelError::LeaderlessGroup {
            members: members.iter().map(|m| name_of(m)).collect(),
        },
        ModelError::SelfLoop { name } => ModelError::SelfLoop {
            name: name_of(&name),
        },
        ModelError::DuplicateEdge { a, b } => ModelError::DuplicateEdge {
            a: name_of(&a),
            b: name_of(&b),
        },
        other => other,
    }
}

pub(crate) fn vec2(key: &str, v: [f64; 2]) -> Result<Vector2<f64>, ModelError> {
    Ok(Vector2::new(
        bounds::POSITION_M.check(&format!("{key}[0]"), v[0])?,
        bounds::POSITION_M.check(&format!("{key}[1]"), v[1])?,
    ))
}

pub(super) fn vec3(key: &str, v: [f64; 3], range: Bounds) -> Result<Vector3<f64>, ModelError> {
    let mut out = Vector3::zeros();
    for (i, x) in v.iter().enumerate() {
        out[i] = range.check(&format!("{key}[{i}]"), *x)?;
    }
    Ok(out)
}

pub(crate) fn required<T: Copy>(
    key: &str,
    value: Option<T>,
    context: &str,
) -> Result<T, ModelError> {
    value.ok_or_else(|| ModelError::Invalid {
        key: key.to_owned(),
        reason: format!("required {context}"),
    })
}

pub(super) fn forbidden<T>(key: &str, value: &Option<T>, context: &str) -> Result<(), ModelError> {
    match value {
        Some(_) => Err(ModelError::Invalid {
            key: key.to_owned(),
            reason: format!("not used {context}"),
        }),
        None => Ok(()),
    }
}

pub(super) fn window(key: &str, start_s: f64, end_s: f64) -> Result<(f64, f64), ModelError> {
    let start = bounds::TIME_S.check(&format!("{key}.start_s"), start_s)?;
    let end = bounds::TIME_S.check(&format!("{key}.end_s"), end_s)?;
    if end <= start {
        return Err(ModelError::Invalid {
            key: format!("{key}.end_s"),
            reason: format!("{end} must be after start_s = {start}"),
        });
    }
    Ok((start, end))
}

#[cfg(test)]
mod tests {
    use crate::error::ModelError;
    use crate::faults::{Fault, FaultKind};
    use crate::graph::FormationGraph;
    use crate::scenario::VehicleConfig;
    use crate::scenario::wire::FaultWire;

    /// A fault read as the scenario file's `faults[0]` (its wire form typed with that key),
    /// then resolved.
    fn fault(toml: &str) -> Result<Fault, ModelError> {
        let wire: FaultWire = toml::from_str(&format!(
            "drone = \"uav1\"\nstart_s = 1.0\nend_s = 2.0\n{toml}"
        ))
        .unwrap();
        let index = |_: &str, _: &str| Ok(0);
        wire.typed("faults[0]")?
            .resolve("faults[0]", &index, &FormationGraph::paper_ring())
    }

    #[test]
    fn payload_and_rotor_limit_faults_and_the_vehicle_limit_are_validated_by_key() {
        let payload = fault("kind = \"payload\"\nadded_mass_kg = 0.1\n").unwrap();
        assert_eq!(
            payload.kind,
            FaultKind::Payload {
                added_mass_kg: 0.1,
                inertia_factor: 1.0
            }
        );
        let e = fault("kind = \"payload\"\n").unwrap_err().to_string();
        assert!(
            e.starts_with("faults[0].added_mass_kg") && e.contains("inertia_factor"),
            "{e}"
        );
        let e = fault("kind = \"payload\"\ninertia_factor = -2.0\n").unwrap_err();
        assert!(
            e.to_string().starts_with("faults[0].inertia_factor = -2"),
            "{e}"
        );
        let e = fault("kind = \"rotor-limit\"\n").unwrap_err().to_string();
        assert!(e.starts_with("faults[0].max_rotor_thrust_n"), "{e}");
        let e = fault("kind = \"rotor-limit\"\nmax_rotor_thrust_n = 1.0\nfactor = 0.5\n");
        assert!(e.unwrap_err().to_string().starts_with("faults[0].factor"));
        let limit = fault("kind = \"rotor-limit\"\nmax_rotor_thrust_n = 1.0\n").unwrap();
        assert_eq!(limit.kind.label(), "rotor-limit");

        let mut vehicle = VehicleConfig {
            max_rotor_thrust_n: Some(1.5),
            ..VehicleConfig::default()
        };
        assert_eq!(vehicle.resolve().unwrap().max_rotor_thrust_n, Some(1.5));
        // Four rotors at 1 N cannot lift 0.42 kg at 10 m/s².
        vehicle.max_rotor_thrust_n = Some(1.0);
        let e = vehicle.resolve().unwrap_err().to_string();
        assert!(
            e.starts_with("vehicle.max_rotor_thrust_n = 1") && e.contains("weight"),
            "{e}"
        );
        assert_eq!(
            VehicleConfig::default()
                .resolve()
                .unwrap()
                .max_rotor_thrust_n,
            None
        );
    }
}
