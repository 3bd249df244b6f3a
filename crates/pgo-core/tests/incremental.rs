//! The incremental optimiser against batch solves: every update's step equals the
//! Gauss–Newton step `−H⁻¹g` of the whole graph at the linearisation point (a dense solve the
//! test assembles itself from the factors' Jacobians), so the partial re-elimination loses
//! nothing; after convergence the estimate equals batch Levenberg–Marquardt's to 1e-9 on random
//! 2-D and 3-D graphs replayed in arrival order; robust kernels, fixed variables, the
//! [`GraphOptimizer`] interface and the errors.

use nalgebra::{DMatrix, DVector, Vector6};
use pgo_core::{
    BetweenFactor, IncrementalOptimizer, IncrementalOptions, Optimizer, OptimizerOptions, PgoError,
    PriorFactor,
};
use proptest::prelude::*;
use rand::Rng;
use slam_core::graph::{
    Factor, FactorGraph, Key, KeyId, Linearization, NoiseModel, RobustKernel, Values,
};
use slam_core::{GraphOptimizer, LieGroup, Se2, Se3, So3};
use slam_testkit::rng;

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

/// A graph in arrival order: `steps[i]` are the factors that arrive with pose `i` (those whose
/// newest pose is `i`), `guesses[i]` its initial value.
struct Arrival {
    steps: Vec<Vec<Box<dyn Factor>>>,
    guesses: Values,
}

/// A random planar walk of `n` poses, a prior on the first, odometry, `loops` closures
/// between random pairs (Huber on them when `robust`), noisy measurements; the guesses are
/// the odometry composed from the first pose.
fn arrival2(n: usize, loops: usize, seed: u64, robust: bool) -> Arrival {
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
    let noisy = |a: &Se2, b: &Se2, r: &mut dyn rand::RngCore| {
        let d = Se2::new(
            r.random_range(-0.05..0.05),
            r.random_range(-0.05..0.05),
            r.random_range(-0.02..0.02),
        );
        a.between(b).compose(&d)
    };
    let mut steps: Vec<Vec<Box<dyn Factor>>> = (0..n).map(|_| Vec::new()).collect();
    steps[0].push(Box::new(
        PriorFactor::new(x2(0), truth[0], NoiseModel::isotropic(3, 1e-3).unwrap()).unwrap(),
    ));
    let mut guesses = Values::new();
    guesses.insert(x2(0), truth[0]).unwrap();
    let mut odo = truth[0];
    for i in 1..n {
        let z = noisy(&truth[i - 1], &truth[i], &mut r);
        odo = odo.compose(&z);
        guesses.insert(x2(i), odo).unwrap();
        let info = information(&mut r, 3, 50.0);
        steps[i].push(Box::new(BetweenFactor::new(x2(i - 1), x2(i), z, info).unwrap()));
    }
    for _ in 0..loops {
        let (i, j) = (r.random_range(0..n), r.random_range(0..n));
        if i.abs_diff(j) < 2 {
            continue;
        }
        let z = noisy(&truth[i], &truth[j], &mut r);
        let info = information(&mut r, 3, 10.0);
        let f = BetweenFactor::new(x2(i), x2(j), z, info).unwrap();
        let f = if robust { f.with_kernel(RobustKernel::huber(1.0).unwrap()) } else { f };
        steps[i.max(j)].push(Box::new(f));
    }
    Arrival { steps, guesses }
}

