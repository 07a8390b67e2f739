//! The report as a JUnit XML file for CI.

use std::fmt::Write as _;

use super::{DroneReport, EventReport, Report, ResidualSummary, judging};
use crate::engine::Axis;

/// A JUnit XML file for CI: one test case per drone and angle (fails on a deviation event)
/// and one per drone for external disturbances.
pub fn junit_xml(report: &Report) -> String {
    let mut cases = String::new();
    let mut failures = 0;
    let mut tests = 0;
    for d in &report.drones {
        for (axis, summary) in [(Axis::Roll, &d.roll), (Axis::Pitch, &d.pitch)] {
            tests += 1;
            failures += deviation_case(&mut cases, report, d, axis, summary);
        }
        tests += 1;
        failures += disturbance_case(&mut cases, report, d);
    }
    for drone in &report.missing_drones {
        tests += 1;
        let _ = writeln!(
            cases,
            "    <testcase classname=\"quadtwin.input\" name=\"{} has poses\" time=\"0\"><skipped \
             message=\"no pose in the recording: left out of the twin (--allow-missing-drones)\"/></testcase>",
            xml_escape(drone)
        );
    }
    let mocap: Vec<String> = report
        .events
        .iter()
        .filter(|e| e.kind == "mocap")
        .map(|e| e.text.clone())
        .chain(
            report
                .drones
                .iter()
                .map(|d| judging::describe(&d.name, d.judged_from_s, &d.not_judged)),
        )
        .collect();
    format!(
        "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<testsuites>\n  <testsuite name=\"quadtwin replay {}\" tests=\"{tests}\" failures=\"{failures}\" errors=\"0\" time=\"{:.3}\">\n{cases}    <system-out>{}</system-out>\n  </testsuite>\n</testsuites>\n",
        xml_escape(&report.input),
        report.duration_s,
        xml_escape(&mocap.join("\n"))
    )
}

/// The test case of drone `d`'s `axis`: failed by its deviation events, skipped when the drone
/// was never judged; the failures it adds.
fn deviation_case(
    cases: &mut String,
    report: &Report,
    d: &DroneReport,
    axis: Axis,
    summary: &ResidualSummary,
) -> u32 {
    let mut failures = 0;
    let failing: Vec<&EventReport> = report
        .events
        .iter()
        .filter(|e| {
            e.kind == "deviation" && e.drone == d.name && e.detail.as_deref() == Some(axis.name())
        })
        .collect();
    let name = format!("{} {} follows the twin", d.name, axis.name());
    let _ = write!(
        cases,
        "    <testcase classname=\"quadtwin.deviation\" name=\"{}\" time=\"0\">",
        xml_escape(&name)
    );
    if d.judged_from_s.is_none() {
        let _ = write!(
            cases,
            "<skipped message=\"never judged: the twin did not converge\"/>"
        );
    } else if !failing.is_empty() {
        failures += 1;
        let text: Vec<String> = failing.iter().map(|e| e.text.clone()).collect();
        let _ = write!(
            cases,
            "<failure message=\"{} deviation event(s), residual max {:.2}°\">{}</failure>",
            failing.len(),
            summary.max_deg,
            xml_escape(&text.join("\n"))
        );
    }
    cases.push_str("</testcase>\n");
    failures
}

/// The test case of drone `d`'s external forces, failed by its disturbance events; the
/// failures it adds.
fn disturbance_case(cases: &mut String, report: &Report, d: &DroneReport) -> u32 {
    let mut failures = 0;
    let pushes: Vec<&EventReport> = report
        .events
        .iter()
        .filter(|e| e.kind == "disturbance" && e.drone == d.name)
        .collect();
    let name = format!("{} free of external forces", d.name);
    let _ = write!(
        cases,
        "    <testcase classname=\"quadtwin.disturbance\" name=\"{}\" time=\"0\">",
        xml_escape(&name)
    );
    if !pushes.is_empty() {
        failures += 1;
        let text: Vec<String> = pushes.iter().map(|e| e.text.clone()).collect();
        let _ = write!(
            cases,
            "<failure message=\"{} disturbance event(s)\">{}</failure>",
            pushes.len(),
            xml_escape(&text.join("\n"))
        );
    }
    cases.push_str("</testcase>\n");
    failures
}

fn xml_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}
