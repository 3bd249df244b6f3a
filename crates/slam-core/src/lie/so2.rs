//! SO(2), planar rotations, stored as `(cos θ, sin θ)`.

use nalgebra::{Matrix1, Matrix2, Vector1, Vector2};

use super::LieGroup;
use crate::error::LieError;

/// A planar rotation by an angle θ, stored as `(cos θ, sin θ)` (as GTSAM's `Rot2`) so that
/// composition is exact complex multiplication and no angle wrapping is ever needed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct So2 {
    cos: f64,
    sin: f64,
}

impl So2 {
    /// Rotation by `angle_rad` (any real value; the angle is taken modulo 2π).
    pub fn from_angle(angle_rad: f64) -> Self {
        let (sin, cos) = angle_rad.sin_cos();
        Self { cos, sin }
    }
    /// From `(cos θ, sin θ)`, normalised. Errors if both are zero or either is not finite.
    pub fn from_cos_sin(cos: f64, sin: f64) -> Result<Self, LieError> {
        let n = cos.hypot(sin);
        if !n.is_finite() || n == 0.0 {
            return Err(LieError::NonFinite { what: "SO(2) cos/sin pair" });
        }
        Ok(Self { cos: cos / n, sin: sin / n })
    }
    /// The angle in `(−π, π]`.
    pub fn angle_rad(&self) -> f64 {
        self.sin.atan2(self.cos)
    }
    /// `cos θ`.
    pub fn cos(&self) -> f64 {
        self.cos
    }
    /// `sin θ`.
    pub fn sin(&self) -> f64 {
        self.sin
    }
    /// The 2×2 rotation matrix.
    pub fn matrix(&self) -> Matrix2<f64> {
        Matrix2::new(self.cos, -self.sin, self.sin, self.cos)
    }
    /// Rotates a vector.
    pub fn act(&self, p: &Vector2<f64>) -> Vector2<f64> {
        Vector2::new(self.cos * p.x - self.sin * p.y, self.sin * p.x + self.cos * p.y)
    }
    /// Rotates a vector by the inverse.
    pub fn inverse_act(&self, p: &Vector2<f64>) -> Vector2<f64> {
        Vector2::new(self.cos * p.x + self.sin * p.y, -self.sin * p.x + self.cos * p.y)
    }
}

impl LieGroup<1> for So2 {
    fn identity() -> Self {
        Self { cos: 1.0, sin: 0.0 }
    }
    fn compose(&self, other: &Self) -> Self {
        Self {
            cos: self.cos * other.cos - self.sin * other.sin,
            sin: self.sin * other.cos + self.cos * other.sin,
        }
    }
    fn inverse(&self) -> Self {
        Self { cos: self.cos, sin: -self.sin }
    }
    fn exp(xi: &Vector1<f64>) -> Self {
        Self::from_angle(xi.x)
    }
    /// The angle in `(−π, π]`.
    fn log(&self) -> Vector1<f64> {
        Vector1::new(self.angle_rad())
    }
    fn adjoint(&self) -> Matrix1<f64> {
        Matrix1::identity()
    }
    fn right_jacobian(_xi: &Vector1<f64>) -> Matrix1<f64> {
        Matrix1::identity()
    }
    fn right_jacobian_inverse(_xi: &Vector1<f64>) -> Matrix1<f64> {
        Matrix1::identity()
    }
}

impl core::ops::Mul for So2 {
    type Output = So2;
    fn mul(self, rhs: So2) -> So2 {
        self.compose(&rhs)
    }
}