/// A 3-D helix of `n` poses with odometry, a closure every 9 poses and random ones.
fn arrival3(n: usize, loops: usize, seed: u64) -> Arrival {
    let mut r = rng(seed);
    let truth: Vec<Se3> = (0..n)
        .map(|i| {
            let t = i as f64 * 0.4;
            Se3::new(
                So3::rz(t) * So3::rx(0.2 * t.sin()),
                nalgebra::Vector3::new(4.0 * t.cos(), 4.0 * t.sin(), 0.3 * t),
            )
        })
        .collect();
    let twist = |s: f64, r: &mut dyn rand::RngCore| {
        Se3::exp(&Vector6::from_fn(|_, _| r.random_range(-s..s)))
    };
    let mut steps: Vec<Vec<Box<dyn Factor>>> = (0..n).map(|_| Vec::new()).collect();
    steps[0].push(Box::new(
        PriorFactor::new(x3(0), truth[0], NoiseModel::isotropic(6, 1e-3).unwrap()).unwrap(),
    ));
    let mut pairs: Vec<(usize, usize)> = (1..n).map(|i| (i - 1, i)).collect();
    pairs.extend((0..n).filter_map(|i| (i + 9 < n).then_some((i, i + 9))));
    for _ in 0..loops {
        let (i, j) = (r.random_range(0..n), r.random_range(0..n));
        if i.abs_diff(j) >= 2 {
            pairs.push((i, j));
        }
    }
    let mut guesses = Values::new();
    guesses.insert(x3(0), truth[0]).unwrap();
    let mut odo = truth[0];
    for (i, j) in pairs {
        let z = truth[i].between(&truth[j]).compose(&twist(0.02, &mut r));
        if j == i + 1 {
            odo = odo.compose(&z);
            guesses.insert(x3(j), odo).unwrap();
        }
        let info = information(&mut r, 6, 30.0);
        steps[i.max(j)].push(Box::new(BetweenFactor::new(x3(i), x3(j), z, info).unwrap()));
    }
    Arrival { steps, guesses }
}

/// `−H⁻¹g` of the whole graph at `theta`, over `keys` (stacked), dense.
fn gauss_newton_step(graph: &FactorGraph, theta: &Values, keys: &[KeyId]) -> DVector<f64> {
    let (h, g) = dense_system(graph, theta, keys);
    -h.cholesky().unwrap().solve(&g)
}

/// The Gauss–Newton `H` and `g` of the whole graph at `theta`, over `keys` (stacked), dense.
fn dense_system(
    graph: &FactorGraph,
    theta: &Values,
    keys: &[KeyId],
) -> (DMatrix<f64>, DVector<f64>) {
    let mut offsets = std::collections::BTreeMap::new();
    let mut n = 0;
    for k in keys {
        offsets.insert(*k, n);
        n += theta.dim(*k).unwrap();
    }
    let mut h = DMatrix::zeros(n, n);
    let mut g = DVector::zeros(n);
    for f in graph.factors() {
        let lin = Linearization::of(f.as_ref(), theta).unwrap();
        let w = f.noise_model().sqrt_information();
        let r = w * &lin.residual;
        let s = r.norm_squared();
        let weight = f.robust_kernel().weight(s);
        let js: Vec<DMatrix<f64>> = lin.jacobians.iter().map(|j| w * j).collect();
        for (a, ka) in f.keys().iter().enumerate() {
            let oa = offsets[ka];
            let da = js[a].ncols();
            let ga = js[a].transpose() * &r * weight;
            g.rows_mut(oa, da).add_assign_from(&ga);
            for (b, kb) in f.keys().iter().enumerate() {
                let ob = offsets[kb];
                let db = js[b].ncols();
                let hab = js[a].transpose() * &js[b] * weight;
                let mut view = h.view_mut((oa, ob), (da, db));
                view += hab;
            }
        }
    }
    (h, g)
}

trait AddAssign {
    fn add_assign_from(&mut self, other: &DVector<f64>);
}
impl AddAssign for nalgebra::DVectorViewMut<'_, f64> {
    fn add_assign_from(&mut self, other: &DVector<f64>) {
        for (a, b) in self.iter_mut().zip(other.iter()) {
            *a += b;
        }
    }
}

/// `max_k ‖b[k] ⊖ a[k]‖∞` over the keys of `a`.
fn max_difference(a: &Values, b: &Values) -> f64 {
    a.keys()
        .map(|k| a.local(b, k).unwrap().iter().fold(0.0f64, |m, x| m.max(x.abs())))
        .fold(0.0, f64::max)
}

