//! The unscented transform (Julier & Uhlmann) with the scaled sigma points used by Vo's
//! toolbox (`α = 1, β = 2, κ = 2` by default).

use nalgebra::{SMatrix, SVector};

use crate::gaussian::psd_sqrt;

/// Scaling of the sigma points.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct UnscentedParams {
    /// Spread `α`.
    pub alpha: f64,
    /// Prior-knowledge term `β` (2 is optimal for a Gaussian).
    pub beta: f64,
    /// Secondary scaling `κ`.
    pub kappa: f64,
}

impl Default for UnscentedParams {
    fn default() -> Self {
        Self { alpha: 1.0, beta: 2.0, kappa: 2.0 }
    }
}

/// The `2n + 1` sigma points of `N(m, P)` with their mean and covariance weights.
pub fn sigma_points<const N: usize>(
    m: &SVector<f64, N>,
    p: &SMatrix<f64, N, N>,
    params: &UnscentedParams,
) -> (Vec<SVector<f64, N>>, Vec<f64>, Vec<f64>) {
    let n = N as f64;
    let lambda = params.alpha * params.alpha * (n + params.kappa) - n;
    let l = psd_sqrt(&(p * (n + lambda)));
    let mut points = Vec::with_capacity(2 * N + 1);
    points.push(*m);
    for k in 0..N {
        points.push(m + l.column(k));
    }
    for k in 0..N {
        points.push(m - l.column(k));
    }
    let wi = 1.0 / (2.0 * (n + lambda));
    let mut wm = vec![wi; 2 * N + 1];
    let mut wc = vec![wi; 2 * N + 1];
    wm[0] = lambda / (n + lambda);
    wc[0] = wm[0] + (1.0 - params.alpha * params.alpha + params.beta);
    (points, wm, wc)
}
