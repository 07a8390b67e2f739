//! Per-axis formation controllers: the CNF controller (eqs. 15, 16, 23) and the comparison
//! controllers of Table I.
//!
//! Every controller returns the feedback part u_i − Ẍ_i^d; the feed-forward Ẍ_i^d is added by
//! the caller (see [`crate::feedforward`]). The same function serves the X axis (eq. 15) and the
//! Y axis (eq. 23, Remark 1).

/// A bounded per-axis formation controller. Gains are dimensionless as in the paper
/// (`k1` in 1/s², `k2` in 1/s once `ū = k2 ė + k1 e` is read in m/s²/M).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum AxisController {
    /// Bounded PD, Table I rows 1–2: u = −M tanh(k2 ė + k1 e).
    BoundedPd {
        /// Bound M, m/s².
        m: f64,
        /// Position gain k1.
        k1: f64,
        /// Rate gain k2.
        k2: f64,
    },
    /// Composite nonlinear feedback, eqs. (15) and (16), Table I rows 3–4:
    /// u = −M tanh(k2 ė + k1 e) − M tanh(k_N ė), k_N = η1 exp(−η2 e²).
    Cnf {
        /// Bound M, m/s².
        m: f64,
        /// Position gain k1.
        k1: f64,
        /// Rate gain k2.
        k2: f64,
        /// η1 ≥ 0: peak of the nonlinear damping gain.
        eta1: f64,
        /// η2 > 0: how fast the nonlinear damping fades with the error.
        eta2: f64,
    },
    /// Nested saturation, Table I row 5: u = −M tanh(a tanh(k2 ė + k1 e) + b ė).
    Nested {
        /// Bound M, m/s².
        m: f64,
        /// Position gain k1.
        k1: f64,
        /// Rate gain k2.
        k2: f64,
        /// Inner weight a (0.5 in Table I).
        inner_gain: f64,
        /// Rate weight b (2 in Table I).
        rate_gain: f64,
    },
    /// Added saturations with a constant damping gain, Table I row 6:
    /// u = −M tanh(k2 ė + k1 e) − M tanh(c ė).
    Added {
        /// Bound M of each term, m/s².
        m: f64,
        /// Position gain k1.
        k1: f64,
        /// Rate gain k2.
        k2: f64,
        /// Constant damping gain c (4.5 in Table I).
        rate_gain: f64,
    },
}

/// A named row of Table I.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TablePreset {
    /// Row number in Table I (1–6).
    pub row: u8,
    /// Name used in configs and reports, e.g. `table1-4`.
    pub name: &'static str,
    /// The row's family, in words.
    pub family: &'static str,
}

/// The six rows of Table I, in order.
pub const TABLE_I: [TablePreset; 6] = [
    TablePreset {
        row: 1,
        name: "table1-1",
        family: "bounded PD",
    },
    TablePreset {
        row: 2,
        name: "table1-2",
        family: "bounded PD, high gain",
    },
    TablePreset {
        row: 3,
        name: "table1-3",
        family: "CNF",
    },
    TablePreset {
        row: 4,
        name: "table1-4",
        family: "CNF",
    },
    TablePreset {
        row: 5,
        name: "table1-5",
        family: "nested",
    },
    TablePreset {
        row: 6,
        name: "table1-6",
        family: "added",
    },
];

/// Outcome of checking Proposition 5's gain condition k1 ≥ η1·k2·M.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Prop5Check {
    /// k1 of the controller.
    pub k1: f64,
    /// The bound η1·k2·M that k1 must reach.
    pub bound: f64,
}

impl Prop5Check {
    /// Whether k1 ≥ η1·k2·M, so that the origin of eq. (18) is globally asymptotically stable.
    pub fn holds(&self) -> bool {
        self.k1 >= self.bound
    }
}

impl AxisController {
    /// Table I row `row` (1–6) with the gains printed there.
    ///
    /// Table I prints exp(−20 e) where eq. (16) has exp(−η2 e²); we read it as
    /// exp(−20 e²) (ERRATA 1): k_N must be even in e to be a damping gain. Row 4's factor 5 is η1.
    pub fn table_i(row: u8) -> Option<Self> {
        Some(match row {
            1 => Self::BoundedPd {
                m: 4.0,
                k1: 0.5,
                k2: 0.5,
            },
            2 => Self::BoundedPd {
                m: 4.0,
                k1: 3.0,
                k2: 10.0,
            },
            3 => Self::Cnf {
                m: 2.0,
                k1: 0.1,
                k2: 0.5,
                eta1: 1.0,
                eta2: 20.0,
            },
            4 => Self::Cnf {
                m: 2.0,
                k1: 0.5,
                k2: 0.5,
                eta1: 5.0,
                eta2: 20.0,
            },
            5 => Self::Nested {
                m: 4.0,
                k1: 10.0,
                k2: 5.0,
                inner_gain: 0.5,
                rate_gain: 2.0,
            },
            6 => Self::Added {
                m: 2.0,
                k1: 8.0,
                k2: 6.5,
                rate_gain: 4.5,
            },
            _ => return None,
        })
    }

