//! SE-Sync: the factor's Jacobians, the objective and its translation elimination, recovery of
//! noise-free graphs, rejection of non-optimal candidates, Clarabel's SDP relaxation as an
//! independent oracle for the certified optimum on small graphs (dn ≤ 60), and the Riemannian
//! staircase: escape from rank-d critical points reached from random starts, the lifted
//! factor's Jacobians, the escape curvature, and rounding.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};
use nalgebra::{DMatrix, DVector, Vector3, Vector6};
use pgo_core::sesync::{
    ChordalPose, Initialization, SeSyncEdge, SeSyncFactor, SeSyncOptions, SeSyncProblem,
    TrustRegionOptions, certify, dense_data_matrix, escape_point, riemannian_gradient,
    riemannian_hessian, rotation_objective, round_solution, solve,
};
use pgo_core::{Optimizer, OptimizerOptions};
use proptest::prelude::*;
use rand::Rng;
use slam_core::graph::{Key, Values};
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
    #![proptest_config(slam_testkit::proptest_config(64))]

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
// The Riemannian staircase.

/// A `d`-dimensional ring of `n` poses with odometry and chords to the third neighbour, every
/// measurement perturbed by a twist uniform in `±noise` per component (the generator of
/// `examples/sesync.rs`, `ring:D:N:NOISE:SEED`). From random rotations the rank-`d`
/// refinement of a ring often stops at a winding: a critical point that is not the optimum.
fn ring(d: usize, n: usize, noise: f64, seed: u64) -> SeSyncProblem {
    let mut r = rng(seed);
    let tau = std::f64::consts::TAU;
    let mut edges = Vec::new();
    for i in 0..n {
        for j in [(i + 1) % n, (i + 3) % n] {
            let (ai, aj) = (tau * i as f64 / n as f64, tau * j as f64 / n as f64);
            if d == 2 {
                let pose = |a: f64| {
                    Se2::new(5.0 * a.cos(), 5.0 * a.sin(), a + std::f64::consts::FRAC_PI_2)
                };
                let w = nalgebra::Vector3::from_fn(|_, _| r.random_range(-noise..noise));
                let z = pose(ai).between(&pose(aj)).compose(&Se2::exp(&w));
                edges.push(edge2(i, j, &z, 4.0, 2.0));
            } else {
                let pose = |a: f64| {
                    Se3::new(
                        So3::rz(a) * So3::rx(0.3 * (3.0 * a).sin()),
                        Vector3::new(5.0 * a.cos(), 5.0 * a.sin(), (2.0 * a).sin()),
                    )
                };
                let w = Vector6::from_fn(|_, _| r.random_range(-noise..noise));
                let z = pose(ai).between(&pose(aj)).compose(&Se3::exp(&w));
                edges.push(edge3(i, j, &z, 4.0, 2.0));
            }
        }
    }
    SeSyncProblem::new(d, n, edges).unwrap()
}

fn random_options(seed: u64) -> SeSyncOptions {
    SeSyncOptions { initialization: Initialization::Random { seed }, ..SeSyncOptions::default() }
}

/// `S = Q̃ − SymBlockDiag(Q̃ YᵀY)` densely, for blocks `r × d`.
fn dense_certificate_matrix(q: &DMatrix<f64>, blocks: &[DMatrix<f64>]) -> DMatrix<f64> {
    let y = stack(blocks);
    let m = q * y.transpose() * &y;
    let d = blocks[0].ncols();
    let mut s = q.clone();
    for p in 0..blocks.len() {
        let b = m.view((p * d, p * d), (d, d));
        let sym = (b + b.transpose()) * 0.5;
        let mut target = s.view_mut((p * d, p * d), (d, d));
        target -= sym;
    }
    s
}

/// `Y = [Y_1 ⋯ Y_n]` (`r × dn`).
fn stack(blocks: &[DMatrix<f64>]) -> DMatrix<f64> {
    let (r, d) = blocks[0].shape();
    let mut y = DMatrix::zeros(r, d * blocks.len());
    for (p, b) in blocks.iter().enumerate() {
        y.view_mut((0, p * d), (r, d)).copy_from(b);
    }
    y
}

fn dense_lambda_min(s: &DMatrix<f64>) -> f64 {
    s.clone().symmetric_eigen().eigenvalues.min()
}

