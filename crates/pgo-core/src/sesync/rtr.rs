//! The Riemannian trust-region method (Absil, Baker, Gallivan, FoCM 7(3), 2007; SE-Sync's
//! local solver) for `f(Y) = tr(Q̃ YᵀY)` over `St(d, r)ⁿ`, with the translations eliminated.
//!
//! # Geometry
//!
//! The iterate is stored as `X = Yᵀ` (`dn × r`; column `k` is row `k` of `Y`, so `Q̃` acts on
//! columns), block `i` being the `d × r` matrix `X_i = Y_iᵀ` with orthonormal rows. With
//! `Λ_i = sym((Q̃X)_i X_iᵀ)` (the certificate's multipliers):
//!
//! ```text
//! tangent at X:  V with X_i V_iᵀ skew for every i;  Proj(V)_i = V_i − sym(X_i V_iᵀ) X_i
//! grad f(X)    = Proj(2 Q̃X)          = 2 (Q̃X − ΛX)          (zero exactly when S Yᵀ = 0)
//! Hess f(X)[V] = Proj(2 Q̃V − 2 ΛV)                           (Weingarten term −2ΛV)
//! retraction   : X_i + V_i projected to orthonormal rows (polar decomposition)
//! ```
//!
//! so at a critical point `⟨V, Hess V⟩ = 2 ⟨V, (Q̃ − Λ)V⟩ = 2 ⟨V, S V⟩`: the Hessian carries the
//! negative curvature that Gauss–Newton drops. That is why this, not the crate's LM, climbs
//! the staircase: near the saddles LM's positive model moves away only linearly, and on long
//! noisy loops its neglected curvature makes it crawl.
//!
//! # Method
//!
//! Each step solves the trust-region subproblem by Steihaug–Toint truncated conjugate
//! gradients, preconditioned by `V ↦ Proj((Q̃ + σI)⁻¹ V)` (one sparse Cholesky factor of the
//! same bordered matrix the certificate factorises, with `Λ = 0` and `σ = 10⁻⁶ ‖L_ρ + Σ‖`;
//! symmetric positive definite on every tangent space), stopping at the boundary on negative
//! curvature or at a residual of `‖r₀‖ min(‖r₀‖, 0.1)`. The trust region is measured in the
//! preconditioner's norm; its radius starts at the preconditioned gradient's size, shrinks by 4
//! when the gain ratio is below ¼, doubles when above ¾ on the boundary, and steps with ratio
//! above 0.1 are taken. The method stops at a Riemannian gradient of
//! [`TrustRegionOptions::gradient_tolerance`] (relative to `‖L_ρ + Σ‖`), when a step no longer
//! changes `f` in floating point, or at the iteration limit.

use nalgebra::DMatrix;

use super::SeSyncError;
use super::certificate::ShiftInvert;
use super::data::ReducedQ;
use super::staircase::project_to_stiefel;

/// Options of the Riemannian trust-region refinement (module `rtr`).
#[derive(Clone, Debug, PartialEq)]
pub struct TrustRegionOptions {
    /// Outer iterations (default 300).
    pub max_iterations: usize,
    /// Conjugate-gradient iterations per subproblem (default 1000).
    pub max_inner_iterations: usize,
    /// Stop at `‖grad f‖_F ≤ gradient_tolerance · ‖L_ρ + Σ‖` (default 1e-10).
    pub gradient_tolerance: f64,
}

impl Default for TrustRegionOptions {
    fn default() -> Self {
        Self { max_iterations: 300, max_inner_iterations: 1000, gradient_tolerance: 1e-10 }
    }
}

/// The outcome of [`minimize`].
pub(crate) struct RtrResult {
    /// The blocks `Y_i` (`r × d`).
    pub(crate) blocks: Vec<DMatrix<f64>>,
    /// Outer iterations.
    pub(crate) iterations: usize,
}

/// `X = Yᵀ` from blocks `Y_i` (`r × d`).
pub(crate) fn stack_transposed(blocks: &[DMatrix<f64>]) -> DMatrix<f64> {
    let (r, d) = blocks[0].shape();
    let mut x = DMatrix::zeros(d * blocks.len(), r);
    for (i, y) in blocks.iter().enumerate() {
        x.view_mut((i * d, 0), (d, r)).copy_from(&y.transpose());
    }
    x
}

