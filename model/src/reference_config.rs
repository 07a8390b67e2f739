//! The `[reference]` section of scenario and formation files resolved into a [`Reference`]:
//! the analytic kinds, trajectory files (read by the caller: no IO here), sequences of
//! segments, and `reference.start`.

use serde::{Deserialize, Serialize};

use crate::config_bounds as bounds;
use crate::error::ModelError;
use crate::reference::{
    PhaseProfile, PiecewisePolynomial, PolynomialPiece, Reference, Segment, SpeedProfile, Stop,
    TableSample,
};
use crate::scenario::{ReferenceConfig, ReferenceKind, required, vec2};

/// When the reference's time 0 is, in flight time (`reference.start`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum StartConfig {
    /// `"first-frame"` (the default) or `"auto"`.
    Named(String),
    /// `{ offset_s = … }`.
    Offset(OffsetStart),
}

/// `reference.start = { offset_s = … }`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OffsetStart {
    /// Flight time (from the first frame) at which the reference's time 0 is, s.
    pub offset_s: f64,
}

/// `reference.start`, checked.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ReferenceStart {
    /// The reference's time 0 is the first frame.
    FirstFrame,
    /// … is `offset_s` after the first frame.
    Offset(f64),
    /// … is estimated from the measurements (the twin's replay).
    Auto,
}

impl StartConfig {
    /// The checked start.
    pub fn resolve(&self, key: &str) -> Result<ReferenceStart, ModelError> {
        match self {
            Self::Named(name) if name == "first-frame" => Ok(ReferenceStart::FirstFrame),
            Self::Named(name) if name == "auto" => Ok(ReferenceStart::Auto),
            Self::Named(other) => Err(ModelError::Invalid {
                key: key.to_owned(),
                reason: format!(
                    "{other:?}: expected \"first-frame\", \"auto\" or {{ offset_s = … }}"
                ),
            }),
            Self::Offset(o) => Ok(ReferenceStart::Offset(
                bounds::REFERENCE_OFFSET_S.check(&format!("{key}.offset_s"), o.offset_s)?,
            )),
        }
    }
}

/// The contents of a trajectory file (`reference.file`), read and checked by the caller.
#[derive(Debug, Clone, PartialEq)]
pub enum TrajectoryData {
    /// A sampled table (`kind = "table"`).
    Table(Vec<TableSample>),
    /// Crazyswarm / uav_trajectories polynomial pieces (`kind = "polynomial"`).
    Polynomial(Vec<PolynomialPiece>),
}

/// Tolerances of the joins between segments: r, ṙ, r̈ must agree within these.
const JOIN_TOLERANCE: [f64; 3] = [1e-3, 1e-3, 1e-2];

/// The reference of `config` (keys named from `prefix`, e.g. `reference`), with its start
/// offset applied; `"auto"` is refused here (only the twin, with measurements, can estimate it).
pub fn resolve(config: &ReferenceConfig, prefix: &str) -> Result<Reference, ModelError> {
    let reference = resolve_kind(config, prefix)?;
    let key = format!("{prefix}.start");
    match config.start.as_ref().map(|s| s.resolve(&key)).transpose()? {
        None | Some(ReferenceStart::FirstFrame) => Ok(reference),
        Some(ReferenceStart::Offset(offset_s)) => Ok(Reference::Shifted {
            offset_s,
            inner: Box::new(reference),
        }),
        Some(ReferenceStart::Auto) => Err(ModelError::Invalid {
            key,
            reason: "\"auto\" is estimated from measurements by the twin (replay); a simulation \
                     needs \"first-frame\" or { offset_s = … }"
                .into(),
        }),
    }
}

