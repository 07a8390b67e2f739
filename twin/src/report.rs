//! The replay summary: per-drone residual statistics, events and formation error, as a
//! terminal table, a JSON report and a JUnit file for CI.
//!
//! Memory is bounded whatever the flight length: percentiles come from a fine histogram of
//! |residual| (0.01° bins), everything else from running sums.

mod judging;

use std::fmt::Write as _;

use serde::Serialize;

use quadtwin_model::attitude::wrap_angle;

use crate::engine::{Axis, OnboardSample, TwinEvent, TwinFrame, TwinSetup, TwinSink};
pub use judging::NotJudgedSpan;

/// Histogram bin width of |residual|, degrees.
const BIN_DEG: f64 = 0.01;
/// Residuals at or above this land in the last bin, degrees.
const MAX_DEG: f64 = 90.0;

/// Running statistics of one |residual| series.
#[derive(Debug, Clone)]
struct ResidualStats {
    count: u64,
    sum_sq: f64,
    max_abs_deg: f64,
    bins: Vec<u32>,
}

impl Default for ResidualStats {
    fn default() -> Self {
        Self {
            count: 0,
            sum_sq: 0.0,
            max_abs_deg: 0.0,
            bins: vec![0; (MAX_DEG / BIN_DEG) as usize + 1],
        }
    }
}

impl ResidualStats {
    fn add(&mut self, residual_rad: f64) {
        let deg = residual_rad.to_degrees().abs();
        self.count += 1;
        self.sum_sq += deg * deg;
        self.max_abs_deg = self.max_abs_deg.max(deg);
        let bin = ((deg / BIN_DEG) as usize).min(self.bins.len() - 1);
        self.bins[bin] += 1;
    }

    fn rms_deg(&self) -> f64 {
        if self.count == 0 {
            0.0
        } else {
            (self.sum_sq / self.count as f64).sqrt()
        }
    }

    /// The `q` quantile of |residual| (upper edge of its bin), degrees.
    fn quantile_deg(&self, q: f64) -> f64 {
        let target = (q * self.count as f64).ceil() as u64;
        let mut seen = 0u64;
        for (i, &c) in self.bins.iter().enumerate() {
            seen += u64::from(c);
            if seen >= target.max(1) {
                return ((i + 1) as f64 * BIN_DEG).min(self.max_abs_deg);
            }
        }
        self.max_abs_deg
    }
}

/// Per-drone running totals.
#[derive(Debug, Clone, Default)]
struct DroneTotals {
    roll: ResidualStats,
    pitch: ResidualStats,
    formation_sum_sq: f64,
    formation_max_m: f64,
    frames: u64,
    measured: u64,
    setpoint: SetpointTotals,
    judging: judging::JudgingTotals,
}

/// Running sums of onboard set-point − twin desired.
#[derive(Debug, Clone, Default)]
struct SetpointTotals {
    samples: u64,
    unpaired: u64,
    sum_sq_deg2: [f64; 2],
    max_abs_deg: f64,
}

/// How the drone's own attitude set-point (its onboard channel) agrees with the twin's desired
/// attitude (eq. 12) in force at the same time: a direct check that the twin re-runs the
/// drone's controllers faithfully.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SetpointAgreement {
    /// Set-point samples paired with a twin frame.
    pub samples: u64,
    /// Set-point samples without a twin frame in force (before the first set-point reached
    /// the drone).
    pub unpaired: u64,
    /// RMS of onboard − twin, roll, degrees.
    pub roll_rms_deg: f64,
    /// RMS of onboard − twin, pitch, degrees.
    pub pitch_rms_deg: f64,
    /// Largest |onboard − twin| of roll or pitch, degrees.
    pub max_deg: f64,
}

/// Statistics of one residual series, degrees.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ResidualSummary {
    /// RMS of the residual.
    pub rms_deg: f64,
    /// 99th percentile of |residual|.
    pub p99_deg: f64,
    /// Largest |residual|.
    pub max_deg: f64,
}