/// LM on SE(d) with pose 0 fixed, to a gradient of 1e-12 (tighter than [`solve`] refines a
/// candidate that clearly fails the certificate).
fn polish(p: &SeSyncProblem, rotations: &[DMatrix<f64>]) -> Vec<DMatrix<f64>> {
    fn run<G: ChordalPose>(p: &SeSyncProblem, rotations: &[DMatrix<f64>]) -> Vec<DMatrix<f64>> {
        let key = |i: usize| Key::<G>::new(b'x', i as u32);
        let mut values = Values::new();
        let mut graph = slam_core::graph::FactorGraph::new();
        let t = DVector::zeros(p.dimension());
        for (i, r) in rotations.iter().enumerate() {
            values.insert(key(i), G::from_blocks(r, &t).unwrap()).unwrap();
        }
        for e in p.edges() {
            graph.add(SeSyncFactor::new(key(e.i), key(e.j), e.clone()).unwrap());
        }
        let options = OptimizerOptions {
            relative_decrease_tolerance: 0.0,
            absolute_decrease_tolerance: 0.0,
            gradient_tolerance: 1e-12,
            max_iterations: 2000,
            ..OptimizerOptions::default()
        };
        Optimizer::new(options).with_fixed([key(0).id()]).run(&graph, &mut values).unwrap();
        (0..rotations.len()).map(|i| values.get(key(i)).unwrap().rotation_block()).collect()
    }
    if p.dimension() == 2 { run::<Se2>(p, rotations) } else { run::<Se3>(p, rotations) }
}

/// (a): from random rotations the rank-`d` refinement stops at a critical point that fails the
/// certificate; the staircase climbs, certifies, rounds, and ends at the chordal start's
/// certified optimum and at Clarabel's SDP value.
#[test]
fn staircase_reaches_the_certified_optimum_from_random_starts() {
    for (label, p, seed) in [
        ("2-D ring, 20 poses", ring(2, 20, 0.3, 2), 6),
        ("3-D ring, 20 poses", ring(3, 20, 0.5, 1), 2),
    ] {
        let d = p.dimension();
        let reference = solve(&p, &SeSyncOptions::default()).unwrap();
        assert!(reference.certificate.certified, "{label}: chordal start not certified");
        assert_eq!((reference.rank, reference.staircase.len()), (d, 1), "{label}");
        assert_eq!(reference.relaxation_value, Some(reference.staircase[0].cost));

        // Without the staircase the random start ends near a rank-d critical point, far above
        // the optimum, whose certificate fails by far more than η.
        let stuck =
            solve(&p, &SeSyncOptions { max_rank_increase: 0, ..random_options(seed) }).unwrap();
        let c = &stuck.certificate;
        assert!(
            !c.certified && c.lambda_min < -1e3 * c.tolerance,
            "{label}: λ_min {}",
            c.lambda_min
        );
        assert!(stuck.cost > 2.0 * reference.cost, "{label}: {} vs {}", stuck.cost, reference.cost);
        assert_eq!((stuck.rank, stuck.staircase.len(), stuck.relaxation_value), (d, 1, None));
        let q = dense_data_matrix(&p).unwrap();
        let s = dense_certificate_matrix(&q, &stuck.rotations);
        let dense = dense_lambda_min(&s);
        assert!(
            (dense - c.lambda_min).abs() < 1e-8 * q.norm(),
            "{label}: {dense} {}",
            c.lambda_min
        );
        // Polished to exact stationarity (S Rᵀ = 0) it is the same critical point: a genuine
        // spurious critical point, not an artefact of stopping early.
        let polished = polish(&p, &stuck.rotations);
        let s = dense_certificate_matrix(&q, &polished);
        let stationarity = (&s * stack(&polished).transpose()).norm();
        assert!(stationarity < 1e-7 * q.norm(), "{label}: ‖S Rᵀ‖ = {stationarity}");
        let f = rotation_objective(&p, &polished).unwrap();
        assert!((f - stuck.cost).abs() < 1e-6 * f, "{label}: polished {f} vs {}", stuck.cost);
        let polished_lambda = dense_lambda_min(&s);
        assert!(
            (polished_lambda - c.lambda_min).abs() < 1e-3 * c.lambda_min.abs(),
            "{label}: polished λ_min {polished_lambda} vs {}",
            c.lambda_min
        );

        // With it: the same first level, then escapes up to a certified rank.
        let sol = solve(&p, &random_options(seed)).unwrap();
        let first = &sol.staircase[0];
        assert_eq!((first.rank, first.certified, first.cost), (d, false, stuck.staircase[0].cost));
        assert!(sol.rank > d && sol.rank <= d + 5, "{label}: rank {}", sol.rank);
        for (k, level) in sol.staircase.iter().enumerate() {
            assert_eq!(level.rank, d + k, "{label}");
            let last = k + 1 == sol.staircase.len();
            assert_eq!(level.certified, last, "{label}: level {k}");
            assert_eq!(level.escape_step.is_some(), !last, "{label}: level {k}");
            if let Some(f) = level.escape_cost {
                assert!(f < level.cost, "{label}: escape at level {k} did not descend");
                assert!(sol.staircase[k + 1].cost <= f, "{label}: level {} rose", k + 1);
            }
        }
        assert!(sol.certificate.certified, "{label}: rounded solution not certified");
        let rel = (sol.cost - reference.cost).abs() / reference.cost;
        assert!(rel < 1e-6, "{label}: {} vs chordal start {}", sol.cost, reference.cost);
        let bound = sol.relaxation_value.unwrap();
        assert!((bound - sol.cost).abs() < 1e-6 * sol.cost, "{label}: bound {bound}");
        let sdp = sdp_optimum(&q, d);
        let rel = (sdp - sol.cost).abs() / sol.cost;
        eprintln!(
            "{label}: staircase {} chordal {} SDP {sdp} rel {rel:.1e}",
            sol.cost, reference.cost
        );
        assert!(rel < 1e-6, "{label}: staircase {} SDP {sdp}", sol.cost);
    }
}

