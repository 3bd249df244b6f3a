//! Bad input is a typed error naming the offending sample or value, never a panic or a silent
//! identity.

use imu_preint::{
    CombinedParams, MeanPreintegration, PreintError, PreintegratedCombinedImu, PreintegratedImu,
    PreintegrationParams, Scheme, validate_samples,
};
use slam_core::nalgebra::{Matrix3, Vector3};
use slam_core::{ImuBias, ImuSample, LieGroup, Preintegrator, Se3, So3, Timestamp};

fn params() -> PreintegrationParams {
    PreintegrationParams::z_up(9.81, 2e-3, 1.7e-4, 1e-4).expect("valid")
}

fn samples(n: usize) -> Vec<ImuSample> {
    (0..n)
        .map(|k| ImuSample {
            t: Timestamp::from_nanos(5_000_000 * k as i64),
            accel_m_s2: Vector3::new(0.1, 0.0, 9.81),
            gyro_rad_s: Vector3::new(0.0, 0.2, 0.0),
        })
        .collect()
}

fn pim(scheme: Scheme) -> PreintegratedImu {
    PreintegratedImu::new(params(), scheme, ImuBias::zero()).expect("valid")
}

#[test]
fn non_finite_samples_are_named_by_index_and_time() {
    for scheme in [Scheme::Tangent, Scheme::Manifold] {
        let mut s = samples(6);
        s[3].accel_m_s2.y = f64::NAN;
        let err = pim(scheme).integrate_samples(&s).unwrap_err();
        assert!(
            matches!(err, PreintError::NonFiniteSample { index: 3, t: Some(t), .. } if t == s[3].t),
            "{err:?}"
        );
        assert!(err.to_string().contains("IMU sample 3 (t = 0.015000000)"), "{err}");
        let mut s = samples(6);
        s[5].gyro_rad_s.z = f64::INFINITY;
        assert!(matches!(
            pim(scheme).integrate_samples(&s),
            Err(PreintError::NonFiniteSample { index: 5, .. })
        ));
    }
    // Through the per-reading call the index is the number integrated before it.
    let mut p = pim(Scheme::Tangent);
    for _ in 0..4 {
        p.integrate_measurement(&Vector3::new(0.0, 0.0, 9.81), &Vector3::zeros(), 0.01)
            .expect("ok");
    }
    let err = p
        .integrate_measurement(&Vector3::new(f64::NAN, 0.0, 0.0), &Vector3::zeros(), 0.01)
        .unwrap_err();
    assert!(matches!(err, PreintError::NonFiniteSample { index: 4, t: None, .. }), "{err:?}");
    // A failed reading leaves the pre-integration as it was.
    assert_eq!(p.n_integrations(), 4);
    assert!((p.delta_t_s() - 0.04).abs() < 1e-15);
}

#[test]
fn times_that_do_not_increase_are_named() {
    let mut s = samples(6);
    s[4].t = s[3].t;
    let err = pim(Scheme::Tangent).integrate_samples(&s).unwrap_err();
    assert_eq!(
        err,
        PreintError::NonIncreasingTime { index: 4, prev_index: 3, prev: s[3].t, got: s[4].t }
    );
    assert!(err.to_string().contains("sample 4"), "{err}");
    s[4].t = Timestamp::from_nanos(1);
    assert!(matches!(validate_samples(&s), Err(PreintError::NonIncreasingTime { index: 4, .. })));
    assert!(validate_samples(&samples(3)).is_ok());
}

#[test]
fn bad_time_steps_are_refused() {
    for dt in [0.0, -0.01, f64::NAN, f64::INFINITY] {
        let mut p = pim(Scheme::Manifold);
        let err = p
            .integrate_measurement(&Vector3::new(0.0, 0.0, 9.81), &Vector3::zeros(), dt)
            .unwrap_err();
        assert!(
            matches!(err, PreintError::BadTimeStep { index: 0, dt_s } if dt_s.to_bits() == dt.to_bits())
        );
        assert_eq!(p.n_integrations(), 0);
        let sample = samples(1)[0];
        assert!(Preintegrator::integrate(&mut p, &sample, dt).is_err());
    }
}

#[test]
fn too_few_samples_and_uncovered_intervals_are_errors() {
    assert!(matches!(
        pim(Scheme::Tangent).integrate_samples(&[]),
        Err(PreintError::NoSamples { .. })
    ));
    assert!(matches!(
        pim(Scheme::Tangent).integrate_samples(&samples(1)),
        Err(PreintError::NoSamples { .. })
    ));
    let s = samples(5);
    let t = |ns: i64| Timestamp::from_nanos(ns);
    let mut p = pim(Scheme::Tangent);
    assert_eq!(
        p.integrate_interval(&s, t(1_000_000), t(25_000_000)).unwrap_err(),
        PreintError::NotCovered {
            start: t(1_000_000),
            end: t(25_000_000),
            first: s[0].t,
            last: s[4].t
        }
    );
    assert_eq!(
        p.integrate_interval(&s, t(9_000_000), t(9_000_000)).unwrap_err(),
        PreintError::EmptyInterval { start: t(9_000_000), end: t(9_000_000) }
    );
    assert_eq!(p.n_integrations(), 0);
}

