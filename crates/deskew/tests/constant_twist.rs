//! Acceptance: under an exact constant twist the deskewed points equal the analytic
//! `Exp((t − t_ref)·ξ)·p` to 1e-9 (exact path, f64), against nalgebra's matrix exponential and
//! the closed-form circle; the table path is within its bound (B1); KISS-ICP's prior; the
//! geodesic/decoupled difference of theory.md §B.2.

mod common;

use common::{apply4, dist, expm_twist, norm, sweep};
use deskew::bound::table_error_bound;
use deskew::{
    ConstantVelocity, DeskewConfig, Deskewer, Interpolation, PointTimes, Reference, Sampling,
};
use slam_core::nalgebra::{Vector3, Vector6};
use slam_core::{LieGroup, MotionModel, Se3, So3, TimeDelta, Timestamp};

const START: Timestamp = Timestamp::from_nanos(1_700_000_000_123_456_789);
const SPAN_NS: i64 = 100_000_000;

fn twists() -> Vec<Vector6<f64>> {
    vec![
        Vector6::new(0.0, 0.0, 0.5, 10.0, 0.0, 0.0),
        Vector6::new(0.3, -0.7, 1.9, 14.0, -2.0, 0.7),
        Vector6::new(-2.5, 1.0, 0.2, -3.0, 20.0, -1.5),
        Vector6::new(1e-9, 0.0, 0.0, 0.0, 0.0, 5.0),
        Vector6::zeros(),
    ]
}

fn reference_time(reference: Reference, times: &[Timestamp]) -> Timestamp {
    let (lo, hi) = (*times.iter().min().unwrap(), *times.iter().max().unwrap());
    match reference {
        Reference::Start => lo,
        Reference::End => hi,
        Reference::Mid => {
            Timestamp::from_nanos(lo.as_nanos() + (hi.as_nanos() - lo.as_nanos()) / 2)
        }
        Reference::At(t) => t,
    }
}

#[test]
fn exact_path_matches_the_matrix_exponential_to_1e_9() {
    let (points, times) = sweep(2000, 120.0, START, SPAN_NS, 1);
    for (k, twist) in twists().iter().enumerate() {
        let anchor = Timestamp::from_nanos(START.as_nanos() - 37_000_000);
        let model =
            ConstantVelocity::from_body_twist(twist, anchor, Interpolation::Geodesic).unwrap();
        for reference in [Reference::Start, Reference::Mid, Reference::End, Reference::At(anchor)] {
            let config =
                DeskewConfig { reference, sampling: Sampling::PerPoint, ..Default::default() };
            let deskewer = Deskewer::new(model, config);
            let mut out = points.clone();
            let report = deskewer.deskew_in_place(&mut out, PointTimes::Absolute(&times)).unwrap();
            let t_ref = reference_time(reference, &times);
            assert_eq!(report.reference_time, t_ref);
            for ((p, q), t) in points.iter().zip(&out).zip(&times) {
                let expected = apply4(&expm_twist(twist, t.seconds_since(t_ref)), *p);
                let err = dist(*q, expected);
                assert!(err <= 1e-9, "twist {k} {reference:?}: error {err:e} at t = {t}");
            }
            // The same through the parallel path, bit for bit.
            let mut par = points.clone();
            deskewer.par_deskew_in_place(&mut par, PointTimes::Absolute(&times)).unwrap();
            assert_eq!(par, out);
        }
    }
}

