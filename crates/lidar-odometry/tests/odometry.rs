//! The front end on synthetic drives: accuracy around a loop with and without a motion guess,
//! the adaptive threshold, keyframes, the corridor fallback, `correct`, errors, determinism.

mod common;

use std::f64::consts::{PI, TAU};

use lidar_odometry::{LidarError, LidarOdometry, OdometryConfig, World};
use nalgebra::Point2;
use rand::Rng;
use slam_core::{LaserOdometry, LieGroup, Se2, Timestamp};

fn stamp(i: usize) -> Timestamp {
    Timestamp::from_nanos(1_000_000_000 + i as i64 * 200_000_000) // 5 Hz
}

struct Run {
    estimates: Vec<Se2>,
    keyframes: usize,
    fallbacks: usize,
}

/// Drives `truth` through `world`, scanning with `beams` over `fov`, 1 cm noise; the motion
/// guess is the true relative motion with noise when `odometry_noise` is given.
fn drive(
    world: &World,
    truth: &[Se2],
    beams: usize,
    fov: f64,
    odometry_noise: Option<(f64, f64)>,
    seed: u64,
) -> Run {
    let mut odo = LidarOdometry::new(OdometryConfig::default()).unwrap();
    let mut rng = slam_testkit::rng(seed);
    let mut run = Run { estimates: Vec::new(), keyframes: 0, fallbacks: 0 };
    for (i, pose) in truth.iter().enumerate() {
        let scan = common::noisy(&world.scan(pose, beams, fov, 30.0), 0.01, &mut rng);
        let guess = odometry_noise.filter(|_| i > 0).map(|(st, sr)| {
            let d = truth[i - 1].inverse().compose(pose);
            let mut u = |s: f64| (rng.random::<f64>() * 2.0 - 1.0) * s;
            d.compose(&Se2::new(u(st), u(st), u(sr)))
        });
        let up = odo.process(stamp(i), &scan, guess.as_ref()).unwrap();
        run.keyframes += usize::from(up.keyframe);
        run.fallbacks += usize::from(up.fallback_reason.is_some());
        run.estimates.push(up.world_from_sensor);
    }
    run
}

/// Estimates in the first true pose's frame against the truth: the largest position error.
fn max_error(truth: &[Se2], est: &[Se2]) -> (f64, f64) {
    let mut worst = (0.0f64, 0.0f64);
    for (t, e) in truth.iter().zip(est) {
        let t_rel = truth[0].inverse().compose(t);
        let d = t_rel.inverse().compose(e);
        worst = (worst.0.max(d.translation().norm()), worst.1.max(d.angle_rad().abs()));
    }
    worst
}

#[test]
fn drives_a_loop_with_constant_velocity_and_with_noisy_odometry() {
    let world = common::hall();
    let truth = common::loop_path(0.1);
    // 360° 1080 beams (the simulator), constant-velocity prediction
    let run = drive(&world, &truth, 1080, TAU, None, 1);
    let (et, er) = max_error(&truth, &run.estimates);
    assert!(et < 0.05 && er < 0.01, "360°: worst {et} m, {er} rad");
    assert_eq!(run.fallbacks, 0);
    // 180° 181 beams (CARMEN), wheel odometry with ±2 cm, ±1° errors per step
    let run = drive(&world, &truth, 181, PI, Some((0.02, 0.017)), 2);
    let (et, er) = max_error(&truth, &run.estimates);
    assert!(et < 0.1 && er < 0.02, "180°: worst {et} m, {er} rad");
    // keyframes every 0.3 m or 0.2 rad: about 44 m / 0.3 m + the turns
    assert!(run.keyframes > 120 && run.keyframes < 220, "{} keyframes", run.keyframes);
}

