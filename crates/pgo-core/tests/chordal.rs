//! Chordal initialisation: exact recovery of noise-free graphs (2-D and 3-D, any anchor),
//! behaviour on a noisy loop, the input errors, and the g2o benchmarks when `$SLAM_DATA` is
//! present (skipped with a printed reason otherwise).

use std::f64::consts::PI;
use std::path::Path;
use std::time::Instant;

use nalgebra::{Matrix3, Matrix6, SMatrix, Vector2, Vector3, Vector6};
use pgo_core::chordal::{
    ChordalError, ChordalOptions, RelativePose2, RelativePose3, RotationWeighting,
    chordal_initialization_2d, chordal_initialization_2d_with_options, chordal_initialization_3d,
    chordal_initialization_3d_with_options,
};
use proptest::prelude::*;
use proptest::sample::Index;
use proptest::test_runner::{RngAlgorithm, TestRng};
use slam_core::{LieGroup, Se2, Se3, So2, So3};
use slam_testkit::strategies;

// ------------------------------------------------------------------------------------------
// Helpers

/// A seeded generator (ChaCha) for the deterministic noisy tests.
fn seeded(seed: u64) -> TestRng {
    let mut bytes = [0u8; 32];
    bytes[..8].copy_from_slice(&seed.to_le_bytes());
    TestRng::from_seed(RngAlgorithm::ChaCha, &bytes)
}

/// A standard normal sample (Box–Muller).
fn gaussian(rng: &mut TestRng) -> f64 {
    let u1: f64 = 1.0 - rng.random::<f64>(); // (0, 1]
    let u2: f64 = rng.random::<f64>();
    (-2.0 * u1.ln()).sqrt() * (2.0 * PI * u2).cos()
}

/// `A Aᵀ + 0.1 I` from `N²` entries in `[−1, 1]`: a well-conditioned SPD matrix.
fn spd<const N: usize>(entries: &[f64]) -> SMatrix<f64, N, N> {
    let a = SMatrix::<f64, N, N>::from_iterator(entries.iter().copied());
    a * a.transpose() + SMatrix::<f64, N, N>::identity() * 0.1
}

/// Edges of a random spanning tree (pose `k` hangs off a random earlier pose) plus loop edges,
/// with random directions: `(from, to)` pairs.
fn graph_edges(
    n: usize,
    parents: &[Index],
    flips: &[bool],
    loops: &[(Index, Index)],
) -> Vec<(usize, usize)> {
    let mut edges = Vec::new();
    for k in 1..n {
        let parent = parents[k - 1].index(k);
        edges.push(if flips[k - 1] { (k, parent) } else { (parent, k) });
    }
    for (a, b) in loops {
        let (a, b) = (a.index(n), b.index(n));
        if a != b {
            edges.push((a, b));
        }
    }
    edges
}

fn max_rotation_difference_3d(a: &So3, b: &So3) -> f64 {
    (a.matrix() - b.matrix()).amax()
}

/// RMS rotation angle of `estimate[k]⁻¹ · truth[k]` over all poses (3-D).
fn rms_rotation_error_3d(estimate: &[Se3], truth: &[Se3]) -> f64 {
    let sum: f64 = estimate
        .iter()
        .zip(truth)
        .map(|(e, t)| e.rotation().between(t.rotation()).angle_rad().powi(2))
        .sum();
    (sum / estimate.len() as f64).sqrt()
}

/// RMS rotation angle of `estimate[k]⁻¹ · truth[k]` over all poses (2-D).
fn rms_rotation_error_2d(estimate: &[Se2], truth: &[Se2]) -> f64 {
    let sum: f64 = estimate
        .iter()
        .zip(truth)
        .map(|(e, t)| e.rotation().between(t.rotation()).angle_rad().powi(2))
        .sum();
    (sum / estimate.len() as f64).sqrt()
}

fn compose_chain_3d(edges: &[RelativePose3], n: usize) -> Vec<Se3> {
    let mut poses = vec![Se3::identity(); n];
    for e in edges.iter().filter(|e| e.to == e.from + 1) {
        poses[e.to] = poses[e.from].compose(&e.measurement);
    }
    poses
}

fn compose_chain_2d(edges: &[RelativePose2], n: usize) -> Vec<Se2> {
    let mut poses = vec![Se2::identity(); n];
    for e in edges.iter().filter(|e| e.to == e.from + 1) {
        poses[e.to] = poses[e.from].compose(&e.measurement);
    }
    poses
}

