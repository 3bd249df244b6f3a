//! The optimality certificate of a candidate `R̂` (theory.md §E.6).
//!
//! `Λ = SymBlockDiag_d(Q̃ R̂ᵀ R̂)` and `S = Q̃ − Λ`. If `S ⪰ 0` the candidate is a global
//! minimiser of the SDP relaxation and hence of the rotation problem. With the tolerance `η`
//! the test is `λ_min(S) ≥ −η`. Two independent computations are made:
//!
//! * **A sparse Cholesky factorisation decides.** `S` contains the dense Schur complement
//!   `V_aᵀ L_a⁻¹ V_a` and is never formed, but by the Schur-complement lemma
//!   `S + ηI ≻ 0` holds exactly when the sparse matrix
//!   `C = [[L_a, V_a], [V_aᵀ, L_ρ + Σ − Λ + ηI]]` is positive definite (`L_a ≻ 0`: the
//!   reduced translation Laplacian of a connected graph), i.e. when its Cholesky
//!   factorisation succeeds. This is a finite computation with no convergence question.
//! * **LOBPCG reports `λ_min(S)`** ([`crate::eigen::smallest_eigenvalue_of`], with `S` applied
//!   through the Cholesky factor of `L_a`), the number the user sees. Its Ritz value is an
//!   upper bound on `λ_min`, so it can never certify by itself a candidate the factorisation
//!   rejects; the factorisation is what `certified` reports. It is preconditioned by
//!   shift-and-invert, `(S + σI)⁻¹` applied through the factor of `C(σ)` (`σ = η` for a
//!   certified candidate, else the first `η·10ᵏ` for which `C(σ)` is positive definite),
//!   which brings it from thousands of iterations to a few dozen.
//!
//! `η` is relative: `tolerance · ‖L_ρ + Σ‖` (Gershgorin bound, `≥ ‖Q̃‖₂`), because the
//! eigenvalues scale with the weights (SE-Sync's `min_eig_num_tol` is absolute).
//!
//! The same test applies to a rank-`r` point of the staircase, `n` blocks `Y_i ∈ St(d, r)`:
//! `Λ = SymBlockDiag_d(Q̃ YᵀY)` is still `d × d` per pose, and `S ⪰ 0` at a critical point means
//! `Z = YᵀY` solves the SDP relaxation (the KKT conditions of §E.6). When it fails, the eigenvector
//! of `λ_min` is the staircase's escape direction (module `staircase`).

use faer::Side;
use faer::linalg::solvers::Solve;
use faer::sparse::linalg::solvers::{Llt, SymbolicLlt};
use faer::sparse::{SparseColMat, Triplet};
use nalgebra::{DMatrix, Matrix2, Matrix3};

use super::SeSyncError;
use super::data::{ReducedQ, row_vector};
use crate::eigen::{EigenOptions, SymmetricOperator, smallest_eigenvalue_of};

/// The outcome of a certification.
#[derive(Clone, Debug, PartialEq)]
pub struct Certificate {
    /// Whether `S + ηI` is positive definite (so the candidate is globally optimal up to `η`).
    pub certified: bool,
    /// LOBPCG's estimate of `λ_min(S)` (an upper bound on it).
    pub lambda_min: f64,
    /// The absolute tolerance `η` used.
    pub tolerance: f64,
    /// The relative tolerance it came from (`η / ‖L_ρ + Σ‖`).
    pub relative_tolerance: f64,
    /// LOBPCG iterations.
    pub eigen_iterations: usize,
    /// Whether LOBPCG met its residual tolerance.
    pub eigen_converged: bool,
    /// The eigenvector estimate of `λ_min` (length `dn`): where `S` is most negative.
    pub eigenvector: Vec<f64>,
}

/// `S = Q̃ − Λ` as an operator.
struct CertificateMatrix<'a> {
    q: &'a ReducedQ,
    /// The `d × d` blocks of `Λ`.
    lambda: &'a [DMatrix<f64>],
    norm: f64,
}

