//! The combined form (GTSAM's `PreintegratedCombinedMeasurements`): the same deltas and bias
//! Jacobians, and a 15×15 covariance of `[θ, p, v, b_a, b_g]` in which the biases are random
//! walks correlated with the pre-integrated measurement.
//!
//! Per sample, with `A`, `B`, `C` the 9×9 and 9×3 Jacobians of the plain form,
//! `F = [[A, B, C], [0, I₆]]` and
//! `Σ ← F Σ Fᵀ + blkdiag(B Σ_a Bᵀ/dt + C Σ_g Cᵀ/dt + Σ_int dt (position), Σ_ba dt, Σ_bg dt)`
//! (verified against the gtsam 4.3.0 wheel: the cross blocks carry `+B`, `+C`).

use nalgebra::{Matrix3, SMatrix, Vector3};
use slam_core::{ImuBias, ImuSample, NavState, Preintegrator, Timestamp};

use crate::error::PreintError;
use crate::interval::Integrate;
use crate::params::{CombinedParams, PreintegrationParams};
use crate::preintegrated::{BiasJacobians, Core, Delta, conjugate_block_diagonal};
use crate::step::{Blocks3, Scheme, SymBlocks9};

/// IMU pre-integration with the 15×15 covariance of the combined IMU factor (order θ, p, v,
/// b_a, b_g).
#[derive(Clone, Debug, PartialEq)]
pub struct PreintegratedCombinedImu {
    pub(crate) core: Core,
    bias_acc_covariance: Matrix3<f64>,
    bias_gyro_covariance: Matrix3<f64>,
    /// Cross-covariance of the 9 pre-integration errors (shifted, the scheme's chart) with
    /// `b_a` and `b_g` (the 9×9 block is the core's).
    cross: [Blocks3; 2],
    /// Covariance of `[b_a; b_g]`.
    bias_cov: SMatrix<f64, 6, 6>,
}

fn join96(b: &Blocks3, c: &Blocks3) -> SMatrix<f64, 9, 6> {
    let mut m = SMatrix::<f64, 9, 6>::zeros();
    m.fixed_view_mut::<9, 3>(0, 0).copy_from(&b.to_matrix());
    m.fixed_view_mut::<9, 3>(0, 3).copy_from(&c.to_matrix());
    m
}

fn rows(m: &SMatrix<f64, 9, 6>, c0: usize) -> Blocks3 {
    Blocks3 {
        t: m.fixed_view::<3, 3>(0, c0).into_owned(),
        p: m.fixed_view::<3, 3>(3, c0).into_owned(),
        v: m.fixed_view::<3, 3>(6, c0).into_owned(),
    }
}

impl PreintegratedCombinedImu {
    /// An empty interval integrated with the bias estimate `bias_hat`.
    pub fn new(
        params: CombinedParams,
        scheme: Scheme,
        bias_hat: ImuBias,
    ) -> Result<Self, PreintError> {
        Ok(Self {
            core: Core::new(params.imu().clone(), scheme, bias_hat)?,
            bias_acc_covariance: *params.bias_acc_covariance(),
            bias_gyro_covariance: *params.bias_gyro_covariance(),
            cross: [Blocks3::zeros(); 2],
            bias_cov: SMatrix::zeros(),
        })
    }

    /// Starts a new interval with the bias estimate `bias_hat`.
    pub fn reset(&mut self, bias_hat: &ImuBias) {
        self.core.reset(bias_hat);
        self.cross = [Blocks3::zeros(); 2];
        self.bias_cov = SMatrix::zeros();
    }

    /// Integrates one reading held over `dt_s` seconds.
    pub fn integrate_measurement(
        &mut self,
        acc: &Vector3<f64>,
        gyro: &Vector3<f64>,
        dt_s: f64,
    ) -> Result<(), PreintError> {
        self.integrate_reading(acc, gyro, dt_s, None)
    }

    /// Integrates every sample but the last over `t[k+1] − t[k]`.
    pub fn integrate_samples(&mut self, samples: &[ImuSample]) -> Result<(), PreintError> {
        self.integrate_rows(samples)
    }

    /// Integrates `[start, end]`, splitting the samples that straddle its ends.
    pub fn integrate_interval(
        &mut self,
        samples: &[ImuSample],
        start: Timestamp,
        end: Timestamp,
    ) -> Result<(), PreintError> {
        self.integrate_pieces(samples, start, end)
    }

    /// The 15×15 covariance in the scheme's chart (position rows, not shifted).
    fn native_covariance(&self) -> SMatrix<f64, 15, 15> {
        let t = self.core.mean.delta_t_s();
        let cross = join96(&self.cross[0].unshifted(t), &self.cross[1].unshifted(t));
        let mut m = SMatrix::<f64, 15, 15>::zeros();
        m.fixed_view_mut::<9, 9>(0, 0).copy_from(&self.core.position_covariance());
        m.fixed_view_mut::<9, 6>(0, 9).copy_from(&cross);
        m.fixed_view_mut::<6, 9>(9, 0).copy_from(&cross.transpose());
        m.fixed_view_mut::<6, 6>(9, 9).copy_from(&self.bias_cov);
        m
    }

