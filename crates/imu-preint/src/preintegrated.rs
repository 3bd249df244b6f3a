//! The pre-integrated measurements between two keyframes with a fixed bias estimate:
//! [`MeanPreintegration`] (the deltas only) and [`PreintegratedImu`] (deltas, 9×9 covariance,
//! bias Jacobians, first-order bias correction, prediction).

use nalgebra::{Matrix3, SMatrix, SVector, Vector3};
use slam_core::{ImuBias, ImuSample, LieGroup, NavState, Preintegrator, So3, Timestamp};

use crate::error::PreintError;
use crate::interval::{Integrate, check_finite_reading};
use crate::maths::{exp_jacobian_coefficients, exp_with, right_jacobian_with};
use crate::params::PreintegrationParams;
use crate::step::{
    Blocks3, Jacobians, Mean, Propagation, Scheme, body_readings, step_full, step_mean,
};

/// Pre-integrated rotation, position and velocity over `delta_t_s`, in the frame of the first
/// sample (no gravity: `ΔR_ij = R_iᵀ R_j`, `Δv_ij = R_iᵀ(v_j − v_i − g Δt)`,
/// `Δp_ij = R_iᵀ(p_j − p_i − v_i Δt − ½ g Δt²)`, theory.md §A.3).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Delta {
    /// `ΔR`.
    pub rotation: So3,
    /// `Δp` (m).
    pub position: Vector3<f64>,
    /// `Δv` (m/s).
    pub velocity: Vector3<f64>,
    /// `Δt` (s).
    pub delta_t_s: f64,
}

impl Delta {
    /// The state at the end of the interval from `state_i` at its start (theory.md §A.8):
    /// `R_j = R_i ΔR`, `p_j = p_i + v_i Δt + ½ g Δt² + R_i Δp`, `v_j = v_i + g Δt + R_i Δv`.
    pub fn predict(&self, state_i: &NavState, gravity_m_s2: &Vector3<f64>) -> NavState {
        let t = self.delta_t_s;
        let ri = state_i.rotation;
        NavState::new(
            ri.compose(&self.rotation),
            state_i.position
                + state_i.velocity * t
                + gravity_m_s2 * (0.5 * t * t)
                + ri.act(&self.position),
            state_i.velocity + gravity_m_s2 * t + ri.act(&self.velocity),
        )
    }
}

/// The bias Jacobians in Forster's convention, as `../tools/reference/imu_gtsam.py` prints them
/// and `slam preint` reports them: `ΔR(b̂ + δ) ≈ ΔR(b̂) Exp(d_r_d_bg δ_g)` (right perturbation),
/// the others additive (`Δp(b̂ + δ) ≈ Δp + d_p_d_ba δ_a + d_p_d_bg δ_g`), all in the frame of
/// the first sample.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BiasJacobians {
    /// `∂ΔR/∂b_g` (right perturbation).
    pub d_r_d_bg: Matrix3<f64>,
    /// `∂Δp/∂b_a`.
    pub d_p_d_ba: Matrix3<f64>,
    /// `∂Δp/∂b_g`.
    pub d_p_d_bg: Matrix3<f64>,
    /// `∂Δv/∂b_a`.
    pub d_v_d_ba: Matrix3<f64>,
    /// `∂Δv/∂b_g`.
    pub d_v_d_bg: Matrix3<f64>,
}

/// The deltas of one interval without covariance or Jacobians (the cheapest propagation, for
/// motion over a sweep).
#[derive(Clone, Debug, PartialEq)]
pub struct MeanPreintegration {
    params: PreintegrationParams,
    scheme: Scheme,
    bias_hat: ImuBias,
    bias_is_finite: bool,
    delta_t_s: f64,
    n_integrations: usize,
    mean: Mean,
}

fn bias_is_finite(b: &ImuBias) -> bool {
    b.accel_m_s2.iter().chain(b.gyro_rad_s.iter()).all(|v| v.is_finite())
}

