//! The pipeline's own memory ([`Pipeline::heap_bytes`]): linear in keyframes with a constant
//! set by the scans' points, and a loop closure costs an edge and a factor, never a copy of
//! points.

mod common;

use common::*;
use slam_core::nalgebra::Point3;
use slam_core::{LieGroup, ScanEvent, Se3, SensorEvent, TimedPoint, TimedScan};
use slam_pipeline::{Pipeline, PipelineConfig, Variant};

/// A scan of `n` points at `t`.
fn scan(t: f64, n: usize) -> SensorEvent {
    let t = secs(t);
    let points = (0..n)
        .map(|k| TimedPoint {
            t,
            p_in_sensor: Point3::new(2.0 + k as f64 * 0.01, 1.0 - k as f64 * 0.02, 0.0),
        })
        .collect();
    SensorEvent::Scan(ScanEvent {
        scan: TimedScan::new(t, points).expect("finite"),
        base_from_sensor: Se3::identity(),
        beams: n,
        max_range_m: 30.0,
        odom_from_base: None,
    })
}

/// `(bytes after each keyframe, keyframes)` of a run of `n` scans of `points` points, every
/// second scan a keyframe, each keyframe from the 30th on closing a loop to the one 20
/// before when `closures`.
fn run(n: usize, points: usize, closures: bool) -> (Vec<usize>, usize) {
    let mut st = stages(FakeOdometry::new(path(n), 2));
    st.optimizer.incremental = true;
    if closures {
        for kf in 30..(n as u64 / 2) {
            st.loop_closer.closures.insert(kf, vec![(kf - 20, slam_core::Se2::new(4.0, 0.0, 0.0))]);
        }
    }
    let config = PipelineConfig { variant: Variant::LloaPgo, ..PipelineConfig::default() };
    let mut p = Pipeline::new(config, st).expect("valid");
    let mut bytes = Vec::new();
    for i in 0..n {
        p.push(scan(0.1 * i as f64, points)).expect("accepted");
        if i % 2 == 0 {
            bytes.push(p.heap_bytes());
        }
    }
    let out = p.finish().expect("finishes");
    (bytes, out.summary.keyframes)
}

#[test]
fn memory_per_keyframe_is_its_points_and_a_fixed_bookkeeping() {
    for points in [10, 1000] {
        let (bytes, keyframes) = run(800, points, false);
        assert_eq!(keyframes, 400);
        // a keyframe's points as f32 once, plus its pose, edge, factor, variable and the two
        // scans' poses and times: at most 1 kB beside the points, vectors' spare capacity
        // (at most doubling) included
        let per_keyframe = (bytes[399] - bytes[199]) as f64 / 200.0;
        let points_bytes = (points * 8) as f64;
        assert!(
            per_keyframe >= points_bytes && per_keyframe <= 2.0 * (points_bytes + 1000.0),
            "{points} points: {per_keyframe} bytes per keyframe"
        );
        // linear: the second half costs what the first did
        let first = (bytes[199] - bytes[0]) as f64 / 199.0;
        assert!(per_keyframe <= 2.0 * first + 1.0, "{first} then {per_keyframe}");
    }
}

#[test]
fn a_loop_closure_costs_an_edge_and_a_factor_not_a_copy_of_points() {
    let mut per_closure = Vec::new();
    for points in [10, 1000] {
        let (open, _) = run(400, points, false);
        let (closed, _) = run(400, points, true);
        let closures = 200 - 30;
        let extra = closed[199] as f64 - open[199] as f64;
        per_closure.push(extra / closures as f64);
    }
    // the same with 10 points a scan as with 1000, and small
    assert!(per_closure.iter().all(|b| *b > 0.0 && *b < 1500.0), "{per_closure:?}");
    assert!((per_closure[0] - per_closure[1]).abs() < 1.0, "{per_closure:?}");
}
