//! One sample: bias and sensor-pose correction, the mean update of each scheme, and the
//! structured Jacobians `A` (9×9), `B`, `C` (9×3) with which the covariance and the bias
//! Jacobians are propagated.
//!
//! Both schemes share one block structure (order θ, p, v), which the propagation exploits
//! instead of forming 9×9 products:
//!
//! ```text
//! A = [ Aθθ      0   0   ]     B = [ 0       ]     C = [ Cθ      ]
//!     [ ½dt·V    I   dt·I]         [ ½dt²·U  ]         [ ½dt²·L  ]
//!     [ V        0   I   ]         [ dt·U    ]         [ dt·L    ]
//! ```
//!
//! * tangent (GTSAM's `TangentPreintegration::UpdatePreintegrated`, state `ζ = [θ; p; v]`):
//!   `Aθθ = I + ∂(J_r⁻¹(θ) ω)/∂θ · dt`, `V = R (−a)^ J_r(θ) dt`, `U = R bRs`,
//!   `Cθ = J_r⁻¹(θ) bRs dt`;
//! * manifold (Forster et al. 2017), every error in the frame of the first sample, the rotation's
//!   as a left perturbation `ΔR ← Exp(φ) ΔR`: `Aθθ = I`, `V = −(ΔR_ik a dt)^`, `U = ΔR_ik bRs`,
//!   `Cθ = ΔR_ik+1 J_r(ω dt) bRs dt`. Forster's own chart (right perturbation,
//!   `Aθθ = ΔR_k,k+1ᵀ`, `V = −ΔR_ik a^ dt`, `Cθ = J_r(ω dt) bRs dt`) is the same covariance with
//!   the rotation rows multiplied by `ΔR_ikᵀ`, and GTSAM's `ManifoldPreintegration` keeps it
//!   with every error in the frame of the latest sample (all rows by `ΔR_ikᵀ`);
//!   `preintegrated.rs` converts on read. In the first frame the rotation rows need no product
//!   (`Propagated::rotate` without `Aθθ`): of the covariance step's eight 3×3 products (two of them
//!   half) four remain, and the bias Jacobians lose one of their two.
//!
//! `L = R · ∂a/∂ω̃` is the lever-arm coupling (zero without a lever arm), `bRs` the sensor's
//! rotation in the body frame (identity without a sensor pose).
//!
//! **Shifted position.** The covariance and the bias Jacobians are propagated in the
//! coordinates `(θ, y, v)` with `y = p − Δt·v` (`Δt` the time integrated so far), converted back
//! on read (`p = y + Δt v`). There the `dt·I` coupling of position to velocity disappears:
//! `y ← y + c V θ` with `c = −(Δt + dt/2)`, and `B`, `C` have `c·dt·U`, `c·dt·L` in the
//! `y` rows. The block products are the same; a fifth of the additions go.

use nalgebra::{Matrix3, Vector3};
use slam_core::ImuBias;

use crate::maths::{
    Coefficients, d_right_jacobian_inverse_times, exp_jacobian_coefficients, exp_with, hat_mul,
    identity_plus_outer, mean_coefficients, right_jacobian_inverse_with, right_jacobian_with,
    rodrigues_like, symmetrized,
};
use crate::params::PreintegrationParams;

/// The integration scheme.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Scheme {
    /// GTSAM 4.3's default (`PreintegratedImuMeasurements` = `...Tangent`): a 9-vector
    /// `ζ = [θ; p; v]` integrated in the tangent space at the first sample, `ΔR = Exp(θ)`.
    #[default]
    Tangent,
    /// Forster et al. 2017 (GTSAM's `...Manifold`): `ΔR ← ΔR Exp(ω dt)`, `Δv ← Δv + ΔR a dt`,
    /// `Δp ← Δp + Δv dt + ½ ΔR a dt²` (the paper's Eq. 1–3).
    Manifold,
}

impl Scheme {
    /// `"tangent"` or `"manifold"`.
    pub fn name(self) -> &'static str {
        match self {
            Scheme::Tangent => "tangent",
            Scheme::Manifold => "manifold",
        }
    }
}

/// A 9×3 matrix as its three 3×3 row blocks (θ, p or y, v).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Blocks3 {
    pub(crate) t: Matrix3<f64>,
    pub(crate) p: Matrix3<f64>,
    pub(crate) v: Matrix3<f64>,
}

