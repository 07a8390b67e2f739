//! What a calibration found: the fitted values with their intervals, the residuals before and
//! after per drone, the config it writes and the JSON report.

use std::path::Path;

use quadtwin_model::scenario::Scenario;
use serde::Serialize;

use super::knobs::Knob;
use super::residuals::FlightResiduals;
use super::search::{DiscreteOption, derivatives_name, feed_forward_name};
use super::threshold::ThresholdAdvice;
use crate::engine::TwinParams;

/// Residual statistics of one drone and axis.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct AxisStats {
    /// RMS, rad.
    pub rms_rad: f64,
    /// 99th percentile of |residual|, rad.
    pub p99_rad: f64,
    /// Median |residual|, rad.
    pub median_abs_rad: f64,
}

impl AxisStats {
    /// Of a set of residuals, rad.
    pub fn of(values: &[f64]) -> Self {
        if values.is_empty() {
            return Self {
                rms_rad: f64::NAN,
                p99_rad: f64::NAN,
                median_abs_rad: f64::NAN,
            };
        }
        let mut abs: Vec<f64> = values.iter().map(|v| v.abs()).collect();
        abs.sort_by(f64::total_cmp);
        let at = |q: f64| abs[((abs.len() - 1) as f64 * q).round() as usize];
        Self {
            rms_rad: (values.iter().map(|v| v * v).sum::<f64>() / values.len() as f64).sqrt(),
            p99_rad: at(0.99),
            median_abs_rad: at(0.5),
        }
    }
}

/// One parameter's result.
#[derive(Debug, Clone, PartialEq)]
pub struct FittedKnob {
    /// Which.
    pub knob: Knob,
    /// The config's value.
    pub prior: f64,
    /// The calibrated value (the prior when not identifiable).
    pub value: f64,
    /// 95 % half-width, in the knob's unit, when fitted.
    pub ci95: Option<f64>,
    /// Why it was not fitted, if it was not.
    pub note: Option<String>,
}

/// One drone's residuals before and after.
#[derive(Debug, Clone, PartialEq)]
pub struct DroneFit {
    /// Name.
    pub name: String,
    /// (roll, pitch) with the given config.
    pub before: [AxisStats; 2],
    /// (roll, pitch) with the calibrated config.
    pub after: [AxisStats; 2],
    /// Why the drone was left out of the fleet's parameters, if it was.
    pub excluded: Option<String>,
    /// Whether it has attitude gains of its own (`[drone.<name>.attitude]`).
    pub own_gains: bool,
    /// Whether it has a motor lag of its own (`[drone.<name>.vehicle] motor_time_constant_s`).
    pub own_lag: bool,
    /// RMS of its external-force estimate (the translational residual the disturbance detector
    /// judges) with the given config and with the calibrated one, N.
    pub force_rms_n: [f64; 2],
    /// RMS of the estimate's part along body z (a thrust error: a payload, a wrong g), the
    /// same two, N.
    pub thrust_rms_n: [f64; 2],
}

impl DroneFit {
    /// Whether its attitude loop differs from the fleet's: gains and/or a motor lag of its own.
    pub fn own_loop(&self) -> bool {
        self.own_gains || self.own_lag
    }
}

/// A calibration's result.
#[derive(Debug, Clone)]
pub struct Calibration {
    /// The calibrated model.
    pub scenario: Scenario,
    /// The calibrated twin settings.
    pub params: TwinParams,
    /// Each parameter.
    pub knobs: Vec<FittedKnob>,
    /// Each drone.
    pub drones: Vec<DroneFit>,
    /// Each discrete option with the forms compared and their cost (the first is the
    /// config's).
    pub compared: Vec<(DiscreteOption, Vec<(String, f64)>)>,
    /// The deviation threshold advised for the calibrated twin.
    pub threshold: ThresholdAdvice,
    /// Runs of the twin over the flights.
    pub evaluations: usize,
    /// (flight, length s).
    pub flights: Vec<(String, f64)>,
    /// Per flight, the residuals with the given config and with the calibrated one.
    pub residuals: Vec<(FlightResiduals, FlightResiduals)>,
}

