//! The nonlinear models' Jacobians against central differences (coordinated turn, including
//! turn rates near 0, and the range-bearing sensor), and the unscented update agreeing with the
//! Kalman update on a linear model.

use proptest::prelude::*;
use proptest::test_runner::{FileFailurePersistence, RngSeed};
use rfs_cbmember::nalgebra::{SVector, Vector2, Vector4};
use rfs_cbmember::{
    CoordinatedTurn, GaussianUpdate, GmCbmember, GmConfig, LinearExample, MeasurementModel,
    MotionModel, RangeBearing, UnscentedParams, wrap_angle,
};
use slam_core::Timestamp;
use slam_testkit::numerical_jacobian;

fn config(cases: u32) -> ProptestConfig {
    ProptestConfig {
        cases,
        rng_seed: RngSeed::Fixed(0x007e_5715),
        failure_persistence: Some(Box::new(FileFailurePersistence::Direct(
            "tests/proptest-regressions/models.txt",
        ))),
        ..ProptestConfig::default()
    }
}

proptest! {
    #![proptest_config(config(200))]

    #[test]
    fn coordinated_turn_jacobian_matches_finite_differences(
        px in -2000.0..2000.0f64, vx in -40.0..40.0f64, py in -2000.0..2000.0f64, vy in -40.0..40.0f64,
        w in prop_oneof![-0.2..0.2f64, -1e-5..1e-5f64], dt in 0.1..2.0f64,
    ) {
        let m = CoordinatedTurn { sigma_vel_m_s2: 5.0, sigma_turn_rad_s2: 0.01 };
        let x = SVector::<f64, 5>::new(px, vx, py, vy, w);
        let analytic = m.jacobian(&x, dt);
        let numerical = numerical_jacobian(|x| m.transition(x, dt), &x, 1e-6);
        for (a, n) in analytic.iter().zip(numerical.iter()) {
            prop_assert!((a - n).abs() <= 1e-5 * (1.0 + n.abs()), "{analytic} vs {numerical}");
        }
    }

    #[test]
    fn range_bearing_jacobian_matches_finite_differences(px in -2000.0..2000.0f64, py in 10.0..2000.0f64) {
        let m = RangeBearing { sigma_bearing_rad: 0.03, sigma_range_m: 10.0 };
        let x = SVector::<f64, 5>::new(px, 1.0, py, -2.0, 0.01);
        let analytic = MeasurementModel::<5, 2>::jacobian(&m, &x);
        let numerical = numerical_jacobian(|x| MeasurementModel::<5, 2>::predict(&m, x), &x, 1e-4);
        for (a, n) in analytic.iter().zip(numerical.iter()) {
            prop_assert!((a - n).abs() <= 1e-6 * (1.0 + n.abs()), "{analytic} vs {numerical}");
        }
        // Bearing from the y axis, first.
        let z = MeasurementModel::<5, 2>::predict(&m, &x);
        prop_assert!((z[0] - px.atan2(py)).abs() < 1e-15 && (z[1] - px.hypot(py)).abs() < 1e-9);
    }

    #[test]
    fn angles_wrap_into_the_half_open_interval(a in -50.0..50.0f64) {
        let w = wrap_angle(a);
        prop_assert!(w > -std::f64::consts::PI && w <= std::f64::consts::PI);
        prop_assert!(((a - w) / std::f64::consts::TAU - ((a - w) / std::f64::consts::TAU).round()).abs() < 1e-9);
    }
}

/// On a linear model the unscented transform is exact, so the unscented filter equals the
/// Kalman filter (to rounding).
#[test]
fn unscented_equals_kalman_on_a_linear_model() {
    let models = LinearExample::default().models();
    let mut kf =
        GmCbmember::<4, 2, _>::new(models.clone(), GmConfig::default(), Timestamp::from_nanos(0))
            .unwrap();
    let ukf_cfg = GmConfig {
        update: GaussianUpdate::Unscented(UnscentedParams::default()),
        ..GmConfig::default()
    };
    let mut ukf = GmCbmember::<4, 2, _>::new(models, ukf_cfg, Timestamp::from_nanos(0)).unwrap();
    let mut x = Vector4::new(400.0, -10.0, -600.0, 5.0);
    for k in 0..15 {
        x = Vector4::new(x[0] + x[1], x[1], x[2] + x[3], x[3]);
        let z = [
            Vector2::new(x[0] + (k as f64 * 1.7).sin() * 8.0, x[2] + (k as f64).cos() * 8.0),
            Vector2::new(-300.0, 200.0),
        ];
        kf.step(1.0, &z).unwrap();
        ukf.step(1.0, &z).unwrap();
        assert_eq!(kf.tracks().len(), ukf.tracks().len());
        for (a, b) in kf.tracks().iter().zip(ukf.tracks()) {
            assert!((a.existence - b.existence).abs() < 1e-9);
            assert!((a.estimate() - b.estimate()).norm() < 1e-6);
        }
    }
}
