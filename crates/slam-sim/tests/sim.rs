//! The simulator's acceptance tests (issue 8): returns on surfaces, noise-free IMU equal to
//! finite differences of the ground truth, same seed → same bytes, moving-object labels.

use slam_core::Timestamp;
use slam_core::nalgebra::{Point2, Vector2, Vector3};
use slam_sim::{Hit, Return, Scenario, SimConfig, SimError, Simulation, ideal_imu};

fn sim(scenario: Scenario, seed: u64, duration_s: f64) -> Simulation {
    Simulation::new(SimConfig { duration_s, ..SimConfig::new(scenario, seed) })
        .expect("valid config")
}

/// Origin and direction of a beam in the world, from the ground truth at its time.
fn beam_ray(sim: &Simulation, t: Timestamp, bearing: f64) -> (Point2<f64>, Vector2<f64>) {
    let pose = sim.route().state_at(t).world_from_body;
    let a = pose.angle_rad() + bearing;
    (Point2::from(*pose.translation()), Vector2::new(a.cos(), a.sin()))
}

#[test]
fn every_return_lies_on_the_surface_it_hit_and_culling_loses_nothing() {
    for scenario in Scenario::ALL {
        let s = sim(scenario, 7, 30.0);
        let mut hits = 0;
        // the same moments of the run whatever the sweep rate (600 sweeps at 20 Hz)
        for index in [0, 13, 101, 377, 599].map(|i| i * s.n_sweeps() / 600) {
            let sweep = s.sweep(index).expect("sweep exists");
            for b in &sweep.beams {
                let (o, d) = beam_ray(&s, b.t, b.bearing_rad);
                let t_s = b.t.as_secs_f64();
                let (r_all, hit_all) = s.world().cast(&o, &d, t_s, true);
                if r_all <= s.config().lidar.max_range_m {
                    assert_eq!(
                        (b.true_range_m, b.hit),
                        (r_all, hit_all),
                        "{scenario} sweep {index}"
                    );
                } else {
                    assert_eq!(b.hit, Hit::Nothing);
                }
                if b.hit != Hit::Nothing {
                    let p = o + d * b.true_range_m;
                    let dist =
                        s.world().distance_to_surface(&p, b.hit, t_s).expect("object exists");
                    assert!(dist < 1e-9, "{scenario}: {dist:e} off {:?}", b.hit);
                    hits += 1;
                }
            }
        }
        assert!(hits > 200, "{scenario}: only {hits} returns");
    }
}

/// Largest error of the noise-free IMU against central differences of the ground-truth poses
/// with step `h_ns`.
fn imu_fd_error(s: &Simulation, h_ns: i64) -> (f64, f64) {
    let g = s.config().imu.gravity_m_s2;
    let imu = s.imu();
    let (mut err_f, mut err_w) = (0.0_f64, 0.0_f64);
    for sample in imu.samples.iter().skip(1) {
        let h = h_ns as f64 * 1e-9;
        let at = |dt: i64| {
            s.route().state_at(Timestamp::from_nanos(sample.t.as_nanos() + dt)).world_from_body
        };
        let (m, c, p) = (at(-h_ns), at(0), at(h_ns));
        let acc = (p.translation() - 2.0 * c.translation() + m.translation()) / (h * h);
        let dyaw = (p.angle_rad() - m.angle_rad() + std::f64::consts::PI)
            .rem_euclid(std::f64::consts::TAU)
            - std::f64::consts::PI;
        let a_b = c.rotation().inverse_act(&acc);
        let f_fd = Vector3::new(a_b.x, a_b.y, g);
        let w_fd = Vector3::new(0.0, 0.0, dyaw / (2.0 * h));
        err_f = err_f.max((sample.accel_m_s2 - f_fd).amax());
        err_w = err_w.max((sample.gyro_rad_s - w_fd).amax());
        // The sample is exactly the closed-form truth.
        let (f, w) = ideal_imu(&s.route().state_at(sample.t), g);
        assert_eq!((sample.accel_m_s2, sample.gyro_rad_s), (f, w));
    }
    (err_f, err_w)
}

