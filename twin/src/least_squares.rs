//! Least squares for the calibration and the diagnosis: the `levenberg-marquardt` crate's
//! trust-region LM over residual and Jacobian functions. The crate is built on nalgebra 0.34,
//! so its vectors are `nalgebra_lm`'s.

use std::cell::RefCell;

use levenberg_marquardt::{LeastSquaresProblem, LevenbergMarquardt, MinimizationReport};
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
    let problem = Problem {
        residuals,
        jacobian,
        x: DVector::from_column_slice(x0),
        at_x: RefCell::new(None),
    };
    let (problem, report) = LevenbergMarquardt::new()
        .with_patience(patience.max(1))
        .with_xtol(1e-6)
        .with_ftol(1e-7)
        .minimize(problem);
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
        let r0 = self.residuals()?;
        (self.jacobian)(self.x.as_slice(), &r0)
    }
}
