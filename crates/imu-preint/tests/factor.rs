//! The IMU factors: every analytic Jacobian block against central differences through the
//! variables' own retractions (`slam_testkit::check_factor_jacobians`), in both schemes and both
//! error charts, with and without a sensor pose; zero error at the prediction; the cost an
//! optimiser sees.

use imu_preint::{
    CombinedImuFactor, CombinedParams, ErrorMode, ImuFactor, PreintError, PreintegratedCombinedImu,
    PreintegratedImu, PreintegrationParams, Scheme,
};
use proptest::prelude::*;
use proptest::test_runner::{FileFailurePersistence, RngSeed};
use slam_core::graph::{Factor, Key, Values};
use slam_core::lie::NavTangent;
use slam_core::nalgebra::Vector3;
use slam_core::{ImuBias, ImuSample, LieGroup, NavState, Se3, Timestamp};
use slam_testkit::check_factor_jacobians;
use slam_testkit::strategies as st;

fn config(cases: u32, seed: u64) -> ProptestConfig {
    ProptestConfig {
        cases,
        rng_seed: RngSeed::Fixed(seed),
        failure_persistence: Some(Box::new(FileFailurePersistence::Direct(
            "tests/proptest-regressions/factor.txt",
        ))),
        ..ProptestConfig::default()
    }
}

const XI: Key<NavState> = Key::new(b'x', 0);
const XJ: Key<NavState> = Key::new(b'x', 1);
const BI: Key<ImuBias> = Key::new(b'b', 0);
const BJ: Key<ImuBias> = Key::new(b'b', 1);

/// 5 ms samples with specific force around `(0, 0, 9.81)` and rates up to 1 rad/s.
fn stream() -> impl Strategy<Value = Vec<ImuSample>> {
    prop::collection::vec((st::vector3(3.0), st::vector3(1.0)), 4..40).prop_map(|rows| {
        rows.into_iter()
            .enumerate()
            .map(|(k, (a, w))| ImuSample {
                t: Timestamp::from_nanos(5_000_000 * k as i64),
                accel_m_s2: a + Vector3::new(0.0, 0.0, 9.81),
                gyro_rad_s: w,
            })
            .collect()
    })
}

fn setup() -> impl Strategy<Value = (PreintegrationParams, Scheme)> {
    (
        prop_oneof![Just(Scheme::Tangent), Just(Scheme::Manifold)],
        prop_oneof![Just(ErrorMode::Logmap), Just(ErrorMode::ComponentWise)],
        any::<bool>(),
        st::se3(0.3),
    )
        .prop_map(|(scheme, mode, mounted, pose)| {
            let p = PreintegrationParams::z_up(9.81, 2e-3, 1.7e-4, 1e-4).expect("valid");
            let p = if mounted { p.with_body_from_sensor(pose).expect("finite") } else { p };
            (p.with_error_mode(mode), scheme)
        })
}

fn values(xi: NavState, xj: NavState, bi: ImuBias, bj: Option<ImuBias>) -> Values {
    let mut v = Values::new();
    v.insert(XI, xi).expect("new key");
    v.insert(XJ, xj).expect("new key");
    v.insert(BI, bi).expect("new key");
    if let Some(bj) = bj {
        v.insert(BJ, bj).expect("new key");
    }
    v
}

/// A perturbation whose rotation part is at most 1.2 rad (the error chart's logarithm is
/// discontinuous at π, where no derivative exists).
fn clamp_rotation(delta: NavTangent) -> NavTangent {
    let n = delta.fixed_rows::<3>(0).norm();
    let mut d = delta;
    if n > 1.2 {
        let r = d.fixed_rows::<3>(0) * (1.2 / n);
        d.fixed_rows_mut::<3>(0).copy_from(&r);
    }
    d
}

