//! The poses of the Riemannian staircase: `Y_i ∈ St(D, R)` (an `R × D` matrix with orthonormal
//! columns) and `t_i ∈ ℝᴿ`, as a [`Variable`] so that the rank-`R` problem
//! `min Σ κ‖Y_j − Y_i R_ij‖²_F + τ‖t_j − t_i − Y_i t_ij‖²` runs on the crate's sparse
//! Levenberg–Marquardt with the same [`SeSyncFactor`](super::SeSyncFactor) as SE(d).
//!
//! # Parameterisation
//!
//! A [`LiftedPose`] stores an orthogonal frame `U = [Y, Y_⊥] ∈ O(R)` whose first `D` columns
//! are the rotation block. Its tangent coordinates are the entries `A_qp` (`p < D`, `p < q < R`)
//! of a skew-symmetric `A` (`A_pq = −A_qp`; the block with both indices `≥ D` is zero: it would
//! only turn `Y_⊥` and leave `Y` fixed), followed by `v ∈ ℝᴿ`:
//!
//! ```text
//! (U, t) ⊕ (A, v) = (U · cay(A), t + U v),     cay(A) = (I − A/2)⁻¹ (I + A/2) ∈ SO(R).
//! ```
//!
//! `cay` is exactly orthogonal for every skew `A` and `cay(A) = I + A + O(A²)`, so the rotation
//! directions at `δ = 0` are `Ẏ_qp = U A_qp[:, :D]`: column `p` is `U[:, q]` and, when
//! `q < D`, column `q` is `−U[:, p]` (`Y G` for a generator `G` of so(D), or a column of `Y_⊥`
//! tilting `Y` out of its span). The coordinates span the tangent space of `St(D, R)`, whose
//! dimension is `D R − D(D + 1)/2`; with `R = D` this is SO(D) with the Cayley chart.
//!
//! The local coordinates ([`Variable::local_slice`]) invert `cay` on `Uᵀ U'` and keep the
//! coordinates above: they are exact for any `U'` reached from `U` by a retraction (what
//! `x.retract_slice(&x.local(y)) == y` needs in the optimiser and tests), and the first-order
//! inverse otherwise (a general `U'` also turns `Y_⊥`, which has no coordinate).

use nalgebra::{
    DMatrix, DMatrixViewMut, DVector, DVectorViewMut, SMatrix, SVector, SymmetricEigen,
};
use slam_core::graph::Variable;

use super::SeSyncError;
use super::data::SeSyncEdge;
use super::factor::{ChordalBlock, ChordalPose, check_blocks, chordal};

/// A pose of the rank-`R` relaxation of a `D`-dimensional problem: a rotation block
/// `Y ∈ St(D, R)` and a translation in `ℝᴿ` (module documentation). `R ≥ D ≥ 1`.
#[derive(Clone, Debug, PartialEq)]
pub struct LiftedPose<const D: usize, const R: usize> {
    frame: SMatrix<f64, R, R>,
    translation: SVector<f64, R>,
}

impl<const D: usize, const R: usize> LiftedPose<D, R> {
    /// Refuses `R < D` or `D = 0` at compile time (evaluated where a pose is constructed).
    const VALID: () = assert!(R >= D && D >= 1, "LiftedPose<D, R> needs R ≥ D ≥ 1");
    /// Rotation coordinates: `D R − D(D + 1)/2`.
    const ROTATION_DIM: usize = D * R - D * (D + 1) / 2;

    /// The pose whose rotation block is the nearest Stiefel matrix to `rotation` (`R × D`, by
    /// the polar decomposition) and whose translation is `translation` (length `R`).
    ///
    /// # Errors
    ///
    /// [`SeSyncError::InvalidProblem`] for wrong shapes, non-finite entries or a
    /// rank-deficient `rotation`.
    pub fn new(rotation: &DMatrix<f64>, translation: &DVector<f64>) -> Result<Self, SeSyncError> {
        let () = Self::VALID;
        check_blocks(rotation, translation, (R, D))?;
        let y = project_to_stiefel(rotation).ok_or_else(|| {
            SeSyncError::InvalidProblem("a rotation block is rank-deficient".into())
        })?;
        let u = complete_frame(&y);
        Ok(Self {
            frame: SMatrix::from_fn(|a, b| u[(a, b)]),
            translation: SVector::from_fn(|a, _| translation[a]),
        })
    }

    /// The orthogonal frame `U = [Y, Y_⊥]`.
    pub fn frame(&self) -> &SMatrix<f64, R, R> {
        &self.frame
    }

    /// The index pairs `(p, q)` of the rotation coordinates, in tangent order.
    fn pairs() -> impl Iterator<Item = (usize, usize)> {
        (1..R).flat_map(|q| (0..q.min(D)).map(move |p| (p, q)))
    }

    /// The rotation directions `Ẏ_k = U A_k[:, :D]`.
    fn directions(&self) -> Vec<SMatrix<f64, R, D>> {
        Self::pairs()
            .map(|(p, q)| {
                let mut m = SMatrix::<f64, R, D>::zeros();
                for a in 0..R {
                    m[(a, p)] = self.frame[(a, q)];
                    if q < D {
                        m[(a, q)] = -self.frame[(a, p)];
                    }
                }
                m
            })
            .collect()
    }

    fn rotation(&self) -> SMatrix<f64, R, D> {
        SMatrix::from_fn(|a, b| self.frame[(a, b)])
    }
}

