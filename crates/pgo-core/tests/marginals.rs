//! Marginal covariances from the sparse factor (selected inversion) against the dense inverse
//! of the Hessian, which the tests assemble themselves from every factor's Jacobians
//! (`Linearization::of`, whitened by the noise model's square-root information), independently
//! of the optimiser's assembly: on random 2-D and 3-D pose graphs, a planar landmark graph, a
//! chain, random small graphs (proptest) and the small g2o benchmarks. Also: subsets of keys,
//! fixed keys, cross-covariances, determinism, and the errors.

use std::collections::{BTreeMap, BTreeSet};

use nalgebra::{DMatrix, Point2, Vector2, Vector3, Vector6};
use pgo_core::g2o::{ReadOptions, complete_initial_guess, read_g2o_file};
use pgo_core::solver::{Marginals, marginal_covariances};
use pgo_core::{
    BetweenFactor, Method, Optimizer, OptimizerOptions, PgoError, PointObservationFactor, Problem,
    RangeBearingFactor,
};
use proptest::prelude::*;
use rand::Rng;
use slam_core::graph::{FactorGraph, Key, KeyId, Linearization, NoiseModel, RobustKernel, Values};
use slam_core::{LieGroup, Se2, Se3, So3};
use slam_testkit::rng;

/// Tolerance on `max |Σ_marg − Σ_dense| / max |Σ_dense|`, per block.
const TOL: f64 = 1e-9;

/// The dense Hessian `Σ JᵀΩJ` over the free variables in key order, from the factors'
/// Jacobians: the keys, their offsets and `H`.
fn dense_hessian(
    graph: &FactorGraph,
    values: &Values,
    fixed: &BTreeSet<KeyId>,
) -> (Vec<KeyId>, Vec<usize>, DMatrix<f64>) {
    let keys: Vec<KeyId> = values.keys().filter(|k| !fixed.contains(k)).collect();
    let mut offsets = Vec::with_capacity(keys.len());
    let mut n = 0;
    for k in &keys {
        offsets.push(n);
        n += values.dim(*k).unwrap();
    }
    let mut h = DMatrix::zeros(n, n);
    for f in graph.factors() {
        let lin = Linearization::of(f.as_ref(), values).unwrap();
        let w = f.noise_model().sqrt_information();
        let whitened: Vec<DMatrix<f64>> = lin.jacobians.iter().map(|j| w * j).collect();
        for (a, ja) in f.keys().iter().zip(&whitened) {
            for (b, jb) in f.keys().iter().zip(&whitened) {
                if let (Ok(ia), Ok(ib)) = (keys.binary_search(a), keys.binary_search(b)) {
                    let mut blk = h.view_mut((offsets[ia], offsets[ib]), (ja.ncols(), jb.ncols()));
                    blk += ja.transpose() * jb;
                }
            }
        }
    }
    (keys, offsets, h)
}

/// Checks every block of `m` (and the cross-covariances of variables sharing a factor, and
/// of every pair `joint` answers) against the dense inverse; returns the largest relative
/// error.
fn check_against_dense(
    graph: &FactorGraph,
    values: &Values,
    fixed: &BTreeSet<KeyId>,
    m: &Marginals,
) -> f64 {
    let (keys, offsets, h) = dense_hessian(graph, values, fixed);
    let sigma = h.cholesky().expect("H is positive definite").inverse();
    let dim = |i: usize| values.dim(keys[i]).unwrap();
    let block =
        |a: usize, b: usize| sigma.view((offsets[a], offsets[b]), (dim(a), dim(b))).clone_owned();
    let rel = |got: &DMatrix<f64>, want: &DMatrix<f64>| {
        assert_eq!(got.shape(), want.shape());
        (got - want).amax() / want.amax()
    };
    let mut worst = 0.0f64;
    assert_eq!(m.len(), keys.len());
    for (a, key) in keys.iter().enumerate() {
        let got = m.covariance(*key).expect("every free variable has a block");
        let e = rel(got, &block(a, a));
        assert!(e <= TOL, "{key}: relative error {e:e}");
        worst = worst.max(e);
    }
    // Variables sharing a factor are always in the factor's pattern.
    for f in graph.factors() {
        for a in f.keys() {
            for b in f.keys() {
                let (Ok(ia), Ok(ib)) = (keys.binary_search(a), keys.binary_search(b)) else {
                    continue;
                };
                let got = m.joint(*a, *b).expect("neighbours are in the pattern");
                let e = rel(&got, &block(ia, ib));
                assert!(e <= TOL, "joint({a}, {b}): relative error {e:e}");
                worst = worst.max(e);
            }
        }
    }
    // Any other pair the factor's pattern holds (scaled by the diagonal blocks, since a
    // cross-covariance can be much smaller than either variable's covariance).
    for (ia, a) in keys.iter().enumerate() {
        for (ib, b) in keys.iter().enumerate() {
            if let Some(got) = m.joint(*a, *b) {
                let scale = block(ia, ia).amax().max(block(ib, ib).amax());
                let e = (&got - block(ia, ib)).amax() / scale;
                assert!(e <= TOL, "joint({a}, {b}): error {e:e} relative to the diagonal");
                worst = worst.max(e);
            }
        }
    }
    worst
}