/// The JSON report of `calibrate --report`.
#[derive(Debug, Clone, Serialize)]
pub struct CalibrationReport {
    /// (flight, length s).
    pub flights: Vec<(String, f64)>,
    /// Each parameter.
    pub parameters: Vec<ParameterReport>,
    /// The feed-forward source chosen.
    pub feed_forward: String,
    /// The sources compared and their costs.
    pub feed_forward_compared: Vec<(String, f64)>,
    /// How Θ̇^d/Θ̈^d are formed, as chosen.
    pub derivatives: String,
    /// The modes compared and their costs.
    pub derivatives_compared: Vec<(String, f64)>,
    /// Each drone.
    pub drones: Vec<DroneReport>,
    /// The deviation threshold: the config's and the advised one.
    pub threshold: ThresholdReport,
    /// Runs of the twin.
    pub evaluations: usize,
    /// Wall time, s.
    pub elapsed_s: f64,
}

/// One parameter in the report.
#[derive(Debug, Clone, Serialize)]
pub struct ParameterReport {
    /// Identifier, e.g. `roll_k1_per_eps2`.
    pub id: String,
    /// The drone whose own value this is (absent: the fleet's).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub drone: Option<String>,
    /// Name with unit.
    pub name: String,
    /// The config's value.
    pub prior: f64,
    /// The calibrated value.
    pub value: f64,
    /// 95 % half-width.
    pub ci95: Option<f64>,
    /// Whether it was fitted.
    pub identified: bool,
    /// Why not.
    pub note: Option<String>,
}

/// The deviation threshold in the report, degrees.
#[derive(Debug, Clone, Serialize)]
pub struct ThresholdReport {
    /// The config's, °.
    pub prior_deg: f64,
    /// The advised one (written to the calibrated config when lower), °.
    pub value_deg: f64,
    /// How it was chosen.
    pub basis: String,
}

/// One drone in the report, degrees.
#[derive(Debug, Clone, Serialize)]
pub struct DroneReport {
    /// Name.
    pub name: String,
    /// Roll RMS before, °.
    pub roll_rms_before_deg: f64,
    /// Roll p99 before, °.
    pub roll_p99_before_deg: f64,
    /// Pitch RMS before, °.
    pub pitch_rms_before_deg: f64,
    /// Pitch p99 before, °.
    pub pitch_p99_before_deg: f64,
    /// Roll RMS after, °.
    pub roll_rms_after_deg: f64,
    /// Roll p99 after, °.
    pub roll_p99_after_deg: f64,
    /// Pitch RMS after, °.
    pub pitch_rms_after_deg: f64,
    /// Pitch p99 after, °.
    pub pitch_p99_after_deg: f64,
    /// Why it was excluded from the fleet parameters.
    pub excluded: Option<String>,
    /// Whether its attitude loop differs from the fleet's: its own gains and/or motor lag are in
    /// `parameters` and in the calibrated config (`[drone.<name>.attitude]`, `[drone.<name>.vehicle]
    /// motor_time_constant_s`).
    pub own_loop: bool,
    /// RMS of its external-force estimate with the given config, N.
    pub disturbance_rms_before_n: f64,
    /// …with the calibrated config, N.
    pub disturbance_rms_after_n: f64,
    /// RMS of the estimate's part along body z with the given thrust scale (the drags of the
    /// first pass, fitted with the given config), N.
    pub thrust_error_rms_before_n: f64,
    /// …with the calibrated config, N.
    pub thrust_error_rms_after_n: f64,
}

