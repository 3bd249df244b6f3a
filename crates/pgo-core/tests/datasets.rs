//! pgo-core on every g2o benchmark of `$SLAM_DATA/g2o` against GTSAM 4.3's Levenberg–Marquardt
//! (the fixture `fixtures/gtsam_lm.json`, made by `tools/reference-fixtures/pgo_gtsam_all.py`):
//! from the same initial guess the final cost must equal GTSAM's to a relative 1e-6 or be lower;
//! from the chordal initialisation it must be no higher than from odometry, and below GTSAM's
//! local minimum on torus3D. With g2o's own 3-D error the costs are g2o's (g2opy 2.3.0, the
//! fixture `fixtures/g2o_lm.json`, made by `tools/reference-fixtures/pgo_g2o_all.py`).

use pgo_core::g2o::{ReadOptions, read_g2o_file};
use pgo_core::init::{InitMode, initialize};
use pgo_core::{Optimizer, OptimizerOptions, Problem, Se3EdgeError};
use serde_json::Value;
use slam_core::graph::RobustKernel;

fn fixture() -> Value {
    serde_json::from_str(include_str!("fixtures/gtsam_lm.json")).expect("valid fixture")
}

/// Final cost of LM from `mode`, with default options.
fn optimize(path: &std::path::Path, mode: InitMode) -> (f64, f64, usize, bool) {
    let mut g = read_g2o_file(path, &ReadOptions::default()).expect("parses");
    initialize(&mut g, mode).expect("initial guess");
    let mut p = Problem::from_g2o(&g, RobustKernel::none()).expect("problem");
    let opt = Optimizer::new(OptimizerOptions::default()).with_fixed(p.fixed.iter().copied());
    let r = opt.run(&p.graph, &mut p.values).expect("optimises");
    (r.initial_cost, r.final_cost, r.iterations, r.converged())
}

#[test]
fn final_costs_match_or_beat_gtsam_from_the_same_guess() {
    let dir = match slam_testkit::dataset("g2o") {
        Ok(root) => root,
        Err(skip) => return eprintln!("{skip}"),
    };
    let fx = fixture();
    let files = fx["files"].as_array().expect("files");
    assert_eq!(files.len(), 11);
    for f in files {
        let name = f["file"].as_str().expect("name");
        let (initial, fin, iterations, converged) = optimize(&dir.join(name), InitMode::File);
        let gtsam_initial = f["initial_cost"].as_f64().expect("initial");
        let gtsam = f["final_cost"].as_f64().expect("final");
        let tight = f["final_cost_tight"].as_f64().expect("tight");
        eprintln!(
            "{name}: initial {initial:.9e} (GTSAM {gtsam_initial:.9e}), final {fin:.12e} in {iterations} \
             iterations (converged {converged}); GTSAM {gtsam:.12e}, tight {tight:.12e}"
        );
        // The same initial guess (file vertices, or the odometry chain for edges-only files).
        assert!(
            (initial - gtsam_initial).abs() <= 1e-9 * gtsam_initial,
            "{name}: initial cost differs"
        );
        assert!(fin <= gtsam * (1.0 + 1e-6), "{name}: {fin} above GTSAM's {gtsam}");
        // And not below GTSAM's own tight optimum by more than round-off: the same minimum.
        if name.contains("torus3D") || name.contains("MIT") {
            continue; // GTSAM's tight run goes further than 100 iterations (290 and 37).
        }
        assert!(fin >= tight * (1.0 - 1e-9), "{name}: {fin} below GTSAM's tight {tight}");
    }
}

#[test]
fn chordal_initialisation_is_no_worse_than_odometry() {
    let dir = match slam_testkit::dataset("g2o") {
        Ok(root) => root,
        Err(skip) => return eprintln!("{skip}"),
    };
    for name in [
        "g2o/3d/torus3D.g2o",
        "g2o/3d/sphere2500.g2o",
        "g2o/3d/parking-garage.g2o",
        "g2o/3d/smallGrid3D.g2o",
        "g2o/3d/tinyGrid3D.g2o",
        "g2o/2d/M3500.g2o",
        "g2o/2d/kitti_00.g2o",
        "g2o/2d/intel.g2o",
        "g2o/2d/MIT.g2o",
        "g2o/2d/CSAIL.g2o",
        "g2o/2d/manhattan.g2o",
    ] {
        let (ci, chordal, _, _) = optimize(&dir.join(name), InitMode::Chordal);
        if name.contains("torus3D") {
            // From odometry, LM (GTSAM's and ours) stops in a local minimum near 2.995e4.
            eprintln!("{name}: chordal {ci:.6e} -> {chordal:.12e}");
            assert!(chordal < 29953.80, "torus3D from chordal: {chordal}");
            continue;
        }
        let (oi, odometry, _, _) = optimize(&dir.join(name), InitMode::Odometry);
        eprintln!(
            "{name}: chordal {ci:.6e} -> {chordal:.12e}; odometry {oi:.6e} -> {odometry:.12e}"
        );
        assert!(
            chordal <= odometry * (1.0 + 1e-6),
            "{name}: chordal {chordal} > odometry {odometry}"
        );
    }
}

