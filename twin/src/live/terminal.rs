//! What a live session shows in the terminal: each event and diagnosis as a line, the status
//! line, the session's table at the end.

use std::io::{IsTerminal as _, Write};

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

use super::LiveSessionReport;
use super::metrics::MeterSummary;
use crate::engine::{ActiveAlert, TwinEvent, TwinFrame, TwinSetup, TwinSink};

/// Prints each event when it ends, as one line.
pub(super) struct EventPrinter<'a> {
    /// The drones' names, in config order.
    pub(super) drones: Vec<String>,
    /// Where the lines go.
    pub(super) out: &'a mut dyn Write,
}

impl TwinSink for EventPrinter<'_> {
    fn setup(&mut self, _: &TwinSetup) -> crate::error::Result<()> {
        Ok(())
    }
    fn frame(&mut self, _: &TwinFrame) -> crate::error::Result<()> {
        Ok(())
    }
    fn event(&mut self, event: &TwinEvent) -> crate::error::Result<()> {
        writeln!(
            self.out,
            "EVENT {} {}",
            event.kind(),
            event.describe(&self.drones)
        )?;
        Ok(())
    }
    fn diagnosis(
        &mut self,
        event: &TwinEvent,
        diagnosis: &crate::diagnosis::Diagnosis,
    ) -> crate::error::Result<()> {
        let drone = self.drones.get(event.drone()).cloned().unwrap_or_default();
        writeln!(self.out, "DIAGNOSIS {drone}: {}", diagnosis.text())?;
        self.out.flush()?;
        Ok(())
    }
    fn aligned(&mut self, alignment: &crate::align::AlignmentReport) -> crate::error::Result<()> {
        writeln!(self.out, "ALIGNED {}", alignment.describe())?;
        self.out.flush()?;
        Ok(())
    }
    fn finish(&mut self) -> crate::error::Result<()> {
        self.out.flush()?;
        Ok(())
    }
}

/// The terminal status line (stderr, hidden off a terminal); lines printed through it do not
/// tear it.
pub(super) struct StatusLine {
    bar: Option<ProgressBar>,
}

impl StatusLine {
    pub(super) fn new(enabled: bool) -> Self {
        let bar = (enabled && std::io::stderr().is_terminal()).then(|| {
            let bar = ProgressBar::with_draw_target(None, ProgressDrawTarget::stderr());
            bar.set_style(
                ProgressStyle::with_template("{spinner} {msg}")
                    .unwrap_or_else(|_| ProgressStyle::default_spinner()),
            );
            bar.set_message("waiting for frames");
            bar
        });
        Self { bar }
    }

    pub(super) fn println(&self, out: &mut dyn Write, line: &str) {
        match &self.bar {
            Some(bar) => bar.suspend(|| {
                let _ = writeln!(out, "{line}");
                let _ = out.flush();
            }),
            None => {
                let _ = writeln!(out, "{line}");
                let _ = out.flush();
            }
        }
    }

    pub(super) fn update(
        &self,
        period: &MeterSummary,
        counts: &str,
        alerts: &[ActiveAlert],
        drones: &[String],
    ) {
        if let Some(bar) = &self.bar {
            bar.set_message(status_text(period, counts, alerts, drones));
            bar.tick();
        }
    }

    pub(super) fn finish(&self) {
        if let Some(bar) = &self.bar {
            bar.finish_and_clear();
        }
    }
}

/// The status line's text for one period; `counts` are the stream's drops, late frames, gaps.
pub fn status_text(
    period: &MeterSummary,
    counts: &str,
    alerts: &[ActiveAlert],
    drones: &[String],
) -> String {
    let alerts = if alerts.is_empty() {
        "none".to_owned()
    } else {
        alerts
            .iter()
            .map(|a| a.describe(drones))
            .collect::<Vec<_>>()
            .join(", ")
    };
    format!(
        "{:.0} Hz (jitter {:.2} ms) | latency p50 {:.3} ms p99 {:.3} ms | {counts} | alerts: {alerts}",
        period.rate_hz, period.jitter_ms, period.latency_p50_ms, period.latency_p99_ms
    )
}

/// The session's counters as a short table for the terminal.
pub fn session_table(report: &LiveSessionReport) -> String {
    let a = &report.assembly;
    let m = &report.meter;
    let mut out = String::new();
    out.push_str(&format!(
        "live session: {} frames processed ({:.0} Hz, jitter {:.2} ms), {} connection(s)\n",
        report.frames_processed, m.rate_hz, m.jitter_ms, report.connections
    ));
    out.push_str(&format!(
        "latency receipt → sinks: p50 {:.3} ms, p99 {:.3} ms, max {:.3} ms\n",
        m.latency_p50_ms, m.latency_p99_ms, m.latency_max_ms
    ));
    if let (Some(p50), Some(p99)) = (m.system_latency_p50_ms, m.system_latency_p99_ms) {
        out.push_str(&format!(
            "Motive latency (mid-exposure → transmit): p50 {p50:.3} ms, p99 {p99:.3} ms\n"
        ));
    }
    out.push_str(&format!(
        "dropped (queue full) {}, late {}, frame-number gaps {}, clock jumps {}, bad timestamps {}, untracked poses {}, duplicate poses {}\n",
        report.frames_dropped_queue_full,
        a.late_frames,
        a.frame_number_gaps,
        a.clock_jumps,
        a.bad_timestamps,
        a.poses.untracked_poses,
        a.poses.duplicate_poses
    ));
    if report.rerun_frames_skipped > 0 {
        out.push_str(&format!(
            "Rerun output fell behind: {} frames left out of it (the twin processed them)\n",
            report.rerun_frames_skipped
        ));
    }
    for (body, n) in &a.poses.unknown_bodies {
        out.push_str(&format!(
            "rigid body {body:?} is no configured drone: {n} poses ignored\n"
        ));
    }
    let c = &report.client;
    out.push_str(&format!(
        "NatNet {}: {} datagrams, {} decode errors, {} duplicate and {} out-of-order frames, {} from other hosts and {} from other ports of the server dropped, {} contradicting server infos ignored\n",
        c.stats
            .version
            .map_or_else(|| "?".to_owned(), |v| v.to_string()),
        c.stats.datagrams_received,
        c.decode_errors_total,
        c.stats.duplicate_frames,
        c.stats.out_of_order_frames,
        c.stats.foreign_datagrams,
        c.stats.foreign_port_datagrams,
        c.stats.contradicting_server_info
    ));
    out
}
