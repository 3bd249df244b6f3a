//! SE(2), planar rigid motions, with tangent `[v_x, v_y, ω]` (translation first, GTSAM's
//! `Pose2` order) and the true SE(2) exponential (not the decoupled `(x, y, θ)` chart of g2o).

use nalgebra::{Matrix2, Matrix2x3, Matrix3, Point2, Vector2, Vector3};

use super::scalar::{half_theta_cot_half_theta, se2_coeffs, sinc};
use super::{LieGroup, So2};

/// A planar rigid motion `T = (R(θ), t)` acting as `T · p = R p + t`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Se2 {
    rotation: So2,
    translation: Vector2<f64>,
}

/// `J · x` for the planar cross matrix `J = [[0, −1], [1, 0]]`.
fn perp(x: &Vector2<f64>) -> Vector2<f64> {
    Vector2::new(-x.y, x.x)
}

/// `V(ω) = [[A, −Bω], [Bω, A]]`, `A = sin ω/ω`, `Bω = (1 − cos ω)/ω`: `t = V(ω) ρ` in `Exp`.
fn v_matrix(omega: f64) -> Matrix2<f64> {
    let (_, b) = se2_coeffs(omega);
    let a = sinc(omega, omega * omega);
    let bw = b * omega;
    Matrix2::new(a, -bw, bw, a)
}

/// `V(ω)⁻¹ = [[h, ω/2], [−ω/2, h]]`, `h = (ω/2) cot(ω/2)`.
fn v_inverse(omega: f64) -> Matrix2<f64> {
    let h = half_theta_cot_half_theta(omega, omega * omega);
    let half = 0.5 * omega;
    Matrix2::new(h, half, -half, h)
}

impl Se2 {
    /// From `(x, y, θ)`.
    pub fn new(x: f64, y: f64, theta_rad: f64) -> Self {
        Self { rotation: So2::from_angle(theta_rad), translation: Vector2::new(x, y) }
    }
    /// From a rotation and a translation.
    pub fn from_parts(rotation: So2, translation: Vector2<f64>) -> Self {
        Self { rotation, translation }
    }
    /// The rotation part.
    pub fn rotation(&self) -> &So2 {
        &self.rotation
    }
    /// The translation part.
    pub fn translation(&self) -> &Vector2<f64> {
        &self.translation
    }
    /// The heading θ in `(−π, π]`.
    pub fn angle_rad(&self) -> f64 {
        self.rotation.angle_rad()
    }
    /// `(x, y, θ)` with θ in `(−π, π]`: the decoupled chart used by g2o and CARMEN files.
    pub fn to_xytheta(&self) -> Vector3<f64> {
        Vector3::new(self.translation.x, self.translation.y, self.angle_rad())
    }
    /// The 3×3 homogeneous matrix.
    pub fn to_matrix(&self) -> Matrix3<f64> {
        let (c, s) = (self.rotation.cos(), self.rotation.sin());
        Matrix3::new(c, -s, self.translation.x, s, c, self.translation.y, 0.0, 0.0, 1.0)
    }

    /// The Lie-algebra matrix `ξ^ = [[0, −ω, v_x], [ω, 0, v_y], [0, 0, 0]]` of
    /// `ξ = [v_x, v_y, ω]`, so that `Exp(ξ) = expm(ξ^)`.
    pub fn hat(xi: &Vector3<f64>) -> Matrix3<f64> {
        Matrix3::new(0.0, -xi.z, xi.x, xi.z, 0.0, xi.y, 0.0, 0.0, 0.0)
    }
    /// The inverse of [`Se2::hat`].
    pub fn vee(m: &Matrix3<f64>) -> Vector3<f64> {
        Vector3::new(m[(0, 2)], m[(1, 2)], m[(1, 0)])
    }
    /// The small adjoint `ad_ξ = [[ωJ, −J v], [0, 0]]` (`J` the planar cross matrix);
    /// `Ad(Exp ξ) = expm(ad_ξ)`.
    pub fn ad(xi: &Vector3<f64>) -> Matrix3<f64> {
        Matrix3::new(0.0, -xi.z, xi.y, xi.z, 0.0, -xi.x, 0.0, 0.0, 0.0)
    }