/// A random symmetric positive definite `d × d` information matrix with correlations.
fn information(r: &mut impl Rng, d: usize, scale: f64) -> NoiseModel {
    let a = DMatrix::from_fn(d, d, |_, _| r.random_range(-1.0..1.0));
    let m = (&a * a.transpose() + DMatrix::identity(d, d)) * scale;
    NoiseModel::from_information(m).unwrap()
}

fn x2(i: usize) -> Key<Se2> {
    Key::new(b'x', i as u32)
}

fn x3(i: usize) -> Key<Se3> {
    Key::new(b'x', i as u32)
}

/// A random planar pose graph: a random walk of `n` poses, odometry, `loops` loop closures
/// between random pairs, noisy measurements, correlated information; values perturbed from
/// the truth (marginals exist at any linearisation point).
fn graph2(n: usize, loops: usize, seed: u64) -> (FactorGraph, Values) {
    let mut r = rng(seed);
    let mut truth = vec![Se2::identity()];
    for _ in 1..n {
        let step = Se2::new(
            r.random_range(0.5..1.5),
            r.random_range(-0.3..0.3),
            r.random_range(-0.5..0.5),
        );
        truth.push(truth.last().unwrap().compose(&step));
    }
    let mut g = FactorGraph::new();
    let noisy = |a: &Se2, b: &Se2, r: &mut dyn rand::RngCore| {
        let d = Se2::new(
            r.random_range(-0.05..0.05),
            r.random_range(-0.05..0.05),
            r.random_range(-0.02..0.02),
        );
        a.between(b).compose(&d)
    };
    for i in 1..n {
        let z = noisy(&truth[i - 1], &truth[i], &mut r);
        let info = information(&mut r, 3, 50.0);
        g.add(BetweenFactor::new(x2(i - 1), x2(i), z, info).unwrap());
    }
    for _ in 0..loops {
        let i = r.random_range(0..n);
        let j = r.random_range(0..n);
        if i.abs_diff(j) < 2 {
            continue;
        }
        let z = noisy(&truth[i], &truth[j], &mut r);
        let info = information(&mut r, 3, 10.0);
        g.add(BetweenFactor::new(x2(i), x2(j), z, info).unwrap());
    }
    let mut v = Values::new();
    for (i, t) in truth.iter().enumerate() {
        let d = Se2::new(
            r.random_range(-0.1..0.1),
            r.random_range(-0.1..0.1),
            r.random_range(-0.05..0.05),
        );
        v.insert(x2(i), t.compose(&d)).unwrap();
    }
    (g, v)
}

