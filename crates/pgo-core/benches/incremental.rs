//! `cargo xtask bench pgo-incremental`: the incremental optimiser on the 2-D g2o files under
//! `$SLAM_DATA/g2o/2d` replayed in arrival order, as `tools/isam2-reference/isam2_incremental.py`
//! replays them through GTSAM's iSAM2: a prior on pose 0 (σ = [1e-3, 1e-3, 1e-4]); pose `i`
//! arrives with every edge whose newer pose is `i` (file order among them), its guess the
//! previous pose's estimate composed with the file's relative initial pose; one update per
//! pose. Prints one JSON line per file: the total and per-update times (median, p99, max), the
//! final cost at the incremental estimate, the cost after a final batch LM started from it,
//! and batch LM's from the file's initial guess (the three costs on the same graph).
//! With `--json` the last line is `{"files": [...]}`.

use std::path::{Path, PathBuf};
use std::time::Instant;

use pgo_core::g2o::{ReadOptions, complete_initial_guess, read_g2o_file};
use pgo_core::{
    IncrementalOptimizer, IncrementalOptions, Optimizer, OptimizerOptions, PriorFactor, Problem,
};
use slam_core::graph::{FactorGraph, Key, NoiseModel, RobustKernel, Values};
use slam_core::{LieGroup, Se2};

fn data_dir() -> PathBuf {
    match std::env::var_os("SLAM_DATA") {
        Some(d) => PathBuf::from(d),
        None => Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/datasets"),
    }
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let i = ((sorted.len() - 1) as f64 * p).round() as usize;
    sorted[i]
}

fn pose(values: &Values, id: u32) -> Result<Se2, String> {
    values.get(Key::<Se2>::new(b'x', id)).copied().map_err(|e| e.to_string())
}

fn run_file(path: &Path) -> Result<String, String> {
    let mut g = read_g2o_file(path, &ReadOptions::default()).map_err(|e| e.to_string())?;
    complete_initial_guess(&mut g).map_err(|e| e.to_string())?;
    let problem = Problem::from_g2o(&g, RobustKernel::none()).map_err(|e| e.to_string())?;
    let init = problem.values;
    let ids: Vec<u32> = g.pose_ids().into_iter().collect();
    let first = *ids.first().ok_or("no poses")?;
    // Factors by arrival: the newest pose each names.
    let mut factors: Vec<(u32, Box<dyn slam_core::Factor>)> = problem
        .graph
        .into_factors()
        .into_iter()
        .map(|f| (f.keys().iter().map(|k| k.index()).max().unwrap_or(0), f))
        .collect();
    factors.sort_by_key(|(arrival, _)| *arrival);
    let prior_noise = NoiseModel::from_sigmas(&[1e-3, 1e-3, 1e-4]).map_err(|e| e.to_string())?;
    let prior = PriorFactor::new(Key::<Se2>::new(b'x', first), pose(&init, first)?, prior_noise)
        .map_err(|e| e.to_string())?;
    let mut graph = FactorGraph::new();
    graph.add(prior);
    let mut guesses = Values::new();
    let mut inc = IncrementalOptimizer::new(IncrementalOptions::default());
    let mut per_update = Vec::with_capacity(ids.len());
    let mut next = factors.into_iter().peekable();
    let start = Instant::now();
    let mut previous: Option<u32> = None;
    let mut totals = [0usize; 4];
    for &id in &ids {
        let clock = Instant::now();
        let guess = match previous {
            None => pose(&init, id)?,
            Some(p) => {
                let est =
                    inc.estimate_of(Key::<Se2>::new(b'x', p).into()).map_err(|e| e.to_string())?;
                let est = *est.as_any().downcast_ref::<Se2>().ok_or("not an Se2 pose")?;
                est.compose(&pose(&init, p)?.between(&pose(&init, id)?))
            }
        };
        guesses.insert(Key::<Se2>::new(b'x', id), guess).map_err(|e| e.to_string())?;
        while let Some((arrival, _)) = next.peek() {
            if *arrival > id {
                break;
            }
            let (_, f) = next.next().ok_or("no factor")?;
            graph.add_boxed(f);
        }
        let r = inc.update(&graph, &guesses).map_err(|e| e.to_string())?;
        totals[0] += r.eliminated_variables;
        totals[1] += r.relinearized_variables;
        totals[2] += r.solved_variables;
        totals[3] += r.linearized_factors;
        per_update.push(clock.elapsed().as_secs_f64());
        previous = Some(id);
    }
    let total_s = start.elapsed().as_secs_f64();
    let mut estimate = inc.estimate();
    let final_cost = graph.cost(&estimate).map_err(|e| e.to_string())?;
    let clock = Instant::now();
    let polish = Optimizer::new(OptimizerOptions::default())
        .run(&graph, &mut estimate)
        .map_err(|e| e.to_string())?;
    let polish_s = clock.elapsed().as_secs_f64();
    let mut batch_values = init.clone();
    let batch = Optimizer::new(OptimizerOptions::default())
        .run(&graph, &mut batch_values)
        .map_err(|e| e.to_string())?;
    per_update.sort_by(f64::total_cmp);
    let name = path.file_stem().and_then(|s| s.to_str()).unwrap_or("?");
    Ok(format!(
        "{{\"file\": \"{name}\", \"poses\": {}, \"factors\": {}, \"total_s\": {total_s:.6}, \
         \"per_update_ms\": {{\"p50\": {:.4}, \"p99\": {:.4}, \"max\": {:.4}}}, \
         \"eliminated\": {}, \"relinearized\": {}, \"solved\": {}, \"linearized\": {}, \
         \"factor_nnz\": {}, \"final_cost\": {final_cost:.9e}, \"after_batch_cost\": {:.9e}, \
         \"after_batch_s\": {polish_s:.6}, \"after_batch_iterations\": {}, \
         \"batch_lm_cost\": {:.9e}}}",
        ids.len(),
        graph.len(),
        1e3 * percentile(&per_update, 0.5),
        1e3 * percentile(&per_update, 0.99),
        1e3 * percentile(&per_update, 1.0),
        totals[0],
        totals[1],
        totals[2],
        totals[3],
        inc.factor_nnz(),
        polish.final_cost,
        polish.iterations,
        batch.final_cost
    ))
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let json = args.iter().any(|a| a == "--json");
    let mut dir = data_dir();
    dir.push("g2o/2d");
    let mut files: Vec<PathBuf> = match std::fs::read_dir(&dir) {
        Ok(entries) => entries
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|e| e == "g2o"))
            .collect(),
        Err(e) => {
            eprintln!("pgo-incremental bench: {}: {e}", dir.display());
            std::process::exit(1);
        }
    };
    files.sort();
    if let Some(i) = args.iter().position(|a| a == "--only") {
        let want: Vec<&str> =
            args[i + 1..].iter().take_while(|a| !a.starts_with("--")).map(String::as_str).collect();
        files.retain(|p| p.file_stem().and_then(|s| s.to_str()).is_some_and(|s| want.contains(&s)));
    }
    let mut lines = Vec::new();
    for f in &files {
        match run_file(f) {
            Ok(line) => {
                println!("{line}");
                lines.push(line);
            }
            Err(e) => {
                eprintln!("pgo-incremental bench: {}: {e}", f.display());
                std::process::exit(1);
            }
        }
    }
    if json {
        println!("{{\"files\": [{}]}}", lines.join(", "));
    }
}
