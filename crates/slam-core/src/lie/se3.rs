//! SE(3), rigid motions in 3-D, with tangent `[ω; v]` (rotation first, GTSAM's `Pose3` order).

use nalgebra::{Isometry3, Matrix3, Matrix4, Matrix6, Point3, Translation3, Vector3, Vector6};

use super::scalar::se3_q_coeffs;
use super::so3::hat;
use super::{LieGroup, So3};

/// A rigid motion `T = (R, t)` acting as `T · p = R p + t`.
///
/// Named `a_from_b`, it maps points in frame `b` to frame `a`; `world_from_body.translation()`
/// is the body origin in the world.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Se3 {
    rotation: So3,
    translation: Vector3<f64>,
}

/// The `Q(φ, ρ)` block of the SE(3) left Jacobian (Barfoot eq. 7.86), with `φ` the rotation
/// and `ρ` the translation part of the tangent vector.
pub(crate) fn se3_q(phi: &Vector3<f64>, rho: &Vector3<f64>) -> Matrix3<f64> {
    let theta2 = phi.norm_squared();
    let theta = theta2.sqrt();
    let (c1, c2, c3) = se3_q_coeffs(theta, theta2);
    let p = hat(phi);
    let r = hat(rho);
    let pr = p * r;
    let rp = r * p;
    let prp = pr * p;
    r * 0.5 + (pr + rp + prp) * c1 + (p * pr + rp * p - prp * 3.0) * c2 + (prp * p + p * prp) * c3
}

impl Se3 {
    /// From a rotation and a translation.
    pub fn new(rotation: So3, translation: Vector3<f64>) -> Self {
        Self { rotation, translation }
    }
    /// A pure translation.
    pub fn from_translation(translation: Vector3<f64>) -> Self {
        Self { rotation: So3::identity(), translation }
    }
    /// A pure rotation.
    pub fn from_rotation(rotation: So3) -> Self {
        Self { rotation, translation: Vector3::zeros() }
    }
    /// From a nalgebra isometry.
    pub fn from_isometry(iso: &Isometry3<f64>) -> Self {
        Self { rotation: So3::from_quaternion(&iso.rotation), translation: iso.translation.vector }
    }
    /// As a nalgebra isometry (the rotation converted to a quaternion).
    pub fn to_isometry(&self) -> Isometry3<f64> {
        Isometry3::from_parts(Translation3::from(self.translation), self.rotation.to_quaternion())
    }
    /// The 4×4 homogeneous matrix.
    pub fn to_matrix(&self) -> Matrix4<f64> {
        let mut m = Matrix4::identity();
        m.fixed_view_mut::<3, 3>(0, 0).copy_from(self.rotation.matrix());
        m.fixed_view_mut::<3, 1>(0, 3).copy_from(&self.translation);
        m
    }
    /// The rotation part.
    pub fn rotation(&self) -> &So3 {
        &self.rotation
    }
    /// The translation part.
    pub fn translation(&self) -> &Vector3<f64> {
        &self.translation
    }

