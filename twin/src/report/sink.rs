//! The sink that builds the [`Report`] from the twin's frames, events, diagnoses and onboard
//! set-points.

use quadtwin_model::attitude::wrap_angle;

use super::stats::{DroneTotals, ResidualStats};
use super::{DroneReport, EventReport, Report, ResidualSummary};
use crate::diagnosis::Diagnosis;
use crate::engine::{OnboardSample, TwinEvent, TwinFrame, TwinSetup, TwinSink};

/// A [`TwinSink`] that builds the [`Report`].
#[derive(Debug, Default)]
pub struct ReportSink {
    input: String,
    setup: Option<TwinSetup>,
    drones: Vec<DroneTotals>,
    events: Vec<TwinEvent>,
    /// Per event (same index), its diagnosis.
    diagnoses: Vec<Option<crate::diagnosis::Diagnosis>>,
    frames: u64,
    duration_s: f64,
    alignment: Option<crate::align::AlignmentReport>,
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
        let drones = self
            .drones
            .iter()
            .enumerate()
            .map(|(i, d)| self.drone_report(i, d, &names))
            .collect();
        let events = self
            .events
            .iter()
            .zip(&self.diagnoses)
            .map(|(e, diagnosis)| event_report(e, diagnosis.as_ref(), &names))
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
            reference_alignment: self.alignment,
        }
    }

    /// Drone `i`'s part of the report from its totals `d`.
    fn drone_report(&self, i: usize, d: &DroneTotals, names: &[String]) -> DroneReport {
        let summary = |s: &ResidualStats| ResidualSummary {
            rms_deg: s.rms_deg(),
            p99_deg: s.quantile_deg(0.99),
            max_deg: s.max_abs_deg,
        };
        let count = |kind: &str| {
            self.events
                .iter()
                .filter(|e| e.drone() == i && e.kind() == kind)
                .count() as u64
        };
        DroneReport {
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
            deviations: count("deviation"),
            mocap_events: count("mocap"),
            disturbances: count("disturbance"),
            onboard_setpoint: d.setpoint.agreement(),
            judged_from_s: d.judging.judged_from_s(),
            not_judged: d.judging.spans(self.duration_s, names),
        }
    }
}

/// An event of the report, with its diagnosis.
fn event_report(e: &TwinEvent, diagnosis: Option<&Diagnosis>, names: &[String]) -> EventReport {
    let mut text = e.describe(names);
    if let Some(d) = diagnosis {
        text += &format!(" — diagnosis: {}", d.text());
    }
    let (start_s, end_s) = match *e {
        TwinEvent::Deviation { start_s, end_s, .. }
        | TwinEvent::Mocap { start_s, end_s, .. }
        | TwinEvent::Disturbance { start_s, end_s, .. } => (start_s, end_s),
    };
    let (detail, peak_deg, peak_force_n) = match e {
        TwinEvent::Deviation { axis, peak_rad, .. } => {
            (Some(axis.name()), Some(peak_rad.to_degrees()), None)
        }
        TwinEvent::Mocap { issue, .. } => (Some(issue.name()), None, None),
        TwinEvent::Disturbance { peak_force_n, .. } => (
            None,
            None,
            Some([peak_force_n.x, peak_force_n.y, peak_force_n.z]),
        ),
    };
    EventReport {
        kind: e.kind().into(),
        drone: names.get(e.drone()).cloned().unwrap_or_default(),
        detail: detail.map(Into::into),
        start_s,
        end_s,
        peak_deg,
        peak_force_n,
        text,
        diagnosis: diagnosis.cloned(),
    }
}

impl TwinSink for ReportSink {
    fn aligned(&mut self, alignment: &crate::align::AlignmentReport) -> crate::error::Result<()> {
        self.alignment = Some(*alignment);
        Ok(())
    }

    fn setup(&mut self, setup: &TwinSetup) -> crate::error::Result<()> {
        self.drones = vec![DroneTotals::default(); setup.drones.len()];
        self.setup = Some(setup.clone());
        Ok(())
    }

    fn frame(&mut self, frame: &TwinFrame) -> crate::error::Result<()> {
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

    fn event(&mut self, event: &TwinEvent) -> crate::error::Result<()> {
        self.events.push(event.clone());
        self.diagnoses.push(None);
        Ok(())
    }

    fn diagnosis(
        &mut self,
        event: &TwinEvent,
        diagnosis: &crate::diagnosis::Diagnosis,
    ) -> crate::error::Result<()> {
        if let Some(k) = self.events.iter().rposition(|e| e == event) {
            self.diagnoses[k] = Some(diagnosis.clone());
        }
        Ok(())
    }

    fn finish(&mut self) -> crate::error::Result<()> {
        Ok(())
    }

    fn onboard(&mut self, sample: &OnboardSample) -> crate::error::Result<()> {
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