/// A random 3-D pose graph on a helix with odometry, regular loops and random ones.
fn graph3(n: usize, loops: usize, seed: u64) -> (FactorGraph, Values) {
    let mut r = rng(seed);
    let truth: Vec<Se3> = (0..n)
        .map(|i| {
            let t = i as f64 * 0.4;
            Se3::new(
                So3::rz(t) * So3::rx(0.2 * t.sin()),
                Vector3::new(4.0 * t.cos(), 4.0 * t.sin(), 0.3 * t),
            )
        })
        .collect();
    let twist = |s: f64, r: &mut dyn rand::RngCore| {
        Se3::exp(&Vector6::from_fn(|_, _| r.random_range(-s..s)))
    };
    let mut g = FactorGraph::new();
    let mut pairs: Vec<(usize, usize)> = (1..n).map(|i| (i - 1, i)).collect();
    pairs.extend((0..n).filter_map(|i| (i + 9 < n).then_some((i, i + 9))));
    for _ in 0..loops {
        let (i, j) = (r.random_range(0..n), r.random_range(0..n));
        if i.abs_diff(j) >= 2 {
            pairs.push((i, j));
        }
    }
    for (i, j) in pairs {
        let z = truth[i].between(&truth[j]).compose(&twist(0.02, &mut r));
        let info = information(&mut r, 6, 30.0);
        g.add(BetweenFactor::new(x3(i), x3(j), z, info).unwrap());
    }
    let mut v = Values::new();
    for (i, t) in truth.iter().enumerate() {
        v.insert(x3(i), t.compose(&twist(0.05, &mut r))).unwrap();
    }
    (g, v)
}

fn gauge(key: KeyId) -> BTreeSet<KeyId> {
    BTreeSet::from([key])
}

#[test]
fn planar_pose_graph_marginals_equal_the_dense_inverse() {
    let mut worst = 0.0f64;
    for seed in 0..4 {
        let (g, v) = graph2(60, 40, seed);
        let fixed = gauge(x2(0).id());
        let m = marginal_covariances(&g, &v, &fixed, None).unwrap();
        worst = worst.max(check_against_dense(&g, &v, &fixed, &m));
        // The gauge is the last pose instead.
        let fixed = gauge(x2(59).id());
        let m = marginal_covariances(&g, &v, &fixed, None).unwrap();
        worst = worst.max(check_against_dense(&g, &v, &fixed, &m));
    }
    eprintln!("planar: max relative error {worst:e}");
}

#[test]
fn spatial_pose_graph_marginals_equal_the_dense_inverse() {
    let mut worst = 0.0f64;
    for seed in 0..3 {
        let (g, v) = graph3(40, 20, 10 + seed);
        let fixed = gauge(x3(0).id());
        let m = marginal_covariances(&g, &v, &fixed, None).unwrap();
        worst = worst.max(check_against_dense(&g, &v, &fixed, &m));
    }
    eprintln!("spatial: max relative error {worst:e}");
}

/// Se2 poses and Vector2 landmarks, with point observations and range–bearing factors.
fn landmark_graph(seed: u64) -> (FactorGraph, Values) {
    let mut r = rng(seed);
    let poses: Vec<Se2> = (0..25)
        .map(|i| Se2::new(i as f64 * 0.6, (i as f64 * 0.3).sin(), i as f64 * 0.08))
        .collect();
    let landmarks: Vec<Vector2<f64>> = (0..10)
        .map(|k| Vector2::new(k as f64 * 1.7 - 1.0, if k % 2 == 0 { 3.0 } else { -2.5 }))
        .collect();
    let lk = |k: usize| Key::<Vector2<f64>>::new(b'l', k as u32);
    let mut g = FactorGraph::new();
    let mut v = Values::new();
    for i in 0..poses.len() {
        if i + 1 < poses.len() {
            let info = information(&mut r, 3, 20.0);
            g.add(
                BetweenFactor::new(x2(i), x2(i + 1), poses[i].between(&poses[i + 1]), info)
                    .unwrap(),
            );
        }
        v.insert(
            x2(i),
            poses[i].compose(&Se2::new(
                r.random_range(-0.1..0.1),
                r.random_range(-0.1..0.1),
                r.random_range(-0.05..0.05),
            )),
        )
        .unwrap();
        for (k, l) in landmarks.iter().enumerate() {
            let q = poses[i].inverse_transform_point(&Point2::from(*l)).coords;
            if q.norm() > 6.0 {
                continue;
            }
            if (i + k) % 2 == 0 {
                let info = information(&mut r, 2, 40.0);
                g.add(PointObservationFactor::new(x2(i), lk(k), q, info).unwrap());
            } else {
                let noise = NoiseModel::from_sigmas(&[0.05, 0.02]).unwrap();
                g.add(
                    RangeBearingFactor::new(x2(i), lk(k), q.norm(), q.y.atan2(q.x), noise).unwrap(),
                );
            }
        }
    }
    for (k, l) in landmarks.iter().enumerate() {
        v.insert(lk(k), l + Vector2::new(r.random_range(-0.3..0.3), r.random_range(-0.3..0.3)))
            .unwrap();
    }
    (g, v)
}