impl Calibration {
    /// The JSON report.
    pub fn report(&self, elapsed_s: f64) -> CalibrationReport {
        CalibrationReport {
            flights: self.flights.clone(),
            parameters: self
                .knobs
                .iter()
                .map(|k| ParameterReport {
                    id: k.knob.id(),
                    drone: k.knob.drone().map(|d| self.drones[d].name.clone()),
                    name: self.label(k.knob),
                    prior: k.prior,
                    value: k.value,
                    ci95: k.ci95,
                    identified: k.note.is_none(),
                    note: k.note.clone(),
                })
                .collect(),
            feed_forward: feed_forward_name(&self.scenario.feed_forward),
            feed_forward_compared: self.compared_forms(DiscreteOption::FeedForward),
            derivatives: derivatives_name(&self.scenario.desired_derivatives),
            derivatives_compared: self.compared_forms(DiscreteOption::Derivatives),
            drones: self
                .drones
                .iter()
                .map(|d| DroneReport {
                    name: d.name.clone(),
                    roll_rms_before_deg: d.before[0].rms_rad.to_degrees(),
                    roll_p99_before_deg: d.before[0].p99_rad.to_degrees(),
                    pitch_rms_before_deg: d.before[1].rms_rad.to_degrees(),
                    pitch_p99_before_deg: d.before[1].p99_rad.to_degrees(),
                    roll_rms_after_deg: d.after[0].rms_rad.to_degrees(),
                    roll_p99_after_deg: d.after[0].p99_rad.to_degrees(),
                    pitch_rms_after_deg: d.after[1].rms_rad.to_degrees(),
                    pitch_p99_after_deg: d.after[1].p99_rad.to_degrees(),
                    excluded: d.excluded.clone(),
                    own_loop: d.own_loop(),
                    disturbance_rms_before_n: d.force_rms_n[0],
                    disturbance_rms_after_n: d.force_rms_n[1],
                    thrust_error_rms_before_n: d.thrust_rms_n[0],
                    thrust_error_rms_after_n: d.thrust_rms_n[1],
                })
                .collect(),
            threshold: ThresholdReport {
                prior_deg: self.threshold.prior_rad.to_degrees(),
                value_deg: self.threshold.value_rad.to_degrees(),
                basis: self.threshold.basis.clone(),
            },
            evaluations: self.evaluations,
            elapsed_s,
        }
    }

    /// A knob's name, a drone's own gain with the drone's name before it.
    fn label(&self, knob: Knob) -> String {
        match knob.drone() {
            Some(d) => format!("{} {}", self.drones[d].name, knob.name()),
            None => knob.name(),
        }
    }

    fn compared_forms(&self, option: DiscreteOption) -> Vec<(String, f64)> {
        self.compared
            .iter()
            .find(|(o, _)| *o == option)
            .map(|(_, forms)| forms.clone())
            .unwrap_or_default()
    }

    /// The terminal summary: each parameter, each drone before → after.
    pub fn summary(&self) -> String {
        let mut out =
            String::from("parameter                              prior        calibrated (95 %)\n");
        for k in &self.knobs {
            let fitted = match (&k.note, k.ci95) {
                (None, Some(ci)) => format!("{:.5} ± {:.5}", k.value, ci),
                (None, None) => format!("{:.5}", k.value),
                (Some(note), _) => note.clone(),
            };
            out += &format!("{:<38} {:<12.5} {}\n", self.label(k.knob), k.prior, fitted);
            if let (Knob::OwnThrustScale(d), None) = (k.knob, &k.note) {
                out += &self.payload_line(d, k.value);
            }
        }
        for option in [DiscreteOption::FeedForward, DiscreteOption::Derivatives] {
            out += &format!("{}: {}\n", option.label(), option.name(&self.scenario));
        }
        out += &format!(
            "deviation threshold: {:.2}° → {:.2}° ({})\n",
            self.threshold.prior_rad.to_degrees(),
            self.threshold.value_rad.to_degrees(),
            self.threshold.basis
        );
        out += "drone      roll rms/p99 [°] before → after    pitch rms/p99 [°] before → after\n";
        for (i, d) in self.drones.iter().enumerate() {
            let axis = |a: usize| {
                format!(
                    "{:.2}/{:.2} → {:.2}/{:.2}",
                    d.before[a].rms_rad.to_degrees(),
                    d.before[a].p99_rad.to_degrees(),
                    d.after[a].rms_rad.to_degrees(),
                    d.after[a].p99_rad.to_degrees()
                )
            };
            out += &format!("{:<10} {:<32} {}\n", d.name, axis(0), axis(1));
            if let Some(why) = &d.excluded {
                out += &format!("  {}: {why}\n", d.name);
            }
            if d.own_loop() {
                let lag_ms = self.scenario.drone_model(i).plant.motor_time_constant_s * 1e3;
                let what = match (d.own_gains, d.own_lag) {
                    (true, true) => format!("gains and a motor lag ({lag_ms:.1} ms) of its own"),
                    (false, true) => format!("a motor lag of its own ({lag_ms:.1} ms)"),
                    _ => "gains of its own".to_owned(),
                };
                out += &format!(
                    "  {}: its attitude loop differs from the fleet's: {what}\n",
                    d.name
                );
            }
        }
        out += "drone      external-force estimate RMS [N] before → after, along body z\n";
        for d in &self.drones {
            let ([b, a], [tb, ta]) = (d.force_rms_n, d.thrust_rms_n);
            out += &format!("{:<10} {b:.3} → {a:.3}, {tb:.3} → {ta:.3}\n", d.name);
        }
        out += "mass: kept as configured (only drag/mass acts: the firmware's thrust scales \
                with its mass, eq. 9); the drag is fitted at the configured mass, and what the \
                firmware's mass does not know (a payload) as a thrust scale\n";
        out
    }

