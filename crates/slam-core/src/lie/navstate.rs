//! The SE₂(3) navigation state `(R, p, v)`: attitude, position and velocity of a body in the
//! world, with tangent `[δθ, δp, δv]` (GTSAM's `NavState` order).

use nalgebra::{Matrix3, SMatrix, SVector, Vector3};

use super::se3::se3_q;
use super::so3::hat;
use super::{LieGroup, Se3, So3};

/// 9-vector tangent `[δθ; δp; δv]`.
pub type NavTangent = SVector<f64, 9>;
/// 9×9 matrix on the navigation-state tangent space.
pub type NavMatrix = SMatrix<f64, 9, 9>;

/// Attitude `R = world_from_body`, position `p` and velocity `v` of the body, both in the world.
///
/// As a group (SE₂(3)): `(R₁, p₁, v₁)·(R₂, p₂, v₂) = (R₁R₂, p₁ + R₁p₂, v₁ + R₁v₂)`, with
/// `Exp([φ; ρ; ν]) = (Exp φ, J_l(φ) ρ, J_l(φ) ν)` (GTSAM's `NavState::Expmap`).
///
/// As a manifold its chart is GTSAM's **component-wise** `retract`/`local`:
/// `(R, p, v) ⊕ [δθ; δp; δv] = (R Exp(δθ), p + R δp, v + R δv)`. It agrees with the group chart
/// to first order, so every Jacobian of [`LieGroup`] holds for it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NavState {
    /// Attitude, `world_from_body`.
    pub rotation: So3,
    /// Position of the body origin in the world (m).
    pub position: Vector3<f64>,
    /// Velocity of the body origin in the world (m/s).
    pub velocity: Vector3<f64>,
}

fn split(xi: &NavTangent) -> (Vector3<f64>, Vector3<f64>, Vector3<f64>) {
    (
        xi.fixed_rows::<3>(0).into_owned(),
        xi.fixed_rows::<3>(3).into_owned(),
        xi.fixed_rows::<3>(6).into_owned(),
    )
}

fn join(a: &Vector3<f64>, b: &Vector3<f64>, c: &Vector3<f64>) -> NavTangent {
    let mut x = NavTangent::zeros();
    x.fixed_rows_mut::<3>(0).copy_from(a);
    x.fixed_rows_mut::<3>(3).copy_from(b);
    x.fixed_rows_mut::<3>(6).copy_from(c);
    x
}

/// `[[A, 0, 0], [B, A, 0], [C, 0, A]]`.
fn lower(a: &Matrix3<f64>, b: &Matrix3<f64>, c: &Matrix3<f64>) -> NavMatrix {
    let mut m = NavMatrix::zeros();
    for k in 0..3 {
        m.fixed_view_mut::<3, 3>(3 * k, 3 * k).copy_from(a);
    }
    m.fixed_view_mut::<3, 3>(3, 0).copy_from(b);
    m.fixed_view_mut::<3, 3>(6, 0).copy_from(c);
    m
}

impl NavState {
    /// From its parts.
    pub fn new(rotation: So3, position: Vector3<f64>, velocity: Vector3<f64>) -> Self {
        Self { rotation, position, velocity }
    }
    /// The pose part `(R, p)`.
    pub fn pose(&self) -> Se3 {
        Se3::new(self.rotation, self.position)
    }
    /// Velocity in the body frame, `Rᵀ v`.
    pub fn body_velocity(&self) -> Vector3<f64> {
        self.rotation.inverse_act(&self.velocity)
    }
}

impl LieGroup<9> for NavState {
    fn identity() -> Self {
        Self { rotation: So3::identity(), position: Vector3::zeros(), velocity: Vector3::zeros() }
    }
    fn compose(&self, other: &Self) -> Self {
        Self {
            rotation: self.rotation.compose(&other.rotation),
            position: self.position + self.rotation.act(&other.position),
            velocity: self.velocity + self.rotation.act(&other.velocity),
        }
    }
    fn inverse(&self) -> Self {
        let r = self.rotation.inverse();
        Self { rotation: r, position: -r.act(&self.position), velocity: -r.act(&self.velocity) }
    }
    fn exp(xi: &NavTangent) -> Self {
        let (phi, rho, nu) = split(xi);
        let jl = So3::left_jacobian(&phi);
        Self { rotation: So3::exp(&phi), position: jl * rho, velocity: jl * nu }
    }
    fn log(&self) -> NavTangent {
        let phi = self.rotation.log();
        let jl_inv = So3::left_jacobian_inverse(&phi);
        join(&phi, &(jl_inv * self.position), &(jl_inv * self.velocity))
    }
    /// `[[R, 0, 0], [p^ R, R, 0], [v^ R, 0, R]]`.
    fn adjoint(&self) -> NavMatrix {
        let r = self.rotation.matrix();
        lower(r, &(hat(&self.position) * r), &(hat(&self.velocity) * r))
    }
    fn right_jacobian(xi: &NavTangent) -> NavMatrix {
        Self::left_jacobian(&-xi)
    }
    fn right_jacobian_inverse(xi: &NavTangent) -> NavMatrix {
        Self::left_jacobian_inverse(&-xi)
    }
    /// `[[J_l(φ), 0, 0], [Q(φ, ρ), J_l(φ), 0], [Q(φ, ν), 0, J_l(φ)]]`.
    fn left_jacobian(xi: &NavTangent) -> NavMatrix {
        let (phi, rho, nu) = split(xi);
        lower(&So3::left_jacobian(&phi), &se3_q(&phi, &rho), &se3_q(&phi, &nu))
    }
    fn left_jacobian_inverse(xi: &NavTangent) -> NavMatrix {
        let (phi, rho, nu) = split(xi);
        let ji = So3::left_jacobian_inverse(&phi);
        lower(&ji, &(-ji * se3_q(&phi, &rho) * ji), &(-ji * se3_q(&phi, &nu) * ji))
    }

    /// GTSAM's `NavState::retract`: `(R Exp(δθ), p + R δp, v + R δv)`.
    fn retract(&self, delta: &NavTangent) -> Self {
        let (dth, dp, dv) = split(delta);
        Self {
            rotation: self.rotation.compose(&So3::exp(&dth)),
            position: self.position + self.rotation.act(&dp),
            velocity: self.velocity + self.rotation.act(&dv),
        }
    }
    /// GTSAM's `NavState::localCoordinates`: `[Log(R₁ᵀR₂); R₁ᵀ(p₂ − p₁); R₁ᵀ(v₂ − v₁)]`.
    fn local(&self, other: &Self) -> NavTangent {
        join(
            &self.rotation.between(&other.rotation).log(),
            &self.rotation.inverse_act(&(other.position - self.position)),
            &self.rotation.inverse_act(&(other.velocity - self.velocity)),
        )
    }
}
