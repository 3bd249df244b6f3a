//! The metrics on inputs with known answers: relations error (0 on relations built from the
//! trajectory, a known perturbation's error, stamp matching), KITTI segments, OSPA against brute
//! force, processing accuracy, alignment recovery and degenerate alignments, association rules.

use proptest::prelude::*;
use proptest::test_runner::{FileFailurePersistence, RngSeed};
use rand::Rng;
use slam_core::nalgebra::{SVector, Vector2, Vector3};
use slam_core::{LieGroup, Se3, So3, StampedPose, TimeDelta, Timestamp, Trajectory};

mod common;

use eval::{
    AlignOptions, Alignment, ApeOptions, AssociationOptions, EvalError, Relation, RelationMatching,
    Similarity, ape, associate, kitti_odometry, ospa, processing_accuracy, relations_error,
    umeyama,
};

fn s(ns_per_s: f64) -> Timestamp {
    Timestamp::from_nanos((ns_per_s * 1e9).round() as i64)
}

/// A seeded planar-ish random walk in 3-D, one pose per 0.1 s.
fn random_walk(seed: u64, n: usize) -> Trajectory<Se3> {
    let mut rng = slam_testkit::rng(seed);
    let mut x = Se3::identity();
    let mut poses = Vec::new();
    for k in 0..n {
        poses.push(StampedPose { t: Timestamp::from_nanos(100_000_000 * k as i64), pose: x });
        let step = Se3::new(
            So3::rz(rng.random_range(-0.3..0.3)).compose(&So3::rx(rng.random_range(-0.02..0.02))),
            Vector3::new(
                rng.random_range(0.2..1.0),
                rng.random_range(-0.1..0.1),
                rng.random_range(-0.05..0.05),
            ),
        );
        x = x.compose(&step);
    }
    Trajectory::from_poses(poses).unwrap()
}

fn relations_of(traj: &Trajectory<Se3>, pairs: &[(usize, usize)]) -> Vec<Relation> {
    let p = traj.as_slice();
    pairs
        .iter()
        .map(|&(i, j)| Relation {
            t_from: p[i].t,
            t_to: p[j].t,
            from_from_to: p[i].pose.between(&p[j].pose),
        })
        .collect()
}

#[test]
fn relations_of_the_trajectory_itself_have_zero_error() {
    let traj = random_walk(1, 200);
    let mut rng = slam_testkit::rng(2);
    // Consecutive relations plus random long ones (loops), in no particular order.
    let mut pairs: Vec<(usize, usize)> = (0..199).map(|i| (i, i + 1)).collect();
    for _ in 0..100 {
        pairs.push((rng.random_range(0..200), rng.random_range(0..200)));
    }
    let rel = relations_of(&traj, &pairs);
    let r = relations_error(&rel, &traj, RelationMatching::default()).unwrap();
    assert_eq!((r.n, r.n_exact, r.n_interpolated, r.n_unmatched), (299, 299, 0, 0));
    assert!(r.trans_mean < 1e-12 && r.rot_mean_deg < 1e-10, "{} {}", r.trans_mean, r.rot_mean_deg);
}

#[test]
fn a_known_perturbation_gives_its_error() {
    let traj = random_walk(3, 50);
    let pairs: Vec<(usize, usize)> = (0..49).map(|i| (i, i + 1)).collect();
    let rel = relations_of(&traj, &pairs);
    // Perturb the last pose (only relation 48 ends there) by Δ on the right: ε = Δ exactly.
    let delta = Se3::new(So3::rz(0.1), Vector3::new(0.3, -0.4, 0.0));
    let mut poses = traj.as_slice().to_vec();
    poses[49].pose = poses[49].pose.compose(&delta);
    let perturbed = Trajectory::from_poses(poses).unwrap();
    let r = relations_error(&rel, &perturbed, RelationMatching::default()).unwrap();
    let n = 49.0;
    let (t, a) = (0.5, 0.1f64.to_degrees());
    assert!((r.trans_mean - t / n).abs() < 1e-12);
    assert!((r.trans_std - t * ((n - 1.0).sqrt() / n)).abs() < 1e-12, "{}", r.trans_std);
    assert!((r.rot_mean_deg - a / n).abs() < 1e-10);
    assert!((r.rot_std_deg - a * ((n - 1.0).sqrt() / n)).abs() < 1e-10);
    assert!((r.trans2_mean - t * t / n).abs() < 1e-12);
    assert!((r.rot2_mean_deg2 - a * a / n).abs() < 1e-9);
    assert!(r.errors[48].trans_m > 0.49 && r.errors[0].trans_m < 1e-12);
}

