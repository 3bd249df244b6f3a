//! The IMU factors between two navigation states and the bias: [`ImuFactor`] (GTSAM's
//! `ImuFactor2`, 9-dimensional) and [`CombinedImuFactor`] (GTSAM's `CombinedImuFactor`,
//! 15-dimensional, with the bias random walk), both implementing slam-core's [`Factor`].
//!
//! **Error** (GTSAM 4.3, theory.md §A.10): with `X̂_j = predict(X_i, b_i)`,
//! [`ErrorMode::Logmap`] `e = Log_SE₂(3)(X_j⁻¹ X̂_j)` (the default) or
//! [`ErrorMode::ComponentWise`] `e = [Log(R_jᵀR̂_j); R_jᵀ(p̂_j − p_j); R_jᵀ(v̂_j − v_j)]`;
//! order θ, p, v, sign predicted-minus-actual. The combined factor appends `b_i − b_j`.
//!
//! **Noise model**: GTSAM 4.3's `residualCovariance()` (tangent: `D Σ Dᵀ`,
//! `D = (J_r(θ), Rᵀ, Rᵀ)`; manifold: `preintMeasCov`; combined: with `−I₆` on the biases).
//!
//! **Jacobians** (analytic, with respect to each variable's own chart: slam-core's
//! component-wise `NavState` retraction and additive biases): with `ε` the right perturbation
//! of `X̂_j`, `∂e/∂δ_j = −J_l⁻¹(e)`, `∂e/∂ε = J_r⁻¹(e)` (SE₂(3)), and
//! `∂ε/∂δ_i = [[ΔRᵀ, 0, 0], [−ΔRᵀ Δp^, ΔRᵀ, Δt ΔRᵀ], [−ΔRᵀ Δv^, 0, ΔRᵀ]]`,
//! `∂ε/∂b = [∂ΔR/∂b; ΔRᵀ ∂Δp/∂b; ΔRᵀ ∂Δv/∂b]` of the bias-corrected deltas.
//! `tests/factor.rs` checks every block against central differences.

use nalgebra::{DMatrix, DMatrixViewMut, DVector, DVectorViewMut, SMatrix, SVector};
use slam_core::graph::{Factor, Key, KeyId, NoiseModel, Values};
use slam_core::lie::hat;
use slam_core::{FactorError, ImuBias, LieGroup, NavState, So3};

use crate::combined::PreintegratedCombinedImu;
use crate::error::PreintError;
use crate::params::ErrorMode;
use crate::preintegrated::{Core, PreintegratedImu};

/// 9×9.
type M9 = SMatrix<f64, 9, 9>;
/// 9×6.
type M96 = SMatrix<f64, 9, 6>;

/// The navigation error and, when asked, its Jacobians with respect to `X_i`, `X_j`, `b_i`.
pub(crate) fn navigation_error(
    core: &Core,
    x_i: &NavState,
    x_j: &NavState,
    b_i: &ImuBias,
    jacobians: bool,
) -> (SVector<f64, 9>, Option<(M9, M9, M96)>) {
    let params = core.mean.params();
    let c = core.corrected(b_i);
    let predicted = c.delta.predict(x_i, params.gravity_m_s2());
    let (e, d_e_d_eps, d_e_d_j) = match params.error_mode() {
        ErrorMode::Logmap => {
            let e = x_j.between(&predicted).log();
            if !jacobians {
                return (e, None);
            }
            (e, NavState::right_jacobian_inverse(&e), -NavState::left_jacobian_inverse(&e))
        }
        ErrorMode::ComponentWise => {
            let e = x_j.local(&predicted);
            if !jacobians {
                return (e, None);
            }
            let et = e.fixed_rows::<3>(0).into_owned();
            let ep = e.fixed_rows::<3>(3).into_owned();
            let ev = e.fixed_rows::<3>(6).into_owned();
            let er = So3::exp(&et);
            let mut d_eps = M9::zeros();
            d_eps.fixed_view_mut::<3, 3>(0, 0).copy_from(&So3::right_jacobian_inverse(&et));
            d_eps.fixed_view_mut::<3, 3>(3, 3).copy_from(er.matrix());
            d_eps.fixed_view_mut::<3, 3>(6, 6).copy_from(er.matrix());
            let mut d_j = -M9::identity();
            d_j.fixed_view_mut::<3, 3>(0, 0).copy_from(&-So3::left_jacobian_inverse(&et));
            d_j.fixed_view_mut::<3, 3>(3, 0).copy_from(&hat(&ep));
            d_j.fixed_view_mut::<3, 3>(6, 0).copy_from(&hat(&ev));
            (e, d_eps, d_j)
        }
    };
    let rt = c.delta.rotation.matrix().transpose();
    let t = c.delta.delta_t_s;
    let mut eps_i = M9::zeros();
    eps_i.fixed_view_mut::<3, 3>(0, 0).copy_from(&rt);
    eps_i.fixed_view_mut::<3, 3>(3, 0).copy_from(&(-rt * hat(&c.delta.position)));
    eps_i.fixed_view_mut::<3, 3>(3, 3).copy_from(&rt);
    eps_i.fixed_view_mut::<3, 3>(3, 6).copy_from(&(rt * t));
    eps_i.fixed_view_mut::<3, 3>(6, 0).copy_from(&(-rt * hat(&c.delta.velocity)));
    eps_i.fixed_view_mut::<3, 3>(6, 6).copy_from(&rt);
    let mut eps_b = M96::zeros();
    eps_b.fixed_view_mut::<3, 6>(0, 0).copy_from(&c.d_rotation);
    eps_b.fixed_view_mut::<3, 6>(3, 0).copy_from(&(rt * c.d_position));
    eps_b.fixed_view_mut::<3, 6>(6, 0).copy_from(&(rt * c.d_velocity));
    (e, Some((d_e_d_eps * eps_i, d_e_d_j, d_e_d_eps * eps_b)))
}

