//! Point-to-line ICP: exact recovery of known transforms, the residual's Jacobian against
//! finite differences, degeneracy in a corridor, errors on bad input, determinism.

mod common;

use std::f64::consts::{PI, TAU};

use lidar_odometry::{
    IcpConfig, LidarError, LineAnchor, LineMap, PointToLineIcp, point_to_line_residual,
};
use nalgebra::{Point2, Vector2, Vector3};
use proptest::prelude::*;
use proptest::test_runner::{FileFailurePersistence, RngSeed};
use slam_core::{LieGroup, ScanRegistration, Se2};

fn icp() -> PointToLineIcp {
    PointToLineIcp::new(IcpConfig::default()).unwrap()
}

fn pose_error(a: &Se2, b: &Se2) -> (f64, f64) {
    let d = a.inverse().compose(b);
    (d.translation().norm(), d.angle_rad().abs())
}

#[test]
fn recovers_the_transform_between_a_scan_and_its_moved_copy() {
    let world = common::room();
    let target = world.scan(&Se2::new(0.3, -0.2, 0.1), 720, TAU, 30.0);
    let truth = Se2::new(0.25, -0.15, 0.12); // target_from_source
    let source: Vec<_> = target.iter().map(|p| truth.inverse_transform_point(p)).collect();
    let reg = icp().register(&source, &target, &Se2::identity()).unwrap();
    let (dt, dr) = pose_error(&reg.target_from_source, &truth);
    assert!(dt < 1e-9 && dr < 1e-9, "error {dt} m, {dr} rad, {reg:?}");
    assert!(reg.converged);
    assert!(reg.rmse_m < 1e-9);
    assert!(reg.inliers > 600, "{} inliers", reg.inliers);
}

#[test]
fn recovers_the_transform_between_scans_from_two_poses() {
    // different beams hit different wall points: a real re-sampling, not a copy
    let world = common::room();
    let a = Se2::new(0.0, 0.0, 0.0);
    let b = Se2::new(0.4, 0.2, -0.15);
    let target = world.scan(&a, 1080, TAU, 30.0);
    let source = world.scan(&b, 1080, TAU, 30.0);
    let truth = a.inverse().compose(&b);
    let reg = icp().register(&source, &target, &Se2::identity()).unwrap();
    let (dt, dr) = pose_error(&reg.target_from_source, &truth);
    assert!(dt < 1e-4 && dr < 1e-4, "error {dt} m, {dr} rad");
    let info = &reg.information;
    assert!(info.is_square() && info.nrows() == 3 && (info - info.transpose()).norm() < 1e-6);
    assert!(info.clone().symmetric_eigen().eigenvalues.min() > 0.0);
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 32,
        rng_seed: RngSeed::Fixed(0x1c92d),
        failure_persistence: Some(Box::new(FileFailurePersistence::WithSource("proptest-regressions"))),
        ..ProptestConfig::default()
    })]

    /// Transforms within ±0.25 m and ±0.15 rad (8.6°) of the identity guess are recovered from
    /// 180° CARMEN-like scans with 1 cm noise.
    #[test]
    fn recovers_bounded_transforms(
        x in -0.25f64..0.25, y in -0.25f64..0.25, th in -0.15f64..0.15,
        seed in 0u64..1000,
    ) {
        let world = common::room();
        let a = Se2::new(0.5, 0.0, 0.3);
        let b = a.compose(&Se2::new(x, y, th));
        let mut rng = slam_testkit::rng(seed);
        let target = common::noisy(&world.scan(&a, 361, TAU, 30.0), 0.01, &mut rng);
        let source = common::noisy(&world.scan(&b, 181, PI, 30.0), 0.01, &mut rng);
        let truth = a.inverse().compose(&b);
        let reg = icp().register(&source, &target, &Se2::identity()).unwrap();
        let (dt, dr) = pose_error(&reg.target_from_source, &truth);
        prop_assert!(dt < 0.01 && dr < 0.005, "error {} m, {} rad", dt, dr);
    }
}

#[test]
fn residual_jacobian_matches_finite_differences() {
    let mut rng = slam_testkit::rng(7);
    use rand::Rng;
    for _ in 0..200 {
        let mut u = |s: f64| (rng.random::<f64>() * 2.0 - 1.0) * s;
        let pose = Se2::new(u(3.0), u(3.0), u(PI));
        let p = Point2::new(u(5.0), u(5.0));
        let q = Point2::new(u(5.0), u(5.0));
        let a = u(PI);
        let n = Vector2::new(a.cos(), a.sin());
        let (_, j) = point_to_line_residual(&pose, &p, &q, &n);
        let h = 1e-6;
        for k in 0..3 {
            let mut d = Vector3::zeros();
            d[k] = h;
            let (rp, _) = point_to_line_residual(&pose.compose(&Se2::exp(&d)), &p, &q, &n);
            let (rm, _) = point_to_line_residual(&pose.compose(&Se2::exp(&-d)), &p, &q, &n);
            let fd = (rp - rm) / (2.0 * h);
            assert!((fd - j[k]).abs() < 1e-6 * (1.0 + fd.abs()), "column {k}: {fd} vs {}", j[k]);
        }
    }
}