fn resolve_kind(c: &ReferenceConfig, prefix: &str) -> Result<Reference, ModelError> {
    let key = |name: &str| format!("{prefix}.{name}");
    let ctx = format!("for {prefix}.kind = \"{}\"", c.kind.name());
    if c.noise_m.is_some() && c.kind != ReferenceKind::Table {
        return Err(ModelError::Invalid {
            key: key("noise_m"),
            reason: format!("only for kind = \"table\", not \"{}\"", c.kind.name()),
        });
    }
    match c.kind {
        ReferenceKind::Fixed => Ok(Reference::Fixed {
            point_m: vec2(&key("point_m"), required(&key("point_m"), c.point_m, &ctx)?)?,
        }),
        ReferenceKind::Circle => {
            let radius_m = bounds::REFERENCE_SIZE_M.check(
                &key("radius_m"),
                required(&key("radius_m"), c.radius_m, &ctx)?,
            )?;
            let speed = bounds::REFERENCE_SPEED_M_S.check(
                &key("speed_m_s"),
                required(&key("speed_m_s"), c.speed_m_s, &ctx)?,
            )?;
            Ok(Reference::Circle {
                centre_m: vec2(&key("centre_m"), c.centre_m.unwrap_or([0.0, 0.0]))?,
                radius_m,
                phase_rad: bounds::PHASE_DEG
                    .check(&key("phase_deg"), c.phase_deg.unwrap_or(0.0))?
                    .to_radians(),
                phase: phase_profile(c, prefix, speed / radius_m)?,
            })
        }
        ReferenceKind::Lemniscate => {
            let period_s = bounds::REFERENCE_DURATION_S.check(
                &key("period_s"),
                required(&key("period_s"), c.period_s, &ctx)?,
            )?;
            let half = |name: &str, v: Option<f64>| {
                bounds::REFERENCE_SIZE_M.check(&key(name), required(&key(name), v, &ctx)?)
            };
            Ok(Reference::Lemniscate {
                centre_m: vec2(&key("centre_m"), c.centre_m.unwrap_or([0.0, 0.0]))?,
                half_length_m: half("half_length_m", c.half_length_m)?,
                half_width_m: half("half_width_m", c.half_width_m)?,
                phase: phase_profile(c, prefix, std::f64::consts::TAU / period_s)?,
            })
        }
        ReferenceKind::Waypoints => waypoints(c, prefix, &ctx),
        ReferenceKind::Table | ReferenceKind::Polynomial => file_reference(c, prefix, &ctx),
        ReferenceKind::Segments => segments(c, prefix, &ctx),
    }
}

/// φ(t) of a circle or figure-eight: ramp-up, cruise at `omega`, optional ramp-down.
fn phase_profile(
    c: &ReferenceConfig,
    prefix: &str,
    omega: f64,
) -> Result<PhaseProfile, ModelError> {
    let key = |name: &str| format!("{prefix}.{name}");
    let profile = match c.speed_profile.as_deref() {
        None => SpeedProfile::Quintic,
        Some(name) => SpeedProfile::from_name(name).ok_or_else(|| ModelError::Invalid {
            key: key("speed_profile"),
            reason: format!("{name:?}: expected \"cubic\" or \"quintic\""),
        })?,
    };
    let ramp_s = bounds::TIME_S.check(&key("ramp_s"), c.ramp_s.unwrap_or(0.0))?;
    let start_s = bounds::TIME_S.check(&key("start_s"), c.start_s.unwrap_or(0.0))?;
    let stop = match (c.stop_s, c.ramp_down_s) {
        (None, None) => None,
        (Some(stop_s), ramp_down) => {
            let stop_s = bounds::TIME_S.check(&key("stop_s"), stop_s)?;
            if stop_s < start_s + ramp_s {
                return Err(ModelError::OutOfRange {
                    key: key("stop_s"),
                    value: stop_s,
                    range: format!("[start_s + ramp_s = {}, ∞)", start_s + ramp_s),
                });
            }
            let ramp_down_s = bounds::REFERENCE_DURATION_S.check(
                &key("ramp_down_s"),
                required(&key("ramp_down_s"), ramp_down, "with stop_s")?,
            )?;
            Some(Stop {
                stop_s,
                ramp_down_s,
            })
        }
        (None, Some(_)) => {
            return Err(ModelError::Invalid {
                key: key("ramp_down_s"),
                reason: "needs stop_s (when the ramp-down starts)".into(),
            });
        }
    };
    Ok(PhaseProfile {
        omega_rad_s: omega,
        ramp_s,
        start_s,
        profile,
        stop,
    })
}