impl Blocks3 {
    pub(crate) fn zeros() -> Self {
        Self { t: Matrix3::zeros(), p: Matrix3::zeros(), v: Matrix3::zeros() }
    }
    pub(crate) fn to_matrix(self) -> nalgebra::SMatrix<f64, 9, 3> {
        let mut m = nalgebra::SMatrix::<f64, 9, 3>::zeros();
        m.fixed_view_mut::<3, 3>(0, 0).copy_from(&self.t);
        m.fixed_view_mut::<3, 3>(3, 0).copy_from(&self.p);
        m.fixed_view_mut::<3, 3>(6, 0).copy_from(&self.v);
        m
    }
    /// From shifted-position rows `(θ, y, v)` to `(θ, p, v)`: `p = y + Δt v`.
    pub(crate) fn unshifted(&self, delta_t_s: f64) -> Self {
        Self { t: self.t, p: self.p + self.v * delta_t_s, v: self.v }
    }
}

/// A symmetric 9×9 matrix as its six upper 3×3 blocks; the diagonal blocks are symmetric.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct SymBlocks9 {
    pub(crate) tt: Matrix3<f64>,
    pub(crate) tp: Matrix3<f64>,
    pub(crate) tv: Matrix3<f64>,
    pub(crate) pp: Matrix3<f64>,
    pub(crate) pv: Matrix3<f64>,
    pub(crate) vv: Matrix3<f64>,
}

impl SymBlocks9 {
    pub(crate) fn zeros() -> Self {
        let z = Matrix3::zeros();
        Self { tt: z, tp: z, tv: z, pp: z, pv: z, vv: z }
    }
    pub(crate) fn to_matrix(self) -> nalgebra::SMatrix<f64, 9, 9> {
        let mut m = nalgebra::SMatrix::<f64, 9, 9>::zeros();
        let blocks = [
            (0, 0, &self.tt),
            (0, 3, &self.tp),
            (0, 6, &self.tv),
            (3, 3, &self.pp),
            (3, 6, &self.pv),
            (6, 6, &self.vv),
        ];
        for (r, c, b) in blocks {
            m.fixed_view_mut::<3, 3>(r, c).copy_from(b);
            if r != c {
                m.fixed_view_mut::<3, 3>(c, r).copy_from(&b.transpose());
            }
        }
        m
    }
    pub(crate) fn from_matrix(m: &nalgebra::SMatrix<f64, 9, 9>) -> Self {
        let b = |r, c| m.fixed_view::<3, 3>(r, c).into_owned();
        Self { tt: b(0, 0), tp: b(0, 3), tv: b(0, 6), pp: b(3, 3), pv: b(3, 6), vv: b(6, 6) }
    }
    /// From shifted-position coordinates `(θ, y, v)` to `(θ, p, v)`: `K Σ Kᵀ` with
    /// `K = [[I, 0, 0], [0, I, Δt I], [0, 0, I]]`.
    pub(crate) fn unshifted(&self, t: f64) -> Self {
        let pv = self.pv + self.vv * t;
        Self {
            tt: self.tt,
            tp: self.tp + self.tv * t,
            tv: self.tv,
            pp: symmetrized(&(self.pp + (self.pv + self.pv.transpose()) * t + self.vv * (t * t))),
            pv,
            vv: self.vv,
        }
    }
}

/// What one sample's linear propagation updates besides the mean, in shifted coordinates: the
/// covariance, the bias Jacobians and any further 9×3 blocks that `A` carries (the combined
/// form's cross-covariance with the biases).
///
/// `A = P L` with `P = blkdiag(Aθθ, I, I)` and `L = I + N`, `N = [[0, 0, 0], [cV, 0, 0],
/// [V, 0, 0]]`, so `A Σ Aᵀ = P (L Σ Lᵀ) Pᵀ`: [`Propagated::shear`] applies `L`,
/// [`Propagated::rotate`] `P`.
pub(crate) struct Propagated<'a> {
    pub(crate) cov: &'a mut SymBlocks9,
    /// `∂ state/∂ b_a`: its θ rows stay zero (`B` has none), so `A` leaves it as it is.
    pub(crate) h_acc: &'a mut Blocks3,
    /// `∂ state/∂ b_g`.
    pub(crate) h_gyro: &'a mut Blocks3,
    pub(crate) cross: &'a mut [Blocks3],
}

