//! Section IV-A of the paper: four UAVs aggregating to a stationary point with each of the six
//! formation controllers of Table I, the same attitude and altitude loops, g = 10 m/s² and
//! Ẍ^d = 0.
//!
//! [`aggregation_scenario`] builds the flight, [`record`] flies it, [`ControllerMetrics`]
//! reduces it to step-response numbers and [`reproduce_table_i`] does all six rows;
//! [`format_table`] prints them.
//!
//! # Metrics
//!
//! Everything is measured on the true tracking error e = x_i − r − d_i0 of eq. (2), per drone
//! and per axis (8 series), sampled at the mocap capture times (240 Hz), and on the formation
//! command u of eqs. (15)/(23) the drones computed from their mocap data.
//!
//! - Only series with |e(0)| ≥ [`MIN_INITIAL_ERROR_M`] count as step responses (here all 8).
//! - Rise time: from the first time e has gone 10 % of the way from e(0) to zero to the first
//!   time it has gone 90 % (linear interpolation between samples); mean over the series.
//! - Overshoot: max over t of −e(t)·sign(e(0))/|e(0)|, in %, 0 if e never crosses zero; max
//!   over the series.
//! - Settling time: the last sample with |e| > max(5 % of |e(0)|, 2 cm); the 2 cm floor keeps
//!   mocap noise and the attitude loop's residual motion from deciding it. A series that is still
//!   outside the band in the final [`STEADY_WINDOW_S`] has not settled. Max over the series;
//!   `None` if any has not settled.
//! - Steady-state variation: total variation Σ|Δe| of the true position error, and Σ|Δu| of
//!   the command, over the last [`STEADY_WINDOW_S`] of the flight, per series, mean over all 8
//!   series. On the position it measures small high-frequency oscillation (and any remaining
//!   drift); on u it is dominated by how much the controller's rate gain amplifies the mocap
//!   noise that reaches it through the velocity estimate, plus any limit cycle.
//! - max |u|: over all drones, axes and times.

use std::fmt::Write as _;

use nalgebra::Vector2;

use crate::control::{AxisController, TABLE_I};
use crate::error::ModelError;
use crate::scenario::{
    AltitudeConfig, AttitudeConfig, ControllerConfig, ControllerLaw, DroneConfig, EstimatorConfig,
    FeedForwardConfig, FeedForwardSource, FormationConfig, MocapConfig, ReferenceConfig, Scenario,
    ScenarioConfig, SimConfig, VehicleConfig,
};
use crate::sim::Simulation;

/// The stationary point r the formation aggregates to, m.
pub const REFERENCE_POINT_M: [f64; 2] = [0.0, 0.0];

/// Centre of the start positions, m: the drones start in the formation at half scale around
/// this point, so every drone has to move 1.3–3.7 m on each axis.
pub const START_CENTRE_M: [f64; 2] = [-3.0, -2.0];

/// Scale of the start formation relative to the target one (neighbours start 1 m apart).
pub const START_SCALE: f64 = 0.5;

/// Flight length, s. Row 3 (k1 = 0.1), the slowest row that settles, does so at about 44 s;
/// 60 s leaves it settled before the steady window [55 s, 60 s] begins.
pub const DURATION_S: f64 = 60.0;

/// Final window over which steady-state oscillation is measured, s.
pub const STEADY_WINDOW_S: f64 = 5.0;

/// Settling band as a fraction of |e(0)|.
pub const SETTLING_FRACTION: f64 = 0.05;

/// Absolute floor of the settling band, m.
pub const SETTLING_FLOOR_M: f64 = 0.02;

/// Smallest |e(0)| for a drone and axis to count as a step response, m.
pub const MIN_INITIAL_ERROR_M: f64 = 0.5;

/// Seed of the mocap noise, the same for every row.
pub const SEED: u64 = 1;

/// The offsets d_i0 of Fig. 1(b), m: UAV 1 north, 2 west, 3 south, 4 east of r.
pub fn paper_offsets_m() -> [[f64; 2]; 4] {
    let s = std::f64::consts::SQRT_2;
    [[0.0, s], [-s, 0.0], [0.0, -s], [s, 0.0]]
}

