//! What the lockstep twin produces, frame by frame, for the sinks (Rerun, reports).
//!
//! The engine pushes each frame and each event to a [`TwinSink`] as it goes, so that a sink can
//! batch (Rerun's columnar `send_columns`) or summarize (the report) without the engine holding
//! the whole flight in memory.

use nalgebra::{Point3, UnitQuaternion, Vector2, Vector3};

/// Static facts of a replay, sent once before the first frame.
#[derive(Debug, Clone, PartialEq)]
pub struct TwinSetup {
    /// Drone names, in engine order.
    pub drones: Vec<String>,
    /// Undirected formation edges `(a, b)` with `a < b`, indices into `drones`.
    pub edges: Vec<(usize, usize)>,
    /// Leaders' indices.
    pub leaders: Vec<usize>,
    /// Pitch/roll deviation threshold, rad.
    pub threshold_rad: f64,
    /// The formation config as TOML text (for a text document in the viewer).
    pub config_toml: String,
    /// A plain-text report of G, its eigenvalues, λmin and Proposition 5.
    pub formation_report: String,
    /// Wall-clock time of flight time 0 in the recording's clock, ns.
    pub epoch_ns: u64,
}

/// One drone at one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DroneFrame {
    /// Whether a valid measurement of this drone arrived in this frame (false: dropout,
    /// tracking loss or rejected glitch; the other fields then hold the twin's last values).
    pub measured: bool,
    /// Measured position, world frame (Z up), m.
    pub position_in_world_m: Point3<f64>,
    /// Measured attitude, body to world.
    pub world_from_body: UnitQuaternion<f64>,
    /// Velocity estimate from the positions, m/s.
    pub velocity_m_s: Vector3<f64>,
    /// Measured (roll, pitch, yaw), rad.
    pub measured_rpy_rad: Vector3<f64>,
    /// The twin's predicted (roll, pitch, yaw), rad.
    pub predicted_rpy_rad: Vector3<f64>,
    /// The attitude set-point the drone's controllers command (eq. 12), rad.
    pub desired_rpy_rad: Vector3<f64>,
    /// Residual measured − predicted, (roll, pitch), rad.
    pub residual_rad: Vector2<f64>,
    /// Formation error e_i (eq. 5), m.
    pub formation_error_m: Vector2<f64>,
    /// Formation controller output u (eqs. 15, 23), m/s².
    pub command_u_m_s2: Vector2<f64>,
    /// The drone's slot r(t) + d_i0 at its altitude set-point, m.
    pub slot_m: Vector3<f64>,
    /// Estimated external force (measured − modelled acceleration, times mass), world frame, N.
    pub disturbance_force_n: Vector3<f64>,
    /// The same estimate's part along body z, N (what the thrust model misses: −Δm g for a
    /// payload of Δm, −the clamped thrust for saturated rotors).
    pub disturbance_along_body_z_n: f64,
    /// Whether the drone's residuals were judged at this frame (see `engine::judging`).
    pub judgement: Judgement,
}

/// Whether a drone's residuals are judged: only once the twin's prediction no longer depends
/// on its initial state, and not while its inputs are missing.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum Judgement {
    /// Residuals are compared with the threshold.
    #[default]
    Judged,
    /// Residuals are not judged (no deviation or disturbance can start).
    NotJudged {
        /// Flight time from which the drone is not judged, s (the start of the gap for an input
        /// gap, found only once the gap has lasted the stale-input time).
        since_s: f64,
        /// Why.
        reason: NotJudgedReason,
    },
}

impl Judgement {
    /// Whether residuals are judged.
    pub fn is_judged(self) -> bool {
        matches!(self, Self::Judged)
    }
}

/// Why a drone is not judged.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum NotJudgedReason {
    /// The twin has just started (or the drone was first seen): its prediction still depends
    /// on its initial state.
    Joining,
    /// The input of drone `drone` (itself or one whose state reaches its commands) was missing
    /// longer than the stale-input time; then the twin re-converges.
    InputGap {
        /// The drone whose input was missing.
        drone: usize,
    },
}

impl NotJudgedReason {
    /// `"joining"` or `"input-gap"`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Joining => "joining",
            Self::InputGap { .. } => "input-gap",
        }
    }
}

