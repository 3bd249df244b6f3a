//! SO(3), the group of 3-D rotations, stored as a rotation matrix.

use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};

use super::LieGroup;
use super::scalar::{jr_inv_coeff, one_minus_cos_over_t2, sinc, t_minus_sin_over_t3};
use crate::error::LieError;

/// The skew-symmetric matrix `φ^` with `φ^ · x = φ × x`.
pub fn hat(phi: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -phi.z, phi.y, phi.z, 0.0, -phi.x, -phi.y, phi.x, 0.0)
}

/// The vector of a skew-symmetric matrix, `(φ^)^∨ = φ`. Only the strictly lower triangle is
/// read, so for a matrix that is not exactly skew-symmetric this is *not* the projection; use
/// `vee(&((m - m.transpose()) * 0.5))` for that.
pub fn vee(m: &Matrix3<f64>) -> Vector3<f64> {
    Vector3::new(m[(2, 1)], m[(0, 2)], m[(1, 0)])
}

/// A 3-D rotation `R ∈ SO(3)`, stored as its 3×3 matrix (as GTSAM's `Rot3` in its default
/// build), so that compositions round exactly as matrix products.
///
/// A rotation named `a_from_b` maps coordinates in frame `b` to frame `a`:
/// `p_in_a = a_from_b * p_in_b`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct So3 {
    matrix: Matrix3<f64>,
}

impl So3 {
    /// Wraps a matrix that the caller knows to be a rotation (orthonormal, determinant +1).
    pub fn from_matrix_unchecked(matrix: Matrix3<f64>) -> Self {
        Self { matrix }
    }

    /// Wraps a matrix after checking that it is a rotation: finite, `‖RᵀR − I‖_max ≤ tol` and
    /// `det R > 0`. Use [`So3::from_matrix_orthonormalized`] to project a nearly-orthonormal
    /// matrix instead.
    pub fn from_matrix(matrix: Matrix3<f64>, tol: f64) -> Result<Self, LieError> {
        if matrix.iter().any(|v| !v.is_finite()) {
            return Err(LieError::NonFinite { what: "rotation matrix" });
        }
        let orthogonality_error = (matrix.transpose() * matrix - Matrix3::identity()).amax();
        let determinant = matrix.determinant();
        if orthogonality_error > tol || determinant <= 0.0 {
            return Err(LieError::NotARotation { orthogonality_error, determinant });
        }
        Ok(Self { matrix })
    }