fn batch(graph: &FactorGraph, values: &mut Values) {
    let options = OptimizerOptions {
        relative_decrease_tolerance: 0.0,
        absolute_decrease_tolerance: 0.0,
        gradient_tolerance: 1e-13,
        max_iterations: 200,
        ..OptimizerOptions::default()
    };
    Optimizer::new(options).run(graph, values).unwrap();
}

/// Replays `arrival` into one growing graph, an update per pose; returns the graph, the
/// optimiser and the last update's report.
fn replay(
    arrival: Arrival,
    options: IncrementalOptions,
    mut each: impl FnMut(&FactorGraph, &IncrementalOptimizer),
) -> (FactorGraph, IncrementalOptimizer, Values) {
    let mut graph = FactorGraph::new();
    let mut inc = IncrementalOptimizer::new(options);
    for step in arrival.steps {
        for f in step {
            graph.add_boxed(f);
        }
        inc.update(&graph, &arrival.guesses).unwrap();
        each(&graph, &inc);
    }
    (graph, inc, arrival.guesses)
}

/// Replays `arrival` without its prior (factor 0), pose 0 fixed instead: the gauge.
fn replay_with_pose_0_fixed(arrival: Arrival) -> (FactorGraph, IncrementalOptimizer) {
    let mut graph = FactorGraph::new();
    let mut inc =
        IncrementalOptimizer::new(IncrementalOptions::default()).with_fixed([x2(0).into()]);
    for (i, step) in arrival.steps.into_iter().enumerate() {
        for (j, f) in step.into_iter().enumerate() {
            if i > 0 || j > 0 {
                graph.add_boxed(f);
            }
        }
        if !graph.is_empty() {
            inc.update(&graph, &arrival.guesses).unwrap();
        }
    }
    (graph, inc)
}

/// Each update's `Δ` is the dense Gauss–Newton step at its linearisation point: the
/// re-elimination of the affected variables alone gives the same factor as a full one.
fn check_steps(arrival: Arrival, options: IncrementalOptions) {
    let mut updates = 0;
    let (_, inc, _) = replay(arrival, options, |graph, inc| {
        let estimate = inc.estimate();
        let theta = inc.linearization_point();
        let keys: Vec<KeyId> = inc.keys().to_vec();
        let step = gauss_newton_step(graph, theta, &keys);
        let mut o = 0;
        for k in &keys {
            let d = theta.dim(*k).unwrap();
            let delta = theta.local(&estimate, *k).unwrap();
            for (i, v) in delta.iter().enumerate() {
                assert!(
                    (v - step[o + i]).abs() <= 1e-9 * (1.0 + step[o + i].abs()),
                    "update {updates}, key {k}: Δ {v} against the dense step {}",
                    step[o + i]
                );
            }
            o += d;
        }
        updates += 1;
    });
    assert!(inc.n_factors() > 0);
}

/// Exact back-substitution, relinearisation tested at every update.
fn exact(relinearize_threshold: f64) -> IncrementalOptions {
    IncrementalOptions { relinearize_threshold, relinearize_skip: 1, wildfire_threshold: 0.0 }
}

#[test]
fn every_updates_step_is_the_dense_gauss_newton_step_of_the_whole_graph_2d() {
    for seed in 0..4 {
        check_steps(arrival2(40, 25, seed, false), exact(0.05));
    }
}

#[test]
fn every_updates_step_is_the_dense_gauss_newton_step_with_robust_loops_and_relinearisation() {
    check_steps(arrival2(40, 30, 7, true), exact(0.0));
}

#[test]
fn every_updates_step_is_the_dense_gauss_newton_step_of_the_whole_graph_3d() {
    check_steps(arrival3(30, 10, 3), exact(0.05));
}

