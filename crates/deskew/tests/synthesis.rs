//! Times synthesised from the beam index and from the unwrapped azimuth (LOAM's rule),
//! across the ±180° seam and for both spins.

use core::f64::consts::PI;

use deskew::{DeskewConfig, Deskewer, PointTimes, Spin, SynthesisError, TimeSynthesis};
use proptest::prelude::*;
use slam_core::{TimeDelta, Timestamp};

const START: Timestamp = Timestamp::from_nanos(9_000_000_000);

#[test]
fn beam_index_rule() {
    let points = vec![[1.0f32, 0.0]; 7];
    let rule = TimeSynthesis::BeamIndex {
        first: START,
        interval: TimeDelta::from_nanos(25_000),
        beams_per_firing: 3,
    };
    let mut offsets = vec![9.0];
    let base = rule.synthesize(&points, &mut offsets).unwrap();
    assert_eq!(base, START);
    assert_eq!(offsets, vec![0.0, 0.0, 0.0, 25e-6, 25e-6, 25e-6, 50e-6]);
    let zero =
        TimeSynthesis::BeamIndex { first: START, interval: TimeDelta::ZERO, beams_per_firing: 1 };
    assert!(matches!(
        zero.synthesize(&points, &mut offsets),
        Err(SynthesisError::NonPositive { .. })
    ));
    let none = TimeSynthesis::BeamIndex {
        first: START,
        interval: TimeDelta::from_nanos(1),
        beams_per_firing: 0,
    };
    assert_eq!(none.synthesize(&points, &mut offsets), Err(SynthesisError::ZeroBeams));
    let empty: Vec<[f32; 2]> = vec![];
    assert!(matches!(
        rule.synthesize(&empty, &mut offsets),
        Err(SynthesisError::TooFewPoints { .. })
    ));
}

/// `n` points over one revolution starting at azimuth `a0`, turning `spin`.
fn revolution(n: usize, a0: f64, spin: Spin) -> Vec<[f64; 3]> {
    let sign = if spin == Spin::Clockwise { -1.0 } else { 1.0 };
    (0..n)
        .map(|k| {
            let a = a0 + sign * 2.0 * PI * 0.999 * k as f64 / (n - 1) as f64;
            [10.0 * a.cos(), 10.0 * a.sin(), 0.3]
        })
        .collect()
}

proptest! {
    #![proptest_config(slam_testkit::proptest_config(256))]
    // LOAM's unwrap compares each azimuth with the start and end ones under π/2 margins, so it
    // needs a sweep dense enough that beams are well under π/2 apart: at least 8 points over
    // the revolution (n = 3 puts them 0.999π apart, where the rule is ambiguous).
    #[test]
    fn azimuth_rule_unwraps_the_seam(n in 8usize..2000, a0 in -PI..PI, clockwise in any::<bool>()) {
        let spin = if clockwise { Spin::Clockwise } else { Spin::CounterClockwise };
        let points = revolution(n, a0, spin);
        let rule = TimeSynthesis::Azimuth { start: START, period: TimeDelta::from_nanos(100_000_000), spin };
        let mut offsets = Vec::new();
        prop_assert_eq!(rule.synthesize(&points, &mut offsets).unwrap(), START);
        for (k, s) in offsets.iter().enumerate() {
            let expected = 0.1 * k as f64 / (n - 1) as f64;
            prop_assert!((s - expected).abs() < 1e-9, "point {}: {} vs {}", k, s, expected);
        }
    }
}

#[test]
fn azimuth_overlap_is_stretched_and_bad_input_refused() {
    // 370° of points: LOAM's end angle follows the last point, so the overlap is stretched
    // over the period (times stay monotone and inside it).
    let n = 371;
    let points: Vec<[f64; 2]> = (0..n)
        .map(|k| {
            let a = -(k as f64).to_radians();
            [a.cos(), a.sin()]
        })
        .collect();
    let rule = TimeSynthesis::Azimuth {
        start: START,
        period: TimeDelta::from_nanos(100_000_000),
        spin: Spin::Clockwise,
    };
    let mut offsets = Vec::new();
    rule.synthesize(&points, &mut offsets).unwrap();
    assert!(offsets.windows(2).all(|w| w[1] >= w[0] - 1e-12));
    assert!((offsets[n - 1] - 0.1).abs() < 1e-12);
    assert!(offsets.iter().all(|o| (0.0..=0.1 + 1e-12).contains(o)));
    assert!(matches!(
        rule.synthesize(&points[..1], &mut offsets),
        Err(SynthesisError::TooFewPoints { n_points: 1, needed: 2 })
    ));
    let mut bad = points.clone();
    bad[5][0] = f64::NAN;
    assert!(matches!(
        rule.synthesize(&bad, &mut offsets),
        Err(SynthesisError::NonFiniteCoordinate { point_idx: 5, .. })
    ));
}

#[test]
fn synthesised_times_feed_the_deskewer() {
    let mut points = revolution(1000, 2.5, Spin::Clockwise);
    let rule = TimeSynthesis::Azimuth {
        start: START,
        period: TimeDelta::from_nanos(100_000_000),
        spin: Spin::Clockwise,
    };
    let mut offsets = Vec::new();
    let base = rule.synthesize(&points, &mut offsets).unwrap();
    let twist = slam_core::nalgebra::Vector6::new(0.0, 0.0, 0.5, 10.0, 0.0, 0.0);
    let model =
        deskew::ConstantVelocity::from_body_twist(&twist, START, deskew::Interpolation::Geodesic)
            .unwrap();
    let report = Deskewer::new(model, DeskewConfig::default())
        .deskew_in_place(&mut points, PointTimes::OffsetsF64 { base, offsets_s: &offsets })
        .unwrap();
    assert_eq!(report.end, Timestamp::from_nanos(START.as_nanos() + 100_000_000));
}