#[test]
fn non_finite_biases_are_refused() {
    let nan = ImuBias::new(Vector3::new(0.0, f64::NAN, 0.0), Vector3::zeros());
    assert_eq!(
        PreintegratedImu::new(params(), Scheme::Tangent, nan).unwrap_err(),
        PreintError::NonFinite { what: "the bias estimate" }
    );
    assert!(MeanPreintegration::new(params(), Scheme::Tangent, nan).is_err());
    // reset cannot fail, so the next integration reports it.
    let mut p = pim(Scheme::Tangent);
    Preintegrator::reset(&mut p, &nan);
    let err = p.integrate_samples(&samples(3)).unwrap_err();
    assert_eq!(err, PreintError::NonFinite { what: "the bias estimate" });
    Preintegrator::reset(&mut p, &ImuBias::zero());
    p.integrate_samples(&samples(3)).expect("a finite bias again");
}

#[test]
fn bad_parameters_are_refused_with_their_values() {
    let err = PreintegrationParams::z_up(9.81, -1.0, 1e-4, 1e-4).unwrap_err();
    assert_eq!(
        err,
        PreintError::BadParameter {
            name: "accelerometer noise density",
            value: -1.0,
            requirement: "a finite, non-negative noise density"
        }
    );
    assert!(PreintegrationParams::z_up(9.81, 1e-3, f64::NAN, 1e-4).is_err());
    assert!(PreintegrationParams::z_up(f64::NAN, 1e-3, 1e-4, 1e-4).is_err());
    let g = Vector3::new(0.0, 0.0, -9.81);
    let asym = Matrix3::new(1.0, 0.5, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0);
    let err =
        PreintegrationParams::new(g, asym, Matrix3::identity(), Matrix3::identity()).unwrap_err();
    assert!(
        matches!(err, PreintError::BadCovariance { name: "accelerometer covariance", .. }),
        "{err}"
    );
    assert!(err.to_string().contains("(0, 1) = 0.5"), "{err}");
    let indefinite = Matrix3::from_diagonal(&Vector3::new(1.0, -1e-3, 1.0));
    let err = PreintegrationParams::new(g, Matrix3::identity(), indefinite, Matrix3::identity())
        .unwrap_err();
    assert!(
        err.to_string().contains("gyroscope covariance") && err.to_string().contains("eigenvalue"),
        "{err}"
    );
    let pose = Se3::new(So3::identity(), Vector3::new(0.0, f64::NAN, 0.0));
    assert_eq!(
        params().with_body_from_sensor(pose).unwrap_err(),
        PreintError::NonFinite { what: "body_from_sensor" }
    );
    assert!(CombinedParams::from_sigmas(params(), 1e-3, -2.0).is_err());
    let cp = CombinedParams::from_sigmas(params(), 1e-3, 1e-5).expect("valid");
    let mut c =
        PreintegratedCombinedImu::new(cp, Scheme::Manifold, ImuBias::zero()).expect("valid");
    let mut s = samples(4);
    s[2].accel_m_s2.x = f64::NAN;
    assert!(matches!(c.integrate_samples(&s), Err(PreintError::NonFiniteSample { index: 2, .. })));
}

#[test]
fn nothing_defaults_to_identity() {
    // The identity sensor pose is the absence of one, not a silent default for a bad input.
    assert!(
        params()
            .with_body_from_sensor(Se3::identity())
            .expect("finite")
            .body_from_sensor()
            .is_none()
    );
    // Noise densities are always given: σ² I exactly as passed.
    let p = PreintegrationParams::z_up(9.81, 0.5, 0.25, 0.125).expect("valid");
    assert_eq!(*p.accel_covariance(), Matrix3::identity() * 0.25);
    assert_eq!(*p.gyro_covariance(), Matrix3::identity() * 0.0625);
    assert_eq!(*p.integration_covariance(), Matrix3::identity() * 0.015625);
    assert_eq!(*p.gravity_m_s2(), Vector3::new(0.0, 0.0, -9.81));
    assert_eq!(
        *PreintegrationParams::z_down(9.81, 0.5, 0.25, 0.125).expect("valid").gravity_m_s2(),
        Vector3::new(0.0, 0.0, 9.81)
    );
}