#[test]
fn a_corridor_is_degenerate_along_its_axis_and_the_pose_keeps_the_guess_there() {
    let world = common::corridor();
    let a = Se2::new(0.0, 0.0, 0.0);
    let b = Se2::new(0.5, 0.2, 0.05);
    let target = world.scan(&a, 1080, TAU, 30.0);
    let source = world.scan(&b, 1080, TAU, 30.0);
    let truth = a.inverse().compose(&b);
    let guess = Se2::new(0.1, 0.0, 0.0); // x off by 0.4 m: nothing in a corridor can tell
    let map = LineMap::new(&target, &IcpConfig::default()).unwrap();
    let out = icp().align(&source, &map, &guess, 1.0, 0.1).unwrap();
    assert_eq!(out.degenerate_directions.len(), 1, "{:?}", out.degenerate_directions);
    let d = out.degenerate_directions[0];
    // the unconstrained direction is the corridor's axis, seen from the source's frame
    let axis_in_source = b.rotation().inverse_act(&Vector2::new(1.0, 0.0));
    let along = Vector2::new(d.x, d.y).normalize().dot(&axis_in_source).abs();
    assert!(along > 0.99, "degenerate direction {d:?}");
    assert!(out.eigen_ratio < 1e-3, "eigen ratio {}", out.eigen_ratio);
    // the constrained parts are recovered: lateral offset and heading
    let est = out.registration.target_from_source;
    assert!((est.translation().y - truth.translation().y).abs() < 0.02, "{est:?}");
    assert!((est.angle_rad() - truth.angle_rad()).abs() < 1e-3, "{est:?}");
    // and the pose did not slide along the axis (it stays near the guess, not the truth)
    assert!((est.translation().x - guess.translation().x).abs() < 0.05, "{est:?}");

    // in a room, the same ICP reports no degenerate direction
    let room = common::room();
    let t = room.scan(&a, 1080, TAU, 30.0);
    let s = room.scan(&b, 1080, TAU, 30.0);
    let out = icp().align(&s, &LineMap::new(&t, &IcpConfig::default()).unwrap(), &guess, 1.0, 0.1);
    assert!(out.unwrap().degenerate_directions.is_empty());
}

#[test]
fn bad_input_is_an_error_not_a_panic() {
    let world = common::room();
    let target = world.scan(&Se2::identity(), 360, TAU, 30.0);
    let mut source = target.clone();
    source[17] = Point2::new(f64::NAN, 0.0);
    let err = icp().register(&source, &target, &Se2::identity()).unwrap_err();
    assert!(matches!(err, LidarError::NonFinitePoint { index: 17, .. }), "{err}");
    let err = icp().register(&target[..3], &target, &Se2::identity()).unwrap_err();
    assert!(matches!(err, LidarError::TooFewPoints { .. }), "{err}");
    // the scans do not overlap at all: too few correspondences
    let far = Se2::new(100.0, 0.0, 0.0);
    let err = icp().register(&target, &target, &far).unwrap_err();
    assert!(matches!(err, LidarError::TooFewCorrespondences { .. }), "{err}");
    let bad = IcpConfig { normal_neighbours: 1, ..IcpConfig::default() };
    assert!(PointToLineIcp::new(bad).is_err());
}

#[test]
fn the_same_input_gives_the_same_bits() {
    let world = common::room();
    let mut rng = slam_testkit::rng(3);
    let target = common::noisy(&world.scan(&Se2::identity(), 361, TAU, 30.0), 0.01, &mut rng);
    let source =
        common::noisy(&world.scan(&Se2::new(0.2, 0.1, 0.05), 181, PI, 30.0), 0.01, &mut rng);
    let a = icp().register(&source, &target, &Se2::identity()).unwrap();
    let b = icp().register(&source, &target, &Se2::identity()).unwrap();
    assert_eq!(a, b);
}

