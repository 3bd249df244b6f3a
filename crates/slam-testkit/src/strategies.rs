//! proptest strategies for geometry, with bounded, finite values only.
//!
//! Rotations are drawn from three regimes so that every test visits the branch points of the
//! maps: generic angles in `[0, π]`, tiny angles `10⁻¹²…10⁻³`, and angles within `10⁻⁶` of π.

use core::f64::consts::PI;

use nalgebra::{Vector2, Vector3, Vector6};
use proptest::prelude::*;
use slam_core::{ImuBias, LieGroup, NavState, Se2, Se3, So2, So3};

/// A unit vector, uniform enough for tests (normalised cube sample, kept away from 0).
pub fn unit_vector3() -> impl Strategy<Value = Vector3<f64>> {
    (-1.0..1.0f64, -1.0..1.0f64, -1.0..1.0f64)
        .prop_filter("away from zero", |(x, y, z)| x * x + y * y + z * z > 1e-4)
        .prop_map(|(x, y, z)| Vector3::new(x, y, z).normalize())
}

/// A vector with components in `[−bound, bound]`.
pub fn vector3(bound: f64) -> impl Strategy<Value = Vector3<f64>> {
    (-bound..=bound, -bound..=bound, -bound..=bound).prop_map(|(x, y, z)| Vector3::new(x, y, z))
}

/// A vector with components in `[−bound, bound]`.
pub fn vector2(bound: f64) -> impl Strategy<Value = Vector2<f64>> {
    (-bound..=bound, -bound..=bound).prop_map(|(x, y)| Vector2::new(x, y))
}

/// A rotation angle in `[0, π]` from the three regimes (generic, tiny, near π).
pub fn rotation_angle() -> impl Strategy<Value = f64> {
    prop_oneof![
        4 => 0.0..=PI,
        1 => (-12.0..-3.0f64).prop_map(|e| 10f64.powf(e)),
        1 => (-12.0..-6.0f64).prop_map(|e| PI - 10f64.powf(e)),
    ]
}

/// A rotation vector with angle in `[0, π]` (the principal range of `log`).
pub fn rotation_vector() -> impl Strategy<Value = Vector3<f64>> {
    (unit_vector3(), rotation_angle()).prop_map(|(axis, angle)| axis * angle)
}

/// A rotation.
pub fn so3() -> impl Strategy<Value = So3> {
    rotation_vector().prop_map(|w| So3::exp(&w))
}

/// A planar rotation with angle in `(−π, π]`, including tiny and near-π angles.
pub fn so2() -> impl Strategy<Value = So2> {
    (rotation_angle(), any::<bool>()).prop_map(|(a, neg)| So2::from_angle(if neg { -a } else { a }))
}

/// A rigid motion with translation components in `[−max_translation_m, max_translation_m]`.
pub fn se3(max_translation_m: f64) -> impl Strategy<Value = Se3> {
    (so3(), vector3(max_translation_m)).prop_map(|(r, t)| Se3::new(r, t))
}

/// A planar rigid motion.
pub fn se2(max_translation_m: f64) -> impl Strategy<Value = Se2> {
    (so2(), vector2(max_translation_m)).prop_map(|(r, t)| Se2::from_parts(r, t))
}

/// An SE(3) tangent vector `[ω; v]` with `‖ω‖ ≤ π` and `|vᵢ| ≤ max_v`.
pub fn twist3(max_v: f64) -> impl Strategy<Value = Vector6<f64>> {
    (rotation_vector(), vector3(max_v))
        .prop_map(|(w, v)| Vector6::new(w.x, w.y, w.z, v.x, v.y, v.z))
}

/// An SE(2) tangent vector `[v_x, v_y, ω]` with `|ω| ≤ π`.
pub fn twist2(max_v: f64) -> impl Strategy<Value = Vector3<f64>> {
    (vector2(max_v), rotation_angle(), any::<bool>())
        .prop_map(|(v, w, neg)| Vector3::new(v.x, v.y, if neg { -w } else { w }))
}

/// A navigation state with position components up to `max_p_m` and velocity up to `max_v_m_s`.
pub fn navstate(max_p_m: f64, max_v_m_s: f64) -> impl Strategy<Value = NavState> {
    (so3(), vector3(max_p_m), vector3(max_v_m_s)).prop_map(|(r, p, v)| NavState::new(r, p, v))
}

/// A 9-vector `[δθ; δp; δv]` with `‖δθ‖ ≤ π`.
pub fn nav_tangent(max: f64) -> impl Strategy<Value = slam_core::lie::NavTangent> {
    (rotation_vector(), vector3(max), vector3(max)).prop_map(|(a, b, c)| {
        let mut x = slam_core::lie::NavTangent::zeros();
        x.fixed_rows_mut::<3>(0).copy_from(&a);
        x.fixed_rows_mut::<3>(3).copy_from(&b);
        x.fixed_rows_mut::<3>(6).copy_from(&c);
        x
    })
}

/// IMU biases of typical MEMS size: `|b_a| ≤ max_acc`, `|b_g| ≤ max_gyro`.
pub fn imu_bias(max_acc_m_s2: f64, max_gyro_rad_s: f64) -> impl Strategy<Value = ImuBias> {
    (vector3(max_acc_m_s2), vector3(max_gyro_rad_s)).prop_map(|(a, g)| ImuBias::new(a, g))
}
