//! Gaussian noise models, stored as information matrix and its square root.

use nalgebra::{DMatrix, DMatrixViewMut, DVector, DVectorView, DVectorViewMut};

use crate::error::NoiseModelError;

/// A zero-mean Gaussian noise model on a residual of dimension `dim`: information `Ω` and an
/// upper-triangular square root `W` with `WᵀW = Ω`, so that `‖W r‖² = rᵀ Ω r`.
///
/// **Invariant**: `Ω` is finite, exactly symmetric and positive definite; every constructor
/// checks this and errors otherwise (a non-positive-definite input is never repaired silently).
#[derive(Clone, Debug, PartialEq)]
pub struct NoiseModel {
    information: DMatrix<f64>,
    sqrt_information: DMatrix<f64>,
    diagonal: bool,
}

/// Relative tolerance on `|Ωᵢⱼ − Ωⱼᵢ|` (against `max |Ω|`); within it the matrix is
/// symmetrised as `(Ω + Ωᵀ)/2`.
const SYMMETRY_RTOL: f64 = 1e-9;

impl NoiseModel {
    /// From an information matrix (the inverse covariance).
    pub fn from_information(information: DMatrix<f64>) -> Result<Self, NoiseModelError> {
        let (rows, cols) = information.shape();
        if rows != cols {
            return Err(NoiseModelError::NotSquare { rows, cols });
        }
        if rows == 0 {
            return Err(NoiseModelError::Empty);
        }
        for c in 0..cols {
            for r in 0..rows {
                let value = information[(r, c)];
                if !value.is_finite() {
                    return Err(NoiseModelError::NonFinite { row: r, col: c, value });
                }
            }
        }
        let scale = information.amax();
        for r in 0..rows {
            for c in r + 1..cols {
                let (upper, lower) = (information[(r, c)], information[(c, r)]);
                if (upper - lower).abs() > SYMMETRY_RTOL * scale {
                    return Err(NoiseModelError::NotSymmetric { row: r, col: c, upper, lower });
                }
            }
        }
        let information = (&information + information.transpose()) * 0.5;
        let diagonal = (0..rows).all(|r| (0..cols).all(|c| r == c || information[(r, c)] == 0.0));
        let Some(chol) = information.clone().cholesky() else {
            let min_eigenvalue = information.clone().symmetric_eigenvalues().min();
            return Err(NoiseModelError::NotPositiveDefinite { min_eigenvalue });
        };
        let sqrt_information = chol.l().transpose();
        Ok(Self { information, sqrt_information, diagonal })
    }

    /// From a covariance matrix; its inverse is computed through the Cholesky factor.
    pub fn from_covariance(covariance: DMatrix<f64>) -> Result<Self, NoiseModelError> {
        // Validate the covariance itself first so errors name its entries.
        let probe = Self::from_information(covariance)?;
        let n = probe.dim();
        let Some(inv) = probe.information.clone().cholesky().map(|c| c.inverse()) else {
            return Err(NoiseModelError::NotPositiveDefinite { min_eigenvalue: 0.0 });
        };
        debug_assert_eq!(inv.nrows(), n);
        let inv = (&inv + inv.transpose()) * 0.5;
        Self::from_information(inv)
    }

    /// Independent components with standard deviations `sigmas` (information `diag(1/σ²)`).
    pub fn from_sigmas(sigmas: &[f64]) -> Result<Self, NoiseModelError> {
        if sigmas.is_empty() {
            return Err(NoiseModelError::Empty);
        }
        if let Some((index, &value)) =
            sigmas.iter().enumerate().find(|(_, s)| !(s.is_finite() && **s > 0.0))
        {
            return Err(NoiseModelError::BadSigma { index, value });
        }
        let info = DVector::from_iterator(sigmas.len(), sigmas.iter().map(|s| 1.0 / (s * s)));
        let sqrt = DVector::from_iterator(sigmas.len(), sigmas.iter().map(|s| 1.0 / s));
        Ok(Self {
            information: DMatrix::from_diagonal(&info),
            sqrt_information: DMatrix::from_diagonal(&sqrt),
            diagonal: true,
        })
    }

    /// `dim` independent components with the same standard deviation.
    pub fn isotropic(dim: usize, sigma: f64) -> Result<Self, NoiseModelError> {
        Self::from_sigmas(&vec![sigma; dim])
    }

    /// Unit information (`Ω = I`): the residual is already whitened.
    pub fn unit(dim: usize) -> Result<Self, NoiseModelError> {
        Self::isotropic(dim, 1.0)
    }

    /// Residual dimension.
    pub fn dim(&self) -> usize {
        self.information.nrows()
    }
    /// Whether `Ω` is diagonal.
    pub fn is_diagonal(&self) -> bool {
        self.diagonal
    }
    /// The information matrix `Ω`.
    pub fn information(&self) -> &DMatrix<f64> {
        &self.information
    }
    /// The upper-triangular `W` with `WᵀW = Ω`.
    pub fn sqrt_information(&self) -> &DMatrix<f64> {
        &self.sqrt_information
    }
    /// The covariance `Ω⁻¹`.
    pub fn covariance(&self) -> DMatrix<f64> {
        // Ω is positive definite by invariant, so the factorisation exists.
        match self.information.clone().cholesky() {
            Some(c) => c.inverse(),
            None => DMatrix::from_element(self.dim(), self.dim(), f64::NAN),
        }
    }
    /// `rᵀ Ω r`, the squared Mahalanobis norm (g2o's χ² of one edge).
    pub fn squared_norm(&self, r: DVectorView<'_, f64>) -> f64 {
        (&self.sqrt_information * r).norm_squared()
    }
    /// `W r`.
    pub fn whiten(&self, r: DVectorView<'_, f64>) -> DVector<f64> {
        &self.sqrt_information * r
    }
    /// Replaces `r` by `W r`.
    pub fn whiten_in_place(&self, mut r: DVectorViewMut<'_, f64>) {
        let w = &self.sqrt_information * &r;
        r.copy_from(&w);
    }
    /// Replaces `J` by `W J`.
    pub fn whiten_jacobian_in_place(&self, mut j: DMatrixViewMut<'_, f64>) {
        let w = &self.sqrt_information * &j;
        j.copy_from(&w);
    }
}
