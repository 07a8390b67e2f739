//! The formation report of `quadtwin check`: what the paper's analysis says of a scenario.

use std::fmt::Write as _;

use quadtwin_model::scenario::Scenario;

/// A human-readable report of the formation: topology, G, eigenvalues, controller bounds and
/// Proposition 5.
pub fn formation_report(scenario: &Scenario) -> String {
    let names: Vec<&str> = scenario.drones.iter().map(|d| d.name.as_str()).collect();
    let mut out = String::new();
    let _ = writeln!(out, "scenario {:?}: {} drones", scenario.name, names.len());
    write_topology(&mut out, scenario, &names);
    write_controller(&mut out, scenario);
    let _ = writeln!(out, "feed-forward Xdd^d: {:?}", scenario.feed_forward);
    let _ = writeln!(
        out,
        "desired-attitude derivatives: {:?}",
        scenario.desired_derivatives
    );
    let _ = writeln!(out, "reference: {}", scenario.reference.describe());
    let _ = writeln!(
        out,
        "mocap: {:.0} Hz, latency {:.1} ms, {} glitch(es), {} tracking loss(es)",
        scenario.mocap.rate_hz,
        scenario.mocap.latency_s * 1e3,
        scenario.mocap.glitches.len(),
        scenario.mocap.tracking_losses.len()
    );
    for f in &scenario.faults {
        let _ = writeln!(
            out,
            "fault on {}: {} from {:.2} s to {:.2} s",
            names[f.drone],
            f.kind.label(),
            f.start_s,
            f.end_s
        );
    }
    out
}

/// The drones (role, offset, neighbours), G (eq. 1) and its eigenvalues.
fn write_topology(out: &mut String, scenario: &Scenario, names: &[&str]) {
    let graph = &scenario.graph;
    for (i, d) in scenario.drones.iter().enumerate() {
        let neighbours: Vec<&str> = graph.neighbours(i).iter().map(|&j| names[j]).collect();
        let role = if graph.is_leader(i) {
            "leader  "
        } else {
            "follower"
        };
        let _ = writeln!(
            out,
            "  {:<8} {role} offset ({:+.3}, {:+.3}) m  neighbours: {}",
            d.name,
            d.offset_m.x,
            d.offset_m.y,
            neighbours.join(", ")
        );
    }
    let _ = writeln!(out, "interaction matrix G = G^D - G^A + G^L (eq. 1):");
    let g = graph.interaction_matrix();
    for row in g.row_iter() {
        let cells: Vec<String> = row.iter().map(|v| format!("{:5.1}", v + 0.0)).collect(); // + 0.0: no "-0.0"
        let _ = writeln!(out, "  [{}]", cells.join(" "));
    }
    let eig: Vec<String> = graph
        .eigenvalues()
        .iter()
        .map(|v| format!("{v:.4}"))
        .collect();
    let _ = writeln!(
        out,
        "eigenvalues of G: {}  (lambda_min = {:.4}, positive-definite: {})",
        eig.join(", "),
        graph.lambda_min(),
        graph.lambda_min() > 0.0
    );
    if let Ok(eig) = graph.normalized_eigenvalues() {
        let eig: Vec<String> = eig.iter().map(|v| format!("{v:.4}")).collect();
        let _ = writeln!(
            out,
            "eigenvalues of normalized G (Prop. 3, real): {}",
            eig.join(", ")
        );
    }
}

/// The formation controller, its bound (Prop. 4) and Proposition 5.
fn write_controller(out: &mut String, scenario: &Scenario) {
    let c = &scenario.controller;
    let _ = writeln!(out, "formation controller: {c:?}");
    let _ = writeln!(
        out,
        "  |u - Xdd^d| <= {:.3} m/s^2 (Prop. 4)",
        c.feedback_bound()
    );
    if let Some(p5) = c.proposition5() {
        let verdict = if p5.holds() {
            "holds"
        } else {
            "does NOT hold: global asymptotic stability of eq. 18 is not guaranteed"
        };
        let _ = writeln!(
            out,
            "  Prop. 5: k1 = {:.3} >= eta1*k2*M = {:.3}: {verdict}",
            p5.k1, p5.bound
        );
    }
}
