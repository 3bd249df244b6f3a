//! Loop closure: a right candidate is accepted with the right relative pose, a similar-looking
//! but different place is rejected, candidates follow the estimate and its uncertainty.

mod common;

use std::f64::consts::TAU;

use lidar_odometry::{LidarError, LoopClosureConfig, LoopDetector, World};
use nalgebra::{DMatrix, Point2};
use slam_core::{LieGroup, LoopCloser, Se2, Timestamp};

fn config() -> LoopClosureConfig {
    LoopClosureConfig { skip_recent_keyframes: 5, ..LoopClosureConfig::default() }
}

/// A different room of the same size: the same outer rectangle and pillar as
/// [`common::room`]'s bounding box, but no alcove, no cut corner and other furniture.
fn look_alike() -> World {
    let mut w = World::new();
    w.add_box(-4.0, -3.0, 6.0, 3.0);
    w.add_box(1.0, 0.5, 1.6, 1.1);
    w.add_box(3.0, -2.0, 3.4, -1.0);
    w.add_segment(Point2::new(-4.0, 0.5), Point2::new(-2.5, 0.5));
    w
}

/// Keyframes 0..20 along the room with their true poses, then ten elsewhere (another room far
/// away), so that the room's keyframes are old enough to be candidates.
fn detector_with_room(cfg: LoopClosureConfig) -> (LoopDetector, Vec<Se2>) {
    let room = common::room();
    let mut far = World::new();
    far.add_box(96.0, -3.0, 104.0, 3.0).add_box(99.0, 0.0, 99.5, 1.0);
    let mut det = LoopDetector::new(cfg).unwrap();
    let mut rng = slam_testkit::rng(21);
    let mut poses = Vec::new();
    for i in 0..30u64 {
        let (world, pose) = if i < 20 {
            (
                &room,
                Se2::new(
                    -2.5 + 0.4 * i as f64,
                    -0.8 + 0.05 * i as f64,
                    0.1 * (i as f64 * 0.7).sin(),
                ),
            )
        } else {
            (&far, Se2::new(97.0 + 0.3 * (i - 20) as f64, -1.0, 0.0))
        };
        let scan =
            common::noisy(&world.scan(&pose, 181, std::f64::consts::PI, 30.0), 0.01, &mut rng);
        det.add_keyframe(i, Timestamp::from_nanos(i as i64 * 1_000_000_000), &scan, &pose).unwrap();
        poses.push(pose);
    }
    (det, poses)
}

#[test]
fn a_right_candidate_is_accepted_with_the_right_relative_pose() {
    let (mut det, poses) = detector_with_room(config());
    let truth = Se2::new(0.6, -0.2, 0.3); // facing back along the room
    let mut rng = slam_testkit::rng(22);
    let scan = common::noisy(
        &common::room().scan(&truth, 181, std::f64::consts::PI, 30.0),
        0.01,
        &mut rng,
    );
    // the estimate has drifted by 0.5 m and 8°
    let estimate = truth.compose(&Se2::new(0.4, -0.3, 0.14));
    det.add_keyframe(100, Timestamp::from_nanos(200_000_000_000), &scan, &estimate).unwrap();
    let closures = det.detect(100, &()).unwrap();
    assert!(!closures.is_empty(), "no closure: {:?}", det.last_reports());
    for c in &closures {
        let expect = poses[c.matched as usize].inverse().compose(&truth);
        let d = expect.inverse().compose(&c.matched_from_query);
        assert!(
            d.translation().norm() < 0.02 && d.angle_rad().abs() < 0.005,
            "closure {c:?} off by {d:?}"
        );
        assert_eq!(c.query, 100);
        assert!(c.score >= config().min_score);
        let info = &c.information;
        assert_eq!((info.nrows(), info.ncols()), (3, 3));
        assert!(info.clone().symmetric_eigen().eigenvalues.min() > 0.0);
    }
}