fn waypoints(c: &ReferenceConfig, prefix: &str, ctx: &str) -> Result<Reference, ModelError> {
    let key = |name: &str| format!("{prefix}.{name}");
    let missing = |name: &str| ModelError::Invalid {
        key: key(name),
        reason: format!("required {ctx}"),
    };
    let points = c.points_m.clone().ok_or_else(|| missing("points_m"))?;
    let times = c.times_s.clone().ok_or_else(|| missing("times_s"))?;
    if times.len() != points.len() {
        return Err(ModelError::WrongLength {
            key: key("times_s"),
            expected: points.len(),
            found: times.len(),
        });
    }
    if points.is_empty() {
        return Err(ModelError::Invalid {
            key: key("points_m"),
            reason: "needs at least one point".into(),
        });
    }
    let mut pts = Vec::new();
    for (k, p) in points.iter().enumerate() {
        pts.push(vec2(&format!("{prefix}.points_m[{k}]"), *p)?);
    }
    for (k, t) in times.iter().enumerate() {
        let key = format!("{prefix}.times_s[{k}]");
        bounds::TIME_S.check(&key, *t)?;
        if k > 0 && *t <= times[k - 1] {
            return Err(ModelError::Invalid {
                key,
                reason: format!("{t} must be after {}", times[k - 1]),
            });
        }
    }
    Ok(Reference::Waypoints {
        points_m: pts,
        times_s: times,
    })
}

/// `kind = "table"` or `"polynomial"`: the file's contents, loaded by the caller into
/// `loaded`, shifted by `origin_m`.
fn file_reference(c: &ReferenceConfig, prefix: &str, ctx: &str) -> Result<Reference, ModelError> {
    let key = |name: &str| format!("{prefix}.{name}");
    let file = c.file.as_deref().ok_or_else(|| ModelError::Invalid {
        key: key("file"),
        reason: format!("required {ctx}"),
    })?;
    let origin = vec2(&key("origin_m"), c.origin_m.unwrap_or([0.0, 0.0]))?;
    let fit_error = |error: ModelError| ModelError::Invalid {
        key: key("file"),
        reason: format!("{file}: {error}"),
    };
    let polynomial = match (c.kind, &c.loaded) {
        (_, None) => {
            return Err(ModelError::Invalid {
                key: key("file"),
                reason: format!("{file}: not loaded (trajectory files are read by the CLI)"),
            });
        }
        (ReferenceKind::Table, Some(TrajectoryData::Table(samples))) => {
            let shifted: Vec<TableSample> = samples
                .iter()
                .map(|s| TableSample {
                    position_m: s.position_m + origin,
                    ..*s
                })
                .collect();
            match c.noise_m {
                None => PiecewisePolynomial::from_table(&shifted).map_err(fit_error)?,
                Some(noise) => {
                    let noise = bounds::TABLE_NOISE_M.check(&key("noise_m"), noise)?;
                    PiecewisePolynomial::from_noisy_table(&shifted, noise)
                        .map_err(fit_error)?
                        .0
                }
            }
        }
        (ReferenceKind::Polynomial, Some(TrajectoryData::Polynomial(pieces))) => {
            let shifted = pieces
                .iter()
                .map(|p| {
                    let mut p = *p;
                    p.x[0] += origin.x;
                    p.y[0] += origin.y;
                    p
                })
                .collect();
            PiecewisePolynomial::from_pieces(0.0, shifted).map_err(fit_error)?
        }
        (kind, Some(_)) => {
            return Err(ModelError::Invalid {
                key: key("file"),
                reason: format!("{file}: loaded as another kind than \"{}\"", kind.name()),
            });
        }
    };
    Ok(Reference::Piecewise(polynomial))
}