proptest! {
    #![proptest_config(config(64, 0xfac7_0e55))]

    /// Every Jacobian block of the IMU factor against central differences, for states around
    /// the prediction (rotation errors up to 1.2 rad) and bias estimates off the integration
    /// bias.
    #[test]
    fn imu_factor_jacobians_match_finite_differences(
        s in stream(), (p, scheme) in setup(), b_hat in st::imu_bias(0.2, 0.02),
        db in st::imu_bias(0.05, 0.01), xi in st::navstate(50.0, 5.0),
        delta in st::nav_tangent(1.0),
    ) {
        let mut pim = PreintegratedImu::new(p, scheme, b_hat).expect("valid");
        pim.integrate_samples(&s).expect("integrates");
        let bi = ImuBias::from_vector(&(b_hat.to_vector() + db.to_vector()));
        let xj = pim.predict(&xi, &bi).retract(&clamp_rotation(delta));
        let factor = ImuFactor::new(XI, XJ, BI, &pim).expect("factor");
        let v = values(xi, xj, bi, None);
        check_factor_jacobians(&factor, &v, 1e-6, 2e-6).map_err(TestCaseError::fail)?;
        // The inherent methods agree with the trait.
        let (e, ..) = factor.error_with_jacobians(&xi, &xj, &bi);
        prop_assert_eq!(e, factor.error(&xi, &xj, &bi));
        let r = slam_core::graph::residual(&factor, &v).expect("finite");
        prop_assert_eq!(r.as_slice(), e.as_slice());
    }

    /// The combined factor's four blocks, the bias rows included.
    #[test]
    fn combined_factor_jacobians_match_finite_differences(
        s in stream(), (p, scheme) in setup(), b_hat in st::imu_bias(0.2, 0.02),
        db in st::imu_bias(0.05, 0.01), dbj in st::imu_bias(0.05, 0.01),
        xi in st::navstate(50.0, 5.0), delta in st::nav_tangent(0.5),
    ) {
        let cp = CombinedParams::from_sigmas(p, 3e-3, 1.9e-5).expect("valid");
        let mut pim = PreintegratedCombinedImu::new(cp, scheme, b_hat).expect("valid");
        pim.integrate_samples(&s).expect("integrates");
        let bi = ImuBias::from_vector(&(b_hat.to_vector() + db.to_vector()));
        let bj = ImuBias::from_vector(&(bi.to_vector() + dbj.to_vector()));
        let xj = pim.predict(&xi, &bi).retract(&clamp_rotation(delta));
        let factor = CombinedImuFactor::new(XI, XJ, BI, BJ, &pim).expect("factor");
        prop_assert_eq!(factor.residual_dim(), 15);
        let v = values(xi, xj, bi, Some(bj));
        check_factor_jacobians(&factor, &v, 1e-6, 2e-6).map_err(TestCaseError::fail)?;
        let r = factor.error(&xi, &xj, &bi, &bj);
        let expected_bias_residual = bi.to_vector() - bj.to_vector();
        prop_assert_eq!(r.fixed_rows::<6>(9).into_owned(), expected_bias_residual);
    }

    /// At the prediction the error is zero in both charts, and the cost is ½ eᵀ Σ⁻¹ e with the
    /// residual covariance.
    #[test]
    fn error_vanishes_at_the_prediction_and_cost_uses_the_residual_covariance(
        s in stream(), (p, scheme) in setup(), b_hat in st::imu_bias(0.2, 0.02),
        xi in st::navstate(50.0, 5.0), delta in st::nav_tangent(0.1),
    ) {
        let delta = clamp_rotation(delta);
        let mut pim = PreintegratedImu::new(p, scheme, b_hat).expect("valid");
        pim.integrate_samples(&s).expect("integrates");
        let factor = ImuFactor::new(XI, XJ, BI, &pim).expect("factor");
        let at = pim.predict(&xi, &b_hat);
        prop_assert!(factor.error(&xi, &at, &b_hat).norm() < 1e-12);
        let xj = at.retract(&delta);
        let e = factor.error(&xi, &xj, &b_hat);
        let cov = pim.residual_covariance();
        let expected = 0.5 * (e.transpose() * cov.try_inverse().expect("PD") * e)[0];
        let cost = slam_core::graph::cost(&factor, &values(xi, xj, b_hat, None)).expect("cost");
        prop_assert!((cost - expected).abs() <= 1e-6 * expected.max(1e-300), "{cost} vs {expected}");
        let w = factor.whitened_error(&xi, &xj, &b_hat);
        prop_assert!((0.5 * w.norm_squared() - cost).abs() <= 1e-12 * cost.max(1e-300));
    }
}