#[test]
fn a_planar_circle_matches_its_closed_form() {
    // Yaw rate w and forward speed v: the sensor at τ is at (v/w)(sin wτ, 1 − cos wτ) heading wτ.
    let (w, v) = (0.8, 12.0);
    let twist = Vector6::new(0.0, 0.0, w, v, 0.0, 0.0);
    let model = ConstantVelocity::from_body_twist(&twist, START, Interpolation::Geodesic).unwrap();
    let (points, times) = sweep(500, 60.0, START, SPAN_NS, 2);
    let config = DeskewConfig {
        reference: Reference::Start,
        sampling: Sampling::PerPoint,
        ..Default::default()
    };
    let mut out = points.clone();
    Deskewer::new(model, config).deskew_in_place(&mut out, PointTimes::Absolute(&times)).unwrap();
    for ((p, q), t) in points.iter().zip(&out).zip(&times) {
        let tau = t.seconds_since(START);
        let (c, s) = ((w * tau).cos(), (w * tau).sin());
        let expected =
            [c * p[0] - s * p[1] + v / w * s, s * p[0] + c * p[1] + v / w * (1.0 - c), p[2]];
        assert!(dist(*q, expected) <= 1e-9, "{q:?} vs {expected:?}");
    }
}

#[test]
fn table_path_is_within_the_bound_and_the_bound_is_sharp() {
    let (points, times) = sweep(20_000, 100.0, START, SPAN_NS, 3);
    for twist in twists() {
        let model =
            ConstantVelocity::from_body_twist(&twist, START, Interpolation::Geodesic).unwrap();
        for segment_ns in [250_000, 1_000_000, 7_000_000] {
            let segment = TimeDelta::from_nanos(segment_ns);
            let table = Deskewer::new(
                model,
                DeskewConfig { sampling: Sampling::Table { segment }, ..Default::default() },
            );
            let exact = Deskewer::new(
                model,
                DeskewConfig { sampling: Sampling::PerPoint, ..Default::default() },
            );
            let times = PointTimes::Absolute(&times);
            let (mut a, mut b) = (points.clone(), points.clone());
            table.deskew_in_place(&mut a, times).unwrap();
            exact.deskew_in_place(&mut b, times).unwrap();
            let mut worst_ratio = 0.0f64;
            for ((p, qa), qb) in points.iter().zip(&a).zip(&b) {
                let bound =
                    table_error_bound(&model.motion_bounds(), segment_ns as f64 * 1e-9, norm(*p));
                let err = dist(*qa, *qb);
                assert!(
                    err <= bound * (1.0 + 1e-9) + 1e-12 * (1.0 + norm(*p)),
                    "{err:e} > {bound:e}"
                );
                if bound > 1e-12 {
                    worst_ratio = worst_ratio.max(err / bound);
                }
            }
            // Sharp: some point comes close to the bound whenever the motion rotates.
            if twist.fixed_rows::<3>(0).norm() > 0.1 {
                assert!(worst_ratio > 0.5, "the bound is loose: worst ratio {worst_ratio}");
            }
        }
    }
}

#[test]
fn a_fine_table_reaches_1e_9() {
    // (B1) below 1e-9 at 50 m for 1 rad/s and 10 m/s needs h ≤ √(8e-9/60) ≈ 11 µs.
    let twist = Vector6::new(0.0, 0.6, 0.8, 10.0, 0.0, 0.0);
    let model = ConstantVelocity::from_body_twist(&twist, START, Interpolation::Geodesic).unwrap();
    let segment = TimeDelta::from_nanos(10_000);
    let (points, times) = sweep(3000, 50.0, START, SPAN_NS, 4);
    let mut out = points.clone();
    let config = DeskewConfig { sampling: Sampling::Table { segment }, ..Default::default() };
    let report = Deskewer::new(model, config)
        .deskew_in_place(&mut out, PointTimes::Absolute(&times))
        .unwrap();
    assert_eq!(report.n_segments, 10_000);
    let t_ref = reference_time(Reference::End, &times);
    for ((p, q), t) in points.iter().zip(&out).zip(&times) {
        let expected = apply4(&expm_twist(&twist, t.seconds_since(t_ref)), *p);
        assert!(dist(*q, expected) <= 1e-9);
    }
}