impl SymmetricOperator for CertificateMatrix<'_> {
    fn dim(&self) -> usize {
        self.q.d * self.q.n
    }
    fn apply(&self, x: &[f64], y: &mut [f64]) {
        self.q.apply(x, y);
        let d = self.q.d;
        for (p, l) in self.lambda.iter().enumerate() {
            for a in 0..d {
                let mut acc = 0.0;
                for b in 0..d {
                    acc += l[(a, b)] * x[p * d + b];
                }
                y[p * d + a] -= acc;
            }
        }
    }
    fn norm_bound(&self) -> f64 {
        self.norm
    }
}

/// `Λ_p = sym((Q̃ R̂ᵀ)_p R̂_p)` for every pose `p` (`R̂_p` a `d × d` rotation or an `r × d`
/// lifted block).
pub(crate) fn lagrange_multipliers(q: &ReducedQ, rotations: &[DMatrix<f64>]) -> Vec<DMatrix<f64>> {
    let (d, n) = (q.d, q.n);
    let r = rotations.first().map_or(d, |b| b.nrows());
    // Columns k of Q̃ R̂ᵀ.
    let images: Vec<Vec<f64>> = (0..r)
        .map(|k| {
            let x = row_vector(rotations, k, d);
            let mut y = vec![0.0; d * n];
            q.apply(&x, &mut y);
            y
        })
        .collect();
    (0..n)
        .map(|p| {
            let b = DMatrix::from_fn(d, r, |a, k| images[k][p * d + a]);
            let m = b * &rotations[p];
            (&m + m.transpose()) * 0.5
        })
        .collect()
}

/// Certifies `rotations` (`n` rotation matrices `d × d`, or `n` lifted `r × d` blocks of a
/// rank-`r` critical point) with relative tolerance `tolerance`.
pub(crate) fn certify(
    q: &ReducedQ,
    rotations: &[DMatrix<f64>],
    tolerance: f64,
    eigen: &EigenOptions,
) -> Result<Certificate, SeSyncError> {
    let (d, n) = (q.d, q.n);
    let lambda = lagrange_multipliers(q, rotations);
    let q_norm = q.norm_bound();
    let eta = tolerance * q_norm;
    let lambda_norm = lambda
        .iter()
        .map(|l| (0..d).map(|a| l.row(a).iter().map(|v| v.abs()).sum::<f64>()).fold(0.0, f64::max))
        .fold(0.0, f64::max);
    let op = CertificateMatrix { q, lambda: &lambda, norm: q_norm + lambda_norm };
    // The decision: is C(η) positive definite?
    let mut factor = shifted_factor(q, &lambda, eta)?;
    let certified = factor.is_some();
    // The preconditioner for λ_min: (S + σI)⁻¹ through the factor of C(σ), with σ = η when
    // certified, else the smallest of η·10ᵏ that makes C(σ) positive definite.
    let mut sigma = eta;
    for _ in 0..40 {
        if factor.is_some() {
            break;
        }
        sigma *= 10.0;
        factor = shifted_factor(q, &lambda, sigma)?;
    }
    let preconditioner = factor.map(|llt| ShiftInvert { llt, translations: n - 1, dim: d * n });
    let eig = smallest_eigenvalue_of(
        &op,
        preconditioner.as_ref().map(|p| p as &dyn SymmetricOperator),
        eigen,
    )
    .map_err(SeSyncError::Eigen)?;
    Ok(Certificate {
        certified,
        lambda_min: eig.value,
        tolerance: eta,
        relative_tolerance: tolerance,
        eigen_iterations: eig.iterations,
        eigen_converged: eig.converged,
        eigenvector: eig.vector,
    })
}

/// `x ↦ (S + σI)⁻¹ x`: the rotation block of `C(σ)⁻¹ [0; x]` (Schur complement).
pub(crate) struct ShiftInvert {
    llt: Llt<usize, f64>,
    translations: usize,
    dim: usize,
}

impl ShiftInvert {
    /// `(Q̃ − Λ + σI)⁻¹` (`lambda` the `d × d` blocks of `Λ`), or `None` if `Q̃ − Λ + σI` is
    /// not positive definite.
    pub(crate) fn new(
        q: &ReducedQ,
        lambda: &[DMatrix<f64>],
        sigma: f64,
    ) -> Result<Option<Self>, SeSyncError> {
        Ok(shifted_factor(q, lambda, sigma)?.map(|llt| Self {
            llt,
            translations: q.n - 1,
            dim: q.d * q.n,
        }))
    }

