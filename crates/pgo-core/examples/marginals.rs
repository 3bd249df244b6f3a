//! Optimises a g2o file with the default Levenberg–Marquardt options, then times the marginal
//! covariances of every free variable (block-diagonal `H⁻¹` at the optimum, by selected
//! inversion of the sparse Cholesky factor) against one numeric factorisation of the same
//! Hessian (as an optimiser iteration runs it), each the median of five runs; prints both,
//! their ratio, and where the time of the whole call went (linearisation and structure
//! analysis, symbolic and numeric factorisation, selected inversion, extraction).
//!
//! ```text
//! cargo run --release -p pgo-core --example marginals -- path/to/graph.g2o
//! ```

use std::process::ExitCode;

use pgo_core::g2o::{ReadOptions, complete_initial_guess, read_g2o_file};
use pgo_core::solver::{MarginalsTiming, factorization_seconds, marginal_covariances};
use pgo_core::{Optimizer, OptimizerOptions, Problem};
use slam_core::graph::RobustKernel;

/// Timed runs; the medians are reported.
const RUNS: usize = 5;

fn main() -> ExitCode {
    let Some(path) = std::env::args().nth(1) else {
        eprintln!("usage: marginals FILE.g2o");
        return ExitCode::from(2);
    };
    match run(&path) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("marginals: {e}");
            ExitCode::FAILURE
        }
    }
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn run(path: &str) -> Result<(), Box<dyn std::error::Error>> {
    let mut g = read_g2o_file(std::path::Path::new(path), &ReadOptions::default())?;
    complete_initial_guess(&mut g)?;
    let mut problem = Problem::from_g2o(&g, RobustKernel::none())?;
    let optimizer =
        Optimizer::new(OptimizerOptions::default()).with_fixed(problem.fixed.iter().copied());
    let initial = problem.values.clone();
    let report = optimizer.run(&problem.graph, &mut problem.values)?;
    println!(
        "{path}: optimised in {} iterations ({:?}), cost {:.9e}; dimension {}, nnz(H) {}, nnz(L) {}",
        report.iterations,
        report.termination,
        report.final_cost,
        report.dimension,
        report.hessian_nnz,
        report.factor_nnz
    );
    // Rounds of: one numeric factorisation of the same Hessian (as an optimiser iteration
    // runs it, on warm buffers), then all marginals; interleaved so that both see the same
    // machine load.
    let mut factorizations = Vec::with_capacity(RUNS);
    let mut timings: Vec<MarginalsTiming> = Vec::with_capacity(RUNS);
    let mut totals = Vec::with_capacity(RUNS);
    let mut after = Vec::with_capacity(RUNS);
    let mut after_linearized = 0;
    let mut difference = 0.0f64;
    let mut blocks = 0;
    let mut largest = 0.0f64;
    for _ in 0..RUNS {
        factorizations.extend(factorization_seconds(
            &problem.graph,
            &problem.values,
            &problem.fixed,
            1,
        )?);
        let start = std::time::Instant::now();
        let m = marginal_covariances(&problem.graph, &problem.values, &problem.fixed, None)?;
        totals.push(start.elapsed().as_secs_f64());
        timings.push(m.timing());
        blocks = m.len();
        // The same marginals at the end of an optimisation from the file's initial guess,
        // reusing the optimiser's structure, symbolic factorisation and last linearisation.
        let mut values = initial.clone();
        let (_, reused) = optimizer.run_with_marginals(&problem.graph, &mut values, None)?;
        after.push(reused.timing().total_s());
        after_linearized += usize::from(reused.timing().linearization_s > 0.0);
        for (key, c) in m.iter() {
            let r = reused.covariance(key).ok_or("a block is missing")?;
            difference = difference.max((c - r).amax() / c.amax());
        }
        largest = m.iter().map(|(_, c)| c.trace()).fold(0.0, f64::max);
    }
    let factorization = median(factorizations);
    let phase = |f: fn(&MarginalsTiming) -> f64| median(timings.iter().map(f).collect());
    // The marginals proper: from the factor to the blocks.
    let from_factor = phase(|t| t.inversion_s + t.extraction_s);
    let total = median(totals);
    println!("{blocks} covariance blocks; largest trace {largest:.6e}");
    println!(
        "marginals, median of {RUNS}: linearisation + structure analysis {:.3} ms, symbolic \
         factorisation {:.3} ms, numeric factorisation {:.3} ms, selected inversion {:.3} ms, \
         extraction {:.3} ms",
        1e3 * phase(|t| t.linearization_s),
        1e3 * phase(|t| t.symbolic_s),
        1e3 * phase(|t| t.factorization_s),
        1e3 * phase(|t| t.inversion_s),
        1e3 * phase(|t| t.extraction_s),
    );
    println!("one numeric factorisation (median of {RUNS}):      {:.3} ms", 1e3 * factorization);
    println!(
        "all marginals from the factor (inversion + extraction): {:.3} ms = {:.2} × factorisation",
        1e3 * from_factor,
        from_factor / factorization
    );
    println!(
        "all marginals, whole call:                       {:.3} ms = {:.2} × factorisation",
        1e3 * total,
        total / factorization
    );
    let after = median(after);
    println!(
        "all marginals after Optimizer::run_with_marginals (factorisation + inversion + \
         extraction{}): {:.3} ms = {:.2} × factorisation; largest relative difference from the \
         whole call {difference:.1e}",
        if after_linearized > 0 { ", one more linearisation" } else { "" },
        1e3 * after,
        after / factorization
    );
    Ok(())
}
