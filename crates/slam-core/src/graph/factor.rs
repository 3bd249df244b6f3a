//! The [`Factor`] trait and [`FactorGraph`], a list of boxed factors.

use core::fmt::Debug;

use nalgebra::{DMatrix, DMatrixViewMut, DVector, DVectorViewMut};

use super::keys::KeyId;
use super::noise::NoiseModel;
use super::robust::RobustKernel;
use super::values::Values;
use crate::error::FactorError;

/// A term of the cost: a residual `r(x_1, …, x_k)` on the variables named by [`Factor::keys`],
/// with a noise model and a robust kernel. Its cost is `½ ρ(rᵀ Ω r)`.
///
/// **Contract** for implementors:
/// * [`Factor::evaluate`] writes the *unwhitened* residual (dimension
///   [`Factor::residual_dim`]) and, when asked, one Jacobian block per key, `∂r/∂δx_k` of shape
///   `residual_dim × dim(x_k)`, with respect to the variable's own retraction
///   ([`crate::graph::Variable::retract_slice`]). The buffers come with the right shapes.
/// * The noise model has dimension `residual_dim`.
/// * Evaluation is a pure function of the values (no interior mutability), so factors can be
///   linearised in parallel and in any order with identical results.
pub trait Factor: Debug + Send + Sync {
    /// The variables, in the order of the Jacobian blocks.
    fn keys(&self) -> &[KeyId];
    /// Residual dimension.
    fn residual_dim(&self) -> usize;
    /// Residual and, if `jacobians` is given, its Jacobian blocks at `values`.
    fn evaluate(
        &self,
        values: &Values,
        residual: DVectorViewMut<'_, f64>,
        jacobians: Option<&mut [DMatrixViewMut<'_, f64>]>,
    ) -> Result<(), FactorError>;
    /// The Gaussian noise model of the residual.
    fn noise_model(&self) -> &NoiseModel;
    /// The robust kernel (default: none).
    fn robust_kernel(&self) -> RobustKernel {
        RobustKernel::none()
    }
}

/// A factor's residual and Jacobian blocks in owned storage.
#[derive(Clone, Debug, PartialEq)]
pub struct Linearization {
    /// Unwhitened residual.
    pub residual: DVector<f64>,
    /// One block per key, `residual_dim × dim(key)`.
    pub jacobians: Vec<DMatrix<f64>>,
}

impl Linearization {
    /// Evaluates `factor` at `values` into freshly allocated, correctly shaped buffers.
    pub fn of(factor: &dyn Factor, values: &Values) -> Result<Self, FactorError> {
        let m = factor.residual_dim();
        check_noise_dim(factor)?;
        let mut jacobians = factor
            .keys()
            .iter()
            .map(|k| values.dim(*k).map(|d| DMatrix::zeros(m, d)))
            .collect::<Result<Vec<_>, _>>()?;
        let mut residual = DVector::zeros(m);
        {
            let mut views: Vec<DMatrixViewMut<'_, f64>> =
                jacobians.iter_mut().map(|j| j.as_view_mut()).collect();
            factor.evaluate(values, residual.as_view_mut(), Some(&mut views))?;
        }
        if residual.iter().chain(jacobians.iter().flat_map(|j| j.iter())).any(|v| !v.is_finite()) {
            return Err(FactorError::NonFinite { keys: factor.keys().to_vec() });
        }
        Ok(Self { residual, jacobians })
    }
}

fn check_noise_dim(factor: &dyn Factor) -> Result<(), FactorError> {
    let (m, n) = (factor.residual_dim(), factor.noise_model().dim());
    if m != n {
        return Err(FactorError::Shape(format!(
            "residual has dimension {m} but the noise model has dimension {n}"
        )));
    }
    Ok(())
}

/// The unwhitened residual of `factor` at `values`.
pub fn residual(factor: &dyn Factor, values: &Values) -> Result<DVector<f64>, FactorError> {
    check_noise_dim(factor)?;
    let mut r = DVector::zeros(factor.residual_dim());
    factor.evaluate(values, r.as_view_mut(), None)?;
    if r.iter().any(|v| !v.is_finite()) {
        return Err(FactorError::NonFinite { keys: factor.keys().to_vec() });
    }
    Ok(r)
}

/// The cost `½ ρ(rᵀ Ω r)` of `factor` at `values`.
pub fn cost(factor: &dyn Factor, values: &Values) -> Result<f64, FactorError> {
    let r = residual(factor, values)?;
    let s = factor.noise_model().squared_norm(r.as_view());
    Ok(0.5 * factor.robust_kernel().rho(s))
}

/// A list of factors: the cost function `Σ ½ ρ(rᵀ Ω r)` to minimise over [`Values`].
#[derive(Debug, Default)]
pub struct FactorGraph {
    factors: Vec<Box<dyn Factor>>,
}

impl FactorGraph {
    /// No factors.
    pub fn new() -> Self {
        Self::default()
    }
    /// Appends a factor, returning its index.
    pub fn add(&mut self, factor: impl Factor + 'static) -> usize {
        self.add_boxed(Box::new(factor))
    }
    /// Appends a boxed factor, returning its index.
    pub fn add_boxed(&mut self, factor: Box<dyn Factor>) -> usize {
        self.factors.push(factor);
        self.factors.len() - 1
    }
    /// Number of factors.
    pub fn len(&self) -> usize {
        self.factors.len()
    }
    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.factors.is_empty()
    }
    /// The factors in insertion order.
    pub fn factors(&self) -> &[Box<dyn Factor>] {
        &self.factors
    }
    /// The factors, owned, in insertion order (to rebuild a graph in another order, such as
    /// an incremental replay).
    pub fn into_factors(self) -> Vec<Box<dyn Factor>> {
        self.factors
    }
    /// Checks that every key of every factor is in `values` and every noise model has the
    /// residual's dimension; the error names the first offender.
    pub fn check(&self, values: &Values) -> Result<(), FactorError> {
        for f in &self.factors {
            check_noise_dim(f.as_ref())?;
            for k in f.keys() {
                values.dim(*k)?;
            }
        }
        Ok(())
    }
    /// Total cost `Σ ½ ρ(rᵀ Ω r)` (summed in insertion order, so it is reproducible).
    pub fn cost(&self, values: &Values) -> Result<f64, FactorError> {
        self.factors.iter().map(|f| cost(f.as_ref(), values)).sum()
    }
}
