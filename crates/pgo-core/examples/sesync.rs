//! Solves a g2o pose graph with SE-Sync's objective and prints the certificate.
//!
//! ```text
//! cargo run --release -p pgo-core --example sesync -- path/to/graph.g2o
//! ```

use std::process::ExitCode;

use pgo_core::g2o::{ReadOptions, complete_initial_guess, read_g2o_file};
use pgo_core::sesync::{SeSyncOptions, SeSyncProblem, solve};

fn main() -> ExitCode {
    let Some(path) = std::env::args().nth(1) else {
        eprintln!("usage: sesync FILE.g2o");
        return ExitCode::from(2);
    };
    match run(&path) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("sesync: {e}");
            ExitCode::FAILURE
        }
    }
}

fn run(path: &str) -> Result<(), Box<dyn std::error::Error>> {
    let mut g = read_g2o_file(std::path::Path::new(path), &ReadOptions::default())?;
    complete_initial_guess(&mut g)?;
    let problem = SeSyncProblem::from_g2o(&g)?;
    let start = std::time::Instant::now();
    let s = solve(&problem, &SeSyncOptions::default())?;
    let c = &s.certificate;
    println!(
        "{path}: F {:.6e} (chordal {:.6e}) in {} iterations; certified {} \
         λ_min {:.3e} (η {:.3e}, LOBPCG {} iterations, converged {}); {:.3} s",
        s.cost,
        s.initial_cost,
        s.iterations,
        c.certified,
        c.lambda_min,
        c.tolerance,
        c.eigen_iterations,
        c.eigen_converged,
        start.elapsed().as_secs_f64()
    );
    Ok(())
}