/// `kind = "segments"`: each segment but the last lasts its `duration_s`; r, ṙ, r̈ must join.
fn segments(c: &ReferenceConfig, prefix: &str, ctx: &str) -> Result<Reference, ModelError> {
    let list = c.segments.as_deref().unwrap_or_default();
    if list.is_empty() {
        return Err(ModelError::Invalid {
            key: format!("{prefix}.segments"),
            reason: format!("at least one segment required {ctx}"),
        });
    }
    let mut out: Vec<Segment> = Vec::with_capacity(list.len());
    let mut start_s = 0.0;
    for (k, segment) in list.iter().enumerate() {
        let seg_prefix = format!("{prefix}.segments[{k}]");
        if segment.kind == ReferenceKind::Segments || segment.start.is_some() {
            return Err(ModelError::Invalid {
                key: seg_prefix,
                reason: "a segment is one trajectory (no segments or start of its own)".into(),
            });
        }
        let reference = resolve_kind(segment, &seg_prefix)?;
        if let Some(previous) = out.last() {
            check_join(
                &previous.reference,
                start_s - previous.start_s,
                &reference,
                &seg_prefix,
            )?;
        }
        out.push(Segment { start_s, reference });
        if k + 1 < list.len() {
            let key = format!("{seg_prefix}.duration_s");
            start_s += bounds::REFERENCE_DURATION_S.check(
                &key,
                required(&key, segment.duration_s, "for every segment but the last")?,
            )?;
        }
    }
    Ok(Reference::Segments(out))
}

fn check_join(
    previous: &Reference,
    previous_end_s: f64,
    next: &Reference,
    key: &str,
) -> Result<(), ModelError> {
    let (a, b) = (previous.sample(previous_end_s), next.sample(0.0));
    let pairs = [
        ("position", a.position_m, b.position_m, "m"),
        ("velocity", a.velocity_m_s, b.velocity_m_s, "m/s"),
        (
            "acceleration",
            a.acceleration_m_s2,
            b.acceleration_m_s2,
            "m/s²",
        ),
    ];
    for ((what, end, start, unit), tolerance) in pairs.into_iter().zip(JOIN_TOLERANCE) {
        if (end - start).norm() > tolerance {
            return Err(ModelError::Invalid {
                key: key.to_owned(),
                reason: format!(
                    "starts with {what} ({:.4}, {:.4}) {unit} where the previous segment ends \
                     with ({:.4}, {:.4}) {unit} (they must agree within {tolerance} {unit})",
                    start.x, start.y, end.x, end.y
                ),
            });
        }
    }
    Ok(())
}