    /// Transforms a point: `R p + t`.
    pub fn transform_point(&self, p: &Point3<f64>) -> Point3<f64> {
        Point3::from(self.rotation.act(&p.coords) + self.translation)
    }
    /// `T · p` with the Jacobians with respect to a right perturbation of `T` (`[−R p^, R]`,
    /// 3×6 in `[ω; v]` order) and with respect to `p` (`R`).
    pub fn transform_point_with_jacobians(
        &self,
        p: &Point3<f64>,
    ) -> (Point3<f64>, nalgebra::Matrix3x6<f64>, Matrix3<f64>) {
        let r = self.rotation.matrix();
        let mut j_pose = nalgebra::Matrix3x6::zeros();
        j_pose.fixed_view_mut::<3, 3>(0, 0).copy_from(&(-r * hat(&p.coords)));
        j_pose.fixed_view_mut::<3, 3>(0, 3).copy_from(r);
        (self.transform_point(p), j_pose, *r)
    }
    /// Transforms a point by the inverse: `Rᵀ (p − t)`.
    pub fn inverse_transform_point(&self, p: &Point3<f64>) -> Point3<f64> {
        Point3::from(self.rotation.inverse_act(&(p.coords - self.translation)))
    }
    /// `T⁻¹ · p` with the Jacobians with respect to a right perturbation of `T`
    /// (`[q^, −I]`, `q = T⁻¹ p`) and with respect to `p` (`Rᵀ`).
    pub fn inverse_transform_point_with_jacobians(
        &self,
        p: &Point3<f64>,
    ) -> (Point3<f64>, nalgebra::Matrix3x6<f64>, Matrix3<f64>) {
        let q = self.inverse_transform_point(p);
        let mut j_pose = nalgebra::Matrix3x6::zeros();
        j_pose.fixed_view_mut::<3, 3>(0, 0).copy_from(&hat(&q.coords));
        j_pose.fixed_view_mut::<3, 3>(0, 3).copy_from(&-Matrix3::identity());
        (q, j_pose, self.rotation.matrix().transpose())
    }
    /// The Lie-algebra matrix `ξ^ = [[ω^, v], [0, 0]]` of `ξ = [ω; v]`, so that
    /// `Exp(ξ) = expm(ξ^)`.
    pub fn hat(xi: &Vector6<f64>) -> Matrix4<f64> {
        let (w, v) = split(xi);
        let mut m = Matrix4::zeros();
        m.fixed_view_mut::<3, 3>(0, 0).copy_from(&hat(&w));
        m.fixed_view_mut::<3, 1>(0, 3).copy_from(&v);
        m
    }
    /// The inverse of [`Se3::hat`] (reads the strictly lower triangle of the rotation block).
    pub fn vee(m: &Matrix4<f64>) -> Vector6<f64> {
        Vector6::new(m[(2, 1)], m[(0, 2)], m[(1, 0)], m[(0, 3)], m[(1, 3)], m[(2, 3)])
    }
    /// The small adjoint `ad_ξ = [[ω^, 0], [v^, ω^]]`, the matrix of `η ↦ [ξ^, η^]^∨`;
    /// `Ad(Exp ξ) = expm(ad_ξ)`.
    pub fn ad(xi: &Vector6<f64>) -> Matrix6<f64> {
        let (w, v) = split(xi);
        lower_block(&hat(&w), &hat(&v))
    }

    /// Rotates (without translating) a free vector.
    pub fn transform_vector(&self, v: &Vector3<f64>) -> Vector3<f64> {
        self.rotation.act(v)
    }
}

/// Splits a 6-vector `[ω; v]`.
fn split(xi: &Vector6<f64>) -> (Vector3<f64>, Vector3<f64>) {
    (xi.fixed_rows::<3>(0).into_owned(), xi.fixed_rows::<3>(3).into_owned())
}

/// `[[A, 0], [B, A]]` as a 6×6 matrix.
fn lower_block(a: &Matrix3<f64>, b: &Matrix3<f64>) -> Matrix6<f64> {
    let mut m = Matrix6::zeros();
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(a);
    m.fixed_view_mut::<3, 3>(3, 0).copy_from(b);
    m.fixed_view_mut::<3, 3>(3, 3).copy_from(a);
    m
}

