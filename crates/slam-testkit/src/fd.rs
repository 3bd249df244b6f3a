//! Finite-difference Jacobians (central differences) and their comparison with analytic ones.

use core::fmt;

use nalgebra::{DMatrix, DVector, SMatrix, SVector};
use slam_core::graph::{Factor, Linearization, Values, residual};
use slam_core::{FactorError, Variable};

/// Central-difference Jacobian of `f: ℝᴺ → ℝᴹ` at `x` with step `h`.
pub fn numerical_jacobian<const N: usize, const M: usize>(
    f: impl Fn(&SVector<f64, N>) -> SVector<f64, M>,
    x: &SVector<f64, N>,
    h: f64,
) -> SMatrix<f64, M, N> {
    let mut j = SMatrix::<f64, M, N>::zeros();
    for k in 0..N {
        let mut xp = *x;
        let mut xm = *x;
        xp[k] += h;
        xm[k] -= h;
        j.set_column(k, &((f(&xp) - f(&xm)) / (2.0 * h)));
    }
    j
}

/// Central-difference Jacobian of a map between manifolds, `f: X → Y`, with respect to the
/// variables' own charts: column `k` is
/// `(f(x) ⊖ f(x ⊕ h eₖ) − f(x) ⊖ f(x ⊕ −h eₖ)) / 2h`, with `a ⊖ b` = `a.local_slice(b)`.
pub fn numerical_jacobian_manifold<X: Variable, Y: Variable>(
    f: impl Fn(&X) -> Y,
    x: &X,
    h: f64,
) -> DMatrix<f64> {
    let y0 = f(x);
    let mut j = DMatrix::zeros(Y::DIM, X::DIM);
    let mut delta = vec![0.0; X::DIM];
    let mut yp = vec![0.0; Y::DIM];
    let mut ym = vec![0.0; Y::DIM];
    for k in 0..X::DIM {
        delta[k] = h;
        y0.local_slice(&f(&x.retract_slice(&delta)), &mut yp);
        delta[k] = -h;
        y0.local_slice(&f(&x.retract_slice(&delta)), &mut ym);
        delta[k] = 0.0;
        for r in 0..Y::DIM {
            j[(r, k)] = (yp[r] - ym[r]) / (2.0 * h);
        }
    }
    j
}

/// Where an analytic Jacobian and its finite-difference estimate disagree.
#[derive(Clone, Debug)]
pub struct JacobianMismatch {
    /// What was compared.
    pub name: String,
    /// Row of the worst entry.
    pub row: usize,
    /// Column of the worst entry.
    pub col: usize,
    /// Analytic value there.
    pub analytic: f64,
    /// Numerical value there.
    pub numerical: f64,
    /// The analytic matrix.
    pub analytic_matrix: DMatrix<f64>,
    /// The numerical matrix.
    pub numerical_matrix: DMatrix<f64>,
    /// The tolerance used.
    pub tol: f64,
}

impl fmt::Display for JacobianMismatch {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{}: entry ({}, {}) analytic {:e} vs numerical {:e} (tolerance {:e} · (1 + |numerical|))\n\
             analytic:{}numerical:{}",
            self.name,
            self.row,
            self.col,
            self.analytic,
            self.numerical,
            self.tol,
            self.analytic_matrix,
            self.numerical_matrix
        )
    }
}

/// Compares two Jacobians entry-wise with the mixed test `|a − n| ≤ tol · (1 + |n|)`; on failure
/// the error names the worst entry and carries both matrices. Shapes must agree (a shape
/// mismatch is reported as a mismatch at `(usize::MAX, usize::MAX)`).
pub fn compare_jacobians(
    name: &str,
    analytic: &DMatrix<f64>,
    numerical: &DMatrix<f64>,
    tol: f64,
) -> Result<(), Box<JacobianMismatch>> {
    let mismatch = |row, col, a, n| {
        Box::new(JacobianMismatch {
            name: name.to_owned(),
            row,
            col,
            analytic: a,
            numerical: n,
            analytic_matrix: analytic.clone(),
            numerical_matrix: numerical.clone(),
            tol,
        })
    };
    if analytic.shape() != numerical.shape() {
        return Err(mismatch(usize::MAX, usize::MAX, f64::NAN, f64::NAN));
    }
    let mut worst: Option<(usize, usize, f64)> = None;
    for c in 0..analytic.ncols() {
        for r in 0..analytic.nrows() {
            let (a, n) = (analytic[(r, c)], numerical[(r, c)]);
            let excess = (a - n).abs() / (1.0 + n.abs());
            let bad = excess.is_nan() || excess > tol;
            if bad && worst.is_none_or(|w| excess > w.2 || w.2.is_nan()) {
                worst = Some((r, c, excess));
            }
        }
    }
    match worst {
        None => Ok(()),
        Some((r, c, _)) => Err(mismatch(r, c, analytic[(r, c)], numerical[(r, c)])),
    }
}

/// Checks every Jacobian block of `factor` at `values` against central differences of its
/// residual, perturbing each variable through [`Values::retract`].
pub fn check_factor_jacobians(
    factor: &dyn Factor,
    values: &Values,
    h: f64,
    tol: f64,
) -> Result<(), String> {
    let lin = Linearization::of(factor, values).map_err(|e| e.to_string())?;
    for (block, key) in factor.keys().iter().enumerate() {
        let dim = values.dim(*key).map_err(|e| e.to_string())?;
        let mut numerical = DMatrix::zeros(factor.residual_dim(), dim);
        for k in 0..dim {
            let eval = |step: f64| -> Result<DVector<f64>, FactorError> {
                let mut v = values.clone();
                let mut delta = vec![0.0; dim];
                delta[k] = step;
                v.retract(*key, &delta)?;
                residual(factor, &v)
            };
            let rp = eval(h).map_err(|e| e.to_string())?;
            let rm = eval(-h).map_err(|e| e.to_string())?;
            numerical.set_column(k, &((rp - rm) / (2.0 * h)));
        }
        compare_jacobians(&format!("∂r/∂{key}"), &lin.jacobians[block], &numerical, tol)
            .map_err(|m| m.to_string())?;
    }
    Ok(())
}