    /// The Table I row of a preset name such as `table1-4`.
    pub fn preset(name: &str) -> Option<Self> {
        TABLE_I
            .iter()
            .find(|p| p.name == name)
            .and_then(|p| Self::table_i(p.row))
    }

    /// The paper's circle experiment gains (Section IV-B.2): CNF, M=3, k1=1.5, k2=0.1, η1=1, η2=10.
    pub fn paper_circle() -> Self {
        Self::Cnf {
            m: 3.0,
            k1: 1.5,
            k2: 0.1,
            eta1: 1.0,
            eta2: 10.0,
        }
    }

    /// The variant's name in a scenario file (`controller.variant`).
    pub fn variant(&self) -> &'static str {
        match self {
            Self::BoundedPd { .. } => "bounded-pd",
            Self::Cnf { .. } => "cnf",
            Self::Nested { .. } => "nested",
            Self::Added { .. } => "added",
        }
    }

    /// The gains with their keys in a scenario file (`controller.<key>`), in the file's order.
    pub fn gains(&self) -> Vec<(&'static str, f64)> {
        let (m, k1, k2, more) = match *self {
            Self::BoundedPd { m, k1, k2 } => (m, k1, k2, vec![]),
            Self::Cnf {
                m,
                k1,
                k2,
                eta1,
                eta2,
            } => (m, k1, k2, vec![("eta1", eta1), ("eta2", eta2)]),
            Self::Nested {
                m,
                k1,
                k2,
                inner_gain,
                rate_gain,
            } => (
                m,
                k1,
                k2,
                vec![("inner_gain", inner_gain), ("rate_gain", rate_gain)],
            ),
            Self::Added {
                m,
                k1,
                k2,
                rate_gain,
            } => (m, k1, k2, vec![("rate_gain", rate_gain)]),
        };
        [("m", m), ("k1", k1), ("k2", k2)]
            .into_iter()
            .chain(more)
            .collect()
    }

    /// The feedback part of u, i.e. u − Ẍ^d, for error `e` (m) and rate `e_dot` (m/s).
    pub fn feedback(&self, e: f64, e_dot: f64) -> f64 {
        match *self {
            Self::BoundedPd { m, k1, k2 } => -m * (k2 * e_dot + k1 * e).tanh(),
            Self::Cnf {
                m,
                k1,
                k2,
                eta1,
                eta2,
            } => {
                let rho = nonlinear_gain(eta1, eta2, e) * e_dot;
                -m * (k2 * e_dot + k1 * e).tanh() - m * rho.tanh()
            }
            Self::Nested {
                m,
                k1,
                k2,
                inner_gain,
                rate_gain,
            } => -m * (inner_gain * (k2 * e_dot + k1 * e).tanh() + rate_gain * e_dot).tanh(),
            Self::Added {
                m,
                k1,
                k2,
                rate_gain,
            } => -m * (k2 * e_dot + k1 * e).tanh() - m * (rate_gain * e_dot).tanh(),
        }
    }

    /// Supremum of |feedback|: M for single-tanh forms, 2M for added forms. With Proposition 4,
    /// |u| ≤ this bound + |Ẍ^d|.
    pub fn feedback_bound(&self) -> f64 {
        match *self {
            Self::BoundedPd { m, .. } | Self::Nested { m, .. } => m,
            Self::Cnf { m, .. } | Self::Added { m, .. } => 2.0 * m,
        }
    }

    /// Proposition 5's condition k1 ≥ η1·k2·M, for the CNF controller only.
    pub fn proposition5(&self) -> Option<Prop5Check> {
        match *self {
            Self::Cnf {
                m, k1, k2, eta1, ..
            } => Some(Prop5Check {
                k1,
                bound: eta1 * k2 * m,
            }),
            _ => None,
        }
    }

    /// Lyapunov function V of eq. (19) for the CNF controller: ln cosh(ū) + k1/(2M) ė².
    pub fn lyapunov(&self, e: f64, e_dot: f64) -> Option<f64> {
        match *self {
            Self::Cnf { m, k1, k2, .. } => {
                Some(ln_cosh(k2 * e_dot + k1 * e) + k1 / (2.0 * m) * e_dot * e_dot)
            }
            _ => None,
        }
    }

    /// dV/dt along the nominal error dynamics ë = u − Ẍ^d (eq. 18), as in eq. (20).
    pub fn lyapunov_rate(&self, e: f64, e_dot: f64) -> Option<f64> {
        match *self {
            Self::Cnf {
                m,
                k1,
                k2,
                eta1,
                eta2,
            } => {
                let t_u = (k2 * e_dot + k1 * e).tanh();
                let t_rho = (nonlinear_gain(eta1, eta2, e) * e_dot).tanh();
                Some(-k2 * m * t_u * t_u - k2 * m * t_u * t_rho - k1 * e_dot * t_rho)
            }
            _ => None,
        }
    }
}

