//! The branch points of the SO(3)/SE(3)/SE(2) maps (theory.md §A.2), checked against exact
//! closed forms at θ = 0, 10⁻⁹ and π − 10⁻⁹, at exactly π, and the Jacobians of the group
//! actions against finite differences.

use core::f64::consts::PI;

use nalgebra::{DMatrix, Matrix3, Point2, Point3, SMatrix, Vector1, Vector2, Vector3, Vector6};
use proptest::prelude::*;
use slam_core::lie::{LieGroup, NavState, Se2, Se3, So2, So3, hat, vee};
use slam_testkit::strategies as st;
use slam_testkit::{compare_jacobians, numerical_jacobian};

fn dm<const R: usize, const C: usize>(m: &SMatrix<f64, R, C>) -> DMatrix<f64> {
    DMatrix::from_column_slice(R, C, m.as_slice())
}

/// Rotation about a unit axis by θ, written out (Rodrigues with exact sin/cos), independent of
/// the code under test.
fn rodrigues(axis: &Vector3<f64>, theta: f64) -> Matrix3<f64> {
    let k = hat(axis);
    Matrix3::identity() + k * theta.sin() + k * k * (1.0 - theta.cos())
}

const AXES: [[f64; 3]; 5] =
    [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.6, -0.48, 0.64], [-0.36, 0.48, 0.8]];

#[test]
fn so3_exp_and_log_are_exact_at_the_branch_points() {
    for axis in AXES.map(|a| Vector3::from(a).normalize()) {
        for theta in [
            0.0,
            1e-12,
            1e-9,
            1e-6,
            1e-3,
            0.4999,
            0.5,
            1.0,
            2.0,
            2.0943,
            2.0945,
            3.0,
            PI - 1e-6,
            PI - 1e-9,
            PI - 1e-12,
        ] {
            let phi = axis * theta;
            let r = So3::exp(&phi);
            let exact = rodrigues(&axis, theta);
            assert!(
                (r.matrix() - exact).amax() < 1e-15,
                "exp at θ={theta}: {}",
                r.matrix() - exact
            );
            let back = So3::from_matrix_unchecked(exact).log();
            assert!((back - phi).norm() < 1e-12, "log at θ={theta}: {back} vs {phi}");
            // At tiny angles the series keep the *relative* error at round-off.
            if theta > 0.0 && theta <= 1e-6 {
                let rel = (back - phi).norm() / theta;
                assert!(rel <= 4.0 * f64::EPSILON, "relative error {rel:e} at θ={theta}");
            }
        }
    }
}

#[test]
fn so3_log_at_exactly_pi_returns_a_valid_logarithm() {
    let cases = [
        Matrix3::from_diagonal(&Vector3::new(1.0, -1.0, -1.0)),
        Matrix3::from_diagonal(&Vector3::new(-1.0, 1.0, -1.0)),
        Matrix3::from_diagonal(&Vector3::new(-1.0, -1.0, 1.0)),
        rodrigues(&Vector3::new(0.6, -0.48, 0.64), PI),
        rodrigues(&Vector3::new(1.0, 1.0, 1.0).normalize(), PI),
    ];
    for m in cases {
        let phi = So3::from_matrix_unchecked(m).log();
        assert!((phi.norm() - PI).abs() < 1e-15, "|φ| = {}", phi.norm());
        assert!((So3::exp(&phi).matrix() - m).amax() < 1e-15, "{phi}");
    }
}

#[test]
fn so3_jacobians_have_the_exact_limits() {
    let z = Vector3::zeros();
    assert_eq!(So3::right_jacobian(&z), Matrix3::identity());
    assert_eq!(So3::right_jacobian_inverse(&z), Matrix3::identity());
    // At θ = π about z: J_r⁻¹ = I + ½φ^ + (1/π²)(φ^)² exactly.
    let phi = Vector3::new(0.0, 0.0, PI);
    let w = hat(&phi);
    let expected = Matrix3::identity() + w * 0.5 + w * w / (PI * PI);
    assert!((So3::right_jacobian_inverse(&phi) - expected).amax() < 1e-15);
    // Closed form of J_r at θ = 1e-9 agrees with the series to round-off.
    let phi = Vector3::new(1e-9, -2e-9, 0.5e-9);
    let w = hat(&phi);
    let expected = Matrix3::identity() - w * 0.5 + w * w / 6.0;
    assert!((So3::right_jacobian(&phi) - expected).amax() < 1e-18);
}

