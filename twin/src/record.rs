//! Recording a simulated flight: what a lab would record, to MCAP, through `quadtwin-ingest`.
//!
//! Per drone `/<name>/pose` (PoseStamped: header stamp = capture time, log time = delivery
//! time) and `/<name>/truth` (the simulator's ground truth, never read by the twin). A sample
//! the mocap system lost is simply not written, as in a real recording. With
//! [`RecordOptions::onboard`], also the onboard attitude estimate and set-point per drone
//! (`quadtwin_ingest::onboard`).

use std::collections::BTreeMap;
use std::io::{Seek, Write};

use nalgebra::{Point3, UnitQuaternion};
use quadtwin_ingest::{GroundTruthRecord, IngestError, Nanos, RecordingOptions, RecordingWriter};
use quadtwin_model::mocap::MocapSample;
use quadtwin_model::sim::{DroneTruth, Simulation};
use quadtwin_model::{ModelError, scenario::Scenario};
use thiserror::Error;

/// Wall-clock epoch of flight time 0 in recordings: 2026-01-01T00:00:00Z, fixed so that the
/// same scenario always gives the same file.
pub const DEFAULT_EPOCH_NS: u64 = 1_767_225_600_000_000_000;

/// Why a recording failed.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum RecordError {
    /// The scenario cannot be simulated.
    #[error("scenario: {0}")]
    Model(#[from] ModelError),
    /// Writing the MCAP file failed.
    #[error("writing MCAP: {0}")]
    Ingest(#[from] IngestError),
    /// A time does not fit the nanosecond clock.
    #[error("time {0} s does not fit a u64 nanosecond clock")]
    Time(f64),
}

/// Per-drone statistics of a simulated flight.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct DroneStats {
    /// Drone name.
    pub name: String,
    /// Poses written.
    pub poses: u64,
    /// Samples the mocap system lost (dropouts and tracking loss).
    pub missing: u64,
    /// Glitched samples.
    pub glitches: u64,
    /// Largest true |pitch|, rad.
    pub max_abs_pitch_rad: f64,
    /// Largest true |roll|, rad.
    pub max_abs_roll_rad: f64,
    /// RMS of the true formation error |e_i| (eq. 5), m.
    pub formation_error_rms_m: f64,
    /// Largest true |e_i|, m.
    pub formation_error_max_m: f64,
}

/// What a recorded simulation produced.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RecordSummary {
    /// Mocap frames captured.
    pub frames: u64,
    /// Simulated flight time, s.
    pub duration_s: f64,
    /// Per drone, in scenario order.
    pub drones: Vec<DroneStats>,
}

/// How a simulation is recorded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RecordOptions {
    /// Wall-clock time of flight time 0, ns since the Unix epoch.
    pub epoch_ns: u64,
    /// Write ground truth every this many frames (≥ 1); frames with a mocap event or a change
    /// of the active faults are always written.
    pub truth_every_frames: u32,
    /// Also write the onboard channels of every drone (`quadtwin sim --record-onboard`): the
    /// attitude estimate (the true attitude at each capture time: the simulated estimator is
    /// exact) and the attitude set-point Θ^d of each control round.
    pub onboard: bool,
    /// Also write the formation reference r(t) at each capture time on
    /// `quadtwin_ingest::DEFAULT_REFERENCE_TOPIC` (`quadtwin sim --record-reference`), for twins
    /// whose config reads it (`reference.kind = "channel"`).
    pub reference: bool,
}

impl Default for RecordOptions {
    fn default() -> Self {
        Self {
            epoch_ns: DEFAULT_EPOCH_NS,
            truth_every_frames: 1,
            onboard: false,
            reference: false,
        }
    }
}