impl MeanPreintegration {
    /// An empty interval integrated with the bias estimate `bias_hat`.
    pub fn new(
        params: PreintegrationParams,
        scheme: Scheme,
        bias_hat: ImuBias,
    ) -> Result<Self, PreintError> {
        if !bias_is_finite(&bias_hat) {
            return Err(PreintError::NonFinite { what: "the bias estimate" });
        }
        Ok(Self {
            params,
            scheme,
            bias_hat,
            bias_is_finite: true,
            delta_t_s: 0.0,
            n_integrations: 0,
            mean: Mean::zero(scheme),
        })
    }

    /// Starts a new interval with the bias estimate `bias_hat` (a non-finite bias is reported
    /// by the next integration).
    pub fn reset(&mut self, bias_hat: &ImuBias) {
        self.bias_hat = *bias_hat;
        self.bias_is_finite = bias_is_finite(bias_hat);
        self.delta_t_s = 0.0;
        self.n_integrations = 0;
        self.mean = Mean::zero(self.scheme);
    }

    /// Checks one reading and its time step; the error names the reading by the number of
    /// readings integrated before it.
    #[inline(always)]
    fn check(
        &self,
        acc: &Vector3<f64>,
        gyro: &Vector3<f64>,
        dt_s: f64,
        t: Option<Timestamp>,
    ) -> Result<(), PreintError> {
        let index = self.n_integrations;
        if !self.bias_is_finite {
            return Err(PreintError::NonFinite { what: "the bias estimate" });
        }
        check_finite_reading(index, t, acc, gyro)?;
        if !(dt_s.is_finite() && dt_s > 0.0) {
            return Err(PreintError::BadTimeStep { index, dt_s });
        }
        Ok(())
    }

    /// Integrates one reading (specific force `acc` in m/s², angular rate `gyro` in rad/s, in
    /// the sensor frame) held over `dt_s` seconds.
    pub fn integrate_measurement(
        &mut self,
        acc: &Vector3<f64>,
        gyro: &Vector3<f64>,
        dt_s: f64,
    ) -> Result<(), PreintError> {
        self.integrate_reading(acc, gyro, dt_s, None)
    }

    /// Integrates every sample but the last over `t[k+1] − t[k]` (as
    /// [`PreintegratedImu::integrate_samples`]).
    pub fn integrate_samples(&mut self, samples: &[ImuSample]) -> Result<(), PreintError> {
        self.integrate_rows(samples)
    }

    /// Integrates `[start, end]`, splitting the samples that straddle its ends (as
    /// [`PreintegratedImu::integrate_interval`]).
    pub fn integrate_interval(
        &mut self,
        samples: &[ImuSample],
        start: Timestamp,
        end: Timestamp,
    ) -> Result<(), PreintError> {
        self.integrate_pieces(samples, start, end)
    }

    /// The deltas so far.
    pub fn delta(&self) -> Delta {
        mean_delta(&self.mean, self.delta_t_s)
    }
    /// The state at the end of the interval from `state_i`, with the integration bias.
    pub fn predict(&self, state_i: &NavState) -> NavState {
        self.delta().predict(state_i, self.params.gravity_m_s2())
    }
    /// Integrated time (s).
    pub fn delta_t_s(&self) -> f64 {
        self.delta_t_s
    }
    /// Number of readings integrated.
    pub fn n_integrations(&self) -> usize {
        self.n_integrations
    }
    /// The bias estimate integrated with.
    pub fn bias_hat(&self) -> &ImuBias {
        &self.bias_hat
    }
    /// The scheme.
    pub fn scheme(&self) -> Scheme {
        self.scheme
    }
    /// The parameters.
    pub fn params(&self) -> &PreintegrationParams {
        &self.params
    }
}