    /// The rotation nearest to `matrix` in the Frobenius norm (`U · diag(1, 1, det(UVᵀ)) · Vᵀ`
    /// from the SVD), as used to project chordal relaxations onto SO(3). Errors on non-finite
    /// input.
    pub fn from_matrix_orthonormalized(matrix: &Matrix3<f64>) -> Result<Self, LieError> {
        if matrix.iter().any(|v| !v.is_finite()) {
            return Err(LieError::NonFinite { what: "matrix to orthonormalize" });
        }
        let svd = matrix.svd(true, true);
        let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else {
            return Err(LieError::NonFinite { what: "SVD of the matrix to orthonormalize" });
        };
        let d = (u * v_t).determinant().signum();
        let r = u * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, d)) * v_t;
        Ok(Self { matrix: r })
    }

    /// From a unit quaternion.
    pub fn from_quaternion(q: &UnitQuaternion<f64>) -> Self {
        Self { matrix: *q.to_rotation_matrix().matrix() }
    }

    /// From quaternion components `(w, x, y, z)`, normalised first (g2o and TUM files store
    /// `x y z w`; mind the order). Errors when the norm is zero or a component is not finite.
    pub fn from_quaternion_wxyz(w: f64, x: f64, y: f64, z: f64) -> Result<Self, LieError> {
        let n = (w * w + x * x + y * y + z * z).sqrt();
        if !n.is_finite() || n == 0.0 {
            return Err(LieError::BadQuaternion { w, x, y, z });
        }
        let q = nalgebra::Quaternion::new(w / n, x / n, y / n, z / n);
        Ok(Self::from_quaternion(&UnitQuaternion::new_unchecked(q)))
    }

    /// From a nalgebra rotation.
    pub fn from_rotation3(r: &Rotation3<f64>) -> Self {
        Self { matrix: *r.matrix() }
    }

    /// Rotation by `angle_rad` about `axis` (normalised here). A zero axis gives the identity.
    pub fn from_axis_angle(axis: &Vector3<f64>, angle_rad: f64) -> Self {
        let n = axis.norm();
        if n == 0.0 {
            return Self::identity();
        }
        Self::exp(&(axis * (angle_rad / n)))
    }

    /// Rotation about the x axis.
    pub fn rx(angle_rad: f64) -> Self {
        let (s, c) = angle_rad.sin_cos();
        Self { matrix: Matrix3::new(1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c) }
    }
    /// Rotation about the y axis.
    pub fn ry(angle_rad: f64) -> Self {
        let (s, c) = angle_rad.sin_cos();
        Self { matrix: Matrix3::new(c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c) }
    }
    /// Rotation about the z axis.
    pub fn rz(angle_rad: f64) -> Self {
        let (s, c) = angle_rad.sin_cos();
        Self { matrix: Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0) }
    }

    /// The rotation matrix.
    pub fn matrix(&self) -> &Matrix3<f64> {
        &self.matrix
    }
    /// As a nalgebra rotation.
    pub fn to_rotation3(&self) -> Rotation3<f64> {
        Rotation3::from_matrix_unchecked(self.matrix)
    }
    /// As a unit quaternion (sign chosen by nalgebra; `q` and `−q` are the same rotation).
    pub fn to_quaternion(&self) -> UnitQuaternion<f64> {
        UnitQuaternion::from_rotation_matrix(&self.to_rotation3())
    }
    /// The rotation angle in `[0, π]`.
    pub fn angle_rad(&self) -> f64 {
        self.log().norm()
    }

    /// Re-orthonormalises the matrix (after many compositions round-off drifts it by about
    /// `n · ε`). Projects with the SVD; the input is finite by construction, so this only fails
    /// if it was built from non-finite values with [`So3::from_matrix_unchecked`].
    pub fn normalized(&self) -> Result<Self, LieError> {
        Self::from_matrix_orthonormalized(&self.matrix)
    }

    /// Rotates a vector: `R · p`.
    pub fn act(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.matrix * p
    }
    /// `R · p` with the Jacobians with respect to a right perturbation of `R` (`−R · p^`) and
    /// with respect to `p` (`R`).
    pub fn act_with_jacobians(
        &self,
        p: &Vector3<f64>,
    ) -> (Vector3<f64>, Matrix3<f64>, Matrix3<f64>) {
        (self.matrix * p, -self.matrix * hat(p), self.matrix)
    }
    /// Rotates a vector by the inverse: `Rᵀ · p`.
    pub fn inverse_act(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.matrix.tr_mul(p)
    }
    /// `Rᵀ · p` with the Jacobians with respect to a right perturbation of `R` (`(Rᵀp)^`) and
    /// with respect to `p` (`Rᵀ`).
    pub fn inverse_act_with_jacobians(
        &self,
        p: &Vector3<f64>,
    ) -> (Vector3<f64>, Matrix3<f64>, Matrix3<f64>) {
        let q = self.matrix.tr_mul(p);
        (q, hat(&q), self.matrix.transpose())
    }
}

impl LieGroup<3> for So3 {
    fn identity() -> Self {
        Self { matrix: Matrix3::identity() }
    }

    fn compose(&self, other: &Self) -> Self {
        Self { matrix: self.matrix * other.matrix }
    }

    fn inverse(&self) -> Self {
        Self { matrix: self.matrix.transpose() }
    }

    /// `Exp(φ) = I + A φ^ + B (φ^)²` (Rodrigues), `A = sin θ/θ`, `B = (1 − cos θ)/θ²`.
    fn exp(phi: &Vector3<f64>) -> Self {
        let theta2 = phi.norm_squared();
        let theta = theta2.sqrt();
        let w = hat(phi);
        let a = sinc(theta, theta2);
        let b = one_minus_cos_over_t2(theta, theta2);
        Self { matrix: Matrix3::identity() + w * a + w * w * b }
    }

