//! The live monitor's twin side: the frame pipeline fed from the backlog, the meters, the
//! alerts as they start and the status line.

use std::io::Write;
use std::time::{Duration, Instant};

use super::LiveOptions;
use super::metrics::Meter;
use super::network::Pending;
use super::terminal::{EventPrinter, StatusLine};
use crate::engine::{ActiveAlert, TwinSink};
use crate::frames::{Fanout, FramePipeline};
use crate::twin_config::TwinConfig;

/// The twin side: the pipeline, the event printer, the meters, alerts and status line.
pub(super) struct Twin<'o> {
    /// The engine and the sinks' set-up (before the first frame arrives).
    pub(super) pipeline: FramePipeline,
    pub(super) printer: EventPrinter<'o>,
    names: Vec<String>,
    pub(super) status: StatusLine,
    pub(super) session: Meter,
    period: Meter,
    last_status: Instant,
    started: Instant,
    alerts: Vec<ActiveAlert>,
    now_active: Vec<ActiveAlert>,
}

impl<'o> Twin<'o> {
    /// The twin of `config`, printing to `out`.
    pub(super) fn new(
        config: &TwinConfig,
        options: &LiveOptions,
        names: Vec<String>,
        out: &'o mut dyn Write,
    ) -> crate::error::Result<Self> {
        let reference_window_s = options.reference_udp.map(|(_, window_s)| window_s);
        Ok(Self {
            pipeline: FramePipeline::new(config, reference_window_s, true)?,
            printer: EventPrinter {
                drones: names.clone(),
                out,
            },
            names,
            status: StatusLine::new(options.status_line),
            session: Meter::new(),
            period: Meter::new(),
            last_status: Instant::now(),
            started: Instant::now(),
            alerts: Vec::new(),
            now_active: Vec::new(),
        })
    }

    /// Runs the twin on one frame into `sink` and the event printer, records its latency,
    /// prints new alerts.
    pub(super) fn process(
        &mut self,
        pending: Pending,
        sink: &mut dyn TwinSink,
    ) -> crate::error::Result<()> {
        let Pending {
            frame,
            received,
            system_latency_s,
        } = pending;
        let sinks: [&mut dyn TwinSink; 2] = [sink, &mut self.printer];
        if self
            .pipeline
            .process(frame.time, &frame.poses, &mut Fanout(sinks))?
        {
            let latency = received.elapsed();
            let receipt_ns = nanos_since(self.started, received);
            self.session.record(receipt_ns, latency, system_latency_s);
            self.period.record(receipt_ns, latency, system_latency_s);
            self.pipeline
                .engine()
                .active_alerts_into(&mut self.now_active);
            for a in self.now_active.iter().filter(|a| !self.alerts.contains(a)) {
                self.status.println(
                    &mut self.printer.out,
                    &format!("ALERT {}", a.describe(&self.names)),
                );
            }
            std::mem::swap(&mut self.alerts, &mut self.now_active);
        }
        Ok(())
    }

    /// Ends the flight: the open events to `sink` and the printer, then their `finish`.
    pub(super) fn finish(&mut self, sink: &mut dyn TwinSink) -> crate::error::Result<()> {
        if self.pipeline.is_set_up() {
            let sinks: [&mut dyn TwinSink; 2] = [sink, &mut self.printer];
            self.pipeline.finish(&mut Fanout(sinks))
        } else {
            sink.finish()
        }
    }

    /// Prints the lines the network side collected.
    pub(super) fn print(&mut self, notes: &mut Vec<String>) {
        for note in notes.drain(..) {
            self.status.println(&mut self.printer.out, &note);
        }
    }

    /// Refreshes the status line once a second.
    pub(super) fn update_status(&mut self, counts: &str) {
        if self.last_status.elapsed() >= Duration::from_secs(1) {
            self.status
                .update(&self.period.summary(), counts, &self.alerts, &self.names);
            self.period.reset();
            self.last_status = Instant::now();
        }
    }
}

fn nanos_since(origin: Instant, t: Instant) -> u64 {
    u64::try_from(t.saturating_duration_since(origin).as_nanos()).unwrap_or(u64::MAX)
}