#[test]
fn stamps_match_exactly_or_by_interpolation_and_both_are_counted() {
    // A constant twist: geodesic interpolation between its poses is exact.
    let twist = Se3::exp(&slam_core::nalgebra::Vector6::new(0.0, 0.0, 0.2, 1.0, 0.1, 0.0));
    let mut poses = Vec::new();
    let mut x = Se3::identity();
    for k in 0..20 {
        poses.push(StampedPose { t: Timestamp::from_nanos(1_000_000_000 * k), pose: x });
        x = x.compose(&twist);
    }
    let full = Trajectory::from_poses(poses.clone()).unwrap();
    let rel = relations_of(&full, &[(0, 5), (4, 10), (10, 11), (12, 19)]);
    poses.remove(5);
    let sparse = Trajectory::from_poses(poses).unwrap();
    let exact = relations_error(&rel, &sparse, RelationMatching::default()).unwrap();
    assert_eq!((exact.n, exact.n_unmatched), (3, 1));
    let interp = relations_error(
        &rel,
        &sparse,
        RelationMatching::Interpolate { tolerance: TimeDelta::from_nanos(1000) },
    )
    .unwrap();
    assert_eq!((interp.n, interp.n_exact, interp.n_interpolated, interp.n_unmatched), (4, 3, 1, 0));
    assert!(interp.trans_mean < 1e-12 && interp.rot_mean_deg < 1e-10);
    // Nothing matches: a clear error.
    let far = vec![Relation { t_from: s(100.0), t_to: s(101.0), from_from_to: Se3::identity() }];
    let e = relations_error(&far, &sparse, RelationMatching::default()).unwrap_err();
    assert!(matches!(e, EvalError::NoRelationsMatched { n_relations: 1, .. }), "{e}");
}

#[test]
fn carmen_relations_against_a_trajectory_built_from_them() {
    let root = std::env::var_os("SLAM_DATA").map(std::path::PathBuf::from).unwrap_or_else(|| {
        std::path::PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/datasets"))
    });
    let path = root.join("carmen/intel.relations");
    if !path.exists() {
        eprintln!("skipped: {} is absent (set SLAM_DATA)", path.display());
        return;
    }
    let rel: Vec<Relation> = common::read_relations(&path)
        .into_iter()
        .map(|(t_from, t_to, from_from_to)| Relation { t_from, t_to, from_from_to })
        .collect();
    // Breadth-first over the relation graph: every stamp gets a pose composed along a spanning
    // forest (one root per component, placed far apart), so the tree relations hold exactly.
    let mut stamps: Vec<Timestamp> = rel.iter().flat_map(|r| [r.t_from, r.t_to]).collect();
    stamps.sort();
    stamps.dedup();
    let idx = |t: Timestamp| stamps.binary_search(&t).unwrap();
    let mut adj = vec![Vec::new(); stamps.len()];
    for (k, r) in rel.iter().enumerate() {
        adj[idx(r.t_from)].push((idx(r.t_to), k, false));
        adj[idx(r.t_to)].push((idx(r.t_from), k, true));
    }
    let mut pose: Vec<Option<Se3>> = vec![None; stamps.len()];
    let mut tree = vec![false; rel.len()];
    let mut roots = 0;
    for start in 0..stamps.len() {
        if pose[start].is_some() {
            continue;
        }
        pose[start] = Some(Se3::from_translation(Vector3::new(1000.0 * roots as f64, 0.0, 0.0)));
        roots += 1;
        let mut queue = std::collections::VecDeque::from([start]);
        while let Some(a) = queue.pop_front() {
            for &(b, k, reversed) in &adj[a] {
                if pose[b].is_none() {
                    let d =
                        if reversed { rel[k].from_from_to.inverse() } else { rel[k].from_from_to };
                    pose[b] = Some(pose[a].unwrap().compose(&d));
                    tree[k] = true;
                    queue.push_back(b);
                }
            }
        }
    }
    let traj = Trajectory::from_poses(
        stamps.iter().zip(&pose).map(|(t, p)| StampedPose { t: *t, pose: p.unwrap() }).collect(),
    )
    .unwrap();
    let tree_rel: Vec<Relation> =
        rel.iter().zip(&tree).filter(|(_, t)| **t).map(|(r, _)| *r).collect();
    let r = relations_error(&tree_rel, &traj, RelationMatching::default()).unwrap();
    assert_eq!(r.n, stamps.len() - roots);
    assert!(r.trans_mean < 1e-9 && r.rot_mean_deg < 1e-9, "{} {}", r.trans_mean, r.rot_mean_deg);
    // The loop-closing relations are not consistent with the tree (manual matches, six decimals).
    let all = relations_error(&rel, &traj, RelationMatching::default()).unwrap();
    assert_eq!(all.n, 2984);
    assert!(all.trans_mean > 1e-3);
    eprintln!(
        "intel.relations: {} stamps, {} components; against the spanning-forest trajectory ({} tree relations exact) all relations give {:.4} ± {:.4} m, {:.3} ± {:.3} deg",
        stamps.len(),
        roots,
        r.n,
        all.trans_mean,
        all.trans_std,
        all.rot_mean_deg,
        all.rot_std_deg
    );
}