/// One frame of the twin: every drone at one measurement time.
#[derive(Debug, Clone, PartialEq)]
pub struct TwinFrame {
    /// Flight time from the first message, s.
    pub time_s: f64,
    /// Recording time of the frame, ns (the chosen time source).
    pub log_time_ns: u64,
    /// The reference r(t), m (z at the altitude set-point).
    pub reference_m: Vector3<f64>,
    /// Per drone, in [`TwinSetup::drones`] order.
    pub drones: Vec<DroneFrame>,
    /// Distance between the two drones of each edge, in [`TwinSetup::edges`] order, m.
    pub edge_distances_m: Vec<f64>,
    /// Desired distance |d_ij| of each edge, m.
    pub edge_desired_distances_m: Vec<f64>,
}

/// One onboard attitude sample of a drone, as the recording carries it (optional channels,
/// see `quadtwin_ingest::onboard`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OnboardSample {
    /// Drone index.
    pub drone: usize,
    /// Estimate or set-point.
    pub kind: quadtwin_ingest::OnboardKind,
    /// Flight time of the sample (its stamp, on the replay's time source), s.
    pub time_s: f64,
    /// (roll, pitch, yaw), rad.
    pub rpy_rad: Vector3<f64>,
    /// For a set-point: the twin's desired attitude (eq. 12) in force at the drone at that time
    /// — that of the last frame whose `capture + latency_s` is not later — if there is one.
    pub twin_desired_rpy_rad: Option<Vector3<f64>>,
}

/// A pitch or roll axis.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Axis {
    /// Roll φ.
    Roll,
    /// Pitch θ.
    Pitch,
}

impl Axis {
    /// `"roll"` or `"pitch"`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Roll => "roll",
            Self::Pitch => "pitch",
        }
    }
}

/// What the mocap system got wrong.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum MocapIssue {
    /// A physically impossible jump of the position, rejected.
    Glitch,
    /// Missing frames (a gap over the dropout limit).
    Dropout,
    /// No measurement for longer than the tracking-loss limit.
    TrackingLoss,
}

impl MocapIssue {
    /// `"glitch"`, `"dropout"` or `"tracking-loss"`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Glitch => "glitch",
            Self::Dropout => "dropout",
            Self::TrackingLoss => "tracking-loss",
        }
    }
}

/// Something the twin noticed, with its time span.
#[derive(Debug, Clone, PartialEq)]
pub enum TwinEvent {
    /// |measured − predicted| of pitch or roll stayed over the threshold for the persistence
    /// time: the drone does not behave like its model.
    Deviation {
        /// Drone index.
        drone: usize,
        /// Which angle.
        axis: Axis,
        /// Flight time the residual first crossed the threshold, s.
        start_s: f64,
        /// Flight time it fell back under the release level, s (end of flight if it did not).
        end_s: f64,
        /// Signed residual of largest magnitude, rad.
        peak_rad: f64,
    },
    /// The measurements themselves are wrong or missing.
    Mocap {
        /// Drone index.
        drone: usize,
        /// What happened.
        issue: MocapIssue,
        /// Start, s.
        start_s: f64,
        /// End, s.
        end_s: f64,
    },
    /// An external force pushed the drone while its attitude loop tracked its set-point.
    Disturbance {
        /// Drone index.
        drone: usize,
        /// Start, s.
        start_s: f64,
        /// End, s.
        end_s: f64,
        /// Estimated force at its peak, world frame, N.
        peak_force_n: Vector3<f64>,
    },
}

impl TwinEvent {
    /// The drone the event concerns.
    pub fn drone(&self) -> usize {
        match self {
            Self::Deviation { drone, .. }
            | Self::Mocap { drone, .. }
            | Self::Disturbance { drone, .. } => *drone,
        }
    }

    /// Start time, s.
    pub fn start_s(&self) -> f64 {
        match self {
            Self::Deviation { start_s, .. }
            | Self::Mocap { start_s, .. }
            | Self::Disturbance { start_s, .. } => *start_s,
        }
    }

