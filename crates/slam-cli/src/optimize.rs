//! `slam optimize`: a g2o pose graph through pgo-core.

use std::time::Instant;

use anyhow::{Context, Result};
use pgo_core::g2o::{
    G2oGraph, QuaternionSemantics, ReadOptions, Vertex, read_g2o_file, write_g2o_file,
};
use pgo_core::init::{InitMode as PgoInit, initialize};
use pgo_core::sesync::{self, SeSyncOptions, SeSyncProblem};
use pgo_core::{Marginals, Method, Optimizer, OptimizerOptions, Problem, Se3EdgeError};
use serde_json::json;
use slam_core::{LieGroup, Se2, Se3};

use crate::cli::{G2oSemantics, InitMode, OptimizeArgs, Preset, Se3Error, SolverKind};

/// Runs the command; returns the JSON report.
pub(crate) fn run(args: &OptimizeArgs) -> Result<serde_json::Value> {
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
    let certificate = if args.certify { Some(certify(&mut graph)?) } else { None };
    let se3_error = match args.se3_error {
        Se3Error::Log => Se3EdgeError::Log,
        Se3Error::G2o => Se3EdgeError::G2o,
    };
    let mut problem = Problem::from_g2o_with(&graph, args.robust, se3_error)
        .with_context(|| format!("building the problem of {}", args.input.display()))?;
    let optimizer = Optimizer::new(OptimizerOptions {
        method: match args.solver {
            SolverKind::Lm => Method::LevenbergMarquardt,
            SolverKind::Gn => Method::GaussNewton,
            SolverKind::Dogleg => Method::Dogleg,
        },
        max_iterations: args.max_iters,
        ..match args.preset {
            Preset::PgoCore => OptimizerOptions::default(),
            Preset::Gtsam => OptimizerOptions::gtsam(),
        }
    })
    .with_fixed(problem.fixed.iter().copied());
    let start = Instant::now();
    // With --marginals, the optimiser computes them at the solution, reusing its structure,
    // symbolic factorisation and (when taken there) its last linearisation.
    let (report, marginals) = match &args.marginals {
        Some(_) => {
            let (report, marginals) = optimizer
                .run_with_marginals(&problem.graph, &mut problem.values, None)
                .context("optimising with marginal covariances")?;
            (report, Some(marginals))
        }
        None => (optimizer.run(&problem.graph, &mut problem.values)?, None),
    };
    let marginals_s = marginals.as_ref().map(|m| m.timing().total_s());
    let optimize_s = start.elapsed().as_secs_f64() - marginals_s.unwrap_or(0.0);
    if let (Some(path), Some(marginals)) = (&args.marginals, &marginals) {
        write_marginals(marginals, &problem, &graph, path)?;
    }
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
        "certified": certificate.as_ref().map(|c| c.certified),
        "sesync_cost": certificate.as_ref().map(|c| c.cost),
        "lambda_min": certificate.as_ref().map(|c| c.lambda_min),
        "certificate_tolerance": certificate.as_ref().map(|c| c.tolerance),
        "sesync_s": certificate.as_ref().map(|c| c.seconds),
        "marginals_s": marginals_s,
        "init": format!("{:?}", args.init).to_lowercase(),
        "solver": format!("{:?}", args.solver).to_lowercase(),
        "preset": match args.preset {
            Preset::PgoCore => "pgo-core",
            Preset::Gtsam => "gtsam",
        },
        "robust": args.robust.to_string(),
        "se3_error": match args.se3_error {
            Se3Error::Log => "log",
            Se3Error::G2o => "g2o",
        },
        "fixed": problem.fixed.len(),
        "pd_repairs": graph.pd_repairs,
        "poses_from_file": guess.poses_from_file,
        "poses_from_odometry": guess.poses_from_odometry,
        "poses_from_spanning_tree": guess.poses_from_spanning_tree,
    }))
}

/// What `--certify` reports.
struct Certified {
    cost: f64,
    certified: bool,
    lambda_min: f64,
    tolerance: f64,
    seconds: f64,
}

/// Solves SE-Sync's problem on `graph`, certifies it, and replaces the pose vertices by the
/// solution (anchored at the gauge pose's current value), so that the geodesic optimisation
/// starts from it.
fn certify(graph: &mut G2oGraph) -> Result<Certified> {
    let start = Instant::now();
    let problem = SeSyncProblem::from_g2o(graph).context("SE-Sync problem")?;
    let solution = sesync::solve(&problem, &SeSyncOptions::default()).context("SE-Sync")?;
    let seconds = start.elapsed().as_secs_f64();
    let ids = problem.pose_ids();
    let anchor = ids[0];
    if let Some(poses) = solution.poses_3d() {
        let base =
            graph.vertex(anchor).and_then(Vertex::as_se3).copied().unwrap_or(Se3::identity());
        for (id, p) in ids.iter().zip(poses) {
            graph.set_vertex(*id, Vertex::Se3(base.compose(&p)));
        }
    } else if let Some(poses) = solution.poses_2d() {
        let base =
            graph.vertex(anchor).and_then(Vertex::as_se2).copied().unwrap_or(Se2::identity());
        for (id, p) in ids.iter().zip(poses) {
            graph.set_vertex(*id, Vertex::Se2(base.compose(&p)));
        }
    }
    let c = &solution.certificate;
    eprintln!(
        "slam optimize: SE-Sync cost {:.9e}, certified {} (λ_min {:.3e}, η {:.3e}) in {:.3} s",
        solution.cost, c.certified, c.lambda_min, c.tolerance, seconds
    );
    Ok(Certified {
        cost: solution.cost,
        certified: c.certified,
        lambda_min: c.lambda_min,
        tolerance: c.tolerance,
        seconds,
    })
}

/// Writes the marginal covariances of every free variable of `problem` to `path` as JSON.
fn write_marginals(
    marginals: &Marginals,
    problem: &Problem,
    graph: &G2oGraph,
    path: &std::path::Path,
) -> Result<()> {
    let entries: Vec<serde_json::Value> = marginals
        .iter()
        .map(|(key, cov)| {
            let kind = match graph.vertex(key.index()) {
                Some(Vertex::Se2(_)) if key.symbol() == b'x' => "SE2",
                Some(Vertex::Se3(_)) if key.symbol() == b'x' => "SE3",
                _ => "XY",
            };
            let rows: Vec<Vec<f64>> =
                (0..cov.nrows()).map(|r| cov.row(r).iter().copied().collect()).collect();
            json!({ "id": key.index(), "kind": kind, "covariance": rows })
        })
        .collect();
    let doc = json!({
        "tangent_order": {"SE2": "[vx, vy, omega]", "SE3": "[omega; v]", "XY": "[x, y]"},
        "fixed": problem.fixed.iter().map(|k| k.index()).collect::<Vec<_>>(),
        "marginals": entries,
    });
    std::fs::write(path, serde_json::to_string_pretty(&doc)? + "\n")
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}