#[test]
fn kitti_scale_error_is_its_ratio() {
    let gt: Vec<Se3> =
        (0..1001).map(|k| Se3::from_translation(Vector3::new(k as f64, 0.0, 0.0))).collect();
    let est: Vec<Se3> = gt.iter().map(|p| Se3::from_translation(p.translation() * 1.01)).collect();
    let r = kitti_odometry(&gt, &est).unwrap();
    // Segment from f to the first l with d_l > d_f + L: l = f + L + 1, so ‖t(E)‖ = 0.01 (L + 1).
    for seg in &r.segments {
        assert_eq!(seg.last_frame, seg.first_frame + seg.length_m as usize + 1);
        assert!((seg.t_err - 0.01 * (seg.length_m + 1.0) / seg.length_m).abs() < 1e-12);
        assert!(seg.r_err_rad_per_m.abs() < 1e-12);
    }
    let n: usize =
        (0..1001).step_by(10).map(|f| (1..=8).filter(|l| f + 100 * l < 1000).count()).sum();
    assert_eq!(r.segments.len(), n);
    let expected: f64 =
        r.segments.iter().map(|s| 0.01 * (s.length_m + 1.0) / s.length_m).sum::<f64>() / n as f64;
    assert!((r.t_err_percent - 100.0 * expected).abs() < 1e-10);
    assert_eq!(r.per_length.len(), 8);
    // Too short, and different lengths.
    assert!(matches!(
        kitti_odometry(&gt[..50], &est[..50]),
        Err(EvalError::TooShortForKitti { .. })
    ));
    assert!(matches!(kitti_odometry(&gt, &est[..10]), Err(EvalError::LengthMismatch { .. })));
}

fn brute_force_ospa(x: &[Vector2<f64>], y: &[Vector2<f64>], c: f64, p: f64) -> f64 {
    let (a, b) = if x.len() <= y.len() { (x, y) } else { (y, x) };
    let (m, n) = (a.len(), b.len());
    if n == 0 {
        return 0.0;
    }
    fn perms(
        k: usize,
        n: usize,
        used: &mut Vec<bool>,
        cur: &mut Vec<usize>,
        out: &mut Vec<Vec<usize>>,
    ) {
        if cur.len() == k {
            out.push(cur.clone());
            return;
        }
        for j in 0..n {
            if !used[j] {
                used[j] = true;
                cur.push(j);
                perms(k, n, used, cur, out);
                cur.pop();
                used[j] = false;
            }
        }
    }
    let mut all = Vec::new();
    perms(m, n, &mut vec![false; n], &mut Vec::new(), &mut all);
    let best = all
        .iter()
        .map(|pi| (0..m).map(|i| (a[i] - b[pi[i]]).norm().min(c).powf(p)).sum::<f64>())
        .fold(f64::INFINITY, f64::min);
    ((best + c.powf(p) * (n - m) as f64) / n as f64).powf(1.0 / p)
}

