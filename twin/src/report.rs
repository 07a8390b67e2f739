//! The replay summary: per-drone residual statistics, events and formation error, as a
//! terminal table ([`terminal_table`]), a JSON report ([`Report`], built by [`ReportSink`])
//! and a JUnit file for CI ([`junit_xml`]).
//!
//! Memory is bounded whatever the flight length: percentiles come from a fine histogram of
//! |residual| (0.01° bins), everything else from running sums.

mod judging;
mod junit;
mod sink;
mod stats;
mod text;

use serde::Serialize;

pub use judging::NotJudgedSpan;
pub use junit::junit_xml;
pub use sink::ReportSink;
pub use text::terminal_table;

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
    /// For a deviation: what it most likely is (see `crate::diagnosis`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub diagnosis: Option<crate::diagnosis::Diagnosis>,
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