// ------------------------------------------------------------------------------------------
// Noise-free graphs are recovered exactly

/// A random 3-D graph: true poses, tree + loop edges, information, anchor.
fn random_graph_3d() -> impl Strategy<Value = (Vec<Se3>, Vec<RelativePose3>, usize)> {
    (2usize..25).prop_flat_map(|n| {
        (
            prop::collection::vec(strategies::se3(10.0), n),
            prop::collection::vec(any::<Index>(), n - 1),
            prop::collection::vec(any::<bool>(), n - 1),
            prop::collection::vec((any::<Index>(), any::<Index>()), 0..15),
            prop::collection::vec(-1.0..1.0f64, 36 * (n + 15)),
            any::<Index>(),
        )
            .prop_map(move |(truth, parents, flips, loops, info, anchor)| {
                let edges = graph_edges(n, &parents, &flips, &loops)
                    .into_iter()
                    .enumerate()
                    .map(|(k, (from, to))| RelativePose3 {
                        from,
                        to,
                        measurement: truth[from].between(&truth[to]),
                        information: spd::<6>(&info[36 * k..36 * (k + 1)]),
                    })
                    .collect();
                (truth, edges, anchor.index(n))
            })
    })
}

/// A random 2-D graph: true poses, tree + loop edges, information, anchor.
fn random_graph_2d() -> impl Strategy<Value = (Vec<Se2>, Vec<RelativePose2>, usize)> {
    (2usize..40).prop_flat_map(|n| {
        (
            prop::collection::vec(strategies::se2(10.0), n),
            prop::collection::vec(any::<Index>(), n - 1),
            prop::collection::vec(any::<bool>(), n - 1),
            prop::collection::vec((any::<Index>(), any::<Index>()), 0..20),
            prop::collection::vec(-1.0..1.0f64, 9 * (n + 20)),
            any::<Index>(),
        )
            .prop_map(move |(truth, parents, flips, loops, info, anchor)| {
                let edges = graph_edges(n, &parents, &flips, &loops)
                    .into_iter()
                    .enumerate()
                    .map(|(k, (from, to))| RelativePose2 {
                        from,
                        to,
                        measurement: truth[from].between(&truth[to]),
                        information: spd::<3>(&info[9 * k..9 * (k + 1)]),
                    })
                    .collect();
                (truth, edges, anchor.index(n))
            })
    })
}

fn all_weightings() -> impl Strategy<Value = RotationWeighting> {
    prop_oneof![
        Just(RotationWeighting::MeanInformation),
        Just(RotationWeighting::MeanCovariance),
        Just(RotationWeighting::Unit),
    ]
}

proptest! {
    #![proptest_config(slam_testkit::proptest_config(64))]

    #[test]
    fn noise_free_3d_graph_is_recovered_exactly(
        (truth, edges, anchor) in random_graph_3d(),
        weighting in all_weightings(),
    ) {
        let options = ChordalOptions { rotation_weighting: weighting };
        let estimate =
            chordal_initialization_3d_with_options(truth.len(), &edges, anchor, &options).unwrap();
        prop_assert_eq!(estimate.len(), truth.len());
        prop_assert_eq!(estimate[anchor], Se3::identity());
        let anchor_inv = truth[anchor].inverse();
        for (k, (e, t)) in estimate.iter().zip(&truth).enumerate() {
            let expected = anchor_inv.compose(t);
            let dr = max_rotation_difference_3d(e.rotation(), expected.rotation());
            let dt = (e.translation() - expected.translation()).amax();
            prop_assert!(dr < 1e-9, "pose {k}: rotation off by {dr:e}");
            prop_assert!(
                dt < 1e-9 * (1.0 + expected.translation().norm()),
                "pose {k}: translation off by {dt:e}"
            );
        }
    }

    #[test]
    fn noise_free_2d_graph_is_recovered_exactly(
        (truth, edges, anchor) in random_graph_2d(),
        weighting in all_weightings(),
    ) {
        let options = ChordalOptions { rotation_weighting: weighting };
        let estimate =
            chordal_initialization_2d_with_options(truth.len(), &edges, anchor, &options).unwrap();
        prop_assert_eq!(estimate.len(), truth.len());
        prop_assert_eq!(estimate[anchor], Se2::identity());
        let anchor_inv = truth[anchor].inverse();
        for (k, (e, t)) in estimate.iter().zip(&truth).enumerate() {
            let expected = anchor_inv.compose(t);
            let dr = (e.rotation().matrix() - expected.rotation().matrix()).amax();
            let dt = (e.translation() - expected.translation()).amax();
            prop_assert!(dr < 1e-9, "pose {k}: rotation off by {dr:e}");
            prop_assert!(
                dt < 1e-9 * (1.0 + expected.translation().norm()),
                "pose {k}: translation off by {dt:e}"
            );
        }
    }
}

