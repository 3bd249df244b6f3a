#![doc = include_str!("../README.md")]
#![warn(missing_docs)]

pub mod config;
pub mod error;
pub mod lidar;
mod noise;
pub mod output;
pub mod route;
mod scenarios;
pub mod sensors;
pub mod tracking;
pub mod world;

use std::path::Path;

pub use config::{DetectorConfig, ImuConfig, LidarConfig, OdometryConfig, Scenario, SimConfig};
pub use error::SimError;
pub use lidar::{Beam, Return, Sweep};
pub use output::Summary;
pub use route::{RobotState, Route, Stop};
pub use sensors::{DetectionRecord, ImuData, ImuRecord, ImuStream, OdometryRecord, ideal_imu};
pub use world::{Agent, AgentKind, Hit, Landmark, LandmarkKind, Segment, SegmentKind, World};

/// A configured simulation: the world, the route and the sensor models. Every stream is a pure
/// function of the configuration and the seed.
#[derive(Clone, Debug)]
pub struct Simulation {
    config: SimConfig,
    world: World,
    route: Route,
    speed_bound_m_s: f64,
}

impl Simulation {
    /// Builds the scenario's world and route after validating `config`.
    pub fn new(config: SimConfig) -> Result<Self, SimError> {
        config.validate()?;
        let (world, route) = scenarios::build(config.scenario, config.seed);
        let (max_speed, _) = route.speed_and_yaw_rate_bounds();
        Ok(Self { config, world, route, speed_bound_m_s: max_speed * 1.01 + 1e-3 })
    }
    /// The configuration.
    pub fn config(&self) -> &SimConfig {
        &self.config
    }
    /// The world.
    pub fn world(&self) -> &World {
        &self.world
    }
    /// The robot's route (its ground-truth motion at any time).
    pub fn route(&self) -> &Route {
        &self.route
    }
    /// Number of LiDAR sweeps in the duration.
    pub fn n_sweeps(&self) -> usize {
        sensors::n_samples(self.config.duration_s, self.config.lidar.rate_hz)
    }
    /// Number of IMU samples.
    pub fn n_imu_samples(&self) -> usize {
        sensors::n_samples(self.config.duration_s, self.config.imu.rate_hz)
    }
    /// Number of odometry readings.
    pub fn n_odometry_samples(&self) -> usize {
        sensors::n_samples(self.config.duration_s, self.config.odometry.rate_hz)
    }
    /// Sweep `index`.
    pub fn sweep(&self, index: usize) -> Result<Sweep, SimError> {
        let n_sweeps = self.n_sweeps();
        if index >= n_sweeps {
            return Err(SimError::NoSuchSweep { index, n_sweeps });
        }
        Ok(lidar::simulate_sweep(
            &self.world,
            &self.route,
            self.speed_bound_m_s,
            &self.config.lidar,
            self.config.seed,
            index,
        ))
    }
    /// The IMU stream and its truth.
    pub fn imu(&self) -> ImuData {
        sensors::simulate_imu(&self.route, &self.config.imu, self.config.seed, self.n_imu_samples())
    }
    /// The IMU stream and its truth, simulated sample by sample as it is consumed (the same
    /// samples as [`Simulation::imu`]).
    pub fn imu_stream(&self) -> sensors::ImuStream<'_> {
        sensors::ImuStream::new(
            &self.route,
            &self.config.imu,
            self.config.seed,
            self.n_imu_samples(),
        )
    }
    /// The odometry stream and its truth.
    pub fn odometry(&self) -> Vec<OdometryRecord> {
        sensors::simulate_odometry(
            &self.route,
            &self.config.odometry,
            self.config.seed,
            self.n_odometry_samples(),
        )
    }
    /// The landmark detections and their truth.
    pub fn detections(&self) -> Result<Vec<DetectionRecord>, SimError> {
        let n = sensors::n_samples(self.config.duration_s, self.config.detector.rate_hz);
        sensors::simulate_detections(
            &self.world,
            &self.route,
            &self.config.detector,
            self.config.seed,
            n,
        )
    }
    /// Writes the dataset folder (README.md, "Folder format"), creating `dir` if needed.
    pub fn write_to(&self, dir: &Path) -> Result<Summary, SimError> {
        output::write_dataset(self, dir)
    }
}