    /// `"deviation"`, `"mocap"` or `"disturbance"`.
    pub fn kind(&self) -> &'static str {
        match self {
            Self::Deviation { .. } => "deviation",
            Self::Mocap { .. } => "mocap",
            Self::Disturbance { .. } => "disturbance",
        }
    }

    /// One line for logs and the terminal, with degrees at the edge.
    pub fn describe(&self, drones: &[String]) -> String {
        let name = drones.get(self.drone()).map_or("?", String::as_str);
        match self {
            Self::Deviation {
                axis,
                start_s,
                end_s,
                peak_rad,
                ..
            } => format!(
                "{name}: {} deviation from {start_s:.2} s to {end_s:.2} s, peak {:+.1}° (measured − predicted)",
                axis.name(),
                peak_rad.to_degrees()
            ),
            Self::Mocap {
                issue,
                start_s,
                end_s,
                ..
            } => {
                format!(
                    "{name}: mocap {} from {start_s:.3} s to {end_s:.3} s",
                    issue.name()
                )
            }
            Self::Disturbance {
                start_s,
                end_s,
                peak_force_n,
                ..
            } => format!(
                "{name}: external force from {start_s:.2} s to {end_s:.2} s, peak {:.2} N towards ({:+.2}, {:+.2}, {:+.2})",
                peak_force_n.norm(),
                peak_force_n.x / peak_force_n.norm().max(1e-12),
                peak_force_n.y / peak_force_n.norm().max(1e-12),
                peak_force_n.z / peak_force_n.norm().max(1e-12)
            ),
        }
    }
}

/// An event under way: past its persistence time (or, for mocap, a gap or glitch still
/// running), not ended yet. What a live monitor shows as an active alert; the [`TwinEvent`]
/// with its full span follows when it ends.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum ActiveAlert {
    /// A pitch or roll deviation.
    Deviation {
        /// Drone index.
        drone: usize,
        /// Which angle.
        axis: Axis,
    },
    /// An external force.
    Disturbance {
        /// Drone index.
        drone: usize,
    },
    /// Measurements missing for at least the tracking-loss time, or glitched.
    Mocap {
        /// Drone index.
        drone: usize,
    },
}

impl ActiveAlert {
    /// One line for the terminal.
    pub fn describe(&self, drones: &[String]) -> String {
        let name = |i: usize| drones.get(i).map_or("?", String::as_str);
        match self {
            Self::Deviation { drone, axis } => {
                format!("{} {} deviation", name(*drone), axis.name())
            }
            Self::Disturbance { drone } => format!("{} external force", name(*drone)),
            Self::Mocap { drone } => format!("{} mocap (tracking lost or glitch)", name(*drone)),
        }
    }
}

/// Where the twin's output goes. Called in order: `setup`, then `frame` and `event` as the
/// flight is replayed (events when they end, so with their full span), then `finish`.
pub trait TwinSink {
    /// The replay's static facts.
    fn setup(&mut self, setup: &TwinSetup) -> crate::error::Result<()>;
    /// One frame.
    fn frame(&mut self, frame: &TwinFrame) -> crate::error::Result<()>;
    /// One event, once its span is known.
    fn event(&mut self, event: &TwinEvent) -> crate::error::Result<()>;
    /// The end of the flight: flush and close.
    fn finish(&mut self) -> crate::error::Result<()>;
    /// One onboard attitude sample, when the recording has onboard channels; between `setup`
    /// and `finish`, in time order per drone and kind. Ignored unless a sink wants them.
    fn onboard(&mut self, sample: &OnboardSample) -> crate::error::Result<()> {
        let _ = sample;
        Ok(())
    }
    /// What a deviation event (just sent to [`Self::event`]) most likely is. Ignored unless a
    /// sink wants it.
    fn diagnosis(
        &mut self,
        event: &TwinEvent,
        diagnosis: &crate::diagnosis::Diagnosis,
    ) -> crate::error::Result<()> {
        let _ = (event, diagnosis);
        Ok(())
    }
    /// The reference's start was estimated (`reference.start = "auto"`) and the twin
    /// re-initialized; the frames from the first on follow. Ignored unless a sink wants it.
    fn aligned(&mut self, alignment: &crate::align::AlignmentReport) -> crate::error::Result<()> {
        let _ = alignment;
        Ok(())
    }
    /// A live monitor's note that is no [`TwinEvent`] (the stream stalled, or resumed), at
    /// flight time `time_s`; `warning` for an alert. Ignored unless a sink wants them.
    fn monitor_note(&mut self, time_s: f64, text: &str, warning: bool) -> crate::error::Result<()> {
        let _ = (time_s, text, warning);
        Ok(())
    }
}
