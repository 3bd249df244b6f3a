//! The optimiser on synthetic graphs with known truth: noise-free graphs are recovered,
//! solutions move rigidly with the initial guess (gauge invariance), LM never accepts a step
//! that raises the cost (with or without its step extension), every termination reason is
//! reported, results do not depend on the thread count, and bad problems are errors.

use nalgebra::{DMatrix, Vector2, Vector6};
use pgo_core::{
    BetweenFactor, Method, Optimizer, OptimizerOptions, PgoError, PointObservationFactor,
    RangeBearingFactor,
};
use rand::Rng;
use slam_core::graph::{FactorGraph, Key, NoiseModel, RobustKernel, Values};
use slam_core::{LieGroup, Se2, Se3, So3};
use slam_testkit::rng;

/// A 3-D trajectory on a helix of `n` poses with odometry and loop edges every `loop_every`.
fn helix(n: usize) -> Vec<Se3> {
    (0..n)
        .map(|i| {
            let t = i as f64 * 0.3;
            Se3::new(
                So3::rz(t) * So3::rx(0.1 * t.sin()),
                nalgebra::Vector3::new(5.0 * t.cos(), 5.0 * t.sin(), 0.2 * t),
            )
        })
        .collect()
}

fn info6() -> NoiseModel {
    let mut m = DMatrix::<f64>::identity(6, 6) * 100.0;
    m[(0, 4)] = 5.0;
    m[(4, 0)] = 5.0;
    NoiseModel::from_information(m).unwrap()
}

/// A graph over `truth` with measurements perturbed by `noise` (0 = exact), and an initial
/// guess perturbed by `init_noise`.
fn graph3(truth: &[Se3], noise: f64, init_noise: f64, seed: u64) -> (FactorGraph, Values) {
    let mut r = rng(seed);
    let mut twist =
        |s: f64| Vector6::from_fn(|_, _| if s == 0.0 { 0.0 } else { r.random_range(-s..s) });
    let mut g = FactorGraph::new();
    let key = |i: usize| Key::<Se3>::new(b'x', i as u32);
    for i in 0..truth.len() {
        for j in [i + 1, i + 7, i + 13] {
            if j < truth.len() {
                let z = truth[i].between(&truth[j]).compose(&Se3::exp(&twist(noise)));
                g.add(BetweenFactor::new(key(i), key(j), z, info6()).unwrap());
            }
        }
    }
    let mut v = Values::new();
    for (i, x) in truth.iter().enumerate() {
        let x = if i == 0 { *x } else { x.compose(&Se3::exp(&twist(init_noise))) };
        v.insert(key(i), x).unwrap();
    }
    (g, v)
}

fn max_error(values: &Values, truth: &[Se3]) -> f64 {
    truth
        .iter()
        .enumerate()
        .map(|(i, t)| t.between(values.get(Key::<Se3>::new(b'x', i as u32)).unwrap()).log().norm())
        .fold(0.0, f64::max)
}

fn optimizer(method: Method) -> Optimizer {
    Optimizer::new(OptimizerOptions { method, ..Default::default() })
        .with_fixed([Key::<Se3>::new(b'x', 0).id()])
}

#[test]
fn noise_free_graphs_are_recovered_by_every_method() {
    let truth = helix(60);
    for method in [Method::LevenbergMarquardt, Method::GaussNewton, Method::Dogleg] {
        let (g, mut v) = graph3(&truth, 0.0, 0.1, 1);
        let report = optimizer(method).run(&g, &mut v).unwrap();
        assert!(report.converged(), "{method:?}: {:?}", report.termination);
        // Stops once the predicted decrease is below the absolute tolerance (1e-12).
        assert!(report.final_cost < 1e-12, "{method:?}: {}", report.final_cost);
        assert!(max_error(&v, &truth) < 1e-9, "{method:?}: {}", max_error(&v, &truth));
        assert!(report.initial_cost > 1.0);
    }
}