#[test]
fn a_corridor_registration_carries_no_information_along_its_axis_and_a_prior_holds_the_guess() {
    let world = common::corridor();
    let a = Se2::new(0.0, 0.0, 0.0);
    let b = Se2::new(0.5, 0.2, 0.05);
    let target = world.scan(&a, 1080, TAU, 30.0);
    let source = world.scan(&b, 1080, TAU, 30.0);
    let guess = Se2::new(0.1, 0.0, 0.0);
    let map = LineMap::new(&target, &IcpConfig::default()).unwrap();
    let out = icp().align(&source, &map, &guess, 1.0, 0.1).unwrap();
    assert_eq!(out.degenerate_directions.len(), 1);
    // the pose kept the guess along the axis: the information says nothing there
    let d = out.degenerate_directions[0];
    let info = nalgebra::Matrix3::from_iterator(out.registration.information.iter().copied());
    let along = d.transpose() * info * d;
    let max = info.symmetric_eigen().eigenvalues.max();
    assert!(along[(0, 0)].abs() < 1e-9 * max, "{} of {max}", along[(0, 0)]);
    // with a prior on the guess the same registration keeps it as well, and recovers the rest
    let truth = a.inverse().compose(&b);
    let with =
        icp().align_with_prior(&source, &map, &guess, 1.0, 0.1, Some([0.05, 0.05, 0.05])).unwrap();
    let est = with.registration.target_from_source;
    assert!((est.translation().x - guess.translation().x).abs() < 0.05, "{est:?}");
    assert!((est.translation().y - truth.translation().y).abs() < 0.02, "{est:?}");
    assert!((est.angle_rad() - truth.angle_rad()).abs() < 2e-3, "{est:?}");
    // a non-positive prior is an error, not a panic
    assert!(
        icp().align_with_prior(&source, &map, &guess, 1.0, 0.1, Some([0.0, 1.0, 1.0])).is_err()
    );
}

/// RMS distance along the normal between each kept map point's line and the true wall `y = 0`,
/// for a map of noisy returns from that wall.
fn line_offset_rms(anchor: LineAnchor, seed: u64) -> f64 {
    let mut rng = slam_testkit::rng(seed);
    let wall: Vec<_> = (0..400).map(|i| Point2::new(-10.0 + 0.05 * i as f64, 0.0)).collect();
    let map_points = common::noisy(&wall, 0.01, &mut rng);
    let config = IcpConfig { normal_neighbours: 8, line_anchor: anchor, ..IcpConfig::default() };
    let map = LineMap::new(&map_points, &config).unwrap();
    assert!(map.len() > 350, "{} of 400 points kept", map.len());
    // the residual of a point exactly on the wall, below the anchor: nᵀ(p − a)
    let sum: f64 = map
        .anchors()
        .iter()
        .zip(map.normals())
        .map(|(a, n)| n.dot(&(Point2::new(a.x, 0.0) - a)).powi(2))
        .sum();
    (sum / map.len() as f64).sqrt()
}

#[test]
fn a_mean_anchored_line_averages_the_map_points_noise_out_of_the_residual() {
    // 1 cm noise on every map point: anchored at the point, a return exactly on the wall is
    // off its matched line by about the point's noise; anchored at the mean of 8 neighbours,
    // by about σ/√8 = 3.5 mm.
    for seed in [1u64, 2, 3] {
        let at_point = line_offset_rms(LineAnchor::Point, seed);
        let at_mean = line_offset_rms(LineAnchor::Mean, seed);
        assert!((0.008..0.012).contains(&at_point), "seed {seed}: point-anchored {at_point}");
        assert!(at_mean < 0.5 * at_point, "seed {seed}: mean {at_mean} against point {at_point}");
    }
}

#[test]
fn a_noise_free_scan_registers_closer_to_the_truth_against_mean_anchored_lines_of_a_noisy_map() {
    // the local map of the odometry: many noisy scans of the same room, each point a noisy
    // sample of its wall; the query scan is registered against it from a small offset
    let world = common::room();
    let mut errors = [0.0f64; 2];
    for seed in 0..8u64 {
        let mut rng = slam_testkit::rng(100 + seed);
        let mut map = Vec::new();
        for k in 0..10 {
            let pose = Se2::new(0.05 * k as f64, -0.02 * k as f64, 0.01 * k as f64);
            let scan = common::noisy(&world.scan(&pose, 360, TAU, 30.0), 0.01, &mut rng);
            map.extend(scan.iter().map(|p| pose.transform_point(p)));
        }
        let map = lidar_odometry::voxel_downsample(&map, 0.05);
        let truth = Se2::new(0.2, 0.1, 0.03);
        let source = world.scan(&truth, 360, TAU, 30.0);
        for (i, anchor) in [LineAnchor::Point, LineAnchor::Mean].into_iter().enumerate() {
            let config =
                IcpConfig { normal_neighbours: 8, line_anchor: anchor, ..IcpConfig::default() };
            let lines = LineMap::new(&map, &config).unwrap();
            let icp = PointToLineIcp::new(config).unwrap();
            let guess = truth.compose(&Se2::new(0.03, -0.03, 0.01));
            let out = icp.align(&source, &lines, &guess, 0.3, 0.05).unwrap();
            errors[i] += pose_error(&out.registration.target_from_source, &truth).0;
        }
    }
    let [at_point, at_mean] = errors.map(|e| e / 8.0);
    assert!(at_mean < 0.6 * at_point, "mean error {at_mean} m against point {at_point} m");
}
