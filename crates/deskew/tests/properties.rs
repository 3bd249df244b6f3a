//! Properties over bounded, finite random inputs: zero motion changes nothing, the point at
//! the reference time is unchanged, deskew then re-skew returns the input, the parallel path
//! is bit-for-bit the serial one, and every storage and time form agrees.

mod common;

use common::{dist, norm, sweep};
use deskew::bound::{inverse_table_error_bound, table_error_bound};
use deskew::{
    ConstantVelocity, DeskewConfig, Deskewer, Interpolation, PointTimes, Reference, Sampling,
};
use proptest::prelude::*;
use slam_core::nalgebra::Vector6;
use slam_core::{TimeDelta, Timestamp};
use slam_testkit::strategies::vector3;

const START: Timestamp = Timestamp::from_nanos(1_600_000_000_000_000_000);

fn twist() -> impl Strategy<Value = Vector6<f64>> {
    (vector3(2.0), vector3(25.0)).prop_map(|(w, v)| Vector6::new(w.x, w.y, w.z, v.x, v.y, v.z))
}

fn reference() -> impl Strategy<Value = Reference> {
    prop_oneof![Just(Reference::Start), Just(Reference::Mid), Just(Reference::End)]
}

fn sampling() -> impl Strategy<Value = Sampling> {
    prop_oneof![
        Just(Sampling::PerPoint),
        (10_000i64..5_000_000)
            .prop_map(|ns| Sampling::Table { segment: TimeDelta::from_nanos(ns) }),
    ]
}

fn model(twist: &Vector6<f64>, geodesic: bool) -> ConstantVelocity {
    let i = if geodesic { Interpolation::Geodesic } else { Interpolation::Decoupled };
    ConstantVelocity::from_body_twist(twist, START, i).unwrap()
}