#[test]
fn anchor_other_than_zero_is_fixed_at_the_identity() {
    // A square with a diagonal, anchored at pose 2.
    let truth = [
        Se3::new(So3::rz(0.3), Vector3::new(1.0, 2.0, 3.0)),
        Se3::new(So3::rx(1.0), Vector3::new(4.0, 2.0, 3.0)),
        Se3::new(So3::ry(-2.0), Vector3::new(4.0, 5.0, 1.0)),
        Se3::new(So3::exp(&Vector3::new(0.5, -1.0, 2.5)), Vector3::new(1.0, 5.0, -2.0)),
    ];
    let pairs = [(0, 1), (1, 2), (3, 2), (3, 0), (0, 2)];
    let edges: Vec<_> = pairs
        .iter()
        .map(|&(from, to)| RelativePose3 {
            from,
            to,
            measurement: truth[from].between(&truth[to]),
            information: Matrix6::identity(),
        })
        .collect();
    let estimate = chordal_initialization_3d(4, &edges, 2).unwrap();
    assert_eq!(estimate[2], Se3::identity());
    for k in 0..4 {
        let expected = truth[2].between(&truth[k]);
        assert!(max_rotation_difference_3d(estimate[k].rotation(), expected.rotation()) < 1e-12);
        assert!((estimate[k].translation() - expected.translation()).amax() < 1e-12);
    }

    let truth2 = [
        Se2::from_parts(So2::from_angle(0.3), Vector2::new(1.0, 2.0)),
        Se2::from_parts(So2::from_angle(3.0), Vector2::new(4.0, 2.0)),
        Se2::from_parts(So2::from_angle(-2.0), Vector2::new(4.0, 5.0)),
    ];
    let edges2: Vec<_> = [(0, 1), (2, 1), (0, 2)]
        .iter()
        .map(|&(from, to)| RelativePose2 {
            from,
            to,
            measurement: truth2[from].between(&truth2[to]),
            information: Matrix3::identity(),
        })
        .collect();
    let estimate2 = chordal_initialization_2d(3, &edges2, 1).unwrap();
    assert_eq!(estimate2[1], Se2::identity());
    for k in 0..3 {
        let expected = truth2[1].between(&truth2[k]);
        assert!((estimate2[k].to_matrix() - expected.to_matrix()).amax() < 1e-12);
    }
}

#[test]
fn single_pose_without_edges_is_the_identity() {
    assert_eq!(chordal_initialization_3d(1, &[], 0).unwrap(), vec![Se3::identity()]);
    assert_eq!(chordal_initialization_2d(1, &[], 0).unwrap(), vec![Se2::identity()]);
}

// ------------------------------------------------------------------------------------------
// A noisy loop: chordal spreads the loop-closure error, odometry accumulates it

/// Ground truth on a closed helix-free loop of `n` poses (radius 10 m, some roll/pitch wobble).
fn loop_truth_3d(n: usize) -> Vec<Se3> {
    (0..n)
        .map(|k| {
            let a = 2.0 * PI * k as f64 / n as f64;
            let r = So3::rz(a + PI / 2.0).compose(&So3::rx(0.2 * (3.0 * a).sin()));
            Se3::new(r, Vector3::new(10.0 * a.cos(), 10.0 * a.sin(), 0.5 * (2.0 * a).sin()))
        })
        .collect()
}