#[test]
fn a_similar_looking_but_different_place_is_rejected() {
    let (mut det, _) = detector_with_room(config());
    // the robot is in the look-alike room, but its estimate puts it right in the first room
    let truth = Se2::new(0.6, -0.2, 0.3);
    let mut rng = slam_testkit::rng(23);
    let scan =
        common::noisy(&look_alike().scan(&truth, 181, std::f64::consts::PI, 30.0), 0.01, &mut rng);
    det.add_keyframe(100, Timestamp::from_nanos(200_000_000_000), &scan, &truth).unwrap();
    let closures = det.detect(100, &()).unwrap();
    assert!(closures.is_empty(), "false closure accepted: {closures:?} {:?}", det.last_reports());
    let reports = det.last_reports();
    assert!(!reports.is_empty(), "the candidates were not even tried");
    assert!(reports.iter().all(|r| r.rejected.is_some()), "{reports:?}");
}

#[test]
fn candidates_follow_the_estimate_and_its_uncertainty() {
    let (mut det, _) = detector_with_room(config());
    let truth = Se2::new(0.6, -0.2, 0.3);
    let scan = common::room().scan(&truth, 181, std::f64::consts::PI, 30.0);
    // the estimate is 8 m off: outside the default 3 m window, so nothing is tried
    let estimate = Se2::new(0.6, 7.8, 2.0);
    det.add_keyframe(100, Timestamp::from_nanos(200_000_000_000), &scan, &estimate).unwrap();
    assert!(det.detect(100, &()).unwrap().is_empty());
    assert!(det.last_reports().is_empty());
    // with a 2 m position σ, the window grows to 3 + 3·2 m: candidates are tried
    let cov = DMatrix::from_diagonal(&nalgebra::DVector::from_vec(vec![4.0, 4.0, 0.01]));
    det.detect(100, &cov).unwrap();
    assert!(!det.last_reports().is_empty());
    // the most recent keyframes are never candidates, and the far room is not near
    assert!(det.last_reports().iter().all(|r| r.matched < 20), "{:?}", det.last_reports());
    // a pose update moves the candidates: put the whole room where the estimate is
    let moved: Vec<_> =
        (0..20u64).map(|i| (i, Se2::new(0.0, 8.0, 0.0).compose(&det.pose(i).unwrap()))).collect();
    det.update_poses(&moved);
    let closures = det.detect(100, &()).unwrap();
    assert!(!det.last_reports().is_empty());
    drop(closures);
}

#[test]
fn bad_input_is_an_error() {
    let (mut det, _) = detector_with_room(config());
    assert!(matches!(det.detect(77, &()), Err(LidarError::UnknownKeyframe { id: 77 })));
    let err = det.add_keyframe(3, Timestamp::from_nanos(0), &[], &Se2::identity()).unwrap_err();
    assert!(matches!(err, LidarError::KeyframeOrder { id: 3, last: 29 }), "{err}");
    let bad = DMatrix::from_element(2, 2, 1.0);
    assert!(det.detect(29, &bad).is_err());
    let nan = [Point2::new(f64::NAN, 1.0)];
    assert!(det.add_keyframe(40, Timestamp::from_nanos(0), &nan, &Se2::identity()).is_err());
    let cfg = LoopClosureConfig { min_score: 2.0, ..LoopClosureConfig::default() };
    assert!(LoopDetector::new(cfg).is_err());
}

#[test]
fn detection_is_deterministic() {
    let run = || {
        let (mut det, _) = detector_with_room(config());
        let truth = Se2::new(0.6, -0.2, 0.3);
        let scan = common::room().scan(&truth, 181, std::f64::consts::PI, 30.0);
        let estimate = truth.compose(&Se2::new(0.3, 0.2, -0.1));
        det.add_keyframe(100, Timestamp::from_nanos(1), &scan, &estimate).unwrap();
        det.detect(100, &()).unwrap()
    };
    assert_eq!(run(), run());
    let _ = TAU;
}

