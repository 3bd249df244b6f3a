//! `cargo xtask bench pgo`: the optimiser on every g2o file under `$SLAM_DATA/g2o`.
//!
//! One measurement run. For each file it re-runs itself as a child process (`--file PATH`) so
//! that the child's peak resident memory (`VmHWM`) belongs to that file alone; the child parses
//! the file, builds the problem, times `Optimizer::run` (Levenberg–Marquardt, default options,
//! the file's own initial guess or the odometry/spanning-tree guess; `peak_rss_mb` is read
//! here, so it covers reading, building and this run), then again as GTSAM's LM
//! (`gtsam_stopping`: `OptimizerOptions::gtsam()`, GTSAM's stopping rule and λ schedule, as
//! `pgo_gtsam.py` runs GTSAM), then SE-Sync's certified solve (`sesync`: its optimum, the certificate and
//! the time; `null` for graphs with landmarks), and prints one JSON line.
//! With `--json` the parent prints `{"files": [...]}` as its last line.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use pgo_core::g2o::{ReadOptions, complete_initial_guess, read_g2o_file};
use pgo_core::sesync::{self, SeSyncOptions, SeSyncProblem};
use pgo_core::{Optimizer, OptimizerOptions, Problem};
use slam_core::graph::RobustKernel;

fn data_dir() -> PathBuf {
    match std::env::var_os("SLAM_DATA") {
        Some(d) => PathBuf::from(d),
        None => Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/datasets"),
    }
}

fn peak_rss_mb() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmHWM:"))
                .and_then(|l| l.split_whitespace().nth(1).and_then(|kb| kb.parse::<f64>().ok()))
        })
        .map_or(f64::NAN, |kb| kb / 1024.0)
}

fn guess_name(g: &pgo_core::g2o::InitialGuess) -> &'static str {
    if g.poses_from_spanning_tree > 0 {
        "spanning-tree"
    } else if g.poses_from_odometry > 0 {
        "odometry-chain"
    } else {
        "file"
    }
}

/// GTSAM's LM (`OptimizerOptions::gtsam`: its stopping rule, 1e-5 relative and absolute
/// decrease, and its λ schedule), as `pgo_gtsam.py` runs GTSAM: the side-by-side speed
/// comparison runs the same algorithm in both.
fn gtsam_stopping() -> OptimizerOptions {
    OptimizerOptions::gtsam()
}

fn run_file(path: &Path) -> Result<String, String> {
    let mut g = read_g2o_file(path, &ReadOptions::default()).map_err(|e| e.to_string())?;
    let guess = complete_initial_guess(&mut g).map_err(|e| e.to_string())?;
    let problem = Problem::from_g2o(&g, RobustKernel::none()).map_err(|e| e.to_string())?;
    let run = |options: OptimizerOptions| -> Result<(pgo_core::Report, f64), String> {
        let mut values = problem.values.clone();
        let optimizer = Optimizer::new(options).with_fixed(problem.fixed.iter().copied());
        let start = Instant::now();
        let report = optimizer.run(&problem.graph, &mut values).map_err(|e| e.to_string())?;
        Ok((report, start.elapsed().as_secs_f64()))
    };
    let (report, optimize_s) = run(OptimizerOptions::default())?;
    // The peak of reading, building and the default optimisation, before the other runs.
    let peak_rss_mb = peak_rss_mb();
    let (same_rule, same_rule_s) = run(gtsam_stopping())?;
    let sesync = match SeSyncProblem::from_g2o(&g) {
        Ok(p) => {
            let start = Instant::now();
            let s = sesync::solve(&p, &SeSyncOptions::default()).map_err(|e| e.to_string())?;
            format!(
                "{{\"cost\": {:e}, \"certified\": {}, \"lambda_min\": {:e}, \"tolerance\": {:e}, \
                 \"solve_s\": {:.6}}}",
                s.cost,
                s.certificate.certified,
                s.certificate.lambda_min,
                s.certificate.tolerance,
                start.elapsed().as_secs_f64()
            )
        }
        Err(_) => "null".to_owned(),
    };
    let name = path.file_stem().and_then(|s| s.to_str()).unwrap_or("?");
    Ok(format!(
        "{{\"file\": \"{name}\", \"vertices\": {}, \"edges\": {}, \"initial_guess\": \"{}\", \
         \"initial_cost\": {:e}, \"final_cost\": {:e}, \"iterations\": {}, \"converged\": {}, \
         \"optimize_s\": {optimize_s:.6}, \"analysis_s\": {:.6}, \"gtsam_stopping\": \
         {{\"final_cost\": {:e}, \"iterations\": {}, \"optimize_s\": {same_rule_s:.6}, \
         \"analysis_s\": {:.6}}}, \"sesync\": {sesync}, \"peak_rss_mb\": {:.1}}}",
        g.vertices.len(),
        g.edges.len(),
        guess_name(&guess),
        report.initial_cost,
        report.final_cost,
        report.iterations,
        report.converged(),
        report.analysis_s,
        same_rule.final_cost,
        same_rule.iterations,
        same_rule.analysis_s,
        peak_rss_mb
    ))
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if let Some(i) = args.iter().position(|a| a == "--file") {
        match args.get(i + 1).map(|p| run_file(Path::new(p))) {
            Some(Ok(line)) => println!("{line}"),
            Some(Err(e)) => {
                eprintln!("pgo bench: {e}");
                std::process::exit(1);
            }
            None => std::process::exit(2),
        }
        return;
    }
    let json = args.iter().any(|a| a == "--json");
    let root = data_dir().join("g2o");
    let mut files: Vec<PathBuf> = ["2d", "3d"]
        .iter()
        .flat_map(|d| std::fs::read_dir(root.join(d)).into_iter().flatten())
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "g2o"))
        .collect();
    files.sort();
    if files.is_empty() {
        eprintln!("pgo bench: no g2o files under {}", root.display());
        std::process::exit(1);
    }
    let me = std::env::current_exe().expect("own path");
    let mut lines = Vec::new();
    for f in &files {
        let out = Command::new(&me).arg("--file").arg(f).output().expect("child runs");
        if !out.status.success() {
            eprintln!("pgo bench: {}: {}", f.display(), String::from_utf8_lossy(&out.stderr));
            std::process::exit(1);
        }
        let line = String::from_utf8_lossy(&out.stdout).trim().to_owned();
        if !json {
            eprintln!("{line}");
        }
        lines.push(line);
    }
    println!("{{\"bench\": \"pgo\", \"files\": [{}]}}", lines.join(", "));
}