/// The flight of Section IV-A (aggregation to a stationary point) with `controller` as every
/// drone's formation controller.
///
/// Four AR.Drone 2-class UAVs (default [`VehicleConfig`], [`AttitudeConfig`],
/// [`AltitudeConfig`], [`EstimatorConfig`] and 240 Hz [`MocapConfig`]), ring 1-2-3-4-1 with
/// UAV 1 the only leader and the offsets of Fig. 1(b); r fixed at [`REFERENCE_POINT_M`],
/// g = 10 m/s², Ẍ^d = 0 as in the paper's aggregation. The drones start hovering at the target
/// altitude in the formation shrunk by [`START_SCALE`] around [`START_CENTRE_M`]; the flight
/// lasts [`DURATION_S`] with mocap seed [`SEED`].
pub fn aggregation_scenario(controller: AxisController) -> Result<Scenario, ModelError> {
    let names = ["uav1", "uav2", "uav3", "uav4"];
    let altitude = AltitudeConfig::default();
    let drones = names
        .iter()
        .zip(paper_offsets_m())
        .map(|(name, d)| DroneConfig {
            name: (*name).into(),
            offset_m: d,
            initial_position_m: Some([
                START_CENTRE_M[0] + START_SCALE * d[0],
                START_CENTRE_M[1] + START_SCALE * d[1],
                altitude.target_m,
            ]),
        })
        .collect();
    let edge = |a: usize, b: usize| [names[a].to_owned(), names[b].to_owned()];
    let config = ScenarioConfig {
        name: "paper-aggregation".into(),
        description: "Section IV-A: four UAVs aggregating to a stationary point".into(),
        drones,
        formation: FormationConfig {
            leaders: vec![names[0].into()],
            edges: vec![edge(0, 1), edge(1, 2), edge(2, 3), edge(3, 0)],
        },
        // A placeholder preset for validation; the controller is replaced below so that any
        // gains, not only Table I's, can be flown.
        controller: ControllerConfig {
            law: ControllerLaw::Preset(TABLE_I[0].name.into()),
            feed_forward: FeedForwardConfig {
                source: FeedForwardSource::Zero,
                lowpass_cutoff_hz: None,
            },
        },
        attitude: AttitudeConfig::default(),
        altitude,
        vehicle: VehicleConfig {
            gravity_m_s2: 10.0,
            ..VehicleConfig::default()
        },
        reference: Some(ReferenceConfig::fixed(REFERENCE_POINT_M)),
        estimator: EstimatorConfig::default(),
        sim: SimConfig {
            duration_s: DURATION_S,
            seed: SEED,
            ..SimConfig::default()
        },
        mocap: MocapConfig {
            rate_hz: 240.0,
            ..MocapConfig::default()
        },
        faults: Vec::new(),
        drone: Default::default(),
    };
    let mut scenario = config.validate()?;
    scenario.controller = controller;
    Ok(scenario)
}

/// The series a flight produces, sampled at the mocap capture times.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct AggregationTrace {
    /// Capture times, s.
    pub time_s: Vec<f64>,
    /// True tracking error x_i − r − d_i0 (eq. 2), `[drone][axis][sample]`, m.
    pub tracking_error_m: Vec<[Vec<f64>; 2]>,
    /// Formation command u_i (eqs. 15 and 23), `[drone][axis][sample]`, m/s².
    pub command_u_m_s2: Vec<[Vec<f64>; 2]>,
}

/// Flies `scenario` to the end and keeps the tracking errors and commands.
pub fn record(scenario: Scenario) -> Result<AggregationTrace, ModelError> {
    let n = scenario.drones.len();
    let mut sim = Simulation::new(scenario)?;
    let mut trace = AggregationTrace {
        time_s: Vec::new(),
        tracking_error_m: vec![[Vec::new(), Vec::new()]; n],
        command_u_m_s2: vec![[Vec::new(), Vec::new()]; n],
    };
    while let Some(frame) = sim.next_frame() {
        trace.time_s.push(frame.mocap.capture_time_s);
        for (i, truth) in frame.truth.iter().enumerate() {
            push(&mut trace.tracking_error_m[i], &truth.tracking_error_m);
            push(&mut trace.command_u_m_s2[i], &truth.command_u_m_s2);
        }
    }
    Ok(trace)
}

fn push(series: &mut [Vec<f64>; 2], v: &Vector2<f64>) {
    series[0].push(v.x);
    series[1].push(v.y);
}

/// Step-response numbers of one drone and axis, see the [module docs](self).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxisStep {
    /// Initial error e(0), m.
    pub initial_error_m: f64,
    /// 10 %→90 % rise time, s; `None` if e never goes 90 % of the way.
    pub rise_time_s: Option<f64>,
    /// Overshoot, % of |e(0)|.
    pub overshoot_percent: f64,
    /// Last time outside the settling band, s; `None` if outside in the steady window.
    pub settling_time_s: Option<f64>,
}