#[test]
fn hat_and_vee_are_inverse() {
    let v = Vector3::new(0.3, -1.2, 2.5);
    assert_eq!(vee(&hat(&v)), v);
    assert_eq!(hat(&v) * Vector3::new(1.0, 2.0, 3.0), v.cross(&Vector3::new(1.0, 2.0, 3.0)));
}

#[test]
fn se3_exp_of_a_pure_rotation_and_a_screw() {
    // Pure translation: Exp([0; v]) = (I, v).
    let t = Se3::exp(&Vector6::new(0.0, 0.0, 0.0, 1.0, -2.0, 3.0));
    assert_eq!(*t.rotation().matrix(), Matrix3::identity());
    assert_eq!(*t.translation(), Vector3::new(1.0, -2.0, 3.0));
    // Screw about z by θ with forward speed v: a helix, t = (v sinθ/θ, v(1−cosθ)/θ, v_z).
    for theta in [1e-9, 0.3, PI - 1e-9] {
        let (v, vz) = (2.0, 0.7);
        let p = Se3::exp(&Vector6::new(0.0, 0.0, theta, v, 0.0, vz));
        // 1 − cos θ written as 2 sin²(θ/2), exact at tiny θ.
        let one_minus_cos = 2.0 * (0.5 * theta).sin().powi(2);
        let expected = Vector3::new(v * theta.sin() / theta, v * one_minus_cos / theta, vz);
        assert!((p.translation() - expected).norm() < 1e-14, "θ={theta}");
        let back = p.log();
        assert!(
            (back - Vector6::new(0.0, 0.0, theta, v, 0.0, vz)).norm() < 1e-12,
            "θ={theta}: {back}"
        );
    }
}

#[test]
fn se2_log_matches_gtsam_4_3() {
    // theory.md §E.1: GTSAM 4.3 Pose2.Logmap(Pose2(1, 0.5, 1.2)) = (1.17702, -0.16149, 1.2).
    let xi = Se2::new(1.0, 0.5, 1.2).log();
    assert!((xi - Vector3::new(1.17702, -0.16149, 1.2)).amax() < 5e-6, "{xi}");
}

#[test]
fn se2_and_so2_at_the_branch_points() {
    for theta in [0.0, 1e-12, 1e-9, 0.5, 3.0, PI - 1e-9, -(PI - 1e-9)] {
        let r = So2::exp(&Vector1::new(theta));
        assert!((r.log().x - theta).abs() < 1e-15);
        let xi = Vector3::new(0.4, -1.1, theta);
        let back = Se2::exp(&xi).log();
        assert!((back - xi).norm() < 1e-12, "θ={theta}: {back}");
    }
    // The angle wraps into (−π, π].
    assert!((So2::from_angle(3.0 * PI / 2.0).angle_rad() + PI / 2.0).abs() < 1e-15);
}

#[test]
fn navstate_retract_is_gtsam_component_wise() {
    let x = NavState::new(So3::rz(0.7), Vector3::new(1.0, 2.0, 3.0), Vector3::new(0.5, 0.0, -1.0));
    let mut d = slam_core::lie::NavTangent::zeros();
    d[2] = 0.1;
    d[3] = 1.0;
    d[7] = 2.0;
    let y = x.retract(&d);
    assert!((y.rotation.matrix() - So3::rz(0.8).matrix()).amax() < 1e-15);
    assert!(
        (y.position - (x.position + So3::rz(0.7).act(&Vector3::new(1.0, 0.0, 0.0)))).norm() < 1e-15
    );
    assert!(
        (y.velocity - (x.velocity + So3::rz(0.7).act(&Vector3::new(0.0, 2.0, 0.0)))).norm() < 1e-15
    );
    assert!((x.local(&y) - d).norm() < 1e-15);
}