/// `cay(A) = (I − A/2)⁻¹ (I + A/2)`; NaN if `I − A/2` is singular (never for a finite skew `A`).
fn cayley<const R: usize>(a: &SMatrix<f64, R, R>) -> SMatrix<f64, R, R> {
    let id = DMatrix::<f64>::identity(R, R);
    let half = DMatrix::from_fn(R, R, |i, j| 0.5 * a[(i, j)]);
    match (&id - &half).lu().solve(&(&id + &half)) {
        Some(x) => SMatrix::from_fn(|i, j| x[(i, j)]),
        None => SMatrix::from_element(f64::NAN),
    }
}

impl<const D: usize, const R: usize> Variable for LiftedPose<D, R> {
    const DIM: usize = D * R - D * (D + 1) / 2 + R;
    const TYPE_NAME: &'static str = "LiftedPose";
    fn retract_slice(&self, delta: &[f64]) -> Self {
        let mut a = SMatrix::<f64, R, R>::zeros();
        for (k, (p, q)) in Self::pairs().enumerate() {
            a[(q, p)] = delta[k];
            a[(p, q)] = -delta[k];
        }
        let v = SVector::<f64, R>::from_fn(|i, _| delta[Self::ROTATION_DIM + i]);
        Self { frame: self.frame * cayley(&a), translation: self.translation + self.frame * v }
    }
    fn local_slice(&self, other: &Self, out: &mut [f64]) {
        // A = 2 (W − I)(W + I)⁻¹ with W = UᵀU', i.e. (W + I)ᵀ Aᵀ = 2 (W − I)ᵀ.
        let w = self.frame.transpose() * other.frame;
        let wd = DMatrix::from_fn(R, R, |i, j| w[(i, j)]);
        let id = DMatrix::<f64>::identity(R, R);
        let a = (&wd + &id)
            .transpose()
            .lu()
            .solve(&((&wd - &id).transpose() * 2.0))
            .map(|x| x.transpose())
            .unwrap_or_else(|| DMatrix::from_element(R, R, f64::NAN));
        for (k, (p, q)) in Self::pairs().enumerate() {
            out[k] = 0.5 * (a[(q, p)] - a[(p, q)]);
        }
        let v = self.frame.transpose() * (other.translation - self.translation);
        for i in 0..R {
            out[Self::ROTATION_DIM + i] = v[i];
        }
    }
}

impl<const D: usize, const R: usize> ChordalPose for LiftedPose<D, R> {
    const DIMENSION: usize = D;
    const RANK: usize = R;
    fn chordal_term(
        xi: &Self,
        xj: &Self,
        edge: &SeSyncEdge,
        residual: &mut DVectorViewMut<'_, f64>,
        jacobians: Option<&mut [DMatrixViewMut<'_, f64>]>,
    ) {
        let (yi, yj) = (xi.rotation(), xj.rotation());
        let (di, dj) = if jacobians.is_some() {
            (xi.directions(), xj.directions())
        } else {
            (Vec::new(), Vec::new())
        };
        chordal::<R, D>(
            &ChordalBlock { y: &yi, t: &xi.translation, frame: &xi.frame, directions: &di },
            &ChordalBlock { y: &yj, t: &xj.translation, frame: &xj.frame, directions: &dj },
            edge,
            (0, Self::ROTATION_DIM),
            residual,
            jacobians,
        );
    }
    fn from_blocks(
        rotation: &DMatrix<f64>,
        translation: &DVector<f64>,
    ) -> Result<Self, SeSyncError> {
        Self::new(rotation, translation)
    }
    fn rotation_block(&self) -> DMatrix<f64> {
        DMatrix::from_fn(R, D, |a, b| self.frame[(a, b)])
    }
    fn translation_block(&self) -> DVector<f64> {
        DVector::from_column_slice(self.translation.as_slice())
    }
}

/// The nearest matrix with orthonormal columns to `m` (`r × d`, `r ≥ d`) in the Frobenius norm,
/// `U Vᵀ` from its thin SVD; `None` if it is (numerically) rank-deficient or not finite.
pub(crate) fn project_to_stiefel(m: &DMatrix<f64>) -> Option<DMatrix<f64>> {
    if m.nrows() < m.ncols() || m.iter().any(|v| !v.is_finite()) {
        return None;
    }
    let svd = m.clone().svd(true, true);
    let largest = svd.singular_values.max();
    let smallest = svd.singular_values.min();
    if smallest.is_nan() || smallest <= 1e-12 * largest {
        return None;
    }
    Some(svd.u? * svd.v_t?)
}

/// `[Y, Y_⊥]`: `Y` (`r × d`, orthonormal columns) completed to an orthogonal `r × r` matrix by
/// the eigenvectors of `I − Y Yᵀ` of eigenvalue 1.
pub(crate) fn complete_frame(y: &DMatrix<f64>) -> DMatrix<f64> {
    let (r, d) = y.shape();
    let mut u = DMatrix::zeros(r, r);
    u.columns_mut(0, d).copy_from(y);
    if r > d {
        let p = DMatrix::<f64>::identity(r, r) - y * y.transpose();
        let eig = SymmetricEigen::new(p);
        let mut order: Vec<usize> = (0..r).collect();
        order.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
        for (c, &k) in order.iter().take(r - d).enumerate() {
            u.set_column(d + c, &eig.eigenvectors.column(k));
        }
    }
    u
}
