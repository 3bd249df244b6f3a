//! The Riemannian staircase (SE-Sync's Algorithm 1; Boumal, "A Riemannian low-rank method for
//! optimization over semidefinite matrices with block-diagonal constraints", 2015): the saddle
//! escape that lifts a rank-`r` critical point failing the certificate to rank `r + 1`, and the
//! rounding of a certified rank-`r` point back to SO(d).
//!
//! # Saddle escape
//!
//! At a first-order critical point `Y` (`r × dn`, blocks `Y_i ∈ St(d, r)`) with
//! `λ_min(S) < 0`, `S = Q̃ − SymBlockDiag(Q̃ YᵀY)`, and unit eigenvector `v`, the lifted point
//! `[Y; 0]` is a critical point of the rank-`(r + 1)` problem and `Ẏ = [0; vᵀ]` is tangent
//! there with curvature `⟨Ẏ, Hess Ẏ⟩ = 2 vᵀ S v = 2 λ_min < 0`. The escape points are
//! `Y⁺(α) = P([Y; α vᵀ])`, `P` the blockwise polar projection to `St(d, r + 1)`, and
//! `f(Y⁺(α)) = f(Y) + α² λ_min + O(α⁴)` (even in `α`). The step starts at `α₀ = 1 / max_i ‖v_i‖`
//! (the largest block tilts by 45°) and halves until
//! `f(Y⁺(α)) < f(Y) + ½ α² min(λ_min, 0)` (half the model decrease); failing that down to
//! `α_min`, the trial of least cost is taken if it decreased `f` at all.
//!
//! # Rounding
//!
//! A certified rank-`r` point `Y` solves the SDP relaxation with `Z = YᵀY`. Its rank-`d`
//! approximation is the top `d` rows of `Σ Vᵀ` from the SVD `Y = U Σ Vᵀ`, computed as `U_dᵀ Y`
//! from the eigenvectors of the `r × r` Gram matrix `Y Yᵀ = Σ_i Y_i Y_iᵀ`. If most blocks have
//! `det < 0` the reflection is fixed by negating the last row; each block is projected to SO(d)
//! and the gauge is fixed with pose 0 at the identity. When `rank Y = d` (the relaxation is
//! exact) this returns the minimiser itself, up to rounding.

use nalgebra::{DMatrix, SymmetricEigen};

use super::SeSyncError;
use super::certificate::{Certificate, project_to_rotation};
use super::data::ReducedQ;
use super::rotation_cost;

/// The accepted escape from a saddle.
pub(crate) struct Escape {
    /// `Y⁺`, blocks `(r + 1) × d`.
    pub(crate) blocks: Vec<DMatrix<f64>>,
    /// `α`.
    pub(crate) step: f64,
    /// `f(Y⁺)`.
    pub(crate) cost: f64,
}

/// The rank-`(r + 1)` point `P([Y; α vᵀ])` of the saddle escape: each `r × d` block `Y_i` gets
/// the row `α v_iᵀ` (`v_i = v[i d .. i d + d]`) and is projected back to `St(d, r + 1)` (module
/// documentation).
///
/// # Errors
///
/// [`SeSyncError::InvalidProblem`] if the blocks do not all have the same shape `r × d`
/// (`r ≥ d`), `v` does not have `n d` entries, or a lifted block is rank-deficient or not
/// finite.
pub fn escape_point(
    blocks: &[DMatrix<f64>],
    v: &[f64],
    alpha: f64,
) -> Result<Vec<DMatrix<f64>>, SeSyncError> {
    let (r, d) = block_shape(blocks)?;
    if v.len() != d * blocks.len() {
        return Err(SeSyncError::InvalidProblem(format!(
            "an escape direction of {} entries for {} blocks of {d} columns",
            v.len(),
            blocks.len()
        )));
    }
    blocks
        .iter()
        .enumerate()
        .map(|(p, y)| {
            let mut m = y.clone().insert_row(r, 0.0);
            for a in 0..d {
                m[(r, a)] = alpha * v[p * d + a];
            }
            project_to_stiefel(&m).ok_or_else(|| {
                SeSyncError::InvalidProblem(format!("lifted block {p} is degenerate"))
            })
        })
        .collect()
}

/// The common shape `r × d` of `blocks`, `r ≥ d ≥ 1`, all finite.
pub(crate) fn block_shape(blocks: &[DMatrix<f64>]) -> Result<(usize, usize), SeSyncError> {
    let Some(first) = blocks.first() else {
        return Err(SeSyncError::InvalidProblem("no blocks".into()));
    };
    let (r, d) = first.shape();
    if d == 0 || r < d || blocks.iter().any(|b| b.shape() != (r, d)) {
        return Err(SeSyncError::InvalidProblem(format!(
            "blocks must all be r × d with r ≥ d ≥ 1 (the first is {r} × {d})"
        )));
    }
    if blocks.iter().any(|b| b.iter().any(|v| !v.is_finite())) {
        return Err(SeSyncError::InvalidProblem("a block is not finite".into()));
    }
    Ok((r, d))
}

