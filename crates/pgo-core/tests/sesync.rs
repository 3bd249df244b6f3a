//! SE-Sync: the factor's Jacobians, the objective and its translation elimination, recovery of
//! noise-free graphs, rejection of non-optimal candidates, and Clarabel's SDP relaxation as an
//! independent oracle for the certified optimum on small graphs (dn ≤ 60).

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};
use nalgebra::{DMatrix, DVector, Vector3, Vector6};
use pgo_core::sesync::{
    LiftedPose, SeSyncEdge, SeSyncFactor, SeSyncOptions, SeSyncProblem, certify, dense_data_matrix,
    rotation_objective, solve,
};
use proptest::prelude::*;
use rand::Rng;
use slam_core::graph::{Factor, Key, Values, Variable};
use slam_core::{LieGroup, Se2, Se3, So3};
use slam_testkit::strategies as st;
use slam_testkit::{check_factor_jacobians, rng};

fn mat(m: impl IntoIterator<Item = f64>, d: usize) -> DMatrix<f64> {
    DMatrix::from_iterator(d, d, m)
}

fn edge3(i: usize, j: usize, z: &Se3, kappa: f64, tau: f64) -> SeSyncEdge {
    SeSyncEdge {
        i,
        j,
        rotation: mat(z.rotation().matrix().iter().copied(), 3),
        translation: DVector::from_column_slice(z.translation().as_slice()),
        kappa,
        tau,
    }
}

fn edge2(i: usize, j: usize, z: &Se2, kappa: f64, tau: f64) -> SeSyncEdge {
    SeSyncEdge {
        i,
        j,
        rotation: mat(z.rotation().matrix().iter().copied(), 2),
        translation: DVector::from_column_slice(z.translation().as_slice()),
        kappa,
        tau,
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, .. ProptestConfig::default() })]

    #[test]
    fn factor_jacobians_3d(a in st::se3(5.0), b in st::se3(5.0), z in st::se3(3.0)) {
        let (ki, kj) = (Key::<Se3>::new(b'x', 0), Key::<Se3>::new(b'x', 1));
        let mut v = Values::new();
        v.insert(ki, a).unwrap();
        v.insert(kj, b).unwrap();
        let f = SeSyncFactor::new(ki, kj, edge3(0, 1, &z, 2.5, 0.7)).unwrap();
        check_factor_jacobians(&f, &v, 1e-6, 1e-6).map_err(TestCaseError::fail)?;
    }

    #[test]
    fn factor_jacobians_2d(a in st::se2(5.0), b in st::se2(5.0), z in st::se2(3.0)) {
        let (ki, kj) = (Key::<Se2>::new(b'x', 0), Key::<Se2>::new(b'x', 1));
        let mut v = Values::new();
        v.insert(ki, a).unwrap();
        v.insert(kj, b).unwrap();
        let f = SeSyncFactor::new(ki, kj, edge2(0, 1, &z, 2.5, 0.7)).unwrap();
        check_factor_jacobians(&f, &v, 1e-6, 1e-6).map_err(TestCaseError::fail)?;
    }
}

/// A 3-D graph of `n` poses on a helix with odometry and a loop edge every 5 poses,
/// measurements perturbed by `noise` (rotation and translation twist components uniform in
/// `±noise`).
fn graph3(n: usize, noise: f64, seed: u64) -> (SeSyncProblem, Vec<Se3>) {
    let mut r = rng(seed);
    let truth: Vec<Se3> = (0..n)
        .map(|i| {
            let t = i as f64 * 0.4;
            Se3::new(
                So3::rz(t) * So3::rx(0.2 * t.sin()),
                Vector3::new(3.0 * t.cos(), 3.0 * t.sin(), 0.3 * t),
            )
        })
        .collect();
    let mut edges = Vec::new();
    for i in 0..n {
        for j in [i + 1, i + 5] {
            if j < n {
                let w =
                    Vector6::from_fn(
                        |_, _| if noise > 0.0 { r.random_range(-noise..noise) } else { 0.0 },
                    );
                let z = truth[i].between(&truth[j]).compose(&Se3::exp(&w));
                edges.push(edge3(i, j, &z, 10.0 + i as f64, 5.0 + 0.1 * j as f64));
            }
        }
    }
    let p0 = truth[0].inverse();
    let truth = truth.iter().map(|x| p0.compose(x)).collect();
    (SeSyncProblem::new(3, n, edges).unwrap(), truth)
}

