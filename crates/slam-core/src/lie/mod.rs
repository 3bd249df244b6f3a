//! Matrix Lie groups used for poses: SO(2), SE(2), SO(3), SE(3) and the SE₂(3) navigation state.
//!
//! Every group implements [`LieGroup`]: the exponential and logarithm maps, the adjoint, the
//! left and right Jacobians of `exp` and their inverses, and (provided by the trait) right
//! retraction, local coordinates, geodesic interpolation and the Jacobians of composition,
//! inversion, `between` and `local`.
//!
//! # Conventions (theory.md §0, GTSAM's)
//!
//! * **Right perturbation**: `x ⊕ ξ = x · Exp(ξ)`, `local(x, y) = Log(x⁻¹ · y)`.
//! * Tangent orders: [`So3`] `ω`; [`Se3`] `[ω; v]` (rotation first, as GTSAM's `Pose3`);
//!   [`Se2`] `[v_x, v_y, ω]` (translation first, as GTSAM's `Pose2`); [`NavState`]
//!   `[δθ, δp, δv]`.
//! * Jacobians: `J_r(ξ)` satisfies `Exp(ξ + δ) ≈ Exp(ξ) · Exp(J_r(ξ) δ)`, `J_l(ξ)` satisfies
//!   `Exp(ξ + δ) ≈ Exp(J_l(ξ) δ) · Exp(ξ)`; `J_l(ξ) = J_r(−ξ)`.
//! * The adjoint satisfies `x · Exp(ξ) · x⁻¹ = Exp(Ad_x ξ)`.
//!
//! All maps are exact to a few ulps over the whole principal range: small angles use Taylor
//! series where the closed forms cancel, and [`So3::log`] has a dedicated branch near π.

mod navstate;
pub(crate) mod scalar;
mod se2;
mod se3;
mod so2;
mod so3;

pub use navstate::{NavMatrix, NavState, NavTangent};
pub use se2::Se2;
pub use se3::Se3;
pub use so2::So2;
pub use so3::{So3, hat, vee};

use nalgebra::{SMatrix, SVector};

/// A matrix Lie group with `DOF` degrees of freedom and its tangent space `ℝ^DOF`.
///
/// Implementors provide the group operations and the maps of the tangent space; everything
/// built from them (retraction, local coordinates, interpolation and the Jacobians of the
/// group operations) has a default implementation that is exact for any group, and is checked
/// against finite differences for each group in the test suite.
pub trait LieGroup<const DOF: usize>: Clone + core::fmt::Debug + Sized {
    /// The identity element.
    fn identity() -> Self;
    /// Group composition `self · other`.
    fn compose(&self, other: &Self) -> Self;
    /// Group inverse.
    fn inverse(&self) -> Self;
    /// Exponential map from the tangent space at the identity.
    fn exp(xi: &SVector<f64, DOF>) -> Self;
    /// Logarithm map (principal branch); `exp(log(x)) == x`.
    fn log(&self) -> SVector<f64, DOF>;
    /// Adjoint matrix: `self · Exp(ξ) · self⁻¹ = Exp(Ad · ξ)`.
    fn adjoint(&self) -> SMatrix<f64, DOF, DOF>;
    /// Right Jacobian of `exp`: `Exp(ξ + δ) ≈ Exp(ξ) · Exp(J_r(ξ) δ)`.
    fn right_jacobian(xi: &SVector<f64, DOF>) -> SMatrix<f64, DOF, DOF>;
    /// Inverse of the right Jacobian: `Log(Exp(ξ) · Exp(δ)) ≈ ξ + J_r⁻¹(ξ) δ`.
    fn right_jacobian_inverse(xi: &SVector<f64, DOF>) -> SMatrix<f64, DOF, DOF>;