/// One drone's part of the report.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DroneReport {
    /// Drone name.
    pub name: String,
    /// Frames seen.
    pub frames: u64,
    /// Frames with a valid measurement.
    pub measured_frames: u64,
    /// Roll residual.
    pub roll: ResidualSummary,
    /// Pitch residual.
    pub pitch: ResidualSummary,
    /// RMS of |e_i| (eq. 5), m.
    pub formation_error_rms_m: f64,
    /// Largest |e_i|, m.
    pub formation_error_max_m: f64,
    /// Deviation events of this drone.
    pub deviations: u64,
    /// Mocap events of this drone.
    pub mocap_events: u64,
    /// Disturbance events of this drone.
    pub disturbances: u64,
    /// Onboard set-point against the twin's desired attitude, when the recording has the
    /// drone's set-point channel.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub onboard_setpoint: Option<SetpointAgreement>,
    /// Flight time of the first frame whose residuals were judged, s (`null`: never judged).
    pub judged_from_s: Option<f64>,
    /// The intervals the drone was not judged: joining, and input gaps until re-convergence.
    pub not_judged: Vec<NotJudgedSpan>,
}

/// An event in the report, degrees and newtons at the edge.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EventReport {
    /// `deviation`, `mocap` or `disturbance`.
    pub kind: String,
    /// Drone name.
    pub drone: String,
    /// `roll`/`pitch` for deviations, the issue for mocap events.
    pub detail: Option<String>,
    /// Start, s.
    pub start_s: f64,
    /// End, s.
    pub end_s: f64,
    /// Deviation peak (measured − predicted), degrees.
    pub peak_deg: Option<f64>,
    /// Disturbance peak force, N (world frame).
    pub peak_force_n: Option<[f64; 3]>,
    /// The event in words.
    pub text: String,
}

/// The whole report (`--report report.json`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Report {
    /// The input recording.
    pub input: String,
    /// Flight length, s.
    pub duration_s: f64,
    /// Frames replayed.
    pub frames: u64,
    /// Deviation threshold, degrees.
    pub threshold_deg: f64,
    /// Per drone.
    pub drones: Vec<DroneReport>,
    /// Every event, in the order they ended.
    pub events: Vec<EventReport>,
    /// Counted skips of the input (reason → count).
    pub input_skips: std::collections::BTreeMap<String, u64>,
    /// Configured drones without a pose in the recording, left out of the twin
    /// (`--allow-missing-drones`).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub missing_drones: Vec<String>,
    /// A rosbag2 bag's own description (its `metadata.yaml`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub recording: Option<crate::flight_input::RecordingInfo>,
    /// For `quadtwin live`: what the session received, dropped and measured.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub live: Option<crate::live::LiveSessionReport>,
    /// For `quadtwin replay`: how much of the recording was read (`complete` or `partial`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub input_read: Option<crate::input_status::InputRead>,
    /// The estimated start of the reference (`reference.start = "auto"`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reference_alignment: Option<crate::align::AlignmentReport>,
}

impl Report {
    /// Number of deviation events.
    pub fn deviation_count(&self) -> u64 {
        self.drones.iter().map(|d| d.deviations).sum()
    }
}

/// A [`TwinSink`] that builds the [`Report`].
#[derive(Debug, Default)]
pub struct ReportSink {
    input: String,
    setup: Option<TwinSetup>,
    drones: Vec<DroneTotals>,
    events: Vec<TwinEvent>,
    frames: u64,
    duration_s: f64,
}

impl ReportSink {
    /// A report of the replay of `input`.
    pub fn new(input: impl Into<String>) -> Self {
        Self {
            input: input.into(),
            ..Default::default()
        }
    }

