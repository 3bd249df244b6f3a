//! `slam track --scenario S.json`: run the CBMeMBer filter on a truth-and-measurement file
//! (`slam_datasets::tracking`, the format of `../shared/datasets/tracking/vo2009_seed0.json`)
//! and score it with OSPA(c = 100, p = 1) on positions against the truth (architecture.md §7).
//!
//! The filter's models are the scenario's: Vo et al.'s linear example (constant velocity with
//! `sigma_v`, position measurements with `sigma_z`, `p_d`, `p_s`, the birth terms with existence
//! `birth.weight`, clutter `clutter_rate` uniform on `region²`); the toolbox's component
//! management and MAP-cardinality extraction (rfs-cbmember's defaults) with the legacy
//! existence pooled into the updated Bernoulli ([`gm_config`]). `--filter gm` (default)
//! is the Gaussian-mixture filter with the Kalman update, `--filter smc` the particle filter
//! (1000/300 particles, seeded by `--seed`).

use std::time::Instant;

use anyhow::{Context, Result, bail};
use rfs_cbmember::{GmCbmember, GmConfig, LinearExample, SmcCbmember, SmcConfig};
use serde_json::{Value, json};
use slam_core::MultiTargetFilter;
use slam_core::Timestamp;
use slam_core::nalgebra::{SVector, Vector2};
use slam_datasets::tracking::{TrackingScenario, read_tracking_scenario};

use crate::cli::{TrackArgs, TrackFilter};

/// The OSPA cut-off (m) and order of the toolbox's tracking plots.
const OSPA_C: f64 = 100.0;
const OSPA_P: f64 = 1.0;

/// The linear example's parameters as a scenario file states them.
pub(crate) fn linear_example(sc: &TrackingScenario) -> Result<LinearExample> {
    if sc.state_dim() != 4 {
        bail!(
            "the scenario's state has {} components; `slam track` runs the linear [px, vx, py, vy] example",
            sc.state_dim()
        );
    }
    let mut means = Vec::with_capacity(sc.birth.means.len());
    for m in &sc.birth.means {
        means.push([m[0], m[1], m[2], m[3]]);
    }
    let d = &sc.birth.cov_diag;
    Ok(LinearExample {
        dt_s: 1.0,
        sigma_v_m_s2: sc.sigma_v,
        sigma_z_m: sc.sigma_z,
        p_d: sc.p_d,
        p_s: sc.p_s,
        clutter_rate: sc.clutter_rate,
        region_m: sc.region,
        birth_existence: sc.birth.weight,
        birth_means: means,
        birth_cov_diag: [d[0], d[1], d[2], d[3]],
    })
}

/// The GM-CBMeMBer settings of `slam track`: rfs-cbmember's defaults (the toolbox's) with
/// `pool_legacy` (a missed detection no longer loses a confirmed track; see
/// [`GmConfig::pool_legacy`]). One configuration for every scenario.
pub(crate) fn gm_config() -> GmConfig {
    GmConfig { pool_legacy: true, ..GmConfig::default() }
}

/// The per-step result of a run.
pub(crate) struct TrackRun {
    /// OSPA per step `1..=K`.
    pub(crate) ospa: Vec<f64>,
    /// Number of estimates per step.
    pub(crate) cardinality: Vec<usize>,
    /// `Σ r` per step.
    pub(crate) expected_cardinality: Vec<f64>,
    /// Labels of the estimates per step.
    pub(crate) labels: Vec<Vec<u64>>,
    /// Filter wall time (predict + update + extraction) per step, ms.
    pub(crate) step_ms: Vec<f64>,
}

/// Runs the GM-CBMeMBer on the scenario.
pub(crate) fn run_gm(sc: &TrackingScenario, config: GmConfig) -> Result<TrackRun> {
    let example = linear_example(sc)?;
    let filter = GmCbmember::<4, 2, _>::new(example.models(), config, Timestamp::from_nanos(0))?;
    run_filter(sc, filter)
}