impl Integrate for MeanPreintegration {
    #[inline(always)]
    fn integrate_reading(
        &mut self,
        acc: &Vector3<f64>,
        gyro: &Vector3<f64>,
        dt_s: f64,
        t: Option<Timestamp>,
    ) -> Result<(), PreintError> {
        self.check(acc, gyro, dt_s, t)?;
        let body = body_readings::<false>(&self.params, &self.bias_hat, acc, gyro);
        step_mean(&mut self.mean, &body, dt_s);
        self.delta_t_s += dt_s;
        self.n_integrations += 1;
        Ok(())
    }
}

pub(crate) fn mean_delta(mean: &Mean, delta_t_s: f64) -> Delta {
    match mean {
        Mean::Tangent { theta, p, v } => {
            Delta { rotation: So3::exp(theta), position: *p, velocity: *v, delta_t_s }
        }
        Mean::Manifold { r, p, v } => Delta {
            rotation: So3::from_matrix_unchecked(*r),
            position: *p,
            velocity: *v,
            delta_t_s,
        },
    }
}

/// The mean with its bias Jacobians and 9×9 covariance, shared by the plain and the combined
/// forms (the combined form adds its bias terms to the covariance).
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Core {
    pub(crate) mean: MeanPreintegration,
    /// The covariance and the bias Jacobians in the scheme's own chart (tangent: of `ζ`;
    /// manifold: every error in the first sample's frame, the rotation's as a left
    /// perturbation), position rows in shifted coordinates `y = p − Δt v` (`step.rs`).
    pub(crate) prop: Propagation,
}

/// The bias-corrected deltas with their Jacobians with respect to the bias (rotation in right
/// perturbation of the corrected `ΔR`, order `[acc; gyro]`).
#[derive(Clone, Copy, Debug)]
pub(crate) struct Corrected {
    pub(crate) delta: Delta,
    pub(crate) d_rotation: SMatrix<f64, 3, 6>,
    pub(crate) d_position: SMatrix<f64, 3, 6>,
    pub(crate) d_velocity: SMatrix<f64, 3, 6>,
}

fn join36(a: &Matrix3<f64>, g: &Matrix3<f64>) -> SMatrix<f64, 3, 6> {
    let mut m = SMatrix::<f64, 3, 6>::zeros();
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(a);
    m.fixed_view_mut::<3, 3>(0, 3).copy_from(g);
    m
}

impl Core {
    pub(crate) fn new(
        params: PreintegrationParams,
        scheme: Scheme,
        bias_hat: ImuBias,
    ) -> Result<Self, PreintError> {
        Ok(Self {
            mean: MeanPreintegration::new(params, scheme, bias_hat)?,
            prop: Propagation::zeros(),
        })
    }

    pub(crate) fn reset(&mut self, bias_hat: &ImuBias) {
        self.mean.reset(bias_hat);
        self.prop = Propagation::zeros();
    }

    /// One reading, checked by [`Core::check`]: the mean, the bias Jacobians and the covariance
    /// propagated (see [`step_full`]); returns the sample's Jacobians.
    #[inline(always)]
    pub(crate) fn step(&mut self, acc: &Vector3<f64>, gyro: &Vector3<f64>, dt_s: f64) -> Jacobians {
        let jacobians = if self.mean.params.is_simple() {
            self.step_with::<true>(acc, gyro, dt_s)
        } else {
            self.step_general(acc, gyro, dt_s)
        };
        self.mean.delta_t_s += dt_s;
        self.mean.n_integrations += 1;
        jacobians
    }

    /// [`Core::step`] for any configuration, out of line so that it leaves the code of the
    /// common one alone.
    #[inline(never)]
    fn step_general(&mut self, acc: &Vector3<f64>, gyro: &Vector3<f64>, dt_s: f64) -> Jacobians {
        self.step_with::<false>(acc, gyro, dt_s)
    }