    /// Transforms a point: `R p + t`.
    pub fn transform_point(&self, p: &Point2<f64>) -> Point2<f64> {
        Point2::from(self.rotation.act(&p.coords) + self.translation)
    }
    /// `T · p` with the Jacobians with respect to a right perturbation of `T`
    /// (`[R, R J p]`, 2×3) and with respect to `p` (`R`).
    pub fn transform_point_with_jacobians(
        &self,
        p: &Point2<f64>,
    ) -> (Point2<f64>, Matrix2x3<f64>, Matrix2<f64>) {
        let r = self.rotation.matrix();
        let col = r * perp(&p.coords);
        let j = Matrix2x3::new(r[(0, 0)], r[(0, 1)], col.x, r[(1, 0)], r[(1, 1)], col.y);
        (self.transform_point(p), j, r)
    }
    /// Transforms a point by the inverse: `Rᵀ (p − t)`.
    pub fn inverse_transform_point(&self, p: &Point2<f64>) -> Point2<f64> {
        Point2::from(self.rotation.inverse_act(&(p.coords - self.translation)))
    }
    /// `T⁻¹ · p` with the Jacobians with respect to a right perturbation of `T`
    /// (`[−I, −J q]`, `q = T⁻¹ p`) and with respect to `p` (`Rᵀ`): the measurement function of
    /// g2o's `EDGE_SE2_XY` under right perturbations.
    pub fn inverse_transform_point_with_jacobians(
        &self,
        p: &Point2<f64>,
    ) -> (Point2<f64>, Matrix2x3<f64>, Matrix2<f64>) {
        let q = self.inverse_transform_point(p);
        let jq = perp(&q.coords);
        let j = Matrix2x3::new(-1.0, 0.0, -jq.x, 0.0, -1.0, -jq.y);
        (q, j, self.rotation.matrix().transpose())
    }
}

impl LieGroup<3> for Se2 {
    fn identity() -> Self {
        Self { rotation: So2::identity(), translation: Vector2::zeros() }
    }
    fn compose(&self, other: &Self) -> Self {
        Self {
            rotation: self.rotation.compose(&other.rotation),
            translation: self.rotation.act(&other.translation) + self.translation,
        }
    }
    fn inverse(&self) -> Self {
        let r_inv = self.rotation.inverse();
        Self { rotation: r_inv, translation: -r_inv.act(&self.translation) }
    }
    /// `Exp([ρ; ω]) = (R(ω), V(ω) ρ)`.
    fn exp(xi: &Vector3<f64>) -> Self {
        let rho = Vector2::new(xi.x, xi.y);
        Self { rotation: So2::from_angle(xi.z), translation: v_matrix(xi.z) * rho }
    }
    /// `Log(R, t) = [V(ω)⁻¹ t; ω]`, ω in `(−π, π]`.
    fn log(&self) -> Vector3<f64> {
        let omega = self.rotation.angle_rad();
        let rho = v_inverse(omega) * self.translation;
        Vector3::new(rho.x, rho.y, omega)
    }
    /// `[[R, −J t], [0, 1]]` (GTSAM's `Pose2::AdjointMap`: `[c, −s, y; s, c, −x; 0, 0, 1]`).
    fn adjoint(&self) -> Matrix3<f64> {
        let (c, s) = (self.rotation.cos(), self.rotation.sin());
        let t = self.translation;
        Matrix3::new(c, -s, t.y, s, c, -t.x, 0.0, 0.0, 1.0)
    }
    /// `J_r([ρ; ω]) = [[V(−ω), w], [0, 1]]` with
    /// `w = ((ω − sin ω) ρ_x − (1 − cos ω) ρ_y, (1 − cos ω) ρ_x + (ω − sin ω) ρ_y) / ω²`.
    fn right_jacobian(xi: &Vector3<f64>) -> Matrix3<f64> {
        let omega = xi.z;
        let (a, b) = se2_coeffs(omega);
        let v = v_matrix(-omega);
        let w = Vector2::new(a * xi.x - b * xi.y, b * xi.x + a * xi.y);
        Matrix3::new(v[(0, 0)], v[(0, 1)], w.x, v[(1, 0)], v[(1, 1)], w.y, 0.0, 0.0, 1.0)
    }
    /// `J_r⁻¹ = [[V(−ω)⁻¹, −V(−ω)⁻¹ w], [0, 1]]`.
    fn right_jacobian_inverse(xi: &Vector3<f64>) -> Matrix3<f64> {
        let omega = xi.z;
        let (a, b) = se2_coeffs(omega);
        let vi = v_inverse(-omega);
        let w = Vector2::new(a * xi.x - b * xi.y, b * xi.x + a * xi.y);
        let c = -(vi * w);
        Matrix3::new(vi[(0, 0)], vi[(0, 1)], c.x, vi[(1, 0)], vi[(1, 1)], c.y, 0.0, 0.0, 1.0)
    }
}

impl core::ops::Mul for Se2 {
    type Output = Se2;
    fn mul(self, rhs: Se2) -> Se2 {
        self.compose(&rhs)
    }
}

impl core::ops::Mul<Point2<f64>> for Se2 {
    type Output = Point2<f64>;
    fn mul(self, rhs: Point2<f64>) -> Point2<f64> {
        self.transform_point(&rhs)
    }
}
