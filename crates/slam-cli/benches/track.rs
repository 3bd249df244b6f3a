//! `cargo xtask bench track`: milliseconds per step of the GM-CBMeMBer on Vo et al.'s linear
//! scenario (the committed fixtures `tests/fixtures/tracking/vo2009_seed1_c10.json`, λ = 10, and
//! `vo2009_seed0_c30.json`, λ = 30; 100 steps each; predict + update + extraction, best of 5
//! passes; the particle filter with 1000/300 particles, best of 2). One measurement run; with `--json` the last line is one JSON object.

use std::hint::black_box;
use std::path::PathBuf;
use std::time::Instant;

use rfs_cbmember::{GmCbmember, GmConfig, LinearExample, SmcCbmember, SmcConfig};
use slam_core::Timestamp;
use slam_core::nalgebra::{SVector, Vector2};
use slam_datasets::tracking::{TrackingScenario, read_tracking_scenario};

fn scenario(name: &str) -> TrackingScenario {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/tracking").join(name);
    read_tracking_scenario(&path).expect("the committed fixture reads")
}

fn example(sc: &TrackingScenario) -> LinearExample {
    let d = &sc.birth.cov_diag;
    LinearExample {
        dt_s: 1.0,
        sigma_v_m_s2: sc.sigma_v,
        sigma_z_m: sc.sigma_z,
        p_d: sc.p_d,
        p_s: sc.p_s,
        clutter_rate: sc.clutter_rate,
        region_m: sc.region,
        birth_existence: sc.birth.weight,
        birth_means: sc.birth.means.iter().map(|m| [m[0], m[1], m[2], m[3]]).collect(),
        birth_cov_diag: [d[0], d[1], d[2], d[3]],
    }
}

/// Best wall time per step (ms) of the GM filter over the whole scenario.
fn gm_ms_per_step(sc: &TrackingScenario) -> f64 {
    let ex = example(sc);
    let scans: Vec<Vec<SVector<f64, 2>>> = (1..=sc.steps)
        .map(|k| sc.measurements[k].iter().map(|m| Vector2::new(m.z[0], m.z[1])).collect())
        .collect();
    let mut best = f64::INFINITY;
    for _ in 0..5 {
        let mut f =
            GmCbmember::<4, 2, _>::new(ex.models(), GmConfig::default(), Timestamp::from_nanos(0))
                .expect("valid configuration");
        let start = Instant::now();
        for z in &scans {
            f.step(1.0, z).expect("valid scan");
            black_box(f.estimates());
        }
        best = best.min(start.elapsed().as_secs_f64());
    }
    best * 1e3 / sc.steps as f64
}

/// Best wall time per step (ms) of the particle filter (toolbox's 1000/300 particles, seed 0)
/// over the whole scenario, best of 2 passes.
fn smc_ms_per_step(sc: &TrackingScenario) -> f64 {
    let ex = example(sc);
    let scans: Vec<Vec<SVector<f64, 2>>> = (1..=sc.steps)
        .map(|k| sc.measurements[k].iter().map(|m| Vector2::new(m.z[0], m.z[1])).collect())
        .collect();
    let mut best = f64::INFINITY;
    for _ in 0..2 {
        let mut f = SmcCbmember::<4, 2, _>::new(
            ex.models(),
            SmcConfig::default(),
            Timestamp::from_nanos(0),
        )
        .expect("valid configuration");
        let start = Instant::now();
        for z in &scans {
            f.step(1.0, z).expect("valid scan");
            black_box(f.estimates());
        }
        best = best.min(start.elapsed().as_secs_f64());
    }
    best * 1e3 / sc.steps as f64
}

fn main() {
    let json = std::env::args().any(|a| a == "--json");
    let c10 = scenario("vo2009_seed1_c10.json");
    let c30 = scenario("vo2009_seed0_c30.json");
    let results = [
        ("gm_ms_per_step_c10", gm_ms_per_step(&c10)),
        ("gm_ms_per_step_c30", gm_ms_per_step(&c30)),
        ("smc_ms_per_step_c30", smc_ms_per_step(&c30)),
    ];
    if !json {
        for (k, v) in &results {
            eprintln!("{k:>24}: {v:.4}");
        }
    }
    let body: Vec<String> = results.iter().map(|(k, v)| format!("\"{k}\": {v:e}")).collect();
    println!("{{\"bench\": \"track\", \"steps\": {}, {}}}", c30.steps, body.join(", "));
}