fn noise_from_covariance<const N: usize>(
    cov: &SMatrix<f64, N, N>,
    delta_t_s: f64,
) -> Result<NoiseModel, PreintError> {
    if delta_t_s <= 0.0 {
        return Err(PreintError::NothingIntegrated);
    }
    Ok(NoiseModel::from_covariance(DMatrix::from_column_slice(N, N, cov.as_slice()))?)
}

fn states(values: &Values, keys: &[KeyId]) -> Result<(NavState, NavState, ImuBias), FactorError> {
    Ok((
        *values.get(Key::<NavState>::from_id(keys[0]))?,
        *values.get(Key::<NavState>::from_id(keys[1]))?,
        *values.get(Key::<ImuBias>::from_id(keys[2]))?,
    ))
}

/// The IMU factor on `(X_i, X_j, b_i)` (GTSAM's `ImuFactor2`; the same error as `ImuFactor` on
/// poses and velocities). See the module doc for the error, noise model and Jacobians.
#[derive(Clone, Debug)]
pub struct ImuFactor {
    keys: [KeyId; 3],
    core: Core,
    noise: NoiseModel,
}

impl ImuFactor {
    /// The factor between `nav_i`, `nav_j` and the bias `bias_i`, from the pre-integrated
    /// measurements of the interval (copied). Errors when nothing was integrated or the residual
    /// covariance is not positive definite.
    pub fn new(
        nav_i: Key<NavState>,
        nav_j: Key<NavState>,
        bias_i: Key<ImuBias>,
        pim: &PreintegratedImu,
    ) -> Result<Self, PreintError> {
        let noise = noise_from_covariance(&pim.residual_covariance(), pim.delta_t_s())?;
        Ok(Self { keys: [nav_i.id(), nav_j.id(), bias_i.id()], core: pim.core.clone(), noise })
    }

    /// The unwhitened error at `(x_i, x_j, b_i)`.
    pub fn error(&self, x_i: &NavState, x_j: &NavState, b_i: &ImuBias) -> SVector<f64, 9> {
        navigation_error(&self.core, x_i, x_j, b_i, false).0
    }

    /// The error with its Jacobians with respect to `x_i` (9×9), `x_j` (9×9) and `b_i` (9×6).
    pub fn error_with_jacobians(
        &self,
        x_i: &NavState,
        x_j: &NavState,
        b_i: &ImuBias,
    ) -> (SVector<f64, 9>, M9, M9, M96) {
        match navigation_error(&self.core, x_i, x_j, b_i, true) {
            (e, Some((hi, hj, hb))) => (e, hi, hj, hb),
            (e, None) => (e, M9::zeros(), M9::zeros(), M96::zeros()),
        }
    }

    /// `W e`, with `WᵀW` the information (GTSAM's `whitenedError`).
    pub fn whitened_error(&self, x_i: &NavState, x_j: &NavState, b_i: &ImuBias) -> DVector<f64> {
        let e = self.error(x_i, x_j, b_i);
        self.noise.whiten(DVector::from_column_slice(e.as_slice()).as_view())
    }
}