    /// The report so far (complete after `finish`); `input_skips` is filled by the caller.
    pub fn report(&self) -> Report {
        let names = self
            .setup
            .as_ref()
            .map(|s| s.drones.clone())
            .unwrap_or_default();
        let summary = |s: &ResidualStats| ResidualSummary {
            rms_deg: s.rms_deg(),
            p99_deg: s.quantile_deg(0.99),
            max_deg: s.max_abs_deg,
        };
        let count = |i: usize, kind: &str| {
            self.events
                .iter()
                .filter(|e| e.drone() == i && e.kind() == kind)
                .count() as u64
        };
        let drones = self
            .drones
            .iter()
            .enumerate()
            .map(|(i, d)| DroneReport {
                name: names.get(i).cloned().unwrap_or_default(),
                frames: d.frames,
                measured_frames: d.measured,
                roll: summary(&d.roll),
                pitch: summary(&d.pitch),
                formation_error_rms_m: if d.frames == 0 {
                    0.0
                } else {
                    (d.formation_sum_sq / d.frames as f64).sqrt()
                },
                formation_error_max_m: d.formation_max_m,
                deviations: count(i, "deviation"),
                mocap_events: count(i, "mocap"),
                disturbances: count(i, "disturbance"),
                onboard_setpoint: d.setpoint.agreement(),
                judged_from_s: d.judging.judged_from_s(),
                not_judged: d.judging.spans(self.duration_s, &names),
            })
            .collect();
        let events = self
            .events
            .iter()
            .map(|e| {
                let drone = names.get(e.drone()).cloned().unwrap_or_default();
                let text = e.describe(&names);
                match e {
                    TwinEvent::Deviation {
                        axis,
                        start_s,
                        end_s,
                        peak_rad,
                        ..
                    } => EventReport {
                        kind: e.kind().into(),
                        drone,
                        detail: Some(axis.name().into()),
                        start_s: *start_s,
                        end_s: *end_s,
                        peak_deg: Some(peak_rad.to_degrees()),
                        peak_force_n: None,
                        text,
                    },
                    TwinEvent::Mocap {
                        issue,
                        start_s,
                        end_s,
                        ..
                    } => EventReport {
                        kind: e.kind().into(),
                        drone,
                        detail: Some(issue.name().into()),
                        start_s: *start_s,
                        end_s: *end_s,
                        peak_deg: None,
                        peak_force_n: None,
                        text,
                    },
                    TwinEvent::Disturbance {
                        start_s,
                        end_s,
                        peak_force_n,
                        ..
                    } => EventReport {
                        kind: e.kind().into(),
                        drone,
                        detail: None,
                        start_s: *start_s,
                        end_s: *end_s,
                        peak_deg: None,
                        peak_force_n: Some([peak_force_n.x, peak_force_n.y, peak_force_n.z]),
                        text,
                    },
                }
            })
            .collect();
        Report {
            input: self.input.clone(),
            duration_s: self.duration_s,
            frames: self.frames,
            threshold_deg: self
                .setup
                .as_ref()
                .map_or(0.0, |s| s.threshold_rad.to_degrees()),
            drones,
            events,
            input_skips: Default::default(),
            missing_drones: Vec::new(),
            recording: None,
            live: None,
            input_read: None,
            reference_alignment: None,
        }
    }
}

impl TwinSink for ReportSink {
    fn setup(&mut self, setup: &TwinSetup) -> anyhow::Result<()> {
        self.drones = vec![DroneTotals::default(); setup.drones.len()];
        self.setup = Some(setup.clone());
        Ok(())
    }

    fn frame(&mut self, frame: &TwinFrame) -> anyhow::Result<()> {
        self.frames += 1;
        self.duration_s = frame.time_s;
        for (totals, d) in self.drones.iter_mut().zip(&frame.drones) {
            totals.frames += 1;
            let e = d.formation_error_m.norm();
            totals.formation_sum_sq += e * e;
            totals.formation_max_m = totals.formation_max_m.max(e);
            totals.judging.frame(frame.time_s, d.judgement);
            if d.measured {
                totals.measured += 1;
                totals.roll.add(d.residual_rad.x);
                totals.pitch.add(d.residual_rad.y);
            }
        }
        Ok(())
    }

    fn event(&mut self, event: &TwinEvent) -> anyhow::Result<()> {
        self.events.push(event.clone());
        Ok(())
    }

    fn finish(&mut self) -> anyhow::Result<()> {
        Ok(())
    }

    fn onboard(&mut self, sample: &OnboardSample) -> anyhow::Result<()> {
        if sample.kind != quadtwin_ingest::OnboardKind::Setpoint {
            return Ok(());
        }
        let Some(totals) = self.drones.get_mut(sample.drone) else {
            return Ok(());
        };
        let s = &mut totals.setpoint;
        match sample.twin_desired_rpy_rad {
            Some(twin) => {
                let roll = wrap_angle(sample.rpy_rad.x - twin.x).to_degrees();
                let pitch = wrap_angle(sample.rpy_rad.y - twin.y).to_degrees();
                s.samples += 1;
                s.sum_sq_deg2[0] += roll * roll;
                s.sum_sq_deg2[1] += pitch * pitch;
                s.max_abs_deg = s.max_abs_deg.max(roll.abs()).max(pitch.abs());
            }
            None => s.unpaired += 1,
        }
        Ok(())
    }
}