impl AxisStep {
    /// Measures the step response `error_m` sampled at `time_s` (e(0) = `error_m[0]`), with the
    /// steady window starting at `steady_start_s`. `None` for an empty series.
    pub fn measure(time_s: &[f64], error_m: &[f64], steady_start_s: f64) -> Option<Self> {
        let (&e0, _) = error_m.split_first()?;
        let sign = e0.signum();
        let scale = e0.abs();
        // Progress from e(0) towards zero: 0 at the start, 1 at the target.
        let progress = |e: f64| 1.0 - e / e0;
        let crossing = |level: f64| -> Option<f64> {
            let k = error_m.iter().position(|&e| progress(e) >= level)?;
            if k == 0 {
                return time_s.first().copied();
            }
            let (p0, p1) = (progress(error_m[k - 1]), progress(error_m[k]));
            let s = if p1 > p0 {
                (level - p0) / (p1 - p0)
            } else {
                1.0
            };
            Some(time_s[k - 1] + s * (time_s[k] - time_s[k - 1]))
        };
        let rise_time_s = match (crossing(0.1), crossing(0.9)) {
            (Some(t10), Some(t90)) => Some(t90 - t10),
            _ => None,
        };
        let overshoot = error_m
            .iter()
            .map(|&e| -e * sign / scale)
            .fold(0.0, f64::max);
        let band = (SETTLING_FRACTION * scale).max(SETTLING_FLOOR_M);
        let last_outside = error_m.iter().rposition(|e| e.abs() > band);
        let settling_time_s = match last_outside {
            None => time_s.first().copied(),
            Some(k) if time_s[k] < steady_start_s => Some(time_s[k]),
            Some(_) => None,
        };
        Some(Self {
            initial_error_m: e0,
            rise_time_s,
            overshoot_percent: 100.0 * overshoot,
            settling_time_s,
        })
    }
}

/// Total variation Σ|x_{k+1} − x_k| of `x` over the samples at or after `start_s`.
pub fn total_variation(time_s: &[f64], x: &[f64], start_s: f64) -> f64 {
    let first = time_s
        .iter()
        .position(|&t| t >= start_s)
        .unwrap_or(time_s.len());
    x.get(first..).map_or(0.0, |tail| {
        tail.windows(2).map(|w| (w[1] - w[0]).abs()).sum()
    })
}

/// One row of the Section IV-A comparison: Table I's controller and what it did in simulation.
#[derive(Debug, Clone, PartialEq)]
pub struct ControllerMetrics {
    /// Row of Table I (1–6).
    pub row: u8,
    /// Preset name, e.g. `table1-4`.
    pub name: &'static str,
    /// The row's family (bounded PD, CNF, nested, added).
    pub family: &'static str,
    /// The controller flown.
    pub controller: AxisController,
    /// Mean 10 %→90 % rise time over the counted drones and axes, s; `None` if one never rises.
    pub rise_time_s: Option<f64>,
    /// Largest overshoot over the counted drones and axes, % of |e(0)|.
    pub overshoot_percent: f64,
    /// Largest settling time over the counted drones and axes, s; `None` if one never settles.
    pub settling_time_s: Option<f64>,
    /// Mean over drones and axes of the total variation of e over the steady window, m.
    pub steady_position_variation_m: f64,
    /// Mean over drones and axes of the total variation of u over the steady window, m/s².
    pub steady_command_variation_m_s2: f64,
    /// Largest |u| on any drone and axis, m/s².
    pub max_abs_command_m_s2: f64,
    /// Proposition 5's condition k1 ≥ η1·k2·M; `None` for a controller that is not CNF.
    pub prop5_holds: Option<bool>,
    /// How many drone-axis series counted as step responses (|e(0)| ≥ 0.5 m).
    pub counted_axes: usize,
}

