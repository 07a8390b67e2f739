//! The report page: HTML with inline CSS and inline SVG, nothing fetched.

use std::fmt::Write as _;
use std::path::Path;

use plotters::style::RGBColor;

use super::plot::{Line, Plot};
use super::{HtmlSink, Sample};
use crate::engine::output::TwinEvent;
use crate::error::Context as _;
use crate::report::Report;

/// Seconds of flight shown before and after an event in its residual plot.
const EVENT_MARGIN_S: f64 = 2.0;
/// Most event plots per drone (the events table lists them all).
const MAX_EVENT_PLOTS: usize = 6;

const STYLE: &str = "body{font-family:sans-serif;margin:1.5em auto;max-width:1080px;color:#222}\
table{border-collapse:collapse;margin:.5em 0}td,th{border:1px solid #ccc;padding:.25em .6em;\
text-align:right}th{background:#f0f0f0}td.text,th.text{text-align:left}tr.deviated td{background:#fde4e4}\
figure{margin:.6em 0}figcaption{font-size:90%;color:#555}code{background:#f4f4f4;padding:0 .2em}";

/// Writes the report to `path`; what fails is the output's ([`crate::TwinError::Output`]).
pub fn write(path: &Path, report: &Report, sink: &HtmlSink) -> Result<(), crate::TwinError> {
    let html = render(report, sink).map_err(crate::TwinError::output)?;
    std::fs::write(path, html)
        .with_context(|| format!("writing {}", path.display()))
        .map_err(crate::TwinError::output)
}

/// The whole page.
fn render(report: &Report, sink: &HtmlSink) -> crate::error::Result<String> {
    let mut out = String::new();
    let _ = write!(
        out,
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n\
         <title>quadtwin flight report: {}</title>\n<style>{STYLE}</style>\n</head>\n<body>\n\
         <h1>quadtwin flight report</h1>\n<p>Input <code>{}</code>{} · {:.1} s of flight · {} frames · \
         deviation threshold {:.2}° · {} deviation(s)</p>\n",
        esc(&report.input),
        esc(&report.input),
        input_status(report),
        report.duration_s,
        report.frames,
        report.threshold_deg,
        report.deviation_count()
    );
    summary_table(&mut out, report);
    events_table(&mut out, report);
    out.push_str("<h2>Per drone</h2>\n");
    for (i, name) in sink.drones.iter().enumerate() {
        drone_section(&mut out, sink, i, name)?;
    }
    out.push_str("</body>\n</html>\n");
    Ok(out)
}

fn summary_table(out: &mut String, report: &Report) {
    out.push_str(
        "<h2>Summary</h2>\n<table id=\"summary\">\n<tr><th class=\"text\">drone</th><th>frames</th>\
         <th>measured</th><th>pitch residual rms / max, °</th><th>roll residual rms / max, °</th>\
         <th>formation error rms / max, m</th><th>deviations</th><th>external forces</th>\
         <th>mocap events</th><th class=\"text\">not judged, s</th></tr>\n",
    );
    for d in &report.drones {
        let class = if d.deviations > 0 {
            " class=\"deviated\""
        } else {
            ""
        };
        let _ = writeln!(
            out,
            "<tr{class}><td class=\"text\">{}</td><td>{}</td><td>{}</td><td>{:.2} / {:.2}</td>\
             <td>{:.2} / {:.2}</td><td>{:.3} / {:.3}</td><td>{}</td><td>{}</td><td>{}</td>\
             <td class=\"text\">{}</td></tr>",
            esc(&d.name),
            d.frames,
            d.measured_frames,
            d.pitch.rms_deg,
            d.pitch.max_deg,
            d.roll.rms_deg,
            d.roll.max_deg,
            d.formation_error_rms_m,
            d.formation_error_max_m,
            d.deviations,
            d.disturbances,
            d.mocap_events,
            not_judged(&d.not_judged)
        );
    }
    out.push_str("</table>\n");
}