impl Propagated<'_> {
    /// `Σ ← L Σ Lᵀ` and `X ← L X`: the y and v rows take `cV` and `V` times the θ rows.
    /// `L Σ Lᵀ = Σ + NΣ + (NΣ)ᵀ + NΣNᵀ` needs only `W = V Σ_θ•` and `G = V Σ_θθ Vᵀ`: four 3×3
    /// products, one of them filling only the upper triangle; each block is written as soon as
    /// it is known.
    #[inline(always)]
    fn shear(&mut self, v: &Matrix3<f64>, c: f64) {
        let s = &mut *self.cov;
        // W_θ = V Σ_θθ, G = W_θ Vᵀ (symmetric).
        let w_t = v * s.tt;
        let g = upper_mul_transpose_plus(&w_t, v, &Matrix3::zeros());
        let x_t = w_t.transpose();
        // y rows: W_y = V Σ_θy.
        let w_y = v * s.tp;
        let w_yt = w_y.transpose();
        s.pp = symmetric_upper_sum(&(w_y + w_yt), c, &(g * (c * c) + s.pp));
        // v rows: W_v = V Σ_θv.
        let w_v = v * s.tv;
        s.pv += w_v * c + w_yt + g * c;
        s.vv = symmetric_upper_sum(&(w_v + w_v.transpose()), 1.0, &(g + s.vv));
        // θ rows (P is applied by `rotate`).
        s.tp += x_t * c;
        s.tv += x_t;
        let shear_rows = |x: &mut Blocks3| {
            let w = v * x.t;
            x.p += w * c;
            x.v += w;
        };
        shear_rows(self.h_gyro);
        self.cross.iter_mut().for_each(shear_rows);
    }

    /// `Σ ← P Σ Pᵀ + blkdiag(Qθθ, 0, 0)` and `X ← P X` (`att`: `Aθθ`, `None` for the identity
    /// of the manifold scheme): three 3×3 products, one of them half. `q_tt` (the gyroscope
    /// noise of the θ block) is folded into the last.
    #[inline(always)]
    fn rotate(&mut self, att: Option<&Matrix3<f64>>, q_tt: &Matrix3<f64>) {
        let s = &mut *self.cov;
        let Some(att) = att else {
            s.tt += q_tt;
            return;
        };
        s.tp = att * s.tp;
        s.tv = att * s.tv;
        s.tt = upper_mul_transpose_plus(&(att * s.tt), att, q_tt);
        self.h_gyro.t = att * self.h_gyro.t;
        for x in self.cross.iter_mut() {
            x.t = att * x.t;
        }
    }

    /// `X ← X − B` and `Y ← Y − C` for the bias Jacobians (readings are `ã − b_a`,
    /// `ω̃ − b_g`).
    #[inline(always)]
    fn subtract_inputs(&mut self, inputs: &InputJacobians) {
        let dt = inputs.dt;
        let cdt = inputs.c * dt;
        let (h_acc, h_gyro) = (&mut *self.h_acc, &mut *self.h_gyro);
        h_gyro.t -= inputs.c_theta;
        if let Some(l) = &inputs.lever {
            h_gyro.p -= l * cdt;
            h_gyro.v -= l * dt;
        }
        h_acc.p -= inputs.u * cdt;
        h_acc.v -= inputs.u * dt;
    }

    /// `Σ += B (Σ_a/dt) Bᵀ + C (Σ_g/dt) Cᵀ + Σ_int dt` (position block), except the θ block of
    /// the gyroscope term (which `rotate` adds). `integration` is the integration noise of the
    /// position block when it is not isotropic and not simply `Σ_int dt` (manifold:
    /// `R Σ_int Rᵀ dt` in the first sample's frame).
    #[inline(always)]
    fn add_noise(
        &mut self,
        params: &PreintegrationParams,
        inputs: &InputJacobians,
        integration: Option<Matrix3<f64>>,
    ) {
        let s = &mut *self.cov;
        let (dt, c) = (inputs.dt, inputs.c);
        // B Σa Bᵀ / dt with Q = U Σa Uᵀ: yy += c² dt Q, yv += c dt Q, vv += dt Q.
        match params.accel_isotropic {
            // U is a rotation, so U (σ² I) Uᵀ = σ² I.
            Some(s2) => {
                let (a, b, d) = (s2 * c * c * dt, s2 * c * dt, s2 * dt);
                for k in 0..3 {
                    s.pp[(k, k)] += a;
                    s.pv[(k, k)] += b;
                    s.vv[(k, k)] += d;
                }
            }
            None => {
                let u = &inputs.u;
                let qa = symmetrized(&(u * params.accel_covariance() * u.transpose()));
                s.pp += qa * (c * c * dt);
                s.pv += qa * (c * dt);
                s.vv += qa * dt;
            }
        }
        match (params.integration_isotropic, integration) {
            (Some(s2), _) => {
                let q = s2 * dt;
                for k in 0..3 {
                    s.pp[(k, k)] += q;
                }
            }
            (None, Some(m)) => s.pp += m,
            (None, None) => s.pp += params.integration_covariance() * dt,
        }
        if let Some(l) = &inputs.lever {
            let lt = l.transpose();
            let qkl = inputs.c_theta * params.gyro_covariance() * lt;
            let ql = symmetrized(&(l * params.gyro_covariance() * lt));
            s.tp += qkl * c;
            s.tv += qkl;
            s.pp += ql * (c * c * dt);
            s.pv += ql * (c * dt);
            s.vv += ql * dt;
        }
    }
}