/// `OptimizerOptions::gtsam()` is GTSAM's Levenberg–Marquardt (its stopping rule and λ
/// schedule): from the same guess it takes GTSAM's iterations to GTSAM's cost (to 1e-6, the
/// acceptance tolerance: the two implementations round differently, and after the same
/// iterations CSAIL differs by 4e-9, smallGrid3D by 2.7e-7), which makes the
/// side-by-side timing of `compare_pgo_speed.sh` a comparison of implementations.
#[test]
fn gtsam_options_follow_gtsam_lm_iterate_for_iterate() {
    let dir = match slam_testkit::dataset("g2o") {
        Ok(root) => root,
        Err(skip) => return eprintln!("{skip}"),
    };
    let fx = fixture();
    for f in fx["files"].as_array().expect("files") {
        let name = f["file"].as_str().expect("name");
        // Long runs on non-convex problems: rounding differences between the two
        // implementations grow over tens of iterations (torus3D: GTSAM 69, MIT: 34).
        if name.contains("torus3D") || name.contains("MIT") {
            continue;
        }
        let mut g = read_g2o_file(dir.join(name), &ReadOptions::default()).expect("parses");
        initialize(&mut g, InitMode::File).expect("initial guess");
        let mut p = Problem::from_g2o(&g, RobustKernel::none()).expect("problem");
        let opt = Optimizer::new(OptimizerOptions::gtsam()).with_fixed(p.fixed.iter().copied());
        let r = opt.run(&p.graph, &mut p.values).expect("optimises");
        let gtsam = f["final_cost"].as_f64().expect("final");
        let gtsam_iterations = f["iterations"].as_u64().expect("iterations") as usize;
        eprintln!(
            "{name}: {} iterations to {:.13e}; GTSAM {gtsam_iterations} to {gtsam:.13e}",
            r.iterations, r.final_cost
        );
        assert_eq!(r.iterations, gtsam_iterations, "{name}: iterations");
        assert!(
            (r.final_cost - gtsam).abs() <= 1e-6 * gtsam,
            "{name}: {} against GTSAM's {gtsam}",
            r.final_cost
        );
    }
}

/// Everything an optimisation produced, as bits: iterations, the cost of every iteration, every
/// variable (its `Debug` form prints each stored number exactly) and the marginal covariances.
fn optimized_bits(g2o: &pgo_core::g2o::G2oGraph, options: &OptimizerOptions) -> Vec<String> {
    let mut p = Problem::from_g2o(g2o, RobustKernel::none()).expect("problem");
    let opt = Optimizer::new(options.clone()).with_fixed(p.fixed.iter().copied());
    let (r, marginals) = opt.run_with_marginals(&p.graph, &mut p.values, None).expect("optimises");
    let mut out = vec![format!("{} iterations, {:?}", r.iterations, r.termination)];
    out.extend(r.log.iter().map(|it| format!("{:016x}", it.cost.to_bits())));
    for (key, value) in p.values.iter() {
        let any = value.as_any();
        let text = if let Some(x) = any.downcast_ref::<slam_core::lie::Se2>() {
            format!("{x:?}")
        } else if let Some(x) = any.downcast_ref::<slam_core::lie::Se3>() {
            format!("{x:?}")
        } else {
            panic!("{key}: unexpected variable type {}", value.type_name())
        };
        out.push(format!("{key}: {text}"));
    }
    for (key, c) in marginals.iter() {
        let bits: Vec<String> = c.iter().map(|x| format!("{:016x}", x.to_bits())).collect();
        out.push(format!("{key}: {}", bits.join(" ")));
    }
    out
}

