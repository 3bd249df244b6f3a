//! IMU, wheel odometry and landmark detections, each from its own random stream.

use core::f64::consts::{PI, TAU};

use nalgebra::{Matrix2, Point2, Vector2, Vector3};
use rand::Rng;
use slam_core::{
    Detection, ImuBias, ImuSample, LieGroup, Measurement, Se2, Timestamp, WheelOdometry,
};

use crate::config::{DetectorConfig, ImuConfig, OdometryConfig};
use crate::error::SimError;
use crate::noise::{self, STREAM_DETECTOR, STREAM_IMU, STREAM_ODOMETRY};
use crate::route::{RobotState, Route};
use crate::world::{Hit, World};

/// Time of sample `k` of a stream at `rate_hz` starting at 0, rounded to the nanosecond.
pub(crate) fn sample_time(k: usize, rate_hz: f64) -> Timestamp {
    Timestamp::from_nanos((k as f64 * 1e9 / rate_hz).round() as i64)
}

/// Number of samples of a stream at `rate_hz` in `[0, duration_s)`.
pub(crate) fn n_samples(duration_s: f64, rate_hz: f64) -> usize {
    (duration_s * rate_hz - 1e-9).ceil().max(0.0) as usize
}

/// The noise-free IMU reading of `state` (theory.md §A.1, planar robot, IMU frame = body):
/// specific force `R_wbᵀ (a_w − g_w)` with `g_w = (0, 0, −g)`, angular rate `(0, 0, ω_z)`.
pub fn ideal_imu(state: &RobotState, gravity_m_s2: f64) -> (Vector3<f64>, Vector3<f64>) {
    let rot = state.world_from_body.rotation();
    let a_b = rot.inverse_act(&state.accel_in_world_m_s2);
    (Vector3::new(a_b.x, a_b.y, gravity_m_s2), Vector3::new(0.0, 0.0, state.yaw_rate_rad_s))
}

/// The IMU stream and its ground truth, one entry per sample.
#[derive(Clone, Debug)]
pub struct ImuData {
    /// The readings: ideal + bias + white noise.
    pub samples: Vec<ImuSample>,
    /// The robot's true state at each sample time.
    pub states: Vec<RobotState>,
    /// The true bias at each sample time (a random walk).
    pub biases: Vec<ImuBias>,
}

/// One IMU sample with the truth behind it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ImuRecord {
    /// The reading: ideal + bias + white noise.
    pub sample: ImuSample,
    /// The robot's true state at the sample's time.
    pub state: RobotState,
    /// The true bias at the sample's time.
    pub bias: ImuBias,
}

/// The IMU stream, simulated sample by sample as it is consumed (a long run holds one
/// sample's state). White noise of density `σ` has standard deviation `σ·√rate` per sample;
/// the bias walks by `σ_b·√dt` per sample.
#[derive(Clone, Debug)]
pub struct ImuStream<'a> {
    route: &'a Route,
    cfg: ImuConfig,
    rng: rand_chacha::ChaCha8Rng,
    bias: ImuBias,
    k: usize,
    n: usize,
}

fn draw3(rng: &mut rand_chacha::ChaCha8Rng, sigma: f64) -> Vector3<f64> {
    let v = Vector3::new(noise::gaussian(rng), noise::gaussian(rng), noise::gaussian(rng));
    v * sigma
}

impl<'a> ImuStream<'a> {
    pub(crate) fn new(route: &'a Route, cfg: &ImuConfig, seed: u64, n: usize) -> Self {
        let mut rng = noise::stream(seed, STREAM_IMU);
        let bias = ImuBias::new(
            draw3(&mut rng, cfg.accel_bias_initial_sigma_m_s2),
            draw3(&mut rng, cfg.gyro_bias_initial_sigma_rad_s),
        );
        Self { route, cfg: *cfg, rng, bias, k: 0, n }
    }
}