    /// Principal logarithm, `‖φ‖ ∈ [0, π]`.
    ///
    /// θ comes from `atan2(sin θ, cos θ)` with `sin θ = ‖(R − Rᵀ)^∨‖/2` and
    /// `cos θ = (tr R − 1)/2`, which is accurate over the whole range (unlike `acos` near 0
    /// and π). The axis comes from the antisymmetric part where `sin θ` carries it (θ ≤ 2π/3),
    /// and near π — where the antisymmetric part vanishes — from the largest column of the
    /// symmetric part `(R + Rᵀ)/2 − cos θ·I = (1 − cos θ)·a·aᵀ`, with the sign taken from the
    /// antisymmetric part. At exactly θ = π both `±π·a` are logarithms; one is returned.
    fn log(&self) -> Vector3<f64> {
        let r = &self.matrix;
        let v = Vector3::new(r[(2, 1)] - r[(1, 2)], r[(0, 2)] - r[(2, 0)], r[(1, 0)] - r[(0, 1)]);
        let sin_theta = 0.5 * v.norm();
        let cos_theta = 0.5 * (r.trace() - 1.0);
        let theta = sin_theta.atan2(cos_theta);
        if cos_theta > -0.5 {
            // θ < 2π/3: φ = θ/(2 sin θ) · v, with θ/sin θ from its series near 0.
            let s2 = sin_theta * sin_theta;
            let theta_over_sin = if s2 < 1e-4 {
                // asin(s)/s = 1 + s²/6 + 3s⁴/40 + 5s⁶/112 + 35s⁸/1152 + ... (valid as cos θ > 0 here)
                1.0 + s2
                    * (1.0 / 6.0 + s2 * (3.0 / 40.0 + s2 * (5.0 / 112.0 + s2 * (35.0 / 1152.0))))
            } else {
                theta / sin_theta
            };
            v * (0.5 * theta_over_sin)
        } else {
            let sym = (r + r.transpose()) * 0.5 - Matrix3::identity() * cos_theta;
            let k = sym.diagonal().imax();
            let col = sym.column(k).into_owned();
            let mut axis = col / col.norm();
            if axis.dot(&v) < 0.0 {
                axis = -axis;
            }
            axis * theta
        }
    }

    fn adjoint(&self) -> Matrix3<f64> {
        self.matrix
    }

    /// `J_r(φ) = I − B φ^ + C (φ^)²`, `C = (θ − sin θ)/θ³`.
    fn right_jacobian(phi: &Vector3<f64>) -> Matrix3<f64> {
        let theta2 = phi.norm_squared();
        let theta = theta2.sqrt();
        let w = hat(phi);
        Matrix3::identity() - w * one_minus_cos_over_t2(theta, theta2)
            + w * w * t_minus_sin_over_t3(theta, theta2)
    }

    /// `J_r⁻¹(φ) = I + ½ φ^ + D (φ^)²`, `D = 1/θ² − cot(θ/2)/(2θ)`.
    fn right_jacobian_inverse(phi: &Vector3<f64>) -> Matrix3<f64> {
        let theta2 = phi.norm_squared();
        let theta = theta2.sqrt();
        let w = hat(phi);
        Matrix3::identity() + w * 0.5 + w * w * jr_inv_coeff(theta, theta2)
    }

    fn left_jacobian(phi: &Vector3<f64>) -> Matrix3<f64> {
        let theta2 = phi.norm_squared();
        let theta = theta2.sqrt();
        let w = hat(phi);
        Matrix3::identity()
            + w * one_minus_cos_over_t2(theta, theta2)
            + w * w * t_minus_sin_over_t3(theta, theta2)
    }

    fn left_jacobian_inverse(phi: &Vector3<f64>) -> Matrix3<f64> {
        let theta2 = phi.norm_squared();
        let theta = theta2.sqrt();
        let w = hat(phi);
        Matrix3::identity() - w * 0.5 + w * w * jr_inv_coeff(theta, theta2)
    }
}

impl core::ops::Mul for So3 {
    type Output = So3;
    fn mul(self, rhs: So3) -> So3 {
        self.compose(&rhs)
    }
}

impl core::ops::Mul<Vector3<f64>> for So3 {
    type Output = Vector3<f64>;
    fn mul(self, rhs: Vector3<f64>) -> Vector3<f64> {
        self.act(&rhs)
    }
}