#[test]
fn the_refinement_checks_reject_the_look_alike_even_without_a_score_threshold() {
    let cfg = LoopClosureConfig { min_score: 0.0, ..config() };
    let (mut det, _) = detector_with_room(cfg);
    let truth = Se2::new(0.6, -0.2, 0.3);
    let mut rng = slam_testkit::rng(23);
    let scan =
        common::noisy(&look_alike().scan(&truth, 181, std::f64::consts::PI, 30.0), 0.01, &mut rng);
    det.add_keyframe(100, Timestamp::from_nanos(200_000_000_000), &scan, &truth).unwrap();
    let closures = det.detect(100, &()).unwrap();
    assert!(closures.is_empty(), "false closure accepted: {closures:?} {:?}", det.last_reports());
    assert!(
        det.last_reports().iter().all(|r| r.inlier_ratio.is_some()),
        "{:?}",
        det.last_reports()
    );
}

/// A 2 m wide corridor along x with one shallow niche (0.8 m wide, `depth_m` deep) in its
/// upper wall at x ∈ [0, 0.8]: the niche's sides are all that fixes x.
fn corridor_with_niche(depth_m: f64) -> World {
    let mut w = World::new();
    let (a, b) = (0.0, 0.8);
    w.add_segment(Point2::new(-40.0, -1.0), Point2::new(40.0, -1.0));
    w.add_segment(Point2::new(-40.0, 1.0), Point2::new(a, 1.0));
    w.add_segment(Point2::new(a, 1.0), Point2::new(a, 1.0 + depth_m));
    w.add_segment(Point2::new(a, 1.0 + depth_m), Point2::new(b, 1.0 + depth_m));
    w.add_segment(Point2::new(b, 1.0 + depth_m), Point2::new(b, 1.0));
    w.add_segment(Point2::new(b, 1.0), Point2::new(40.0, 1.0));
    w
}

/// Closures of a query 2 m before the niche against keyframes along the corridor, with the
/// estimate 0.3 m behind the truth; `(closures, x error of each closure (m))`.
fn corridor_closures(cfg: LoopClosureConfig, depth_m: f64) -> (usize, Vec<f64>, Vec<String>) {
    let world = corridor_with_niche(depth_m);
    let mut far = World::new();
    far.add_box(96.0, -3.0, 104.0, 3.0).add_box(99.0, 0.0, 99.5, 1.0);
    let mut det = LoopDetector::new(cfg).unwrap();
    let mut rng = slam_testkit::rng(31);
    let mut poses = Vec::new();
    for i in 0..30u64 {
        let (w, pose) = if i < 20 {
            (&world, Se2::new(-6.0 + 0.3 * i as f64, 0.05 * (i as f64).sin(), 0.0))
        } else {
            (&far, Se2::new(97.0 + 0.3 * (i - 20) as f64, -1.0, 0.0))
        };
        let scan = common::noisy(&w.scan(&pose, 181, std::f64::consts::PI, 30.0), 0.01, &mut rng);
        det.add_keyframe(i, Timestamp::from_nanos(i as i64 * 1_000_000_000), &scan, &pose).unwrap();
        poses.push(pose);
    }
    let truth = Se2::new(-2.0, 0.1, 0.05);
    let scan = common::noisy(&world.scan(&truth, 181, std::f64::consts::PI, 30.0), 0.01, &mut rng);
    let estimate = truth.compose(&Se2::new(-0.3, 0.0, 0.0));
    det.add_keyframe(100, Timestamp::from_nanos(200_000_000_000), &scan, &estimate).unwrap();
    let closures = det.detect(100, &()).unwrap();
    let errors = closures
        .iter()
        .map(|c| {
            let expect = poses[c.matched as usize].inverse().compose(&truth);
            (expect.inverse().compose(&c.matched_from_query)).translation().x.abs()
        })
        .collect();
    let reasons = det.last_reports().iter().filter_map(|r| r.rejected.clone()).collect();
    (closures.len(), errors, reasons)
}