#[test]
fn landmark_graph_marginals_equal_the_dense_inverse() {
    let (g, v) = landmark_graph(21);
    let fixed = gauge(x2(0).id());
    let m = marginal_covariances(&g, &v, &fixed, None).unwrap();
    // Poses have 3 × 3 blocks and landmarks 2 × 2.
    assert_eq!(m.covariance(x2(3).id()).unwrap().shape(), (3, 3));
    assert_eq!(m.covariance(Key::<Vector2<f64>>::new(b'l', 4).id()).unwrap().shape(), (2, 2));
    let worst = check_against_dense(&g, &v, &fixed, &m);
    eprintln!("landmarks: max relative error {worst:e}");
}

#[test]
fn covariance_grows_along_a_chain() {
    // Odometry only, the first pose fixed: every pose's uncertainty (trace, and the Loewner
    // order of the position block) exceeds its predecessor's.
    let n = 40;
    let mut g = FactorGraph::new();
    let mut v = Values::new();
    let step = Se2::new(1.0, 0.0, 0.1);
    let mut pose = Se2::identity();
    for i in 0..n {
        v.insert(x2(i), pose).unwrap();
        if i + 1 < n {
            g.add(
                BetweenFactor::new(
                    x2(i),
                    x2(i + 1),
                    step,
                    NoiseModel::from_sigmas(&[0.1, 0.05, 0.02]).unwrap(),
                )
                .unwrap(),
            );
        }
        pose = pose.compose(&step);
    }
    let fixed = gauge(x2(0).id());
    let m = marginal_covariances(&g, &v, &fixed, None).unwrap();
    check_against_dense(&g, &v, &fixed, &m);
    let traces: Vec<f64> = (1..n).map(|i| m.covariance(x2(i).id()).unwrap().trace()).collect();
    for i in 1..traces.len() {
        let (prev, cur) =
            (m.covariance(x2(i).id()).unwrap(), m.covariance(x2(i + 1).id()).unwrap());
        assert!(traces[i] > traces[i - 1], "trace at {} not above {}: {traces:?}", i + 1, i);
        let diff = cur - prev;
        let eig = diff.symmetric_eigen().eigenvalues;
        assert!(eig.min() > -1e-12 * cur.amax(), "Σ_{} − Σ_{} not PSD: {eig}", i + 1, i);
    }
    // The first free pose's covariance is the odometry noise (in the pose's own frame).
    let first = m.covariance(x2(1).id()).unwrap();
    let want = DMatrix::from_diagonal(&nalgebra::DVector::from_vec(vec![0.01, 0.0025, 0.0004]));
    assert!((first - &want).amax() < 1e-12, "{first}");
    // Heading variance grows linearly: k · σ_θ².
    for i in 1..n {
        let var = m.covariance(x2(i).id()).unwrap()[(2, 2)];
        assert!((var - i as f64 * 0.0004).abs() < 1e-12 * i as f64, "{i}: {var}");
    }
}

