//! The factors of pose graphs: between, prior, and pose–landmark observations, each with
//! analytic Jacobians (checked against finite differences in `tests/factors.rs`).
//!
//! All residuals are unwhitened; the cost is `½ ρ(rᵀ Ω r)` (slam-core's convention).

use core::marker::PhantomData;

use nalgebra::{
    DMatrixViewMut, DVectorViewMut, Matrix2, Matrix2x3, Matrix3, Point2, Point3, SMatrix, SVector,
    Vector2, Vector3,
};
use slam_core::graph::{Factor, Key, KeyId, NoiseModel, RobustKernel, Values, Variable};
use slam_core::{FactorError, LieGroup, Se2};

/// `r = Log(Z⁻¹ X_i⁻¹ X_j)`: the pose of `j` in the frame of `i` is measured as `Z`
/// (GTSAM's `BetweenFactor`; g2o's `EDGE_SE2`/`EDGE_SE3:QUAT` read as architecture.md §4 says).
///
/// Jacobians with right perturbations: `∂r/∂ξ_j = J_r⁻¹(r)`,
/// `∂r/∂ξ_i = −J_r⁻¹(r) · Ad((Z⁻¹X_i⁻¹X_j)⁻¹) · …` (computed as
/// [`LieGroup::log_between_with_jacobians`] of `X_i Z` and `X_j`, chained with `Ad(Z⁻¹)`).
#[derive(Clone, Debug)]
pub struct BetweenFactor<G, const N: usize> {
    keys: [KeyId; 2],
    measured: G,
    measured_inverse_adjoint: SMatrix<f64, N, N>,
    noise: NoiseModel,
    kernel: RobustKernel,
}

impl<G: LieGroup<N> + Variable, const N: usize> BetweenFactor<G, N> {
    /// A between factor on `from`, `to` with measurement `from_T_to` and a noise model of
    /// dimension `N`. Errors if the noise model has the wrong dimension.
    pub fn new(
        from: Key<G>,
        to: Key<G>,
        measured: G,
        noise: NoiseModel,
    ) -> Result<Self, FactorError> {
        check_dim(&noise, N)?;
        let measured_inverse_adjoint = measured.inverse().adjoint();
        Ok(Self {
            keys: [from.id(), to.id()],
            measured,
            measured_inverse_adjoint,
            noise,
            kernel: RobustKernel::none(),
        })
    }
    /// The same factor with a robust kernel.
    pub fn with_kernel(mut self, kernel: RobustKernel) -> Self {
        self.kernel = kernel;
        self
    }
    /// The measurement `Z`.
    pub fn measured(&self) -> &G {
        &self.measured
    }
}

fn check_dim(noise: &NoiseModel, n: usize) -> Result<(), FactorError> {
    if noise.dim() == n {
        Ok(())
    } else {
        Err(FactorError::Shape(format!(
            "noise model has dimension {} but the residual has dimension {n}",
            noise.dim()
        )))
    }
}

fn copy_block<const R: usize, const C: usize>(
    dst: &mut DMatrixViewMut<'_, f64>,
    src: &SMatrix<f64, R, C>,
) {
    dst.copy_from(src);
}