    #[inline(always)]
    fn step_with<const SIMPLE: bool>(
        &mut self,
        acc: &Vector3<f64>,
        gyro: &Vector3<f64>,
        dt_s: f64,
    ) -> Jacobians {
        let m = &mut self.mean;
        let body = body_readings::<SIMPLE>(&m.params, &m.bias_hat, acc, gyro);
        step_full::<SIMPLE>(&m.params, &mut m.mean, &body, dt_s, m.delta_t_s, &mut self.prop)
    }

    /// Checks one reading and its time step (see [`MeanPreintegration`]).
    #[inline(always)]
    pub(crate) fn check(
        &self,
        acc: &Vector3<f64>,
        gyro: &Vector3<f64>,
        dt_s: f64,
        t: Option<Timestamp>,
    ) -> Result<(), PreintError> {
        self.mean.check(acc, gyro, dt_s, t)
    }

    /// `ΔR` as a matrix (the frame conversions need it).
    pub(crate) fn delta_rotation_matrix(&self) -> Matrix3<f64> {
        match &self.mean.mean {
            Mean::Tangent { theta, .. } => *So3::exp(theta).matrix(),
            Mean::Manifold { r, .. } => *r,
        }
    }

    /// The map from the scheme's covariance to GTSAM's `preintMeasCov` chart (block
    /// diagonal, θ, p, v): identity for the tangent scheme; `(ΔRᵀ, ΔRᵀ, ΔRᵀ)` for the manifold
    /// scheme, whose errors are all kept in the first sample's frame (the rotation error as a
    /// left perturbation, `step.rs`) and GTSAM's in the latest sample's.
    pub(crate) fn to_gtsam_chart(&self) -> [Matrix3<f64>; 3] {
        match self.mean.scheme {
            Scheme::Tangent => [Matrix3::identity(); 3],
            Scheme::Manifold => [self.delta_rotation_matrix().transpose(); 3],
        }
    }

    /// The map from the manifold scheme's covariance to Forster et al.'s chart: `(ΔRᵀ, I, I)`
    /// (the rotation error from a left to a right perturbation).
    pub(crate) fn to_first_frame_chart(&self) -> [Matrix3<f64>; 3] {
        [self.delta_rotation_matrix().transpose(), Matrix3::identity(), Matrix3::identity()]
    }

    /// The map from the scheme's covariance to the IMU factor's residual chart
    /// (`residualCovariance`): tangent `(J_r(θ), Rᵀ, Rᵀ)` with `R = Exp(θ)`; manifold as
    /// [`Core::to_gtsam_chart`].
    pub(crate) fn to_residual_chart(&self) -> [Matrix3<f64>; 3] {
        match &self.mean.mean {
            Mean::Tangent { theta, .. } => {
                let rt = So3::exp(theta).matrix().transpose();
                [So3::right_jacobian(theta), rt, rt]
            }
            Mean::Manifold { .. } => self.to_gtsam_chart(),
        }
    }

    /// The bias Jacobians in `(θ, p, v)` rows and the scheme's chart (they are propagated in
    /// shifted coordinates, the manifold scheme's rotation rows as a left perturbation).
    pub(crate) fn position_bias_jacobians(&self) -> (Blocks3, Blocks3) {
        let t = self.mean.delta_t_s;
        let (a, mut g) = (self.prop.acc().unshifted(t), self.prop.gyro().unshifted(t));
        if let Mean::Manifold { r, .. } = &self.mean.mean {
            // ∂b_a has no rotation rows.
            g.t = r.transpose() * g.t;
        }
        (a, g)
    }

    /// The 9×9 covariance in the scheme's chart with position rows (not shifted).
    pub(crate) fn position_covariance(&self) -> SMatrix<f64, 9, 9> {
        self.prop.covariance().unshifted(self.mean.delta_t_s).to_matrix()
    }