#[test]
fn planar_landmark_graphs_are_recovered() {
    let mut r = rng(3);
    let poses: Vec<Se2> =
        (0..30).map(|i| Se2::new(i as f64 * 0.5, (i as f64 * 0.2).sin(), i as f64 * 0.1)).collect();
    let landmarks: Vec<Vector2<f64>> =
        (0..8).map(|k| Vector2::new(k as f64 * 2.0, 3.0 + (k % 2) as f64)).collect();
    let xk = |i: usize| Key::<Se2>::new(b'x', i as u32);
    let lk = |k: usize| Key::<Vector2<f64>>::new(b'l', k as u32);
    let mut g = FactorGraph::new();
    let mut v = Values::new();
    for i in 0..poses.len() {
        if i + 1 < poses.len() {
            g.add(
                BetweenFactor::new(
                    xk(i),
                    xk(i + 1),
                    poses[i].between(&poses[i + 1]),
                    NoiseModel::isotropic(3, 0.1).unwrap(),
                )
                .unwrap(),
            );
        }
        let jitter = if i == 0 {
            Se2::identity()
        } else {
            Se2::new(
                r.random_range(-0.2..0.2),
                r.random_range(-0.2..0.2),
                r.random_range(-0.1..0.1),
            )
        };
        v.insert(xk(i), poses[i].compose(&jitter)).unwrap();
        for (k, l) in landmarks.iter().enumerate() {
            let q = poses[i].inverse_transform_point(&nalgebra::Point2::from(*l)).coords;
            if (i + k) % 3 == 0 {
                g.add(
                    PointObservationFactor::new(
                        xk(i),
                        lk(k),
                        q,
                        NoiseModel::isotropic(2, 0.05).unwrap(),
                    )
                    .unwrap(),
                );
            } else {
                g.add(
                    RangeBearingFactor::new(
                        xk(i),
                        lk(k),
                        q.norm(),
                        q.y.atan2(q.x),
                        NoiseModel::from_sigmas(&[0.05, 0.01]).unwrap(),
                    )
                    .unwrap(),
                );
            }
        }
    }
    for (k, l) in landmarks.iter().enumerate() {
        v.insert(lk(k), l + Vector2::new(r.random_range(-0.5..0.5), r.random_range(-0.5..0.5)))
            .unwrap();
    }
    let report = Optimizer::default().with_fixed([xk(0).id()]).run(&g, &mut v).unwrap();
    assert!(report.final_cost < 1e-16, "{}", report.final_cost);
    for (k, l) in landmarks.iter().enumerate() {
        assert!((v.get(lk(k)).unwrap() - l).norm() < 1e-8);
    }
}

#[test]
fn solutions_move_with_a_rigidly_moved_initial_guess() {
    let truth = helix(40);
    let (g, v0) = graph3(&truth, 0.02, 0.05, 5);
    let mut a = v0.clone();
    optimizer(Method::LevenbergMarquardt).run(&g, &mut a).unwrap();
    let t = Se3::exp(&Vector6::new(0.3, -1.2, 2.0, 10.0, -4.0, 3.0));
    let mut b = Values::new();
    for i in 0..truth.len() {
        let k = Key::<Se3>::new(b'x', i as u32);
        b.insert(k, t.compose(v0.get(k).unwrap())).unwrap();
    }
    let rb = optimizer(Method::LevenbergMarquardt).run(&g, &mut b).unwrap();
    assert!(rb.final_cost > 1.0, "noisy graph has a positive optimum");
    for i in 0..truth.len() {
        let k = Key::<Se3>::new(b'x', i as u32);
        let moved = t.compose(a.get(k).unwrap());
        assert!(moved.between(b.get(k).unwrap()).log().norm() < 1e-7, "pose {i}");
    }
}