    /// The operator applied to every column of `x` (`dn × r`) with one batched solve.
    pub(crate) fn apply_columns(&self, x: &DMatrix<f64>) -> DMatrix<f64> {
        let (m, r) = (self.translations, x.ncols());
        let mut rhs = faer::Mat::<f64>::zeros(m + self.dim, r);
        for k in 0..r {
            for i in 0..self.dim {
                rhs[(m + i, k)] = x[(i, k)];
            }
        }
        self.llt.solve_in_place(rhs.as_mut());
        DMatrix::from_fn(self.dim, r, |i, k| rhs[(m + i, k)])
    }
}

impl SymmetricOperator for ShiftInvert {
    fn dim(&self) -> usize {
        self.dim
    }
    fn apply(&self, x: &[f64], y: &mut [f64]) {
        let m = self.translations;
        let mut rhs = faer::Mat::<f64>::zeros(m + self.dim, 1);
        for (i, v) in x.iter().enumerate() {
            rhs[(m + i, 0)] = *v;
        }
        self.llt.solve_in_place(rhs.as_mut());
        for (i, v) in y.iter_mut().enumerate() {
            *v = rhs[(m + i, 0)];
        }
    }
    fn norm_bound(&self) -> f64 {
        f64::INFINITY
    }
}

/// The Cholesky factor of `C(σ) = [[L_a, V_a], [V_aᵀ, L_ρ + Σ − Λ + σI]]`, or `None` if it is
/// not positive definite (exactly when `λ_min(S) ≤ −σ`).
fn shifted_factor(
    q: &ReducedQ,
    lambda: &[DMatrix<f64>],
    sigma: f64,
) -> Result<Option<Llt<usize, f64>>, SeSyncError> {
    let (d, n) = (q.d, q.n);
    let m = n - 1;
    let mut t: Vec<Triplet<usize, usize, f64>> = Vec::with_capacity(
        q.lap_triplets.len() + q.v_triplets.len() + q.rot_triplets.len() / 2 + n * d * (d + 1),
    );
    t.extend(q.lap_triplets.iter().copied());
    for v in &q.v_triplets {
        t.push(Triplet::new(m + v.col, v.row, v.val));
    }
    for r in q.rot_triplets.iter().filter(|r| r.row >= r.col) {
        t.push(Triplet::new(m + r.row, m + r.col, r.val));
    }
    for (p, l) in lambda.iter().enumerate() {
        for b in 0..d {
            for a in b..d {
                let shift = if a == b { sigma } else { 0.0 };
                t.push(Triplet::new(m + p * d + a, m + p * d + b, shift - l[(a, b)]));
            }
        }
    }
    let dim = m + d * n;
    let c = SparseColMat::<usize, f64>::try_new_from_triplets(dim, dim, &t)
        .map_err(|e| SeSyncError::LinearAlgebra(format!("{e:?}")))?;
    let symbolic = SymbolicLlt::try_new(c.symbolic(), Side::Lower)
        .map_err(|e| SeSyncError::LinearAlgebra(format!("{e:?}")))?;
    Ok(Llt::try_new_with_symbolic(symbolic, c.as_ref(), Side::Lower).ok())
}

/// The nearest rotation to a `d × d` matrix (`d` = 2 or 3) in the Frobenius norm, `None` if
/// it is degenerate.
pub(crate) fn project_to_rotation(m: &DMatrix<f64>) -> Option<DMatrix<f64>> {
    match m.nrows() {
        2 => {
            let theta = (m[(1, 0)] - m[(0, 1)]).atan2(m[(0, 0)] + m[(1, 1)]);
            let (s, c) = theta.sin_cos();
            let r = Matrix2::new(c, -s, s, c);
            Some(DMatrix::from_iterator(2, 2, r.iter().copied()))
        }
        3 => {
            let m3 = Matrix3::from_iterator(m.iter().copied());
            let r = slam_core::So3::from_matrix_orthonormalized(&m3).ok()?;
            Some(DMatrix::from_iterator(3, 3, r.matrix().iter().copied()))
        }
        _ => None,
    }
}
