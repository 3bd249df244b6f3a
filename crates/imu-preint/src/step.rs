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
//!   `preintegrated.rs` converts on read. In the first frame `Aθθ` is the identity and `V` a
//!   cross product ([`Propagation::skew_transition`]): the rotation rows need no product.
//!
//! `L = R · ∂a/∂ω̃` is the lever-arm coupling (zero without a lever arm), `bRs` the sensor's
//! rotation in the body frame (identity without a sensor pose).
//!
//! **Shifted position.** The covariance and the bias Jacobians are propagated in the
//! coordinates `(θ, y, v)` with `y = p − Δt·v` (`Δt` the time integrated so far), converted back
//! on read (`p = y + Δt v`). There the `dt·I` coupling of position to velocity disappears:
//! `y ← y + c V θ` with `c = −(Δt + dt/2)`, and `B`, `C` have `c·dt·U`, `c·dt·L` in the
//! `y` rows. The block products are the same; a fifth of the additions go.
//!
//! **The θ rows.** `A = P L`, `P = blkdiag(Aθθ, I, I)`, `L = I + N` with `N` the `cV`, `V` blocks,
//! reaches the θ rows of the covariance and of `∂/∂b_g` only through `V` and `Aθθ`; those rows
//! are kept as one row-major panel and multiplied by the kernels of module `panel`
//! ([`Propagation`]).

use nalgebra::{Matrix3, Vector3};
use slam_core::ImuBias;

use crate::maths::{
    Coefficients, d_right_jacobian_inverse_times, exp_jacobian_coefficients, exp_with, hat_mul,
    identity_plus_outer, mean_coefficients, right_jacobian_inverse_with, right_jacobian_with,
    rodrigues_like, symmetrized,
};
use crate::panel::{
    Panel, Rows3, TH, TT, TV, TY, ZERO_PANEL, ZERO_ROWS3, block, cross_panel, matrix, sandwich,
    sandwiches, times_panel_twice,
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
    #[cfg(test)]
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

/// The linear part of the pre-integration in shifted coordinates: the 9×9 covariance (in the
/// scheme's chart) and the bias Jacobians, laid out for the per-sample update.
///
/// One sample applies `A = P L` with `P = blkdiag(Aθθ, I, I)` and `L = I + N`,
/// `N = [[0, 0, 0], [cV, 0, 0], [V, 0, 0]]` (`Σ ← A Σ Aᵀ`, `H ← A H`; [`Propagation::transition`]),
/// then subtracts `B` and `C` from the bias Jacobians ([`Propagation::subtract_inputs`]) and adds
/// the noise ([`Propagation::add_noise`]). `A` reaches the θ rows through `V` and `Aθθ` only,
/// which act on them as one panel (module `panel`); the y and v rows take sums of those products.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Propagation {
    /// The θ rows `[Σθθ | Σθy | Σθv | ∂θ/∂b_g]`.
    theta: Panel,
    /// `Σyy`, `Σyv`, `Σvv`.
    yy: Rows3,
    yv: Rows3,
    vv: Rows3,
    /// `∂y/∂b_a`, `∂v/∂b_a` (its θ rows are zero: `B` has none, so `A` leaves it as it is).
    acc_y: Rows3,
    acc_v: Rows3,
    /// `∂y/∂b_g`, `∂v/∂b_g`.
    gyro_y: Rows3,
    gyro_v: Rows3,
}

impl Propagation {
    pub(crate) fn zeros() -> Self {
        let z = ZERO_ROWS3;
        Self { theta: ZERO_PANEL, yy: z, yv: z, vv: z, acc_y: z, acc_v: z, gyro_y: z, gyro_v: z }
    }

    /// The covariance (shifted coordinates).
    pub(crate) fn covariance(&self) -> SymBlocks9 {
        SymBlocks9 {
            tt: block(&self.theta, TT),
            tp: block(&self.theta, TY),
            tv: block(&self.theta, TV),
            pp: matrix(&self.yy),
            pv: matrix(&self.yv),
            vv: matrix(&self.vv),
        }
    }

    /// `∂ state/∂ b_a`, rows θ, y, v.
    pub(crate) fn acc(&self) -> Blocks3 {
        Blocks3 { t: Matrix3::zeros(), p: matrix(&self.acc_y), v: matrix(&self.acc_v) }
    }