impl Iterator for ImuStream<'_> {
    type Item = ImuRecord;
    fn next(&mut self) -> Option<ImuRecord> {
        if self.k >= self.n {
            return None;
        }
        let cfg = &self.cfg;
        let dt = 1.0 / cfg.rate_hz;
        let (sa, sg) = (cfg.accel_noise_density / dt.sqrt(), cfg.gyro_noise_density / dt.sqrt());
        let (wa, wg) =
            (cfg.accel_bias_random_walk * dt.sqrt(), cfg.gyro_bias_random_walk * dt.sqrt());
        let t = sample_time(self.k, cfg.rate_hz);
        let state = self.route.state_at(t);
        let (f, w) = ideal_imu(&state, cfg.gravity_m_s2);
        let bias = self.bias;
        let accel_m_s2 = f + bias.accel_m_s2 + draw3(&mut self.rng, sa);
        let gyro_rad_s = w + bias.gyro_rad_s + draw3(&mut self.rng, sg);
        self.bias = ImuBias::new(
            bias.accel_m_s2 + draw3(&mut self.rng, wa),
            bias.gyro_rad_s + draw3(&mut self.rng, wg),
        );
        self.k += 1;
        Some(ImuRecord { sample: ImuSample { t, accel_m_s2, gyro_rad_s }, state, bias })
    }
    fn size_hint(&self) -> (usize, Option<usize>) {
        let left = self.n - self.k;
        (left, Some(left))
    }
}

/// Simulates the IMU over `n` samples, collected ([`ImuStream`]'s draws).
pub(crate) fn simulate_imu(route: &Route, cfg: &ImuConfig, seed: u64, n: usize) -> ImuData {
    let mut data = ImuData {
        samples: Vec::with_capacity(n),
        states: Vec::with_capacity(n),
        biases: Vec::with_capacity(n),
    };
    for r in ImuStream::new(route, cfg, seed, n) {
        data.samples.push(r.sample);
        data.states.push(r.state);
        data.biases.push(r.bias);
    }
    data
}

/// One odometry reading with the truth behind it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OdometryRecord {
    /// The reading; its pose integrates the previous readings' speeds exactly (as arcs).
    pub odometry: WheelOdometry,
    /// Whether the wheels were slipping.
    pub slipping: bool,
    /// The true state.
    pub state: RobotState,
}

/// Simulates wheel odometry: `v̂ = (1 + e_v)(1 + slip)·v + n_v`, `ω̂ = (1 + e_ω)·ω + n_ω`;
/// slips are a Poisson process of events of fixed duration.
pub(crate) fn simulate_odometry(
    route: &Route,
    cfg: &OdometryConfig,
    seed: u64,
    n: usize,
) -> Vec<OdometryRecord> {
    let mut rng = noise::stream(seed, STREAM_ODOMETRY);
    let dt = 1.0 / cfg.rate_hz;
    let p_slip_start = 1.0 - (-cfg.slip_rate_hz * dt).exp();
    let mut slip_until_s = f64::NEG_INFINITY;
    let mut pose = Se2::identity();
    let mut out: Vec<OdometryRecord> = Vec::with_capacity(n);
    for k in 0..n {
        let t = sample_time(k, cfg.rate_hz);
        let t_s = t.as_secs_f64();
        if let Some(prev) = out.last() {
            let h = t.seconds_since(prev.odometry.t);
            let o = &prev.odometry;
            pose = pose.compose(&Se2::exp(&Vector3::new(
                o.forward_m_s * h,
                0.0,
                o.yaw_rate_rad_s * h,
            )));
        }
        let state = route.state_at(t);
        let start_slip = rng.random::<f64>() < p_slip_start;
        if start_slip && t_s >= slip_until_s {
            slip_until_s = t_s + cfg.slip_duration_s;
        }
        let slipping = t_s < slip_until_s;
        let slip = if slipping { cfg.slip_fraction } else { 0.0 };
        let (nv, nw) = (noise::gaussian(&mut rng), noise::gaussian(&mut rng));
        let forward_m_s = (1.0 + cfg.speed_scale_error) * (1.0 + slip) * state.speed_m_s()
            + cfg.speed_sigma_m_s * nv;
        let yaw_rate_rad_s =
            (1.0 + cfg.yaw_rate_scale_error) * state.yaw_rate_rad_s + cfg.yaw_rate_sigma_rad_s * nw;
        out.push(OdometryRecord {
            odometry: WheelOdometry { t, odom_from_base: pose, forward_m_s, yaw_rate_rad_s },
            slipping,
            state,
        });
    }
    out
}

