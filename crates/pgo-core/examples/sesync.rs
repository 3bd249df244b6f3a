//! Solves a pose graph with SE-Sync's objective and prints the certificate and the staircase.
//!
//! ```text
//! cargo run --release -p pgo-core --example sesync -- path/to/graph.g2o
//!     [--init chordal|odometry|file|random:SEED] [--max-rank-increase K] [--tolerance REL]
//! cargo run --release -p pgo-core --example sesync -- ring:D:N:NOISE:SEED [options]
//! ```
//!
//! `--init file` starts from the rotations of the file's vertices (after
//! `complete_initial_guess`). `ring:D:N:NOISE:SEED` generates a `D`-dimensional (2 or 3) ring
//! of `N` poses with odometry and chords to the third neighbour, each measurement perturbed by
//! a twist uniform in `±NOISE` per component (the generator of `tests/sesync.rs`).

use std::process::ExitCode;

use nalgebra::{DMatrix, DVector, Vector3, Vector6};
use pgo_core::g2o::{G2oGraph, ReadOptions, Vertex, complete_initial_guess, read_g2o_file};
use pgo_core::sesync::{Initialization, SeSyncEdge, SeSyncOptions, SeSyncProblem, solve};
use rand::Rng;
use slam_core::{LieGroup, Se2, Se3, So3};

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let Some(path) = args.first() else {
        eprintln!(
            "usage: sesync FILE.g2o|ring:D:N:NOISE:SEED [--init chordal|odometry|file|random:SEED] \
             [--max-rank-increase K] [--tolerance REL]"
        );
        return ExitCode::from(2);
    };
    match run(path, &args[1..]) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("sesync: {e}");
            ExitCode::FAILURE
        }
    }
}

fn run(path: &str, flags: &[String]) -> Result<(), Box<dyn std::error::Error>> {
    let mut options = SeSyncOptions::default();
    let mut init = "chordal".to_owned();
    let mut it = flags.iter();
    while let Some(flag) = it.next() {
        let value = it.next().ok_or_else(|| format!("{flag} needs a value"))?;
        match flag.as_str() {
            "--init" => init = value.clone(),
            "--max-rank-increase" => options.max_rank_increase = value.parse()?,
            "--tolerance" => options.tolerance = value.parse()?,
            _ => return Err(format!("unknown flag {flag}").into()),
        }
    }
    let (problem, file_rotations) = if let Some(spec) = path.strip_prefix("ring:") {
        (ring(spec)?, None)
    } else {
        let mut g = read_g2o_file(std::path::Path::new(path), &ReadOptions::default())?;
        complete_initial_guess(&mut g)?;
        let problem = SeSyncProblem::from_g2o(&g)?;
        let rotations = file_rotations(&g, &problem);
        (problem, rotations)
    };
    options.initialization = match init.as_str() {
        "chordal" => Initialization::Chordal,
        "odometry" => Initialization::Odometry,
        "file" => Initialization::Rotations(
            file_rotations.ok_or("--init file needs a g2o file with vertex estimates")?,
        ),
        other => match other.strip_prefix("random:") {
            Some(seed) => Initialization::Random { seed: seed.parse()? },
            None => return Err(format!("unknown initialisation {other}").into()),
        },
    };
    let start = std::time::Instant::now();
    let s = solve(&problem, &options)?;
    let c = &s.certificate;
    println!(
        "{path} (init {init}): F {:.9e} (initial {:.6e}) in {} iterations; rank {}; certified {} \
         λ_min {:.3e} (η {:.3e}, LOBPCG {} iterations, converged {}); {:.3} s",
        s.cost,
        s.initial_cost,
        s.iterations,
        s.rank,
        c.certified,
        c.lambda_min,
        c.tolerance,
        c.eigen_iterations,
        c.eigen_converged,
        start.elapsed().as_secs_f64()
    );
    for l in &s.staircase {
        println!(
            "  rank {}: {} iterations, f {:.9e}, certified {}, λ_min {:.3e}{}",
            l.rank,
            l.iterations,
            l.cost,
            l.certified,
            l.lambda_min,
            match (l.escape_step, l.escape_cost) {
                (Some(a), Some(f)) => format!(", escape α {a:.3} to f {f:.6e}"),
                _ => String::new(),
            }
        );
    }
    if let (Some(value), Some(bound)) = (s.relaxation_value, s.lower_bound()) {
        println!(
            "  SDP relaxation value {value:.9e} (F − value {:.3e}; rigorous lower bound {bound:.9e})",
            s.cost - value
        );
    }
    Ok(())
}

/// The rotations of the file's vertices, in the problem's pose order.
fn file_rotations(g: &G2oGraph, problem: &SeSyncProblem) -> Option<Vec<DMatrix<f64>>> {
    problem
        .pose_ids()
        .iter()
        .map(|&id| match g.vertices.get(&id)? {
            Vertex::Se2(x) => {
                Some(DMatrix::from_iterator(2, 2, x.rotation().matrix().iter().copied()))
            }
            Vertex::Se3(x) => {
                Some(DMatrix::from_iterator(3, 3, x.rotation().matrix().iter().copied()))
            }
            Vertex::PointXy(_) => None,
        })
        .collect()
}

/// `ring:D:N:NOISE:SEED` (module documentation).
fn ring(spec: &str) -> Result<SeSyncProblem, Box<dyn std::error::Error>> {
    let parts: Vec<&str> = spec.split(':').collect();
    let [d, n, noise, seed] = parts[..] else {
        return Err("expected ring:D:N:NOISE:SEED".into());
    };
    let (d, n, noise, seed): (usize, usize, f64, u64) =
        (d.parse()?, n.parse()?, noise.parse()?, seed.parse()?);
    let mut r = slam_testkit::rng(seed);
    let mut edges = Vec::new();
    let tau = std::f64::consts::TAU;
    let mat = |m: &[f64], d: usize| DMatrix::from_column_slice(d, d, m);
    for i in 0..n {
        for j in [(i + 1) % n, (i + 3) % n] {
            let (ai, aj) = (tau * i as f64 / n as f64, tau * j as f64 / n as f64);
            let edge = if d == 2 {
                let pose = |a: f64| {
                    Se2::new(5.0 * a.cos(), 5.0 * a.sin(), a + std::f64::consts::FRAC_PI_2)
                };
                let w = Vector3::from_fn(|_, _| r.random_range(-noise..noise));
                let z = pose(ai).between(&pose(aj)).compose(&Se2::exp(&w));
                (mat(z.rotation().matrix().as_slice(), 2), z.translation().as_slice().to_vec())
            } else {
                let pose = |a: f64| {
                    Se3::new(
                        So3::rz(a) * So3::rx(0.3 * (3.0 * a).sin()),
                        Vector3::new(5.0 * a.cos(), 5.0 * a.sin(), (2.0 * a).sin()),
                    )
                };
                let w = Vector6::from_fn(|_, _| r.random_range(-noise..noise));
                let z = pose(ai).between(&pose(aj)).compose(&Se3::exp(&w));
                (mat(z.rotation().matrix().as_slice(), 3), z.translation().as_slice().to_vec())
            };
            edges.push(SeSyncEdge {
                i,
                j,
                rotation: edge.0,
                translation: DVector::from_vec(edge.1),
                kappa: 4.0,
                tau: 2.0,
            });
        }
    }
    Ok(SeSyncProblem::new(d, n, edges)?)
}