impl ControllerMetrics {
    /// Reduces a recorded flight of `controller` to the Section IV-A numbers, measured on the
    /// tracking error of eq. (2) (see the module docs for the definitions).
    pub fn from_trace(
        row: u8,
        name: &'static str,
        family: &'static str,
        controller: AxisController,
        trace: &AggregationTrace,
    ) -> Self {
        let end_s = trace.time_s.last().copied().unwrap_or(0.0);
        let steady_start_s = end_s - STEADY_WINDOW_S;
        let steps: Vec<AxisStep> = trace
            .tracking_error_m
            .iter()
            .flat_map(|axes| axes.iter())
            .filter_map(|e| AxisStep::measure(&trace.time_s, e, steady_start_s))
            .filter(|s| s.initial_error_m.abs() >= MIN_INITIAL_ERROR_M)
            .collect();
        let rises: Option<Vec<f64>> = steps.iter().map(|s| s.rise_time_s).collect();
        let settlings: Option<Vec<f64>> = steps.iter().map(|s| s.settling_time_s).collect();
        let mean_tv = |series: &[[Vec<f64>; 2]]| {
            let tvs: Vec<f64> = series
                .iter()
                .flat_map(|axes| axes.iter())
                .map(|x| total_variation(&trace.time_s, x, steady_start_s))
                .collect();
            mean(&tvs).unwrap_or(0.0)
        };
        let max_abs_command_m_s2 = trace
            .command_u_m_s2
            .iter()
            .flat_map(|axes| axes.iter().flatten())
            .fold(0.0, |m: f64, u| m.max(u.abs()));
        Self {
            row,
            name,
            family,
            controller,
            rise_time_s: rises.as_deref().and_then(mean),
            overshoot_percent: steps
                .iter()
                .map(|s| s.overshoot_percent)
                .fold(0.0, f64::max),
            settling_time_s: settlings.and_then(|v| v.into_iter().reduce(f64::max)),
            steady_position_variation_m: mean_tv(&trace.tracking_error_m),
            steady_command_variation_m_s2: mean_tv(&trace.command_u_m_s2),
            max_abs_command_m_s2,
            prop5_holds: controller.proposition5().map(|c| c.holds()),
            counted_axes: steps.len(),
        }
    }
}

fn mean(x: &[f64]) -> Option<f64> {
    if x.is_empty() {
        None
    } else {
        Some(x.iter().sum::<f64>() / x.len() as f64)
    }
}

/// Flies Table I row `row` (1–6) in the Section IV-A scenario and measures it.
pub fn table_i_row(row: u8) -> Result<ControllerMetrics, ModelError> {
    let out_of_range = || ModelError::OutOfRange {
        key: "table_i.row".into(),
        value: f64::from(row),
        range: "1..=6".into(),
    };
    let preset = TABLE_I
        .iter()
        .find(|p| p.row == row)
        .ok_or_else(out_of_range)?;
    let controller = AxisController::table_i(row).ok_or_else(out_of_range)?;
    let trace = record(aggregation_scenario(controller)?)?;
    Ok(ControllerMetrics::from_trace(
        row,
        preset.name,
        preset.family,
        controller,
        &trace,
    ))
}

/// Section IV-A, Table I: rows 1–6 flown in the same aggregation scenario, in order.
pub fn reproduce_table_i() -> Result<Vec<ControllerMetrics>, ModelError> {
    TABLE_I.iter().map(|p| table_i_row(p.row)).collect()
}

/// The gains of a controller as `M=… k1=… …`.
pub fn gains_text(controller: &AxisController) -> String {
    match *controller {
        AxisController::BoundedPd { m, k1, k2 } => format!("M={m} k1={k1} k2={k2}"),
        AxisController::Cnf {
            m,
            k1,
            k2,
            eta1,
            eta2,
        } => {
            format!("M={m} k1={k1} k2={k2} η1={eta1} η2={eta2}")
        }
        AxisController::Nested {
            m,
            k1,
            k2,
            inner_gain,
            rate_gain,
        } => {
            format!("M={m} k1={k1} k2={k2} a={inner_gain} b={rate_gain}")
        }
        AxisController::Added {
            m,
            k1,
            k2,
            rate_gain,
        } => format!("M={m} k1={k1} k2={k2} c={rate_gain}"),
    }
}

/// One row of [`format_table`]: the controller, its gains and its metrics as text.
fn table_cells(r: &ControllerMetrics) -> [String; 10] {
    let opt = |x: Option<f64>, digits: usize| {
        x.map_or_else(|| "—".to_owned(), |v| format!("{v:.digits$}"))
    };
    [
        r.row.to_string(),
        r.family.to_owned(),
        gains_text(&r.controller),
        opt(r.rise_time_s, 2),
        format!("{:.1}", r.overshoot_percent),
        opt(r.settling_time_s, 2),
        format!("{:.4}", r.steady_position_variation_m),
        format!("{:.3}", r.steady_command_variation_m_s2),
        format!("{:.2}", r.max_abs_command_m_s2),
        match r.prop5_holds {
            Some(true) => "holds".to_owned(),
            Some(false) => "violated".to_owned(),
            None => "n/a".to_owned(),
        },
    ]
}

/// The legend under [`format_table`]: how each metric is measured.
fn write_legend(out: &mut String) {
    let _ = writeln!(
        out,
        "Measured on the true tracking error x_i − r − d_i0 of 4 drones × 2 axes; {DURATION_S} s \
         flight, mocap 240 Hz."
    );
    let _ = writeln!(
        out,
        "rise: mean 10→90 % time; overshoot: max; settling: max, last exit from max({:.0} % |e0|, \
         {:.0} cm), — = not settled {STEADY_WINDOW_S} s before the end.",
        100.0 * SETTLING_FRACTION,
        100.0 * SETTLING_FLOOR_M,
    );
    let _ = writeln!(
        out,
        "TV: total variation over the last {STEADY_WINDOW_S} s, mean per drone and axis; \
         Prop. 5: k1 ≥ η1·k2·M (CNF only)."
    );
}