fn noisy_loop_3d(
    truth: &[Se3],
    sigma_rot_rad: f64,
    sigma_t_m: f64,
    rng: &mut TestRng,
) -> Vec<RelativePose3> {
    let n = truth.len();
    let mut information = Matrix6::zeros();
    for a in 0..3 {
        information[(a, a)] = 1.0 / (sigma_rot_rad * sigma_rot_rad);
        information[(a + 3, a + 3)] = 1.0 / (sigma_t_m * sigma_t_m);
    }
    let mut edges = Vec::with_capacity(n);
    for k in 0..n {
        let (from, to) = if k + 1 < n { (k, k + 1) } else { (n - 1, 0) };
        let noise = Vector6::new(
            sigma_rot_rad * gaussian(rng),
            sigma_rot_rad * gaussian(rng),
            sigma_rot_rad * gaussian(rng),
            sigma_t_m * gaussian(rng),
            sigma_t_m * gaussian(rng),
            sigma_t_m * gaussian(rng),
        );
        let measurement = truth[from].between(&truth[to]).compose(&Se3::exp(&noise));
        edges.push(RelativePose3 { from, to, measurement, information });
    }
    edges
}

/// Seeds per noisy-loop test.
const N_SEEDS: u64 = 16;

/// Chordal spreads the closure error over the loop (a Brownian bridge) where odometry lets it
/// accumulate (a random walk): better on average and in most realisations, though not in every
/// one (a walk that happens to end near zero can beat the bridge).
fn check_chordal_beats_odometry(errors: &[(f64, f64)]) {
    let n = errors.len() as f64;
    let mean_chordal = errors.iter().map(|e| e.0).sum::<f64>() / n;
    let mean_odometry = errors.iter().map(|e| e.1).sum::<f64>() / n;
    let n_wins = errors.iter().filter(|e| e.0 < e.1).count();
    println!(
        "mean RMS rotation error chordal {mean_chordal:.4} rad, odometry {mean_odometry:.4} rad; \
         chordal better in {n_wins} of {} runs",
        errors.len()
    );
    assert!(mean_chordal < 0.8 * mean_odometry, "{mean_chordal} vs {mean_odometry}");
    assert!(4 * n_wins >= 3 * errors.len(), "chordal better in only {n_wins} runs");
}

#[test]
fn noisy_loop_3d_rotations_beat_odometry() {
    let n = 60;
    let truth = loop_truth_3d(n);
    let truth_rel: Vec<Se3> = truth.iter().map(|t| truth[0].between(t)).collect();
    let mut errors = Vec::new();
    for seed in 0..N_SEEDS {
        let edges = noisy_loop_3d(&truth, 0.02, 0.05, &mut seeded(seed));
        let chordal = chordal_initialization_3d(n, &edges, 0).unwrap();
        let odometry = compose_chain_3d(&edges, n);
        let e_chordal = rms_rotation_error_3d(&chordal, &truth_rel);
        let e_odometry = rms_rotation_error_3d(&odometry, &truth_rel);
        println!(
            "seed {seed}: RMS rotation error chordal {e_chordal:.4} rad, odometry {e_odometry:.4} rad"
        );
        errors.push((e_chordal, e_odometry));
    }
    check_chordal_beats_odometry(&errors);
}

#[test]
fn noisy_loop_2d_rotations_beat_odometry() {
    let n = 80;
    let truth: Vec<Se2> = (0..n)
        .map(|k| {
            let a = 2.0 * PI * k as f64 / n as f64;
            Se2::from_parts(
                So2::from_angle(a + PI / 2.0),
                Vector2::new(10.0 * a.cos(), 5.0 * a.sin()),
            )
        })
        .collect();
    let truth_rel: Vec<Se2> = truth.iter().map(|t| truth[0].between(t)).collect();
    let (sigma_rot_rad, sigma_t_m) = (0.02, 0.05);
    let information = Matrix3::from_diagonal(&Vector3::new(
        1.0 / (sigma_t_m * sigma_t_m),
        1.0 / (sigma_t_m * sigma_t_m),
        1.0 / (sigma_rot_rad * sigma_rot_rad),
    ));
    let mut errors = Vec::new();
    for seed in 0..N_SEEDS {
        let mut rng = seeded(100 + seed);
        let edges: Vec<_> = (0..n)
            .map(|k| {
                let (from, to) = if k + 1 < n { (k, k + 1) } else { (n - 1, 0) };
                let noise = Vector3::new(
                    sigma_t_m * gaussian(&mut rng),
                    sigma_t_m * gaussian(&mut rng),
                    sigma_rot_rad * gaussian(&mut rng),
                );
                let measurement = truth[from].between(&truth[to]).compose(&Se2::exp(&noise));
                RelativePose2 { from, to, measurement, information }
            })
            .collect();
        let chordal = chordal_initialization_2d(n, &edges, 0).unwrap();
        let odometry = compose_chain_2d(&edges, n);
        let e_chordal = rms_rotation_error_2d(&chordal, &truth_rel);
        let e_odometry = rms_rotation_error_2d(&odometry, &truth_rel);
        println!(
            "seed {seed}: RMS rotation error chordal {e_chordal:.4} rad, odometry {e_odometry:.4} rad"
        );
        errors.push((e_chordal, e_odometry));
    }
    check_chordal_beats_odometry(&errors);
}

