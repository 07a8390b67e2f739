//! The events in the Rerun output, by severity: deviations and external forces on
//! `events/alerts` (WARN), mocap events on `events/mocap` (INFO) with the short dropouts of a
//! burst on one line; per drone a deviation state lane (`overview/deviation/<drone>`) and a
//! status line (`overview/status`).
//!
//! Events reach the sink when they end, with their span, so a state lane is written after the
//! fact: "deviated" at the start, "healthy" at the end. Two deviations of one drone may overlap
//! (pitch and roll) and end in either order; the lane shows their union, re-logging "deviated"
//! at the time of an earlier "healthy" that the union covers (a later row at the same time wins
//! in Rerun's latest-at).

use quadtwin_blueprints::{Focus, paths};
use rerun::{Color, RecordingStream, StateChange, TextDocument, TextLog};

use super::batch::SinkLayout;
use super::style::{DEVIATED, HEALTHY};
use crate::engine::output::{Axis, MocapIssue, TwinEvent};

/// Dropouts of one drone less than this apart are one burst, one line, s.
pub const DROPOUT_BURST_GAP_S: f64 = 1.0;

/// Dropouts of one drone not yet logged.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Burst {
    start_s: f64,
    end_s: f64,
    count: usize,
    longest_s: f64,
}

/// What happened to one drone so far, for its status line.
#[derive(Debug, Clone, Default)]
struct DroneStatus {
    /// (axis, start, end, peak residual rad).
    deviations: Vec<(Axis, f64, f64, f64)>,
    /// (start, end, peak force N).
    forces: Vec<(f64, f64, f64)>,
    dropouts: usize,
    glitches: usize,
    tracking_losses: usize,
}

/// The events' logs, lanes and status lines.
pub(super) struct EventLog {
    bursts: Vec<Option<Burst>>,
    /// Per drone, the disjoint deviated spans logged on its lane.
    deviated: Vec<Vec<(f64, f64)>>,
    status: Vec<DroneStatus>,
    /// (start, drone) of the earliest deviation.
    first_deviation: Option<(f64, usize)>,
}

impl EventLog {
    pub(super) fn new(layout: &SinkLayout) -> Self {
        let n = layout.drones.len();
        Self {
            bursts: vec![None; n],
            deviated: vec![Vec::new(); n],
            status: vec![DroneStatus::default(); n],
            first_deviation: None,
        }
    }

    /// Every lane "healthy" from flight time 0, and the first status.
    pub(super) fn start(&self, rec: &RecordingStream, layout: &SinkLayout) -> anyhow::Result<()> {
        for name in &layout.drones {
            rec.send_columns(
                paths::deviation_state(name),
                layout.times(&[0.0]),
                StateChange::new()
                    .with_state([HEALTHY])
                    .columns_of_unit_batches()?,
            )?;
        }
        self.log_status(rec, layout, false)
    }

    /// Logs one event; whether it changed which drones deviated (the layout's focus).
    pub(super) fn event(
        &mut self,
        rec: &RecordingStream,
        layout: &SinkLayout,
        event: &TwinEvent,
    ) -> anyhow::Result<bool> {
        let drone = event.drone();
        let color = layout.drone_colors.get(drone).copied();
        let Some(status) = self.status.get_mut(drone) else {
            anyhow::bail!("event of drone {drone}, setup has {}", layout.drones.len());
        };
        match *event {
            TwinEvent::Deviation {
                axis,
                start_s,
                end_s,
                peak_rad,
                ..
            } => {
                status.deviations.push((axis, start_s, end_s, peak_rad));
                if self.first_deviation.is_none_or(|(t, _)| start_s < t) {
                    self.first_deviation = Some((start_s, drone));
                }
                log_text(
                    rec,
                    layout,
                    paths::EVENTS_ALERTS,
                    start_s,
                    &event.describe(&layout.drones),
                    "WARN",
                    color,
                )?;
                self.mark_deviated(rec, layout, drone, start_s, end_s)?;
                self.log_status(rec, layout, false)?;
                Ok(true)
            }
            TwinEvent::Disturbance {
                start_s,
                end_s,
                peak_force_n,
                ..
            } => {
                status.forces.push((start_s, end_s, peak_force_n.norm()));
                log_text(
                    rec,
                    layout,
                    paths::EVENTS_ALERTS,
                    start_s,
                    &event.describe(&layout.drones),
                    "WARN",
                    color,
                )?;
                self.log_status(rec, layout, false)?;
                Ok(false)
            }
            TwinEvent::Mocap {
                issue,
                start_s,
                end_s,
                ..
            } => {
                match issue {
                    MocapIssue::Dropout => status.dropouts += 1,
                    MocapIssue::Glitch => status.glitches += 1,
                    MocapIssue::TrackingLoss => status.tracking_losses += 1,
                }
                if issue != MocapIssue::Dropout {
                    log_text(
                        rec,
                        layout,
                        paths::EVENTS_MOCAP,
                        start_s,
                        &event.describe(&layout.drones),
                        "INFO",
                        color,
                    )?;
                    return Ok(false);
                }
                let burst = &mut self.bursts[drone];
                match burst {
                    Some(b) if start_s - b.end_s < DROPOUT_BURST_GAP_S => {
                        b.start_s = b.start_s.min(start_s);
                        b.end_s = b.end_s.max(end_s);
                        b.count += 1;
                        b.longest_s = b.longest_s.max(end_s - start_s);
                    }
                    _ => {
                        if let Some(done) = burst.take() {
                            log_burst(rec, layout, drone, &done)?;
                        }
                        *burst = Some(Burst {
                            start_s,
                            end_s,
                            count: 1,
                            longest_s: end_s - start_s,
                        });
                    }
                }
                Ok(false)
            }
        }
    }