    /// `∂ state/∂ b_g`, rows θ, y, v.
    pub(crate) fn gyro(&self) -> Blocks3 {
        Blocks3 { t: block(&self.theta, TH), p: matrix(&self.gyro_y), v: matrix(&self.gyro_v) }
    }

    /// `Σ += S` for a symmetric `S` (shifted coordinates).
    pub(crate) fn add_to_covariance(&mut self, s: &SymBlocks9) {
        for r in 0..3 {
            for k in 0..3 {
                self.theta[r][TT + k] += s.tt[(r, k)];
                self.theta[r][TY + k] += s.tp[(r, k)];
                self.theta[r][TV + k] += s.tv[(r, k)];
                self.yy[r][k] += s.pp[(r, k)];
                self.yv[r][k] += s.pv[(r, k)];
                self.vv[r][k] += s.vv[(r, k)];
            }
        }
    }

    /// `Σ ← A Σ Aᵀ`, `H ← A H` for the tangent scheme.
    ///
    /// With `W = V [Σθθ | Σθy | Σθv | Yθ]`, `G = Wθ Vᵀ = V Σθθ Vᵀ`,
    /// `[M | …] = Aθθ [Σθθ | Σθy | Σθv | Yθ]` and `N = M Vᵀ`:
    /// `Σyy += c (Wy + Wyᵀ) + c² G`, `Σyv += c Wv + Wyᵀ + c G`, `Σvv += Wv + Wvᵀ + G`,
    /// `Yy += c Wh`, `Yv += Wh` (that is `L`); `Σθθ ← M Aθθᵀ`, `Σθy ← Aθθ Σθy + c N`,
    /// `Σθv ← Aθθ Σθv + N`, `Yθ ← Aθθ Yθ` (that is `P` after `L`). The products are two panel
    /// kernels: `[V; Aθθ]·panel`, then `Wθ Vᵀ`, `M Vᵀ`, `M Aθθᵀ`.
    #[inline(always)]
    pub(crate) fn transition(&mut self, v: &Matrix3<f64>, att: &Matrix3<f64>, c: f64) {
        // Borrowed, not destructured: moving them out is a memcpy.
        let wp = times_panel_twice(v, att, &self.theta);
        let (w, p) = (&wp[0], &wp[1]);
        let gnt = sandwiches(w, p, v, att);
        let (g, n, t) = (&gnt[0], &gnt[1], &gnt[2]);
        self.shear_rows(w, g, c);
        for r in 0..3 {
            for k in 0..3 {
                // M Aθθᵀ is symmetric: its upper triangle, mirrored.
                self.theta[r][TT + k] = if r <= k { t[r][k] } else { t[k][r] };
                self.theta[r][TY + k] = p[r][TY + k] + n[r][k] * c;
                self.theta[r][TV + k] = p[r][TV + k] + n[r][k];
                self.theta[r][TH + k] = p[r][TH + k];
            }
        }
    }

    /// `Σ ← A Σ Aᵀ`, `H ← A H` for the manifold scheme: `Aθθ = I` and `V = u^`, so only `L`,
    /// with `W = u × [Σθθ | Σθy | Σθv | Yθ]` column by column, and `Σθy += c Wθᵀ`,
    /// `Σθv += Wθᵀ` (see [`Propagation::transition`]).
    #[inline(always)]
    pub(crate) fn skew_transition(&mut self, u: &Vector3<f64>, c: f64) {
        let w = cross_panel(u, &self.theta);
        self.shear_rows(&w, &sandwich(&w, &skew(u)), c);
        for r in 0..3 {
            for k in 0..3 {
                // Wθᵀ = Σθθ Vᵀ.
                let wt = w[k][r];
                self.theta[r][TY + k] += wt * c;
                self.theta[r][TV + k] += wt;
            }
        }
    }

    /// The y and v rows of `L Σ Lᵀ` and `L H` from `W` and `G` (see [`Propagation::transition`]).
    #[inline(always)]
    fn shear_rows(&mut self, w: &Panel, g: &Rows3, c: f64) {
        let cc = c * c;
        // G is symmetric: its upper triangle.
        let g = |r: usize, k: usize| if r <= k { g[r][k] } else { g[k][r] };
        for r in 0..3 {
            for k in r..3 {
                let yy = (w[r][TY + k] + w[k][TY + r]) * c + (g(r, k) * cc + self.yy[r][k]);
                let vv = (w[r][TV + k] + w[k][TV + r]) + (g(r, k) + self.vv[r][k]);
                (self.yy[r][k], self.yy[k][r]) = (yy, yy);
                (self.vv[r][k], self.vv[k][r]) = (vv, vv);
            }
        }
        for r in 0..3 {
            for k in 0..3 {
                self.yv[r][k] += (w[r][TV + k] + g(r, k)) * c + w[k][TY + r];
                self.gyro_y[r][k] += w[r][TH + k] * c;
                self.gyro_v[r][k] += w[r][TH + k];
            }
        }
    }