/// The files a `[reference]` names (itself and its segments), for the caller to load into
/// their `loaded` fields: `(key, config)` pairs.
pub fn files_mut<'a>(
    config: &'a mut ReferenceConfig,
    prefix: &str,
) -> Vec<(String, &'a mut ReferenceConfig)> {
    if config.file.is_some() {
        return vec![(prefix.to_owned(), config)];
    }
    let mut out = Vec::new();
    if let Some(list) = config.segments.as_mut() {
        for (k, segment) in list.iter_mut().enumerate() {
            if segment.file.is_some() {
                out.push((format!("{prefix}.segments[{k}]"), segment));
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use nalgebra::Vector2;

    use super::*;

    fn config(text: &str) -> ReferenceConfig {
        toml::from_str(text).unwrap()
    }

    #[test]
    fn an_unknown_kind_is_refused_naming_it_and_the_kinds() {
        let e = toml::from_str::<ReferenceConfig>("kind = \"spiral\"\nradius_m = 1.0\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("spiral") && e.contains("lemniscate"), "{e}");
        assert_eq!(
            config("kind = \"waypoints\"\n").kind,
            ReferenceKind::Waypoints
        );
        // `name` is the file's word for every kind: what serde reads back.
        use ReferenceKind::*;
        for kind in [
            Fixed, Circle, Lemniscate, Waypoints, Table, Polynomial, Segments,
        ] {
            assert_eq!(config(&format!("kind = \"{}\"\n", kind.name())).kind, kind);
        }
    }

    #[test]
    fn circle_with_ramp_down_and_profile_from_keys() {
        let c = config(
            "kind = \"circle\"\nradius_m = 2.0\nspeed_m_s = 2.7\nramp_s = 3.0\nstop_s = 12.0\n\
             ramp_down_s = 3.0\nspeed_profile = \"cubic\"\nstart = { offset_s = 7.3 }\n",
        );
        let Reference::Shifted { offset_s, inner } = resolve(&c, "reference").unwrap() else {
            panic!("not shifted")
        };
        assert!((offset_s - 7.3).abs() < 1e-15);
        let Reference::Circle { phase, .. } = *inner else {
            panic!("not a circle")
        };
        assert_eq!(phase.profile, SpeedProfile::Cubic);
        assert_eq!(phase.stop.map(|s| s.ramp_down_s), Some(3.0));
    }

    #[test]
    fn bad_keys_are_named() {
        let err = |text: &str| resolve(&config(text), "reference").unwrap_err().to_string();
        let e = err(
            "kind = \"circle\"\nradius_m = 2.0\nspeed_m_s = 1.0\nramp_s = 3.0\nstop_s = 2.0\nramp_down_s = 1.0\n",
        );
        assert!(e.contains("reference.stop_s"), "{e}");
        let e =
            err("kind = \"circle\"\nradius_m = 2.0\nspeed_m_s = 1.0\nspeed_profile = \"linear\"\n");
        assert!(e.contains("reference.speed_profile"), "{e}");
        let e = err("kind = \"fixed\"\npoint_m = [0.0, 0.0]\nstart = \"auto\"\n");
        assert!(e.contains("reference.start") && e.contains("twin"), "{e}");
        let e = err("kind = \"fixed\"\npoint_m = [0.0, 0.0]\nstart = \"later\"\n");
        assert!(e.contains("reference.start"), "{e}");
        let e = err("kind = \"fixed\"\npoint_m = [0.0, 0.0]\nnoise_m = 0.001\n");
        assert!(
            e.contains("reference.noise_m") && e.contains("table"),
            "{e}"
        );
        let e = err("kind = \"table\"\nfile = \"x.csv\"\n");
        assert!(
            e.contains("reference.file") && e.contains("not loaded"),
            "{e}"
        );
        let e = err(
            "kind = \"segments\"\n[[segments]]\nkind = \"fixed\"\npoint_m = [0.0, 0.0]\n\
             duration_s = 1.0\n[[segments]]\nkind = \"fixed\"\npoint_m = [1.0, 0.0]\n",
        );
        assert!(
            e.contains("reference.segments[1]") && e.contains("position"),
            "{e}"
        );
        let e = err(
            "kind = \"segments\"\n[[segments]]\nkind = \"fixed\"\npoint_m = [0.0, 0.0]\n\
             [[segments]]\nkind = \"fixed\"\npoint_m = [0.0, 0.0]\n",
        );
        assert!(e.contains("reference.segments[0].duration_s"), "{e}");
    }

    #[test]
    fn segments_join_a_circle_stop_to_waypoints() {
        let c = config(
            "kind = \"segments\"\n[[segments]]\nkind = \"circle\"\nradius_m = 1.0\n\
             speed_m_s = 1.0\nramp_s = 2.0\nstop_s = 5.0\nramp_down_s = 2.0\nduration_s = 8.0\n\
             [[segments]]\nkind = \"waypoints\"\npoints_m = [[1.0, 0.0], [0.0, 0.0]]\n\
             times_s = [0.0, 3.0]\n",
        );
        let Reference::Circle { phase, .. } = resolve_kind(
            &config("kind = \"circle\"\nradius_m = 1.0\nspeed_m_s = 1.0\nramp_s = 2.0\nstop_s = 5.0\nramp_down_s = 2.0\n"),
            "r",
        )
        .unwrap() else {
            panic!()
        };
        // The circle travels ω(T/2 + cruise + T/2) = 1·(1 + 3 + 1) = 5 rad; end where it ends.
        let end_angle: f64 = phase.phase(8.0).0;
        let end = Vector2::new(end_angle.cos(), end_angle.sin());
        let mut c = c;
        c.segments.as_mut().unwrap()[1].points_m = Some(vec![[end.x, end.y], [0.0, 0.0]]);
        let r = resolve(&c, "reference").unwrap();
        assert!((r.sample(8.0).position_m - end).norm() < 1e-12);
        assert!((r.sample(11.0).position_m).norm() < 1e-12);
    }
}