/// ` · input partial (…)` when only part of the recording was read, ` · input complete` when
/// all of it was, nothing when the report does not say (live).
fn input_status(report: &Report) -> String {
    match &report.input_read {
        Some(read) if read.is_partial() => format!(
            " · <strong>input partial</strong>: {} range(s), {} bytes not read",
            read.unread.len(),
            read.unread_bytes
        ),
        Some(_) => " · input complete".to_owned(),
        None => String::new(),
    }
}

/// The spans a drone was not judged: `0.00–0.50 (joining); 27.00–28.28 (input gap of uav2)`.
fn not_judged(spans: &[crate::report::NotJudgedSpan]) -> String {
    let parts: Vec<String> = spans
        .iter()
        .map(|s| {
            let why = match &s.input_of {
                Some(of) => format!("input gap of {}", esc(of)),
                None => esc(&s.reason),
            };
            format!("{:.2}–{:.2} ({why})", s.start_s, s.end_s)
        })
        .collect();
    if parts.is_empty() {
        "—".to_owned()
    } else {
        parts.join("; ")
    }
}

/// Every event but the mocap dropouts, which are counted per drone (there can be hundreds).
fn events_table(out: &mut String, report: &Report) {
    out.push_str(
        "<h2>Events</h2>\n<table id=\"events\">\n<tr><th class=\"text\">kind</th>\
         <th class=\"text\">drone</th><th class=\"text\">detail</th><th>from, s</th><th>to, s</th>\
         <th class=\"text\">event</th></tr>\n",
    );
    let mut dropouts: Vec<(&str, usize)> = Vec::new();
    for e in &report.events {
        if e.detail.as_deref() == Some("dropout") {
            match dropouts.iter_mut().find(|(d, _)| *d == e.drone) {
                Some((_, n)) => *n += 1,
                None => dropouts.push((&e.drone, 1)),
            }
            continue;
        }
        let class = if e.kind == "deviation" {
            " class=\"deviated\""
        } else {
            ""
        };
        let _ = writeln!(
            out,
            "<tr{class}><td class=\"text\">{}</td><td class=\"text\">{}</td><td class=\"text\">{}</td>\
             <td>{:.2}</td><td>{:.2}</td><td class=\"text\">{}</td></tr>",
            esc(&e.kind),
            esc(&e.drone),
            esc(e.detail.as_deref().unwrap_or("")),
            e.start_s,
            e.end_s,
            esc(&e.text)
        );
    }
    out.push_str("</table>\n");
    if !dropouts.is_empty() {
        let counts: Vec<String> = dropouts
            .iter()
            .map(|(d, n)| format!("{} {n}", esc(d)))
            .collect();
        let _ = writeln!(
            out,
            "<p>Mocap dropouts (not listed): {}.</p>",
            counts.join(", ")
        );
    }
}

/// A drone's section: pitch and roll, measured vs predicted, over the flight; the residual
/// around each of its alerts (or over the flight when it had none).
fn drone_section(
    out: &mut String,
    sink: &HtmlSink,
    i: usize,
    name: &str,
) -> crate::error::Result<()> {
    let samples = sink.samples.get(i).map_or(&[][..], Vec::as_slice);
    let color = drone_rgb(i);
    let _ = writeln!(
        out,
        "<section class=\"drone\" id=\"drone-{0}\">\n<h3>{0}</h3>\n<figure class=\"attitude\" data-drone=\"{0}\">",
        esc(name)
    );
    for (axis, measured, predicted) in [
        (
            "pitch",
            (|s: &Sample| s.pitch_measured) as fn(&Sample) -> f32,
            (|s: &Sample| s.pitch_predicted) as fn(&Sample) -> f32,
        ),
        (
            "roll",
            |s: &Sample| s.roll_measured,
            |s: &Sample| s.roll_predicted,
        ),
    ] {
        let title = format!("{name} {axis}: measured vs predicted");
        let plot = Plot {
            title: &title,
            y_label: "°",
            lines: vec![
                line("measured", color, 2, samples, measured),
                line("predicted", RGBColor(60, 60, 60), 1, samples, predicted),
            ],
            guides: Vec::new(),
        };
        out.push_str(&plot.svg(1000, 240)?);
        out.push('\n');
    }
    out.push_str("</figure>\n");
    residual_figures(out, sink, i, name, samples)?;
    out.push_str("</section>\n");
    Ok(())
}