// ------------------------------------------------------------------------------------------
// Errors

fn identity_edge_3d(from: usize, to: usize) -> RelativePose3 {
    RelativePose3 { from, to, measurement: Se3::identity(), information: Matrix6::identity() }
}

fn identity_edge_2d(from: usize, to: usize) -> RelativePose2 {
    RelativePose2 { from, to, measurement: Se2::identity(), information: Matrix3::identity() }
}

#[test]
fn disconnected_pose_is_named() {
    let edges = [identity_edge_3d(0, 1), identity_edge_3d(2, 1), identity_edge_3d(3, 4)];
    assert_eq!(
        chordal_initialization_3d(5, &edges, 0),
        Err(ChordalError::Disconnected { pose_idx: 3, anchor: 0, n_disconnected: 2 })
    );
    assert_eq!(
        chordal_initialization_3d(5, &edges, 4),
        Err(ChordalError::Disconnected { pose_idx: 0, anchor: 4, n_disconnected: 3 })
    );
    // A pose with no edges at all.
    let edges2 = [identity_edge_2d(0, 1), identity_edge_2d(1, 3)];
    let err = chordal_initialization_2d(4, &edges2, 0).unwrap_err();
    assert_eq!(err, ChordalError::Disconnected { pose_idx: 2, anchor: 0, n_disconnected: 1 });
    assert!(err.to_string().contains("pose 2"), "{err}");
}

#[test]
fn bad_sizes_and_indices_are_errors() {
    assert_eq!(chordal_initialization_3d(0, &[], 0), Err(ChordalError::NoPoses));
    assert_eq!(chordal_initialization_2d(0, &[], 0), Err(ChordalError::NoPoses));
    assert_eq!(
        chordal_initialization_3d(3, &[identity_edge_3d(0, 1)], 3),
        Err(ChordalError::AnchorOutOfRange { anchor: 3, n_poses: 3 })
    );
    assert_eq!(
        chordal_initialization_2d(2, &[identity_edge_2d(0, 1), identity_edge_2d(1, 7)], 0),
        Err(ChordalError::EdgeIndexOutOfRange { edge_idx: 1, from: 1, to: 7, n_poses: 2 })
    );
    assert_eq!(
        chordal_initialization_3d(2, &[identity_edge_3d(9, 1)], 0),
        Err(ChordalError::EdgeIndexOutOfRange { edge_idx: 0, from: 9, to: 1, n_poses: 2 })
    );
}

#[test]
fn non_finite_input_is_an_error() {
    let mut e = identity_edge_3d(0, 1);
    e.information[(4, 4)] = f64::NAN;
    assert_eq!(
        chordal_initialization_3d(2, &[e], 0),
        Err(ChordalError::NonFinite { edge_idx: 0, what: "information" })
    );
    let mut e = identity_edge_3d(0, 1);
    e.measurement = Se3::from_translation(Vector3::new(1.0, f64::INFINITY, 0.0));
    assert_eq!(
        chordal_initialization_3d(2, &[identity_edge_3d(0, 1), e], 0),
        Err(ChordalError::NonFinite { edge_idx: 1, what: "measurement translation" })
    );
    let mut e = identity_edge_3d(0, 1);
    e.measurement = Se3::from_rotation(So3::from_matrix_unchecked(Matrix3::from_element(f64::NAN)));
    assert_eq!(
        chordal_initialization_3d(2, &[e], 0),
        Err(ChordalError::NonFinite { edge_idx: 0, what: "measurement rotation" })
    );
    let e = RelativePose2 {
        from: 0,
        to: 1,
        measurement: Se2::from_parts(So2::identity(), Vector2::new(f64::NAN, 0.0)),
        information: Matrix3::identity(),
    };
    assert_eq!(
        chordal_initialization_2d(2, &[e], 0),
        Err(ChordalError::NonFinite { edge_idx: 0, what: "measurement translation" })
    );
}