proptest! {
    #![proptest_config(slam_testkit::proptest_config(256))]

    /// `exp(log(R)) == R` over the whole rotation range, near π included.
    #[test]
    fn so3_exp_log_round_trip_over_the_whole_range(axis in st::unit_vector3(), theta in st::rotation_angle()) {
        let m = rodrigues(&axis, theta);
        let back = So3::exp(&So3::from_matrix_unchecked(m).log());
        prop_assert!((back.matrix() - m).amax() < 2e-15, "θ={}", theta);
    }

    #[test]
    fn so3_action_jacobians(r in st::so3(), p in st::vector3(10.0)) {
        let (_, jr, jp) = r.act_with_jacobians(&p);
        let nr = numerical_jacobian(|d: &Vector3<f64>| r.retract(d).act(&p), &Vector3::zeros(), 1e-6);
        let np = numerical_jacobian(|q: &Vector3<f64>| r.act(q), &p, 1e-6);
        compare_jacobians("∂Rp/∂R", &dm(&jr), &dm(&nr), 1e-7).map_err(|m| TestCaseError::fail(m.to_string()))?;
        compare_jacobians("∂Rp/∂p", &dm(&jp), &dm(&np), 1e-7).map_err(|m| TestCaseError::fail(m.to_string()))?;
        let (_, jr, jp) = r.inverse_act_with_jacobians(&p);
        let nr = numerical_jacobian(|d: &Vector3<f64>| r.retract(d).inverse_act(&p), &Vector3::zeros(), 1e-6);
        let np = numerical_jacobian(|q: &Vector3<f64>| r.inverse_act(q), &p, 1e-6);
        compare_jacobians("∂Rᵀp/∂R", &dm(&jr), &dm(&nr), 1e-7).map_err(|m| TestCaseError::fail(m.to_string()))?;
        compare_jacobians("∂Rᵀp/∂p", &dm(&jp), &dm(&np), 1e-7).map_err(|m| TestCaseError::fail(m.to_string()))?;
    }

    #[test]
    fn se3_action_jacobians(t in st::se3(10.0), p in st::vector3(10.0)) {
        let pt = Point3::from(p);
        let (_, jt, jp) = t.transform_point_with_jacobians(&pt);
        let nt = numerical_jacobian(|d: &Vector6<f64>| t.retract(d).transform_point(&pt).coords, &Vector6::zeros(), 1e-6);
        let np = numerical_jacobian(|q: &Vector3<f64>| t.transform_point(&Point3::from(*q)).coords, &p, 1e-6);
        compare_jacobians("∂Tp/∂T", &dm(&jt), &dm(&nt), 1e-7).map_err(|m| TestCaseError::fail(m.to_string()))?;
        compare_jacobians("∂Tp/∂p", &dm(&jp), &dm(&np), 1e-7).map_err(|m| TestCaseError::fail(m.to_string()))?;
        let (_, jt, jp) = t.inverse_transform_point_with_jacobians(&pt);
        let nt = numerical_jacobian(|d: &Vector6<f64>| t.retract(d).inverse_transform_point(&pt).coords, &Vector6::zeros(), 1e-6);
        let np = numerical_jacobian(|q: &Vector3<f64>| t.inverse_transform_point(&Point3::from(*q)).coords, &p, 1e-6);
        compare_jacobians("∂T⁻¹p/∂T", &dm(&jt), &dm(&nt), 1e-7).map_err(|m| TestCaseError::fail(m.to_string()))?;
        compare_jacobians("∂T⁻¹p/∂p", &dm(&jp), &dm(&np), 1e-7).map_err(|m| TestCaseError::fail(m.to_string()))?;
    }

    #[test]
    fn se2_action_jacobians(t in st::se2(10.0), p in st::vector2(10.0)) {
        let pt = Point2::from(p);
        let (_, jt, jp) = t.transform_point_with_jacobians(&pt);
        let nt = numerical_jacobian(|d: &Vector3<f64>| t.retract(d).transform_point(&pt).coords, &Vector3::zeros(), 1e-6);
        let np = numerical_jacobian(|q: &Vector2<f64>| t.transform_point(&Point2::from(*q)).coords, &p, 1e-6);
        compare_jacobians("∂Tp/∂T", &dm(&jt), &dm(&nt), 1e-7).map_err(|m| TestCaseError::fail(m.to_string()))?;
        compare_jacobians("∂Tp/∂p", &dm(&jp), &dm(&np), 1e-7).map_err(|m| TestCaseError::fail(m.to_string()))?;
        let (_, jt, jp) = t.inverse_transform_point_with_jacobians(&pt);
        let nt = numerical_jacobian(|d: &Vector3<f64>| t.retract(d).inverse_transform_point(&pt).coords, &Vector3::zeros(), 1e-6);
        let np = numerical_jacobian(|q: &Vector2<f64>| t.inverse_transform_point(&Point2::from(*q)).coords, &p, 1e-6);
        compare_jacobians("∂T⁻¹p/∂T", &dm(&jt), &dm(&nt), 1e-7).map_err(|m| TestCaseError::fail(m.to_string()))?;
        compare_jacobians("∂T⁻¹p/∂p", &dm(&jp), &dm(&np), 1e-7).map_err(|m| TestCaseError::fail(m.to_string()))?;
    }

    /// Conversions to and from nalgebra types and quaternions round-trip.
    #[test]
    fn conversions_round_trip(t in st::se3(10.0)) {
        let back = Se3::from_isometry(&t.to_isometry());
        prop_assert!(t.between(&back).log().norm() < 1e-14);
        let q = t.rotation().to_quaternion();
        let r = So3::from_quaternion_wxyz(q.w, q.i, q.j, q.k).expect("unit quaternion");
        prop_assert!((r.matrix() - t.rotation().matrix()).amax() < 1e-15);
        let m = t.to_matrix();
        prop_assert!((m.fixed_view::<3, 1>(0, 3) - t.translation()).norm() == 0.0);
    }
}