    /// Logs the bursts that ended more than [`DROPOUT_BURST_GAP_S`] before `now_s` (a live
    /// viewer sees them about a second late), or all of them when `now_s` is `None`.
    pub(super) fn flush_bursts(
        &mut self,
        rec: &RecordingStream,
        layout: &SinkLayout,
        now_s: Option<f64>,
    ) -> anyhow::Result<()> {
        for (drone, burst) in self.bursts.iter_mut().enumerate() {
            let ended =
                burst.is_some_and(|b| now_s.is_none_or(|t| t - b.end_s >= DROPOUT_BURST_GAP_S));
            if ended && let Some(b) = burst.take() {
                log_burst(rec, layout, drone, &b)?;
            }
        }
        Ok(())
    }

    /// The end of the flight: every burst, the final status.
    pub(super) fn finish(
        &mut self,
        rec: &RecordingStream,
        layout: &SinkLayout,
    ) -> anyhow::Result<()> {
        self.flush_bursts(rec, layout, None)?;
        self.log_status(rec, layout, true)
    }

    /// The layout's focus: the first drone to deviate.
    pub(super) fn focus(&self, layout: &SinkLayout, peak_residual_deg: &[f64]) -> Focus {
        Focus {
            open_drone: self
                .first_deviation
                .and_then(|(_, d)| layout.drones.get(d).cloned()),
            threshold_deg: Some(layout.threshold_deg),
            peak_residual_deg: layout
                .drones
                .iter()
                .cloned()
                .zip(peak_residual_deg.iter().copied())
                .collect(),
        }
    }

    /// Marks `start..end` deviated on the drone's lane, merged with the spans already there.
    fn mark_deviated(
        &mut self,
        rec: &RecordingStream,
        layout: &SinkLayout,
        drone: usize,
        start_s: f64,
        end_s: f64,
    ) -> anyhow::Result<()> {
        let (mut lo, mut hi) = (start_s, end_s);
        let spans = &mut self.deviated[drone];
        let mut covered_ends = Vec::new();
        while let Some(k) = spans.iter().position(|&(a, b)| a <= hi && b >= lo) {
            let (a, b) = spans.swap_remove(k);
            lo = lo.min(a);
            hi = hi.max(b);
            covered_ends.push(b);
        }
        spans.push((lo, hi));
        let mut rows: Vec<(f64, &str)> = vec![(lo, DEVIATED)];
        rows.extend(
            covered_ends
                .iter()
                .filter(|&&b| b < hi)
                .map(|&b| (b, DEVIATED)),
        );
        rows.push((hi, HEALTHY));
        let times: Vec<f64> = rows.iter().map(|r| r.0).collect();
        rec.send_columns(
            paths::deviation_state(&layout.drones[drone]),
            layout.times(&times),
            StateChange::new()
                .with_state(rows.iter().map(|r| r.1))
                .columns_of_unit_batches()?,
        )?;
        Ok(())
    }

