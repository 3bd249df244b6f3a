//! `ImuMotion`, the IMU-propagated motion deskew asks for sensor poses: it equals
//! pre-integrating up to the query time and predicting; it follows a known trajectory from ideal
//! IMU data; it reports the pose of a mounted sensor; it refuses times outside its interval.

use imu_preint::{ImuMotion, PreintError, PreintegratedImu, PreintegrationParams, Scheme};
use proptest::prelude::*;
use proptest::test_runner::{FileFailurePersistence, RngSeed};
use slam_core::nalgebra::Vector3;
use slam_core::{ImuBias, ImuSample, LieGroup, MotionModel, NavState, Se3, So3, Timestamp};
use slam_testkit::strategies as st;
use slam_testkit::{Scenario, SinusoidScenario};

fn config(cases: u32, seed: u64) -> ProptestConfig {
    ProptestConfig {
        cases,
        rng_seed: RngSeed::Fixed(seed),
        failure_persistence: Some(Box::new(FileFailurePersistence::Direct(
            "tests/proptest-regressions/motion.txt",
        ))),
        ..ProptestConfig::default()
    }
}

fn params() -> PreintegrationParams {
    PreintegrationParams::z_up(9.81, 2e-3, 1.7e-4, 1e-4).expect("valid")
}

/// 200 Hz samples from 1 s on, with rates up to 1 rad/s.
fn stream() -> impl Strategy<Value = Vec<ImuSample>> {
    prop::collection::vec((st::vector3(2.0), st::vector3(1.0)), 4..40).prop_map(|rows| {
        rows.into_iter()
            .enumerate()
            .map(|(k, (a, w))| ImuSample {
                t: Timestamp::from_nanos(1_000_000_000 + 5_000_000 * k as i64),
                accel_m_s2: a + Vector3::new(0.0, 0.0, 9.81),
                gyro_rad_s: w,
            })
            .collect()
    })
}

fn distance(a: &NavState, b: &NavState) -> f64 {
    a.rotation.between(&b.rotation).log().norm()
        + (a.position - b.position).norm()
        + (a.velocity - b.velocity).norm()
}

proptest! {
    #![proptest_config(config(64, 0x5eed_de5c))]

    /// The state at any `t` in `[start, end]` is the prediction of the pre-integration of
    /// `[start, t]`, the partial samples at both ends included.
    #[test]
    fn state_at_a_time_is_the_prediction_up_to_that_time(
        s in stream(), a in 0.0..0.3f64, b in 0.6..1.0f64, q in 0.0..1.0f64,
        scheme in prop_oneof![Just(Scheme::Tangent), Just(Scheme::Manifold)],
        x0 in st::navstate(10.0, 3.0), bias in st::imu_bias(0.2, 0.02),
    ) {
        let (first, last) = (s[0].t.as_nanos(), s[s.len() - 1].t.as_nanos());
        let at = |f: f64| Timestamp::from_nanos(first + ((last - first) as f64 * f) as i64);
        let (start, end) = (at(a), at(b));
        let t = at(a + (b - a) * q);
        let motion = ImuMotion::new(&params(), scheme, &bias, &x0, &s, start, end).expect("covered");
        prop_assert_eq!(motion.interval(), (start, end));
        prop_assert_eq!(motion.state_at(start).expect("inside"), x0);
        for query in [t, end] {
            let mut pim = PreintegratedImu::new(params(), scheme, bias).expect("valid");
            if query > start {
                pim.integrate_interval(&s, start, query).expect("covered");
            }
            let expected = pim.predict(&x0, &bias);
            let got = motion.state_at(query).expect("inside");
            prop_assert!(distance(&got, &expected) <= 1e-12 * (1.0 + expected.position.norm()));
            prop_assert!((motion.delta_at(query).expect("inside").delta_t_s - query.seconds_since(start)).abs() < 1e-15);
        }
    }

    /// A mounted sensor's pose is the body pose composed with the mounting, and deskew's
    /// relative poses do not depend on the start state's position.
    #[test]
    fn sensor_pose_composes_the_mounting(
        s in stream(), mounting in st::se3(0.5), x0 in st::navstate(10.0, 3.0), q in 0.0..1.0f64,
    ) {
        let (start, end) = (s[0].t, s[s.len() - 1].t);
        let t = Timestamp::from_nanos(start.as_nanos() + ((end.as_nanos() - start.as_nanos()) as f64 * q) as i64);
        let bias = ImuBias::zero();
        let motion = ImuMotion::new(&params(), Scheme::Tangent, &bias, &x0, &s, start, end)
            .expect("covered")
            .for_sensor(mounting);
        let body = motion.state_at(t).expect("inside").pose();
        let sensor = motion.fixed_from_sensor(t).expect("inside");
        let expected = body.compose(&mounting);
        prop_assert!(sensor.between(&expected).log().norm() < 1e-12);
        let moved = NavState::new(x0.rotation, x0.position + Vector3::new(5.0, -3.0, 1.0), x0.velocity);
        let other = ImuMotion::new(&params(), Scheme::Tangent, &bias, &moved, &s, start, end)
            .expect("covered")
            .for_sensor(mounting);
        let rel = |m: &ImuMotion| m.fixed_from_sensor(start).expect("in").between(&m.fixed_from_sensor(t).expect("in"));
        prop_assert!(rel(&motion).between(&rel(&other)).log().norm() < 1e-9);
    }
}

