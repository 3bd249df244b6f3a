//! The combined form (GTSAM's `PreintegratedCombinedMeasurements`): the same deltas and bias
//! Jacobians, and a 15×15 covariance of `[θ, p, v, b_a, b_g]` in which the biases are random
//! walks correlated with the pre-integrated measurement.
//!
//! Per sample, with `A`, `B`, `C` the 9×9 and 9×3 Jacobians of the plain form,
//! `F = [[A, B, C], [0, I₆]]` and
//! `Σ ← F Σ Fᵀ + blkdiag(B Σ_a Bᵀ/dt + C Σ_g Cᵀ/dt + Σ_int dt (position), Σ_ba dt, Σ_bg dt)`
//! (verified against the gtsam 4.3.0 wheel: the cross blocks carry `+B`, `+C`).
//!
//! With `G = [B C]`, `X` the cross-covariance with the biases and `S_b = blkdiag(S_a, S_g)`
//! theirs (block diagonal: the random walks start at zero and are independent): the 9×9 block
//! takes `A Σ Aᵀ` (the plain form's step) plus `X' Gᵀ + G Zᵀ`, with `Z = A X`,
//! `X' = Z + G S_b`. The products go by 3×3 blocks: `B = (0, c dt U, dt U)` and, without a
//! lever arm, `C = (Cθ, 0, 0)`, so twelve 3×3 products where the dense 9×6 algebra took the
//! equivalent of forty-eight.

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
    /// Covariance of `b_a` and of `b_g` (they are uncorrelated).
    bias_cov: [Matrix3<f64>; 2],
}

fn join96(b: &Blocks3, c: &Blocks3) -> SMatrix<f64, 9, 6> {
    let mut m = SMatrix::<f64, 9, 6>::zeros();
    m.fixed_view_mut::<9, 3>(0, 0).copy_from(&b.to_matrix());
    m.fixed_view_mut::<9, 3>(0, 3).copy_from(&c.to_matrix());
    m
}

/// `a bᵀ`.
fn times_transpose(a: &Matrix3<f64>, b: &Matrix3<f64>) -> Matrix3<f64> {
    a * b.transpose()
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
            bias_cov: [Matrix3::zeros(); 2],
        })
    }

    /// Starts a new interval with the bias estimate `bias_hat`.
    pub fn reset(&mut self, bias_hat: &ImuBias) {
        self.core.reset(bias_hat);
        self.cross = [Blocks3::zeros(); 2];
        self.bias_cov = [Matrix3::zeros(); 2];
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
        m.fixed_view_mut::<6, 6>(9, 9).copy_from(&self.bias_covariance());
        m
    }

    /// The covariance of `[b_a; b_g]`.
    fn bias_covariance(&self) -> SMatrix<f64, 6, 6> {
        let mut m = SMatrix::<f64, 6, 6>::zeros();
        m.fixed_view_mut::<3, 3>(0, 0).copy_from(&self.bias_cov[0]);
        m.fixed_view_mut::<3, 3>(3, 3).copy_from(&self.bias_cov[1]);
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
        out.fixed_view_mut::<6, 6>(9, 9).copy_from(&self.bias_covariance());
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
        let jacobians = self.core.step(acc, gyro, dt_s);
        let inputs = &jacobians.inputs;
        let (dt, cdt) = (inputs.dt, inputs.c * inputs.dt);
        let [s_a, s_g] = &self.bias_cov;
        // Z = A X; X' = Z + G S_b, with G S_b = (B S_a, C S_g).
        let z = [jacobians.apply(&self.cross[0]), jacobians.apply(&self.cross[1])];
        let u_sa = inputs.u * s_a;
        let xa = Blocks3 { t: z[0].t, p: z[0].p + u_sa * cdt, v: z[0].v + u_sa * dt };
        let mut xg = Blocks3 { t: z[1].t + inputs.c_theta * s_g, ..z[1] };
        if let Some(l) = &inputs.lever {
            let l_sg = l * s_g;
            xg.p += l_sg * cdt;
            xg.v += l_sg * dt;
        }
        // M = X' Gᵀ + G Zᵀ by 3×3 blocks (rows θ, y, v): with B_i = β_i U, β = (0, c dt, dt),
        // C_i = (Cθ, c dt L, dt L), M_ij = β_j X'a_i Uᵀ + X'g_i C_jᵀ + β_i U Za_jᵀ + C_i Zg_jᵀ.
        let beta = [0.0, cdt, dt];
        let (xa, xg) = ([xa.t, xa.p, xa.v], [xg.t, xg.p, xg.v]);
        let (za, zg) = ([z[0].t, z[0].p, z[0].v], [z[1].t, z[1].p, z[1].v]);
        let p: [Matrix3<f64>; 3] = std::array::from_fn(|i| times_transpose(&xa[i], &inputs.u));
        let r: [Matrix3<f64>; 3] = std::array::from_fn(|j| times_transpose(&inputs.u, &za[j]));
        let q: [Matrix3<f64>; 3] =
            std::array::from_fn(|i| times_transpose(&xg[i], &inputs.c_theta));
        let t: [Matrix3<f64>; 3] =
            std::array::from_fn(|j| times_transpose(&inputs.c_theta, &zg[j]));
        let lever = inputs.lever.map(|l| {
            let ql: [Matrix3<f64>; 3] = std::array::from_fn(|i| times_transpose(&xg[i], &l));
            let tl: [Matrix3<f64>; 3] = std::array::from_fn(|j| times_transpose(&l, &zg[j]));
            (ql, tl)
        });
        let m: [[Matrix3<f64>; 3]; 3] = std::array::from_fn(|i| {
            std::array::from_fn(|j| {
                let mut m = p[i] * beta[j] + r[j] * beta[i];
                if j == 0 {
                    m += q[i];
                }
                if i == 0 {
                    m += t[j];
                }
                if let Some((ql, tl)) = &lever {
                    m += ql[i] * beta[j] + tl[j] * beta[i];
                }
                m
            })
        });
        // The symmetric part, (M + Mᵀ)/2.
        let s = |i: usize, j: usize| (m[i][j] + m[j][i].transpose()) * 0.5;
        let coupling = SymBlocks9 {
            tt: s(0, 0),
            tp: s(0, 1),
            tv: s(0, 2),
            pp: s(1, 1),
            pv: s(1, 2),
            vv: s(2, 2),
        };
        self.core.prop.add_to_covariance(&coupling);
        self.cross =
            [Blocks3 { t: xa[0], p: xa[1], v: xa[2] }, Blocks3 { t: xg[0], p: xg[1], v: xg[2] }];
        self.bias_cov[0] += self.bias_acc_covariance * dt_s;
        self.bias_cov[1] += self.bias_gyro_covariance * dt_s;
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