#[test]
fn lm_never_accepts_a_step_that_raises_the_cost() {
    let mut rejected = [0; 2];
    for seed in 0..4 {
        // Large noise, a dead-reckoned guess and a robust loop edge that is far off: trials
        // fail, and a rejected trial whose step were kept would show as a rise in the cost.
        let (mut g, v0) = cylinder(200, 0.3, 10 + seed);
        let key = |i: usize| Key::<Se3>::new(b'x', i as u32);
        g.add(
            BetweenFactor::new(
                key(3),
                key(40),
                Se3::exp(&Vector6::new(1.0, 0.0, 0.0, 5.0, 5.0, 0.0)),
                info6(),
            )
            .unwrap()
            .with_kernel(RobustKernel::cauchy(1.0).unwrap()),
        );
        // pgo-core's damping (Nielsen's) and GTSAM's (÷10 / ×10 from 1e-5).
        for (k, options) in
            [OptimizerOptions::default(), OptimizerOptions::gtsam()].into_iter().enumerate()
        {
            let mut v = v0.clone();
            let report = Optimizer::new(options).with_fixed([key(0).id()]).run(&g, &mut v).unwrap();
            let mut prev = report.initial_cost;
            for it in &report.log {
                assert!(it.cost <= prev, "seed {seed}: cost rose from {prev} to {}", it.cost);
                prev = it.cost;
                rejected[k] += it.rejected;
            }
            assert_eq!(prev, report.final_cost);
            assert!((g.cost(&v).unwrap() - report.final_cost).abs() <= 1e-12 * report.final_cost);
        }
    }
    assert!(rejected.iter().all(|&r| r > 0), "no trial was rejected: {rejected:?}");
}

#[test]
fn results_do_not_depend_on_the_thread_count() {
    let truth = helix(80);
    let run = |threads: usize, parallel: bool| {
        let (g, mut v) = graph3(&truth, 0.05, 0.2, 9);
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        let opt = Optimizer::new(OptimizerOptions { parallel, ..Default::default() })
            .with_fixed([Key::<Se3>::new(b'x', 0).id()]);
        let report = pool.install(|| opt.run(&g, &mut v)).unwrap();
        let poses: Vec<[f64; 16]> = (0..truth.len())
            .map(|i| {
                let m = v.get(Key::<Se3>::new(b'x', i as u32)).unwrap().to_matrix();
                core::array::from_fn(|k| m.as_slice()[k])
            })
            .collect();
        (report.final_cost.to_bits(), report.iterations, poses)
    };
    let serial = run(1, false);
    assert_eq!(run(1, true), serial);
    assert_eq!(run(2, true), serial);
    assert_eq!(run(4, true), serial);
}

#[test]
fn bad_problems_are_errors() {
    let truth = helix(5);
    let (g, v) = graph3(&truth, 0.0, 0.0, 1);
    // Everything fixed.
    let all: Vec<_> = v.keys().collect();
    let mut w = v.clone();
    assert_eq!(
        Optimizer::default().with_fixed(all).run(&g, &mut w).unwrap_err(),
        PgoError::NothingToOptimize
    );
    // A fixed key that does not exist.
    let mut w = v.clone();
    let ghost = Key::<Se3>::new(b'q', 1).id();
    assert_eq!(
        Optimizer::default().with_fixed([ghost]).run(&g, &mut w).unwrap_err(),
        PgoError::UnknownFixedVariable { key: ghost }
    );
    // A missing variable.
    let mut w = v.clone();
    w.remove(Key::<Se3>::new(b'x', 3).id());
    assert!(matches!(Optimizer::default().run(&g, &mut w), Err(PgoError::Factor(_))));
    // Gauss–Newton without a gauge: H is singular.
    let (g, mut w) = graph3(&truth, 0.0, 0.1, 1);
    let e = Optimizer::new(OptimizerOptions { method: Method::GaussNewton, ..Default::default() })
        .run(&g, &mut w)
        .unwrap_err();
    assert!(matches!(e, PgoError::NotPositiveDefinite { .. }), "{e}");
    assert!(e.to_string().contains("gauge"));
}

/// A cylinder-like mesh: a helix with odometry edges and edges to the pose one turn (21 poses)
/// later, measurements perturbed by `noise`, and the initial guess composed from the measured
/// odometry (dead reckoning), so the drift shows up in the loop edges as in torus3D.
fn cylinder(n: usize, noise: f64, seed: u64) -> (FactorGraph, Values) {
    let truth = helix(n);
    let mut r = rng(seed);
    let mut twist = |s: f64| Vector6::from_fn(|_, _| r.random_range(-s..s));
    let mut g = FactorGraph::new();
    let key = |i: usize| Key::<Se3>::new(b'x', i as u32);
    let mut v = Values::new();
    v.insert(key(0), truth[0]).unwrap();
    let mut pose = truth[0];
    for i in 0..n {
        for j in [i + 1, i + 21] {
            if j < n {
                let z = truth[i].between(&truth[j]).compose(&Se3::exp(&twist(noise)));
                if j == i + 1 {
                    pose = pose.compose(&z);
                    v.insert(key(j), pose).unwrap();
                }
                g.add(BetweenFactor::new(key(i), key(j), z, info6()).unwrap());
            }
        }
    }
    (g, v)
}