/// Random `r × d` matrix with orthonormal columns.
fn random_stiefel(r: usize, d: usize, g: &mut impl Rng) -> DMatrix<f64> {
    let m = DMatrix::from_fn(r, d, |_, _| g.random_range(-1.0..1.0));
    let svd = m.svd(true, true);
    svd.u.unwrap() * svd.v_t.unwrap()
}

fn random_orthogonal(r: usize, g: &mut impl Rng) -> DMatrix<f64> {
    random_stiefel(r, r, g)
}

/// The polar retraction along tangent blocks, `(Y_i + t V_i)(I + t² V_iᵀV_i)^{-1/2}` (closed
/// form, written independently of the crate's; nalgebra's 3 × 3 SVD is only accurate to
/// ~1e-11, too coarse for second differences).
fn retract(blocks: &[DMatrix<f64>], v: &[DMatrix<f64>], t: f64) -> Vec<DMatrix<f64>> {
    blocks
        .iter()
        .zip(v)
        .map(|(y, v)| {
            let d = y.ncols();
            let e =
                (DMatrix::<f64>::identity(d, d) + v.transpose() * v * (t * t)).symmetric_eigen();
            let inv_sqrt = e.eigenvalues.map(|x| 1.0 / x.sqrt());
            (y + v * t)
                * &e.eigenvectors
                * DMatrix::from_diagonal(&inv_sqrt)
                * e.eigenvectors.transpose()
        })
        .collect()
}

fn inner(a: &[DMatrix<f64>], b: &[DMatrix<f64>]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x.dot(y)).sum()
}

/// A random tangent vector at `blocks`: `Ẏ_i − Y_i sym(Y_iᵀ Ẏ_i)`.
fn random_tangent(blocks: &[DMatrix<f64>], g: &mut impl Rng) -> Vec<DMatrix<f64>> {
    blocks
        .iter()
        .map(|y| {
            let m = DMatrix::from_fn(y.nrows(), y.ncols(), |_, _| g.random_range(-1.0..1.0));
            let s = y.transpose() * &m;
            &m - y * (&s + s.transpose()) * 0.5
        })
        .collect()
}

