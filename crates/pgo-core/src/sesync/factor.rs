//! The SE-Sync objective as factors, so the local refinement runs on the crate's sparse
//! Levenberg–Marquardt: one [`SeSyncFactor`] per edge with the chordal residual
//!
//! ```text
//! r = [ vec(R_j − R_i R_ij) ; t_j − t_i − R_i t_ij ]      (d² + d entries, vec column-major)
//! ```
//!
//! and information `diag(2κ, …, 2κ, 2τ, …, 2τ)`, so that the optimiser's cost `½ Σ rᵀΩr` is
//! SE-Sync's `F` exactly. Minimising over rotations and translations together reaches the
//! same critical points as minimising `tr(Q̃ RᵀR)` with the translations eliminated.
//!
//! Jacobians for the right perturbation `X ⊕ δ = X Exp(δ)` at `δ = 0`, where
//! `R ↦ R (I + Σ ω_k G_k)` (`G_k` the generators of so(d)) and `t ↦ t + R v`:
//! `∂r/∂ω_i,k = −[vec(R_i G_k R_ij); R_i G_k t_ij]`, `∂r/∂v_i = [0; −R_i]`,
//! `∂r/∂ω_j,k = [vec(R_j G_k); 0]`, `∂r/∂v_j = [0; R_j]`.

use nalgebra::{DMatrix, DMatrixViewMut, DVector, DVectorViewMut, SMatrix, SVector, Vector3};
use slam_core::graph::{Factor, Key, KeyId, NoiseModel, RobustKernel, Values, Variable};
use slam_core::{FactorError, Se2, Se3, So3};

use super::SeSyncError;
use super::data::SeSyncEdge;

/// The SE-Sync term of one edge between two poses of type `G` ([`Se2`] or [`Se3`]).
#[derive(Clone, Debug)]
pub struct SeSyncFactor<G> {
    keys: [KeyId; 2],
    edge: SeSyncEdge,
    noise: NoiseModel,
    _pose: std::marker::PhantomData<G>,
}

impl<G: ChordalPose> SeSyncFactor<G> {
    /// The term of `edge` between poses `i` and `j`.
    ///
    /// # Errors
    ///
    /// [`SeSyncError::InvalidEdge`] if the edge's measurement is not of the pose type's
    /// dimension or its weights do not give a valid noise model (non-positive or non-finite).
    pub fn new(i: Key<G>, j: Key<G>, edge: SeSyncEdge) -> Result<Self, SeSyncError> {
        let d = G::DIMENSION;
        let bad = |why: String| SeSyncError::InvalidEdge { edge: 0, why };
        if edge.rotation.shape() != (d, d) || edge.translation.len() != d {
            return Err(bad(format!(
                "a {}-dimensional measurement for a {d}-dimensional pose",
                edge.translation.len()
            )));
        }
        let mut info = DMatrix::zeros(G::RESIDUAL_DIM, G::RESIDUAL_DIM);
        for a in 0..d * d {
            info[(a, a)] = 2.0 * edge.kappa;
        }
        for a in 0..d {
            info[(d * d + a, d * d + a)] = 2.0 * edge.tau;
        }
        let noise = NoiseModel::from_information(info).map_err(|e| bad(e.to_string()))?;
        Ok(Self { keys: [i.id(), j.id()], edge, noise, _pose: std::marker::PhantomData })
    }
}