#[test]
fn the_adaptive_threshold_follows_the_prediction_error() {
    let world = common::hall();
    let truth = common::loop_path(0.1);
    let mut rng = slam_testkit::rng(5);
    let mut sigmas = Vec::new();
    for (noise, seed) in [(0.002, 11u64), (0.15, 12)] {
        let mut odo = LidarOdometry::new(OdometryConfig::default()).unwrap();
        for (i, pose) in truth.iter().take(60).enumerate() {
            let scan = world.scan(pose, 361, TAU, 30.0);
            let mut r = slam_testkit::rng(seed + i as u64);
            let guess = (i > 0).then(|| {
                let d = truth[i - 1].inverse().compose(pose);
                let mut u = |s: f64| (r.random::<f64>() * 2.0 - 1.0) * s;
                d.compose(&Se2::new(u(noise), u(noise), 0.0))
            });
            odo.process(stamp(i), &scan, guess.as_ref()).unwrap();
        }
        sigmas.push(odo.sigma_m());
        let _ = rng.random::<u8>();
    }
    let initial = OdometryConfig::default().initial_sigma_m;
    assert!(sigmas[0] < sigmas[1], "σ with good odometry {} vs bad {}", sigmas[0], sigmas[1]);
    assert!(sigmas[1] > 0.08, "σ {} with ±15 cm odometry errors", sigmas[1]);
    assert!(sigmas[0] < initial, "σ {} did not adapt below {initial}", sigmas[0]);
}

#[test]
fn a_corridor_is_reported_and_the_pose_follows_the_guess_along_it() {
    let world = common::corridor();
    let mut odo = LidarOdometry::new(OdometryConfig::default()).unwrap();
    let mut degenerate = 0;
    for i in 0..30 {
        let truth = Se2::new(0.1 * i as f64, 0.3, 0.0);
        let scan = world.scan(&truth, 361, TAU, 30.0);
        // the guess says 0.12 m per step where the truth is 0.1 m
        let guess = Se2::new(0.12, 0.0, 0.0);
        let up = odo.process(stamp(i), &scan, (i > 0).then_some(&guess)).unwrap();
        if i > 0 {
            let reason = up.fallback_reason.as_deref().unwrap_or("");
            degenerate += usize::from(reason.contains("degenerate"));
            // along the axis the estimate follows the guess; across it, the walls
            assert!(
                (up.world_from_sensor.translation().x - 0.12 * i as f64).abs() < 1e-6,
                "{up:?}"
            );
            assert!(up.world_from_sensor.translation().y.abs() < 0.01, "{up:?}");
        }
    }
    assert_eq!(degenerate, 29);
}

#[test]
fn correct_moves_the_pose_and_the_local_map() {
    let world = common::hall();
    let truth = common::loop_path(0.1);
    let mut odo = LidarOdometry::new(OdometryConfig::default()).unwrap();
    for (i, pose) in truth.iter().take(20).enumerate() {
        odo.process(stamp(i), &world.scan(pose, 361, TAU, 30.0), None).unwrap();
    }
    let before = odo.pose().unwrap();
    let map_before: Vec<Point2<f64>> = odo.local_map().to_vec();
    let keyframe_points: Vec<Point2<f64>> = odo
        .keyframes()
        .flat_map(|kf| kf.points.iter().map(|p| kf.world_from_sensor.transform_point(p)))
        .collect();
    let c = Se2::new(1.0, -2.0, 0.3);
    odo.correct(&c);
    let after = odo.pose().unwrap();
    assert!((c.compose(&before).to_xytheta() - after.to_xytheta()).norm() < 1e-12);
    // the map moves with the keyframes (a frame change): each of its points is one of the
    // old ones, moved
    let moved: Vec<_> = keyframe_points.iter().map(|p| c.transform_point(p)).collect();
    assert!(odo.local_map().len() > map_before.len() / 2);
    for p in odo.local_map() {
        assert!(moved.iter().any(|q| (p - q).norm() < 1e-9), "{p:?} is not a moved keyframe point");
    }
    // and the next scan is registered in the corrected frame
    let up = odo.process(stamp(20), &world.scan(&truth[20], 361, TAU, 30.0), None).unwrap();
    let expect = c.compose(&truth[0].inverse().compose(&truth[20]));
    let d = expect.inverse().compose(&up.world_from_sensor);
    assert!(d.translation().norm() < 0.01 && d.angle_rad().abs() < 0.005, "{d:?}");
}

