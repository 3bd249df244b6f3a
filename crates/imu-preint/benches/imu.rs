//! `cargo xtask bench imu`: nanoseconds per integrated IMU sample. One measurement run; with
//! `--json` the last stdout line is one JSON object (xtask takes medians over runs).
//!
//! * `ns_per_sample_full`: GTSAM's default scheme (tangent) with the 9×9 covariance and the
//!   bias Jacobians — `PreintegratedImu::integrate_measurement`;
//! * `ns_per_sample_mean`: the deltas only (tangent) — `MeanPreintegration`;
//! * the same for the manifold scheme, the combined 15×15 form, and a lever-arm IMU.
//!
//! The stream is 200 Hz, deterministic, with rates up to about 1 rad/s; the pre-integration is
//! restarted every 200 samples (a keyframe a second), as in a SLAM back-end. Each value is the
//! fastest pass over the 1000-sample stream in about 150 ms of passes.

use std::hint::black_box;
use std::time::Instant;

use imu_preint::{
    CombinedParams, MeanPreintegration, PreintegratedCombinedImu, PreintegratedImu,
    PreintegrationParams, Scheme,
};
use slam_core::nalgebra::Vector3;
use slam_core::{ImuBias, LieGroup, Se3, So3};

const SAMPLES_PER_INTERVAL: usize = 200;
const DT_S: f64 = 0.005;

fn stream(n: usize) -> Vec<(Vector3<f64>, Vector3<f64>)> {
    (0..n)
        .map(|k| {
            let t = k as f64 * DT_S;
            let acc = Vector3::new(
                0.8 * (1.3 * t).sin(),
                0.5 * (0.7 * t + 1.0).cos(),
                9.81 + 0.3 * (2.1 * t).sin(),
            );
            let gyro = Vector3::new(
                0.6 * (0.9 * t).sin(),
                0.4 * (1.7 * t + 0.5).sin(),
                0.8 * (0.5 * t).cos(),
            );
            (acc, gyro)
        })
        .collect()
}

/// Nanoseconds per sample of `run` (which integrates the whole stream once): the fastest of
/// the passes made in about 150 ms. On a shared machine a pass that was preempted is slower,
/// never faster, so the minimum is the cost of the code (xtask then takes the median over runs).
fn ns_per_sample(n_samples: usize, mut run: impl FnMut()) -> f64 {
    run(); // warm the caches
    let mut best = f64::INFINITY;
    let start = Instant::now();
    while start.elapsed().as_secs_f64() < 0.15 {
        let t = Instant::now();
        run();
        best = best.min(t.elapsed().as_secs_f64());
    }
    best * 1e9 / n_samples as f64
}

fn full(
    params: &PreintegrationParams,
    scheme: Scheme,
    data: &[(Vector3<f64>, Vector3<f64>)],
) -> f64 {
    let bias = ImuBias::new(Vector3::new(0.1, -0.05, 0.2), Vector3::new(0.01, -0.02, 0.005));
    let mut pim = PreintegratedImu::new(params.clone(), scheme, bias).expect("valid");
    ns_per_sample(data.len(), || {
        for chunk in data.chunks(SAMPLES_PER_INTERVAL) {
            pim.reset(&bias);
            for (a, w) in chunk {
                pim.integrate_measurement(black_box(a), black_box(w), DT_S).expect("finite");
            }
            black_box(&pim);
        }
    })
}

fn mean(
    params: &PreintegrationParams,
    scheme: Scheme,
    data: &[(Vector3<f64>, Vector3<f64>)],
) -> f64 {
    let bias = ImuBias::new(Vector3::new(0.1, -0.05, 0.2), Vector3::new(0.01, -0.02, 0.005));
    let mut pim = MeanPreintegration::new(params.clone(), scheme, bias).expect("valid");
    ns_per_sample(data.len(), || {
        for chunk in data.chunks(SAMPLES_PER_INTERVAL) {
            pim.reset(&bias);
            for (a, w) in chunk {
                pim.integrate_measurement(black_box(a), black_box(w), DT_S).expect("finite");
            }
            black_box(&pim);
        }
    })
}

fn combined(params: &CombinedParams, scheme: Scheme, data: &[(Vector3<f64>, Vector3<f64>)]) -> f64 {
    let bias = ImuBias::zero();
    let mut pim = PreintegratedCombinedImu::new(params.clone(), scheme, bias).expect("valid");
    ns_per_sample(data.len(), || {
        for chunk in data.chunks(SAMPLES_PER_INTERVAL) {
            pim.reset(&bias);
            for (a, w) in chunk {
                pim.integrate_measurement(black_box(a), black_box(w), DT_S).expect("finite");
            }
            black_box(&pim);
        }
    })
}

fn main() {
    let json = std::env::args().any(|a| a == "--json");
    let data = stream(5 * SAMPLES_PER_INTERVAL);
    let params = PreintegrationParams::z_up(9.81, 2e-3, 1.7e-4, 1e-4).expect("valid");
    let lever = params
        .clone()
        .with_body_from_sensor(Se3::new(
            So3::exp(&Vector3::new(0.1, -0.2, 0.3)),
            Vector3::new(0.2, -0.1, 0.05),
        ))
        .expect("finite");
    let comb = CombinedParams::from_sigmas(params.clone(), 3e-3, 1.9e-5).expect("valid");
    let results = [
        ("ns_per_sample_full", full(&params, Scheme::Tangent, &data)),
        ("ns_per_sample_mean", mean(&params, Scheme::Tangent, &data)),
        ("ns_per_sample_full_manifold", full(&params, Scheme::Manifold, &data)),
        ("ns_per_sample_mean_manifold", mean(&params, Scheme::Manifold, &data)),
        ("ns_per_sample_full_lever_arm", full(&lever, Scheme::Tangent, &data)),
        ("ns_per_sample_combined", combined(&comb, Scheme::Tangent, &data)),
        ("ns_per_sample_combined_manifold", combined(&comb, Scheme::Manifold, &data)),
    ];
    if !json {
        for (k, v) in &results {
            eprintln!("{k:>34}: {v:8.1}");
        }
    }
    let body: Vec<String> = results.iter().map(|(k, v)| format!("\"{k}\": {v:.2}")).collect();
    println!(
        "{{\"bench\": \"imu\", \"samples_per_interval\": {SAMPLES_PER_INTERVAL}, {}}}",
        body.join(", ")
    );
}