#[test]
fn lm_step_extension_only_lowers_the_cost_and_can_be_turned_off() {
    // Large noise and a dead-reckoned guess: the case where the Gauss–Newton model
    // overestimates the curvature along some steps and LM extends them.
    let (g, v0) = cylinder(400, 0.3, 101);
    let run = |extension: bool| {
        let mut v = v0.clone();
        let opt =
            Optimizer::new(OptimizerOptions { lm_step_extension: extension, ..Default::default() })
                .with_fixed([Key::<Se3>::new(b'x', 0).id()]);
        let report = opt.run(&g, &mut v).unwrap();
        let mut prev = report.initial_cost;
        for it in &report.log {
            assert!(it.cost <= prev, "extension {extension}: cost rose from {prev} to {}", it.cost);
            prev = it.cost;
        }
        assert!((g.cost(&v).unwrap() - report.final_cost).abs() <= 1e-12 * report.final_cost);
        report
    };
    let extended = run(true);
    let plain = run(false);
    assert!(extended.log.iter().any(|it| it.step_length > 1.0), "{:?}", extended.log);
    assert!(plain.log.iter().all(|it| it.step_length == 1.0 || it.step_length == 0.0));
    assert!(extended.iterations < plain.iterations);
    let rel = (extended.final_cost - plain.final_cost).abs() / plain.final_cost;
    assert!(rel < 1e-6, "{} vs {}", extended.final_cost, plain.final_cost);
}

#[test]
fn every_termination_reason_is_reported() {
    use slam_core::stages::Termination;
    let truth = helix(40);
    let run = |noise: f64, options: OptimizerOptions| {
        let (g, mut v) = graph3(&truth, noise, 0.2, 21);
        Optimizer::new(options).with_fixed([Key::<Se3>::new(b'x', 0).id()]).run(&g, &mut v).unwrap()
    };
    for method in [Method::LevenbergMarquardt, Method::GaussNewton, Method::Dogleg] {
        let base = OptimizerOptions { method, ..Default::default() };
        // Exact measurements: the gradient vanishes at the truth (the cost reaches 1e-20 or
        // so first, so the absolute test is off here).
        let r = run(0.0, OptimizerOptions { absolute_decrease_tolerance: 0.0, ..base.clone() });
        assert_eq!(r.termination, Termination::Gradient, "{method:?}: {r:?}");
        assert!(r.converged());
        // Noisy: the cost stops falling, relatively ...
        let r = run(0.05, base.clone());
        assert_eq!(r.termination, Termination::RelativeDecrease, "{method:?}: {r:?}");
        assert!(r.converged());
        // ... or absolutely, when the relative test is off.
        let options = OptimizerOptions {
            relative_decrease_tolerance: 0.0,
            absolute_decrease_tolerance: 1e-3,
            ..base.clone()
        };
        let r = run(0.05, options);
        assert_eq!(r.termination, Termination::AbsoluteDecrease, "{method:?}: {r:?}");
        assert!(r.converged());
        // The iteration limit: not converged.
        let r = run(0.05, OptimizerOptions { max_iterations: 1, ..base.clone() });
        assert_eq!(r.termination, Termination::MaxIterations, "{method:?}: {r:?}");
        assert_eq!(r.iterations, 1);
        assert!(!r.converged());
    }
    // LM with every tolerance off ends when no trial lowers the cost any more: not converged.
    let options = OptimizerOptions {
        relative_decrease_tolerance: 0.0,
        absolute_decrease_tolerance: 0.0,
        gradient_tolerance: 0.0,
        max_iterations: 1000,
        ..Default::default()
    };
    let r = run(0.05, options);
    assert_eq!(r.termination, Termination::NoDecrease, "{r:?}");
    assert!(!r.converged());
}
