//! The events in the Rerun output, by severity: deviations and external forces on
//! `events/alerts` (WARN), mocap events on `events/mocap` (INFO) with the short dropouts of a
//! burst on one line; per drone a deviation lane (`overview/deviation/<drone>`) and a status
//! line (`overview/status`).
//!
//! Events reach the sink when they end, with their span, so a lane is written after the fact:
//! a bar of points at the drone's lane height ([`quadtwin_blueprints::deviation_lane`]) every
//! [`BAR_STEP_S`] over the deviation. Points, not a line: two deviations of one drone may
//! overlap (pitch and roll) and arrive in either order, and a later bar only draws over an
//! earlier one — no line joins them, whatever the order of the rows.

use quadtwin_blueprints::{Focus, paths};
use rerun::{Color, RecordingStream, Scalars, TextDocument, TextLog};

use super::batch::SinkLayout;
use crate::engine::output::{Axis, MocapIssue, TwinEvent};

/// Dropouts of one drone less than this apart are one burst, one line, s.
pub const DROPOUT_BURST_GAP_S: f64 = 1.0;
/// The spacing of a deviation bar's points, s (dense enough to read as a bar on any screen).
pub const BAR_STEP_S: f64 = 0.01;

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
    status: Vec<DroneStatus>,
    /// (start, drone) of the earliest deviation.
    first_deviation: Option<(f64, usize)>,
}

impl EventLog {
    pub(super) fn new(layout: &SinkLayout) -> Self {
        let n = layout.drones.len();
        Self {
            bursts: vec![None; n],
            status: vec![DroneStatus::default(); n],
            first_deviation: None,
        }
    }

    /// The first status: every drone healthy.
    pub(super) fn start(
        &self,
        rec: &RecordingStream,
        layout: &SinkLayout,
    ) -> crate::error::Result<()> {
        self.log_status(rec, layout, false)
    }

    /// Logs one event; whether it changed which drones deviated (the layout's focus).
    pub(super) fn event(
        &mut self,
        rec: &RecordingStream,
        layout: &SinkLayout,
        event: &TwinEvent,
    ) -> crate::error::Result<bool> {
        let drone = event.drone();
        let color = layout.drone_colors.get(drone).copied();
        let Some(status) = self.status.get_mut(drone) else {
            return Err(crate::TwinError::Sink(format!(
                "event of drone {drone}, setup has {}",
                layout.drones.len()
            )));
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
                log_alert(rec, layout, event, color)?;
                log_deviation_bar(rec, layout, drone, start_s, end_s)?;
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
                log_alert(rec, layout, event, color)?;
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
                self.add_dropout(rec, layout, drone, start_s, end_s)?;
                Ok(false)
            }
        }
    }

    /// A dropout of `drone`: it joins the drone's burst (dropouts less than
    /// [`DROPOUT_BURST_GAP_S`] apart), or logs the burst before it and starts one.
    fn add_dropout(
        &mut self,
        rec: &RecordingStream,
        layout: &SinkLayout,
        drone: usize,
        start_s: f64,
        end_s: f64,
    ) -> crate::error::Result<()> {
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
        Ok(())
    }

    /// Logs the bursts that ended more than [`DROPOUT_BURST_GAP_S`] before `now_s` (a live
    /// viewer sees them about a second late), or all of them when `now_s` is `None`.
    pub(super) fn flush_bursts(
        &mut self,
        rec: &RecordingStream,
        layout: &SinkLayout,
        now_s: Option<f64>,
    ) -> crate::error::Result<()> {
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
    ) -> crate::error::Result<()> {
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

    fn log_status(
        &self,
        rec: &RecordingStream,
        layout: &SinkLayout,
        ended: bool,
    ) -> crate::error::Result<()> {
        let text = status_markdown(&layout.drones, &self.status, ended);
        rec.log_static(
            paths::OVERVIEW_STATUS,
            &TextDocument::new(text).with_media_type(rerun::MediaType::markdown()),
        )?;
        Ok(())
    }
}

/// The drone's deviation bar from `start_s` to `end_s`, at its lane height.
fn log_deviation_bar(
    rec: &RecordingStream,
    layout: &SinkLayout,
    drone: usize,
    start_s: f64,
    end_s: f64,
) -> crate::error::Result<()> {
    let level = quadtwin_blueprints::deviation_lane(drone, layout.drones.len());
    let path = paths::deviation_state(&layout.drones[drone]);
    log_bar(rec, layout, &path, level, start_s, end_s)
}

