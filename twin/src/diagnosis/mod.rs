//! What each deviation is: the drone's attitude model re-run over the event with a small set of
//! fault hypotheses, each fitted to the measured attitude; the one that explains the residual
//! best is reported, with how much of it it explains and the runner-up.
//!
//! - a constant body torque (a rotor's thrust loss: which rotor of the X frame, see
//!   `quadtwin_model::dynamics::rotor_position_in_body`, and the fraction of its thrust lost);
//! - a torque factor (the attitude loop's gain degraded — or, indistinguishably from pitch and
//!   roll alone, the inertia grown by its inverse).
//!
//! Mocap events and external forces keep their own kind: only deviations are diagnosed.
//! [`sink::Diagnoser`] does it as events end, in replay and live alike.

mod hypotheses;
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
}

/// One hypothesis, fitted.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Explanation {
    /// `rotor-thrust-loss` or `attitude-gain-degradation`.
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
}

impl Explanation {
    /// A short text, e.g. `rotor 1 lost 48 % of its thrust`.
    pub fn text(&self) -> String {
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