/// A drone's residual plots: one around each of its alerts, or one over the flight.
fn residual_figures(
    out: &mut String,
    sink: &HtmlSink,
    i: usize,
    name: &str,
    samples: &[Sample],
) -> crate::error::Result<()> {
    let color = drone_rgb(i);
    let alerts: Vec<&TwinEvent> = sink
        .events
        .iter()
        .filter(|e| e.drone() == i && !matches!(e, TwinEvent::Mocap { .. }))
        .take(MAX_EVENT_PLOTS)
        .collect();
    let windows: Vec<(String, f64, f64)> = if alerts.is_empty() {
        vec![(
            format!("{name} residual over the flight (no alert)"),
            f64::NEG_INFINITY,
            f64::INFINITY,
        )]
    } else {
        alerts
            .iter()
            .map(|e| {
                let (start, end) = span_of(e);
                (
                    format!(
                        "{name} residual around the {} from {start:.2} s to {end:.2} s",
                        e.kind()
                    ),
                    start - EVENT_MARGIN_S,
                    end + EVENT_MARGIN_S,
                )
            })
            .collect()
    };
    for (title, from, to) in windows {
        let inside: Vec<Sample> = samples
            .iter()
            .filter(|s| (from..=to).contains(&s.time_s))
            .copied()
            .collect();
        let threshold = sink.threshold_deg;
        let red = RGBColor(230, 60, 60);
        let plot = Plot {
            title: &title,
            y_label: "measured − predicted, °",
            lines: vec![
                line("pitch", color, 2, &inside, |s| s.residual_pitch),
                line("roll", shade(color), 1, &inside, |s| s.residual_roll),
            ],
            guides: vec![
                (threshold, red),
                (-threshold, red),
                (0.0, RGBColor(200, 200, 200)),
            ],
        };
        let _ = writeln!(
            out,
            "<figure class=\"residual\" data-drone=\"{}\">{}<figcaption>{}</figcaption></figure>",
            esc(name),
            plot.svg(1000, 220)?,
            esc(&title)
        );
    }
    Ok(())
}

fn line(
    name: &str,
    color: RGBColor,
    width: u32,
    samples: &[Sample],
    value: fn(&Sample) -> f32,
) -> Line {
    Line {
        name: name.to_owned(),
        color,
        width,
        points: samples
            .iter()
            .map(|s| (s.time_s, f64::from(value(s))))
            .collect(),
    }
}

fn span_of(e: &TwinEvent) -> (f64, f64) {
    match *e {
        TwinEvent::Deviation { start_s, end_s, .. }
        | TwinEvent::Mocap { start_s, end_s, .. }
        | TwinEvent::Disturbance { start_s, end_s, .. } => (start_s, end_s),
    }
}

/// The drone's colour, the same as in the viewer.
fn drone_rgb(i: usize) -> RGBColor {
    let [r, g, b, _] = crate::rerun_sink::drone_color(i).0.to_array();
    RGBColor(r, g, b)
}

fn shade(c: RGBColor) -> RGBColor {
    let [r, g, b, _] = crate::rerun_sink::shade(rerun::Color::from_rgb(c.0, c.1, c.2), 0.55)
        .0
        .to_array();
    RGBColor(r, g, b)
}

/// Text for HTML content and attribute values.
fn esc(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            _ => out.push(c),
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn text_is_escaped() {
        assert_eq!(esc("a<b & \"c\">"), "a&lt;b &amp; &quot;c&quot;&gt;");
    }
}