/// The linearisation and the assembly of `H` run on the rayon pool: on real graphs, 2-D and
/// 3-D, the optimisation and its marginals are bit-identical with 1, 2 and 3 threads and with
/// `parallel: false`. (It also catches faer's parallel kernels: with `Par::rayon(2)` in the
/// sparse solves, sphere2500's result differs in the last bits, as faer's parallel
/// matrix-vector products are not bit-identical across thread counts.)
#[test]
fn real_graphs_give_the_same_bits_whatever_the_thread_count() {
    let dir = match slam_testkit::dataset("g2o") {
        Ok(root) => root,
        Err(skip) => return eprintln!("{skip}"),
    };
    for name in [
        "g2o/2d/intel.g2o",
        "g2o/2d/M3500.g2o",
        "g2o/3d/sphere2500.g2o",
        "g2o/3d/parking-garage.g2o",
    ] {
        let mut g = read_g2o_file(dir.join(name), &ReadOptions::default()).expect("parses");
        initialize(&mut g, InitMode::File).expect("initial guess");
        for options in [OptimizerOptions::default(), OptimizerOptions::gtsam()] {
            let run = |threads: usize, parallel: bool| {
                let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
                pool.install(|| {
                    optimized_bits(&g, &OptimizerOptions { parallel, ..options.clone() })
                })
            };
            let serial = run(1, false);
            assert!(serial.len() > 100, "{name}: {} entries", serial.len());
            for (threads, parallel) in [(1, true), (2, true), (3, true), (2, false)] {
                let other = run(threads, parallel);
                assert_eq!(other.len(), serial.len(), "{name}");
                if let Some(i) = (0..serial.len()).find(|&i| other[i] != serial[i]) {
                    panic!(
                        "{name}, {threads} threads (parallel {parallel}): {} instead of {}",
                        other[i], serial[i]
                    );
                }
            }
        }
    }
}

/// With g2o's own `EdgeSE3` error (`Se3EdgeError::G2o`), pgo-core's cost is g2o's `χ²/2` on
/// every 3-D file (the fixture `fixtures/g2o_lm.json`, made by
/// `tools/reference-fixtures/pgo_g2o_all.py` with g2opy 2.3.0): at the file's vertices to a
/// relative 1e-12, and after LM equal to g2o's LM optimum to a relative 1e-6 or lower.
#[test]
fn g2o_error_gives_g2os_own_costs() {
    let dir = match slam_testkit::dataset("g2o") {
        Ok(root) => root,
        Err(skip) => return eprintln!("{skip}"),
    };
    let fx: Value = serde_json::from_str(include_str!("fixtures/g2o_lm.json")).expect("fixture");
    let files = fx["files"].as_array().expect("files");
    assert_eq!(files.len(), 5);
    for f in files {
        let name = f["file"].as_str().expect("name");
        let g = read_g2o_file(dir.join(name), &ReadOptions::default()).expect("parses");
        let mut p =
            Problem::from_g2o_with(&g, RobustKernel::none(), Se3EdgeError::G2o).expect("problem");
        // g2o with the file's quaternions normalised, as pgo-core reads them (the fixture
        // script's docs: g2opy itself does not normalise them).
        let f = &f["normalised"];
        assert_eq!(p.fixed.len(), f["fixed"].as_array().expect("fixed").len(), "{name}");
        let g2o_initial = f["chi2_initial"].as_f64().expect("initial") / 2.0;
        let g2o_final = f["chi2_final"].as_f64().expect("final") / 2.0;
        let initial = p.graph.cost(&p.values).expect("cost");
        let opt = Optimizer::new(OptimizerOptions {
            max_iterations: 300,
            relative_decrease_tolerance: 1e-10,
            ..Default::default()
        })
        .with_fixed(p.fixed.iter().copied());
        let r = opt.run(&p.graph, &mut p.values).expect("optimises");
        eprintln!(
            "{name}: initial {initial:.15e} (g2o {g2o_initial:.15e}), final {:.12e} in {} \
             iterations (converged {}); g2o {g2o_final:.12e} in {}",
            r.final_cost,
            r.iterations,
            r.converged(),
            f["iterations"]
        );
        assert!(
            (initial - g2o_initial).abs() <= 1e-12 * g2o_initial,
            "{name}: initial cost {initial} against g2o's {g2o_initial}"
        );
        assert!(
            r.final_cost <= g2o_final * (1.0 + 1e-6),
            "{name}: {} above g2o's {g2o_final}",
            r.final_cost
        );
    }
}