#[test]
fn ospa_edge_cases() {
    let none: [Vector2<f64>; 0] = [];
    let one = [Vector2::new(1.0, 2.0)];
    assert_eq!(ospa(&none, &none, 100.0, 1.0).unwrap().distance, 0.0);
    assert_eq!(ospa(&none, &one, 100.0, 2.0).unwrap().distance, 100.0);
    assert_eq!(ospa(&one, &none, 100.0, 2.0).unwrap().cardinality, 100.0);
    let far = [Vector2::new(1000.0, 2.0)];
    assert_eq!(ospa(&one, &far, 100.0, 1.0).unwrap().distance, 100.0);
    assert!(matches!(ospa(&one, &far, 0.0, 1.0), Err(EvalError::InvalidOption { .. })));
    assert!(matches!(ospa(&one, &far, 1.0, 0.5), Err(EvalError::InvalidOption { .. })));
    let nan = [Vector2::new(f64::NAN, 0.0)];
    assert!(matches!(ospa(&one, &nan, 1.0, 1.0), Err(EvalError::NonFinite { .. })));
    let x3: [SVector<f64, 3>; 1] = [SVector::from([0.0, 0.0, 0.0])];
    let y3: [SVector<f64, 3>; 1] = [SVector::from([3.0, 4.0, 0.0])];
    assert!((ospa(&x3, &y3, 100.0, 1.0).unwrap().distance - 5.0).abs() < 1e-15);
}

fn points(max: usize) -> impl Strategy<Value = Vec<Vector2<f64>>> {
    prop::collection::vec(
        (-50.0..50.0f64, -50.0..50.0f64).prop_map(|(a, b)| Vector2::new(a, b)),
        0..=max,
    )
}

/// A fixed seed, and failures recorded in `tests/proptest-regressions/` (to be committed).
fn config(cases: u32) -> ProptestConfig {
    ProptestConfig {
        cases,
        rng_seed: RngSeed::Fixed(0x5eed_e7a1),
        failure_persistence: Some(Box::new(FileFailurePersistence::Direct(
            "tests/proptest-regressions/metrics.txt",
        ))),
        ..ProptestConfig::default()
    }
}

proptest! {
    #![proptest_config(config(200))]

    #[test]
    fn ospa_equals_brute_force(x in points(5), y in points(5), c in 1.0..80.0f64, p in 1.0..3.0f64) {
        let o = ospa(&x, &y, c, p).unwrap();
        let b = brute_force_ospa(&x, &y, c, p);
        prop_assert!((o.distance - b).abs() <= 1e-9 * (1.0 + b), "{} vs {}", o.distance, b);
        let sym = ospa(&y, &x, c, p).unwrap();
        prop_assert!((sym.distance - o.distance).abs() <= 1e-12 * (1.0 + b));
        prop_assert!(o.distance <= c + 1e-12);
        prop_assert!((o.localisation.powf(p) + o.cardinality.powf(p) - o.distance.powf(p)).abs() <= 1e-9 * (1.0 + c.powf(p)));
    }

    #[test]
    fn umeyama_recovers_a_similarity(seed in 0u64..1000, scale in 0.2..5.0f64, angle in -3.0..3.0f64) {
        let mut rng = slam_testkit::rng(seed);
        let pts: Vec<Vector3<f64>> = (0..30).map(|_| Vector3::new(rng.random_range(-10.0..10.0), rng.random_range(-10.0..10.0), rng.random_range(-10.0..10.0))).collect();
        let truth = Similarity { rotation: So3::from_axis_angle(&Vector3::new(0.3, 1.0, -0.2), angle), translation: Vector3::new(1.0, -2.0, 3.0), scale };
        let reference: Vec<Vector3<f64>> = pts.iter().map(|p| truth.rotation.matrix() * p * scale + truth.translation).collect();
        let est = umeyama(&pts, &reference, 3, true).unwrap();
        prop_assert!((est.scale - scale).abs() < 1e-9);
        prop_assert!(est.rotation.between(&truth.rotation).angle_rad() < 1e-9);
        prop_assert!((est.translation - truth.translation).norm() < 1e-8);
        // SE(2) on planar data recovers a yaw.
        let yaw = Similarity { rotation: So3::rz(angle), translation: Vector3::new(4.0, 5.0, 0.0), scale: 1.0 };
        let flat: Vec<Vector3<f64>> = pts.iter().map(|p| Vector3::new(p.x, p.y, 0.0)).collect();
        let reference: Vec<Vector3<f64>> = flat.iter().map(|p| yaw.rotation.matrix() * p + yaw.translation).collect();
        let e2 = umeyama(&flat, &reference, 2, false).unwrap();
        prop_assert!(e2.rotation.between(&yaw.rotation).angle_rad() < 1e-9);
        prop_assert!((e2.translation - yaw.translation).norm() < 1e-8);
    }

    #[test]
    fn collinear_points_are_a_degenerate_alignment(seed in 0u64..1000, offset in -1e4..1e4f64) {
        let mut rng = slam_testkit::rng(seed);
        let dir = Vector3::new(rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0), 0.3).normalize();
        let x: Vec<Vector3<f64>> = (0..20).map(|k| Vector3::repeat(offset) + dir * (k as f64 * 0.7)).collect();
        let y: Vec<Vector3<f64>> = x.iter().map(|p| p * 1.1 + Vector3::new(1.0, 2.0, 3.0)).collect();
        for scale in [false, true] {
            let e = umeyama(&x, &y, 3, scale).unwrap_err();
            let is_degenerate = matches!(e, EvalError::DegenerateAlignment { .. });
            prop_assert!(is_degenerate, "{}", e);
        }
    }
}

