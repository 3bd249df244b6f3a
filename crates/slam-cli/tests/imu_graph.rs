//! pgo-core recovers the velocities and IMU biases of a simulated run from imu-preint's combined
//! IMU factors, with each navigation state tied to a planar keyframe pose that noisy planar
//! odometry measures (the graph of issue #19's `lloa-imupi-pgo`, built by hand): the two crates
//! meet only through slam-core's `Factor`, so the test lives in the composition root.

use imu_preint::{
    CombinedImuFactor, CombinedParams, PreintegratedCombinedImu, PreintegrationParams, Scheme,
};
use pgo_core::{BetweenFactor, Optimizer, OptimizerOptions, PlanarTieFactor, PriorFactor};
use rand::Rng;
use slam_core::graph::{FactorGraph, Key, NoiseModel, Values};
use slam_core::nalgebra::Vector3;
use slam_core::{ImuBias, ImuSample, LieGroup, NavState, Se2, Se3, So3, Timestamp};
use slam_sim::{Scenario, SimConfig, Simulation};

const KEYFRAME_S: f64 = 0.5;
const DURATION_S: f64 = 60.0;
/// Planar odometry noise between keyframes: scan matching's order (1 cm, 0.5 mrad).
const ODOMETRY_SIGMAS: [f64; 3] = [0.01, 0.01, 5e-4];

fn lift(p: &Se2) -> Se3 {
    let t = p.translation();
    Se3::new(So3::exp(&Vector3::new(0.0, 0.0, p.angle_rad())), Vector3::new(t.x, t.y, 0.0))
}

/// The combined pre-integration parameters of the simulator's IMU model.
fn combined_params(cfg: &slam_sim::ImuConfig) -> CombinedParams {
    let imu = PreintegrationParams::z_up(
        cfg.gravity_m_s2,
        cfg.accel_noise_density,
        cfg.gyro_noise_density,
        1e-4,
    )
    .expect("valid densities");
    CombinedParams::from_sigmas(imu, cfg.accel_bias_random_walk, cfg.gyro_bias_random_walk)
        .expect("valid random walks")
}

/// Samples centred on their period (shifted back by half of it).
fn centred(samples: &[ImuSample], rate_hz: f64) -> Vec<ImuSample> {
    let half_ns = (0.5e9 / rate_hz).round() as i64;
    samples
        .iter()
        .map(|s| ImuSample { t: Timestamp::from_nanos(s.t.as_nanos() - half_ns), ..*s })
        .collect()
}