#[test]
fn the_two_charts_agree_to_first_order_and_differ_beyond() {
    let p = PreintegrationParams::z_up(9.81, 2e-3, 1.7e-4, 1e-4).expect("valid");
    let samples: Vec<ImuSample> = (0..50)
        .map(|k| ImuSample {
            t: Timestamp::from_nanos(5_000_000 * k),
            accel_m_s2: Vector3::new(0.3, -0.2, 9.9),
            gyro_rad_s: Vector3::new(0.4, -0.3, 0.8),
        })
        .collect();
    let make = |mode| {
        let mut pim = PreintegratedImu::new(
            p.clone().with_error_mode(mode),
            Scheme::Tangent,
            ImuBias::zero(),
        )
        .expect("valid");
        pim.integrate_samples(&samples).expect("integrates");
        ImuFactor::new(XI, XJ, BI, &pim).expect("factor")
    };
    let (logmap, componentwise) = (make(ErrorMode::Logmap), make(ErrorMode::ComponentWise));
    let xi = NavState::new(
        slam_core::So3::rz(0.3),
        Vector3::new(1.0, 2.0, 3.0),
        Vector3::new(1.0, 0.0, 0.0),
    );
    let mut pim = PreintegratedImu::new(p, Scheme::Tangent, ImuBias::zero()).expect("valid");
    pim.integrate_samples(&samples).expect("integrates");
    let at = pim.predict(&xi, &ImuBias::zero());
    for scale in [1e-4, 1e-1] {
        let d =
            NavTangent::from_column_slice(&[1.0, -2.0, 0.5, 3.0, 1.0, -1.0, 0.5, 0.2, 0.1]) * scale;
        let xj = at.retract(&d);
        let (a, b) = (
            logmap.error(&xi, &xj, &ImuBias::zero()),
            componentwise.error(&xi, &xj, &ImuBias::zero()),
        );
        let rel = (a - b).norm() / a.norm();
        if scale < 1e-3 {
            assert!(rel < 1e-3, "{rel}");
        } else {
            assert!(rel > 1e-3, "{rel}");
        }
    }
}

#[test]
fn factors_refuse_empty_or_degenerate_preintegrations() {
    let p = PreintegrationParams::z_up(9.81, 2e-3, 1.7e-4, 1e-4).expect("valid");
    let empty = PreintegratedImu::new(p, Scheme::Tangent, ImuBias::zero()).expect("valid");
    assert_eq!(ImuFactor::new(XI, XJ, BI, &empty).unwrap_err(), PreintError::NothingIntegrated);
    // No noise at all: the residual covariance is zero, not positive definite.
    let silent =
        PreintegrationParams::z_up(9.81, 0.0, 0.0, 0.0).expect("zero densities are allowed");
    let mut pim = PreintegratedImu::new(silent, Scheme::Manifold, ImuBias::zero()).expect("valid");
    pim.integrate_measurement(&Vector3::new(0.0, 0.0, 9.81), &Vector3::zeros(), 0.01)
        .expect("integrates");
    let err = ImuFactor::new(XI, XJ, BI, &pim).unwrap_err();
    assert!(matches!(err, PreintError::NoiseModel(_)), "{err}");
    assert!(err.to_string().contains("not positive definite"), "{err}");
    let cp = CombinedParams::from_sigmas(
        PreintegrationParams::z_up(9.81, 2e-3, 1.7e-4, 1e-4).expect("valid"),
        3e-3,
        1.9e-5,
    )
    .expect("valid");
    let empty = PreintegratedCombinedImu::new(cp, Scheme::Tangent, ImuBias::zero()).expect("valid");
    assert_eq!(
        CombinedImuFactor::new(XI, XJ, BI, BJ, &empty).unwrap_err(),
        PreintError::NothingIntegrated
    );
}

#[test]
fn factor_reports_missing_and_mistyped_variables() {
    let p = PreintegrationParams::z_up(9.81, 2e-3, 1.7e-4, 1e-4).expect("valid");
    let mut pim = PreintegratedImu::new(p, Scheme::Tangent, ImuBias::zero()).expect("valid");
    pim.integrate_measurement(&Vector3::new(0.0, 0.0, 9.81), &Vector3::new(0.1, 0.0, 0.0), 0.01)
        .expect("integrates");
    let factor = ImuFactor::new(XI, XJ, BI, &pim).expect("factor");
    let mut v = Values::new();
    v.insert(XI, NavState::identity()).expect("new");
    v.insert(XJ, NavState::identity()).expect("new");
    assert!(slam_core::graph::residual(&factor, &v).is_err());
    v.insert(Key::<Se3>::new(b'b', 0), Se3::identity()).expect("new");
    let err = slam_core::graph::residual(&factor, &v).unwrap_err();
    assert!(err.to_string().contains("b0"), "{err}");
}