#[test]
fn processing_accuracy_counts_poses_within_both_tolerances() {
    let reference: Vec<Se3> =
        (0..10).map(|k| Se3::from_translation(Vector3::new(k as f64, 0.0, 0.0))).collect();
    let mut est = reference.clone();
    est[2] = Se3::from_translation(Vector3::new(2.0, 0.2, 0.0)); // 0.2 m off
    est[5] = Se3::new(So3::rz(0.1), *reference[5].translation()); // 0.1 rad off
    let a = processing_accuracy(&reference, &est, 0.1, 0.05).unwrap();
    assert_eq!((a.n_within, a.n), (8, 10));
    assert!((a.share - 0.8).abs() < 1e-15);
    assert_eq!(processing_accuracy(&reference, &est, 0.3, 0.2).unwrap().n_within, 10);
    assert!(processing_accuracy(&reference, &est, -1.0, 0.2).is_err());
    assert!(processing_accuracy(&reference, &est[..3], 1.0, 0.2).is_err());
}

fn stamped(times_ms: &[i64]) -> Trajectory<Se3> {
    Trajectory::from_poses(
        times_ms
            .iter()
            .map(|&ms| StampedPose {
                t: Timestamp::from_nanos(ms * 1_000_000),
                pose: Se3::from_translation(Vector3::new(ms as f64, 0.0, 0.0)),
            })
            .collect(),
    )
    .unwrap()
}

#[test]
fn association_follows_evo() {
    let reference = stamped(&[0, 100, 200, 300, 400]);
    // Estimate shorter: walked; 150 is 50 ms from both neighbours (beyond 10 ms), 305 → 300,
    // 395 → 400.
    let estimate = stamped(&[2, 150, 305, 395]);
    let a = associate(&reference, &estimate, &AssociationOptions::default()).unwrap();
    assert_eq!(a.pairs, vec![(0, 0), (3, 2), (4, 3)]);
    // A tie goes to the earlier stamp.
    let opts =
        AssociationOptions { max_diff: TimeDelta::from_nanos(50_000_000), offset: TimeDelta::ZERO };
    let a = associate(&reference, &estimate, &opts).unwrap();
    assert_eq!(a.pairs[1], (1, 1));
    // An offset added to the estimate.
    let shifted = stamped(&[1000, 1100, 1200]);
    let opts = AssociationOptions {
        max_diff: TimeDelta::from_nanos(10_000_000),
        offset: TimeDelta::from_nanos(-1_000_000_000),
    };
    assert_eq!(associate(&reference, &shifted, &opts).unwrap().pairs, vec![(0, 0), (1, 1), (2, 2)]);
    // The estimate longer: the reference is walked.
    let dense = stamped(&(0..50).map(|k| 10 * k).collect::<Vec<_>>());
    let a = associate(&reference, &dense, &AssociationOptions::default()).unwrap();
    assert_eq!(a.pairs, vec![(0, 0), (1, 10), (2, 20), (3, 30), (4, 40)]);
    // Too few common stamps.
    let e =
        associate(&reference, &stamped(&[5000, 6000]), &AssociationOptions::default()).unwrap_err();
    assert!(matches!(e, EvalError::NoCommonStamps { .. }), "{e}");
    assert!(e.to_string().contains("no common timestamps"));
    let e = ape(
        &reference,
        &stamped(&[0, 5000]),
        &ApeOptions { align: AlignOptions::new(Alignment::Se3), ..Default::default() },
    )
    .unwrap_err();
    assert!(matches!(e, EvalError::DegenerateAlignment { n_points: 1, .. }), "{e}");
}