#[test]
fn noise_free_imu_is_specific_force_and_body_rate_to_second_order() {
    let mut config = SimConfig { duration_s: 60.0, ..SimConfig::new(Scenario::Office, 1) };
    config.imu = config.imu.noise_free();
    let s = Simulation::new(config).expect("valid");
    let (f1, w1) = imu_fd_error(&s, 2_000_000);
    let (f2, w2) = imu_fd_error(&s, 1_000_000);
    assert!(f2 < 1e-4 && w2 < 1e-4, "errors {f2:e} {w2:e}");
    // Halving the step divides the error by about four: the central differences' order.
    assert!(f1 / f2 > 3.0 && f1 / f2 < 5.0, "accel ratio {}", f1 / f2);
    assert!(w1 / w2 > 3.0 && w1 / w2 < 5.0, "gyro ratio {}", w1 / w2);
}

#[test]
fn the_lazy_imu_stream_is_the_collected_one() {
    let s = sim(Scenario::Fast, 3, 5.0);
    let imu = s.imu();
    let stream: Vec<_> = s.imu_stream().collect();
    assert_eq!(stream.len(), imu.samples.len());
    for (k, r) in stream.iter().enumerate() {
        assert_eq!((r.sample, r.state, r.bias), (imu.samples[k], imu.states[k], imu.biases[k]));
    }
}

#[test]
fn noisy_imu_differs_from_the_truth_by_bias_and_noise() {
    let s = sim(Scenario::Office, 2, 10.0);
    let imu = s.imu();
    let g = s.config().imu.gravity_m_s2;
    let mut sum = 0.0;
    for ((sample, state), bias) in imu.samples.iter().zip(&imu.states).zip(&imu.biases) {
        let (f, _) = ideal_imu(state, g);
        sum += (sample.accel_m_s2 - f - bias.accel_m_s2).norm_squared();
    }
    // Per-axis variance σ²·rate = (2e-3)²·200 = 8e-4 (m/s²)²; three axes.
    let var = sum / imu.samples.len() as f64 / 3.0;
    assert!((var / 8e-4 - 1.0).abs() < 0.1, "variance {var:e}");
}

#[test]
fn same_seed_gives_identical_files_and_another_seed_does_not() {
    let base = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("slam-sim-determinism");
    let write = |name: &str, seed| {
        let dir = base.join(name);
        sim(Scenario::Crowd, seed, 3.0).write_to(&dir).expect("writes");
        dir
    };
    let (a, b, c) = (write("a", 5), write("b", 5), write("c", 6));
    let files = [
        "scans.csv",
        "sweeps.csv",
        "agents.csv",
        "imu.csv",
        "groundtruth.csv",
        "groundtruth.tum",
        "odometry.csv",
        "detections.csv",
        "world.json",
        "meta.json",
    ];
    for f in files {
        let (x, y) =
            (std::fs::read(a.join(f)).expect("read"), std::fs::read(b.join(f)).expect("read"));
        assert!(x == y, "{f} differs between two runs of the same seed");
    }
    assert!(std::fs::read(a.join("scans.csv")).ok() != std::fs::read(c.join("scans.csv")).ok());
}

#[test]
fn moving_labels_are_right() {
    let s = sim(Scenario::Crowd, 11, 60.0);
    let (mut moving, mut fixed) = (0, 0);
    for index in (0..s.n_sweeps()).step_by(40) {
        for b in &s.sweep(index).expect("sweep").beams {
            let (o, d) = beam_ray(&s, b.t, b.bearing_rad);
            let (r_static, _) = s.world().cast(&o, &d, b.t.as_secs_f64(), false);
            match b.hit {
                Hit::Agent(_) => {
                    assert!(b.hit.is_moving());
                    assert!(
                        r_static > b.true_range_m,
                        "a moving hit must be in front of the static world"
                    );
                    moving += 1;
                }
                Hit::Segment(_) | Hit::Landmark(_) => {
                    assert!(b.hit.is_static());
                    assert_eq!(r_static, b.true_range_m, "a static hit is the static world's");
                    fixed += 1;
                }
                Hit::Nothing => assert!(matches!(b.measured, Return::NoReturn)),
            }
        }
    }
    assert!(moving > 100 && fixed > 10_000, "moving {moving}, static {fixed}");
}

#[test]
fn routes_are_fast_enough_for_distortion_to_matter_but_within_limits() {
    for scenario in Scenario::ALL {
        let (v, w) = sim(scenario, 0, 1.0).route().speed_and_yaw_rate_bounds();
        if scenario == Scenario::Fast {
            assert!((1.5..=2.2).contains(&v), "{scenario}: peak speed {v}");
            assert!((2.5..=5.0).contains(&w), "{scenario}: peak yaw rate {w}");
        } else {
            assert!(v <= 1.5 && v > 1.0, "{scenario}: peak speed {v}");
            assert!(w <= 2.0 && w > 1.0, "{scenario}: peak yaw rate {w}");
        }
    }
}