/// The blocks `Y_i` of `X = Yᵀ`.
pub(crate) fn unstack(x: &DMatrix<f64>, d: usize) -> Vec<DMatrix<f64>> {
    (0..x.nrows() / d).map(|i| x.view((i * d, 0), (d, x.ncols())).transpose()).collect()
}

/// `f`, the Riemannian gradient and Hessian, the preconditioner and the retraction.
pub(crate) struct Geometry<'a> {
    q: &'a ReducedQ,
    preconditioner: Option<&'a ShiftInvert>,
    d: usize,
}

/// A point with what its derivatives need: `Q̃X`, `f`, and the blocks of `Λ`.
pub(crate) struct Point {
    pub(crate) x: DMatrix<f64>,
    qx: DMatrix<f64>,
    pub(crate) cost: f64,
    lambda: Vec<DMatrix<f64>>,
}

fn sym(m: DMatrix<f64>) -> DMatrix<f64> {
    (&m + m.transpose()) * 0.5
}

impl<'a> Geometry<'a> {
    pub(crate) fn new(q: &'a ReducedQ, preconditioner: Option<&'a ShiftInvert>) -> Self {
        Self { q, preconditioner, d: q.d }
    }

    pub(crate) fn point(&self, x: DMatrix<f64>) -> Point {
        let qx = self.q.apply_columns(&x);
        let cost = x.dot(&qx);
        let d = self.d;
        let lambda = (0..self.q.n)
            .map(|i| {
                let xi = x.view((i * d, 0), (d, x.ncols()));
                sym(qx.view((i * d, 0), (d, x.ncols())) * xi.transpose())
            })
            .collect();
        Point { x, qx, cost, lambda }
    }

    /// `Proj_X(V)`.
    pub(crate) fn project(&self, p: &Point, mut v: DMatrix<f64>) -> DMatrix<f64> {
        let (d, r) = (self.d, v.ncols());
        for i in 0..self.q.n {
            let xi = p.x.view((i * d, 0), (d, r));
            let s = sym(xi * v.view((i * d, 0), (d, r)).transpose());
            let mut vi = v.view_mut((i * d, 0), (d, r));
            vi -= s * xi;
        }
        v
    }

    /// `2 Λ_i V_i` for every block.
    fn lambda_times(&self, p: &Point, v: &DMatrix<f64>) -> DMatrix<f64> {
        let (d, r) = (self.d, v.ncols());
        let mut out = DMatrix::zeros(v.nrows(), r);
        for (i, l) in p.lambda.iter().enumerate() {
            out.view_mut((i * d, 0), (d, r)).copy_from(&(l * v.view((i * d, 0), (d, r)) * 2.0));
        }
        out
    }

    /// `grad f(X) = 2 (Q̃X − ΛX)`.
    pub(crate) fn gradient(&self, p: &Point) -> DMatrix<f64> {
        &p.qx * 2.0 - self.lambda_times(p, &p.x)
    }

    /// `Hess f(X)[V] = Proj(2 Q̃V − 2ΛV)`.
    pub(crate) fn hessian(&self, p: &Point, v: &DMatrix<f64>) -> DMatrix<f64> {
        let hv = self.q.apply_columns(v) * 2.0 - self.lambda_times(p, v);
        self.project(p, hv)
    }

    /// `Proj((Q̃ + σI)⁻¹ V)` (the identity without a preconditioner).
    fn precondition(&self, p: &Point, v: &DMatrix<f64>) -> DMatrix<f64> {
        match self.preconditioner {
            Some(m) => self.project(p, m.apply_columns(v)),
            None => v.clone(),
        }
    }

    /// Blockwise polar retraction of `X + V`.
    pub(crate) fn retract(&self, p: &Point, v: &DMatrix<f64>) -> Result<DMatrix<f64>, SeSyncError> {
        let (d, r) = (self.d, v.ncols());
        let mut out = &p.x + v;
        for i in 0..self.q.n {
            let block = out.view((i * d, 0), (d, r)).transpose();
            let y = project_to_stiefel(&block).ok_or_else(|| {
                SeSyncError::InvalidProblem(format!("trust-region step: block {i} degenerate"))
            })?;
            out.view_mut((i * d, 0), (d, r)).copy_from(&y.transpose());
        }
        Ok(out)
    }
}