proptest! {
    #![proptest_config(slam_testkit::proptest_config(64))]

    #[test]
    fn zero_motion_leaves_points_unchanged(
        seed in 0u64..1000, n in 1usize..300, sampling in sampling(), reference in reference(),
    ) {
        let (points, times) = sweep(n, 150.0, START, 100_000_000, seed);
        let d = Deskewer::new(model(&Vector6::zeros(), true), DeskewConfig { reference, sampling, ..Default::default() });
        let mut out = points.clone();
        d.deskew_in_place(&mut out, PointTimes::Absolute(&times)).unwrap();
        prop_assert_eq!(&out, &points);
        let points32: Vec<[f32; 3]> = points.iter().map(|p| p.map(|v| v as f32)).collect();
        let mut out32 = points32.clone();
        d.deskew_in_place(&mut out32, PointTimes::Absolute(&times)).unwrap();
        prop_assert_eq!(&out32, &points32);
        let planar: Vec<[f64; 2]> = points.iter().map(|p| [p[0], p[1]]).collect();
        let mut out2 = planar.clone();
        d.deskew_in_place(&mut out2, PointTimes::Absolute(&times)).unwrap();
        prop_assert_eq!(out2, planar);
    }

    #[test]
    fn the_point_at_the_reference_time_is_unchanged(
        seed in 0u64..1000, n in 2usize..300, twist in twist(), geodesic in any::<bool>(),
        sampling in sampling(), reference in reference(),
    ) {
        let (points, times) = sweep(n, 150.0, START, 100_000_000, seed);
        let d = Deskewer::new(model(&twist, geodesic), DeskewConfig { reference, sampling, ..Default::default() });
        let mut out = points.clone();
        let report = d.deskew_in_place(&mut out, PointTimes::Absolute(&times)).unwrap();
        for ((p, q), t) in points.iter().zip(&out).zip(&times) {
            if *t == report.reference_time {
                prop_assert!(dist(*p, *q) <= 1e-12 * (1.0 + norm(*p)), "{:?} moved to {:?}", p, q);
            }
        }
    }

    #[test]
    fn deskew_then_reskew_returns_the_input(
        seed in 0u64..1000, n in 1usize..300, twist in twist(), geodesic in any::<bool>(),
        sampling in sampling(), reference in reference(),
    ) {
        let (points, times) = sweep(n, 150.0, START, 100_000_000, seed);
        let m = model(&twist, geodesic);
        let d = Deskewer::new(m, DeskewConfig { reference, sampling, ..Default::default() });
        let times = PointTimes::Absolute(&times);
        let mut deskewed = vec![[0.0; 3]; n];
        d.deskew_into(&points, times, &mut deskewed).unwrap();
        let mut back = vec![[0.0; 3]; n];
        d.reskew_into(&deskewed, times, &mut back).unwrap();
        for (p, b) in points.iter().zip(&back) {
            let r = norm(*p);
            let tol = match sampling {
                Sampling::PerPoint => 1e-9,
                Sampling::Table { segment } => {
                    let h = segment.as_secs_f64();
                    table_error_bound(&m.motion_bounds(), h, r) + inverse_table_error_bound(&m.motion_bounds(), h, r) + 1e-9
                }
            };
            prop_assert!(dist(*p, *b) <= tol, "{:e} > {:e}", dist(*p, *b), tol);
        }
        // Re-skew then deskew, too.
        let mut skewed = points.clone();
        d.reskew_in_place(&mut skewed, times).unwrap();
        d.deskew_in_place(&mut skewed, times).unwrap();
        if sampling == Sampling::PerPoint {
            for (p, b) in points.iter().zip(&skewed) {
                prop_assert!(dist(*p, *b) <= 1e-9);
            }
        }
    }

    #[test]
    fn parallel_is_bit_for_bit_serial(seed in 0u64..1000, n in 1usize..40_000, twist in twist(), sampling in sampling()) {
        let (points, times) = sweep(n, 150.0, START, 100_000_000, seed);
        let d = Deskewer::new(model(&twist, true), DeskewConfig { sampling, ..Default::default() });
        let offsets: Vec<f32> = times.iter().map(|t| t.seconds_since(START) as f32).collect();
        let points32: Vec<[f32; 3]> = points.iter().map(|p| p.map(|v| v as f32)).collect();
        let times32 = PointTimes::OffsetsF32 { base: START, offsets_s: &offsets };
        let mut serial = vec![[0.0f32; 3]; n];
        d.deskew_into(&points32, times32, &mut serial).unwrap();
        for threads in [1, 2, 3] {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            let mut par = vec![[0.0f32; 3]; n];
            pool.install(|| d.par_deskew_into(&points32, times32, &mut par)).unwrap();
            prop_assert_eq!(&par, &serial);
            let mut in_place = points32.clone();
            pool.install(|| d.par_deskew_in_place(&mut in_place, times32)).unwrap();
            prop_assert_eq!(&in_place, &serial);
        }
    }

    #[test]
    fn storage_and_time_forms_agree(seed in 0u64..1000, n in 1usize..500, twist in twist(), reference in reference()) {
        let (points, times) = sweep(n, 100.0, START, 100_000_000, seed);
        let d = Deskewer::new(model(&twist, true), DeskewConfig { reference, ..Default::default() });
        let mut reference_out = points.clone();
        d.deskew_in_place(&mut reference_out, PointTimes::Absolute(&times)).unwrap();
        // f64 offsets and u32 nanosecond offsets from a base before the sweep.
        let base = Timestamp::from_nanos(START.as_nanos() - 3_000_000);
        let off64: Vec<f64> = times.iter().map(|t| t.seconds_since(base)).collect();
        let off_ns: Vec<u32> = times.iter().map(|t| (t.as_nanos() - base.as_nanos()) as u32).collect();
        for times in [PointTimes::OffsetsF64 { base, offsets_s: &off64 }, PointTimes::OffsetsNanos { base, offsets_ns: &off_ns }] {
            let mut out = points.clone();
            d.deskew_in_place(&mut out, times).unwrap();
            for (a, b) in out.iter().zip(&reference_out) {
                prop_assert!(dist(*a, *b) <= 1e-9 * (1.0 + norm(*b)));
            }
        }
        // f32 storage and f32 offsets: within f32 precision.
        let off32: Vec<f32> = off64.iter().map(|&v| v as f32).collect();
        let mut out32: Vec<[f32; 3]> = points.iter().map(|p| p.map(|v| v as f32)).collect();
        d.deskew_in_place(&mut out32, PointTimes::OffsetsF32 { base, offsets_s: &off32 }).unwrap();
        for (a, b) in out32.iter().zip(&reference_out) {
            let a = a.map(f64::from);
            // f32 coordinates (≈ 6e-8 relative) and f32 times (≈ 1 ns at 0.1 s, times the speed).
            prop_assert!(dist(a, *b) <= 2e-6 * (1.0 + norm(*b)) + 1e-6, "{:e}", dist(a, *b));
        }
        // Planar points are the x, y of the spatial result for z = 0.
        let planar: Vec<[f64; 2]> = points.iter().map(|p| [p[0], p[1]]).collect();
        let flat: Vec<[f64; 3]> = points.iter().map(|p| [p[0], p[1], 0.0]).collect();
        let (mut out2, mut out3) = (planar.clone(), flat.clone());
        d.deskew_in_place(&mut out2, PointTimes::Absolute(&times)).unwrap();
        d.deskew_in_place(&mut out3, PointTimes::Absolute(&times)).unwrap();
        for (a, b) in out2.iter().zip(&out3) {
            prop_assert!((a[0] - b[0]).abs() <= 1e-12 * (1.0 + b[0].abs()) && (a[1] - b[1]).abs() <= 1e-12 * (1.0 + b[1].abs()));
        }
        // nalgebra points and a TimedScan give the same.
        let scan = slam_core::TimedScan::new(START, points.iter().zip(&times).map(|(p, t)| slam_core::TimedPoint { t: *t, p_in_sensor: common::p3(*p) }).collect()).unwrap();
        let from_scan = d.deskew_scan(&scan).unwrap().points;
        for (a, b) in from_scan.iter().zip(&reference_out) {
            prop_assert_eq!([a.x, a.y, a.z], *b);
        }
    }
}