#[test]
fn a_closure_that_only_a_shallow_niche_fixes_along_a_corridor_is_rejected() {
    // A 0.1 m niche seen from 2 m leaves the registration's Gauss-Newton matrix an eigenvalue
    // ratio of about 0.004 along the corridor's axis: above the odometry's degeneracy test
    // (0.002), but weak enough that one scan registered to another of this corridor lands
    // 3.5-5 cm off along the axis, and a closure has no motion guess to hold the axis. The loop
    // closer's own test (0.01) rejects it. (The ambiguity
    // test, which a flat corridor fails too, is off here: each check must hold on its own.)
    let config = || LoopClosureConfig { max_runner_up_ratio: 1.0, ..config() };
    let (n, _, reasons) = corridor_closures(config(), 0.1);
    assert_eq!(n, 0, "{reasons:?}");
    assert!(reasons.iter().any(|r| r.contains("degenerate")), "{reasons:?}");
    // with the odometry's threshold the same closure is taken
    let loose = LoopClosureConfig {
        icp: lidar_odometry::IcpConfig {
            degeneracy_eigen_ratio: 0.002,
            ..LoopClosureConfig::default().icp
        },
        ..config()
    };
    let (n, _, reasons) = corridor_closures(loose, 0.1);
    assert!(n > 0, "{reasons:?}");
    // a deep niche fixes the axis: its closure is taken, and right
    let (n, errors, reasons) = corridor_closures(config(), 0.5);
    assert!(n > 0, "{reasons:?}");
    assert!(errors.iter().all(|e| *e < 0.02), "{errors:?}");
}

/// Per query: the matched keyframes of its closures, the candidates it verified.
type QueryOutcome = (Vec<u64>, Vec<u64>);

/// Queries `ids` in turn at their true poses (the estimate is the truth), the scans from their
/// worlds; returns per query the matched keyframes of its closures and the candidates it
/// verified, and how many candidates were skipped as near a recent closure.
fn query_sequence(
    cfg: LoopClosureConfig,
    queries: &[(u64, Se2, &World)],
) -> (Vec<QueryOutcome>, usize) {
    let (mut det, _) = detector_with_room(cfg);
    let mut rng = slam_testkit::rng(31);
    let mut out = Vec::new();
    for (id, truth, world) in queries {
        let scan =
            common::noisy(&world.scan(truth, 181, std::f64::consts::PI, 30.0), 0.01, &mut rng);
        det.add_keyframe(*id, Timestamp::from_nanos(*id as i64 * 1_000_000_000), &scan, truth)
            .unwrap();
        let closures = det.detect(*id, &()).unwrap();
        let verified = det.last_reports().iter().map(|r| r.matched).collect();
        out.push((closures.iter().map(|c| c.matched).collect(), verified));
    }
    (out, det.skipped_near_closures())
}

#[test]
fn a_place_closed_by_a_recent_query_is_not_verified_again_but_another_place_is() {
    let room = common::room();
    let mut far = World::new();
    far.add_box(96.0, -3.0, 104.0, 3.0).add_box(99.0, 0.0, 99.5, 1.0);
    // two queries in the room, one in the far room, then the room again after the window
    let queries = [
        (100, Se2::new(0.6, -0.2, 0.3), &room),
        (101, Se2::new(0.8, -0.15, 0.3), &room),
        (102, Se2::new(97.6, -1.0, 0.0), &far),
        (106, Se2::new(0.9, -0.1, 0.3), &room),
    ];
    let near = |a: &[u64], b: &[u64]| a.iter().any(|x| b.iter().any(|y| x.abs_diff(*y) <= 3));
    let (q, skipped) =
        query_sequence(LoopClosureConfig { recent_closure_keyframes: 3, ..config() }, &queries);
    assert!(!q[0].0.is_empty(), "the first revisit is closed: {q:?}");
    assert!(skipped > 0);
    assert!(!near(&q[1].1, &q[0].0), "the next query verifies nothing near those: {q:?}");
    assert!(!q[2].0.is_empty(), "another place is still closed: {q:?}");
    assert!(near(&q[3].1, &q[0].0), "the room again, 6 queries later, is verified: {q:?}");
    // without the rule, the next query verifies the same place again
    let (all, skipped) =
        query_sequence(LoopClosureConfig { recent_closure_keyframes: 0, ..config() }, &queries);
    assert_eq!(skipped, 0);
    assert!(near(&all[1].1, &all[0].0), "{all:?}");
    assert!(all.iter().all(|(c, _)| !c.is_empty()), "{all:?}");
}