#[test]
fn requested_keys_and_fixed_keys() {
    let (g, v) = graph2(30, 15, 7);
    let fixed = gauge(x2(0).id());
    let all = marginal_covariances(&g, &v, &fixed, None).unwrap();
    assert_eq!(all.len(), 29);
    assert!(all.covariance(x2(0).id()).is_none(), "fixed keys are not in the default set");
    let chosen = [x2(17).id(), x2(0).id(), x2(3).id()];
    let some = marginal_covariances(&g, &v, &fixed, Some(&chosen)).unwrap();
    assert_eq!(some.len(), 3);
    // In key order, whatever the request's order.
    let keys: Vec<KeyId> = some.keys().collect();
    assert_eq!(keys, vec![x2(0).id(), x2(3).id(), x2(17).id()]);
    assert_eq!(some.iter().map(|(k, _)| k).collect::<Vec<_>>(), keys);
    // The same numbers as the full computation, and zero for the fixed key.
    for k in [x2(3).id(), x2(17).id()] {
        assert_eq!(some.covariance(k), all.covariance(k));
    }
    assert_eq!(some.covariance(x2(0).id()), Some(&DMatrix::zeros(3, 3)));
    assert!(some.covariance(x2(5).id()).is_none());
    // Cross-covariances: transposes of each other, zero with a fixed key, the covariance on
    // the diagonal, `None` for unknown keys.
    let (a, b) = (x2(4).id(), x2(5).id());
    assert_eq!(some.joint(a, b).unwrap(), some.joint(b, a).unwrap().transpose());
    assert_eq!(some.joint(a, a).as_ref(), all.covariance(a));
    assert_eq!(some.joint(x2(0).id(), b), Some(DMatrix::zeros(3, 3)));
    assert!(some.joint(x2(99).id(), b).is_none());
    // Requesting an empty set is allowed.
    assert!(marginal_covariances(&g, &v, &fixed, Some(&[])).unwrap().is_empty());
}

#[test]
fn unknown_keys_are_errors_naming_the_key() {
    let (g, v) = graph2(10, 3, 1);
    let fixed = gauge(x2(0).id());
    let missing = Key::<Se2>::new(b'q', 42).id();
    let e = marginal_covariances(&g, &v, &fixed, Some(&[x2(2).id(), missing])).unwrap_err();
    assert!(matches!(e, PgoError::Input(_)), "{e:?}");
    assert!(e.to_string().contains(&missing.to_string()), "{e}");
}

#[test]
fn singular_hessians_are_errors() {
    // No gauge: every pose-graph Hessian is singular (rigid motions leave the cost unchanged);
    // the rounding may leave the factorisation's pivots tiny and positive instead of failing.
    for seed in 0..6 {
        let (g, v) = graph2(30, 10, seed);
        let e = marginal_covariances(&g, &v, &BTreeSet::new(), None).unwrap_err();
        assert!(matches!(e, PgoError::LinearSolver(_)), "{e:?}");
        assert!(e.to_string().contains("singular"), "{e}");
        let (g, v) = graph3(20, 5, seed);
        let e = marginal_covariances(&g, &v, &BTreeSet::new(), None).unwrap_err();
        assert!(e.to_string().contains("singular"), "{e}");
    }
    // A variable no factor constrains: the error names it.
    let (g, mut v) = graph2(10, 3, 2);
    let lonely = Key::<Vector2<f64>>::new(b'l', 7);
    v.insert(lonely, Vector2::new(1.0, 2.0)).unwrap();
    let e = marginal_covariances(&g, &v, &gauge(x2(0).id()), None).unwrap_err();
    assert!(e.to_string().contains("singular"), "{e}");
    assert!(e.to_string().contains(&lonely.id().to_string()), "{e}");
    // Everything fixed.
    let all: BTreeSet<KeyId> = v.keys().collect();
    assert_eq!(marginal_covariances(&g, &v, &all, None).unwrap_err(), PgoError::NothingToOptimize);
}

#[test]
fn results_do_not_depend_on_the_thread_count() {
    let (g, v) = graph3(60, 30, 4);
    let fixed = gauge(x3(0).id());
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        let m = pool.install(|| marginal_covariances(&g, &v, &fixed, None)).unwrap();
        m.iter()
            .flat_map(|(_, b)| b.iter().map(|x| x.to_bits()).collect::<Vec<_>>())
            .collect::<Vec<u64>>()
    };
    let one = run(1);
    assert_eq!(run(2), one);
    assert_eq!(run(4), one);
}

