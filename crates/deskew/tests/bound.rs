//! The table's interpolation bound (B1) holds for motions with angular and linear
//! acceleration and with rate jumps (an IMU's held readings), and (B2) for the inverse table.

mod common;

use common::{ScenarioMotion, SteppedRate, dist, norm, sweep};
use deskew::bound::{MotionBounds, inverse_table_error_bound, table_error_bound};
use deskew::{DeskewConfig, Deskewer, PointTimes, Sampling};
use proptest::prelude::*;
use slam_core::nalgebra::Vector3;
use slam_core::{ImuBias, ImuSample, MotionModel, TimeDelta, Timestamp};
use slam_testkit::scenario::AcceleratingScenario;
use slam_testkit::strategies::{so3, vector3};

const START: Timestamp = Timestamp::from_nanos(2_000_000_000);
const SPAN_NS: i64 = 100_000_000;

/// Largest table error of `model` over a sweep, and the largest ratio to `bound(r)`.
fn check<M: MotionModel + Clone>(
    model: &M,
    segment_ns: i64,
    reskew: bool,
    bound: impl Fn(f64) -> f64,
    seed: u64,
) -> f64 {
    let (points, times) = sweep(4000, 100.0, START, SPAN_NS, seed);
    let segment = TimeDelta::from_nanos(segment_ns);
    let table = Deskewer::new(
        model.clone(),
        DeskewConfig { sampling: Sampling::Table { segment }, ..Default::default() },
    );
    let exact = Deskewer::new(
        model.clone(),
        DeskewConfig { sampling: Sampling::PerPoint, ..Default::default() },
    );
    let times = PointTimes::Absolute(&times);
    let (mut a, mut b) = (points.clone(), points.clone());
    if reskew {
        // Re-skew the exactly deskewed points: the error is the inverse table's alone.
        exact.deskew_in_place(&mut a, times).unwrap();
        b.clone_from(&a);
        table.reskew_in_place(&mut a, times).unwrap();
        exact.reskew_in_place(&mut b, times).unwrap();
    } else {
        table.deskew_in_place(&mut a, times).unwrap();
        exact.deskew_in_place(&mut b, times).unwrap();
    }
    let mut ratio = 0.0f64;
    for ((p, qa), qb) in points.iter().zip(&a).zip(&b) {
        let (err, limit) = (dist(*qa, *qb), bound(norm(*p)));
        assert!(err <= limit * (1.0 + 1e-9) + 1e-11 * (1.0 + norm(*p)), "{err:e} > {limit:e}");
        ratio = ratio.max(err / limit);
    }
    ratio
}

impl Clone for ScenarioMotion<AcceleratingScenario> {
    fn clone(&self) -> Self {
        Self { scenario: self.scenario.clone(), t0: self.t0, interval: self.interval }
    }
}

impl Clone for SteppedRate {
    fn clone(&self) -> Self {
        Self {
            t0: self.t0,
            period_s: self.period_s,
            rates: self.rates.clone(),
            velocity: self.velocity,
        }
    }
}

proptest! {
    #![proptest_config(slam_testkit::proptest_config(24))]

    #[test]
    fn accelerating_motion_is_within_the_bound(
        r0 in so3(), v0 in vector3(20.0), a in vector3(5.0), w in vector3(1.5),
        segment_ns in 200_000i64..5_000_000, seed in 0u64..100, reskew in any::<bool>(),
    ) {
        let scenario = AcceleratingScenario { rotation0: r0, position0: Vector3::new(3.0, -1.0, 2.0), velocity0: v0, accel_world: a, omega_body: w };
        let end = Timestamp::from_nanos(START.as_nanos() + SPAN_NS);
        let model = ScenarioMotion { scenario, t0: START, interval: (START, end) };
        let bounds = MotionBounds {
            max_rate_rad_s: w.norm(),
            max_angular_accel_rad_s2: 0.0,
            max_accel_m_s2: a.norm(),
            max_rate_jump_rad_s: 0.0,
            max_speed_m_s: v0.norm() + a.norm() * 0.1,
        };
        let h = segment_ns as f64 * 1e-9;
        if reskew {
            check(&model, segment_ns, true, |r| inverse_table_error_bound(&bounds, h, r), seed);
        } else {
            check(&model, segment_ns, false, |r| table_error_bound(&bounds, h, r), seed);
        }
    }

    #[test]
    fn held_rates_add_the_kink_term(
        rates in proptest::collection::vec(vector3(1.0), 21), v in vector3(15.0),
        segment_ns in 300_000i64..4_000_000, seed in 0u64..100,
    ) {
        // 200 Hz "IMU": the rate steps every 5 ms; samples also give J via from_imu_samples.
        let model = SteppedRate { t0: START, period_s: 0.005, rates: rates.clone(), velocity: v };
        let samples: Vec<ImuSample> = rates
            .iter()
            .enumerate()
            .map(|(k, w)| ImuSample { t: Timestamp::from_nanos(START.as_nanos() + 5_000_000 * k as i64), accel_m_s2: Vector3::zeros(), gyro_rad_s: *w })
            .collect();
        let segment = TimeDelta::from_nanos(segment_ns);
        let mut bounds = MotionBounds::from_imu_samples(&samples, &ImuBias::zero(), 0.0, v.norm(), segment);
        bounds.max_accel_m_s2 = 0.0;
        let h = segment_ns as f64 * 1e-9;
        check(&model, segment_ns, false, |r| table_error_bound(&bounds, h, r), seed);
    }
}

#[test]
fn the_kink_term_is_needed() {
    // One large rate step in the middle of a segment (at 55 ms; nodes every 10 ms from the
    // end): the error reaches (B1) with the kink term, far above the smooth part alone.
    let rates = vec![Vector3::new(0.0, 0.0, 0.0), Vector3::new(0.0, 0.0, 2.0)];
    let model = SteppedRate { t0: START, period_s: 0.055, rates, velocity: Vector3::zeros() };
    let smooth = MotionBounds { max_rate_rad_s: 2.0, ..Default::default() };
    let with_jump = MotionBounds { max_rate_jump_rad_s: 2.0, ..smooth };
    let h = 0.01;
    let ratio = check(&model, 10_000_000, false, |r| table_error_bound(&with_jump, h, r), 9);
    assert!(ratio > 0.5, "{ratio}");
    // Some point's error exceeds half its kink bound, over five times the smooth bound.
    assert!(table_error_bound(&smooth, h, 1.0) < 0.1 * table_error_bound(&with_jump, h, 1.0));
}