    /// Left Jacobian of `exp`: `Exp(ξ + δ) ≈ Exp(J_l(ξ) δ) · Exp(ξ)`; equals `J_r(−ξ)`.
    fn left_jacobian(xi: &SVector<f64, DOF>) -> SMatrix<f64, DOF, DOF> {
        Self::right_jacobian(&-xi)
    }
    /// Inverse of the left Jacobian; equals `J_r⁻¹(−ξ)`.
    fn left_jacobian_inverse(xi: &SVector<f64, DOF>) -> SMatrix<f64, DOF, DOF> {
        Self::right_jacobian_inverse(&-xi)
    }

    /// Right retraction; the default is the group chart `self · Exp(δ)`.
    ///
    /// `retract` and [`LieGroup::local`] are a chart pair (`self.retract(&self.local(other))
    /// == other`). A group may override both with another chart that agrees with the group
    /// chart to first order (so every Jacobian here holds for either); [`NavState`] does, with
    /// GTSAM's component-wise chart.
    fn retract(&self, delta: &SVector<f64, DOF>) -> Self {
        self.compose(&Self::exp(delta))
    }
    /// Local coordinates of `other` around `self`, the inverse of [`LieGroup::retract`]; the
    /// default is `Log(self⁻¹ · other)`.
    fn local(&self, other: &Self) -> SVector<f64, DOF> {
        self.between(other).log()
    }
    /// Relative element `self⁻¹ · other` (for poses named `world_from_a`, `world_from_b`, this
    /// is `a_from_b`).
    fn between(&self, other: &Self) -> Self {
        self.inverse().compose(other)
    }
    /// Geodesic interpolation `self · Exp(s · Log(self⁻¹ · other))`; `s = 0` gives `self`,
    /// `s = 1` gives `other`; `s` outside `[0, 1]` extrapolates along the same geodesic.
    fn interpolate(&self, other: &Self, s: f64) -> Self {
        self.compose(&Self::exp(&(self.between(other).log() * s)))
    }

    /// Composition with the Jacobians of `self · other` with respect to (right perturbations
    /// of) `self` and `other`: `(Ad(other⁻¹), I)`.
    fn compose_with_jacobians(
        &self,
        other: &Self,
    ) -> (Self, SMatrix<f64, DOF, DOF>, SMatrix<f64, DOF, DOF>) {
        (self.compose(other), other.inverse().adjoint(), SMatrix::identity())
    }
    /// Inverse with its Jacobian `−Ad(self)`.
    fn inverse_with_jacobian(&self) -> (Self, SMatrix<f64, DOF, DOF>) {
        (self.inverse(), -self.adjoint())
    }
    /// `self⁻¹ · other` with the Jacobians with respect to `self` and `other`:
    /// `(−Ad(other⁻¹ · self), I)`.
    fn between_with_jacobians(
        &self,
        other: &Self,
    ) -> (Self, SMatrix<f64, DOF, DOF>, SMatrix<f64, DOF, DOF>) {
        let d = self.between(other);
        let j_self = -d.inverse().adjoint();
        (d, j_self, SMatrix::identity())
    }
    /// `Log(self⁻¹ · other)` with the Jacobians with respect to `self` and `other`:
    /// `(−J_r⁻¹(e) · Ad(d⁻¹), J_r⁻¹(e))` with `d = self⁻¹ · other`, `e = Log(d)`.
    ///
    /// This is the residual of a between factor: `Log(Z⁻¹ X_i⁻¹ X_j)` is
    /// `(X_i · Z).log_between_with_jacobians(X_j)`, whose first Jacobian is then multiplied by
    /// `Ad(Z⁻¹)` (the Jacobian of `X_i · Z` with respect to `X_i`).
    fn log_between_with_jacobians(
        &self,
        other: &Self,
    ) -> (SVector<f64, DOF>, SMatrix<f64, DOF, DOF>, SMatrix<f64, DOF, DOF>) {
        let d = self.between(other);
        let e = d.log();
        let jr_inv = Self::right_jacobian_inverse(&e);
        let j_self = -(jr_inv * d.inverse().adjoint());
        (e, j_self, jr_inv)
    }
}