/// The batch optimum: LM, then dense Gauss–Newton steps (the test's own) until the step is
/// below 1e-13 (LM's cost-decrease stops leave the poses ~1e-8 from the minimum, where the
/// cost is flat to rounding).
fn batch_optimum(graph: &FactorGraph, values: &mut Values) {
    batch(graph, values);
    let keys: Vec<KeyId> = values.keys().collect();
    for _ in 0..20 {
        let step = gauss_newton_step(graph, values, &keys);
        let mut o = 0;
        for k in &keys {
            let d = values.dim(*k).unwrap();
            values.retract(*k, step.rows(o, d).as_slice()).unwrap();
            o += d;
        }
        if step.amax() < 1e-13 {
            break;
        }
    }
}

/// After convergence the incremental estimate is the batch optimum's to 1e-9, and its cost
/// batch LM's to 1e-9 (relative).
fn check_converged(arrival: Arrival) {
    let mut values = arrival.guesses.clone();
    let (graph, mut inc, guesses) = replay(arrival, IncrementalOptions::default(), |_, _| {});
    let report = inc.converge(&graph, &guesses, 1e-12, 50).unwrap();
    assert!(report.max_step <= 1e-12, "not converged: step {}", report.max_step);
    let mut lm = values.clone();
    batch(&graph, &mut lm);
    batch_optimum(&graph, &mut values);
    let estimate = inc.estimate();
    let diff = max_difference(&values, &estimate);
    assert!(diff <= 1e-9, "incremental and batch differ by {diff}");
    let (a, b) = (graph.cost(&lm).unwrap(), graph.cost(&estimate).unwrap());
    assert!((a - b).abs() <= 1e-9 * a.max(1.0), "costs {a} and {b}");
}

#[test]
fn after_convergence_the_incremental_estimate_is_batch_lms_2d() {
    for seed in 0..4 {
        check_converged(arrival2(60, 40, 100 + seed, false));
    }
    check_converged(arrival2(60, 40, 200, true));
}

#[test]
fn after_convergence_the_incremental_estimate_is_batch_lms_3d() {
    check_converged(arrival3(40, 15, 9));
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, ..ProptestConfig::default() })]
    #[test]
    fn random_small_graphs_converge_to_the_batch_optimum(
        n in 3usize..25, loops in 0usize..20, seed in 0u64..1000, robust in any::<bool>()
    ) {
        check_converged(arrival2(n, loops, seed, robust));
    }
}

/// `joint_marginal` is the dense `H⁻¹` at the linearisation point, block for block, at every
/// update (2-D with robust loops, 3-D), for pairs of old and new variables and a triple.
#[test]
fn joint_marginals_are_blocks_of_the_dense_inverse_at_every_update() {
    for (arrival, d) in [(arrival2(40, 25, 31, true), 3), (arrival3(25, 8, 4), 6)] {
        let mut r = rng(77);
        let mut updates = 0;
        replay(arrival, IncrementalOptions::default(), |graph, inc| {
            let keys: Vec<KeyId> = inc.keys().to_vec();
            let (h, _) = dense_system(graph, inc.linearization_point(), &keys);
            let sigma = h.cholesky().unwrap().inverse();
            let n = keys.len();
            let pick: Vec<usize> = match n {
                1 => vec![0],
                2 => vec![1, 0],
                _ => vec![n - 1, r.random_range(0..n - 1), r.random_range(0..n)],
            };
            let query: Vec<KeyId> = pick.iter().map(|i| keys[*i]).collect();
            let joint = inc.joint_marginal(&query).unwrap();
            assert_eq!(joint.shape(), (d * pick.len(), d * pick.len()));
            for (a, ia) in pick.iter().enumerate() {
                for (b, ib) in pick.iter().enumerate() {
                    for s in 0..d {
                        for t in 0..d {
                            let want = sigma[(ia * d + s, ib * d + t)];
                            let got = joint[(a * d + s, b * d + t)];
                            assert!(
                                (got - want).abs() <= 1e-9 * (1.0 + want.abs()),
                                "update {updates}, blocks {ia},{ib} ({s},{t}): {got} against {want}"
                            );
                        }
                    }
                }
            }
            updates += 1;
        });
    }
}