    /// `X ← X − B` and `Y ← Y − C` for the bias Jacobians (readings are `ã − b_a`,
    /// `ω̃ − b_g`).
    #[inline(always)]
    fn subtract_inputs(&mut self, inputs: &InputJacobians) {
        let dt = inputs.dt;
        let cdt = inputs.c * dt;
        for r in 0..3 {
            for k in 0..3 {
                self.theta[r][TH + k] -= inputs.c_theta[(r, k)];
                self.acc_y[r][k] -= inputs.u[(r, k)] * cdt;
                self.acc_v[r][k] -= inputs.u[(r, k)] * dt;
            }
        }
        if let Some(l) = &inputs.lever {
            for r in 0..3 {
                for k in 0..3 {
                    self.gyro_y[r][k] -= l[(r, k)] * cdt;
                    self.gyro_v[r][k] -= l[(r, k)] * dt;
                }
            }
        }
    }

    /// `Σ += B (Σ_a/dt) Bᵀ + C (Σ_g/dt) Cᵀ + Σ_int dt` (position block), with `q_tt` the θ block
    /// of the gyroscope term. `integration` is the integration noise of the position block when
    /// it is not isotropic and not simply `Σ_int dt` (manifold: `R Σ_int Rᵀ dt` in the first
    /// sample's frame).
    #[inline(always)]
    fn add_noise<const SIMPLE: bool>(
        &mut self,
        params: &PreintegrationParams,
        inputs: &InputJacobians,
        q_tt: &Matrix3<f64>,
        integration: Option<Matrix3<f64>>,
    ) {
        let (dt, c) = (inputs.dt, inputs.c);
        for r in 0..3 {
            for k in 0..3 {
                self.theta[r][TT + k] += q_tt[(r, k)];
            }
        }
        // B Σa Bᵀ / dt with Q = U Σa Uᵀ: yy += c² dt Q, yv += c dt Q, vv += dt Q.
        match isotropic::<SIMPLE>(params.accel_isotropic) {
            // U is a rotation, so U (σ² I) Uᵀ = σ² I.
            Some(s2) => {
                let (a, b, d) = (s2 * c * c * dt, s2 * c * dt, s2 * dt);
                for k in 0..3 {
                    self.yy[k][k] += a;
                    self.yv[k][k] += b;
                    self.vv[k][k] += d;
                }
            }
            None => {
                let u = &inputs.u;
                let qa = symmetrized(&(u * params.accel_covariance() * u.transpose()));
                self.add_position_velocity(&qa, c * c * dt, c * dt, dt);
            }
        }
        match (isotropic::<SIMPLE>(params.integration_isotropic), integration) {
            (Some(s2), _) => {
                let q = s2 * dt;
                for k in 0..3 {
                    self.yy[k][k] += q;
                }
            }
            (None, m) => {
                let m = m.unwrap_or_else(|| params.integration_covariance() * dt);
                for r in 0..3 {
                    for k in 0..3 {
                        self.yy[r][k] += m[(r, k)];
                    }
                }
            }
        }
        if let Some(l) = &inputs.lever {
            let lt = l.transpose();
            let qkl = inputs.c_theta * params.gyro_covariance() * lt;
            let ql = symmetrized(&(l * params.gyro_covariance() * lt));
            for r in 0..3 {
                for k in 0..3 {
                    self.theta[r][TY + k] += qkl[(r, k)] * c;
                    self.theta[r][TV + k] += qkl[(r, k)];
                }
            }
            self.add_position_velocity(&ql, c * c * dt, c * dt, dt);
        }
    }