/// The symmetric matrix with the upper triangle of `c·x + m`.
#[inline(always)]
fn symmetric_upper_sum(x: &Matrix3<f64>, c: f64, m: &Matrix3<f64>) -> Matrix3<f64> {
    let e = |r: usize, k: usize| x[(r, k)] * c + m[(r, k)];
    let (m00, m01, m02, m11, m12, m22) = (e(0, 0), e(0, 1), e(0, 2), e(1, 1), e(1, 2), e(2, 2));
    Matrix3::new(m00, m01, m02, m01, m11, m12, m02, m12, m22)
}

/// `a bᵀ + c` for a sum known to be symmetric: the upper triangle is computed and mirrored.
#[inline(always)]
fn upper_mul_transpose_plus(a: &Matrix3<f64>, b: &Matrix3<f64>, c: &Matrix3<f64>) -> Matrix3<f64> {
    let e = |r: usize, k: usize| {
        a[(r, 0)] * b[(k, 0)] + a[(r, 1)] * b[(k, 1)] + a[(r, 2)] * b[(k, 2)] + c[(r, k)]
    };
    let (m00, m01, m02, m11, m12, m22) = (e(0, 0), e(0, 1), e(0, 2), e(1, 1), e(1, 2), e(2, 2));
    Matrix3::new(m00, m01, m02, m01, m11, m12, m02, m12, m22)
}

/// `B` and `C` of the module doc in shifted coordinates: `U`, `Cθ` and `L` (the lever-arm
/// block, if any).
#[derive(Clone, Copy, Debug)]
pub(crate) struct InputJacobians {
    pub(crate) u: Matrix3<f64>,
    pub(crate) c_theta: Matrix3<f64>,
    pub(crate) lever: Option<Matrix3<f64>>,
    pub(crate) dt: f64,
    /// `−(Δt + dt/2)`, `Δt` the time integrated before this sample.
    pub(crate) c: f64,
}

impl InputJacobians {
    /// `B` (∂ state / ∂ accelerometer reading), rows θ, y, v.
    pub(crate) fn b(&self) -> Blocks3 {
        let dt = self.dt;
        Blocks3 { t: Matrix3::zeros(), p: self.u * (self.c * dt), v: self.u * dt }
    }
    /// `C` (∂ state / ∂ gyroscope reading), rows θ, y, v.
    pub(crate) fn c(&self) -> Blocks3 {
        let dt = self.dt;
        match &self.lever {
            None => Blocks3 { t: self.c_theta, p: Matrix3::zeros(), v: Matrix3::zeros() },
            Some(l) => Blocks3 { t: self.c_theta, p: l * (self.c * dt), v: l * dt },
        }
    }
}

/// The pre-integrated mean of either scheme.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum Mean {
    /// `ζ = [θ; p; v]`.
    Tangent { theta: Vector3<f64>, p: Vector3<f64>, v: Vector3<f64> },
    /// `(ΔR, Δp, Δv)`.
    Manifold { r: Matrix3<f64>, p: Vector3<f64>, v: Vector3<f64> },
}

