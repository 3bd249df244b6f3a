//! Deskewing in the pipeline: which motion each sweep is deskewed with (constant velocity from
//! the front end's poses, wheel odometry over the sweep, none), that the front end receives the
//! sweep as seen at its stamp, and that sweeps without per-point times pass unchanged.

mod common;

use common::*;
use slam_core::nalgebra::{Point2, Point3, Vector3};
use slam_core::{LieGroup, ScanEvent, Se2, Se3, SensorEvent, TimedPoint, TimedScan, Timestamp};
use slam_pipeline::{DeskewMotion, Pipeline, PipelineConfig, PipelineOutput, Variant};

/// Sweeps at 20 Hz, each 40 ms long.
const PERIOD_S: f64 = 0.05;
const SWEEP_S: f64 = 0.04;
const N_POINTS: usize = 24;

/// The sensor's true pose at `t_s`: a constant twist of 1.5 m/s forward and 2.5 rad/s.
fn true_pose(t_s: f64) -> Se2 {
    Se2::exp(&(Vector3::new(1.5, 0.0, 2.5) * t_s))
}

/// Static points of the world, on a circle of 6 m around the start.
fn world_point(k: usize) -> Point2<f64> {
    let a = k as f64 * std::f64::consts::TAU / N_POINTS as f64;
    Point2::new(6.0 * a.cos(), 6.0 * a.sin())
}

fn lift(p: &Point2<f64>) -> Point3<f64> {
    Point3::new(p.x, p.y, 0.0)
}

/// Sweep `i` (stamped at its start): point `k` measured at its own time from the true pose
/// then, or (`timed = false`) every point at the stamp.
fn sweep(i: usize, timed: bool) -> SensorEvent {
    let stamp_s = PERIOD_S * i as f64;
    let points = (0..N_POINTS)
        .map(|k| {
            let dt_s = if timed { SWEEP_S * k as f64 / (N_POINTS - 1) as f64 } else { 0.0 };
            let pose = true_pose(stamp_s + dt_s);
            TimedPoint {
                t: secs(stamp_s + dt_s),
                p_in_sensor: lift(&pose.inverse().transform_point(&world_point(k))),
            }
        })
        .collect();
    SensorEvent::Scan(ScanEvent {
        scan: TimedScan::new(secs(stamp_s), points).expect("finite"),
        base_from_sensor: Se3::identity(),
        beams: N_POINTS,
        max_range_m: 30.0,
        odom_from_base: None,
    })
}

/// The world points as seen from the true pose at sweep `i`'s stamp.
fn seen_at_stamp(i: usize) -> Vec<Point2<f64>> {
    let pose = true_pose(PERIOD_S * i as f64);
    (0..N_POINTS).map(|k| pose.inverse().transform_point(&world_point(k))).collect()
}

fn max_error(a: &[Point2<f64>], b: &[Point2<f64>]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter().zip(b).map(|(p, q)| (p - q).norm()).fold(0.0, f64::max)
}

fn run_with(config: PipelineConfig, events: Vec<SensorEvent>) -> (PipelineOutput, TestStages) {
    let n = events.iter().filter(|e| matches!(e, SensorEvent::Scan(_))).count();
    let poses = (0..n).map(|i| true_pose(PERIOD_S * i as f64)).collect();
    let mut p = Pipeline::new(config, stages(FakeOdometry::new(poses, 4))).expect("valid");
    for e in events {
        p.push(e).expect("event accepted");
    }
    p.finish_with_stages().expect("finishes")
}

/// Six timed sweeps and wheel odometry at 200 Hz on the true motion (base = sensor), in time
/// order, a reading before a scan of the same time.
fn sweeps_with_odometry() -> Vec<SensorEvent> {
    let mut events: Vec<(Timestamp, SensorEvent)> =
        (0..6).map(|i| (secs(PERIOD_S * i as f64), sweep(i, true))).collect();
    for k in 0..=70 {
        let t = secs(0.005 * k as f64);
        events.push((t, odometry_event(t, true_pose(0.005 * k as f64))));
    }
    events.sort_by_key(|(t, e)| (*t, matches!(e, SensorEvent::Scan(_))));
    events.into_iter().map(|(_, e)| e).collect()
}

fn lloa() -> PipelineConfig {
    PipelineConfig { variant: Variant::Lloa, ..PipelineConfig::default() }
}