    pub(crate) fn bias_jacobians(&self) -> BiasJacobians {
        let (a, g) = self.position_bias_jacobians();
        let (a, g) = (&a, &g);
        let d_r_d_bg = match &self.mean.mean {
            Mean::Tangent { theta, .. } => So3::right_jacobian(theta) * g.t,
            Mean::Manifold { .. } => g.t,
        };
        BiasJacobians { d_r_d_bg, d_p_d_ba: a.p, d_p_d_bg: g.p, d_v_d_ba: a.v, d_v_d_bg: g.v }
    }

    /// The deltas corrected to first order for `bias_i` (GTSAM's `biasCorrectedDelta`).
    pub(crate) fn corrected(&self, bias_i: &ImuBias) -> Corrected {
        let hat = &self.mean.bias_hat;
        let da = bias_i.accel_m_s2 - hat.accel_m_s2;
        let dg = bias_i.gyro_rad_s - hat.gyro_rad_s;
        let (a, g) = self.position_bias_jacobians();
        let (a, g) = (&a, &g);
        let lin = |m: &Mean| -> (Vector3<f64>, Vector3<f64>) {
            match m {
                Mean::Tangent { p, v, .. } | Mean::Manifold { p, v, .. } => {
                    (p + a.p * da + g.p * dg, v + a.v * da + g.v * dg)
                }
            }
        };
        let (position, velocity) = lin(&self.mean.mean);
        let d_position = join36(&a.p, &g.p);
        let d_velocity = join36(&a.v, &g.v);
        let (rotation, d_rotation) = match &self.mean.mean {
            Mean::Tangent { theta, .. } => {
                // ζ is corrected linearly; ΔR = Exp(θ + H δb).
                let th = theta + a.t * da + g.t * dg;
                let jr = So3::right_jacobian(&th);
                (So3::exp(&th), join36(&(jr * a.t), &(jr * g.t)))
            }
            Mean::Manifold { r, .. } => {
                // ΔR(b) = ΔR Exp(∂ΔR/∂b δb).
                let phi = a.t * da + g.t * dg;
                let t2 = phi.norm_squared();
                let (ca, cb, cc) = exp_jacobian_coefficients(t2);
                let corrected = r * exp_with(&phi, t2, ca, cb);
                let jr = right_jacobian_with(&phi, t2, cb, cc);
                (So3::from_matrix_unchecked(corrected), join36(&(jr * a.t), &(jr * g.t)))
            }
        };
        Corrected {
            delta: Delta { rotation, position, velocity, delta_t_s: self.mean.delta_t_s },
            d_rotation,
            d_position,
            d_velocity,
        }
    }
}

/// `D S Dᵀ` for a block-diagonal `D = (d₀, d₁, d₂)`.
pub(crate) fn conjugate_block_diagonal(
    d: &[Matrix3<f64>; 3],
    s: &SMatrix<f64, 9, 9>,
) -> SMatrix<f64, 9, 9> {
    let mut out = SMatrix::<f64, 9, 9>::zeros();
    for r in 0..3 {
        for c in 0..3 {
            let block = d[r] * s.fixed_view::<3, 3>(3 * r, 3 * c) * d[c].transpose();
            out.fixed_view_mut::<3, 3>(3 * r, 3 * c).copy_from(&block);
        }
    }
    (out + out.transpose()) * 0.5
}

/// IMU pre-integration with its 9×9 covariance (order θ, p, v) and bias Jacobians (GTSAM's
/// `PreintegratedImuMeasurements` in either scheme).
///
/// ```
/// use imu_preint::{PreintegratedImu, PreintegrationParams, Scheme};
/// use slam_core::{ImuBias, LieGroup, NavState};
/// use slam_core::nalgebra::Vector3;
///
/// let params = PreintegrationParams::z_up(9.81, 2e-3, 1.7e-4, 1e-4)?;
/// let mut pim = PreintegratedImu::new(params, Scheme::Tangent, ImuBias::zero())?;
/// for _ in 0..200 {
///     // a level IMU at rest reads +g upwards
///     pim.integrate_measurement(&Vector3::new(0.0, 0.0, 9.81), &Vector3::zeros(), 0.005)?;
/// }
/// let at_rest = NavState::identity();
/// let predicted = pim.predict(&at_rest, &ImuBias::zero());
/// assert!(predicted.position.norm() < 1e-12 && predicted.velocity.norm() < 1e-12);
/// # Ok::<(), imu_preint::PreintError>(())
/// ```
#[derive(Clone, Debug, PartialEq)]
pub struct PreintegratedImu {
    pub(crate) core: Core,
}