fn graph2(n: usize, noise: f64, seed: u64) -> SeSyncProblem {
    let mut r = rng(seed);
    let truth: Vec<Se2> =
        (0..n).map(|i| Se2::new((i % 6) as f64, (i / 6) as f64, 0.3 * i as f64)).collect();
    let mut edges = Vec::new();
    for i in 0..n {
        for j in [i + 1, i + 6] {
            if j < n {
                let w = nalgebra::Vector3::from_fn(|_, _| r.random_range(-noise..noise));
                let z = truth[i].between(&truth[j]).compose(&Se2::exp(&w));
                edges.push(edge2(i, j, &z, 4.0, 2.0 + i as f64 * 0.05));
            }
        }
    }
    SeSyncProblem::new(2, n, edges).unwrap()
}

#[test]
fn noise_free_graphs_are_recovered_and_certified() {
    let (p, truth) = graph3(20, 0.0, 1);
    let s = solve(&p, &SeSyncOptions::default()).unwrap();
    assert!(s.cost < 1e-12, "{}", s.cost);
    assert!(s.certificate.certified);
    for (x, r) in truth.iter().zip(&s.rotations) {
        let err = (r - mat(x.rotation().matrix().iter().copied(), 3)).norm();
        assert!(err < 1e-7, "rotation error {err}");
    }
    for (x, t) in truth.iter().zip(&s.translations) {
        assert!((t - DVector::from_column_slice(x.translation().as_slice())).norm() < 1e-6);
    }
}

#[test]
fn eliminating_translations_gives_the_minimum_over_them() {
    let (p, _) = graph3(15, 0.2, 2);
    let s = solve(&p, &SeSyncOptions::default()).unwrap();
    let f = rotation_objective(&p, &s.rotations).unwrap();
    assert!((f - s.cost).abs() <= 1e-9 * s.cost, "{f} vs {}", s.cost);
    // Any other translations cost more.
    let mut r = rng(3);
    for _ in 0..5 {
        let moved: Vec<DVector<f64>> = s
            .translations
            .iter()
            .map(|t| t + DVector::from_fn(3, |_, _| r.random_range(-0.1..0.1)))
            .collect();
        assert!(p.objective(&s.rotations, &moved) > f);
    }
    // And Q̃ evaluates the same function densely.
    let q = dense_data_matrix(&p).unwrap();
    let rt = DMatrix::from_fn(3 * p.num_poses(), 3, |row, k| s.rotations[row / 3][(k, row % 3)]);
    let dense = (rt.transpose() * &q * &rt).trace();
    assert!((dense - f).abs() <= 1e-9 * f);
}

#[test]
fn non_optimal_candidates_are_not_certified() {
    let (p, _) = graph3(15, 0.2, 4);
    let options = SeSyncOptions::default();
    let best = solve(&p, &options).unwrap();
    assert!(best.certificate.certified);
    let mut r = rng(5);
    let perturbed: Vec<DMatrix<f64>> = best
        .rotations
        .iter()
        .map(|m| {
            let w = Vector3::from_fn(|_, _| r.random_range(-0.3..0.3));
            m * mat(So3::exp(&w).matrix().iter().copied(), 3)
        })
        .collect();
    assert!(rotation_objective(&p, &perturbed).unwrap() > best.cost * 1.01);
    let c = certify(&p, &perturbed, &options).unwrap();
    assert!(!c.certified);
    assert!(c.lambda_min < -c.tolerance, "λ_min {} η {}", c.lambda_min, c.tolerance);
}

#[test]
fn bad_problems_are_errors() {
    let z = Se3::identity();
    assert!(SeSyncProblem::new(4, 2, vec![]).is_err());
    assert!(SeSyncProblem::new(3, 2, vec![edge3(0, 2, &z, 1.0, 1.0)]).is_err());
    assert!(SeSyncProblem::new(3, 2, vec![edge3(1, 1, &z, 1.0, 1.0)]).is_err());
    assert!(SeSyncProblem::new(3, 2, vec![edge3(0, 1, &z, -1.0, 1.0)]).is_err());
    assert!(SeSyncProblem::new(3, 2, vec![edge3(0, 1, &z, 1.0, f64::NAN)]).is_err());
    // Three poses, pose 2 unconnected.
    let p = SeSyncProblem::new(3, 3, vec![edge3(0, 1, &z, 1.0, 1.0)]).unwrap();
    assert!(matches!(
        solve(&p, &SeSyncOptions::default()),
        Err(pgo_core::sesync::SeSyncError::Disconnected)
    ));
}

