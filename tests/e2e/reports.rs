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
    for row in 1..=6 {
        assert!(
            out.contains(&format!("table1-{row}")),
            "row {row} missing:\n{out}"
        );
    }
}