fn gaussian(rng: &mut impl Rng) -> f64 {
    let (u, v): (f64, f64) = (rng.random::<f64>().max(1e-300), rng.random());
    (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
}

#[test]
fn combined_imu_factors_recover_the_true_velocities_and_biases() {
    let sim = Simulation::new(SimConfig {
        duration_s: DURATION_S,
        ..SimConfig::new(Scenario::Office, 1)
    })
    .expect("valid");
    let cfg = sim.config().imu;
    let imu = sim.imu();
    let params = combined_params(&cfg);
    let n = (DURATION_S / KEYFRAME_S) as usize - 1;
    let stamp = |k: usize| Timestamp::from_nanos((k as f64 * KEYFRAME_S * 1e9).round() as i64);
    let truth: Vec<_> = (0..=n).map(|k| sim.route().state_at(stamp(k))).collect();
    let sample_index = |k: usize| imu.samples.partition_point(|s| s.t < stamp(k));
    // instantaneous readings centred on their period (see the consistency test below)
    let centred = centred(&imu.samples, cfg.rate_hz);

    let (x, v, b) = (
        |k| Key::<Se2>::new(b'x', k),
        |k| Key::<NavState>::new(b'v', k),
        |k| Key::<ImuBias>::new(b'b', k),
    );
    let mut graph = FactorGraph::new();
    let mut values = Values::new();
    let mut rng = slam_testkit::rng(19);
    let tie = NoiseModel::from_sigmas(&[1e-3; 6]).expect("positive");
    graph.add(
        PriorFactor::new(
            x(0),
            truth[0].world_from_body,
            NoiseModel::isotropic(3, 1e-4).expect("positive"),
        )
        .expect("dim"),
    );
    graph.add(
        PriorFactor::new(
            b(0),
            ImuBias::zero(),
            NoiseModel::from_sigmas(&[0.1, 0.1, 0.1, 0.01, 0.01, 0.01]).expect("positive"),
        )
        .expect("dim"),
    );
    let mut pim =
        PreintegratedCombinedImu::new(params, Scheme::Tangent, ImuBias::zero()).expect("valid");
    for k in 0..=n {
        let pose = truth[k].world_from_body;
        let lifted = lift(&pose);
        // initial values: the true planar pose, the state at rest, no bias
        values.insert(x(k as u32), pose).expect("new key");
        values
            .insert(
                v(k as u32),
                NavState::new(*lifted.rotation(), *lifted.translation(), Vector3::zeros()),
            )
            .expect("new key");
        values.insert(b(k as u32), ImuBias::zero()).expect("new key");
        graph.add(
            PlanarTieFactor::new(x(k as u32), v(k as u32), Se3::identity(), tie.clone())
                .expect("dim"),
        );
        if k == 0 {
            continue;
        }
        let step = truth[k - 1].world_from_body.between(&pose);
        let noise = Vector3::new(gaussian(&mut rng), gaussian(&mut rng), gaussian(&mut rng));
        let noise = noise.component_mul(&Vector3::from(ODOMETRY_SIGMAS));
        let measured = step.compose(&Se2::exp(&noise));
        graph.add(
            BetweenFactor::new(
                x(k as u32 - 1),
                x(k as u32),
                measured,
                NoiseModel::from_sigmas(&ODOMETRY_SIGMAS).expect("positive"),
            )
            .expect("dim"),
        );
        pim.reset(&ImuBias::zero());
        pim.integrate_interval(&centred, stamp(k - 1), stamp(k)).expect("covered");
        graph.add(
            CombinedImuFactor::new(
                v(k as u32 - 1),
                v(k as u32),
                b(k as u32 - 1),
                b(k as u32),
                &pim,
            )
            .expect("valid"),
        );
    }
    let last = b(n as u32).id();
    let (report, marginals) = Optimizer::new(OptimizerOptions::default())
        .run_with_marginals(&graph, &mut values, Some(&[last]))
        .expect("converges");
    assert!(report.final_cost < report.initial_cost, "{report:?}");

    // in the body frame: the estimate's heading drifts from the truth's as any odometry's
    // does (√120 · 0.5 mrad after a minute), which would show in world-frame velocities
    let (mut worst_v, mut sum_sq): (f64, f64) = (0.0, 0.0);
    for (k, t) in truth.iter().enumerate() {
        let state = values.get(v(k as u32)).expect("present");
        let true_v = t.world_from_body.rotation().inverse_act(&t.velocity_in_world_m_s);
        let err = (state.body_velocity() - Vector3::new(true_v.x, true_v.y, 0.0)).norm();
        worst_v = worst_v.max(err);
        sum_sq += err * err;
    }
    let rms_v = (sum_sq / truth.len() as f64).sqrt();
    assert!(rms_v < 0.01 && worst_v < 0.03, "velocity error RMS {rms_v}, worst {worst_v} m/s");

    let estimate = values.get(b(n as u32)).expect("present");
    let true_bias = imu.biases[sample_index(n).min(imu.biases.len() - 1)];
    let cov = marginals.covariance(last).expect("requested");
    let sigma_gz = cov[(5, 5)].sqrt();
    let err_gz = (estimate.gyro_rad_s.z - true_bias.gyro_rad_s.z).abs();
    assert!(sigma_gz <= 2e-4, "gyro-z σ {sigma_gz}");
    assert!(err_gz <= 3.0 * sigma_gz, "gyro-z bias off by {err_gz} (σ {sigma_gz})");
    for axis in 0..2 {
        let err = (estimate.accel_m_s2[axis] - true_bias.accel_m_s2[axis]).abs();
        assert!(err < 0.01, "accelerometer bias axis {axis} off by {err} m/s²");
    }
    eprintln!(
        "velocity error RMS {rms_v:.4} m/s, worst {worst_v:.4}; gyro-z bias {:.2e} (true {:.2e}, σ {sigma_gz:.1e}); accel bias x/y error {:.4} {:.4} m/s²",
        estimate.gyro_rad_s.z,
        true_bias.gyro_rad_s.z,
        (estimate.accel_m_s2.x - true_bias.accel_m_s2.x).abs(),
        (estimate.accel_m_s2.y - true_bias.accel_m_s2.y).abs(),
    );
}

#[test]
fn the_combined_factor_is_consistent_with_the_simulators_truth() {
    // the whitened error at the true states and biases is a draw of the factor's noise: its
    // squared norm averages the residual dimension (15) if the factor models the IMU right
    let sim =
        Simulation::new(SimConfig { duration_s: 30.0, ..SimConfig::new(Scenario::Office, 1) })
            .expect("valid");
    let cfg = sim.config().imu;
    let imu = sim.imu();
    let params = combined_params(&cfg);
    let nav = |k: usize| {
        let s = &imu.states[k];
        let pose = lift(&s.world_from_body);
        let v = s.velocity_in_world_m_s;
        NavState::new(*pose.rotation(), *pose.translation(), Vector3::new(v.x, v.y, 0.0))
    };
    let keys = (Key::new(b'v', 0), Key::new(b'v', 1), Key::new(b'b', 0), Key::new(b'b', 1));
    // χ² of the interval from sample i to sample j, pre-integrated over `samples`
    let chi2 = |samples: &[ImuSample], i: usize, j: usize| {
        let mut pim = PreintegratedCombinedImu::new(params.clone(), Scheme::Tangent, imu.biases[i])
            .expect("valid");
        pim.integrate_interval(samples, imu.samples[i].t, imu.samples[j].t).expect("covered");
        let f = CombinedImuFactor::new(keys.0, keys.1, keys.2, keys.3, &pim).expect("valid");
        f.whitened_error(&nav(i), &nav(j), &imu.biases[i], &imu.biases[j]).norm_squared()
    };
    // the simulator's samples are instantaneous readings; pre-integration holds each from its
    // time to the next one's, so they are centred on their period (slam run's `time_offset_s`)
    let centred = centred(&imu.samples, cfg.rate_hz);
    let step = 50; // 0.25 s intervals at 200 Hz
    let starts: Vec<usize> = (0..imu.samples.len() - step).step_by(step).collect();
    let mean =
        starts.iter().map(|&i| chi2(&centred, i, i + step)).sum::<f64>() / starts.len() as f64;
    assert!(
        (12.0..18.0).contains(&mean),
        "mean χ² {mean} over {} intervals (15 expected)",
        starts.len()
    );
    // held from their own times, the same samples lag the turns by half a period: the first
    // interval (in a corner) is then far off, its rotation residual many times its noise
    let lagged = chi2(&imu.samples, 0, step);
    assert!(lagged > 100.0, "χ² of the first interval held from the samples' own times: {lagged}");
    eprintln!("mean χ² {mean:.2} centred; first interval uncentred {lagged:.0}");
}
