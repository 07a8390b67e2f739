//! What each deviation is: the drone's attitude model re-run over the event with a small set of
//! fault hypotheses, each fitted to the measured attitude; the one that explains the residual
//! best is reported, with how much of it it explains and the runner-up.
//!
//! - a constant body torque (a rotor's thrust loss: which rotor of the X frame, see
//!   `quadtwin_model::dynamics::rotor_position_in_body`, and the fraction of its thrust lost);
//! - a torque factor (the attitude loop's gain degraded — or, indistinguishably from pitch and
//!   roll alone, the inertia grown by its inverse);
//! - a payload: the plant's inertia × a fitted factor, with the mass it added read from the
//!   disturbance estimate's vertical part (what tells it from a gain degradation);
//! - actuator saturation: the model's rotor thrusts clamped at the vehicle's limit (the
//!   configured `[vehicle] max_rotor_thrust_n`, or fitted when unknown), reported only where
//!   the commands exceed it in the window. See [`plant`].
//!
//! Mocap events and external forces keep their own kind: only deviations are diagnosed.
//! [`sink::Diagnoser`] does it as events end, in replay and live alike.

mod hypotheses;
mod plant;
pub mod sink;

use nalgebra::{UnitQuaternion, Vector3};
use serde::Serialize;

/// One frame of a drone as the diagnosis needs it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DiagnosisFrame {
    /// Flight time, s.
    pub time_s: f64,
    /// The set-point the twin computed at this frame (acting `latency_s` later), rad.
    pub desired_rpy_rad: Vector3<f64>,
    /// The measured attitude, if measured in this frame.
    pub measured: Option<UnitQuaternion<f64>>,
    /// The disturbance estimate's part along body z (measured − modelled acceleration × mass),
    /// N: the thrust the model has that the drone lacks, negated.
    pub force_along_body_z_n: f64,
}

/// One hypothesis, fitted.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Explanation {
    /// `rotor-thrust-loss`, `attitude-gain-degradation`, `payload` or `actuator-saturation`.
    pub kind: String,
    /// Fraction of the residual's sum of squares it removes, 0–1.
    pub explained_fraction: f64,
    /// For a thrust loss: the rotor (1–4).
    pub rotor: Option<u8>,
    /// For a thrust loss: the fraction of the rotor's thrust lost.
    pub loss_fraction: Option<f64>,
    /// For a gain degradation: the fraction of the commanded torque the rotors produce.
    pub gain_factor: Option<f64>,
    /// The fitted body torque, N·m (thrust loss).
    pub torque_in_body_nm: Option<[f64; 3]>,
    /// For a payload: the plant's inertia over the nominal.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub inertia_factor: Option<f64>,
    /// For a payload: the mass it added, kg, from the disturbance estimate.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub added_mass_kg: Option<f64>,
    /// For a saturation: each rotor's limit, N.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_rotor_thrust_n: Option<f64>,
    /// For a saturation: whether the limit was fitted (the config gave none).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub limit_fitted: Option<bool>,
    /// For a saturation: the fraction of the window in which a rotor was at its limit.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub saturated_fraction: Option<f64>,
}

impl Explanation {
    /// A hypothesis of `kind` explaining `explained_fraction`, its values unset.
    pub fn new(kind: &str, explained_fraction: f64) -> Self {
        Self {
            kind: kind.into(),
            explained_fraction,
            rotor: None,
            loss_fraction: None,
            gain_factor: None,
            torque_in_body_nm: None,
            inertia_factor: None,
            added_mass_kg: None,
            max_rotor_thrust_n: None,
            limit_fitted: None,
            saturated_fraction: None,
        }
    }

    /// A short text, e.g. `rotor 1 lost 48 % of its thrust`, `payload: inertia ×1.6, +0.12 kg`,
    /// `rotors saturated 38 % of the window at 1.20 N (fitted)`.
    pub fn text(&self) -> String {
        if let (Some(f), Some(m)) = (self.inertia_factor, self.added_mass_kg) {
            return format!("payload: inertia ×{f:.2}, +{m:.3} kg");
        }
        if let (Some(max), Some(s)) = (self.max_rotor_thrust_n, self.saturated_fraction) {
            let how = if self.limit_fitted == Some(true) {
                "fitted"
            } else {
                "configured"
            };
            return format!(
                "rotors saturated {:.0} % of the window at {max:.2} N ({how})",
                s * 100.0
            );
        }
        match (self.rotor, self.loss_fraction, self.gain_factor) {
            (Some(r), Some(l), _) => format!("rotor {r} lost {:.0} % of its thrust", l * 100.0),
            (_, _, Some(g)) => format!("attitude-loop gain at {:.0} % of nominal", g * 100.0),
            _ => self.kind.clone(),
        }
    }
}

/// The diagnosis of one deviation event.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Diagnosis {
    /// The hypothesis that explains the residual best.
    pub best: Explanation,
    /// The next best.
    pub runner_up: Option<Explanation>,
    /// The window fitted, flight s.
    pub window_s: (f64, f64),
    /// The residual the best hypothesis explains over the window, (flight s, [roll, pitch]
    /// rad), for the viewer to plot beside the measured one (not in the JSON report).
    #[serde(skip)]
    pub explained_rad: Vec<(f64, [f64; 2])>,
}

impl Diagnosis {
    /// One line: the best, how much it explains, the runner-up.
    pub fn text(&self) -> String {
        let mut t = format!(
            "{} (explains {:.0} % of the residual)",
            self.best.text(),
            self.best.explained_fraction * 100.0
        );
        if let Some(r) = &self.runner_up {
            t += &format!(
                "; runner-up: {} ({:.0} %)",
                r.text(),
                r.explained_fraction * 100.0
            );
        }
        t
    }
}

pub use hypotheses::diagnose;