#[test]
fn bad_input_is_an_error_and_a_blind_scan_falls_back() {
    let world = common::hall();
    let mut odo = LidarOdometry::new(OdometryConfig::default()).unwrap();
    let scan = world.scan(&Se2::new(-7.0, -4.0, 0.0), 361, TAU, 30.0);
    odo.process(stamp(5), &scan, None).unwrap();
    let err = odo.process(stamp(4), &scan, None).unwrap_err();
    assert!(matches!(err, LidarError::NonMonotonicStamp { .. }), "{err}");
    let mut bad = scan.clone();
    bad[3].y = f64::INFINITY;
    assert!(matches!(
        odo.process(stamp(6), &bad, None),
        Err(LidarError::NonFinitePoint { index: 3, .. })
    ));
    // an empty scan is not an error: the prediction is kept and the update says why
    let guess = Se2::new(0.1, 0.0, 0.0);
    let up = odo.process(stamp(7), &[], Some(&guess)).unwrap();
    assert!(up.registration.is_none());
    assert!(up.fallback_reason.is_some());
    assert!((up.world_from_sensor.translation().x - 0.1).abs() < 1e-12);
    let cfg = OdometryConfig { max_range_m: 0.0, ..OdometryConfig::default() };
    assert!(matches!(LidarOdometry::new(cfg), Err(LidarError::Config { .. })));
}

#[test]
fn the_same_input_gives_the_same_bits() {
    // the front end is single-threaded: no thread count can change its result
    let world = common::hall();
    let truth: Vec<_> = common::loop_path(0.1).into_iter().take(80).collect();
    let a = drive(&world, &truth, 181, PI, Some((0.02, 0.017)), 9).estimates;
    let b = drive(&world, &truth, 181, PI, Some((0.02, 0.017)), 9).estimates;
    assert_eq!(a, b);
}

#[test]
fn the_default_config_parses_and_rejects_unknown_fields() {
    let cfg: lidar_odometry::LidarConfig =
        toml::from_str("[odometry]\nkeyframe_distance_m = 0.5\n").unwrap();
    assert_eq!(cfg.odometry.keyframe_distance_m, 0.5);
    assert_eq!(cfg.loop_closure, lidar_odometry::LoopClosureConfig::default());
    assert!(
        toml::from_str::<lidar_odometry::LidarConfig>("[odometry]\nkeyframe_dist = 0.5\n").is_err()
    );
    cfg.validate().unwrap();
}

/// Driving straight with an exact guess (the adaptive threshold shrinks to its floor), then
/// turning in place with a wheel guess that under-reports every turn by 0.1 rad (5.7°, as
/// ACES's odometry does turning fast): the heading search finds the turn, ICP from the guess
/// alone settles short of it. The largest heading error.
fn turn_in_place(heading_search_rad: f64) -> f64 {
    let world = common::hall();
    let config = OdometryConfig { heading_search_rad, ..OdometryConfig::default() };
    let mut odo = LidarOdometry::new(config).unwrap();
    let mut rng = slam_testkit::rng(7);
    let mut truth = vec![Se2::new(-7.0, -4.0, 0.0)];
    let mut guesses = vec![None];
    for _ in 0..15 {
        let step = Se2::new(0.1, 0.0, 0.0);
        truth.push(truth.last().unwrap().compose(&step));
        guesses.push(Some(step));
    }
    for _ in 0..8 {
        truth.push(truth.last().unwrap().compose(&Se2::new(0.0, 0.0, 0.3)));
        guesses.push(Some(Se2::new(0.0, 0.0, 0.2)));
    }
    let mut worst = 0.0f64;
    for (i, (pose, guess)) in truth.iter().zip(&guesses).enumerate() {
        let scan = common::noisy(&world.scan(pose, 180, PI, 30.0), 0.01, &mut rng);
        let up = odo.process(stamp(i), &scan, guess.as_ref()).unwrap();
        let t = truth[0].inverse().compose(pose);
        worst = worst.max(t.inverse().compose(&up.world_from_sensor).angle_rad().abs());
    }
    worst
}