/// `Optimizer::run_with_marginals` gives the marginals of `marginal_covariances` at the values
/// it reached, whether its last linearisation was at the solution or not, for every method.
#[test]
fn marginals_after_optimising_equal_those_at_the_solution() {
    let mut reused_linearisation = 0;
    for (seed, method) in
        [Method::LevenbergMarquardt, Method::GaussNewton, Method::Dogleg].into_iter().enumerate()
    {
        for (g, v, gauge) in [
            {
                let (g, v) = graph2(50, 30, 20 + seed as u64);
                (g, v, gauge(x2(0).id()))
            },
            {
                let (g, v) = graph3(30, 15, 30 + seed as u64);
                (g, v, gauge(x3(0).id()))
            },
        ] {
            let options = OptimizerOptions { method, ..OptimizerOptions::default() };
            let optimizer = Optimizer::new(options).with_fixed(gauge.iter().copied());
            let mut plain = v.clone();
            let report = optimizer.run(&g, &mut plain).unwrap();
            let mut values = v.clone();
            let (with, m) = optimizer.run_with_marginals(&g, &mut values, None).unwrap();
            // The optimisation itself is unchanged.
            assert_eq!(with.final_cost.to_bits(), report.final_cost.to_bits());
            assert_eq!(with.iterations, report.iterations);
            let standalone = marginal_covariances(&g, &values, &gauge, None).unwrap();
            assert_eq!(m.len(), standalone.len());
            for (key, c) in standalone.iter() {
                let r = m.covariance(key).unwrap();
                assert!((c - r).amax() <= 1e-12 * c.amax(), "{method:?} {key}: {c} vs {r}");
            }
            reused_linearisation += usize::from(m.timing().linearization_s == 0.0);
            // Chosen keys.
            let key = *g.factors()[0].keys().last().unwrap();
            let (_, one) = optimizer.run_with_marginals(&g, &mut v.clone(), Some(&[key])).unwrap();
            assert_eq!(one.len(), 1);
            assert_eq!(one.covariance(key), standalone.covariance(key));
        }
    }
    // At least LM's and dogleg's gradient or predicted-decrease stops reuse the linearisation.
    eprintln!("runs that reused the last linearisation: {reused_linearisation} of 6");
}

#[test]
fn run_with_marginals_checks_the_keys_before_optimising() {
    let (g, v) = graph2(10, 3, 1);
    let optimizer = Optimizer::new(OptimizerOptions::default()).with_fixed([x2(0).id()]);
    let missing = Key::<Se2>::new(b'q', 42).id();
    let mut values = v.clone();
    let e = optimizer.run_with_marginals(&g, &mut values, Some(&[missing])).unwrap_err();
    assert!(matches!(e, PgoError::Input(_)), "{e:?}");
    assert!(e.to_string().contains(&missing.to_string()), "{e}");
    assert_eq!(values.get(x2(5)).unwrap().log(), v.get(x2(5)).unwrap().log());
    // No gauge: the optimisation runs and the marginals are refused.
    let free = Optimizer::new(OptimizerOptions::default());
    let e = free.run_with_marginals(&g, &mut v.clone(), None).unwrap_err();
    assert!(e.to_string().contains("singular"), "{e}");
}

#[test]
fn benchmark_graphs_marginals_equal_the_dense_inverse() {
    let dir = match slam_testkit::dataset("g2o") {
        Ok(root) => root,
        Err(skip) => return eprintln!("{skip}"),
    };
    // The small ones: larger benchmarks are too ill-conditioned for a dense reference to be
    // accurate to 1e-9 (on MIT two dense inverses, by Cholesky and by LU, differ by 6e-9), and
    // are checked by the next test.
    for name in ["3d/tinyGrid3D.g2o", "3d/smallGrid3D.g2o"] {
        let g = read_g2o_file(dir.join("g2o").join(name), &ReadOptions::default()).unwrap();
        let p = Problem::from_g2o(&g, RobustKernel::none()).unwrap();
        let m = marginal_covariances(&p.graph, &p.values, &p.fixed, None).unwrap();
        let worst = check_against_dense(&p.graph, &p.values, &p.fixed, &m);
        eprintln!("{name}: {} blocks, max relative error {worst:e}", m.len());
    }
}

