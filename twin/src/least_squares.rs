//! Least squares for the calibration and the diagnosis: the `levenberg-marquardt` crate's
//! trust-region LM over residual and Jacobian functions. The crate is built on nalgebra 0.34,
//! so its vectors are `nalgebra_lm`'s.

use std::cell::{Cell, RefCell};

use levenberg_marquardt::{
    LeastSquaresProblem, LevenbergMarquardt, MinimizationReport, TerminationReason,
};
pub use nalgebra_lm::{DMatrix, DVector};
use nalgebra_lm::{Dyn, Owned};

/// Residuals at the parameters, `None` if they cannot be evaluated.
pub type Residuals<'a> = dyn Fn(&[f64]) -> Option<DVector<f64>> + 'a;
/// The Jacobian at the parameters, given the residuals there.
pub type Jacobian<'a> = dyn Fn(&[f64], &DVector<f64>) -> Option<DMatrix<f64>> + 'a;

/// Minimizes ½Σr² from `x0` with at most `patience` × (parameters + 1) evaluations; returns
/// the parameters at the end and the optimizer's report.
pub fn minimize(
    x0: &[f64],
    patience: usize,
    residuals: &Residuals<'_>,
    jacobian: &Jacobian<'_>,
) -> (Vec<f64>, MinimizationReport<f64>) {
    let until = Until {
        patience,
        ftol: FTOL,
        max_steps: None,
    };
    minimize_until(x0, until, residuals, jacobian)
}

/// Relative reduction of ½Σr² below which [`minimize`] stops.
pub const FTOL: f64 = 1e-7;

/// When a minimization stops (whichever comes first).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Until {
    /// At most `patience` × (parameters + 1) evaluations of the residuals.
    pub patience: usize,
    /// A step lowered ½Σr² by less than this fraction (a coarse `ftol` gives a quick first
    /// look at a minimum).
    pub ftol: f64,
    /// At most this many accepted steps (`None`: no limit); stopping here reads as the
    /// evaluation limit, [`TerminationReason::LostPatience`].
    pub max_steps: Option<usize>,
}

/// [`minimize`] with the stopping rule `until`.
pub fn minimize_until(
    x0: &[f64],
    until: Until,
    residuals: &Residuals<'_>,
    jacobian: &Jacobian<'_>,
) -> (Vec<f64>, MinimizationReport<f64>) {
    let problem = Problem {
        residuals,
        jacobian,
        x: DVector::from_column_slice(x0),
        at_x: RefCell::new(None),
        // The optimizer takes a Jacobian at the start and after each accepted step.
        jacobians_left: Cell::new(until.max_steps.map(|n| n + 1)),
    };
    let (problem, mut report) = LevenbergMarquardt::new()
        .with_patience(until.patience.max(1))
        .with_xtol(1e-6)
        .with_ftol(until.ftol)
        .minimize(problem);
    // A refused Jacobian stops the optimizer at its last accepted point.
    if problem.jacobians_left.get() == Some(0)
        && report.termination == TerminationReason::User("jacobian")
    {
        report.termination = TerminationReason::LostPatience;
    }
    (problem.x.as_slice().to_vec(), report)
}

/// Forward-difference Jacobian of `residuals` at `x` (residuals `r0` there), step `h`.
pub fn forward_differences(
    residuals: &Residuals<'_>,
    x: &[f64],
    r0: &DVector<f64>,
    h: f64,
) -> Option<DMatrix<f64>> {
    if x.is_empty() {
        return Some(DMatrix::zeros(r0.len(), 0));
    }
    let columns: Option<Vec<DVector<f64>>> = (0..x.len())
        .map(|j| {
            let mut xj = x.to_vec();
            xj[j] += h;
            Some((residuals(&xj)? - r0) / h)
        })
        .collect();
    Some(DMatrix::from_columns(&columns?))
}

/// The problem as the optimizer sees it.
struct Problem<'a> {
    residuals: &'a Residuals<'a>,
    jacobian: &'a Jacobian<'a>,
    x: DVector<f64>,
    /// The residuals at `x`, kept for the Jacobian (the optimizer asks for both).
    at_x: RefCell<Option<DVector<f64>>>,
    /// Jacobians still allowed (`None`: no limit).
    jacobians_left: Cell<Option<usize>>,
}

impl LeastSquaresProblem<f64, Dyn, Dyn> for Problem<'_> {
    type ResidualStorage = Owned<f64, Dyn>;
    type JacobianStorage = Owned<f64, Dyn, Dyn>;
    type ParameterStorage = Owned<f64, Dyn>;

    fn set_params(&mut self, x: &DVector<f64>) {
        self.x.copy_from(x);
        self.at_x.replace(None);
    }

    fn params(&self) -> DVector<f64> {
        self.x.clone()
    }

    fn residuals(&self) -> Option<DVector<f64>> {
        if let Some(r) = self.at_x.borrow().as_ref() {
            return Some(r.clone());
        }
        let r = (self.residuals)(self.x.as_slice())?;
        self.at_x.replace(Some(r.clone()));
        Some(r)
    }

    fn jacobian(&self) -> Option<DMatrix<f64>> {
        if let Some(left) = self.jacobians_left.get() {
            self.jacobians_left.set(Some(left.checked_sub(1)?));
            if left == 1 {
                return None;
            }
        }
        let r0 = self.residuals()?;
        (self.jacobian)(self.x.as_slice(), &r0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Rosenbrock's valley as residuals (10(y − x²), 1 − x): many steps from (−1.2, 1).
    fn rosenbrock(x: &[f64]) -> Option<DVector<f64>> {
        Some(DVector::from_vec(vec![
            10.0 * (x[1] - x[0] * x[0]),
            1.0 - x[0],
        ]))
    }

    fn run(until: Until) -> (Vec<f64>, MinimizationReport<f64>) {
        let jacobian = |x: &[f64], r0: &DVector<f64>| forward_differences(&rosenbrock, x, r0, 1e-7);
        minimize_until(&[-1.2, 1.0], until, &rosenbrock, &jacobian)
    }

    #[test]
    fn a_step_limit_stops_at_an_accepted_point_and_reads_as_lost_patience() {
        let free = Until {
            patience: 100,
            ftol: FTOL,
            max_steps: None,
        };
        let (x, report) = run(free);
        assert!(report.termination.was_successful(), "{report:?}");
        assert!(
            (x[0] - 1.0).abs() < 1e-4 && (x[1] - 1.0).abs() < 1e-4,
            "{x:?}"
        );

        let (x2, report2) = run(Until {
            max_steps: Some(2),
            ..free
        });
        assert_eq!(report2.termination, TerminationReason::LostPatience);
        let start_cost = rosenbrock(&[-1.2, 1.0]).map(|r| r.norm_squared() / 2.0);
        let cost = rosenbrock(&x2).map(|r| r.norm_squared() / 2.0);
        // The point returned is the one whose cost the report gives, below the start's.
        assert!((cost.unwrap() - report2.objective_function).abs() < 1e-12);
        assert!(report2.objective_function < start_cost.unwrap());
        assert!(report2.objective_function > report.objective_function);
    }
}