/// After convergence the incremental marginals are the batch ones (`marginal_covariances` at
/// the optimum); a fixed key has zero blocks; an unknown key is an error naming it.
#[test]
fn converged_joint_marginals_equal_the_batch_marginals() {
    let arrival = arrival2(60, 40, 41, false);
    let (graph, mut inc, guesses) = replay(arrival, IncrementalOptions::default(), |_, _| {});
    inc.converge(&graph, &guesses, 1e-12, 50).unwrap();
    let estimate = inc.estimate();
    let marginals =
        pgo_core::marginal_covariances(&graph, &estimate, &std::collections::BTreeSet::new(), None)
            .unwrap();
    let (a, b): (KeyId, KeyId) = (x2(3).into(), x2(57).into());
    let joint = inc.joint_marginal(&[a, b]).unwrap();
    for (i, ka) in [a, b].iter().enumerate() {
        for (j, kb) in [a, b].iter().enumerate() {
            let want = marginals.joint(*ka, *kb).unwrap_or_else(|| {
                // outside the batch factor's pattern: the dense inverse
                let keys: Vec<KeyId> = estimate.keys().collect();
                let (h, _) = dense_system(&graph, &estimate, &keys);
                let s = h.cholesky().unwrap().inverse();
                let (p, q) = (
                    keys.iter().position(|k| k == ka).unwrap(),
                    keys.iter().position(|k| k == kb).unwrap(),
                );
                s.view((3 * p, 3 * q), (3, 3)).into_owned()
            });
            let got = joint.view((3 * i, 3 * j), (3, 3));
            let err = (got - &want).amax();
            assert!(err <= 1e-9 * (1.0 + want.amax()), "block {i},{j} off by {err}");
        }
    }
    let unknown: KeyId = x2(999).into();
    let e = inc.joint_marginal(&[a, unknown]).unwrap_err();
    assert!(e.to_string().contains(&unknown.to_string()), "{e}");

    let (_, inc) = replay_with_pose_0_fixed(arrival2(10, 4, 3, false));
    let joint = inc.joint_marginal(&[x2(0).into(), x2(5).into()]).unwrap();
    assert_eq!(joint.view((0, 0), (3, 6)).amax(), 0.0);
    assert!(joint[(3, 3)] > 0.0);
}

#[test]
fn a_wildfire_threshold_skips_columns_and_stays_close() {
    let mut solved = [0usize; 2];
    let mut estimates = Vec::new();
    for (i, thr) in [0.0, 1e-3].into_iter().enumerate() {
        let options = IncrementalOptions { wildfire_threshold: thr, ..exact(0.05) };
        let mut graph = FactorGraph::new();
        let mut inc = IncrementalOptimizer::new(options);
        let arrival = arrival2(200, 60, 5, false);
        for step in arrival.steps {
            for f in step {
                graph.add_boxed(f);
            }
            solved[i] += inc.update(&graph, &arrival.guesses).unwrap().solved_variables;
        }
        estimates.push(inc.estimate());
    }
    assert!(solved[1] < solved[0] / 2, "wildfire solved {} of {} columns", solved[1], solved[0]);
    let diff = max_difference(&estimates[0], &estimates[1]);
    assert!(diff < 0.05, "the wildfire estimate is {diff} off");
}