#[test]
fn non_positive_definite_information_is_an_error() {
    let mut e = identity_edge_3d(0, 1);
    e.information[(1, 1)] = 0.0;
    assert_eq!(
        chordal_initialization_3d(2, &[e], 0),
        Err(ChordalError::InformationNotPositiveDefinite { edge_idx: 0 })
    );
    let mut e = identity_edge_2d(0, 1);
    e.information[(2, 2)] = -1.0;
    assert_eq!(
        chordal_initialization_2d(2, &[identity_edge_2d(0, 1), e], 0),
        Err(ChordalError::InformationNotPositiveDefinite { edge_idx: 1 })
    );
}

#[test]
fn errors_have_lower_case_actionable_messages() {
    let errors = [
        ChordalError::NoPoses,
        ChordalError::AnchorOutOfRange { anchor: 3, n_poses: 3 },
        ChordalError::Disconnected { pose_idx: 3, anchor: 0, n_disconnected: 1 },
        ChordalError::Singular { stage: pgo_core::chordal::ChordalStage::Rotations },
    ];
    for e in errors {
        let m = e.to_string();
        assert!(m.starts_with(|c: char| c.is_lowercase()), "{m}");
        assert!(!m.ends_with('.'), "{m}");
        assert!(m.contains(';'), "{m}");
    }
}

// ------------------------------------------------------------------------------------------
// g2o benchmarks (when $SLAM_DATA is present)

/// A test-only reader of `EDGE_SE3:QUAT` lines: information read as GTSAM's `readG2o` does —
/// the 21 upper-triangle row-major values in `(x, y, z, qx, qy, qz)` order, permuted to
/// `[rot; trans]` and not rescaled. Returns the pose count (max index + 1) and the edges.
fn read_g2o_3d(path: &Path) -> (usize, Vec<RelativePose3>) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut edges = Vec::new();
    let mut n = 0;
    for line in text.lines() {
        let mut tokens = line.split_whitespace();
        if tokens.next() != Some("EDGE_SE3:QUAT") {
            continue;
        }
        let from: usize = tokens.next().unwrap().parse().unwrap();
        let to: usize = tokens.next().unwrap().parse().unwrap();
        let v: Vec<f64> = tokens.map(|t| t.parse().unwrap()).collect();
        assert_eq!(v.len(), 7 + 21, "{line}");
        let rotation = So3::from_quaternion_wxyz(v[6], v[3], v[4], v[5]).unwrap();
        let measurement = Se3::new(rotation, Vector3::new(v[0], v[1], v[2]));
        let mut g2o_info = Matrix6::zeros();
        let mut k = 7;
        for r in 0..6 {
            for c in r..6 {
                g2o_info[(r, c)] = v[k];
                g2o_info[(c, r)] = v[k];
                k += 1;
            }
        }
        // Ours [ω; v] ← g2o (t, q_xyz).
        let perm = [3, 4, 5, 0, 1, 2];
        let information = Matrix6::from_fn(|r, c| g2o_info[(perm[r], perm[c])]);
        n = n.max(from + 1).max(to + 1);
        edges.push(RelativePose3 { from, to, measurement, information });
    }
    (n, edges)
}

/// A test-only reader of `EDGE_SE2` lines (information `[x, y, θ]`, upper triangle).
fn read_g2o_2d(path: &Path) -> (usize, Vec<RelativePose2>) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut edges = Vec::new();
    let mut n = 0;
    for line in text.lines() {
        let mut tokens = line.split_whitespace();
        if tokens.next() != Some("EDGE_SE2") {
            continue;
        }
        let from: usize = tokens.next().unwrap().parse().unwrap();
        let to: usize = tokens.next().unwrap().parse().unwrap();
        let v: Vec<f64> = tokens.map(|t| t.parse().unwrap()).collect();
        assert_eq!(v.len(), 3 + 6, "{line}");
        let measurement = Se2::from_parts(So2::from_angle(v[2]), Vector2::new(v[0], v[1]));
        let information = Matrix3::new(v[3], v[4], v[5], v[4], v[6], v[7], v[5], v[7], v[8]);
        n = n.max(from + 1).max(to + 1);
        edges.push(RelativePose2 { from, to, measurement, information });
    }
    (n, edges)
}