    /// The calibrated config: `extends` the formation config at `base` (written relative to
    /// the folder of `out`), with the calibrated sections and a comment saying what was
    /// fitted, on which flights, and how well.
    pub fn config_toml(&self, base: &Path, out: &Path) -> String {
        let mut text = String::from("# Calibrated by `quadtwin calibrate` from:\n");
        for (flight, s) in &self.flights {
            text += &format!("#   {flight} ({s:.1} s)\n");
        }
        text += "# Fitted by least squares (Huber loss) of the twin's pitch/roll residuals; each\n\
                 # drone's linear drag and thrust scale from its external-force estimate (eq. 9),\n\
                 # written below as [drone.<name>.vehicle] linear_drag_n_s_m (at the configured\n\
                 # mass_kg) and thrust_scale (where it differs from the given one):\n";
        for line in self.summary().lines() {
            text += &format!("#   {line}\n");
        }
        text += "# Discrete forms assumed: the velocity estimator and feed-forward low-pass are\n\
                 # first-order filters stepped at the mocap frame rate, the Θ^d derivative filter a\n\
                 # critically damped second-order filter stepped by semi-implicit Euler at the\n\
                 # attitude model's rate (see the README, \"Calibrating the twin\").\n";
        text += &format!("extends = {:?}\n\n", relative_to(base, out));
        text += &self.sections_toml();
        text
    }

    fn sections_toml(&self) -> String {
        let s = &self.scenario;
        let a = &s.attitude;
        let mut text = format!(
            "[attitude]\nk1 = [{}, {}, {}]\nk2 = [{}, {}, {}]\n",
            a.k1.x, a.k1.y, a.k1.z, a.k2.x, a.k2.y, a.k2.z
        );
        text += &match s.desired_derivatives {
            quadtwin_model::attitude::DesiredDerivatives::Filtered { cutoff_hz } => {
                format!("derivatives = \"filtered\"\nderivative_cutoff_hz = {cutoff_hz}\n")
            }
            // The base config's cut-off does not apply to this mode.
            quadtwin_model::attitude::DesiredDerivatives::Zero => {
                "derivatives = \"zero\"\nunset = [\"derivative_cutoff_hz\"]\n".to_owned()
            }
        };
        text += &format!(
            "\n[vehicle]\ngravity_m_s2 = {}\nmotor_time_constant_s = {}\n",
            s.vehicle.gravity_m_s2, s.plant.motor_time_constant_s
        );
        text += &format!(
            "\n[estimator]\nvelocity_cutoff_hz = {}\n",
            s.velocity_cutoff_hz
        );
        text += &match s.feed_forward {
            quadtwin_model::feedforward::FeedForward::Zero => {
                "\n[controller.feed_forward]\nsource = \"zero\"\n".to_owned()
            }
            quadtwin_model::feedforward::FeedForward::JointSolve => {
                "\n[controller.feed_forward]\nsource = \"joint\"\n".to_owned()
            }
            quadtwin_model::feedforward::FeedForward::NeighbourCommands { lowpass_cutoff_hz } => {
                let mut t =
                    "\n[controller.feed_forward]\nsource = \"neighbour-commands\"\n".to_owned();
                if let Some(hz) = lowpass_cutoff_hz {
                    t += &format!("lowpass_cutoff_hz = {hz}\n");
                }
                t
            }
        };
        text += &self.own_gains_toml();
        text += &self.own_vehicle_toml();
        text += &format!("\n[twin]\nlatency_s = {}\n", self.params.latency_s);
        if self.threshold.lowered() {
            // Advised in hundredths of a degree (`threshold::advise`).
            text += &format!(
                "threshold_deg = {:.2}\n",
                self.threshold.value_rad.to_degrees()
            );
        }
        text
    }
}