#[test]
fn the_fast_route_spins_in_place_and_its_noise_free_imu_is_the_truth() {
    let mut config = SimConfig { duration_s: 40.0, ..SimConfig::new(Scenario::Fast, 1) };
    assert_eq!(config.lidar.rate_hz, 10.0);
    assert!(
        config.imu.gyro_noise_density > SimConfig::new(Scenario::Office, 1).imu.gyro_noise_density
    );
    config.imu = config.imu.noise_free();
    let s = Simulation::new(config).expect("valid");
    let route = s.route();
    // the first stop: at rest on the first leg while the heading makes a full turn
    let stop = route.stops()[0];
    let (mut turned, mut max_rate, mut max_speed) = (0.0, 0.0_f64, 0.0_f64);
    // no stop before it: the braking starts at route_s − ramp/2, the spin a ramp later
    let start = stop.route_s + 0.5 * stop.ramp_s;
    let steps = 3000;
    for k in 0..steps {
        let t = |k: usize| {
            Timestamp::from_nanos(((start + stop.spin_s * k as f64 / steps as f64) * 1e9) as i64)
        };
        let (a, b) = (route.state_at(t(k)), route.state_at(t(k + 1)));
        turned += b.world_from_body.angle_rad()
            - a.world_from_body.angle_rad()
            - std::f64::consts::TAU
                * ((b.world_from_body.angle_rad() - a.world_from_body.angle_rad())
                    / std::f64::consts::TAU)
                    .round();
        max_rate = max_rate.max(a.yaw_rate_rad_s.abs());
        max_speed = max_speed.max(a.speed_m_s());
    }
    assert!((turned - stop.spin_rad).abs() < 1e-3, "turned {turned} rad");
    assert!(max_speed < 1e-9, "moving at {max_speed} m/s during the spin");
    assert!(max_rate > 4.0, "spin rate {max_rate}");
    let (f1, w1) = imu_fd_error(&s, 2_000_000);
    let (f2, w2) = imu_fd_error(&s, 1_000_000);
    assert!(f2 < 1e-3 && w2 < 1e-3, "errors {f2:e} {w2:e}");
    assert!(f1 / f2 > 3.0 && f1 / f2 < 5.0, "accel ratio {}", f1 / f2);
    assert!(w1 / w2 > 3.0 && w1 / w2 < 5.0, "gyro ratio {}", w1 / w2);
}

#[test]
fn bad_input_is_a_typed_error() {
    assert!(matches!("moon".parse::<Scenario>(), Err(SimError::UnknownScenario { .. })));
    let mut c = SimConfig::new(Scenario::Office, 0);
    c.lidar.rate_hz = 0.0;
    assert!(matches!(Simulation::new(c), Err(SimError::BadRate { .. })));
    let c = SimConfig { duration_s: -1.0, ..SimConfig::new(Scenario::Office, 0) };
    assert!(matches!(Simulation::new(c), Err(SimError::BadDuration { .. })));
    let c = SimConfig { duration_s: f64::NAN, ..SimConfig::new(Scenario::Park, 0) };
    assert!(matches!(Simulation::new(c), Err(SimError::BadDuration { .. })));
    let mut c = SimConfig::new(Scenario::Office, 0);
    c.lidar.dropout_probability = 1.5;
    assert!(matches!(Simulation::new(c), Err(SimError::BadParameter { .. })));
    let s = sim(Scenario::Office, 0, 1.0);
    assert!(matches!(s.sweep(20), Err(SimError::NoSuchSweep { index: 20, n_sweeps: 20 })));
}

#[test]
fn detections_name_real_landmarks_and_scans_convert() {
    let s = sim(Scenario::Park, 4, 20.0);
    let det = s.detections().expect("detections");
    let n_landmarks = s.world().landmarks.len() as u32;
    assert!(det.iter().filter(|d| d.landmark.is_some()).count() > 100);
    assert!(det.iter().all(|d| d.landmark.is_none_or(|l| l < n_landmarks)));
    let sweep = s.sweep(3).expect("sweep");
    let scan = sweep.to_timed_scan().expect("finite");
    let n_ranges = sweep.beams.iter().filter(|b| matches!(b.measured, Return::Range(_))).count();
    assert_eq!(scan.len(), n_ranges);
    let odo = s.odometry();
    assert_eq!(odo.len(), 2400);
}