#[test]
fn rotation_constructors_validate() {
    use slam_core::LieError;
    assert!(matches!(
        So3::from_matrix(Matrix3::identity() * 2.0, 1e-9),
        Err(LieError::NotARotation { .. })
    ));
    assert!(matches!(
        So3::from_matrix(-Matrix3::identity(), 1e-9),
        Err(LieError::NotARotation { .. })
    ));
    let mut m = Matrix3::identity();
    m[(0, 1)] = f64::NAN;
    assert!(matches!(So3::from_matrix(m, 1e-9), Err(LieError::NonFinite { .. })));
    assert!(So3::from_matrix(*So3::rx(0.3).matrix(), 1e-12).is_ok());
    assert!(matches!(
        So3::from_quaternion_wxyz(0.0, 0.0, 0.0, 0.0),
        Err(LieError::BadQuaternion { .. })
    ));
    // Orthonormalisation projects a perturbed rotation back onto SO(3).
    let noisy = So3::rz(0.4).matrix() + Matrix3::from_element(1e-6);
    let r = So3::from_matrix_orthonormalized(&noisy).expect("finite");
    assert!((r.matrix().transpose() * r.matrix() - Matrix3::identity()).amax() < 1e-15);
    assert!(r.matrix().determinant() > 0.0);
    assert!(So2::from_cos_sin(0.0, 0.0).is_err());
    assert!(So2::from_cos_sin(f64::INFINITY, 0.0).is_err());
}

proptest! {
    #![proptest_config(slam_testkit::proptest_config(128))]

    /// `Exp` equals the matrix exponential of the hat matrix (nalgebra's Padé `expm`, an
    /// independent implementation), and `Ad(Exp ξ) = expm(ad_ξ)`.
    #[test]
    fn exp_is_the_matrix_exponential(xi in st::twist3(3.0), zeta in st::twist2(3.0)) {
        let m = Se3::hat(&xi);
        prop_assert_eq!(Se3::vee(&m), xi);
        let e = Se3::exp(&xi).to_matrix();
        prop_assert!((m.exp() - e).amax() < 1e-12 * (1.0 + xi.norm()), "{}", m.exp() - e);
        let ad = Se3::exp(&xi).adjoint();
        prop_assert!((Se3::ad(&xi).exp() - ad).amax() < 1e-11 * (1.0 + xi.norm() * xi.norm()));
        let w = xi.fixed_rows::<3>(0).into_owned();
        prop_assert!((hat(&w).exp() - So3::exp(&w).matrix()).amax() < 1e-13);
        let m2 = Se2::hat(&zeta);
        prop_assert_eq!(Se2::vee(&m2), zeta);
        prop_assert!((m2.exp() - Se2::exp(&zeta).to_matrix()).amax() < 1e-12 * (1.0 + zeta.norm()));
        prop_assert!((Se2::ad(&zeta).exp() - Se2::exp(&zeta).adjoint()).amax() < 1e-11 * (1.0 + zeta.norm() * zeta.norm()));
    }
}