/// (b): the Riemannian gradient and Hessian of `f(Y) = tr(Q̃ YᵀY)` against finite differences
/// of `f` along a (second-order) polar retraction, at random points of `St(d, r)ⁿ`.
#[test]
fn riemannian_gradient_and_hessian_match_finite_differences() {
    let mut g = rng(41);
    for p in [graph2(12, 0.5, 5), graph3(8, 0.5, 6).0] {
        let d = p.dimension();
        for r in [d, d + 1, d + 3] {
            let y: Vec<DMatrix<f64>> =
                (0..p.num_poses()).map(|_| random_stiefel(r, d, &mut g)).collect();
            let f0 = rotation_objective(&p, &y).unwrap();
            let grad = riemannian_gradient(&p, &y).unwrap();
            // Tangent: Y_iᵀ grad_i is skew.
            for (yi, gi) in y.iter().zip(&grad) {
                let s = yi.transpose() * gi;
                assert!((&s + s.transpose()).norm() < 1e-9 * gi.norm().max(1.0));
            }
            let (u, v) = (random_tangent(&y, &mut g), random_tangent(&y, &mut g));
            let f = |t: f64| rotation_objective(&p, &retract(&y, &v, t)).unwrap();
            let h = 1e-4;
            // ⟨grad, V⟩ by central differences (error O(h²)).
            let slope = (f(h) - f(-h)) / (2.0 * h);
            let expected = inner(&grad, &v);
            assert!((slope - expected).abs() < 1e-6 * f0, "d {d} r {r}: {slope} vs {expected}");
            // ⟨V, Hess V⟩ = d²/dt² f(R(tV)) at 0 for a second-order retraction.
            let hv = riemannian_hessian(&p, &y, &v).unwrap();
            let curvature = (f(h) + f(-h) - 2.0 * f0) / (h * h);
            let expected = inner(&v, &hv);
            assert!(
                (curvature - expected).abs() < 1e-5 * (f0 + expected.abs()),
                "d {d} r {r}: {curvature} vs {expected}"
            );
            // Symmetric, and tangent.
            let hu = riemannian_hessian(&p, &y, &u).unwrap();
            let (a, b) = (inner(&u, &hv), inner(&hu, &v));
            assert!((a - b).abs() < 1e-10 * (a.abs() + b.abs() + 1.0), "{a} vs {b}");
            for (yi, hi) in y.iter().zip(&hv) {
                let s = yi.transpose() * hi;
                assert!((&s + s.transpose()).norm() < 1e-9 * hi.norm().max(1.0));
            }
            // The Hessian is the derivative of the gradient (projected back to the tangent
            // space at Y).
            let (gp, gm) = (
                riemannian_gradient(&p, &retract(&y, &v, h)).unwrap(),
                riemannian_gradient(&p, &retract(&y, &v, -h)).unwrap(),
            );
            let fd: Vec<DMatrix<f64>> =
                gp.iter().zip(&gm).map(|(a, b)| (a - b) / (2.0 * h)).collect();
            let fd_h = riemannian_hessian(&p, &y, &v).unwrap();
            let fd_tangent: Vec<DMatrix<f64>> = y
                .iter()
                .zip(&fd)
                .map(|(yi, m)| {
                    let s = yi.transpose() * m;
                    m - yi * (&s + s.transpose()) * 0.5
                })
                .collect();
            let err: f64 =
                fd_tangent.iter().zip(&fd_h).map(|(a, b)| (a - b).norm_squared()).sum::<f64>();
            let scale: f64 = fd_h.iter().map(|b| b.norm_squared()).sum::<f64>();
            assert!(
                err.sqrt() < 1e-5 * scale.sqrt(),
                "d {d} r {r}: {} vs {}",
                err.sqrt(),
                scale.sqrt()
            );
        }
    }
}