    /// `Σyy += a Q`, `Σyv += b Q`, `Σvv += d Q`.
    fn add_position_velocity(&mut self, q: &Matrix3<f64>, a: f64, b: f64, d: f64) {
        for r in 0..3 {
            for k in 0..3 {
                self.yy[r][k] += q[(r, k)] * a;
                self.yv[r][k] += q[(r, k)] * b;
                self.vv[r][k] += q[(r, k)] * d;
            }
        }
    }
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
    #[cfg(test)]
    pub(crate) fn b(&self) -> Blocks3 {
        let dt = self.dt;
        Blocks3 { t: Matrix3::zeros(), p: self.u * (self.c * dt), v: self.u * dt }
    }
    /// `C` (∂ state / ∂ gyroscope reading), rows θ, y, v.
    #[cfg(test)]
    pub(crate) fn c(&self) -> Blocks3 {
        let dt = self.dt;
        match &self.lever {
            None => Blocks3 { t: self.c_theta, p: Matrix3::zeros(), v: Matrix3::zeros() },
            Some(l) => Blocks3 { t: self.c_theta, p: l * (self.c * dt), v: l * dt },
        }
    }
}

/// `A`, `B` and `C` of one sample (the combined form's cross-covariance and coupling need them).
#[derive(Clone, Copy, Debug)]
pub(crate) struct Jacobians {
    pub(crate) v: Matrix3<f64>,
    /// `Aθθ`; `None` for the identity (manifold scheme).
    pub(crate) att: Option<Matrix3<f64>>,
    pub(crate) inputs: InputJacobians,
}

