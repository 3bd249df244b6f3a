//! The scenarios' derivatives are consistent (velocity is the derivative of position, the body
//! rate is that of the attitude, acceleration that of velocity), and the finite-difference
//! helpers agree with known Jacobians and catch wrong ones.

use nalgebra::{DMatrix, Vector3};
use slam_core::lie::{LieGroup, Se3, So3};
use slam_testkit::{
    AcceleratingScenario, ConstantTwistScenario, Scenario, SinusoidScenario, compare_jacobians,
    numerical_jacobian_manifold, rng,
};

fn check_consistent(s: &dyn Scenario, name: &str) {
    let h = 1e-5;
    for t in [0.0, 0.37, 1.0, 2.5, 7.9] {
        let p = |t: f64| *s.pose(t).translation();
        let v_fd = (p(t + h) - p(t - h)) / (2.0 * h);
        assert!((v_fd - s.velocity_world(t)).norm() < 1e-7, "{name} velocity at {t}");
        let a_fd = (s.velocity_world(t + h) - s.velocity_world(t - h)) / (2.0 * h);
        assert!((a_fd - s.accel_world(t)).norm() < 1e-7, "{name} acceleration at {t}");
        // ω_b = Log(R(t−h)ᵀ R(t+h)) / 2h to second order.
        let r = |t: f64| *s.pose(t).rotation();
        let w_fd = r(t - h).between(&r(t + h)).log() / (2.0 * h);
        assert!(
            (w_fd - s.omega_body(t)).norm() < 1e-7,
            "{name} body rate at {t}: {w_fd} vs {}",
            s.omega_body(t)
        );
    }
}

#[test]
fn scenario_derivatives_are_consistent() {
    check_consistent(
        &ConstantTwistScenario {
            omega_body: Vector3::new(0.1, -0.2, 0.5),
            v_body: Vector3::new(2.0, 0.1, 0.3),
            start: Se3::new(So3::rx(0.2), Vector3::new(1.0, 2.0, 3.0)),
        },
        "constant twist",
    );
    check_consistent(
        &AcceleratingScenario {
            rotation0: So3::ry(0.3),
            position0: Vector3::new(0.0, 1.0, 0.0),
            velocity0: Vector3::new(1.0, 0.0, 0.0),
            accel_world: Vector3::new(0.1, 0.2, -0.05),
            omega_body: Vector3::new(0.0, 0.3, 0.1),
        },
        "accelerating",
    );
    check_consistent(&SinusoidScenario::lively(), "sinusoid");
}

#[test]
fn an_imu_at_rest_reads_plus_g() {
    let s = AcceleratingScenario {
        rotation0: So3::identity(),
        position0: Vector3::zeros(),
        velocity0: Vector3::zeros(),
        accel_world: Vector3::zeros(),
        omega_body: Vector3::zeros(),
    };
    let g = Vector3::new(0.0, 0.0, -9.81);
    let sample = s.imu_sample(slam_core::Timestamp::from_nanos(1_000), 0.5, &g);
    assert_eq!(sample.accel_m_s2, Vector3::new(0.0, 0.0, 9.81));
    assert_eq!(sample.t.as_nanos(), 500_001_000);
}

#[test]
fn manifold_fd_recovers_a_known_jacobian_and_a_wrong_one_is_reported() {
    // ∂(a⁻¹)/∂a = −Ad(a).
    let a = Se3::exp(&nalgebra::Vector6::new(0.3, -0.2, 1.1, 1.0, 2.0, -0.5));
    let num = numerical_jacobian_manifold(|x: &Se3| x.inverse(), &a, 1e-6);
    let ad = a.adjoint();
    let exact = DMatrix::from_column_slice(6, 6, (-ad).as_slice());
    compare_jacobians("inverse", &exact, &num, 1e-7).expect("matches");
    let wrong = DMatrix::from_column_slice(6, 6, ad.as_slice());
    let err = compare_jacobians("inverse", &wrong, &num, 1e-7).expect_err("must be caught");
    assert!(err.to_string().starts_with("inverse: entry"), "{err}");
    let err = compare_jacobians("shape", &DMatrix::zeros(2, 2), &num, 1e-7).expect_err("shape");
    assert_eq!(err.row, usize::MAX);
}

#[test]
fn rng_is_seeded() {
    use rand::RngCore;
    let (mut a, mut b, mut c) = (rng(7), rng(7), rng(8));
    let (x, y, z) = (a.next_u64(), b.next_u64(), c.next_u64());
    assert_eq!(x, y);
    assert_ne!(x, z);
}