impl PreintegratedImu {
    /// An empty interval integrated with the bias estimate `bias_hat`.
    pub fn new(
        params: PreintegrationParams,
        scheme: Scheme,
        bias_hat: ImuBias,
    ) -> Result<Self, PreintError> {
        Ok(Self { core: Core::new(params, scheme, bias_hat)? })
    }

    /// Starts a new interval with the bias estimate `bias_hat`.
    pub fn reset(&mut self, bias_hat: &ImuBias) {
        self.core.reset(bias_hat);
    }

    /// Integrates one reading (specific force `acc` in m/s², angular rate `gyro` in rad/s, in
    /// the sensor frame) held over `dt_s` seconds (GTSAM's `integrateMeasurement`).
    pub fn integrate_measurement(
        &mut self,
        acc: &Vector3<f64>,
        gyro: &Vector3<f64>,
        dt_s: f64,
    ) -> Result<(), PreintError> {
        self.integrate_reading(acc, gyro, dt_s, None)
    }

    /// Integrates every sample but the last over `t[k+1] − t[k]` (the convention of
    /// `slam preint` and `imu_gtsam.py`). Errors name the offending sample's index.
    pub fn integrate_samples(&mut self, samples: &[ImuSample]) -> Result<(), PreintError> {
        self.integrate_rows(samples)
    }

    /// Integrates the interval `[start, end]` of `samples`, splitting the samples that straddle
    /// its ends (each sample is held until the next one's time). The samples must cover the
    /// interval; errors name the offending sample's index.
    pub fn integrate_interval(
        &mut self,
        samples: &[ImuSample],
        start: Timestamp,
        end: Timestamp,
    ) -> Result<(), PreintError> {
        self.integrate_pieces(samples, start, end)
    }