#[test]
fn kiss_icp_prior_is_exp_of_s_minus_one_times_log_delta() {
    let delta =
        Se3::new(So3::exp(&Vector3::new(0.01, -0.02, 0.06)), Vector3::new(1.1, 0.05, -0.02));
    let end = Timestamp::from_nanos(START.as_nanos() + SPAN_NS);
    let model = ConstantVelocity::from_relative_motion(&delta, START, end, Interpolation::Geodesic)
        .unwrap();
    let (points, mut times) = sweep(400, 80.0, START, SPAN_NS, 5);
    times[0] = START;
    times[1] = end;
    let config = DeskewConfig {
        reference: Reference::End,
        sampling: Sampling::PerPoint,
        ..Default::default()
    };
    let mut out = points.clone();
    Deskewer::new(model, config).deskew_in_place(&mut out, PointTimes::Absolute(&times)).unwrap();
    let log = delta.log();
    for ((p, q), t) in points.iter().zip(&out).zip(&times) {
        let s = t.seconds_since(START) / end.seconds_since(START);
        let expected = Se3::exp(&(log * (s - 1.0))).transform_point(&common::p3(*p));
        assert!(dist(*q, [expected.x, expected.y, expected.z]) <= 1e-9);
    }
}

#[test]
fn geodesic_and_decoupled_differ_by_the_sagitta() {
    // theory.md §B.2: 10 m/s, 0.5 rad/s, 0.1 s: 6.25 mm at mid-sweep between the same end poses.
    let end = Timestamp::from_nanos(START.as_nanos() + SPAN_NS);
    let twist = Vector6::new(0.0, 0.0, 0.5, 10.0, 0.0, 0.0);
    let delta = Se3::exp(&(twist * 0.1));
    let geo = ConstantVelocity::from_relative_motion(&delta, START, end, Interpolation::Geodesic)
        .unwrap();
    let dec = ConstantVelocity::from_relative_motion(&delta, START, end, Interpolation::Decoupled)
        .unwrap();
    let mid = Timestamp::from_nanos(START.as_nanos() + SPAN_NS / 2);
    let (a, b) = (geo.fixed_from_sensor(mid).unwrap(), dec.fixed_from_sensor(mid).unwrap());
    let gap = (a.translation() - b.translation()).norm();
    assert!((gap - 20.0 * (1.0 - 0.025f64.cos())).abs() < 1e-6, "{gap}");
    assert!((gap - 6.25e-3).abs() < 1e-5);
    assert!(a.rotation().between(b.rotation()).log().norm() < 1e-12);
    // Both reproduce the end pose.
    for m in [geo, dec] {
        let e = m.fixed_from_sensor(end).unwrap();
        assert!((e.translation() - delta.translation()).norm() < 1e-12);
        assert!(e.rotation().between(delta.rotation()).log().norm() < 1e-12);
    }
    // Decoupled from a twist: constant angular rate, velocity constant in the anchor frame.
    let dec_twist =
        ConstantVelocity::from_body_twist(&twist, START, Interpolation::Decoupled).unwrap();
    let p = dec_twist.fixed_from_sensor(mid).unwrap();
    assert!((p.translation() - Vector3::new(0.5, 0.0, 0.0)).norm() < 1e-12);
    assert!((p.rotation().log() - Vector3::new(0.0, 0.0, 0.025)).norm() < 1e-12);
}

#[test]
fn a_given_reference_time_outside_the_sweep_is_allowed() {
    let twist = Vector6::new(0.1, 0.2, 0.3, 1.0, 2.0, 3.0);
    let model = ConstantVelocity::from_body_twist(&twist, START, Interpolation::Geodesic).unwrap();
    let (points, times) = sweep(300, 30.0, START, SPAN_NS, 6);
    let node = Timestamp::from_nanos(START.as_nanos() + 250_000_000);
    for sampling in [Sampling::PerPoint, Sampling::default()] {
        let config =
            DeskewConfig { reference: Reference::At(node), sampling, ..Default::default() };
        let mut out = points.clone();
        Deskewer::new(model, config)
            .deskew_in_place(&mut out, PointTimes::Absolute(&times))
            .unwrap();
        for ((p, q), t) in points.iter().zip(&out).zip(&times) {
            let expected = apply4(&expm_twist(&twist, t.seconds_since(node)), *p);
            assert!(dist(*q, expected) <= 1e-4);
        }
    }
}