impl Factor for ImuFactor {
    fn keys(&self) -> &[KeyId] {
        &self.keys
    }
    fn residual_dim(&self) -> usize {
        9
    }
    fn evaluate(
        &self,
        values: &Values,
        mut residual: DVectorViewMut<'_, f64>,
        jacobians: Option<&mut [DMatrixViewMut<'_, f64>]>,
    ) -> Result<(), FactorError> {
        let (x_i, x_j, b_i) = states(values, &self.keys)?;
        let (e, jac) = navigation_error(&self.core, &x_i, &x_j, &b_i, jacobians.is_some());
        residual.copy_from(&e);
        if let (Some(out), Some((hi, hj, hb))) = (jacobians, jac) {
            out[0].copy_from(&hi);
            out[1].copy_from(&hj);
            out[2].copy_from(&hb);
        }
        Ok(())
    }
    fn noise_model(&self) -> &NoiseModel {
        &self.noise
    }
}

/// The combined IMU factor on `(X_i, X_j, b_i, b_j)` (GTSAM's `CombinedImuFactor`): residual
/// `[e; b_i − b_j]` (15), noise model the combined `residualCovariance()`.
#[derive(Clone, Debug)]
pub struct CombinedImuFactor {
    keys: [KeyId; 4],
    core: Core,
    noise: NoiseModel,
}

impl CombinedImuFactor {
    /// The factor between `nav_i`, `nav_j`, `bias_i` and `bias_j`.
    pub fn new(
        nav_i: Key<NavState>,
        nav_j: Key<NavState>,
        bias_i: Key<ImuBias>,
        bias_j: Key<ImuBias>,
        pim: &PreintegratedCombinedImu,
    ) -> Result<Self, PreintError> {
        let noise = noise_from_covariance(&pim.residual_covariance(), pim.delta_t_s())?;
        Ok(Self {
            keys: [nav_i.id(), nav_j.id(), bias_i.id(), bias_j.id()],
            core: pim.core.clone(),
            noise,
        })
    }

    /// The unwhitened error `[e; b_i − b_j]`.
    pub fn error(
        &self,
        x_i: &NavState,
        x_j: &NavState,
        b_i: &ImuBias,
        b_j: &ImuBias,
    ) -> SVector<f64, 15> {
        let e = navigation_error(&self.core, x_i, x_j, b_i, false).0;
        let mut r = SVector::<f64, 15>::zeros();
        r.fixed_rows_mut::<9>(0).copy_from(&e);
        r.fixed_rows_mut::<6>(9).copy_from(&(b_i.to_vector() - b_j.to_vector()));
        r
    }

    /// `W r` (GTSAM's `whitenedError`).
    pub fn whitened_error(
        &self,
        x_i: &NavState,
        x_j: &NavState,
        b_i: &ImuBias,
        b_j: &ImuBias,
    ) -> DVector<f64> {
        let r = self.error(x_i, x_j, b_i, b_j);
        self.noise.whiten(DVector::from_column_slice(r.as_slice()).as_view())
    }
}

impl Factor for CombinedImuFactor {
    fn keys(&self) -> &[KeyId] {
        &self.keys
    }
    fn residual_dim(&self) -> usize {
        15
    }
    fn evaluate(
        &self,
        values: &Values,
        mut residual: DVectorViewMut<'_, f64>,
        jacobians: Option<&mut [DMatrixViewMut<'_, f64>]>,
    ) -> Result<(), FactorError> {
        let (x_i, x_j, b_i) = states(values, &self.keys)?;
        let b_j = *values.get(Key::<ImuBias>::from_id(self.keys[3]))?;
        let (e, jac) = navigation_error(&self.core, &x_i, &x_j, &b_i, jacobians.is_some());
        residual.rows_mut(0, 9).copy_from(&e);
        residual.rows_mut(9, 6).copy_from(&(b_i.to_vector() - b_j.to_vector()));
        if let (Some(out), Some((hi, hj, hb))) = (jacobians, jac) {
            out[0].fill(0.0);
            out[0].view_mut((0, 0), (9, 9)).copy_from(&hi);
            out[1].fill(0.0);
            out[1].view_mut((0, 0), (9, 9)).copy_from(&hj);
            out[2].fill(0.0);
            out[2].view_mut((0, 0), (9, 6)).copy_from(&hb);
            out[2].view_mut((9, 0), (6, 6)).fill_with_identity();
            out[3].fill(0.0);
            out[3].view_mut((9, 0), (6, 6)).copy_from(&-SMatrix::<f64, 6, 6>::identity());
        }
        Ok(())
    }
    fn noise_model(&self) -> &NoiseModel {
        &self.noise
    }
}