    fn conjugated(&self, d: &[Matrix3<f64>; 3], bias_sign: f64) -> SMatrix<f64, 15, 15> {
        let native = self.native_covariance();
        let mut out = SMatrix::<f64, 15, 15>::zeros();
        let nav = conjugate_block_diagonal(d, &native.fixed_view::<9, 9>(0, 0).into_owned());
        out.fixed_view_mut::<9, 9>(0, 0).copy_from(&nav);
        let mut cross = SMatrix::<f64, 9, 6>::zeros();
        for r in 0..3 {
            let block = d[r] * native.fixed_view::<3, 6>(3 * r, 9) * bias_sign;
            cross.fixed_view_mut::<3, 6>(3 * r, 0).copy_from(&block);
        }
        out.fixed_view_mut::<9, 6>(0, 9).copy_from(&cross);
        out.fixed_view_mut::<6, 9>(9, 0).copy_from(&cross.transpose());
        out.fixed_view_mut::<6, 6>(9, 9).copy_from(&self.bias_cov);
        out
    }

    /// GTSAM's `preintMeasCov`: the 15×15 covariance, order θ, p, v, b_a, b_g (the 9×9 block
    /// in the chart of `PreintegratedImu::covariance`).
    pub fn covariance(&self) -> SMatrix<f64, 15, 15> {
        self.conjugated(&self.core.to_gtsam_chart(), 1.0)
    }
    /// The covariance of the combined factor's residual `[e; b_i − b_j]`, GTSAM 4.3's
    /// `residualCovariance()`: `D Σ Dᵀ` with `D = blkdiag(residual chart, −I₆)`.
    pub fn residual_covariance(&self) -> SMatrix<f64, 15, 15> {
        self.conjugated(&self.core.to_residual_chart(), -1.0)
    }
    /// The deltas (integration bias).
    pub fn delta(&self) -> Delta {
        self.core.mean.delta()
    }
    /// The deltas corrected to first order for `bias_i`.
    pub fn bias_corrected_delta(&self, bias_i: &ImuBias) -> Delta {
        self.core.corrected(bias_i).delta
    }
    /// The state at the end of the interval from `state_i` with bias `bias_i`.
    pub fn predict(&self, state_i: &NavState, bias_i: &ImuBias) -> NavState {
        self.bias_corrected_delta(bias_i).predict(state_i, self.core.mean.params().gravity_m_s2())
    }
    /// The bias Jacobians in Forster's convention.
    pub fn bias_jacobians(&self) -> BiasJacobians {
        self.core.bias_jacobians()
    }
    /// Integrated time (s).
    pub fn delta_t_s(&self) -> f64 {
        self.core.mean.delta_t_s()
    }
    /// Number of readings integrated.
    pub fn n_integrations(&self) -> usize {
        self.core.mean.n_integrations()
    }
    /// The bias estimate integrated with.
    pub fn bias_hat(&self) -> &ImuBias {
        self.core.mean.bias_hat()
    }
    /// The scheme.
    pub fn scheme(&self) -> Scheme {
        self.core.mean.scheme()
    }
    /// The IMU parameters.
    pub fn params(&self) -> &PreintegrationParams {
        self.core.mean.params()
    }
}

impl Integrate for PreintegratedCombinedImu {
    fn integrate_reading(
        &mut self,
        acc: &Vector3<f64>,
        gyro: &Vector3<f64>,
        dt_s: f64,
        t: Option<Timestamp>,
    ) -> Result<(), PreintError> {
        self.core.check(acc, gyro, dt_s, t)?;
        // Z = A X, X' = Z + G Sb, TL = A S Aᵀ + noise + X' Gᵀ + G Zᵀ.
        let jacobians = self.core.step(acc, gyro, dt_s);
        let inputs = &jacobians.inputs;
        let g = join96(&inputs.b(), &inputs.c());
        let z = join96(&jacobians.apply(&self.cross[0]), &jacobians.apply(&self.cross[1]));
        let cross = z + g * self.bias_cov;
        let coupling = cross * g.transpose() + g * z.transpose();
        let coupling = SymBlocks9::from_matrix(&((coupling + coupling.transpose()) * 0.5));
        self.core.prop.add_to_covariance(&coupling);
        self.cross = [rows(&cross, 0), rows(&cross, 3)];
        let mut bias_cov = self.bias_cov;
        let ba = bias_cov.fixed_view::<3, 3>(0, 0) + self.bias_acc_covariance * dt_s;
        let bg = bias_cov.fixed_view::<3, 3>(3, 3) + self.bias_gyro_covariance * dt_s;
        bias_cov.fixed_view_mut::<3, 3>(0, 0).copy_from(&ba);
        bias_cov.fixed_view_mut::<3, 3>(3, 3).copy_from(&bg);
        self.bias_cov = bias_cov;
        Ok(())
    }
}

/// slam-core's pre-integration stage, as for [`crate::PreintegratedImu`].
impl Preintegrator for PreintegratedCombinedImu {
    type Error = PreintError;
    fn reset(&mut self, bias: &ImuBias) {
        PreintegratedCombinedImu::reset(self, bias);
    }
    fn integrate(&mut self, sample: &ImuSample, dt_s: f64) -> Result<(), PreintError> {
        self.integrate_sample(sample, dt_s)
    }
    fn delta_t_s(&self) -> f64 {
        self.core.mean.delta_t_s()
    }
    fn predict(&self, state_i: &NavState, bias_i: &ImuBias) -> NavState {
        PreintegratedCombinedImu::predict(self, state_i, bias_i)
    }
}