/// A plain-text table of `rows`, one line per controller, with units in the header and a short
/// legend of the metric definitions below.
pub fn format_table(rows: &[ControllerMetrics]) -> String {
    let header = [
        "No.",
        "family",
        "gains",
        "rise [s]",
        "overshoot [%]",
        "settling [s]",
        "pos. TV [m]",
        "u TV [m/s²]",
        "max|u| [m/s²]",
        "Prop. 5",
    ];
    let cells: Vec<[String; 10]> = rows.iter().map(table_cells).collect();
    let mut widths = header.map(|h| h.chars().count());
    for row in &cells {
        for (w, c) in widths.iter_mut().zip(row) {
            *w = (*w).max(c.chars().count());
        }
    }
    // Text columns (family, gains) left-aligned, numbers right-aligned.
    let line = |items: &[&str]| {
        let mut s = String::new();
        for (k, (item, w)) in items.iter().zip(widths).enumerate() {
            if k > 0 {
                s.push_str("  ");
            }
            if k == 1 || k == 2 {
                let _ = write!(s, "{item:<w$}");
            } else {
                let _ = write!(s, "{item:>w$}");
            }
        }
        s.trim_end().to_owned()
    };
    let mut out = line(&header);
    out.push('\n');
    let rule_len = widths.iter().sum::<usize>() + 2 * (widths.len() - 1);
    out.push_str(&"-".repeat(rule_len));
    out.push('\n');
    for row in &cells {
        let items: Vec<&str> = row.iter().map(String::as_str).collect();
        out.push_str(&line(&items));
        out.push('\n');
    }
    write_legend(&mut out);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn axis_step_of_a_known_curve() {
        // e(t) = 2 (1 − t/10) for t ≤ 10 then −0.2 (10 % overshoot) until t = 12, then 0.
        let time: Vec<f64> = (0..=200).map(|k| f64::from(k) * 0.1).collect();
        let error: Vec<f64> = time
            .iter()
            .map(|&t| {
                if t <= 10.0 {
                    2.0 * (1.0 - t / 10.0)
                } else if t < 12.0 {
                    -0.2
                } else {
                    0.0
                }
            })
            .collect();
        let s = AxisStep::measure(&time, &error, 15.0).unwrap();
        assert!((s.rise_time_s.unwrap() - 8.0).abs() < 1e-9, "{s:?}");
        assert!((s.overshoot_percent - 10.0).abs() < 1e-9);
        // Band 0.1 m: last outside is the −0.2 plateau at t = 11.9 s.
        assert!((s.settling_time_s.unwrap() - 11.9).abs() < 1e-9);
        // Not settled before a steady window that starts at 11 s.
        assert!(
            AxisStep::measure(&time, &error, 11.0)
                .unwrap()
                .settling_time_s
                .is_none()
        );
    }

    #[test]
    fn total_variation_counts_only_the_window() {
        let time = [0.0, 1.0, 2.0, 3.0, 4.0];
        let x = [5.0, 0.0, 1.0, -1.0, 0.0];
        assert!((total_variation(&time, &x, 2.0) - 3.0).abs() < 1e-12);
        assert!((total_variation(&time, &x, 0.0) - 9.0).abs() < 1e-12);
        assert!(total_variation(&time, &x, 10.0).abs() < 1e-12);
    }

    #[test]
    fn scenario_is_the_papers_formation() {
        let s = aggregation_scenario(AxisController::table_i(4).unwrap()).unwrap();
        assert_eq!(s.drones.len(), 4);
        assert_eq!(s.graph, crate::graph::FormationGraph::paper_ring());
        assert!((s.vehicle.gravity_m_s2 - 10.0).abs() < 1e-15);
        assert_eq!(s.feed_forward, crate::feedforward::FeedForward::Zero);
        assert_eq!(s.controller, AxisController::table_i(4).unwrap());
        for d in &s.drones {
            let e0 = d.initial_position_m.xy() - d.offset_m;
            assert!(e0.x.abs() > 1.0 && e0.y.abs() > 1.0, "{}: {e0:?}", d.name);
        }
    }

    #[test]
    fn unknown_row_is_an_error() {
        assert!(matches!(table_i_row(7), Err(ModelError::OutOfRange { .. })));
    }
}