#[test]
fn constant_velocity_deskews_from_the_front_ends_poses_once_two_scans_back_exist() {
    let events = (0..8).map(|i| sweep(i, true)).collect();
    let (out, st) = run_with(lloa(), events);
    let d = out.summary.deskew;
    // the velocity needs a scan at least 0.1 s (two scans) before the latest: from scan 3 on
    assert_eq!((d.constant_velocity, d.no_motion, d.wheel_odometry), (5, 3, 0), "{d:?}");
    assert_eq!(st.deskewer.calls.len(), 5);
    for i in 0..8 {
        let seen = &st.odometry.seen_points[i];
        let err = max_error(seen, &seen_at_stamp(i));
        if i < 3 {
            assert!(err > 0.05, "scan {i} is passed as measured (skewed by {err} m)");
        } else {
            // the replayed poses lie on the constant twist, so the deskew is exact
            assert!(err < 1e-7, "scan {i} deskewed to its stamp: {err} m");
        }
    }
    // the knots span the sweep and put the stamp's pose at the identity
    let (reference, knots) = &st.deskewer.calls[0];
    assert_eq!(*reference, secs(3.0 * PERIOD_S));
    assert_eq!(knots.len(), 2);
    assert_eq!(knots[0].t, secs(3.0 * PERIOD_S));
    assert_eq!(knots[1].t, secs(3.0 * PERIOD_S + SWEEP_S));
    assert!(knots[0].pose.log().norm() < 1e-12);
    assert!(out.summary.deskew.describe().contains("constant velocity: 5"));
}

#[test]
fn wheel_odometry_over_the_sweep_gives_the_knots_and_the_scan_waits_for_it() {
    // odometry at 200 Hz on the true motion (base = sensor), pushed in time order with the
    // scans (a reading before a scan of the same time): a scan arrives at its stamp, before
    // the readings that cover its sweep, so it is deskewed with them only if it waits
    let events = sweeps_with_odometry();
    let (out, st) = run_with(lloa(), events);
    let d = out.summary.deskew;
    assert_eq!((d.wheel_odometry, d.constant_velocity, d.no_motion), (6, 0, 0), "{d:?}");
    for i in 0..6 {
        let err = max_error(&st.odometry.seen_points[i], &seen_at_stamp(i));
        // geodesic interpolation between readings of a constant twist is exact
        assert!(err < 1e-7, "scan {i}: {err} m");
    }
    // the knots: the sweep's ends and the readings strictly inside it (5 ms apart over 40 ms)
    let (_, knots) = &st.deskewer.calls[2];
    assert_eq!(knots.len(), 9);
    assert_eq!(knots[0].t, secs(0.1));
    assert_eq!(knots[8].t, secs(0.14));
}

#[test]
fn constant_velocity_mode_ignores_the_wheel_odometry() {
    let mut config = lloa();
    config.deskew.motion = DeskewMotion::ConstantVelocity;
    let events = sweeps_with_odometry();
    let (out, _) = run_with(config, events);
    let d = out.summary.deskew;
    assert_eq!((d.wheel_odometry, d.constant_velocity, d.no_motion), (0, 3, 3), "{d:?}");
}

#[test]
fn sweeps_without_point_times_or_with_deskew_off_pass_unchanged() {
    let (out, st) = run_with(lloa(), (0..5).map(|i| sweep(i, false)).collect());
    assert_eq!(out.summary.deskew.no_times, 5);
    assert_eq!(out.summary.deskew.describe(), "none: no per-point times");
    assert!(st.deskewer.calls.is_empty());
    for i in 0..5 {
        assert!(max_error(&st.odometry.seen_points[i], &seen_at_stamp(i)) < 1e-12);
    }

    let mut config = lloa();
    config.deskew.motion = DeskewMotion::Off;
    let (out, st) = run_with(config, (0..5).map(|i| sweep(i, true)).collect());
    assert_eq!(out.summary.deskew.off, 5);
    assert_eq!(out.summary.deskew.describe(), "off");
    assert!(st.deskewer.calls.is_empty());
    let SensorEvent::Scan(raw) = sweep(4, true) else { unreachable!() };
    let raw: Vec<Point2<f64>> =
        raw.scan.points.iter().map(|p| Point2::new(p.p_in_sensor.x, p.p_in_sensor.y)).collect();
    assert_eq!(st.odometry.seen_points[4], raw);
}

#[test]
fn a_bad_velocity_baseline_is_a_config_error_naming_the_key() {
    let mut config = lloa();
    config.deskew.velocity_baseline_s = 0.0;
    let err = config.validate().expect_err("not positive");
    assert!(err.to_string().contains("deskew.velocity_baseline_s"), "{err}");
}