/// `min tr(Q̃ Z)` s.t. `Z ⪰ 0`, `Z_pp = I_d`, with Clarabel's PSD cone (theory.md §E.6): the
/// variable is the upper triangle of `Z`, column by column, unscaled; the cone sees it scaled
/// by √2 off the diagonal.
fn sdp_optimum(q: &DMatrix<f64>, d: usize) -> f64 {
    let dn = q.nrows();
    let idx = |a: usize, b: usize| b * (b + 1) / 2 + a;
    let nvec = dn * (dn + 1) / 2;
    let mut cost = vec![0.0; nvec];
    for b in 0..dn {
        for a in 0..=b {
            cost[idx(a, b)] = if a == b { q[(a, a)] } else { 2.0 * q[(a, b)] };
        }
    }
    // Equalities: every entry of every diagonal block.
    let mut rows: Vec<(usize, usize, f64)> = Vec::new(); // (row, col, value)
    let mut rhs = Vec::new();
    for p in 0..dn / d {
        for b in 0..d {
            for a in 0..=b {
                rows.push((rhs.len(), idx(p * d + a, p * d + b), 1.0));
                rhs.push(if a == b { 1.0 } else { 0.0 });
            }
        }
    }
    let n_eq = rhs.len();
    for b in 0..dn {
        for a in 0..=b {
            let k = idx(a, b);
            rows.push((n_eq + k, k, if a == b { -1.0 } else { -std::f64::consts::SQRT_2 }));
            rhs.push(0.0);
        }
    }
    // CSC by columns.
    rows.sort_by_key(|&(r, c, _)| (c, r));
    let mut colptr = vec![0usize; nvec + 1];
    for &(_, c, _) in &rows {
        colptr[c + 1] += 1;
    }
    for c in 0..nvec {
        colptr[c + 1] += colptr[c];
    }
    let a = CscMatrix::new(
        rhs.len(),
        nvec,
        colptr,
        rows.iter().map(|r| r.0).collect(),
        rows.iter().map(|r| r.2).collect(),
    );
    let p = CscMatrix::<f64>::zeros((nvec, nvec));
    let cones = [SupportedConeT::ZeroConeT(n_eq), SupportedConeT::PSDTriangleConeT(dn)];
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .tol_gap_abs(1e-10)
        .tol_gap_rel(1e-10)
        .tol_feas(1e-10)
        .direct_solve_method("faer".to_owned())
        .build()
        .unwrap();
    let mut solver = DefaultSolver::new(&p, &cost, &a, &rhs, &cones, settings).unwrap();
    solver.solve();
    assert!(
        matches!(solver.solution.status, SolverStatus::Solved | SolverStatus::AlmostSolved),
        "{:?}",
        solver.solution.status
    );
    solver.solution.obj_val
}

fn assert_matches_sdp(p: &SeSyncProblem, label: &str) {
    let s = solve(p, &SeSyncOptions::default()).unwrap();
    assert!(s.certificate.certified, "{label}: not certified, λ_min {}", s.certificate.lambda_min);
    let sdp = sdp_optimum(&dense_data_matrix(p).unwrap(), p.dimension());
    let rel = (sdp - s.cost).abs() / s.cost;
    eprintln!("{label}: certified {} SDP {} rel {rel:.2e}", s.cost, sdp);
    assert!(rel < 1e-6, "{label}: certified {} SDP {sdp}", s.cost);
}

#[test]
fn clarabel_sdp_optimum_equals_the_certified_cost() {
    // Clarabel's interior point method factorises a dense block of order dn(dn + 1)/2, so
    // the sizes stop at dn = 60 (1830): 30 poses in 2-D, 20 in 3-D.
    assert_matches_sdp(&graph2(30, 0.3, 9), "2-D, 30 poses");
    assert_matches_sdp(&graph3(20, 0.15, 7).0, "3-D, 20 poses");
    assert_matches_sdp(&graph3(10, 0.4, 8).0, "3-D, 10 poses, large noise");
    let dir = std::env::var_os("SLAM_DATA").map(std::path::PathBuf::from).unwrap_or_else(|| {
        std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/datasets")
    });
    let tiny = dir.join("g2o/3d/tinyGrid3D.g2o");
    if tiny.is_file() {
        let g = pgo_core::g2o::read_g2o_file(&tiny, &Default::default()).unwrap();
        assert_matches_sdp(&SeSyncProblem::from_g2o(&g).unwrap(), "tinyGrid3D");
    } else {
        eprintln!("skipped tinyGrid3D: no {}", tiny.display());
    }
}

// ---------------------------------------------------------------------------------------------
// Lifted poses (St(d, r) × ℝʳ) for the Riemannian staircase.