impl Jacobians {
    /// `A · X` for a 9×3 `X` (rows θ, y, v).
    pub(crate) fn apply(&self, x: &Blocks3) -> Blocks3 {
        let w = self.v * x.t;
        let c = self.inputs.c;
        let t = match &self.att {
            Some(att) => att * x.t,
            None => x.t,
        };
        Blocks3 { t, p: w * c + x.p, v: w + x.v }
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
/// `correctMeasurementsBySensorPose`); with `SIMPLE` there is none
/// ([`PreintegrationParams::is_simple`]).
#[inline(always)]
pub(crate) fn body_readings<const SIMPLE: bool>(
    params: &PreintegrationParams,
    bias: &ImuBias,
    acc: &Vector3<f64>,
    gyro: &Vector3<f64>,
) -> BodyReadings {
    let acc = acc - bias.accel_m_s2;
    let omega = gyro - bias.gyro_rad_s;
    match params.body_from_sensor() {
        Some(pose) if !SIMPLE => {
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
        _ => BodyReadings { acc, omega, d_acc_d_omega: None },
    }
}

/// `R bRs`, or `R` without a sensor pose (always, when `SIMPLE`).
#[inline(always)]
fn times_sensor_rotation<const SIMPLE: bool>(
    params: &PreintegrationParams,
    r: &Matrix3<f64>,
) -> Matrix3<f64> {
    match params.body_from_sensor() {
        Some(pose) if !SIMPLE => r * pose.rotation().matrix(),
        _ => *r,
    }
}

/// `σ²` of a density that is `σ² I`, if it is; when `SIMPLE` it is
/// ([`PreintegrationParams::is_simple`]), and the step has no branch on it.
#[inline(always)]
fn isotropic<const SIMPLE: bool>(sigma2: Option<f64>) -> Option<f64> {
    if SIMPLE { Some(sigma2.unwrap_or_default()) } else { sigma2 }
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

/// One sample held over `dt` (`delta_t_s` integrated before it): the mean updated and `prop`
/// propagated with `A`, `B`, `C` of the module doc and the noise; returns them (the combined
/// form needs them). `SIMPLE`: [`PreintegrationParams::is_simple`] holds, and the step is
/// compiled without the sensor pose, the lever arm and the general noise (measured: 4 % of the
/// tangent scheme's time, 8 % of the manifold scheme's).
///
/// The transition is applied after every Jacobian block is formed: the panel kernels' wide loads
/// of the panel wait for the previous sample's narrow stores to it to leave the store buffer, so
/// they want as many instructions as possible in between (measured: up to 7 %).
#[inline(always)]
pub(crate) fn step_full<const SIMPLE: bool>(
    params: &PreintegrationParams,
    mean: &mut Mean,
    body: &BodyReadings,
    dt: f64,
    delta_t_s: f64,
    prop: &mut Propagation,
) -> Jacobians {
    let dt22 = 0.5 * dt * dt;
    let c = -(delta_t_s + 0.5 * dt);
    match mean {
        Mean::Tangent { theta, p, v } => {
            let t2 = theta.norm_squared();
            let k = Coefficients::new(t2);
            let a_nav = rotate(theta, k.a, k.b, &body.acc);
            // ∂(R a)/∂θ dt = R (−a)^ J_r(θ) dt = −(R a dt)^ J_l(θ), as R J_r(θ) = J_l(θ).
            let v_block = hat_mul(&(a_nav * -dt), &rodrigues_like(theta, 1.0 - k.c * t2, k.b, k.c));
            // ∂(J_r⁻¹(θ) ω)/∂θ is linear in ω: times dt it is the derivative for ω dt.
            let mut att = d_right_jacobian_inverse_times(theta, &(body.omega * dt), k.d, k.dd);
            att[(0, 0)] += 1.0;
            att[(1, 1)] += 1.0;
            att[(2, 2)] += 1.0;
            let jr_inv = right_jacobian_inverse_with(theta, t2, k.d);
            let c_theta = times_sensor_rotation::<SIMPLE>(params, &jr_inv) * dt;
            let q_tt = match isotropic::<SIMPLE>(params.gyro_isotropic) {
                // J_r⁻¹ J_r⁻ᵀ = I + (2D − ¼ − D²θ²)(θ^)², (θ^)² = θθᵀ − θ² I.
                Some(s2) => {
                    let g = 2.0 * k.d - 0.25 - k.d * k.d * t2;
                    let s = s2 * dt;
                    identity_plus_outer(theta, (1.0 - g * t2) * s, g * s)
                }
                None => gyro_noise(params, &c_theta, dt),
            };
            let r = exp_with(theta, t2, k.a, k.b);
            let inputs = InputJacobians {
                u: times_sensor_rotation::<SIMPLE>(params, &r),
                c_theta,
                lever: body.d_acc_d_omega.filter(|_| !SIMPLE).map(|d| r * d),
                dt,
                c,
            };
            prop.transition(&v_block, &att, c);
            prop.subtract_inputs(&inputs);
            prop.add_noise::<SIMPLE>(params, &inputs, &q_tt, None);
            let w_tangent = jr_inv * body.omega;
            *p += *v * dt + a_nav * dt22;
            *v += a_nav * dt;
            *theta += w_tangent * dt;
            Jacobians { v: v_block, att: Some(att), inputs }
        }
        Mean::Manifold { r, p, v } => {
            let r_old = *r;
            let a_nav = r_old * body.acc;
            // Rotation errors in the first sample's frame (left perturbation): Aθθ = I and
            // ∂(ΔR a)/∂φ dt = −(ΔR a dt)^.
            let u = a_nav * -dt;
            let phi = body.omega * dt;
            let t2 = phi.norm_squared();
            let (a, b, cc) = exp_jacobian_coefficients(t2);
            let r_new = r_old * exp_with(&phi, t2, a, b);
            // Cθ = ΔR_ik+1 J_r(ω dt) bRs dt.
            let jr = right_jacobian_with(&phi, t2, b, cc);
            let c_theta = times_sensor_rotation::<SIMPLE>(params, &(r_new * jr)) * dt;
            let q_tt = match isotropic::<SIMPLE>(params.gyro_isotropic) {
                // J_r J_rᵀ = I + (2C − B² − C²θ²)(φ^)², rotated by ΔR_ik+1 (which maps φ as
                // ΔR_ik does, Exp(φ) φ = φ).
                Some(s2) => {
                    let g = 2.0 * cc - b * b - cc * cc * t2;
                    let s = s2 * dt;
                    identity_plus_outer(&(r_old * phi), (1.0 - g * t2) * s, g * s)
                }
                None => gyro_noise(params, &c_theta, dt),
            };
            let inputs = InputJacobians {
                u: times_sensor_rotation::<SIMPLE>(params, &r_old),
                c_theta,
                lever: body.d_acc_d_omega.filter(|_| !SIMPLE).map(|d| r_old * d),
                dt,
                c,
            };
            // Last, as in the tangent scheme (see above).
            prop.skew_transition(&u, c);
            prop.subtract_inputs(&inputs);
            // GTSAM adds Σ_int dt to the position block in the frame of the latest sample; in
            // the first sample's frame that is R Σ_int Rᵀ dt (σ² I dt when isotropic).
            let integration = match isotropic::<SIMPLE>(params.integration_isotropic) {
                Some(_) => None,
                None => Some(
                    symmetrized(&(r_new * params.integration_covariance() * r_new.transpose()))
                        * dt,
                ),
            };
            prop.add_noise::<SIMPLE>(params, &inputs, &q_tt, integration);
            *p += *v * dt + a_nav * dt22;
            *v += a_nav * dt;
            *r = r_new;
            Jacobians { v: skew(&u), att: None, inputs }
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

    /// A propagation holding `cov`, `acc` (its θ rows zero) and `gyro`.
    fn propagation(cov: &SymBlocks9, acc: &Blocks3, gyro: &Blocks3) -> Propagation {
        let rows = |m: &Matrix3<f64>| -> Rows3 {
            std::array::from_fn(|r| std::array::from_fn(|k| m[(r, k)]))
        };
        let mut p = Propagation::zeros();
        p.add_to_covariance(cov);
        p.acc_y = rows(&acc.p);
        p.acc_v = rows(&acc.v);
        for r in 0..3 {
            for k in 0..3 {
                p.theta[r][TH + k] = gyro.t[(r, k)];
            }
        }
        p.gyro_y = rows(&gyro.p);
        p.gyro_v = rows(&gyro.v);
        p
    }

    #[test]
    fn structured_products_equal_dense_ones() {
        let u = Vector3::new(0.3, -0.7, 0.2);
        for att in [Some(some_matrix(0.1)), None] {
            let mut a = transition(0.37, att);
            if att.is_none() {
                a.v = skew(&u);
            }
            let g = M9::from_fn(|r, c| ((r * 9 + c) as f64 * 0.11).cos());
            let sigma = g * g.transpose();
            let acc = Blocks3 { t: Matrix3::zeros(), ..some_blocks(1.0) };
            let gyro = some_blocks(4.0);
            let mut prop = propagation(&SymBlocks9::from_matrix(&sigma), &acc, &gyro);
            match &a.att {
                Some(att) => prop.transition(&a.v, att, a.c),
                None => prop.skew_transition(&u, a.c),
            }
            let dense_a = dense_a_shifted(&a);
            let dense = dense_a * sigma * dense_a.transpose();
            let cov = prop.covariance().to_matrix();
            assert!((dense - cov).amax() < 1e-13 * dense.amax());
            assert_eq!(cov, cov.transpose());
            // A leaves a 9×3 block with zero θ rows as it is.
            assert!((dense_a * acc.to_matrix() - prop.acc().to_matrix()).amax() < 1e-15);
            assert!((dense_a * gyro.to_matrix() - prop.gyro().to_matrix()).amax() < 1e-14);
            let inputs = InputJacobians { u: a.v, c_theta: a.v, lever: None, dt: DT, c: a.c };
            let j = Jacobians { v: a.v, att: a.att, inputs };
            assert!((dense_a * gyro.to_matrix() - j.apply(&gyro).to_matrix()).amax() < 1e-14);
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
            let mut prop = Propagation::zeros();
            prop.add_noise::<false>(&params, &inputs, &gyro_noise(&params, &c_theta, dt), None);
            prop.subtract_inputs(&inputs);
            assert!((dense - prop.covariance().to_matrix()).amax() < 1e-14 * dense.amax());
            assert!((prop.acc().to_matrix() + b).amax() < 1e-17);
            assert!((prop.gyro().to_matrix() + c).amax() < 1e-17);
        }
    }

    #[test]
    fn the_simple_step_is_the_general_one_without_its_branches() {
        let params = PreintegrationParams::z_up(9.81, 2e-3, 1.7e-4, 1e-4).expect("valid");
        assert!(params.is_simple());
        let bias = ImuBias::new(Vector3::new(0.1, -0.05, 0.2), Vector3::new(0.01, -0.02, 0.005));
        for scheme in [Scheme::Tangent, Scheme::Manifold] {
            let (mut m0, mut m1) = (Mean::zero(scheme), Mean::zero(scheme));
            let (mut p0, mut p1) = (Propagation::zeros(), Propagation::zeros());
            for k in 0..50 {
                let t = k as f64 * DT;
                let acc = Vector3::new(0.8 * (1.3 * t).sin(), 0.5, 9.81 + 0.3 * t.cos());
                let gyro = Vector3::new(0.6 * (0.9 * t).sin(), 0.4, 0.8 * (0.5 * t).cos());
                let b0 = body_readings::<false>(&params, &bias, &acc, &gyro);
                let b1 = body_readings::<true>(&params, &bias, &acc, &gyro);
                step_full::<false>(&params, &mut m0, &b0, DT, t, &mut p0);
                step_full::<true>(&params, &mut m1, &b1, DT, t, &mut p1);
            }
            assert_eq!((m0, p0), (m1, p1), "{scheme:?}");
        }
    }
}
