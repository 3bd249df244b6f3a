//! `slam optimize`: a g2o pose graph through pgo-core.

use std::time::Instant;

use anyhow::{Context, Result};
use pgo_core::g2o::{QuaternionSemantics, ReadOptions, read_g2o_file, write_g2o_file};
use pgo_core::init::{InitMode as PgoInit, initialize};
use pgo_core::{Method, Optimizer, OptimizerOptions, Problem};
use serde_json::json;

use crate::NotAvailable;
use crate::cli::{G2oSemantics, InitMode, OptimizeArgs, SolverKind};

/// Runs the command; returns the JSON report.
pub(crate) fn run(args: &OptimizeArgs) -> Result<serde_json::Value> {
    if args.certify {
        return Err(
            NotAvailable { capability: "SE-Sync certification (pgo-core)", issue: 4 }.into()
        );
    }
    let options = ReadOptions {
        quaternion_semantics: match args.g2o_semantics {
            G2oSemantics::Gtsam => QuaternionSemantics::Gtsam,
            G2oSemantics::G2o => QuaternionSemantics::G2o,
        },
        repair_non_pd: args.repair_information,
    };
    let mut graph = read_g2o_file(&args.input, &options)?;
    let guess = initialize(
        &mut graph,
        match args.init {
            InitMode::File => PgoInit::File,
            InitMode::Odometry => PgoInit::Odometry,
            InitMode::Chordal => PgoInit::Chordal,
        },
    )
    .with_context(|| format!("initial guess for {}", args.input.display()))?;
    let mut problem = Problem::from_g2o(&graph, args.robust)
        .with_context(|| format!("building the problem of {}", args.input.display()))?;
    let optimizer = Optimizer::new(OptimizerOptions {
        method: match args.solver {
            SolverKind::Lm => Method::LevenbergMarquardt,
            SolverKind::Gn => Method::GaussNewton,
            SolverKind::Dogleg => Method::Dogleg,
        },
        max_iterations: args.max_iters,
        ..OptimizerOptions::default()
    })
    .with_fixed(problem.fixed.iter().copied());
    let start = Instant::now();
    let report = optimizer.run(&problem.graph, &mut problem.values)?;
    let optimize_s = start.elapsed().as_secs_f64();
    if let Some(out) = &args.out {
        problem.store_into(&mut graph)?;
        write_g2o_file(&graph, out).with_context(|| format!("writing {}", out.display()))?;
    }
    eprintln!(
        "slam optimize: {} poses, {} landmarks, {} edges: cost {:.6e} -> {:.9e} in {} iterations \
         ({:?}, {:.3} s)",
        graph.n_poses(),
        graph.n_landmarks(),
        graph.edges.len(),
        report.initial_cost,
        report.final_cost,
        report.iterations,
        report.termination,
        optimize_s
    );
    Ok(json!({
        "vertices": graph.n_poses(),
        "edges": graph.edges.len(),
        "landmarks": graph.n_landmarks(),
        "initial_cost": report.initial_cost,
        "final_cost": report.final_cost,
        "chi2": report.final_chi2(),
        "iterations": report.iterations,
        "optimize_s": optimize_s,
        "converged": report.converged(),
        "termination": format!("{:?}", report.termination),
        "certified": null,
        "init": format!("{:?}", args.init).to_lowercase(),
        "solver": format!("{:?}", args.solver).to_lowercase(),
        "robust": args.robust.to_string(),
        "fixed": problem.fixed.len(),
        "pd_repairs": graph.pd_repairs,
        "poses_from_file": guess.poses_from_file,
        "poses_from_odometry": guess.poses_from_odometry,
        "poses_from_spanning_tree": guess.poses_from_spanning_tree,
    }))
}
