//! The SE-Sync objective as factors, so the local refinement runs on the crate's sparse
//! Levenberg–Marquardt: one [`SeSyncFactor`] per edge with the chordal residual
//!
//! ```text
//! r = [ vec(Y_j − Y_i R_ij) ; t_j − t_i − Y_i t_ij ]      (r d + r entries, vec column-major)
//! ```
//!
//! and information `diag(2κ, …, 2κ, 2τ, …, 2τ)`, so that the optimiser's cost `½ Σ rᵀΩr` is
//! SE-Sync's `F` exactly. `Y_i` is the `r × d` rotation block of pose `i` and `t_i ∈ ℝʳ` its
//! translation: `r = d` for [`Se2`] and [`Se3`] (`Y_i = R_i`), `r > d` for the lifted poses
//! of the Riemannian staircase ([`LiftedPose`](super::LiftedPose), `Y_i ∈ St(d, r)`).
//! Minimising over rotations and translations together reaches the same critical points as
//! minimising `tr(Q̃ YᵀY)` with the translations eliminated.
//!
//! Jacobians at `δ = 0` for a perturbation that moves the rotation block along directions
//! `Ẏ_k` (one per rotation coordinate `ω_k`) and the translation by `t ↦ t + B v` (`B` the
//! pose's frame: `R` for SE(d), the orthogonal completion `U = [Y, Y_⊥]` for a lifted pose):
//! `∂r/∂ω_i,k = −[vec(Ẏ_i,k R_ij); Ẏ_i,k t_ij]`, `∂r/∂v_i = [0; −B_i]`,
//! `∂r/∂ω_j,k = [vec(Ẏ_j,k); 0]`, `∂r/∂v_j = [0; B_j]`. For SE(d) with the right perturbation
//! `X ⊕ δ = X Exp(δ)`, `Ẏ_k = R G_k` (`G_k` the generators of so(d)).

use nalgebra::{DMatrix, DMatrixViewMut, DVector, DVectorViewMut, SMatrix, SVector, Vector3};
use slam_core::graph::{Factor, Key, KeyId, NoiseModel, RobustKernel, Values, Variable};
use slam_core::{FactorError, Se2, Se3, So3};

use super::SeSyncError;
use super::data::SeSyncEdge;

/// The SE-Sync term of one edge between two poses of type `G` ([`Se2`], [`Se3`] or a
/// [`LiftedPose`](super::LiftedPose)).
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
        let (d, r) = (G::DIMENSION, G::RANK);
        let bad = |why: String| SeSyncError::InvalidEdge { edge: 0, why };
        if edge.rotation.shape() != (d, d) || edge.translation.len() != d {
            return Err(bad(format!(
                "a {}-dimensional measurement for a {d}-dimensional pose",
                edge.translation.len()
            )));
        }
        let mut info = DMatrix::zeros(G::RESIDUAL_DIM, G::RESIDUAL_DIM);
        for a in 0..r * d {
            info[(a, a)] = 2.0 * edge.kappa;
        }
        for a in 0..r {
            info[(r * d + a, r * d + a)] = 2.0 * edge.tau;
        }
        let noise = NoiseModel::from_information(info).map_err(|e| bad(e.to_string()))?;
        Ok(Self { keys: [i.id(), j.id()], edge, noise, _pose: std::marker::PhantomData })
    }
}

/// One pose's part of the chordal term: its rotation block `Y` (`R × D`), translation, frame
/// `B` (the translation perturbs as `t + B v`) and the rotation directions `Ẏ_k`.
pub(crate) struct ChordalBlock<'a, const R: usize, const D: usize> {
    pub(crate) y: &'a SMatrix<f64, R, D>,
    pub(crate) t: &'a SVector<f64, R>,
    pub(crate) frame: &'a SMatrix<f64, R, R>,
    pub(crate) directions: &'a [SMatrix<f64, R, D>],
}

