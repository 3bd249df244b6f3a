//! `slam sim`: write a simulated dataset with slam-sim (architecture.md §7).

use std::time::Instant;

use anyhow::{Context, Result};
use serde_json::{Value, json};
use slam_sim::{Scenario, SimConfig, Simulation};

use crate::cli::SimArgs;

/// Simulates the scenario and writes the folder; the JSON has the §7 keys plus the wall time.
pub(crate) fn run(args: &SimArgs) -> Result<Value> {
    let scenario: Scenario = args.scenario.parse()?;
    let config = SimConfig { duration_s: args.duration_s, ..SimConfig::new(scenario, args.seed) };
    let started = Instant::now();
    let sim = Simulation::new(config)?;
    let summary = sim
        .write_to(&args.out)
        .with_context(|| format!("simulating `{scenario}` into {}", args.out.display()))?;
    Ok(json!({
        "scenario": scenario.name(),
        "seed": args.seed,
        "out": args.out.display().to_string(),
        "scans": summary.scans,
        "beams": summary.beams,
        "imu_samples": summary.imu_samples,
        "odometry_samples": summary.odometry_samples,
        "detections": summary.detections,
        "duration_s": summary.duration_s,
        "wall_s": started.elapsed().as_secs_f64(),
    }))
}