impl Mean {
    pub(crate) fn zero(scheme: Scheme) -> Self {
        let z = Vector3::zeros();
        match scheme {
            Scheme::Tangent => Mean::Tangent { theta: z, p: z, v: z },
            Scheme::Manifold => Mean::Manifold { r: Matrix3::identity(), p: z, v: z },
        }
    }
}

/// Bias-corrected readings expressed in the body frame, with the lever-arm Jacobian.
#[derive(Clone, Copy, Debug)]
pub(crate) struct BodyReadings {
    pub(crate) acc: Vector3<f64>,
    pub(crate) omega: Vector3<f64>,
    /// `∂a_body/∂ω̃` (the centripetal term's Jacobian), when there is a lever arm.
    pub(crate) d_acc_d_omega: Option<Matrix3<f64>>,
}

/// Corrects raw readings by the bias estimate, then by the sensor pose (GTSAM's
/// `correctMeasurementsBySensorPose`).
#[inline(always)]
pub(crate) fn body_readings(
    params: &PreintegrationParams,
    bias: &ImuBias,
    acc: &Vector3<f64>,
    gyro: &Vector3<f64>,
) -> BodyReadings {
    let acc = acc - bias.accel_m_s2;
    let omega = gyro - bias.gyro_rad_s;
    match params.body_from_sensor() {
        None => BodyReadings { acc, omega, d_acc_d_omega: None },
        Some(pose) => {
            let b_r_s = pose.rotation().matrix();
            let w = b_r_s * omega;
            let mut a = b_r_s * acc;
            let arm = pose.translation();
            if arm.iter().all(|x| *x == 0.0) {
                return BodyReadings { acc: a, omega: w, d_acc_d_omega: None };
            }
            a -= w.cross(&w.cross(arm));
            // ∂(ω × (ω × r))/∂ω = (ω·r) I + ω rᵀ − 2 r ωᵀ, chained with ∂ω/∂ω̃ = bRs.
            let mut d = -(w * arm.transpose()) * b_r_s + arm * (omega.transpose() * 2.0);
            let wr = w.dot(arm);
            d -= b_r_s * wr;
            BodyReadings { acc: a, omega: w, d_acc_d_omega: Some(d) }
        }
    }
}

/// `R bRs`, or `R` without a sensor pose.
#[inline(always)]
fn times_sensor_rotation(params: &PreintegrationParams, r: &Matrix3<f64>) -> Matrix3<f64> {
    match params.body_from_sensor() {
        None => *r,
        Some(pose) => r * pose.rotation().matrix(),
    }
}

/// The mean update of one sample held over `dt` (no Jacobians).
#[inline(always)]
pub(crate) fn step_mean(mean: &mut Mean, body: &BodyReadings, dt: f64) {
    let dt22 = 0.5 * dt * dt;
    match mean {
        Mean::Tangent { theta, p, v } => {
            let (a, b, d) = mean_coefficients(theta.norm_squared());
            // J_r⁻¹(θ) ω = ω + ½ θ×ω + D θ×(θ×ω)
            let tw = theta.cross(&body.omega);
            let w_tangent = body.omega + tw * 0.5 + theta.cross(&tw) * d;
            let a_nav = rotate(theta, a, b, &body.acc);
            *p += *v * dt + a_nav * dt22;
            *v += a_nav * dt;
            *theta += w_tangent * dt;
        }
        Mean::Manifold { r, p, v } => {
            let phi = body.omega * dt;
            let t2 = phi.norm_squared();
            let (a, b) = crate::maths::exp_coefficients(t2);
            let a_nav = *r * body.acc;
            *p += *v * dt + a_nav * dt22;
            *v += a_nav * dt;
            *r *= exp_with(&phi, t2, a, b);
        }
    }
}

/// `Cθ (Σ_g/dt) Cθᵀ` for a general gyroscope covariance.
fn gyro_noise(params: &PreintegrationParams, c_theta: &Matrix3<f64>, dt: f64) -> Matrix3<f64> {
    let k = c_theta * params.gyro_covariance();
    symmetrized(&(k * c_theta.transpose())) * (1.0 / dt)
}

/// `R x` for `R = I + A φ^ + B (φ^)²` without forming `R`.
#[inline(always)]
fn rotate(phi: &Vector3<f64>, a: f64, b: f64, x: &Vector3<f64>) -> Vector3<f64> {
    let px = phi.cross(x);
    x + px * a + phi.cross(&px) * b
}

