//! The claims of Section IV-A (Table I, Figs. 3–7), checked against the simulated aggregation
//! of `quadtwin_model::paper`.
//!
//! A claim that holds in simulation is asserted with a margin well inside the measured one. A
//! claim that does not hold is not tuned into passing: its test asserts what the simulation
//! does instead, so that it documents the finding and fails if the behaviour changes.
//!
//! Every row settles with the default vehicle (20 ms motor lag, attitude loop ωn = 20 rad/s,
//! Θ^d through a second-order command filter). Rows 2 and 4–6 have high rate gains near e = 0
//! (row 2: M·k2 = 40 s⁻¹, row 4: M(k2 + η1) = 11 s⁻¹) that turn mocap noise into millimetre
//! jitter, which is what their steady-state total variation measures. Over mocap seeds 1–4 rows
//! 1, 3 and 4 move in the second decimal; row 2 moves most (rise 4.8–5.7 s, settling 44 s to
//! never), so margins are wide where it is involved.
//!
//! Measured (seed 1, 60 s), `cargo test -p quadtwin-model --test paper_claims -- --nocapture`:
//!
//! ```text
//! No.  rise [s]  overshoot [%]  settling [s]  pos. TV [m]  u TV [m/s²]  max|u| [m/s²]
//!   1      3.00           56.1         25.23       0.0012       76.800           2.43
//!   2      5.15           10.1         35.73       0.7527      437.384           4.00
//!   3     21.46            0.0         43.87       0.0117      113.765           0.37
//!   4      4.16            9.4         14.30       0.1974      370.817           1.85
//!   5      3.22           21.9         11.14       0.6221      375.684           3.76
//!   6      2.80           33.6         12.54       0.7355      396.687           4.00
//! ```

#![allow(clippy::unwrap_used)] // helpers outside #[test] fns unwrap too

use std::sync::OnceLock;

use quadtwin_model::paper::{self, ControllerMetrics};

/// Table I flown once for all tests of this binary, the rows on parallel threads (what
/// `paper::reproduce_table_i` does in order; the flights are independent and deterministic).
fn table() -> &'static [ControllerMetrics] {
    static TABLE: OnceLock<Vec<ControllerMetrics>> = OnceLock::new();
    TABLE.get_or_init(|| {
        let rows: Vec<ControllerMetrics> = std::thread::scope(|s| {
            let handles: Vec<_> = (1..=6)
                .map(|n| s.spawn(move || paper::table_i_row(n)))
                .collect();
            handles
                .into_iter()
                .map(|h| h.join().unwrap().unwrap())
                .collect()
        });
        eprintln!("{}", paper::format_table(&rows));
        rows
    })
}

fn row(n: u8) -> &'static ControllerMetrics {
    let r = &table()[usize::from(n) - 1];
    assert_eq!(r.row, n);
    r
}

fn rise(n: u8) -> f64 {
    row(n)
        .rise_time_s
        .unwrap_or_else(|| panic!("row {n} never rises 90 %"))
}

#[test]
fn every_row_is_measured_on_all_eight_drone_axes() {
    assert_eq!(table().len(), 6);
    for r in table() {
        assert_eq!(r.counted_axes, 8, "row {}", r.row);
        assert!(r.rise_time_s.is_some(), "row {} never rises 90 %", r.row);
    }
}

/// Claim (a), Figs. 3–4: CNF overshoots less than bounded PD 1 at comparable rise time.
/// Holds for row 4: 9.4 % vs 56.1 % overshoot (the same over seeds 1–4), rise 4.16 s vs
/// 3.00 s (39 % slower).
#[test]
fn cnf_4_overshoots_less_than_bounded_pd_1_at_comparable_rise_time() {
    let (pd, cnf) = (row(1), row(4));
    assert!(
        cnf.overshoot_percent < pd.overshoot_percent - 30.0,
        "{cnf:?} vs {pd:?}"
    );
    assert!(
        rise(4) < 1.5 * rise(1),
        "rise {} s vs {} s",
        rise(4),
        rise(1)
    );
}

/// Claim (a) for row 3: it does not overshoot (0.0 % vs 56.1 %), but its rise time is not
/// comparable: 21.5 s against 3.0 s, about 7× slower (k1 = 0.1, and k_N = η1 = 1 near e = 0
/// adds damping: ë + 3ė + 0.2e ≈ 0 has a 15 s time constant before the formation coupling).
#[test]
fn cnf_3_does_not_overshoot_but_rises_about_seven_times_slower_than_pd_1() {
    assert!(row(3).overshoot_percent < 1.0, "{:?}", row(3));
    assert!(
        rise(3) > 5.0 * rise(1),
        "rise {} s vs {} s",
        rise(3),
        rise(1)
    );
}

/// Claim (b), Fig. 3: the high-gain PD 2 rises faster than PD 1. It does NOT: it rises in
/// 5.2 s against 3.0 s here (4.8–5.7 s over seeds 1–4). With k2/k1 = 3.3 s the saturated tanh
/// makes the error slide along 10ė + 3e ≈ 0, an exponential of time constant k2/k1 (PD 1: 1 s).
#[test]
fn high_gain_pd_2_rises_slower_than_pd_1() {
    assert!(
        rise(2) > rise(1) + 0.5,
        "rise {} s vs {} s",
        rise(2),
        rise(1)
    );
}