/// Residual and Jacobians of the chordal term for `D`-dimensional rotations. `rot_cols[k]` and
/// `trans_cols[a]` are the tangent indices of `ω_k` and `v_a` in the pose type's tangent.
#[allow(clippy::too_many_arguments)]
fn chordal<const D: usize>(
    ri: &SMatrix<f64, D, D>,
    ti: &SVector<f64, D>,
    rj: &SMatrix<f64, D, D>,
    tj: &SVector<f64, D>,
    edge: &SeSyncEdge,
    generators: &[SMatrix<f64, D, D>],
    rot_cols: &[usize],
    trans_cols: &[usize],
    residual: &mut DVectorViewMut<'_, f64>,
    jacobians: Option<&mut [DMatrixViewMut<'_, f64>]>,
) {
    let z_r = SMatrix::<f64, D, D>::from_iterator(edge.rotation.iter().copied());
    let z_t = SVector::<f64, D>::from_iterator(edge.translation.iter().copied());
    let e_r = rj - ri * z_r;
    let e_t = tj - ti - ri * z_t;
    for (k, v) in e_r.iter().enumerate() {
        residual[k] = *v;
    }
    for a in 0..D {
        residual[D * D + a] = e_t[a];
    }
    let Some(j) = jacobians else { return };
    j[0].fill(0.0);
    j[1].fill(0.0);
    for (g, &col) in generators.iter().zip(rot_cols) {
        let di = -(ri * g * z_r);
        let dti = -(ri * g * z_t);
        let dj = rj * g;
        for (k, v) in di.iter().enumerate() {
            j[0][(k, col)] = *v;
        }
        for a in 0..D {
            j[0][(D * D + a, col)] = dti[a];
        }
        for (k, v) in dj.iter().enumerate() {
            j[1][(k, col)] = *v;
        }
    }
    for (a, &col) in trans_cols.iter().enumerate() {
        for b in 0..D {
            j[0][(D * D + b, col)] = -ri[(b, a)];
            j[1][(D * D + b, col)] = rj[(b, a)];
        }
    }
}

fn so3_generators() -> [SMatrix<f64, 3, 3>; 3] {
    let mut g = [SMatrix::<f64, 3, 3>::zeros(); 3];
    g[0][(1, 2)] = -1.0;
    g[0][(2, 1)] = 1.0;
    g[1][(0, 2)] = 1.0;
    g[1][(2, 0)] = -1.0;
    g[2][(0, 1)] = -1.0;
    g[2][(1, 0)] = 1.0;
    g
}

/// A pose type the chordal term is defined for: its rotation and translation, the generators
/// of its rotations and where their coefficients and the translation sit in its tangent.
pub trait ChordalPose: Variable {
    /// `d`, the dimension of rotations and translations.
    const DIMENSION: usize;
    /// `d² + d`, the residual length.
    const RESIDUAL_DIM: usize = Self::DIMENSION * Self::DIMENSION + Self::DIMENSION;
    /// The chordal residual and Jacobians of the edge `xi → xj` (see the module docs).
    #[doc(hidden)]
    fn chordal_term(
        xi: &Self,
        xj: &Self,
        edge: &SeSyncEdge,
        residual: &mut DVectorViewMut<'_, f64>,
        jacobians: Option<&mut [DMatrixViewMut<'_, f64>]>,
    );
    /// The pose with the rotation nearest to `rotation` (`d × d`) and translation
    /// `translation` (length `d`).
    ///
    /// # Errors
    ///
    /// [`SeSyncError::InvalidProblem`] for wrong shapes or a degenerate or non-finite block.
    fn from_blocks(
        rotation: &DMatrix<f64>,
        translation: &DVector<f64>,
    ) -> Result<Self, SeSyncError>;
    /// The rotation as a `d × d` matrix.
    fn rotation_block(&self) -> DMatrix<f64>;
    /// The translation.
    fn translation_block(&self) -> DVector<f64>;
}

/// Checks the shapes given to [`ChordalPose::from_blocks`].
fn check_blocks(
    rotation: &DMatrix<f64>,
    translation: &DVector<f64>,
    d: usize,
) -> Result<(), SeSyncError> {
    if rotation.shape() != (d, d) || translation.len() != d {
        return Err(SeSyncError::InvalidProblem(format!(
            "a {d}-dimensional pose needs a {d} × {d} rotation and {d} translations, not {} × {} \
             and {}",
            rotation.nrows(),
            rotation.ncols(),
            translation.len()
        )));
    }
    if rotation.iter().chain(translation.iter()).any(|v| !v.is_finite()) {
        return Err(SeSyncError::InvalidProblem("a pose is not finite".into()));
    }
    Ok(())
}

impl ChordalPose for Se3 {
    const DIMENSION: usize = 3;
    fn chordal_term(
        xi: &Self,
        xj: &Self,
        edge: &SeSyncEdge,
        residual: &mut DVectorViewMut<'_, f64>,
        jacobians: Option<&mut [DMatrixViewMut<'_, f64>]>,
    ) {
        chordal::<3>(
            xi.rotation().matrix(),
            xi.translation(),
            xj.rotation().matrix(),
            xj.translation(),
            edge,
            &so3_generators(),
            &[0, 1, 2],
            &[3, 4, 5],
            residual,
            jacobians,
        );
    }
    fn from_blocks(
        rotation: &DMatrix<f64>,
        translation: &DVector<f64>,
    ) -> Result<Self, SeSyncError> {
        check_blocks(rotation, translation, 3)?;
        let m = nalgebra::Matrix3::from_iterator(rotation.iter().copied());
        let so3 = So3::from_matrix_orthonormalized(&m)
            .map_err(|e| SeSyncError::InvalidProblem(e.to_string()))?;
        Ok(Se3::new(so3, Vector3::new(translation[0], translation[1], translation[2])))
    }
    fn rotation_block(&self) -> DMatrix<f64> {
        DMatrix::from_iterator(3, 3, self.rotation().matrix().iter().copied())
    }
    fn translation_block(&self) -> DVector<f64> {
        DVector::from_column_slice(self.translation().as_slice())
    }
}

impl ChordalPose for Se2 {
    const DIMENSION: usize = 2;
    fn chordal_term(
        xi: &Self,
        xj: &Self,
        edge: &SeSyncEdge,
        residual: &mut DVectorViewMut<'_, f64>,
        jacobians: Option<&mut [DMatrixViewMut<'_, f64>]>,
    ) {
        let generator = SMatrix::<f64, 2, 2>::new(0.0, -1.0, 1.0, 0.0);
        chordal::<2>(
            &xi.rotation().matrix(),
            xi.translation(),
            &xj.rotation().matrix(),
            xj.translation(),
            edge,
            &[generator],
            &[2],
            &[0, 1],
            residual,
            jacobians,
        );
    }
    fn from_blocks(
        rotation: &DMatrix<f64>,
        translation: &DVector<f64>,
    ) -> Result<Self, SeSyncError> {
        check_blocks(rotation, translation, 2)?;
        let theta =
            (rotation[(1, 0)] - rotation[(0, 1)]).atan2(rotation[(0, 0)] + rotation[(1, 1)]);
        Ok(Se2::new(translation[0], translation[1], theta))
    }
    fn rotation_block(&self) -> DMatrix<f64> {
        DMatrix::from_iterator(2, 2, self.rotation().matrix().iter().copied())
    }
    fn translation_block(&self) -> DVector<f64> {
        DVector::from_column_slice(self.translation().as_slice())
    }
}

impl<G: ChordalPose> Factor for SeSyncFactor<G> {
    fn keys(&self) -> &[KeyId] {
        &self.keys
    }
    fn residual_dim(&self) -> usize {
        G::RESIDUAL_DIM
    }
    fn evaluate(
        &self,
        values: &Values,
        mut residual: DVectorViewMut<'_, f64>,
        jacobians: Option<&mut [DMatrixViewMut<'_, f64>]>,
    ) -> Result<(), FactorError> {
        let xi = values.get(Key::<G>::from_id(self.keys[0]))?;
        let xj = values.get(Key::<G>::from_id(self.keys[1]))?;
        G::chordal_term(xi, xj, &self.edge, &mut residual, jacobians);
        Ok(())
    }
    fn noise_model(&self) -> &NoiseModel {
        &self.noise
    }
    fn robust_kernel(&self) -> RobustKernel {
        RobustKernel::none()
    }
}