#[test]
fn ideal_imu_data_reproduce_a_known_trajectory() {
    let scenario = SinusoidScenario::lively();
    let g = Vector3::new(0.0, 0.0, -9.81);
    let t0 = Timestamp::from_nanos(0);
    let rate = 2000.0;
    let samples: Vec<ImuSample> =
        (0..=200).map(|k| scenario.imu_sample(t0, k as f64 / rate, &g)).collect();
    let motion = ImuMotion::new(
        &params(),
        Scheme::Manifold,
        &ImuBias::zero(),
        &scenario.nav_state(0.0),
        &samples,
        t0,
        samples[200].t,
    )
    .expect("covered");
    for k in [1usize, 37, 100, 199, 200] {
        let t = samples[k].t;
        let truth = scenario.nav_state(t.seconds_since(t0));
        let got = motion.state_at(t).expect("inside");
        let err = distance(&got, &truth);
        // Zero-order hold at 2 kHz over at most 0.1 s.
        assert!(err < 2e-3 * t.seconds_since(t0).max(1e-3) + 1e-9, "k = {k}: {err:e}");
    }
}

#[test]
fn times_and_inputs_outside_the_interval_are_errors() {
    let samples: Vec<ImuSample> = (0..5)
        .map(|k| ImuSample {
            t: Timestamp::from_nanos(10_000_000 * k),
            accel_m_s2: Vector3::new(0.0, 0.0, 9.81),
            gyro_rad_s: Vector3::zeros(),
        })
        .collect();
    let ms = |x: i64| Timestamp::from_nanos(x * 1_000_000);
    let x0 = NavState::identity();
    let bias = ImuBias::zero();
    let motion = ImuMotion::new(&params(), Scheme::Tangent, &bias, &x0, &samples, ms(5), ms(35))
        .expect("covered");
    for t in [ms(4), ms(36)] {
        assert_eq!(
            motion.fixed_from_sensor(t).unwrap_err(),
            PreintError::OutsideInterval { t, start: ms(5), end: ms(35) }
        );
    }
    assert!(matches!(
        ImuMotion::new(&params(), Scheme::Tangent, &bias, &x0, &samples, ms(5), ms(45)),
        Err(PreintError::NotCovered { .. })
    ));
    let bad_state =
        NavState::new(So3::identity(), Vector3::new(f64::NAN, 0.0, 0.0), Vector3::zeros());
    assert_eq!(
        ImuMotion::new(&params(), Scheme::Tangent, &bias, &bad_state, &samples, ms(5), ms(35))
            .unwrap_err(),
        PreintError::NonFinite { what: "the start state" }
    );
    let bad_bias = ImuBias::new(Vector3::new(0.0, f64::INFINITY, 0.0), Vector3::zeros());
    assert!(
        ImuMotion::new(&params(), Scheme::Tangent, &bad_bias, &x0, &samples, ms(5), ms(35))
            .is_err()
    );
    // At rest the sensor does not move.
    let p = motion.fixed_from_sensor(ms(35)).expect("inside");
    assert!(p.between(&Se3::identity()).log().norm() < 1e-12, "{p:?}");
}