/// Claim (b), Fig. 3: PD 2 oscillates more in steady state. Holds, by far: position total
/// variation 0.75 m vs 0.0012 m per 5 s (mocap noise through the rate gain M·k2 = 40 s⁻¹),
/// command total variation 437 vs 77 m/s²; PD 2 settles at 36 s (44 s to never over seeds)
/// against 25 s.
#[test]
fn high_gain_pd_2_oscillates_more_than_pd_1() {
    let (pd1, pd2) = (row(1), row(2));
    assert!(pd2.steady_position_variation_m > 100.0 * pd1.steady_position_variation_m);
    assert!(pd2.steady_command_variation_m_s2 > 2.0 * pd1.steady_command_variation_m_s2);
    let pd1_settling = pd1.settling_time_s.unwrap();
    assert!(
        pd2.settling_time_s.is_none_or(|t| t > pd1_settling + 10.0),
        "{pd2:?}"
    );
}

/// Claim (c), Fig. 5: nested 5 settles slower than CNF 4, with a similar rise time and
/// slightly bigger overshoots. Only the overshoot holds: nested 5 overshoots more (21.9 % vs
/// 9.4 %; 11–23 % over seeds), but it rises faster (3.2 s vs 4.2 s) and settles SOONER
/// (11.1 s vs 14.3 s; 9.8–11.2 s vs 14.1–14.5 s over seeds), contrary to the figure.
#[test]
fn nested_5_overshoots_more_but_settles_sooner_than_cnf_4() {
    let (cnf, nested) = (row(4), row(5));
    let cnf_settling = cnf.settling_time_s.unwrap();
    let nested_settling = nested.settling_time_s.unwrap();
    assert!(
        nested_settling < cnf_settling - 2.0,
        "{nested:?} vs {cnf:?}"
    );
    assert!(rise(5) < rise(4), "rise {} s vs {} s", rise(5), rise(4));
    assert!(
        nested.overshoot_percent > cnf.overshoot_percent,
        "{nested:?} vs {cnf:?}"
    );
}

/// Fig. 6: CNF 4's commands oscillate much less than nested 5's. They do NOT in this
/// simulation: u total variation 371 vs 376 m/s² per 5 s (ratio 0.99; 0.94–0.98 over seeds).
/// Near e = 0 row 4's rate gain is M(k2 + η1) = 11 s⁻¹, enough to pass mocap noise to u.
#[test]
fn cnf_4_commands_oscillate_about_as_much_as_nested_5() {
    let ratio = row(4).steady_command_variation_m_s2 / row(5).steady_command_variation_m_s2;
    assert!(ratio > 0.6, "u TV ratio 4/5 = {ratio}");
}

/// Claim (d), Fig. 7: added 6 shows more steady-state oscillation than CNF 4. Holds: position
/// total variation 0.74 m vs 0.20 m per 5 s (3.7×; 3.6–3.8× over seeds), the "small and
/// high-frequency oscillations" of the figure. Row 6 still settles into its band sooner
/// (12.5 s vs 14.3 s).
#[test]
fn added_6_oscillates_more_than_cnf_4() {
    let (cnf, added) = (row(4), row(6));
    assert!(added.steady_position_variation_m > 2.5 * cnf.steady_position_variation_m);
    assert!(added.settling_time_s.unwrap() < cnf.settling_time_s.unwrap());
}

/// Table I rows 3 and 4 violate Proposition 5's k1 ≥ η1·k2·M (0.1 < 1, 0.5 < 5), yet both
/// settle (43.9 s and 14.3 s): the condition is sufficient, not necessary.
#[test]
fn rows_3_and_4_violate_proposition_5_and_still_settle() {
    for r in table() {
        let expected = match r.row {
            3 | 4 => Some(false),
            _ => None,
        };
        assert_eq!(r.prop5_holds, expected, "row {}", r.row);
    }
    assert!(row(3).settling_time_s.is_some() && row(4).settling_time_s.is_some());
}

/// Proposition 4: |u| never exceeds the controller's bound (M, or 2M for the added forms) with
/// Ẍ^d = 0.
#[test]
fn commands_stay_within_the_controller_bound() {
    for r in table() {
        let bound = r.controller.feedback_bound();
        assert!(
            r.max_abs_command_m_s2 <= bound + 1e-9,
            "row {}: {} > {bound}",
            r.row,
            r.max_abs_command_m_s2
        );
    }
}

#[test]
fn table_has_a_header_a_rule_and_one_line_per_row() {
    let text = paper::format_table(table());
    let lines: Vec<&str> = text.lines().collect();
    assert!(
        lines[0].contains("rise [s]") && lines[0].contains("max|u| [m/s²]"),
        "{}",
        lines[0]
    );
    assert!(lines[1].chars().all(|c| c == '-'));
    for (k, r) in table().iter().enumerate() {
        assert!(
            lines[2 + k].trim_start().starts_with(&r.row.to_string()),
            "{}",
            lines[2 + k]
        );
    }
}