/// The blocks of `H` (`Σ JᵀΩJ` from the factors' Jacobians) by pair of free variables.
fn hessian_blocks(
    graph: &FactorGraph,
    values: &Values,
    fixed: &BTreeSet<KeyId>,
) -> BTreeMap<(KeyId, KeyId), DMatrix<f64>> {
    let mut blocks: BTreeMap<(KeyId, KeyId), DMatrix<f64>> = BTreeMap::new();
    for f in graph.factors() {
        let lin = Linearization::of(f.as_ref(), values).unwrap();
        let w = f.noise_model().sqrt_information();
        let whitened: Vec<DMatrix<f64>> = lin.jacobians.iter().map(|j| w * j).collect();
        for (a, ja) in f.keys().iter().zip(&whitened) {
            for (b, jb) in f.keys().iter().zip(&whitened) {
                if fixed.contains(a) || fixed.contains(b) {
                    continue;
                }
                let product = ja.transpose() * jb;
                blocks.entry((*a, *b)).and_modify(|m| *m += &product).or_insert(product);
            }
        }
    }
    blocks
}

#[test]
fn benchmark_graphs_satisfy_sigma_h_equals_identity() {
    // On graphs too large for a dense inverse: the diagonal blocks of `Σ H` must be the
    // identity. Block `v` is `Σ_u Σ_vu H_uv` over the neighbours `u` of `v`, all of which
    // `joint` provides; the residual is measured against `Σ_u |Σ_vu| |H_uv|`, the scale of the
    // cancellation, so that it is a backward error of the selected inverse (a wrong block
    // makes it O(1)).
    let dir = match slam_testkit::dataset("g2o") {
        Ok(root) => root,
        Err(skip) => return eprintln!("{skip}"),
    };
    for name in ["2d/MIT.g2o", "2d/CSAIL.g2o", "2d/intel.g2o", "2d/M3500.g2o", "3d/sphere2500.g2o"]
    {
        let mut g = read_g2o_file(dir.join("g2o").join(name), &ReadOptions::default()).unwrap();
        complete_initial_guess(&mut g).unwrap();
        let p = Problem::from_g2o(&g, RobustKernel::none()).unwrap();
        let m = marginal_covariances(&p.graph, &p.values, &p.fixed, None).unwrap();
        let h = hessian_blocks(&p.graph, &p.values, &p.fixed);
        let mut worst = 0.0f64;
        for (v, _) in m.iter() {
            let d = p.values.dim(v).unwrap();
            let mut product = -DMatrix::<f64>::identity(d, d);
            let mut scale = DMatrix::<f64>::zeros(d, d);
            // Blocks `H_vu` (`H_uv` is the transpose), `u` over the neighbours of `v` and `v`.
            for ((_, u), h_vu) in h.range((v, KeyId::new(0, 0))..).take_while(|((r, _), _)| *r == v)
            {
                let s_vu = m.joint(v, *u).expect("neighbours are in the pattern");
                product += &s_vu * h_vu.transpose();
                scale += s_vu.abs() * h_vu.abs().transpose();
            }
            worst = worst.max(product.amax() / scale.amax());
        }
        eprintln!("{name}: {} blocks, max backward error of Σ H = I: {worst:e}", m.len());
        assert!(worst < 1e-12, "{name}: {worst:e}");
        // Without the gauge `H` is singular; on M3500 faer's factorisation nevertheless
        // succeeds (the smallest pivot ratio L_jj² / H_jj is 1e-14), and the pivot check
        // must reject it.
        let e = marginal_covariances(&p.graph, &p.values, &BTreeSet::new(), None).unwrap_err();
        assert!(e.to_string().contains("singular"), "{name}: {e}");
    }
}

proptest! {
    #![proptest_config(slam_testkit::proptest_config(48))]

    /// Random small planar and spatial graphs (sizes, loop counts, gauges, seeds) match the
    /// dense inverse.
    #[test]
    fn random_small_graphs_match_the_dense_inverse(
        n in 3usize..25,
        loops in 0usize..20,
        gauge_at in 0usize..25,
        spatial in any::<bool>(),
        seed in 0u64..1_000_000,
    ) {
        let gauge_at = gauge_at % n;
        let (g, v, fixed) = if spatial {
            let (g, v) = graph3(n, loops, seed);
            (g, v, gauge(x3(gauge_at).id()))
        } else {
            let (g, v) = graph2(n, loops, seed);
            (g, v, gauge(x2(gauge_at).id()))
        };
        let m = marginal_covariances(&g, &v, &fixed, None).unwrap();
        let worst = check_against_dense(&g, &v, &fixed, &m);
        prop_assert!(worst <= TOL);
    }
}