#[test]
fn fixed_variables_hold_and_the_rest_converges_to_batch() {
    let arrival = arrival2(30, 20, 11, false);
    let guesses = arrival.guesses.clone();
    let (graph, mut inc) = replay_with_pose_0_fixed(arrival);
    let arrival = Arrival { steps: Vec::new(), guesses };
    inc.converge(&graph, &arrival.guesses, 1e-12, 50).unwrap();
    let mut values = arrival.guesses.clone();
    Optimizer::new(OptimizerOptions {
        relative_decrease_tolerance: 0.0,
        absolute_decrease_tolerance: 0.0,
        gradient_tolerance: 1e-13,
        ..OptimizerOptions::default()
    })
    .with_fixed([x2(0).into()])
    .run(&graph, &mut values)
    .unwrap();
    let estimate = inc.estimate();
    assert_eq!(estimate.get(x2(0)).unwrap(), arrival.guesses.get(x2(0)).unwrap());
    assert!(max_difference(&values, &estimate) <= 1e-9);
}

#[test]
fn graph_optimizer_updates_the_values_in_place_as_the_graph_grows() {
    let arrival = arrival2(50, 30, 21, true);
    let mut graph = FactorGraph::new();
    let mut values = Values::new();
    let mut inc = IncrementalOptimizer::new(IncrementalOptions::default());
    let mut direct = IncrementalOptimizer::new(IncrementalOptions::default());
    for step in arrival.steps {
        for f in step {
            for k in f.keys() {
                if !values.contains(*k) {
                    values.insert_boxed(*k, arrival.guesses.get_dyn(*k).unwrap().clone_boxed());
                }
            }
            graph.add_boxed(f);
        }
        let summary = inc.optimize(&graph, &mut values).unwrap();
        assert!(summary.final_cost <= summary.initial_cost + 1e-12);
        let report = direct.update(&graph, &arrival.guesses).unwrap();
        assert_eq!(summary.final_cost, report.model_cost);
        assert_eq!(max_difference(&values, &direct.estimate()), 0.0);
    }
    // a graph that does not extend the last one starts again from scratch
    let mut other = FactorGraph::new();
    other.add(
        PriorFactor::new(x2(0), Se2::identity(), NoiseModel::isotropic(3, 1.0).unwrap()).unwrap(),
    );
    inc.optimize(&other, &mut values).unwrap();
    assert_eq!(inc.n_factors(), 1);
}

#[test]
fn errors_name_what_is_wrong_and_leave_the_optimiser_empty() {
    let arrival = arrival2(10, 0, 1, false);
    let mut graph = FactorGraph::new();
    for step in arrival.steps {
        for f in step {
            graph.add_boxed(f);
        }
    }
    let mut inc = IncrementalOptimizer::new(IncrementalOptions::default());
    inc.update(&graph, &arrival.guesses).unwrap();
    // a shorter graph
    let mut short = FactorGraph::new();
    short.add(
        PriorFactor::new(x2(0), Se2::identity(), NoiseModel::isotropic(3, 1.0).unwrap()).unwrap(),
    );
    let err = inc.update(&short, &arrival.guesses).unwrap_err();
    assert!(matches!(err, PgoError::GraphNotExtended { factor: 1 }), "{err}");
    assert!(inc.is_empty());
    // a missing initial guess
    let mut g = FactorGraph::new();
    g.add(
        PriorFactor::new(x2(0), Se2::identity(), NoiseModel::isotropic(3, 1.0).unwrap()).unwrap(),
    );
    g.add(
        BetweenFactor::new(x2(0), x2(99), Se2::identity(), NoiseModel::isotropic(3, 1.0).unwrap())
            .unwrap(),
    );
    let err = inc.update(&g, &arrival.guesses).unwrap_err();
    assert!(err.to_string().contains("x99"), "{err}");
    assert!(inc.is_empty());
    // a free gauge
    let mut g = FactorGraph::new();
    g.add(
        BetweenFactor::new(x2(0), x2(1), Se2::identity(), NoiseModel::isotropic(3, 1.0).unwrap())
            .unwrap(),
    );
    let err = inc.update(&g, &arrival.guesses).unwrap_err();
    assert!(matches!(err, PgoError::IndefiniteVariable { .. }), "{err}");
    assert!(err.to_string().contains("gauge"), "{err}");
}