/// The saddle escape from the rank-`r` critical point `blocks` of cost `cost`, which
/// `certificate` rejected (module documentation); `None` if no trial step decreased the cost.
pub(crate) fn escape(
    q: &ReducedQ,
    blocks: &[DMatrix<f64>],
    certificate: &Certificate,
    cost: f64,
    min_step: f64,
) -> Result<Option<Escape>, SeSyncError> {
    let d = q.d;
    let norm = certificate.eigenvector.iter().map(|x| x * x).sum::<f64>().sqrt();
    if !(norm > 0.0 && norm.is_finite()) || certificate.eigenvector.len() != d * q.n {
        return Ok(None);
    }
    let v: Vec<f64> = certificate.eigenvector.iter().map(|x| x / norm).collect();
    let largest =
        v.chunks(d).map(|b| b.iter().map(|x| x * x).sum::<f64>().sqrt()).fold(0.0, f64::max);
    let alpha0 = 1.0 / largest;
    let curvature = certificate.lambda_min.min(0.0);
    let mut best: Option<Escape> = None;
    let mut alpha = alpha0;
    while alpha >= min_step * alpha0 {
        let lifted = escape_point(blocks, &v, alpha)?;
        let f = rotation_cost(q, &lifted);
        if f < cost && f < cost + 0.5 * alpha * alpha * curvature {
            return Ok(Some(Escape { blocks: lifted, step: alpha, cost: f }));
        }
        if f < cost && best.as_ref().is_none_or(|b| f < b.cost) {
            best = Some(Escape { blocks: lifted, step: alpha, cost: f });
        }
        alpha *= 0.5;
    }
    Ok(best)
}

/// Rounds rank-`r` blocks (`r × d` each, e.g. a certified point of the staircase) to rotations:
/// top-`d` rows of the SVD, reflection fixed by majority of determinants, each block projected
/// to SO(d), pose 0 at the identity (module documentation). Rotations (`r = d`) come back
/// unchanged up to rounding when the first is the identity.
///
/// # Errors
///
/// [`SeSyncError::InvalidProblem`] if the blocks do not share one shape `r × d` with `r ≥ d`,
/// `d` is not 2 or 3, an entry is not finite, or a rounded block is degenerate.
pub fn round_solution(blocks: &[DMatrix<f64>]) -> Result<Vec<DMatrix<f64>>, SeSyncError> {
    let (r, d) = block_shape(blocks)?;
    if d != 2 && d != 3 {
        return Err(SeSyncError::InvalidProblem(format!("dimension {d} is not 2 or 3")));
    }
    let mut gram = DMatrix::<f64>::zeros(r, r);
    for y in blocks {
        gram += y * y.transpose();
    }
    let eig = SymmetricEigen::new(gram);
    let mut order: Vec<usize> = (0..r).collect();
    order.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
    let mut top = DMatrix::<f64>::zeros(r, d);
    for (c, &k) in order.iter().take(d).enumerate() {
        top.set_column(c, &eig.eigenvectors.column(k));
    }
    let top_t = top.transpose();
    let mut rounded: Vec<DMatrix<f64>> = blocks.iter().map(|y| &top_t * y).collect();
    let reflected = rounded.iter().filter(|m| m.determinant() < 0.0).count();
    if 2 * reflected > rounded.len() {
        for m in &mut rounded {
            m.row_mut(d - 1).neg_mut();
        }
    }
    let mut rotations = rounded
        .iter()
        .enumerate()
        .map(|(p, m)| {
            project_to_rotation(m).ok_or_else(|| {
                SeSyncError::InvalidProblem(format!("rounded block {p} is degenerate"))
            })
        })
        .collect::<Result<Vec<_>, _>>()?;
    let r0_t = rotations[0].transpose();
    for m in rotations.iter_mut().skip(1) {
        *m = &r0_t * &*m;
    }
    rotations[0] = DMatrix::identity(d, d);
    Ok(rotations)
}

/// The nearest matrix with orthonormal columns to `m` (`r × d`, `r ≥ d`) in the Frobenius norm,
/// the polar factor `m (mᵀm)^{-1/2}` (by the symmetric eigen-decomposition of the `d × d`
/// Gram matrix: nalgebra's 3 × 3 SVD is accurate only to ~1e-11, which would cap the
/// trust-region method's precision); `None` if `m` is (numerically) rank-deficient or not
/// finite.
pub(crate) fn project_to_stiefel(m: &DMatrix<f64>) -> Option<DMatrix<f64>> {
    if m.nrows() < m.ncols() || m.iter().any(|v| !v.is_finite()) {
        return None;
    }
    let eig = SymmetricEigen::new(m.transpose() * m);
    let largest = eig.eigenvalues.max();
    if eig.eigenvalues.iter().any(|&l| l.is_nan() || l <= 1e-20 * largest) {
        return None;
    }
    let inv_sqrt = eig.eigenvalues.map(|l| 1.0 / l.sqrt());
    Some(m * &eig.eigenvectors * DMatrix::from_diagonal(&inv_sqrt) * eig.eigenvectors.transpose())
}