    /// The deltas (integration bias).
    pub fn delta(&self) -> Delta {
        self.core.mean.delta()
    }
    /// The deltas corrected to first order for the bias `bias_i` (tangent: `ζ + H δb`;
    /// manifold: `ΔR Exp(∂ΔR/∂b_g δb_g)`, `Δp + ∂Δp/∂b δb`, `Δv + ∂Δv/∂b δb`).
    pub fn bias_corrected_delta(&self, bias_i: &ImuBias) -> Delta {
        self.core.corrected(bias_i).delta
    }
    /// The state at the end of the interval from `state_i` with bias `bias_i` (GTSAM's
    /// `predict`).
    pub fn predict(&self, state_i: &NavState, bias_i: &ImuBias) -> NavState {
        self.bias_corrected_delta(bias_i).predict(state_i, self.core.mean.params.gravity_m_s2())
    }
    /// GTSAM's `preintMeasCov`: the 9×9 covariance of the pre-integrated measurement, order
    /// θ, p, v (tangent: of `ζ`; manifold: of `(ΔR, Δp, Δv)` with position and velocity errors
    /// in the frame of the latest sample).
    pub fn covariance(&self) -> SMatrix<f64, 9, 9> {
        conjugate_block_diagonal(&self.core.to_gtsam_chart(), &self.core.position_covariance())
    }
    /// The covariance in Forster et al.'s chart (θ, p, v with additive position and velocity
    /// errors in the frame of the first sample), the manifold scheme's own.
    pub fn covariance_first_frame(&self) -> Option<SMatrix<f64, 9, 9>> {
        (self.core.mean.scheme == Scheme::Manifold).then(|| {
            conjugate_block_diagonal(
                &self.core.to_first_frame_chart(),
                &self.core.position_covariance(),
            )
        })
    }
    /// The covariance of the IMU factor's residual, GTSAM 4.3's `residualCovariance()`:
    /// tangent `D Σ Dᵀ` with `D = (J_r(θ), Rᵀ, Rᵀ)`; manifold `preintMeasCov`.
    pub fn residual_covariance(&self) -> SMatrix<f64, 9, 9> {
        conjugate_block_diagonal(&self.core.to_residual_chart(), &self.core.position_covariance())
    }
    /// The bias Jacobians in Forster's convention (see [`BiasJacobians`]).
    pub fn bias_jacobians(&self) -> BiasJacobians {
        self.core.bias_jacobians()
    }
    /// The bias Jacobians in the scheme's own chart, `(∂/∂b_a, ∂/∂b_g)` (9×3 each, rows θ, p,
    /// v): tangent GTSAM's `preintegrated_H_biasAcc/Omega`; manifold
    /// `[∂ΔR/∂b (right); ∂Δp/∂b; ∂Δv/∂b]`.
    pub fn preintegrated_bias_jacobians(&self) -> (SMatrix<f64, 9, 3>, SMatrix<f64, 9, 3>) {
        let (a, g) = self.core.position_bias_jacobians();
        (a.to_matrix(), g.to_matrix())
    }
    /// The tangent scheme's pre-integrated vector `ζ = [θ; p; v]` (GTSAM's `preintegrated()`);
    /// `None` for the manifold scheme.
    pub fn preintegrated(&self) -> Option<SVector<f64, 9>> {
        match &self.core.mean.mean {
            Mean::Tangent { theta, p, v } => {
                let mut z = SVector::<f64, 9>::zeros();
                z.fixed_rows_mut::<3>(0).copy_from(theta);
                z.fixed_rows_mut::<3>(3).copy_from(p);
                z.fixed_rows_mut::<3>(6).copy_from(v);
                Some(z)
            }
            Mean::Manifold { .. } => None,
        }
    }
    /// Integrated time (s).
    pub fn delta_t_s(&self) -> f64 {
        self.core.mean.delta_t_s
    }
    /// Number of readings integrated.
    pub fn n_integrations(&self) -> usize {
        self.core.mean.n_integrations
    }
    /// The bias estimate integrated with.
    pub fn bias_hat(&self) -> &ImuBias {
        &self.core.mean.bias_hat
    }
    /// The scheme.
    pub fn scheme(&self) -> Scheme {
        self.core.mean.scheme
    }
    /// The parameters.
    pub fn params(&self) -> &PreintegrationParams {
        &self.core.mean.params
    }
}

impl Integrate for PreintegratedImu {
    #[inline(always)]
    fn integrate_reading(
        &mut self,
        acc: &Vector3<f64>,
        gyro: &Vector3<f64>,
        dt_s: f64,
        t: Option<Timestamp>,
    ) -> Result<(), PreintError> {
        self.core.check(acc, gyro, dt_s, t)?;
        self.core.step(acc, gyro, dt_s);
        Ok(())
    }
}

/// slam-core's pre-integration stage. `integrate` reports a non-finite sample, a
/// non-positive `dt` or a non-finite bias (set by `reset`) as [`PreintError`].
impl Preintegrator for PreintegratedImu {
    type Error = PreintError;
    fn reset(&mut self, bias: &ImuBias) {
        PreintegratedImu::reset(self, bias);
    }
    fn integrate(&mut self, sample: &ImuSample, dt_s: f64) -> Result<(), PreintError> {
        self.integrate_sample(sample, dt_s)
    }
    fn delta_t_s(&self) -> f64 {
        self.core.mean.delta_t_s
    }
    fn predict(&self, state_i: &NavState, bias_i: &ImuBias) -> NavState {
        PreintegratedImu::predict(self, state_i, bias_i)
    }
}