/// The truncated-CG step: `η`, `Hess[η]`, and whether it stopped on the boundary.
fn truncated_cg(
    g: &Geometry<'_>,
    p: &Point,
    grad: &DMatrix<f64>,
    radius: f64,
    max_inner: usize,
) -> (DMatrix<f64>, DMatrix<f64>, bool) {
    let mut eta = DMatrix::zeros(grad.nrows(), grad.ncols());
    let mut h_eta = eta.clone();
    let mut r = grad.clone();
    let r0 = r.norm();
    let mut z = g.precondition(p, &r);
    let mut z_r = z.dot(&r);
    let mut d_pd = z_r;
    let mut delta = -z;
    let (mut e_pe, mut e_pd) = (0.0, 0.0);
    let radius2 = radius * radius;
    for _ in 0..max_inner {
        let h_delta = g.hessian(p, &delta);
        let d_hd = delta.dot(&h_delta);
        let alpha = z_r / d_hd;
        let e_pe_new = e_pe + 2.0 * alpha * e_pd + alpha * alpha * d_pd;
        if d_hd.is_nan() || d_hd <= 0.0 || e_pe_new >= radius2 {
            let tau = (-e_pd + (e_pd * e_pd + d_pd * (radius2 - e_pe)).max(0.0).sqrt()) / d_pd;
            eta += &delta * tau;
            h_eta += &h_delta * tau;
            return (eta, h_eta, true);
        }
        eta += &delta * alpha;
        h_eta += &h_delta * alpha;
        e_pe = e_pe_new;
        r += &h_delta * alpha;
        let rn = r.norm();
        if rn <= r0 * r0.min(0.1) {
            break;
        }
        z = g.precondition(p, &r);
        let z_r_new = z.dot(&r);
        let beta = z_r_new / z_r;
        z_r = z_r_new;
        delta = &delta * beta - &z;
        e_pd = beta * (e_pd + alpha * d_pd);
        d_pd = z_r + beta * beta * d_pd;
    }
    (eta, h_eta, false)
}

/// Minimises `f` from `blocks` (`r × d`, orthonormal columns) by RTR (module documentation).
pub(crate) fn minimize(
    q: &ReducedQ,
    preconditioner: Option<&ShiftInvert>,
    blocks: &[DMatrix<f64>],
    options: &TrustRegionOptions,
) -> Result<RtrResult, SeSyncError> {
    let g = Geometry::new(q, preconditioner);
    let tolerance = options.gradient_tolerance * q.norm_bound();
    let mut p = g.point(stack_transposed(blocks));
    let mut radius = f64::NAN;
    let mut iterations = 0;
    while iterations < options.max_iterations {
        let grad = g.gradient(&p);
        if grad.norm() <= tolerance {
            break;
        }
        if radius.is_nan() {
            radius = g.precondition(&p, &grad).dot(&grad).sqrt();
        }
        iterations += 1;
        let (eta, h_eta, boundary) =
            truncated_cg(&g, &p, &grad, radius, options.max_inner_iterations);
        let model_decrease = -(grad.dot(&eta) + 0.5 * eta.dot(&h_eta));
        let candidate = g.point(g.retract(&p, &eta)?);
        let actual = p.cost - candidate.cost;
        // Near convergence both decreases sink below the rounding of f: stop there.
        let noise = 1e-15 * p.cost.abs().max(f64::MIN_POSITIVE);
        if model_decrease.abs() <= noise && actual.abs() <= 10.0 * noise {
            break;
        }
        let rho = if model_decrease > 0.0 { actual / model_decrease } else { -1.0 };
        if rho < 0.25 {
            radius *= 0.25;
        } else if rho > 0.75 && boundary {
            radius *= 2.0;
        }
        if rho > 0.1 && actual > 0.0 {
            p = candidate;
        } else if radius.is_nan() || radius <= 1e-14 * (p.cost.abs() + 1.0).sqrt() {
            break;
        }
    }
    Ok(RtrResult { blocks: unstack(&p.x, g.d), iterations })
}