/// (b): `f(Y⁺(α)) = f(Y) + α² λ_min + O(α⁴)` along the escape direction of a rejected
/// critical point (the curvature the staircase relies on), and the certificate of lifted
/// `r × d` blocks against the dense `S`.
#[test]
fn escape_direction_has_the_certificate_curvature() {
    let p = ring(2, 20, 0.3, 2);
    let stuck = solve(&p, &SeSyncOptions { max_rank_increase: 0, ..random_options(6) }).unwrap();
    let c = &stuck.certificate;
    assert!(!c.certified);
    let f0 = rotation_objective(&p, &stuck.rotations).unwrap();
    let mut errors = Vec::new();
    for alpha in [1e-1, 3e-2, 1e-2] {
        let lifted = escape_point(&stuck.rotations, &c.eigenvector, alpha).unwrap();
        assert_eq!(lifted[0].shape(), (3, 2));
        for y in &lifted {
            assert!((y.transpose() * y - DMatrix::<f64>::identity(2, 2)).norm() < 1e-13);
        }
        let f = rotation_objective(&p, &lifted).unwrap();
        let curvature = (f - f0) / (alpha * alpha);
        errors.push((curvature - c.lambda_min).abs());
        eprintln!("α {alpha}: (f − f₀)/α² = {curvature} λ_min {}", c.lambda_min);
    }
    // Even in α: the error falls as α² (×100 per 10× in α), down to 1e-4 relative.
    assert!(errors[2] < 1e-4 * c.lambda_min.abs(), "{errors:?}");
    assert!(errors[2] < 2e-2 * errors[0], "{errors:?}");

    // The certificate at a lifted point (here not critical, so S is indefinite) matches the
    // dense S = Q̃ − SymBlockDiag(Q̃ YᵀY).
    let lifted = escape_point(&stuck.rotations, &c.eigenvector, 1.0).unwrap();
    let q = dense_data_matrix(&p).unwrap();
    let dense = dense_lambda_min(&dense_certificate_matrix(&q, &lifted));
    let lc = certify(&p, &lifted, &SeSyncOptions::default()).unwrap();
    assert!(!lc.certified);
    assert!((dense - lc.lambda_min).abs() < 1e-7 * q.norm(), "{dense} vs {}", lc.lambda_min);
    let y = stack(&lifted);
    let f_dense = (&y * &q * y.transpose()).trace();
    let f = rotation_objective(&p, &lifted).unwrap();
    assert!((f - f_dense).abs() < 1e-10 * f, "{f} vs {f_dense}");
}

/// (c): rounding returns a rank-`d` solution exactly, whether given as rotations, lifted into
/// a higher rank by an orthogonal map, or reflected; the certificate and objective are
/// invariant under the lifting.
#[test]
fn rounding_preserves_a_rank_d_solution() {
    let mut g = rng(31);
    for p in [graph3(15, 0.2, 2).0, graph2(24, 0.3, 3)] {
        let d = p.dimension();
        let options = SeSyncOptions::default();
        let s = solve(&p, &options).unwrap();
        assert_eq!(s.rotations[0], DMatrix::<f64>::identity(d, d));
        let err = |rounded: &[DMatrix<f64>]| {
            rounded.iter().zip(&s.rotations).map(|(a, b)| (a - b).norm()).fold(0.0, f64::max)
        };
        assert!(err(&round_solution(&s.rotations).unwrap()) < 1e-12);
        for r in [d + 1, d + 3] {
            let lift = random_orthogonal(r, &mut g);
            for reflect in [false, true] {
                let mut f = DMatrix::<f64>::identity(d, d);
                if reflect {
                    f[(d - 1, d - 1)] = -1.0;
                }
                let lifted: Vec<DMatrix<f64>> = s
                    .rotations
                    .iter()
                    .map(|m| &lift * (&f * m).resize_vertically(r, 0.0))
                    .collect();
                let e = err(&round_solution(&lifted).unwrap());
                assert!(e < 1e-12, "d {d} r {r} reflect {reflect}: {e}");
                let f_lifted = rotation_objective(&p, &lifted).unwrap();
                assert!((f_lifted - s.cost).abs() < 1e-9 * s.cost);
                let c = certify(&p, &lifted, &options).unwrap();
                assert!(c.certified && c.lambda_min >= -c.tolerance, "d {d} r {r}");
            }
        }
    }
}