/// Residual and Jacobians of the chordal term between blocks `i` and `j`. The rotation
/// coordinates sit at `rot_start..` and the translation ones at `trans_start..` of the pose
/// type's tangent.
pub(crate) fn chordal<const R: usize, const D: usize>(
    i: &ChordalBlock<'_, R, D>,
    j: &ChordalBlock<'_, R, D>,
    edge: &SeSyncEdge,
    (rot_start, trans_start): (usize, usize),
    residual: &mut DVectorViewMut<'_, f64>,
    jacobians: Option<&mut [DMatrixViewMut<'_, f64>]>,
) {
    let z_r = SMatrix::<f64, D, D>::from_iterator(edge.rotation.iter().copied());
    let z_t = SVector::<f64, D>::from_iterator(edge.translation.iter().copied());
    let e_r = j.y - i.y * z_r;
    let e_t = j.t - i.t - i.y * z_t;
    for (k, v) in e_r.iter().enumerate() {
        residual[k] = *v;
    }
    for a in 0..R {
        residual[R * D + a] = e_t[a];
    }
    let Some(jac) = jacobians else { return };
    jac[0].fill(0.0);
    jac[1].fill(0.0);
    for (k, (gi, gj)) in i.directions.iter().zip(j.directions).enumerate() {
        let col = rot_start + k;
        let di = -(gi * z_r);
        let dti = -(gi * z_t);
        for (row, v) in di.iter().enumerate() {
            jac[0][(row, col)] = *v;
        }
        for a in 0..R {
            jac[0][(R * D + a, col)] = dti[a];
        }
        for (row, v) in gj.iter().enumerate() {
            jac[1][(row, col)] = *v;
        }
    }
    for a in 0..R {
        let col = trans_start + a;
        for b in 0..R {
            jac[0][(R * D + b, col)] = -i.frame[(b, a)];
            jac[1][(R * D + b, col)] = j.frame[(b, a)];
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

/// A pose type the chordal term is defined for: SE(d) itself ([`Se2`], [`Se3`]) or a lifted
/// pose of the staircase. It knows its rotation block, its translation, and how its tangent
/// moves them (module documentation).
pub trait ChordalPose: Variable {
    /// `d`, the dimension of the measurements (columns of the rotation block).
    const DIMENSION: usize;
    /// `r`, the rows of the rotation block and the length of the translation (`d` for SE(d)).
    const RANK: usize;
    /// `r d + r`, the residual length.
    const RESIDUAL_DIM: usize = Self::RANK * Self::DIMENSION + Self::RANK;
    /// The chordal residual and Jacobians of the edge `xi → xj` (see the module docs).
    #[doc(hidden)]
    fn chordal_term(
        xi: &Self,
        xj: &Self,
        edge: &SeSyncEdge,
        residual: &mut DVectorViewMut<'_, f64>,
        jacobians: Option<&mut [DMatrixViewMut<'_, f64>]>,
    );
    /// The pose with rotation block nearest to `rotation` (`r × d`; projected to SO(d) or to
    /// the Stiefel manifold) and translation `translation` (length `r`).
    ///
    /// # Errors
    ///
    /// [`SeSyncError::InvalidProblem`] for wrong shapes or a degenerate or non-finite block.
    fn from_blocks(
        rotation: &DMatrix<f64>,
        translation: &DVector<f64>,
    ) -> Result<Self, SeSyncError>;
    /// The rotation block `Y` (`r × d`, orthonormal columns).
    fn rotation_block(&self) -> DMatrix<f64>;
    /// The translation (length `r`).
    fn translation_block(&self) -> DVector<f64>;
}

/// Checks the shapes given to [`ChordalPose::from_blocks`].
pub(crate) fn check_blocks(
    rotation: &DMatrix<f64>,
    translation: &DVector<f64>,
    (r, d): (usize, usize),
) -> Result<(), SeSyncError> {
    if rotation.shape() != (r, d) || translation.len() != r {
        return Err(SeSyncError::InvalidProblem(format!(
            "a pose of rank {r} needs a {r} × {d} rotation block and {r} translations, not {} × {} \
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
    const RANK: usize = 3;
    fn chordal_term(
        xi: &Self,
        xj: &Self,
        edge: &SeSyncEdge,
        residual: &mut DVectorViewMut<'_, f64>,
        jacobians: Option<&mut [DMatrixViewMut<'_, f64>]>,
    ) {
        let g = so3_generators();
        let (ri, rj) = (xi.rotation().matrix(), xj.rotation().matrix());
        let (di, dj) = (g.map(|g| ri * g), g.map(|g| rj * g));
        chordal::<3, 3>(
            &ChordalBlock { y: ri, t: xi.translation(), frame: ri, directions: &di },
            &ChordalBlock { y: rj, t: xj.translation(), frame: rj, directions: &dj },
            edge,
            (0, 3),
            residual,
            jacobians,
        );
    }
    fn from_blocks(
        rotation: &DMatrix<f64>,
        translation: &DVector<f64>,
    ) -> Result<Self, SeSyncError> {
        check_blocks(rotation, translation, (3, 3))?;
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
    const RANK: usize = 2;
    fn chordal_term(
        xi: &Self,
        xj: &Self,
        edge: &SeSyncEdge,
        residual: &mut DVectorViewMut<'_, f64>,
        jacobians: Option<&mut [DMatrixViewMut<'_, f64>]>,
    ) {
        let generator = SMatrix::<f64, 2, 2>::new(0.0, -1.0, 1.0, 0.0);
        let (ri, rj) = (xi.rotation().matrix(), xj.rotation().matrix());
        chordal::<2, 2>(
            &ChordalBlock {
                y: &ri,
                t: xi.translation(),
                frame: &ri,
                directions: &[ri * generator],
            },
            &ChordalBlock {
                y: &rj,
                t: xj.translation(),
                frame: &rj,
                directions: &[rj * generator],
            },
            edge,
            (2, 0),
            residual,
            jacobians,
        );
    }
    fn from_blocks(
        rotation: &DMatrix<f64>,
        translation: &DVector<f64>,
    ) -> Result<Self, SeSyncError> {
        check_blocks(rotation, translation, (2, 2))?;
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