impl Calibration {
    /// A thrust scale read as the payload that would give it: s = m/(m + Δm).
    fn payload_line(&self, d: usize, scale: f64) -> String {
        let mass_kg = self.scenario.drone_model(d).vehicle.mass_kg;
        let payload_g = mass_kg * (1.0 / scale - 1.0) * 1000.0;
        format!(
            "  = {}: as if it carried {payload_g:.0} g its firmware's {mass_kg} kg leaves out \
             (or its rotors gave {:.1} % of the thrust commanded)\n",
            self.drones[d].name,
            scale * 100.0
        )
    }

    /// `[drone.<name>.attitude]` of the drones with gains of their own.
    fn own_gains_toml(&self) -> String {
        let mut text = String::new();
        for (d, fit) in self.drones.iter().enumerate().filter(|(_, f)| f.own_gains) {
            let a = self.scenario.drone_model(d).attitude;
            text += &format!(
                "\n[drone.{}.attitude]\nk1 = [{}, {}, {}]\nk2 = [{}, {}, {}]\n",
                toml_key(&fit.name),
                a.k1.x,
                a.k1.y,
                a.k1.z,
                a.k2.x,
                a.k2.y,
                a.k2.z
            );
        }
        text
    }
}

impl Calibration {
    /// `[drone.<name>.vehicle]` of the drones with a motor lag, drag or thrust scale of their
    /// own.
    fn own_vehicle_toml(&self) -> String {
        let mut text = String::new();
        for (d, fit) in self.drones.iter().enumerate() {
            let own = &self.scenario.drones[d].overrides;
            if own.motor_time_constant_s.is_none()
                && own.linear_drag_n_s_m.is_none()
                && own.thrust_scale.is_none()
            {
                continue;
            }
            text += &format!("\n[drone.{}.vehicle]\n", toml_key(&fit.name));
            if let Some(tau) = own.motor_time_constant_s {
                text += &format!("motor_time_constant_s = {tau}\n");
            }
            if let Some(drag) = own.linear_drag_n_s_m {
                text += &format!("linear_drag_n_s_m = {drag}\n");
            }
            if let Some(scale) = own.thrust_scale {
                text += &format!("thrust_scale = {scale}\n");
            }
        }
        text
    }
}

/// `name` as a TOML key: bare when it can be, quoted otherwise.
fn toml_key(name: &str) -> String {
    let bare = !name.is_empty()
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
    if bare {
        name.to_owned()
    } else {
        toml::Value::String(name.to_owned()).to_string()
    }
}

/// `base` as a path relative to the folder of `out` (absolute when they share no root).
fn relative_to(base: &Path, out: &Path) -> String {
    let absolute = |p: &Path| std::path::absolute(p).unwrap_or_else(|_| p.to_owned());
    let base = absolute(base);
    let dir = absolute(out.parent().unwrap_or(Path::new(".")));
    let b: Vec<_> = base.components().collect();
    let d: Vec<_> = dir.components().collect();
    let common = b.iter().zip(&d).take_while(|(x, y)| x == y).count();
    if common == 0 {
        return base.display().to_string();
    }
    let mut rel = std::path::PathBuf::new();
    for _ in common..d.len() {
        rel.push("..");
    }
    for c in &b[common..] {
        rel.push(c);
    }
    rel.display().to_string()
}