/// Runs the particle CBMeMBer on the scenario.
pub(crate) fn run_smc(sc: &TrackingScenario, config: SmcConfig) -> Result<TrackRun> {
    let example = linear_example(sc)?;
    let filter = SmcCbmember::<4, 2, _>::new(example.models(), config, Timestamp::from_nanos(0))?;
    run_filter(sc, filter)
}

/// Steps any filter through the scenario (one step per second) and scores it.
fn run_filter<F>(sc: &TrackingScenario, mut filter: F) -> Result<TrackRun>
where
    F: MultiTargetFilter<Measurement = SVector<f64, 2>, State = SVector<f64, 4>>,
{
    let mut run = TrackRun {
        ospa: Vec::new(),
        cardinality: Vec::new(),
        expected_cardinality: Vec::new(),
        labels: Vec::new(),
        step_ms: Vec::new(),
    };
    for k in 1..=sc.steps {
        let z: Vec<SVector<f64, 2>> =
            sc.measurements[k].iter().map(|m| Vector2::new(m.z[0], m.z[1])).collect();
        let start = Instant::now();
        let t = Timestamp::from_nanos(k as i64 * 1_000_000_000);
        filter.predict(t).with_context(|| format!("step {k}: predict"))?;
        filter.update(&z).with_context(|| format!("step {k}: update"))?;
        let est = filter.estimates();
        run.step_ms.push(start.elapsed().as_secs_f64() * 1e3);
        let est_pos: Vec<Vector2<f64>> =
            est.iter().map(|e| Vector2::new(e.state[0], e.state[2])).collect();
        let truth_pos: Vec<Vector2<f64>> =
            sc.truth[k].iter().map(|t| Vector2::new(t.x[0], t.x[2])).collect();
        run.ospa.push(eval::ospa(&est_pos, &truth_pos, OSPA_C, OSPA_P)?.distance);
        run.cardinality.push(est.len());
        run.expected_cardinality.push(filter.expected_cardinality());
        run.labels.push(est.iter().map(|e| e.label).collect());
    }
    Ok(run)
}

fn mean(v: &[f64]) -> f64 {
    if v.is_empty() { 0.0 } else { v.iter().sum::<f64>() / v.len() as f64 }
}

/// Runs the command; returns the JSON report.
pub(crate) fn run(args: &TrackArgs) -> Result<Value> {
    let sc = read_tracking_scenario(&args.scenario)?;
    let run = match args.filter {
        TrackFilter::Gm => run_gm(&sc, gm_config())?,
        TrackFilter::Smc => run_smc(&sc, SmcConfig { seed: args.seed, ..SmcConfig::default() })?,
    };
    let truth: Vec<usize> = (1..=sc.steps).map(|k| sc.truth[k].len()).collect();
    let card_err: Vec<f64> =
        run.cardinality.iter().zip(&truth).map(|(a, b)| (*a as f64 - *b as f64).abs()).collect();
    let mean_ospa = mean(&run.ospa);
    eprintln!(
        "slam track: {} steps of {}, mean OSPA({OSPA_C}, {OSPA_P}) {mean_ospa:.3} m, mean |N̂ − N| {:.3}, {:.3} ms/step",
        sc.steps,
        args.scenario.display(),
        mean(&card_err),
        mean(&run.step_ms)
    );
    Ok(json!({
        "filter": match args.filter { TrackFilter::Gm => "gm-cbmember", TrackFilter::Smc => "smc-cbmember" },
        "steps": sc.steps,
        "mean_ospa": mean_ospa,
        "ospa": run.ospa,
        "cardinality": run.cardinality,
        "truth_cardinality": truth,
        "expected_cardinality": run.expected_cardinality,
        "mean_abs_cardinality_error": mean(&card_err),
        "labels": run.labels,
        "step_ms": mean(&run.step_ms),
        "step_ms_per_step": run.step_ms,
        "ospa_cutoff_m": OSPA_C,
        "ospa_order": OSPA_P,
    }))
}