impl SetpointTotals {
    fn agreement(&self) -> Option<SetpointAgreement> {
        if self.samples == 0 && self.unpaired == 0 {
            return None;
        }
        let rms = |sum: f64| {
            if self.samples == 0 {
                0.0
            } else {
                (sum / self.samples as f64).sqrt()
            }
        };
        Some(SetpointAgreement {
            samples: self.samples,
            unpaired: self.unpaired,
            roll_rms_deg: rms(self.sum_sq_deg2[0]),
            pitch_rms_deg: rms(self.sum_sq_deg2[1]),
            max_deg: self.max_abs_deg,
        })
    }
}

/// The terminal summary: one line per drone, then the events.
pub fn terminal_table(report: &Report) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "{} frames, {:.1} s; pitch/roll threshold {:.2}°",
        report.frames, report.duration_s, report.threshold_deg
    );
    if let Some(a) = &report.reference_alignment {
        let _ = writeln!(
            out,
            "reference start (auto): {:.4} s after the first frame ± {:.1} ms (leaders moved at \
             {:.2} s; {} samples, reference error {:.3} m rms)",
            a.offset_s,
            a.sigma_s * 1e3,
            a.onset_s,
            a.samples,
            a.rms_error_m
        );
    }
    let _ = writeln!(
        out,
        "{:<8} {:>22} {:>22} {:>14} {:>5} {:>5} {:>5}",
        "drone",
        "roll rms/p99/max [°]",
        "pitch rms/p99/max [°]",
        "|e| rms/max [m]",
        "dev",
        "mocap",
        "dist"
    );
    for d in &report.drones {
        let _ = writeln!(
            out,
            "{:<8} {:>6.2} {:>6.2} {:>8.2} {:>6.2} {:>6.2} {:>8.2} {:>6.3}/{:<7.3} {:>5} {:>5} {:>5}",
            d.name,
            d.roll.rms_deg,
            d.roll.p99_deg,
            d.roll.max_deg,
            d.pitch.rms_deg,
            d.pitch.p99_deg,
            d.pitch.max_deg,
            d.formation_error_rms_m,
            d.formation_error_max_m,
            d.deviations,
            d.mocap_events,
            d.disturbances
        );
    }
    for d in &report.drones {
        if let Some(a) = &d.onboard_setpoint {
            let _ = writeln!(
                out,
                "  onboard set-point − twin desired, {}: roll {:.3}° rms, pitch {:.3}° rms, max {:.3}° ({} samples{})",
                d.name,
                a.roll_rms_deg,
                a.pitch_rms_deg,
                a.max_deg,
                a.samples,
                if a.unpaired > 0 {
                    format!(", {} before the first twin set-point", a.unpaired)
                } else {
                    String::new()
                }
            );
        }
    }
    for d in &report.drones {
        let _ = writeln!(
            out,
            "  [judging] {}",
            judging::describe(&d.name, d.judged_from_s, &d.not_judged)
        );
    }
    // Dropouts can be many short gaps: counted per drone, the rest listed in time order.
    let mut events: Vec<&EventReport> = report
        .events
        .iter()
        .filter(|e| e.detail.as_deref() != Some("dropout"))
        .collect();
    events.sort_by(|a, b| a.start_s.total_cmp(&b.start_s));
    for d in &report.drones {
        let dropouts: Vec<&EventReport> = report
            .events
            .iter()
            .filter(|e| e.drone == d.name && e.detail.as_deref() == Some("dropout"))
            .collect();
        if let (Some(first), Some(last)) = (dropouts.first(), dropouts.last()) {
            let _ = writeln!(
                out,
                "  [mocap] {}: {} dropout(s) between {:.2} s and {:.2} s (all in --report)",
                d.name,
                dropouts.len(),
                first.start_s,
                last.end_s
            );
        }
    }
    for e in events {
        let level = match e.kind.as_str() {
            "deviation" => "DEVIATION",
            "disturbance" => "DISTURBANCE",
            _ => "mocap",
        };
        let _ = writeln!(out, "  [{level}] {}", e.text);
    }
    for (reason, n) in &report.input_skips {
        let _ = writeln!(out, "  input: skipped {n} × {reason}");
    }
    write_input_notes(&mut out, report);
    out
}