impl LieGroup<6> for Se3 {
    fn identity() -> Self {
        Self { rotation: So3::identity(), translation: Vector3::zeros() }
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

    /// `Exp([ω; v]) = (Exp(ω), J_l(ω) v)`.
    fn exp(xi: &Vector6<f64>) -> Self {
        let (w, v) = split(xi);
        Self { rotation: So3::exp(&w), translation: So3::left_jacobian(&w) * v }
    }

    /// `Log(R, t) = [ω; J_l⁻¹(ω) t]`, `ω = Log(R)`.
    fn log(&self) -> Vector6<f64> {
        let w = self.rotation.log();
        let v = So3::left_jacobian_inverse(&w) * self.translation;
        Vector6::new(w.x, w.y, w.z, v.x, v.y, v.z)
    }

    /// `[[R, 0], [t^ R, R]]`.
    fn adjoint(&self) -> Matrix6<f64> {
        let r = self.rotation.matrix();
        lower_block(r, &(hat(&self.translation) * r))
    }

    /// `J_r(ξ) = J_l(−ξ)`.
    fn right_jacobian(xi: &Vector6<f64>) -> Matrix6<f64> {
        Self::left_jacobian(&-xi)
    }

    fn right_jacobian_inverse(xi: &Vector6<f64>) -> Matrix6<f64> {
        Self::left_jacobian_inverse(&-xi)
    }

    /// `J_l(ξ) = [[J_l(ω), 0], [Q(ω, v), J_l(ω)]]`.
    fn left_jacobian(xi: &Vector6<f64>) -> Matrix6<f64> {
        let (w, v) = split(xi);
        lower_block(&So3::left_jacobian(&w), &se3_q(&w, &v))
    }

    /// `J_l⁻¹(ξ) = [[J_l⁻¹, 0], [−J_l⁻¹ Q J_l⁻¹, J_l⁻¹]]`.
    fn left_jacobian_inverse(xi: &Vector6<f64>) -> Matrix6<f64> {
        let (w, v) = split(xi);
        let jinv = So3::left_jacobian_inverse(&w);
        lower_block(&jinv, &(-jinv * se3_q(&w, &v) * jinv))
    }

    /// The trait's formula, `(e, −J_r⁻¹(e) · Ad(d⁻¹), J_r⁻¹(e))` with `d = self⁻¹ · other`,
    /// `e = Log(d)`, computed with less work (this is the between factor's linearisation):
    /// `J_l⁻¹(ω)` of the logarithm also gives `J_r⁻¹(e)`'s diagonal blocks, as
    /// `J_l⁻¹(−ω) = J_l⁻¹(ω)ᵀ` exactly (the same entries, so `J_r⁻¹(e)` has the bits of
    /// [`LieGroup::right_jacobian_inverse`]), and `J_r⁻¹(e) · Ad(d⁻¹)`, both block lower
    /// triangular `[[A, 0], [B, A]]`, is multiplied block by block (three 3×3 products instead
    /// of a 6×6 one; equal to the full product up to rounding).
    fn log_between_with_jacobians(
        &self,
        other: &Self,
    ) -> (Vector6<f64>, Matrix6<f64>, Matrix6<f64>) {
        let d = self.between(other);
        let w = d.rotation.log();
        let jl_inv = So3::left_jacobian_inverse(&w);
        let v = jl_inv * d.translation;
        let e = Vector6::new(w.x, w.y, w.z, v.x, v.y, v.z);
        // J_r⁻¹(e) = J_l⁻¹(−e) = [[A, 0], [B, A]] (see `left_jacobian_inverse`).
        let a = jl_inv.transpose();
        let b = -a * se3_q(&-w, &-v) * a;
        // Ad(d⁻¹) = [[Rᵀ, 0], [u^ Rᵀ, Rᵀ]] with d⁻¹ = (Rᵀ, u).
        let d_inv = d.inverse();
        let rt = d_inv.rotation.matrix();
        let ad_lower = hat(&d_inv.translation) * rt;
        let a_rt = a * rt;
        let j_self = -lower_block(&a_rt, &(b * rt + a * ad_lower));
        (e, j_self, lower_block(&a, &b))
    }
}

impl core::ops::Mul for Se3 {
    type Output = Se3;
    fn mul(self, rhs: Se3) -> Se3 {
        self.compose(&rhs)
    }
}

impl core::ops::Mul<Point3<f64>> for Se3 {
    type Output = Point3<f64>;
    fn mul(self, rhs: Point3<f64>) -> Point3<f64> {
        self.transform_point(&rhs)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The specialised `log_between_with_jacobians` against the trait's formula: `J_r⁻¹(e)`
    /// bit for bit, the block-wise product to rounding, on a seeded spread of relative poses
    /// (small angles, where the series are used, up to near π).
    #[test]
    fn log_between_with_jacobians_matches_the_generic_formula() {
        let mut state = 0x2545_f491_4f6c_dd1du64;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 52) as f64 - 1.0
        };
        for k in 0..200 {
            let scale = [1e-9, 1e-3, 0.3, 1.0, 1.8][k % 5];
            let mut xi = || Vector6::from_fn(|i, _| next() * if i < 3 { scale } else { 4.0 });
            let a = Se3::exp(&xi());
            let b = a.compose(&Se3::exp(&xi()));
            let (e, j_self, j_other) = a.log_between_with_jacobians(&b);
            let d = a.between(&b);
            assert_eq!(e, d.log());
            assert_eq!(j_other, Se3::right_jacobian_inverse(&e));
            let generic = -(j_other * d.inverse().adjoint());
            let err = (j_self - generic).amax();
            assert!(err <= 1e-13 * (1.0 + generic.amax()), "{k}: {err}");
        }
    }
}