/// `½ Σ rᵀ Ω r`, `r = Log(Z⁻¹ X_i⁻¹ X_j)`.
fn cost_3d(poses: &[Se3], edges: &[RelativePose3]) -> f64 {
    edges
        .iter()
        .map(|e| {
            let r = e.measurement.between(&poses[e.from].between(&poses[e.to])).log();
            0.5 * (r.transpose() * e.information * r)[(0, 0)]
        })
        .sum()
}

/// `½ Σ rᵀ Ω r`, `r = Log(Z⁻¹ X_i⁻¹ X_j)` (true SE(2) log).
fn cost_2d(poses: &[Se2], edges: &[RelativePose2]) -> f64 {
    edges
        .iter()
        .map(|e| {
            let r = e.measurement.between(&poses[e.from].between(&poses[e.to])).log();
            0.5 * (r.transpose() * e.information * r)[(0, 0)]
        })
        .sum()
}

/// Runs chordal on each 3-D file (the first two must exist, or the test is skipped) and
/// reports the cost of the chordal estimate against the odometry chain.
#[test]
fn g2o_3d_benchmarks_start_better_than_odometry() {
    let root = match slam_testkit::dataset("g2o/3d") {
        Ok(root) => root,
        Err(skip) => return eprintln!("{skip}"),
    };
    let dir = root.join("g2o/3d");
    if !dir.join("torus3D.g2o").exists() || !dir.join("sphere2500.g2o").exists() {
        println!(
            "skipped: no g2o/3d/torus3D.g2o or sphere2500.g2o under {} (set SLAM_DATA)",
            dir.display()
        );
        return;
    }
    for name in ["torus3D", "sphere2500", "parking-garage", "smallGrid3D", "tinyGrid3D"] {
        let path = dir.join(format!("{name}.g2o"));
        if !path.exists() {
            println!("{name}: not present, skipped");
            continue;
        }
        let (n, edges) = read_g2o_3d(&path);
        let odometry = compose_chain_3d(&edges, n);
        let start = Instant::now();
        let chordal = chordal_initialization_3d(n, &edges, 0).unwrap();
        let seconds = start.elapsed().as_secs_f64();
        let start = Instant::now();
        let options = ChordalOptions { rotation_weighting: RotationWeighting::MeanCovariance };
        let chordal_mc = chordal_initialization_3d_with_options(n, &edges, 0, &options).unwrap();
        let seconds_mc = start.elapsed().as_secs_f64();
        let (c_odo, c_ch, c_mc) =
            (cost_3d(&odometry, &edges), cost_3d(&chordal, &edges), cost_3d(&chordal_mc, &edges));
        println!(
            "{name}: {n} poses, {} edges; cost ½Σrᵀ Ωr odometry {c_odo:.6e}, chordal {c_ch:.6e} \
             ({seconds:.3} s), chordal/mean-covariance {c_mc:.6e} ({seconds_mc:.3} s)",
            edges.len()
        );
        if name == "torus3D" || name == "sphere2500" {
            assert!(c_ch < c_odo, "{name}: chordal {c_ch} vs odometry {c_odo}");
        }
    }
}

/// The same report for the 2-D files (not asserted: informational).
#[test]
fn g2o_2d_benchmarks_report() {
    let root = match slam_testkit::dataset("g2o/2d") {
        Ok(root) => root,
        Err(skip) => return eprintln!("{skip}"),
    };
    let dir = root.join("g2o/2d");
    if !dir.exists() {
        println!("skipped: no g2o/2d under {} (set SLAM_DATA)", dir.display());
        return;
    }
    for name in ["M3500", "manhattan", "intel", "CSAIL", "MIT", "kitti_00"] {
        let path = dir.join(format!("{name}.g2o"));
        if !path.exists() {
            println!("{name}: not present, skipped");
            continue;
        }
        let (n, edges) = read_g2o_2d(&path);
        let odometry = compose_chain_2d(&edges, n);
        let start = Instant::now();
        let chordal = chordal_initialization_2d(n, &edges, 0).unwrap();
        let seconds = start.elapsed().as_secs_f64();
        println!(
            "{name}: {n} poses, {} edges; cost ½Σrᵀ Ωr odometry {:.6e}, chordal {:.6e} ({seconds:.3} s)",
            edges.len(),
            cost_2d(&odometry, &edges),
            cost_2d(&chordal, &edges)
        );
    }
}
