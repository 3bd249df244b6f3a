//! Optimises a g2o file with the default Levenberg–Marquardt options and prints the
//! per-iteration log: cost, gradient norm, step norm, damping and rejected trials.
//!
//! ```text
//! cargo run --release -p pgo-core --example trace -- path/to/graph.g2o
//! ```

use std::process::ExitCode;

use pgo_core::g2o::{ReadOptions, complete_initial_guess, read_g2o_file};
use pgo_core::{Optimizer, OptimizerOptions, Problem};
use slam_core::graph::RobustKernel;

fn main() -> ExitCode {
    let Some(path) = std::env::args().nth(1) else {
        eprintln!("usage: trace FILE.g2o");
        return ExitCode::from(2);
    };
    match run(&path) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("trace: {e}");
            ExitCode::FAILURE
        }
    }
}

fn run(path: &str) -> Result<(), Box<dyn std::error::Error>> {
    let mut g = read_g2o_file(std::path::Path::new(path), &ReadOptions::default())?;
    complete_initial_guess(&mut g)?;
    let mut problem = Problem::from_g2o(&g, RobustKernel::none())?;
    let optimizer =
        Optimizer::new(OptimizerOptions::default()).with_fixed(problem.fixed.iter().copied());
    let start = std::time::Instant::now();
    let report = optimizer.run(&problem.graph, &mut problem.values)?;
    let seconds = start.elapsed().as_secs_f64();
    println!("iter  cost                 |g|inf      |step|      length  damping     rejected");
    println!("   0  {:<20.12e}", report.initial_cost);
    for (i, it) in report.log.iter().enumerate() {
        println!(
            "{:4}  {:<20.12e} {:<11.3e} {:<11.3e} {:<7.3} {:<11.3e} {}",
            i + 1,
            it.cost,
            it.gradient_norm,
            it.step_norm,
            it.step_length,
            it.damping,
            it.rejected
        );
    }
    println!(
        "{:?} after {} iterations in {seconds:.3} s (analysis {:.3} s); dimension {}, nnz(H) {}, nnz(L) {}",
        report.termination,
        report.iterations,
        report.analysis_s,
        report.dimension,
        report.hessian_nnz,
        report.factor_nnz
    );
    Ok(())
}