#[test]
fn the_heading_search_recovers_turns_the_wheel_guess_under_reports() {
    let with = turn_in_place(OdometryConfig::default().heading_search_rad);
    let without = turn_in_place(0.0);
    assert!(with < 0.01, "heading error with the search {with} rad (without {without})");
    assert!(without > 2.0 * with, "without the search {without} rad, with {with}");
}

#[test]
fn an_icp_table_changes_only_its_keys_over_the_contexts_defaults() {
    use lidar_odometry::{LidarConfig, LineAnchor};
    let c: LidarConfig = toml::from_str(
        "[odometry.icp]\nnormal_neighbours = 6\n[loop_closure.icp]\nmax_iterations = 5\n",
    )
    .unwrap();
    let d = LidarConfig::default();
    // the odometry's own ICP defaults (mean anchor), not IcpConfig's generic ones
    assert_eq!(c.odometry.icp.normal_neighbours, 6);
    assert_eq!(c.odometry.icp.line_anchor, LineAnchor::Mean);
    assert_eq!(
        lidar_odometry::IcpConfig { normal_neighbours: 8, ..c.odometry.icp.clone() },
        d.odometry.icp
    );
    // the loop closer's (degeneracy test 0.01)
    assert_eq!(c.loop_closure.icp.max_iterations, 5);
    assert_eq!(c.loop_closure.icp.degeneracy_eigen_ratio, 0.01);
    assert_eq!(
        lidar_odometry::IcpConfig {
            max_iterations: d.loop_closure.icp.max_iterations,
            ..c.loop_closure.icp
        },
        d.loop_closure.icp
    );
    // an empty table is the defaults; a misspelt key is an error naming it
    let e: LidarConfig = toml::from_str("[odometry.icp]\n[loop_closure.icp]\n").unwrap();
    assert_eq!(e, d);
    let err = toml::from_str::<LidarConfig>("[odometry.icp]\nnormal_neighbors = 6\n").unwrap_err();
    assert!(err.to_string().contains("normal_neighbors"), "{err}");
}

/// A correction is a change of the world frame: after `correct(c)` midway, every later pose
/// is `c` times the uncorrected run's, to rounding until the next keyframe rebuilds the map
/// (its voxel grid is aligned with the new world frame, so it keeps other points), and to the
/// registration's accuracy after.
#[test]
fn a_correction_changes_the_frame_and_nothing_else() {
    let world = common::hall();
    let truth = common::loop_path(0.1);
    let mut rng = slam_testkit::rng(8);
    let scans: Vec<Vec<Point2<f64>>> = truth
        .iter()
        .take(60)
        .map(|p| common::noisy(&world.scan(p, 361, TAU, 30.0), 0.01, &mut rng))
        .collect();
    let c = Se2::new(1.0, -2.0, 0.3);
    let mut plain = LidarOdometry::new(OdometryConfig::default()).unwrap();
    let mut corrected = LidarOdometry::new(OdometryConfig::default()).unwrap();
    let (mut exact, mut rebuilt, mut at, mut last_keyframe) = (0, false, None, false);
    for (i, scan) in scans.iter().enumerate() {
        // corrected right after a keyframe, so that some scans follow before the next
        if at.is_none() && i >= 17 && last_keyframe {
            corrected.correct(&c);
            at = Some(i);
        }
        let a = plain.process(stamp(i), scan, None).unwrap();
        let b = corrected.process(stamp(i), scan, None).unwrap();
        last_keyframe = a.keyframe;
        let expect =
            if at.is_some() { c.compose(&a.world_from_sensor) } else { a.world_from_sensor };
        let d = expect.inverse().compose(&b.world_from_sensor);
        let tol = if rebuilt { 5e-3 } else { 1e-9 };
        assert!(d.translation().norm() < tol && d.angle_rad().abs() < tol, "scan {i}: {d:?}");
        if at.is_some() && !rebuilt {
            exact += 1;
        }
        rebuilt |= at.is_some() && b.keyframe;
    }
    assert!(exact >= 2 && rebuilt, "{exact} scans before the rebuild");
}