/// A back end's relative uncertainty as a table: `σ_xy`, `σ_θ` per candidate id range; the
/// query's own drift since its last closure small (5 cm).
struct PerCandidate(Vec<(std::ops::Range<u64>, f64, f64)>);

fn diagonal(s: f64, t: f64) -> DMatrix<f64> {
    DMatrix::from_diagonal(&nalgebra::DVector::from_vec(vec![s * s, s * s, t * t]))
}

impl slam_core::RelativeUncertainty for PerCandidate {
    fn relative_covariance(&self, _query: u64, candidate: u64) -> Option<DMatrix<f64>> {
        let (_, s, t) = self.0.iter().find(|(r, _, _)| r.contains(&candidate))?;
        Some(diagonal(*s, *t))
    }
    fn query_covariance(&self, _query: u64) -> Option<DMatrix<f64>> {
        Some(diagonal(0.05, 0.01))
    }
}

/// The room revisited after a long detour: the estimate is 2.6 m off the truth, across the
/// room (the nearest keyframes are within the 3 m radius, the truth beyond a 2 m window). The query has just closed a loop elsewhere (the far room, `σ` 5 cm), so the drift
/// since the last closure anywhere is small; relative to the room, last seen before the
/// detour, it is 1.5 m.
fn detour_query(det: &mut LoopDetector, id: u64, truth: Se2, seed: u64) {
    let mut rng = slam_testkit::rng(seed);
    let scan = common::noisy(
        &common::room().scan(&truth, 181, std::f64::consts::PI, 30.0),
        0.01,
        &mut rng,
    );
    let estimate = Se2::new(0.0, 2.6, 0.08).compose(&truth);
    det.add_keyframe(id, Timestamp::from_nanos(id as i64 * 1_000_000_000), &scan, &estimate)
        .unwrap();
}

fn drift_since_last_closure() -> DMatrix<f64> {
    diagonal(0.05, 0.01)
}

fn relative_to_room() -> PerCandidate {
    PerCandidate(vec![(0..20, 1.5, 0.05), (20..u64::MAX, 0.05, 0.01)])
}

#[test]
fn a_revisit_after_a_long_detour_is_closed_with_the_relative_window_and_missed_with_the_drift() {
    let truth = Se2::new(0.6, -0.2, 0.3);
    // with the drift since the last closure the window is 2 m: the room is tried, not matched
    let (mut det, _) = detector_with_room(config());
    detour_query(&mut det, 100, truth, 41);
    assert!(det.detect(100, &drift_since_last_closure()).unwrap().is_empty());
    assert!(det.last_reports().iter().any(|r| r.matched < 20), "{:?}", det.last_reports());
    // relative to the room the window is 3·1.5 m (at most 4), and the closure is right
    let (mut det, poses) = detector_with_room(config());
    detour_query(&mut det, 100, truth, 41);
    let closures = det.detect(100, &relative_to_room()).unwrap();
    assert!(!closures.is_empty(), "{:?}", det.last_reports());
    for c in &closures {
        let expect = poses[c.matched as usize].inverse().compose(&truth);
        let d = expect.inverse().compose(&c.matched_from_query);
        assert!(d.translation().norm() < 0.02, "closure {c:?} off by {d:?}");
    }
}