/// Nonlinear CNF gain k_N = η1 exp(−η2 e²), eq. (16).
pub fn nonlinear_gain(eta1: f64, eta2: f64, e: f64) -> f64 {
    eta1 * (-eta2 * e * e).exp()
}

/// ln cosh(x) without overflow for large |x|.
fn ln_cosh(x: f64) -> f64 {
    let a = x.abs();
    a + (-2.0 * a).exp().ln_1p() - std::f64::consts::LN_2
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cnf_feedback_by_hand() {
        let c = AxisController::paper_circle();
        // e = 0.2, ė = −0.5: ū = 0.1·(−0.5) + 1.5·0.2 = 0.25; k_N = exp(−10·0.04) = 0.670320;
        // ρ = −0.335160; u = −3 tanh(0.25) − 3 tanh(−0.335160).
        let expected = -3.0 * 0.25f64.tanh() - 3.0 * (-0.5 * (-0.4f64).exp()).tanh();
        assert!((c.feedback(0.2, -0.5) - expected).abs() < 1e-15);
        assert!((expected - 0.234_692_927_748_6).abs() < 1e-12, "{expected}");
    }

    #[test]
    fn table_rows_by_hand() {
        let e = 0.3;
        let ed = 0.4;
        let ub = |k1: f64, k2: f64| k2 * ed + k1 * e;
        let row = |r| AxisController::table_i(r).unwrap().feedback(e, ed);
        assert!((row(1) - (-4.0 * ub(0.5, 0.5).tanh())).abs() < 1e-15);
        assert!((row(2) - (-4.0 * ub(3.0, 10.0).tanh())).abs() < 1e-15);
        let kn3 = (-20.0 * e * e).exp();
        assert!((row(3) - (-2.0 * ub(0.1, 0.5).tanh() - 2.0 * (kn3 * ed).tanh())).abs() < 1e-15);
        assert!(
            (row(4) - (-2.0 * ub(0.5, 0.5).tanh() - 2.0 * (5.0 * kn3 * ed).tanh())).abs() < 1e-15
        );
        assert!((row(5) - (-4.0 * (0.5 * ub(10.0, 5.0).tanh() + 2.0 * ed).tanh())).abs() < 1e-15);
        assert!((row(6) - (-2.0 * ub(8.0, 6.5).tanh() - 2.0 * (4.5 * ed).tanh())).abs() < 1e-15);
        assert!(AxisController::table_i(7).is_none());
        assert_eq!(
            AxisController::preset("table1-4"),
            AxisController::table_i(4)
        );
    }

    #[test]
    fn nonlinear_gain_is_even_and_peaks_at_zero_error() {
        assert!((nonlinear_gain(0.4, 10.0, 0.0) - 0.4).abs() < 1e-15);
        assert!((nonlinear_gain(1.0, 10.0, 0.3) - nonlinear_gain(1.0, 10.0, -0.3)).abs() < 1e-15);
        assert!(nonlinear_gain(1.0, 10.0, 1.0) < 1e-4);
    }

    #[test]
    fn proposition5_condition_reported_per_preset() {
        // Circle gains: 1.5 ≥ 1·0.1·3 holds; Table I rows 3 and 4 do not satisfy it.
        assert!(
            AxisController::paper_circle()
                .proposition5()
                .unwrap()
                .holds()
        );
        let row3 = AxisController::table_i(3).unwrap().proposition5().unwrap();
        assert!(!row3.holds() && (row3.bound - 1.0).abs() < 1e-15);
        let row4 = AxisController::table_i(4).unwrap().proposition5().unwrap();
        assert!(!row4.holds() && (row4.bound - 5.0).abs() < 1e-15);
        assert!(AxisController::table_i(1).unwrap().proposition5().is_none());
    }

    #[test]
    fn ln_cosh_matches_naive_form_and_does_not_overflow() {
        for x in [-3.0, -0.5, 0.0, 0.1, 2.0, 10.0] {
            assert!((ln_cosh(x) - f64::cosh(x).ln()).abs() < 1e-12);
        }
        assert!((ln_cosh(1000.0) - (1000.0 - std::f64::consts::LN_2)).abs() < 1e-9);
    }
}
