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

use nalgebra::{DMatrix, DMatrixViewMut, DVectorViewMut, SMatrix, SVector};
use slam_core::graph::{Factor, Key, KeyId, NoiseModel, RobustKernel, Values};
use slam_core::{FactorError, NoiseModelError, Se2, Se3};

use super::data::SeSyncEdge;

/// The SE-Sync term of one edge between two poses of type `G` ([`Se2`] or [`Se3`]).
#[derive(Clone, Debug)]
pub struct SeSyncFactor<G> {
    keys: [KeyId; 2],
    edge: SeSyncEdge,
    noise: NoiseModel,
    _pose: std::marker::PhantomData<G>,
}

impl<G> SeSyncFactor<G> {
    /// The term of `edge` between poses `i` and `j`.
    ///
    /// # Errors
    ///
    /// If the edge's weights do not give a valid noise model (non-positive or non-finite).
    pub fn new(i: Key<G>, j: Key<G>, edge: SeSyncEdge) -> Result<Self, NoiseModelError>
    where
        G: slam_core::graph::Variable,
    {
        let d = edge.translation.len();
        let mut info = DMatrix::zeros(d * d + d, d * d + d);
        for a in 0..d * d {
            info[(a, a)] = 2.0 * edge.kappa;
        }
        for a in 0..d {
            info[(d * d + a, d * d + a)] = 2.0 * edge.tau;
        }
        let noise = NoiseModel::from_information(info)?;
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
pub trait ChordalPose: slam_core::graph::Variable {
    /// `d² + d`.
    const RESIDUAL_DIM: usize;
    /// The chordal residual and Jacobians of the edge `xi → xj` (see the module docs).
    #[doc(hidden)]
    fn chordal_term(
        xi: &Self,
        xj: &Self,
        edge: &SeSyncEdge,
        residual: &mut DVectorViewMut<'_, f64>,
        jacobians: Option<&mut [DMatrixViewMut<'_, f64>]>,
    );
}

impl ChordalPose for Se3 {
    const RESIDUAL_DIM: usize = 12;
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
}

impl ChordalPose for Se2 {
    const RESIDUAL_DIM: usize = 6;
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