/// One sample held over `dt` (`delta_t_s` integrated before it): the mean updated, and `A`,
/// `B`, `C` of the module doc applied to `out` (`Σ ← A Σ Aᵀ + noise`, `H ← A H − [B C]`,
/// `X ← A X`). Returns `B` and `C` (the combined form's coupling needs them).
///
/// Each Jacobian block is computed just before its products and is dead after them, in the
/// order `V`, `Aθθ`, `B` and `C`: the whole update is one straight-line block, and computing
/// every block first (36 values live at once, with SSE2's sixteen registers) spilled a tenth
/// more instructions (measured with callgrind and the imu bench).
#[inline(always)]
pub(crate) fn step_full(
    params: &PreintegrationParams,
    mean: &mut Mean,
    body: &BodyReadings,
    dt: f64,
    delta_t_s: f64,
    out: &mut Propagated<'_>,
) -> InputJacobians {
    let dt22 = 0.5 * dt * dt;
    let c = -(delta_t_s + 0.5 * dt);
    match mean {
        Mean::Tangent { theta, p, v } => {
            let t2 = theta.norm_squared();
            let k = Coefficients::new(t2);
            let a_nav = rotate(theta, k.a, k.b, &body.acc);
            // ∂(R a)/∂θ dt = R (−a)^ J_r(θ) dt = −(R a dt)^ J_l(θ), as R J_r(θ) = J_l(θ).
            out.shear(
                &hat_mul(&(a_nav * -dt), &rodrigues_like(theta, 1.0 - k.c * t2, k.b, k.c)),
                c,
            );
            let jr_inv = right_jacobian_inverse_with(theta, t2, k.d);
            let c_theta = times_sensor_rotation(params, &jr_inv) * dt;
            let q_tt = match params.gyro_isotropic {
                // J_r⁻¹ J_r⁻ᵀ = I + (2D − ¼ − D²θ²)(θ^)², (θ^)² = θθᵀ − θ² I.
                Some(s2) => {
                    let g = 2.0 * k.d - 0.25 - k.d * k.d * t2;
                    let s = s2 * dt;
                    identity_plus_outer(theta, (1.0 - g * t2) * s, g * s)
                }
                None => gyro_noise(params, &c_theta, dt),
            };
            // ∂(J_r⁻¹(θ) ω)/∂θ is linear in ω: times dt it is the derivative for ω dt.
            let mut att = d_right_jacobian_inverse_times(theta, &(body.omega * dt), k.d, k.dd);
            att[(0, 0)] += 1.0;
            att[(1, 1)] += 1.0;
            att[(2, 2)] += 1.0;
            out.rotate(Some(&att), &q_tt);
            let r = exp_with(theta, t2, k.a, k.b);
            let inputs = InputJacobians {
                u: times_sensor_rotation(params, &r),
                c_theta,
                lever: body.d_acc_d_omega.map(|d| r * d),
                dt,
                c,
            };
            out.subtract_inputs(&inputs);
            out.add_noise(params, &inputs, None);
            let w_tangent = jr_inv * body.omega;
            *p += *v * dt + a_nav * dt22;
            *v += a_nav * dt;
            *theta += w_tangent * dt;
            inputs
        }
        Mean::Manifold { r, p, v } => {
            let phi = body.omega * dt;
            let t2 = phi.norm_squared();
            let (a, b, cc) = exp_jacobian_coefficients(t2);
            let r_old = *r;
            let a_nav = r_old * body.acc;
            // Rotation errors in the first sample's frame (left perturbation): Aθθ = I and
            // ∂(ΔR a)/∂φ dt = −(ΔR a dt)^.
            out.shear(&skew(&(a_nav * -dt)), c);
            let r_new = r_old * exp_with(&phi, t2, a, b);
            // Cθ = ΔR_ik+1 J_r(ω dt) bRs dt.
            let jr = right_jacobian_with(&phi, t2, b, cc);
            let c_theta = times_sensor_rotation(params, &(r_new * jr)) * dt;
            let q_tt = match params.gyro_isotropic {
                // J_r J_rᵀ = I + (2C − B² − C²θ²)(φ^)², rotated by ΔR_ik+1 (which maps φ as
                // ΔR_ik does, Exp(φ) φ = φ).
                Some(s2) => {
                    let g = 2.0 * cc - b * b - cc * cc * t2;
                    let s = s2 * dt;
                    identity_plus_outer(&(r_old * phi), (1.0 - g * t2) * s, g * s)
                }
                None => gyro_noise(params, &c_theta, dt),
            };
            out.rotate(None, &q_tt);
            let inputs = InputJacobians {
                u: times_sensor_rotation(params, &r_old),
                c_theta,
                lever: body.d_acc_d_omega.map(|d| r_old * d),
                dt,
                c,
            };
            out.subtract_inputs(&inputs);
            // GTSAM adds Σ_int dt to the position block in the frame of the latest sample; in
            // the first sample's frame that is R Σ_int Rᵀ dt (σ² I dt when isotropic).
            let integration = match params.integration_isotropic {
                Some(_) => None,
                None => Some(
                    symmetrized(&(r_new * params.integration_covariance() * r_new.transpose()))
                        * dt,
                ),
            };
            out.add_noise(params, &inputs, integration);
            *p += *v * dt + a_nav * dt22;
            *v += a_nav * dt;
            *r = r_new;
            inputs
        }
    }
}