    fn log_status(
        &self,
        rec: &RecordingStream,
        layout: &SinkLayout,
        ended: bool,
    ) -> anyhow::Result<()> {
        let text = status_markdown(&layout.drones, &self.status, ended);
        rec.log_static(
            paths::OVERVIEW_STATUS,
            &TextDocument::new(text).with_media_type(rerun::MediaType::markdown()),
        )?;
        Ok(())
    }
}

fn log_text(
    rec: &RecordingStream,
    layout: &SinkLayout,
    path: &str,
    time_s: f64,
    text: &str,
    level: &str,
    color: Option<Color>,
) -> anyhow::Result<()> {
    let mut entry = TextLog::new(text).with_level(level);
    if let Some(color) = color {
        entry = entry.with_color(color);
    }
    rec.send_columns(
        path,
        layout.times(&[time_s]),
        entry.columns_of_unit_batches()?,
    )?;
    Ok(())
}

fn log_burst(
    rec: &RecordingStream,
    layout: &SinkLayout,
    drone: usize,
    b: &Burst,
) -> anyhow::Result<()> {
    let name = layout.drones.get(drone).map_or("?", String::as_str);
    let text = burst_text(name, b);
    let color = layout.drone_colors.get(drone).copied();
    log_text(
        rec,
        layout,
        paths::EVENTS_MOCAP,
        b.start_s,
        &text,
        "INFO",
        color,
    )
}

fn burst_text(name: &str, b: &Burst) -> String {
    if b.count == 1 {
        format!(
            "{name}: mocap dropout from {:.3} s to {:.3} s",
            b.start_s, b.end_s
        )
    } else {
        format!(
            "{name}: {} mocap dropouts from {:.3} s to {:.3} s (longest {:.0} ms)",
            b.count,
            b.start_s,
            b.end_s,
            b.longest_s * 1e3
        )
    }
}

/// One line per drone: healthy or what went wrong, with spans and peaks (degrees at the edge).
fn status_markdown(drones: &[String], status: &[DroneStatus], ended: bool) -> String {
    let mut out = String::from(if ended {
        "At the end of the flight:\n\n"
    } else {
        "So far:\n\n"
    });
    for (name, s) in drones.iter().zip(status) {
        let mut parts: Vec<String> = Vec::new();
        for &(axis, start, end, peak) in &s.deviations {
            parts.push(format!(
                "**deviated** ({}) from {start:.2} s to {end:.2} s, peak {:+.1}°",
                axis.name(),
                peak.to_degrees()
            ));
        }
        for &(start, end, peak) in &s.forces {
            parts.push(format!(
                "external force from {start:.2} s to {end:.2} s, peak {peak:.2} N"
            ));
        }
        if parts.is_empty() {
            parts.push("healthy".to_owned());
        }
        let mocap: Vec<String> = [
            (s.dropouts, "dropouts"),
            (s.glitches, "glitches"),
            (s.tracking_losses, "tracking losses"),
        ]
        .iter()
        .filter(|(n, _)| *n > 0)
        .map(|(n, what)| format!("{n} {what}"))
        .collect();
        let mocap = if mocap.is_empty() {
            String::new()
        } else {
            format!(" · mocap: {}", mocap.join(", "))
        };
        out.push_str(&format!("- **{name}**: {}{mocap}\n", parts.join("; ")));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_burst_of_dropouts_is_one_line() {
        let b = Burst {
            start_s: 4.2,
            end_s: 5.1,
            count: 14,
            longest_s: 0.05,
        };
        assert_eq!(
            burst_text("uav3", &b),
            "uav3: 14 mocap dropouts from 4.200 s to 5.100 s (longest 50 ms)"
        );
    }

    #[test]
    fn the_status_names_the_deviation_with_its_span_and_peak() {
        let drones = vec!["uav1".to_owned(), "uav2".to_owned()];
        let mut s = vec![DroneStatus::default(); 2];
        s[1].deviations
            .push((Axis::Pitch, 8.0, 12.4, 6.1_f64.to_radians()));
        s[0].dropouts = 3;
        let text = status_markdown(&drones, &s, true);
        assert!(
            text.contains("- **uav1**: healthy · mocap: 3 dropouts\n"),
            "{text}"
        );
        assert!(
            text.contains("- **uav2**: **deviated** (pitch) from 8.00 s to 12.40 s, peak +6.1°\n"),
            "{text}"
        );
    }
}