impl<G: LieGroup<N> + Variable, const N: usize> Factor for BetweenFactor<G, N> {
    fn keys(&self) -> &[KeyId] {
        &self.keys
    }
    fn residual_dim(&self) -> usize {
        N
    }
    fn evaluate(
        &self,
        values: &Values,
        mut residual: DVectorViewMut<'_, f64>,
        jacobians: Option<&mut [DMatrixViewMut<'_, f64>]>,
    ) -> Result<(), FactorError> {
        let xi = values.get(Key::<G>::from_id(self.keys[0]))?;
        let xj = values.get(Key::<G>::from_id(self.keys[1]))?;
        let xiz = xi.compose(&self.measured);
        match jacobians {
            None => residual.copy_from(&xiz.between(xj).log()),
            Some(j) => {
                let (e, j_iz, j_j) = xiz.log_between_with_jacobians(xj);
                residual.copy_from(&e);
                copy_block(&mut j[0], &(j_iz * self.measured_inverse_adjoint));
                copy_block(&mut j[1], &j_j);
            }
        }
        Ok(())
    }
    fn noise_model(&self) -> &NoiseModel {
        &self.noise
    }
    fn robust_kernel(&self) -> RobustKernel {
        self.kernel
    }
}

/// g2o's `EdgeSE3` error: `r = [t; q_xyz]` of `Δ = Z⁻¹ X_i⁻¹ X_j`, the translation and the
/// vector part of the unit quaternion of `Δ` taken with `q_w ≥ 0` (g2o's `toVectorMQT`), so
/// that with the file's information matrix `M` (in `(x, y, z, q_x, q_y, q_z)` order, as the
/// `EDGE_SE3:QUAT` line holds it) the factor's `rᵀ M r` is g2o's own χ² term for the edge.
///
/// [`BetweenFactor`] on SE(3) uses the SE(3) logarithm instead (GTSAM's error): the two agree
/// to first order (`q_xyz ≈ φ/2`, the log's translation part `≈ t`), so they have different
/// optima on noisy graphs. This factor reproduces g2o's cost; the variables, their retraction
/// and the tangent order `[ω; v]` stay the project's.
///
/// Jacobians with right perturbations `X ← X Exp(ξ)`: with `Δ = (R, t)` and `q = (w, u)`,
/// `∂r/∂ξ_j = M_Δ = [0, R; ½(w I + u^), 0]` and `∂r/∂ξ_i = −M_Δ · Ad(X_j⁻¹ X_i)`. The sign
/// normalisation makes `r` jump where `w` changes sign (a relative rotation of π), as g2o's does.
#[derive(Clone, Debug)]
pub struct QuaternionErrorBetweenFactor {
    keys: [KeyId; 2],
    measured_inverse: slam_core::Se3,
    noise: NoiseModel,
    kernel: RobustKernel,
}

impl QuaternionErrorBetweenFactor {
    /// The edge `from → to` with measurement `from_T_to` and the information of the residual
    /// `[t; q_xyz]` (6-dimensional). Errors if the noise model has another dimension.
    pub fn new(
        from: Key<slam_core::Se3>,
        to: Key<slam_core::Se3>,
        measured: slam_core::Se3,
        noise: NoiseModel,
    ) -> Result<Self, FactorError> {
        check_dim(&noise, 6)?;
        Ok(Self {
            keys: [from.id(), to.id()],
            measured_inverse: measured.inverse(),
            noise,
            kernel: RobustKernel::none(),
        })
    }
    /// The same factor with a robust kernel.
    pub fn with_kernel(mut self, kernel: RobustKernel) -> Self {
        self.kernel = kernel;
        self
    }
}

impl Factor for QuaternionErrorBetweenFactor {
    fn keys(&self) -> &[KeyId] {
        &self.keys
    }
    fn residual_dim(&self) -> usize {
        6
    }
    fn evaluate(
        &self,
        values: &Values,
        mut residual: DVectorViewMut<'_, f64>,
        jacobians: Option<&mut [DMatrixViewMut<'_, f64>]>,
    ) -> Result<(), FactorError> {
        use nalgebra::Matrix6;
        let xi = values.get(Key::<slam_core::Se3>::from_id(self.keys[0]))?;
        let xj = values.get(Key::<slam_core::Se3>::from_id(self.keys[1]))?;
        let relative = xi.between(xj);
        let delta = self.measured_inverse.compose(&relative);
        let q = delta.rotation().to_quaternion();
        let q = if q.w < 0.0 { -q.into_inner() } else { q.into_inner() };
        let (w, u) = (q.w, q.imag());
        let t = delta.translation();
        residual.copy_from(&nalgebra::Vector6::new(t.x, t.y, t.z, u.x, u.y, u.z));
        if let Some(j) = jacobians {
            let mut m = Matrix6::zeros();
            m.fixed_view_mut::<3, 3>(0, 3).copy_from(delta.rotation().matrix());
            let dq = (Matrix3::identity() * w + u.cross_matrix()) * 0.5;
            m.fixed_view_mut::<3, 3>(3, 0).copy_from(&dq);
            let ad = relative.inverse().adjoint();
            copy_block(&mut j[0], &(-(m * ad)));
            copy_block(&mut j[1], &m);
        }
        Ok(())
    }
    fn noise_model(&self) -> &NoiseModel {
        &self.noise
    }
    fn robust_kernel(&self) -> RobustKernel {
        self.kernel
    }
}

/// `r = Log(Z⁻¹ X)`: a prior on one pose (GTSAM's `PriorFactor`), or on any variable through
/// its own chart: `r = local(Z, X)` (so for Euclidean variables, `r = X − Z`).
///
/// Jacobian: `J_r⁻¹(r)` for Lie groups (through the chart's local coordinates in general).
#[derive(Clone, Debug)]
pub struct PriorFactor<V> {
    keys: [KeyId; 1],
    prior: V,
    noise: NoiseModel,
    kernel: RobustKernel,
}

impl<V: Variable> PriorFactor<V> {
    /// A prior `prior` on `key`; the noise model must have the variable's dimension.
    pub fn new(key: Key<V>, prior: V, noise: NoiseModel) -> Result<Self, FactorError> {
        check_dim(&noise, V::DIM)?;
        Ok(Self { keys: [key.id()], prior, noise, kernel: RobustKernel::none() })
    }
    /// The same factor with a robust kernel.
    pub fn with_kernel(mut self, kernel: RobustKernel) -> Self {
        self.kernel = kernel;
        self
    }
}

/// Variables whose local-coordinate Jacobian `∂ local(Z, X ⊕ δ)/∂δ` at δ = 0 is known in
/// closed form; implemented for every variable type of slam-core.
pub trait PriorJacobian: Variable {
    /// `∂ local(prior, self ⊕ δ) / ∂δ` at `δ = 0`, written column-major into `out`
    /// (`DIM × DIM`), given `r = local(prior, self)`.
    fn prior_jacobian(r: &[f64], out: &mut DMatrixViewMut<'_, f64>);
}

macro_rules! lie_prior_jacobian {
    ($t:ty, $n:literal) => {
        impl PriorJacobian for $t {
            fn prior_jacobian(r: &[f64], out: &mut DMatrixViewMut<'_, f64>) {
                let e = SVector::<f64, $n>::from_column_slice(r);
                out.copy_from(&<$t as LieGroup<$n>>::right_jacobian_inverse(&e));
            }
        }
    };
}
lie_prior_jacobian!(slam_core::Se2, 3);
lie_prior_jacobian!(slam_core::Se3, 6);
lie_prior_jacobian!(slam_core::So3, 3);
lie_prior_jacobian!(slam_core::So2, 1);

macro_rules! vector_prior_jacobian {
    ($t:ty) => {
        impl PriorJacobian for $t {
            fn prior_jacobian(_r: &[f64], out: &mut DMatrixViewMut<'_, f64>) {
                out.fill_with_identity();
            }
        }
    };
}
vector_prior_jacobian!(Vector2<f64>);
vector_prior_jacobian!(Vector3<f64>);
vector_prior_jacobian!(slam_core::ImuBias);

/// The navigation state's chart is component-wise (GTSAM's `NavState::localCoordinates`):
/// `r = [Log(R_Zᵀ R); R_Zᵀ(p − p_Z); R_Zᵀ(v − v_Z)]` and `X ⊕ δ = (R Exp δθ, p + R δp, v + R δv)`,
/// so `∂r/∂δ = diag(J_r⁻¹(r_θ), R_Zᵀ R, R_Zᵀ R)` with `R_Zᵀ R = Exp(r_θ)`: a function of `r`.
impl PriorJacobian for slam_core::NavState {
    fn prior_jacobian(r: &[f64], out: &mut DMatrixViewMut<'_, f64>) {
        let phi = Vector3::new(r[0], r[1], r[2]);
        let rot = *slam_core::So3::exp(&phi).matrix();
        out.fill(0.0);
        out.fixed_view_mut::<3, 3>(0, 0).copy_from(&slam_core::So3::right_jacobian_inverse(&phi));
        out.fixed_view_mut::<3, 3>(3, 3).copy_from(&rot);
        out.fixed_view_mut::<3, 3>(6, 6).copy_from(&rot);
    }
}

impl<V: PriorJacobian> Factor for PriorFactor<V> {
    fn keys(&self) -> &[KeyId] {
        &self.keys
    }
    fn residual_dim(&self) -> usize {
        V::DIM
    }
    fn evaluate(
        &self,
        values: &Values,
        mut residual: DVectorViewMut<'_, f64>,
        jacobians: Option<&mut [DMatrixViewMut<'_, f64>]>,
    ) -> Result<(), FactorError> {
        let x = values.get(Key::<V>::from_id(self.keys[0]))?;
        let mut r = [0.0; 16];
        let r = &mut r[..V::DIM];
        self.prior.local_slice(x, r);
        residual.copy_from_slice(r);
        if let Some(j) = jacobians {
            V::prior_jacobian(r, &mut j[0]);
        }
        Ok(())
    }
    fn noise_model(&self) -> &NoiseModel {
        &self.noise
    }
    fn robust_kernel(&self) -> RobustKernel {
        self.kernel
    }
}

/// Ties a 3-D navigation state to a planar pose: `r = Log((L(X) · C)⁻¹ · P)`, with `X` the
/// planar pose (`Se2`), `L` its lift to SE(3) (`z = 0`, a rotation about `z`; a group
/// homomorphism, so `L(Exp ξ) = Exp(E ξ)` with `E [v_x, v_y, ω] = [0, 0, ω; v_x, v_y, 0]`),
/// `C` a fixed offset (`planar_frame_from_body`, for example the lifted `sensor_from_base` when
/// `X` is a sensor pose and the state the base's) and `P = (R, p)` the state's pose. `r` is in
/// SE(3)'s tangent order `[rotation; translation]`: its roll, pitch and `z` components say how
/// far the state leaves the plane, its yaw and `x, y` how far it is from the planar pose, and
/// the noise model weighs each (a planar robot: tight on all six).
///
/// Jacobians with right perturbations (the state's component-wise chart agrees with SE(3)'s
/// to first order on the pose, and its velocity does not enter): `∂r/∂δ_state = [J_r⁻¹(r), 0]`,
/// `∂r/∂ξ_X = −J_l⁻¹(r) · Ad(C⁻¹) · E`.
#[derive(Clone, Debug)]
pub struct PlanarTieFactor {
    keys: [KeyId; 2],
    offset: slam_core::Se3,
    offset_inverse_adjoint_e: SMatrix<f64, 6, 3>,
    noise: NoiseModel,
    kernel: RobustKernel,
}

impl PlanarTieFactor {
    /// Ties `state` to `planar` through `planar_frame_from_body` (`C`); the noise model must
    /// be 6-dimensional (`[roll, pitch, yaw, x, y, z]`).
    pub fn new(
        planar: Key<Se2>,
        state: Key<slam_core::NavState>,
        planar_frame_from_body: slam_core::Se3,
        noise: NoiseModel,
    ) -> Result<Self, FactorError> {
        check_dim(&noise, 6)?;
        let mut e = SMatrix::<f64, 6, 3>::zeros();
        e[(2, 2)] = 1.0;
        e[(3, 0)] = 1.0;
        e[(4, 1)] = 1.0;
        let offset_inverse_adjoint_e = planar_frame_from_body.inverse().adjoint() * e;
        Ok(Self {
            keys: [planar.id(), state.id()],
            offset: planar_frame_from_body,
            offset_inverse_adjoint_e,
            noise,
            kernel: RobustKernel::none(),
        })
    }
    /// The same factor with a robust kernel.
    pub fn with_kernel(mut self, kernel: RobustKernel) -> Self {
        self.kernel = kernel;
        self
    }
}

/// `L(X)`: a planar pose as a 3-D one.
fn lift(x: &Se2) -> slam_core::Se3 {
    let t = x.translation();
    slam_core::Se3::new(
        slam_core::So3::exp(&Vector3::new(0.0, 0.0, x.angle_rad())),
        Vector3::new(t.x, t.y, 0.0),
    )
}

impl Factor for PlanarTieFactor {
    fn keys(&self) -> &[KeyId] {
        &self.keys
    }
    fn residual_dim(&self) -> usize {
        6
    }
    fn evaluate(
        &self,
        values: &Values,
        mut residual: DVectorViewMut<'_, f64>,
        jacobians: Option<&mut [DMatrixViewMut<'_, f64>]>,
    ) -> Result<(), FactorError> {
        use slam_core::Se3;
        let x = values.get(Key::<Se2>::from_id(self.keys[0]))?;
        let state = values.get(Key::<slam_core::NavState>::from_id(self.keys[1]))?;
        let frame = lift(x).compose(&self.offset);
        let r = frame.between(&state.pose()).log();
        residual.copy_from(&r);
        if let Some(j) = jacobians {
            j[0].copy_from(
                &(-<Se3 as LieGroup<6>>::left_jacobian_inverse(&r) * self.offset_inverse_adjoint_e),
            );
            j[1].fill(0.0);
            j[1].fixed_view_mut::<6, 6>(0, 0)
                .copy_from(&<Se3 as LieGroup<6>>::right_jacobian_inverse(&r));
        }
        Ok(())
    }
    fn noise_model(&self) -> &NoiseModel {
        &self.noise
    }
    fn robust_kernel(&self) -> RobustKernel {
        self.kernel
    }
}

/// The velocity of a navigation state in its own body frame measured: `r = Rᵀ v − z` (3-D,
/// body axes). For a wheeled ground robot, `z = (v_wheel, 0, 0)`: the wheels' forward speed
/// and the non-holonomic constraint (no sideways or vertical motion of the base), weighed per
/// axis by the noise model.
///
/// Jacobian in the state's chart `(R Exp δθ, p + R δp, v + R δv)`:
/// `∂r/∂[δθ, δp, δv] = [(Rᵀv)^, 0, I]`.
#[derive(Clone, Debug)]
pub struct BodyVelocityFactor {
    keys: [KeyId; 1],
    measured: Vector3<f64>,
    noise: NoiseModel,
    kernel: RobustKernel,
}

impl BodyVelocityFactor {
    /// The body-frame velocity of `state` measured as `measured` (m/s); a 3-D noise model.
    pub fn new(
        state: Key<slam_core::NavState>,
        measured: Vector3<f64>,
        noise: NoiseModel,
    ) -> Result<Self, FactorError> {
        check_dim(&noise, 3)?;
        Ok(Self { keys: [state.id()], measured, noise, kernel: RobustKernel::none() })
    }
    /// The same factor with a robust kernel.
    pub fn with_kernel(mut self, kernel: RobustKernel) -> Self {
        self.kernel = kernel;
        self
    }
}

impl Factor for BodyVelocityFactor {
    fn keys(&self) -> &[KeyId] {
        &self.keys
    }
    fn residual_dim(&self) -> usize {
        3
    }
    fn evaluate(
        &self,
        values: &Values,
        mut residual: DVectorViewMut<'_, f64>,
        jacobians: Option<&mut [DMatrixViewMut<'_, f64>]>,
    ) -> Result<(), FactorError> {
        let state = values.get(Key::<slam_core::NavState>::from_id(self.keys[0]))?;
        let body = state.body_velocity();
        residual.copy_from(&(body - self.measured));
        if let Some(j) = jacobians {
            j[0].fill(0.0);
            j[0].fixed_view_mut::<3, 3>(0, 0).copy_from(&slam_core::lie::hat(&body));
            j[0].fixed_view_mut::<3, 3>(0, 6).copy_from(&Matrix3::identity());
        }
        Ok(())
    }
    fn noise_model(&self) -> &NoiseModel {
        &self.noise
    }
    fn robust_kernel(&self) -> RobustKernel {
        self.kernel
    }
}

/// A landmark position observed in the frame of a pose: `r = X⁻¹ ℓ − z`, for planar poses with
/// 2-D landmarks (g2o's `EDGE_SE2_XY`) and 3-D poses with 3-D landmarks.
#[derive(Clone, Debug)]
pub struct PointObservationFactor<P, L> {
    keys: [KeyId; 2],
    measured: L,
    noise: NoiseModel,
    kernel: RobustKernel,
    _pose: PhantomData<fn() -> P>,
}

impl<P, L> PointObservationFactor<P, L>
where
    Self: Factor,
{
    /// An observation `measured` (the landmark in the pose's frame) of `landmark` from `pose`.
    pub fn new(
        pose: Key<P>,
        landmark: Key<L>,
        measured: L,
        noise: NoiseModel,
    ) -> Result<Self, FactorError> {
        let f = Self {
            keys: [pose.id(), landmark.id()],
            measured,
            noise,
            kernel: RobustKernel::none(),
            _pose: PhantomData,
        };
        check_dim(&f.noise, f.residual_dim())?;
        Ok(f)
    }
    /// The same factor with a robust kernel.
    pub fn with_kernel(mut self, kernel: RobustKernel) -> Self {
        self.kernel = kernel;
        self
    }
}

macro_rules! point_observation {
    ($pose:ty, $point:ident, $vec:ty, $n:literal) => {
        impl Factor for PointObservationFactor<$pose, $vec> {
            fn keys(&self) -> &[KeyId] {
                &self.keys
            }
            fn residual_dim(&self) -> usize {
                $n
            }
            fn evaluate(
                &self,
                values: &Values,
                mut residual: DVectorViewMut<'_, f64>,
                jacobians: Option<&mut [DMatrixViewMut<'_, f64>]>,
            ) -> Result<(), FactorError> {
                let x = values.get(Key::<$pose>::from_id(self.keys[0]))?;
                let l = values.get(Key::<$vec>::from_id(self.keys[1]))?;
                match jacobians {
                    None => residual.copy_from(
                        &(x.inverse_transform_point(&$point::from(*l)).coords - self.measured),
                    ),
                    Some(j) => {
                        let (q, j_x, j_l) =
                            x.inverse_transform_point_with_jacobians(&$point::from(*l));
                        residual.copy_from(&(q.coords - self.measured));
                        j[0].copy_from(&j_x);
                        j[1].copy_from(&j_l);
                    }
                }
                Ok(())
            }
            fn noise_model(&self) -> &NoiseModel {
                &self.noise
            }
            fn robust_kernel(&self) -> RobustKernel {
                self.kernel
            }
        }
    };
}
point_observation!(Se2, Point2, Vector2<f64>, 2);
point_observation!(slam_core::Se3, Point3, Vector3<f64>, 3);

/// Range and bearing of a planar landmark from a planar pose: with `q = X⁻¹ ℓ`,
/// `r = [‖q‖ − z_range; wrap(atan2(q_y, q_x) − z_bearing)]` (bearing counter-clockwise from the
/// pose's x axis, wrapped into `(−π, π]`).
///
/// Errors (rather than returning NaN) when the landmark sits at the pose's origin, where the
/// bearing is undefined.
#[derive(Clone, Debug)]
pub struct RangeBearingFactor {
    keys: [KeyId; 2],
    range_m: f64,
    bearing_rad: f64,
    noise: NoiseModel,
    kernel: RobustKernel,
}

impl RangeBearingFactor {
    /// An observation of `landmark` from `pose` at `range_m`, `bearing_rad`; the noise model is
    /// 2-D in the order (range, bearing).
    pub fn new(
        pose: Key<Se2>,
        landmark: Key<Vector2<f64>>,
        range_m: f64,
        bearing_rad: f64,
        noise: NoiseModel,
    ) -> Result<Self, FactorError> {
        check_dim(&noise, 2)?;
        Ok(Self {
            keys: [pose.id(), landmark.id()],
            range_m,
            bearing_rad,
            noise,
            kernel: RobustKernel::none(),
        })
    }
    /// The same factor with a robust kernel.
    pub fn with_kernel(mut self, kernel: RobustKernel) -> Self {
        self.kernel = kernel;
        self
    }
}

/// `a` wrapped into `(−π, π]`.
fn wrap_angle(a: f64) -> f64 {
    let w = a.sin().atan2(a.cos());
    if w == -core::f64::consts::PI { core::f64::consts::PI } else { w }
}

impl Factor for RangeBearingFactor {
    fn keys(&self) -> &[KeyId] {
        &self.keys
    }
    fn residual_dim(&self) -> usize {
        2
    }
    fn evaluate(
        &self,
        values: &Values,
        mut residual: DVectorViewMut<'_, f64>,
        jacobians: Option<&mut [DMatrixViewMut<'_, f64>]>,
    ) -> Result<(), FactorError> {
        let x = values.get(Key::<Se2>::from_id(self.keys[0]))?;
        let l = values.get(Key::<Vector2<f64>>::from_id(self.keys[1]))?;
        let (q, j_qx, j_ql) = x.inverse_transform_point_with_jacobians(&Point2::from(*l));
        let q = q.coords;
        let range = q.norm();
        if range == 0.0 || !range.is_finite() {
            return Err(FactorError::NonFinite { keys: self.keys.to_vec() });
        }
        residual[0] = range - self.range_m;
        residual[1] = wrap_angle(q.y.atan2(q.x) - self.bearing_rad);
        if let Some(j) = jacobians {
            // ∂range/∂q = qᵀ/‖q‖, ∂bearing/∂q = [−q_y, q_x]/‖q‖².
            let r2 = range * range;
            let dq = Matrix2::new(q.x / range, q.y / range, -q.y / r2, q.x / r2);
            let jx: Matrix2x3<f64> = dq * j_qx;
            let jl: Matrix2<f64> = dq * j_ql;
            j[0].copy_from(&jx);
            j[1].copy_from(&jl);
        }
        Ok(())
    }
    fn noise_model(&self) -> &NoiseModel {
        &self.noise
    }
    fn robust_kernel(&self) -> RobustKernel {
        self.kernel
    }
}