/// One detection with the truth behind it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DetectionRecord {
    /// The detection (range–bearing to the trunk centre, diameter as extent).
    pub detection: Detection,
    /// The landmark detected, `None` for clutter.
    pub landmark: Option<u32>,
}

fn wrap(a: f64) -> f64 {
    (a + PI).rem_euclid(TAU) - PI
}

/// Simulates the pole/tree detector: each landmark within range whose centre is not hidden
/// behind another object (a ray from the sensor towards the centre hits it first) is detected
/// with probability p_D, with Gaussian range, bearing and diameter noise; plus Poisson clutter
/// uniform over `[0.5, max range] × [−π, π)`.
pub(crate) fn simulate_detections(
    world: &World,
    route: &Route,
    cfg: &DetectorConfig,
    seed: u64,
    n_scans: usize,
) -> Result<Vec<DetectionRecord>, SimError> {
    let mut rng = noise::stream(seed, STREAM_DETECTOR);
    let covariance =
        Matrix2::new(cfg.range_sigma_m.powi(2), 0.0, 0.0, cfg.bearing_sigma_rad.powi(2));
    let mut out = Vec::new();
    for k in 0..n_scans {
        let t = sample_time(k, cfg.rate_hz);
        let t_s = t.as_secs_f64();
        let pose = route.state_at(t).world_from_body;
        let o = Point2::from(*pose.translation());
        for (i, l) in world.landmarks.iter().enumerate() {
            // Draw every landmark's numbers every scan: one landmark's visibility never shifts
            // another's noise.
            let (u, zr, zb, zd) = (
                rng.random::<f64>(),
                noise::gaussian(&mut rng),
                noise::gaussian(&mut rng),
                noise::gaussian(&mut rng),
            );
            let v = l.center - o;
            let range = v.norm();
            if range > cfg.max_range_m || range <= l.radius_m {
                continue;
            }
            let d: Vector2<f64> = v / range;
            let (_, hit) = world.cast(&o, &d, t_s, true);
            if hit != Hit::Landmark(i as u32) || u >= cfg.detection_probability {
                continue;
            }
            let measurement = Measurement::RangeBearing {
                range_m: (range + cfg.range_sigma_m * zr).max(0.0),
                bearing_rad: wrap(v.y.atan2(v.x) - pose.angle_rad() + cfg.bearing_sigma_rad * zb),
                covariance,
            };
            let extent = (2.0 * l.radius_m + cfg.diameter_sigma_m * zd).max(0.01);
            out.push(DetectionRecord {
                detection: Detection::new(t, measurement, Some(extent))?,
                landmark: Some(i as u32),
            });
        }
        for _ in 0..noise::poisson(&mut rng, cfg.clutter_rate) {
            let measurement = Measurement::RangeBearing {
                range_m: noise::uniform(&mut rng, 0.5, cfg.max_range_m.max(0.5)),
                bearing_rad: noise::uniform(&mut rng, -PI, PI),
                covariance,
            };
            let extent = noise::uniform(&mut rng, 0.1, 0.8);
            out.push(DetectionRecord {
                detection: Detection::new(t, measurement, Some(extent))?,
                landmark: None,
            });
        }
    }
    Ok(out)
}