#[test]
fn a_revisit_missed_once_is_found_by_a_later_keyframe() {
    let (mut det, poses) = detector_with_room(config());
    // the first keyframe back in the room sees a person-sized blob and little else: rejected
    let mut rng = slam_testkit::rng(43);
    let truth = Se2::new(0.6, -0.2, 0.3);
    let mut blob = World::new();
    blob.add_box(1.0, -0.4, 1.4, 0.0);
    let scan = common::noisy(&blob.scan(&truth, 181, std::f64::consts::PI, 30.0), 0.01, &mut rng);
    let estimate = Se2::new(0.0, 2.6, 0.08).compose(&truth);
    det.add_keyframe(100, Timestamp::from_nanos(100_000_000_000), &scan, &estimate).unwrap();
    assert!(det.detect(100, &relative_to_room()).unwrap().is_empty());
    assert!(det.last_reports().iter().any(|r| r.matched < 20), "the room was tried");
    // the next keyframe, still as uncertain relative to the room, closes it
    let truth = Se2::new(1.0, -0.1, 0.25);
    detour_query(&mut det, 101, truth, 44);
    let closures = det.detect(101, &relative_to_room()).unwrap();
    assert!(closures.iter().any(|c| c.matched < 20), "{:?}", det.last_reports());
    for c in &closures {
        let expect = poses[c.matched as usize].inverse().compose(&truth);
        assert!(expect.inverse().compose(&c.matched_from_query).translation().norm() < 0.02);
    }
}

#[test]
fn redundant_candidates_are_skipped_and_informative_ones_verified() {
    // the room's second half is tied to the query by earlier closures (σ 1 cm), its first
    // half is not (σ 0.3 m): only the first half is worth a verification
    let tied = PerCandidate(vec![(0..10, 0.3, 0.02), (10..u64::MAX, 0.01, 0.003)]);
    let truth = Se2::new(1.3, -0.2, 0.3);
    let query = |cfg: LoopClosureConfig| {
        let (mut det, _) = detector_with_room(cfg);
        let mut rng = slam_testkit::rng(45);
        let scan = common::noisy(
            &common::room().scan(&truth, 181, std::f64::consts::PI, 30.0),
            0.01,
            &mut rng,
        );
        det.add_keyframe(100, Timestamp::from_nanos(100_000_000_000), &scan, &truth).unwrap();
        let closures = det.detect(100, &tied).unwrap();
        let verified: Vec<u64> = det.last_reports().iter().map(|r| r.matched).collect();
        (closures.iter().map(|c| c.matched).collect::<Vec<_>>(), verified, det.skipped_redundant())
    };
    let (closures, verified, skipped) = query(config());
    assert!(skipped > 0);
    assert!(verified.iter().all(|m| *m < 10), "a tied place was verified: {verified:?}");
    assert!(closures.iter().any(|m| *m < 10), "{closures:?} {verified:?}");
    // without the test the nearest (tied) place is verified first, and closed again
    let (closures, verified, skipped) =
        query(LoopClosureConfig { min_information_gain_nats: 0.0, ..config() });
    assert_eq!(skipped, 0);
    assert!(verified[0] >= 10 && closures.contains(&verified[0]), "{verified:?} {closures:?}");
}

#[test]
fn a_query_stops_verifying_at_max_closures_per_query() {
    let truth = Se2::new(0.6, -0.2, 0.3);
    let query = |cfg: LoopClosureConfig| {
        let (mut det, _) = detector_with_room(cfg);
        let mut rng = slam_testkit::rng(47);
        let scan = common::noisy(
            &common::room().scan(&truth, 181, std::f64::consts::PI, 30.0),
            0.01,
            &mut rng,
        );
        det.add_keyframe(100, Timestamp::from_nanos(100_000_000_000), &scan, &truth).unwrap();
        let closures = det.detect(100, &()).unwrap().len();
        (closures, det.last_reports().len())
    };
    // every candidate verified: the room's places all close
    let (all, verified_all) = query(LoopClosureConfig { max_closures_per_query: 0, ..config() });
    assert!(all >= 2 && verified_all >= all, "{all} closures of {verified_all}");
    // one closure, and nothing verified after it; two by default
    let (one, verified_one) = query(LoopClosureConfig { max_closures_per_query: 1, ..config() });
    assert_eq!((one, verified_one), (1, 1));
    let (two, _) = query(config());
    assert_eq!(two, 2.min(all));
}