/// `x^`, the cross-product matrix.
#[inline(always)]
fn skew(x: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -x.z, x.y, x.z, 0.0, -x.x, -x.y, x.x, 0.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::SMatrix;

    type M9 = SMatrix<f64, 9, 9>;

    const DT: f64 = 0.013;

    /// `A` of the module doc: `Aθθ` (`None`: identity), `V`, `c`.
    struct Transition {
        att: Option<Matrix3<f64>>,
        v: Matrix3<f64>,
        c: f64,
    }

    /// `A` in (θ, p, v) as GTSAM writes it.
    fn dense_a_position(a: &Transition) -> M9 {
        let mut m = M9::identity();
        m.fixed_view_mut::<3, 3>(0, 0).copy_from(&a.att.unwrap_or_else(Matrix3::identity));
        m.fixed_view_mut::<3, 3>(3, 0).copy_from(&(a.v * (0.5 * DT)));
        m.fixed_view_mut::<3, 3>(3, 6).copy_from(&(Matrix3::identity() * DT));
        m.fixed_view_mut::<3, 3>(6, 0).copy_from(&a.v);
        m
    }

    /// `A` in shifted coordinates (θ, y, v).
    fn dense_a_shifted(a: &Transition) -> M9 {
        let mut m = M9::identity();
        m.fixed_view_mut::<3, 3>(0, 0).copy_from(&a.att.unwrap_or_else(Matrix3::identity));
        m.fixed_view_mut::<3, 3>(3, 0).copy_from(&(a.v * a.c));
        m.fixed_view_mut::<3, 3>(6, 0).copy_from(&a.v);
        m
    }

    /// `y = p − Δt v`: `(θ, y, v) = K (θ, p, v)`.
    fn shift(delta_t_s: f64) -> M9 {
        let mut m = M9::identity();
        m.fixed_view_mut::<3, 3>(3, 6).copy_from(&(Matrix3::identity() * -delta_t_s));
        m
    }

    fn some_matrix(seed: f64) -> Matrix3<f64> {
        Matrix3::from_fn(|r, c| ((r * 3 + c) as f64 * 0.37 + seed).sin())
    }

    fn some_blocks(seed: f64) -> Blocks3 {
        Blocks3 { t: some_matrix(seed), p: some_matrix(seed + 1.0), v: some_matrix(seed + 2.0) }
    }

    fn transition(before: f64, att: Option<Matrix3<f64>>) -> Transition {
        Transition { att, v: some_matrix(0.7), c: -(before + 0.5 * DT) }
    }

    #[test]
    fn shifted_coordinates_are_a_change_of_variables() {
        let before = 0.37;
        let a = transition(before, Some(some_matrix(0.1)));
        let expected = shift(before + DT) * dense_a_position(&a) * shift(-before);
        assert!((dense_a_shifted(&a) - expected).amax() < 1e-15);
        let s = SymBlocks9::from_matrix(&{
            let g = M9::from_fn(|r, c| ((r * 9 + c) as f64 * 0.11).cos());
            g * g.transpose()
        });
        let k = shift(-before);
        let unshifted = k * s.to_matrix() * k.transpose();
        assert!((s.unshifted(before).to_matrix() - unshifted).amax() < 1e-14);
        let x = some_blocks(1.0);
        assert!((x.unshifted(before).to_matrix() - (k * x.to_matrix())).amax() < 1e-15);
    }

    #[test]
    fn structured_products_equal_dense_ones() {
        for att in [Some(some_matrix(0.1)), None] {
            let a = transition(0.37, att);
            let g = M9::from_fn(|r, c| ((r * 9 + c) as f64 * 0.11).cos());
            let sigma = g * g.transpose();
            let q = some_matrix(9.0) * some_matrix(9.0).transpose();
            let (h_acc_0, h_gyro_0, x_0) = (
                Blocks3 { t: Matrix3::zeros(), ..some_blocks(1.0) },
                some_blocks(4.0),
                some_blocks(7.0),
            );
            let (mut cov, mut h_acc, mut h_gyro, mut cross) =
                (SymBlocks9::from_matrix(&sigma), h_acc_0, h_gyro_0, [x_0]);
            let mut out = Propagated {
                cov: &mut cov,
                h_acc: &mut h_acc,
                h_gyro: &mut h_gyro,
                cross: &mut cross,
            };
            out.shear(&a.v, a.c);
            out.rotate(a.att.as_ref(), &q);

            let dense_a = dense_a_shifted(&a);
            let mut dense = dense_a * sigma * dense_a.transpose();
            let block = dense.fixed_view::<3, 3>(0, 0) + q;
            dense.fixed_view_mut::<3, 3>(0, 0).copy_from(&block);
            assert!((dense - cov.to_matrix()).amax() < 1e-13 * dense.amax());
            // A leaves X with zero θ rows as it is.
            assert!((dense_a * h_acc_0.to_matrix() - h_acc.to_matrix()).amax() < 1e-15);
            assert!((dense_a * h_gyro_0.to_matrix() - h_gyro.to_matrix()).amax() < 1e-14);
            assert!((dense_a * x_0.to_matrix() - cross[0].to_matrix()).amax() < 1e-14);
        }
    }

    #[test]
    fn noise_and_input_terms_equal_dense_ones() {
        let params = PreintegrationParams::new(
            Vector3::new(0.0, 0.0, -9.81),
            Matrix3::from_diagonal(&Vector3::new(1e-4, 2e-4, 3e-4)),
            Matrix3::from_diagonal(&Vector3::new(1e-6, 3e-6, 2e-6)),
            Matrix3::identity() * 1e-8,
        )
        .expect("valid");
        let (dt, before) = (0.01, 0.2);
        for lever in [None, Some(some_matrix(4.0))] {
            let c_theta = some_matrix(6.0);
            let inputs =
                InputJacobians { u: some_matrix(5.0), c_theta, lever, dt, c: -(before + 0.5 * dt) };
            let (b, c) = (inputs.b().to_matrix(), inputs.c().to_matrix());
            // B, C in position coordinates, shifted.
            let b_position = SMatrix::<f64, 9, 3>::from_fn(|r, k| match r / 3 {
                0 => 0.0,
                1 => inputs.u[(r - 3, k)] * 0.5 * dt * dt,
                _ => inputs.u[(r - 6, k)] * dt,
            });
            assert!((shift(before + dt) * b_position - b).amax() < 1e-17);
            let mut dense = b * (params.accel_covariance() / dt) * b.transpose()
                + c * (params.gyro_covariance() / dt) * c.transpose();
            let pp = dense.fixed_view::<3, 3>(3, 3) + params.integration_covariance() * dt;
            dense.fixed_view_mut::<3, 3>(3, 3).copy_from(&pp);
            let (mut s, mut h_acc, mut h_gyro) =
                (SymBlocks9::zeros(), Blocks3::zeros(), Blocks3::zeros());
            let mut out =
                Propagated { cov: &mut s, h_acc: &mut h_acc, h_gyro: &mut h_gyro, cross: &mut [] };
            out.add_noise(&params, &inputs, None);
            out.subtract_inputs(&inputs);
            s.tt += gyro_noise(&params, &c_theta, dt);
            assert!((dense - s.to_matrix()).amax() < 1e-14 * dense.amax());
            assert!((h_acc.to_matrix() + b).amax() < 1e-17);
            assert!((h_gyro.to_matrix() + c).amax() < 1e-17);
        }
    }
}
