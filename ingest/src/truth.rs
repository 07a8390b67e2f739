//! The simulator's ground truth for one drone at one instant, written as JSON.

use serde::{Deserialize, Serialize};

use crate::error::{IngestError, Result};

/// MCAP schema name of [`GroundTruthRecord`].
pub const GROUND_TRUTH_SCHEMA_NAME: &str = "quadtwin.GroundTruth";

/// Schema encoding of [`GROUND_TRUTH_JSON_SCHEMA`].
pub const JSON_SCHEMA_ENCODING: &str = "jsonschema";

/// Message encoding of ground-truth messages.
pub const JSON_MESSAGE_ENCODING: &str = "json";

/// JSON Schema of [`GroundTruthRecord`] (kept in step with the struct by a test).
pub const GROUND_TRUTH_JSON_SCHEMA: &str = r##"{
  "$schema": "https://json-schema.org/draft/2020-12/schema",
  "title": "quadtwin.GroundTruth",
  "description": "Simulator ground truth for one drone at one instant.",
  "type": "object",
  "properties": {
    "time_s": { "type": "number", "description": "Simulation time, s" },
    "position_m": { "$ref": "#/$defs/vec3", "description": "Position in world, m" },
    "velocity_m_s": { "$ref": "#/$defs/vec3", "description": "Velocity in world, m/s" },
    "attitude_rpy_rad": { "$ref": "#/$defs/vec3", "description": "Roll, pitch, yaw (ZYX Euler), rad" },
    "desired_rpy_rad": { "$ref": "#/$defs/vec3", "description": "Commanded roll, pitch, yaw (ZYX Euler), rad" },
    "command_u_m_s2": { "$ref": "#/$defs/vec2", "description": "Formation controller output x, y, m/s^2" },
    "formation_error_m": { "$ref": "#/$defs/vec2", "description": "Formation error x, y, m" },
    "faults": {
      "type": "array",
      "items": { "type": "string" },
      "description": "Labels of active faults, e.g. motor-thrust-loss"
    },
    "mocap_event": {
      "type": ["string", "null"],
      "description": "Set when this drone's mocap frame was corrupted or missing: glitch, dropout, tracking-loss"
    }
  },
  "required": [
    "time_s", "position_m", "velocity_m_s", "attitude_rpy_rad", "desired_rpy_rad",
    "command_u_m_s2", "formation_error_m", "faults", "mocap_event"
  ],
  "$defs": {
    "vec2": { "type": "array", "items": { "type": "number" }, "minItems": 2, "maxItems": 2 },
    "vec3": { "type": "array", "items": { "type": "number" }, "minItems": 3, "maxItems": 3 }
  }
}
"##;

/// The simulator's ground truth for one drone at one instant.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct GroundTruthRecord {
    /// Simulation time, s.
    pub time_s: f64,
    /// Position in the world frame, m.
    pub position_m: [f64; 3],
    /// Velocity in the world frame, m/s.
    pub velocity_m_s: [f64; 3],
    /// Attitude as roll, pitch, yaw (ZYX Euler), rad.
    pub attitude_rpy_rad: [f64; 3],
    /// Commanded roll, pitch, yaw (ZYX Euler), rad.
    pub desired_rpy_rad: [f64; 3],
    /// Formation controller output (x, y), m/s².
    pub command_u_m_s2: [f64; 2],
    /// Formation error (x, y), m.
    pub formation_error_m: [f64; 2],
    /// Labels of active faults, e.g. `"motor-thrust-loss"`.
    pub faults: Vec<String>,
    /// `"glitch"`, `"dropout"` or `"tracking-loss"` when this drone's mocap frame was
    /// corrupted or missing.
    pub mocap_event: Option<String>,
}

impl GroundTruthRecord {
    /// Serializes to JSON. Fails on NaN or infinite values, which JSON would turn into `null`.
    pub fn to_json(&self) -> Result<Vec<u8>> {
        self.check_finite()?;
        Ok(serde_json::to_vec(self)?)
    }

    /// Parses a record from JSON.
    pub fn from_json(bytes: &[u8]) -> Result<Self> {
        Ok(serde_json::from_slice(bytes)?)
    }

    fn check_finite(&self) -> Result<()> {
        let fields: [(&str, &[f64]); 7] = [
            ("time_s", std::slice::from_ref(&self.time_s)),
            ("position_m", &self.position_m),
            ("velocity_m_s", &self.velocity_m_s),
            ("attitude_rpy_rad", &self.attitude_rpy_rad),
            ("desired_rpy_rad", &self.desired_rpy_rad),
            ("command_u_m_s2", &self.command_u_m_s2),
            ("formation_error_m", &self.formation_error_m),
        ];
        for (name, values) in fields {
            if let Some((i, &value)) = values.iter().enumerate().find(|(_, v)| !v.is_finite()) {
                let field = if values.len() == 1 {
                    name.to_owned()
                } else {
                    format!("{name}[{i}]")
                };
                return Err(IngestError::NonFiniteTruth { field, value });
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::BTreeSet;

    fn sample() -> GroundTruthRecord {
        GroundTruthRecord {
            time_s: 1.25,
            position_m: [1.0, -2.0, 0.5],
            velocity_m_s: [0.1, 0.2, 0.0],
            attitude_rpy_rad: [0.01, -0.02, 1.5],
            desired_rpy_rad: [0.0, 0.0, 1.5],
            command_u_m_s2: [0.3, -0.4],
            formation_error_m: [0.05, 0.06],
            faults: vec!["motor-thrust-loss".to_owned()],
            mocap_event: Some("dropout".to_owned()),
        }
    }

    #[test]
    fn json_roundtrip() -> Result<()> {
        let record = sample();
        assert_eq!(GroundTruthRecord::from_json(&record.to_json()?)?, record);
        let quiet = GroundTruthRecord {
            faults: vec![],
            mocap_event: None,
            ..sample()
        };
        assert_eq!(GroundTruthRecord::from_json(&quiet.to_json()?)?, quiet);
        Ok(())
    }

    #[test]
    fn non_finite_values_are_rejected_with_their_field() {
        let mut record = sample();
        record.velocity_m_s[1] = f64::NAN;
        match record.to_json() {
            Err(IngestError::NonFiniteTruth { field, .. }) => assert_eq!(field, "velocity_m_s[1]"),
            other => panic!("expected NonFiniteTruth, got {other:?}"),
        }
    }

    #[test]
    fn json_schema_lists_exactly_the_record_fields() -> Result<()> {
        let schema: serde_json::Value = serde_json::from_str(GROUND_TRUTH_JSON_SCHEMA)?;
        let record: serde_json::Value = serde_json::from_slice(&sample().to_json()?)?;
        let keys = |v: &serde_json::Value| -> BTreeSet<String> {
            v.as_object()
                .map(|o| o.keys().cloned().collect())
                .unwrap_or_default()
        };
        let required: BTreeSet<String> = schema["required"]
            .as_array()
            .map(|a| {
                a.iter()
                    .filter_map(|v| v.as_str().map(str::to_owned))
                    .collect()
            })
            .unwrap_or_default();
        assert_eq!(keys(&schema["properties"]), keys(&record));
        assert_eq!(required, keys(&record));
        assert_eq!(schema["title"], GROUND_TRUTH_SCHEMA_NAME);
        Ok(())
    }
}