/// A rank-`d` refinement cut short by LM's iteration limit is finished by the trust-region
/// polish: the same certified optimum, now exactly stationary.
#[test]
fn unconverged_refinement_is_polished_to_the_optimum() {
    let p = graph2(30, 0.3, 9);
    let reference = solve(&p, &SeSyncOptions::default()).unwrap();
    let mut options = SeSyncOptions::default();
    options.optimizer.max_iterations = 2;
    let s = solve(&p, &options).unwrap();
    assert!(s.certificate.certified && s.staircase.len() == 1);
    assert!(s.iterations > 2, "no polish: {} iterations", s.iterations);
    assert!(
        (s.cost - reference.cost).abs() < 1e-8 * reference.cost,
        "{} vs {}",
        s.cost,
        reference.cost
    );
    let g: f64 =
        riemannian_gradient(&p, &s.rotations).unwrap().iter().map(|b| b.norm_squared()).sum();
    let g0: f64 = riemannian_gradient(&p, &reference.rotations)
        .unwrap()
        .iter()
        .map(|b| b.norm_squared())
        .sum();
    assert!(
        g.sqrt() < 1e-8 && g.sqrt() <= g0.sqrt(),
        "‖grad‖ {} (LM alone {})",
        g.sqrt(),
        g0.sqrt()
    );
}

#[test]
fn odometry_and_given_initialisations() {
    let (p, truth) = graph3(20, 0.0, 1);
    let s = solve(
        &p,
        &SeSyncOptions { initialization: Initialization::Odometry, ..SeSyncOptions::default() },
    )
    .unwrap();
    assert!(s.initial_cost < 1e-10 && s.cost < 1e-20, "{} {}", s.initial_cost, s.cost);
    let given: Vec<DMatrix<f64>> =
        truth.iter().map(|x| mat(x.rotation().matrix().iter().copied(), 3)).collect();
    let s = solve(
        &p,
        &SeSyncOptions {
            initialization: Initialization::Rotations(given),
            ..SeSyncOptions::default()
        },
    )
    .unwrap();
    assert!(s.initial_cost < 1e-10 && s.certificate.certified);
}

#[test]
fn bad_staircase_input_is_an_error() {
    use pgo_core::sesync::SeSyncError;
    let (p, _) = graph3(6, 0.1, 1);
    for tr in [
        TrustRegionOptions { max_iterations: 0, ..TrustRegionOptions::default() },
        TrustRegionOptions { max_inner_iterations: 0, ..TrustRegionOptions::default() },
        TrustRegionOptions { gradient_tolerance: f64::NAN, ..TrustRegionOptions::default() },
    ] {
        let o = SeSyncOptions { trust_region: tr, ..SeSyncOptions::default() };
        assert!(matches!(solve(&p, &o), Err(SeSyncError::InvalidOptions(_))));
    }
    for step in [0.0, 2.0, f64::NAN] {
        let o = SeSyncOptions { escape_min_step: step, ..SeSyncOptions::default() };
        assert!(matches!(solve(&p, &o), Err(SeSyncError::InvalidOptions(_))));
    }
    for given in [vec![], vec![DMatrix::<f64>::identity(2, 2); 6], vec![DMatrix::zeros(3, 3); 6]] {
        let o = SeSyncOptions {
            initialization: Initialization::Rotations(given),
            ..SeSyncOptions::default()
        };
        assert!(matches!(solve(&p, &o), Err(SeSyncError::InvalidProblem(_))));
    }
    let id = DMatrix::<f64>::identity(3, 3);
    assert!(round_solution(&[]).is_err());
    assert!(round_solution(&[id.clone(), DMatrix::identity(4, 3)]).is_err());
    assert!(round_solution(&[DMatrix::identity(2, 3)]).is_err());
    assert!(round_solution(&[DMatrix::from_element(3, 3, f64::NAN)]).is_err());
    assert!(escape_point(&[id.clone(), id.clone()], &[0.0; 5], 1.0).is_err());
    assert!(certify(&p, &vec![DMatrix::identity(3, 2); 6], &SeSyncOptions::default()).is_err());
    assert!(rotation_objective(&p, &vec![id; 5]).is_err());
    let blocks = vec![DMatrix::<f64>::identity(4, 3); 6];
    assert!(riemannian_hessian(&p, &blocks, &vec![DMatrix::zeros(3, 3); 6]).is_err());
    assert!(riemannian_gradient(&p, &vec![DMatrix::zeros(3, 3); 5]).is_err());
    let (i, j) = (Key::<Se3>::new(b'y', 0), Key::<Se3>::new(b'y', 1));
    let planar = edge2(0, 1, &Se2::identity(), 1.0, 1.0);
    assert!(SeSyncFactor::new(i, j, planar).is_err());
}