/// Random `r × d` matrix with orthonormal columns.
fn random_stiefel(r: usize, d: usize, g: &mut impl Rng) -> DMatrix<f64> {
    let m = DMatrix::from_fn(r, d, |_, _| g.random_range(-1.0..1.0));
    let svd = m.svd(true, true);
    svd.u.unwrap() * svd.v_t.unwrap()
}

fn random_lifted<const D: usize, const R: usize>(g: &mut impl Rng) -> LiftedPose<D, R> {
    let t = DVector::from_fn(R, |_, _| g.random_range(-3.0..3.0));
    LiftedPose::<D, R>::new(&random_stiefel(R, D, g), &t).unwrap()
}

/// (b): the Jacobians of the lifted chordal term against central differences of the Cayley
/// retraction, the retraction staying on `O(R)`, and `local` inverting it.
fn check_lifted<const D: usize, const R: usize>(seed: u64) {
    let mut g = rng(seed);
    let (ki, kj) = (Key::<LiftedPose<D, R>>::new(b'y', 0), Key::<LiftedPose<D, R>>::new(b'y', 1));
    for _ in 0..8 {
        let (a, b) = (random_lifted::<D, R>(&mut g), random_lifted::<D, R>(&mut g));
        let edge = if D == 2 {
            let z = Se2::exp(&nalgebra::Vector3::from_fn(|_, _| g.random_range(-2.0..2.0)));
            edge2(0, 1, &z, 2.5, 0.7)
        } else {
            let z = Se3::exp(&Vector6::from_fn(|_, _| g.random_range(-2.0..2.0)));
            edge3(0, 1, &z, 2.5, 0.7)
        };
        let mut v = Values::new();
        v.insert(ki, a.clone()).unwrap();
        v.insert(kj, b).unwrap();
        let f = SeSyncFactor::new(ki, kj, edge).unwrap();
        assert_eq!(f.residual_dim(), R * D + R);
        check_factor_jacobians(&f, &v, 1e-6, 1e-6).unwrap_or_else(|e| panic!("D {D} R {R}: {e}"));

        let delta: Vec<f64> =
            (0..<LiftedPose<D, R> as Variable>::DIM).map(|_| g.random_range(-0.5..0.5)).collect();
        let moved = a.retract_slice(&delta);
        let u = moved.frame();
        let orth = (u.transpose() * u - nalgebra::SMatrix::<f64, R, R>::identity()).norm();
        assert!(orth < 1e-12, "D {D} R {R}: ‖UᵀU − I‖ = {orth}");
        let mut back = vec![0.0; delta.len()];
        a.local_slice(&moved, &mut back);
        let err = delta.iter().zip(&back).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
        assert!(err < 1e-10, "D {D} R {R}: local(retract(δ)) − δ = {err}");
        assert_eq!(a.retract_slice(&vec![0.0; delta.len()]), a);
    }
}

#[test]
fn lifted_factor_jacobians_and_retraction() {
    check_lifted::<2, 3>(11);
    check_lifted::<2, 5>(12);
    check_lifted::<3, 4>(13);
    check_lifted::<3, 6>(14);
    // Rank d: the Cayley chart on SO(d) × ℝᵈ, the same residual as SE(d).
    check_lifted::<2, 2>(15);
    check_lifted::<3, 3>(16);
}

/// A pose lifted as `([R; 0], [t; 0])` has the SE(d) residual padded with zeros, so the
/// lifted objective extends F.
#[test]
fn lifted_objective_extends_the_rank_d_objective() {
    let (p, _) = graph3(12, 0.3, 21);
    let s = solve(&p, &SeSyncOptions::default()).unwrap();
    let key = |i: usize| Key::<LiftedPose<3, 5>>::new(b'y', i as u32);
    let mut v = Values::new();
    for (i, (r, t)) in s.rotations.iter().zip(&s.translations).enumerate() {
        let y = r.clone().resize_vertically(5, 0.0);
        let t = t.clone().resize_vertically(5, 0.0);
        v.insert(key(i), LiftedPose::<3, 5>::new(&y, &t).unwrap()).unwrap();
    }
    let mut lifted = 0.0;
    for e in p.edges() {
        let f = SeSyncFactor::new(key(e.i), key(e.j), e.clone()).unwrap();
        let lin = slam_core::graph::Linearization::of(&f, &v).unwrap();
        lifted += 0.5 * f.noise_model().squared_norm(lin.residual.as_view());
    }
    assert!((lifted - s.cost).abs() < 1e-12 * s.cost, "{lifted} vs {}", s.cost);
}
