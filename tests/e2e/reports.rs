use crate::support::{quadtwin_ok, scenario};

#[test]
fn check_reports_the_paper_ring_and_proposition_5() {
    let out = quadtwin_ok(&["check", scenario("paper-circle.toml").to_str().unwrap()]);
    assert!(out.contains("uav1     leader"), "{out}");
    assert!(
        out.contains("uav3     follower") && out.contains("neighbours: uav2, uav4"),
        "{out}"
    );
    // λmin(G) of the ring with UAV 1 leading, the smallest root of λ³ − 7λ² + 12λ − 2.
    assert!(out.contains("lambda_min = 0.1864"), "{out}");
    assert!(
        out.contains("k1 = 1.500 >= eta1*k2*M = 0.300: holds"),
        "{out}"
    );
}

#[test]
fn every_bundled_scenario_validates() {
    let dir = crate::support::root().join("data/scenarios");
    let mut count = 0;
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "toml") {
            quadtwin_ok(&["check", path.to_str().unwrap()]);
            count += 1;
        }
    }
    assert!(count >= 5, "{count} scenarios");
}

#[test]
fn paper_prints_one_row_per_table_i_controller() {
    let out = quadtwin_ok(&["paper"]);
    let families = [
        "bounded PD",
        "bounded PD, high gain",
        "CNF",
        "CNF",
        "nested",
        "added",
    ];
    for (row, family) in (1..=6).zip(families) {
        let line = out
            .lines()
            .find(|l| l.starts_with(&format!("{row:>3}  {family} ")))
            .unwrap_or_else(|| panic!("row {row} ({family}) missing:\n{out}"));
        // rise, overshoot, settling, two variations, max |u|, Prop. 5: every number is printed.
        let numbers = line
            .split_whitespace()
            .filter(|w| w.parse::<f64>().is_ok())
            .count();
        assert!(numbers >= 6, "{line}");
    }
    // The CNF rows 3 and 4 violate Proposition 5's gain condition, and the table says so.
    assert_eq!(out.matches("violated").count(), 2, "{out}");
}