/// The missing drones and the bag's own description, under the table.
fn write_input_notes(out: &mut String, report: &Report) {
    for drone in &report.missing_drones {
        let _ = writeln!(
            out,
            "  input: {drone} has no pose in the recording: left out of the twin \
             (--allow-missing-drones), its neighbours' formation errors computed without it"
        );
    }
    if let Some(bag) = &report.recording {
        let _ = writeln!(
            out,
            "  recording: rosbag2 v{} {} bag, {} file(s){}, {} messages over {:.1} s",
            bag.rosbag2_version,
            bag.storage,
            bag.files.len(),
            if bag.compression.is_empty() {
                String::new()
            } else {
                format!(" ({} compression)", bag.compression)
            },
            bag.message_count,
            bag.duration_s
        );
        for t in &bag.topics {
            let _ = writeln!(
                out,
                "    {} ({}): {} messages",
                t.name, t.message_type, t.message_count
            );
        }
    }
}

/// A JUnit XML file for CI: one test case per drone and angle (fails on a deviation event)
/// and one per drone for external disturbances.
pub fn junit_xml(report: &Report) -> String {
    let mut cases = String::new();
    let mut failures = 0;
    let mut tests = 0;
    for d in &report.drones {
        for (axis, summary) in [(Axis::Roll, &d.roll), (Axis::Pitch, &d.pitch)] {
            tests += 1;
            let failing: Vec<&EventReport> = report
                .events
                .iter()
                .filter(|e| {
                    e.kind == "deviation"
                        && e.drone == d.name
                        && e.detail.as_deref() == Some(axis.name())
                })
                .collect();
            let name = format!("{} {} follows the twin", d.name, axis.name());
            let _ = write!(
                cases,
                "    <testcase classname=\"quadtwin.deviation\" name=\"{}\" time=\"0\">",
                xml_escape(&name)
            );
            if d.judged_from_s.is_none() {
                let _ = write!(
                    cases,
                    "<skipped message=\"never judged: the twin did not converge\"/>"
                );
            } else if !failing.is_empty() {
                failures += 1;
                let text: Vec<String> = failing.iter().map(|e| e.text.clone()).collect();
                let _ = write!(
                    cases,
                    "<failure message=\"{} deviation event(s), residual max {:.2}°\">{}</failure>",
                    failing.len(),
                    summary.max_deg,
                    xml_escape(&text.join("\n"))
                );
            }
            cases.push_str("</testcase>\n");
        }
        tests += 1;
        let pushes: Vec<&EventReport> = report
            .events
            .iter()
            .filter(|e| e.kind == "disturbance" && e.drone == d.name)
            .collect();
        let name = format!("{} free of external forces", d.name);
        let _ = write!(
            cases,
            "    <testcase classname=\"quadtwin.disturbance\" name=\"{}\" time=\"0\">",
            xml_escape(&name)
        );
        if !pushes.is_empty() {
            failures += 1;
            let text: Vec<String> = pushes.iter().map(|e| e.text.clone()).collect();
            let _ = write!(
                cases,
                "<failure message=\"{} disturbance event(s)\">{}</failure>",
                pushes.len(),
                xml_escape(&text.join("\n"))
            );
        }
        cases.push_str("</testcase>\n");
    }
    for drone in &report.missing_drones {
        tests += 1;
        let _ = writeln!(
            cases,
            "    <testcase classname=\"quadtwin.input\" name=\"{} has poses\" time=\"0\"><skipped \
             message=\"no pose in the recording: left out of the twin (--allow-missing-drones)\"/></testcase>",
            xml_escape(drone)
        );
    }
    let mocap: Vec<String> = report
        .events
        .iter()
        .filter(|e| e.kind == "mocap")
        .map(|e| e.text.clone())
        .chain(
            report
                .drones
                .iter()
                .map(|d| judging::describe(&d.name, d.judged_from_s, &d.not_judged)),
        )
        .collect();
    format!(
        "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<testsuites>\n  <testsuite name=\"quadtwin replay {}\" tests=\"{tests}\" failures=\"{failures}\" errors=\"0\" time=\"{:.3}\">\n{cases}    <system-out>{}</system-out>\n  </testsuite>\n</testsuites>\n",
        xml_escape(&report.input),
        report.duration_s,
        xml_escape(&mocap.join("\n"))
    )
}

fn xml_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}
