//! The report as the terminal's summary table.

use std::fmt::Write as _;

use super::{EventReport, Report, judging};

/// The terminal summary: one line per drone, then the events.
pub fn terminal_table(report: &Report) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "{} frames, {:.1} s; pitch/roll threshold {:.2}°",
        report.frames, report.duration_s, report.threshold_deg
    );
    if let Some(a) = &report.reference_alignment {
        let _ = writeln!(out, "{}", a.describe());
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
    write_onboard_and_judging(&mut out, report);
    write_events(&mut out, report);
    for (reason, n) in &report.input_skips {
        let _ = writeln!(out, "  input: skipped {n} × {reason}");
    }
    write_input_notes(&mut out, report);
    out
}

/// Per drone, its onboard set-point's agreement with the twin and when it was judged.
fn write_onboard_and_judging(out: &mut String, report: &Report) {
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
}

/// The events: dropouts counted per drone, the others one line each in time order.
fn write_events(out: &mut String, report: &Report) {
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