/// A bar on the Overview's lanes: points at `level` every [`BAR_STEP_S`] from `start_s` to
/// `end_s`.
pub(super) fn log_bar(
    rec: &RecordingStream,
    layout: &SinkLayout,
    path: &str,
    level: f64,
    start_s: f64,
    end_s: f64,
) -> crate::error::Result<()> {
    let steps = ((end_s - start_s).max(0.0) / BAR_STEP_S).ceil() as usize;
    let times: Vec<f64> = (0..=steps)
        .map(|k| (start_s + k as f64 * BAR_STEP_S).min(end_s))
        .collect();
    rec.send_columns(
        path,
        layout.times(&times),
        Scalars::new(vec![level; times.len()]).columns_of_unit_batches()?,
    )?;
    Ok(())
}

/// A deviation or external force on `events/alerts`, WARN, at its start.
fn log_alert(
    rec: &RecordingStream,
    layout: &SinkLayout,
    event: &TwinEvent,
    color: Option<Color>,
) -> crate::error::Result<()> {
    let text = event.describe(&layout.drones);
    let at_s = event.start_s();
    log_text(
        rec,
        layout,
        paths::EVENTS_ALERTS,
        at_s,
        &text,
        "WARN",
        color,
    )
}

/// One entry of a text log at `time_s`, in the drone's colour when given.
pub(super) fn log_text(
    rec: &RecordingStream,
    layout: &SinkLayout,
    path: &str,
    time_s: f64,
    text: &str,
    level: &str,
    color: Option<Color>,
) -> crate::error::Result<()> {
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
) -> crate::error::Result<()> {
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

/// One short line per drone: healthy, or when it deviated (first start to last end, how many
/// times, the largest peak) and felt an external force; its mocap counts. Degrees at the edge.
fn status_markdown(drones: &[String], status: &[DroneStatus], ended: bool) -> String {
    let mut out = String::from(if ended {
        "At the end of the flight:\n\n"
    } else {
        "So far:\n\n"
    });
    for (name, s) in drones.iter().zip(status) {
        let mut parts: Vec<String> = Vec::new();
        let spans = |spans: &mut dyn Iterator<Item = (f64, f64)>| {
            spans.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), (a, b)| {
                (lo.min(a), hi.max(b))
            })
        };
        if let Some(&(axis, _, _, peak)) = s
            .deviations
            .iter()
            .max_by(|a, b| a.3.abs().total_cmp(&b.3.abs()))
        {
            let (lo, hi) = spans(&mut s.deviations.iter().map(|d| (d.1, d.2)));
            parts.push(format!(
                "**deviated** from {lo:.2} s to {hi:.2} s{}, peak {:+.1}° ({})",
                times(s.deviations.len(), "deviations"),
                peak.to_degrees(),
                axis.name()
            ));
        }
        if let Some(peak) = s.forces.iter().map(|f| f.2).reduce(f64::max) {
            let (lo, hi) = spans(&mut s.forces.iter().map(|f| (f.0, f.1)));
            parts.push(format!(
                "external force from {lo:.2} s to {hi:.2} s{}, peak {peak:.2} N",
                times(s.forces.len(), "times")
            ));
        }
        if parts.is_empty() {
            parts.push("healthy".to_owned());
        }
        let mocap: Vec<String> = [
            (s.dropouts, "dropout", "dropouts"),
            (s.glitches, "glitch", "glitches"),
            (s.tracking_losses, "tracking loss", "tracking losses"),
        ]
        .iter()
        .filter(|(n, _, _)| *n > 0)
        .map(|&(n, one, many)| format!("{n} {}", if n == 1 { one } else { many }))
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

/// ` (n what)` when more than once.
fn times(n: usize, what: &str) -> String {
    if n > 1 {
        format!(" ({n} {what})")
    } else {
        String::new()
    }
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
            text.contains("- **uav2**: **deviated** from 8.00 s to 12.40 s, peak +6.1° (pitch)\n"),
            "{text}"
        );
        // Several: one line, from the first start to the last end, the largest peak.
        s[1].deviations
            .push((Axis::Roll, 7.5, 9.0, (-7.2_f64).to_radians()));
        let text = status_markdown(&drones, &s, true);
        assert!(
            text.contains(
                "- **uav2**: **deviated** from 7.50 s to 12.40 s (2 deviations), peak -7.2° (roll)\n"
            ),
            "{text}"
        );
    }
}