/// Runs `scenario` and writes the recording to `out`, with `scenario_toml` stored as metadata.
pub fn record_simulation<W: Write + Seek>(
    scenario: Scenario,
    scenario_toml: &str,
    out: W,
    options: RecordOptions,
) -> Result<(RecordSummary, W), RecordError> {
    let epoch_ns = options.epoch_ns;
    let truth_every = u64::from(options.truth_every_frames.max(1));
    let names: Vec<String> = scenario.drones.iter().map(|d| d.name.clone()).collect();
    let mut writer = open_writer(out, &scenario, scenario_toml, &options)?;
    let reference = scenario.reference.clone();
    let altitude_m = scenario.altitude.target_m;

    let mut summary = empty_summary(&names);
    let mut sum_sq = vec![0.0; names.len()];
    let mut last_faults: Vec<Vec<&'static str>> = vec![Vec::new(); names.len()];
    let to_ns = |t_s: f64| -> Result<Nanos, RecordError> {
        let t = Nanos::from_secs_f64(t_s).ok_or(RecordError::Time(t_s))?;
        epoch_ns
            .checked_add(t.0)
            .map(Nanos)
            .ok_or(RecordError::Time(t_s))
    };
    let mut sim = Simulation::new(scenario)?;
    if options.onboard {
        sim.record_control_rounds();
    }
    while let Some(frame) = sim.next_frame() {
        let stamp = to_ns(frame.mocap.capture_time_s)?;
        let log_time = to_ns(frame.mocap.delivery_time_s)?;
        if options.reference {
            let r = reference.sample(frame.mocap.capture_time_s).position_m;
            writer.write_reference(stamp, stamp, Point3::new(r.x, r.y, altitude_m))?;
        }
        if options.onboard {
            for round in sim.take_control_rounds() {
                let t = to_ns(round.time_s)?;
                for (name, rpy) in names.iter().zip(&round.desired_rpy_rad) {
                    writer.write_onboard_setpoint(name, t, t, *rpy)?;
                }
            }
            for (name, truth) in names.iter().zip(&frame.truth) {
                let a = truth.attitude_rpy_rad;
                let attitude = UnitQuaternion::from_euler_angles(a.x, a.y, a.z);
                writer.write_onboard_estimate(name, log_time, stamp, attitude)?;
            }
        }
        for (i, (sample, truth)) in frame.mocap.samples.iter().zip(&frame.truth).enumerate() {
            let stats = &mut summary.drones[i];
            write_sample(&mut writer, &names[i], (log_time, stamp), sample, stats)?;
            let faults_changed = last_faults[i] != truth.faults;
            if frame.mocap.frame_number % truth_every == 0
                || sample.event.is_some()
                || faults_changed
            {
                let record = truth_record(
                    frame.mocap.capture_time_s,
                    truth,
                    sample.event.map(|e| e.label()),
                );
                writer.write_truth(&names[i], log_time, &record)?;
                last_faults[i].clone_from(&truth.faults);
            }
            stats.max_abs_pitch_rad = stats.max_abs_pitch_rad.max(truth.attitude_rpy_rad.y.abs());
            stats.max_abs_roll_rad = stats.max_abs_roll_rad.max(truth.attitude_rpy_rad.x.abs());
            let e = truth.formation_error_m.norm();
            sum_sq[i] += e * e;
            stats.formation_error_max_m = stats.formation_error_max_m.max(e);
        }
        summary.frames += 1;
        summary.duration_s = frame.mocap.capture_time_s;
    }
    for (stats, s) in summary.drones.iter_mut().zip(sum_sq) {
        stats.formation_error_rms_m = (s / summary.frames.max(1) as f64).sqrt();
    }
    Ok((summary, writer.finish()?))
}

/// The summary before any frame, one entry per drone of `names`.
fn empty_summary(names: &[String]) -> RecordSummary {
    RecordSummary {
        drones: names
            .iter()
            .map(|n| DroneStats {
                name: n.clone(),
                ..Default::default()
            })
            .collect(),
        ..Default::default()
    }
}

/// The recording's writer: a pose channel per drone (with its onboard channels and the
/// reference channel when asked for), the scenario as metadata.
fn open_writer<W: Write + Seek>(
    out: W,
    scenario: &Scenario,
    scenario_toml: &str,
    options: &RecordOptions,
) -> Result<RecordingWriter<W>, RecordError> {
    let mut writer = RecordingWriter::new(out, RecordingOptions::default())?;
    for d in &scenario.drones {
        writer.add_drone(&d.name)?;
        if options.onboard {
            writer.add_onboard_channels(&d.name)?;
        }
    }
    if options.reference {
        writer.add_reference_channel(quadtwin_ingest::DEFAULT_REFERENCE_TOPIC)?;
    }
    let mut metadata = BTreeMap::new();
    metadata.insert("name".to_owned(), scenario.name.clone());
    metadata.insert("scenario_toml".to_owned(), scenario_toml.to_owned());
    writer.write_metadata("quadtwin.scenario", metadata)?;
    Ok(writer)
}

/// Writes drone `name`'s mocap sample at (log time, stamp), counting it in `stats`.
fn write_sample<W: Write + Seek>(
    writer: &mut RecordingWriter<W>,
    name: &str,
    (log_time, stamp): (Nanos, Nanos),
    sample: &MocapSample,
    stats: &mut DroneStats,
) -> Result<(), RecordError> {
    match sample.pose {
        Some(pose) => {
            writer.write_pose(
                name,
                log_time,
                stamp,
                "world",
                pose.position_in_world_m,
                pose.world_from_body,
            )?;
            stats.poses += 1;
        }
        None => stats.missing += 1,
    }
    if sample.event == Some(quadtwin_model::mocap::MocapEvent::Glitch) {
        stats.glitches += 1;
    }
    Ok(())
}

fn truth_record(time_s: f64, t: &DroneTruth, mocap_event: Option<&str>) -> GroundTruthRecord {
    GroundTruthRecord {
        time_s,
        position_m: t.position_m.into(),
        velocity_m_s: t.velocity_m_s.into(),
        attitude_rpy_rad: t.attitude_rpy_rad.into(),
        desired_rpy_rad: t.desired_rpy_rad.into(),
        command_u_m_s2: t.command_u_m_s2.into(),
        formation_error_m: t.formation_error_m.into(),
        faults: t.faults.iter().map(|s| (*s).to_owned()).collect(),
        mocap_event: mocap_event.map(str::to_owned),
    }
}
