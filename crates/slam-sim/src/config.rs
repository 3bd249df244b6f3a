//! Typed configuration: the scenario, the duration and every sensor's rate and noise model.

use core::fmt;
use core::str::FromStr;

use crate::error::SimError;

/// A named world and route.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Scenario {
    /// A 40 m × 30 m office floor: corridors, eight rooms with doors, a few pillars; the route
    /// is a figure-of-eight through the corridors (it crosses itself once per lap).
    Office,
    /// Open ground with about 60 trees (as Victoria Park), no walls; a figure-of-eight route.
    Park,
    /// The office with 20 moving agents (18 pedestrians, 2 carts) in the corridors.
    Crowd,
    /// A 100 m × 12 m ring of 2.5 m wide, feature-poor corridor.
    Corridor,
    /// The office driven fast: 1.8 m/s on the straights, corners peaking above 3 rad/s, two
    /// in-place spins per lap (a full turn in 3 s, peaking at 4.6 rad/s), sweeps at 10 Hz and
    /// a consumer-grade MEMS IMU ([`ImuConfig::consumer_mems`]): the case where a sweep's
    /// skew is largest and deskew matters most.
    Fast,
}

impl Scenario {
    /// Every scenario, in a fixed order.
    pub const ALL: [Scenario; 5] =
        [Scenario::Office, Scenario::Park, Scenario::Crowd, Scenario::Corridor, Scenario::Fast];

    /// The name used on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Scenario::Office => "office",
            Scenario::Park => "park",
            Scenario::Crowd => "crowd",
            Scenario::Corridor => "corridor",
            Scenario::Fast => "fast",
        }
    }
}

impl fmt::Display for Scenario {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Scenario {
    type Err = SimError;
    fn from_str(s: &str) -> Result<Self, SimError> {
        Scenario::ALL
            .into_iter()
            .find(|sc| sc.name() == s)
            .ok_or_else(|| SimError::UnknownScenario { name: s.to_owned() })
    }
}

/// The rotating 2D LiDAR (Hokuyo UTM-30LX-like ranges; 360° like an RPLIDAR/Ouster ring).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LidarConfig {
    /// Sweeps per second.
    pub rate_hz: f64,
    /// Beams per sweep, evenly over 360°; beam `k` has bearing `−π + 2πk/N` and fires at
    /// `t₀ + k/(N·f)` (rounded to the nanosecond).
    pub n_beams: usize,
    /// Returns beyond this range are reported as no return.
    pub max_range_m: f64,
    /// Standard deviation of the additive Gaussian range noise.
    pub range_sigma_m: f64,
    /// Reported ranges are rounded to this resolution (0 for none).
    pub range_resolution_m: f64,
    /// Probability that a beam which hit something returns nothing.
    pub dropout_probability: f64,
}

impl Default for LidarConfig {
    fn default() -> Self {
        Self {
            rate_hz: 20.0,
            n_beams: 1080,
            max_range_m: 30.0,
            range_sigma_m: 0.01,
            range_resolution_m: 0.001,
            dropout_probability: 0.01,
        }
    }
}

/// The 3D IMU: continuous-time densities of the Analog Devices ADIS16448 as calibrated for
/// the EuRoC MAV dataset (Kalibr's `imu.yaml` of EuRoC).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ImuConfig {
    /// Samples per second.
    pub rate_hz: f64,
    /// Accelerometer white-noise density (m/s²/√Hz).
    pub accel_noise_density: f64,
    /// Gyroscope white-noise density (rad/s/√Hz).
    pub gyro_noise_density: f64,
    /// Accelerometer bias random-walk density (m/s³/√Hz).
    pub accel_bias_random_walk: f64,
    /// Gyroscope bias random-walk density (rad/s²/√Hz).
    pub gyro_bias_random_walk: f64,
    /// Standard deviation of each component of the initial accelerometer bias (m/s²).
    pub accel_bias_initial_sigma_m_s2: f64,
    /// Standard deviation of each component of the initial gyroscope bias (rad/s).
    pub gyro_bias_initial_sigma_rad_s: f64,
    /// Gravity magnitude; gravity is `(0, 0, −g)` in the Z-up world.
    pub gravity_m_s2: f64,
}

impl Default for ImuConfig {
    fn default() -> Self {
        Self {
            rate_hz: 200.0,
            accel_noise_density: 2.0e-3,
            gyro_noise_density: 1.6968e-4,
            accel_bias_random_walk: 3.0e-3,
            gyro_bias_random_walk: 1.9393e-5,
            accel_bias_initial_sigma_m_s2: 0.02,
            gyro_bias_initial_sigma_rad_s: 2.0e-3,
            gravity_m_s2: 9.81,
        }
    }
}

impl ImuConfig {
    /// A consumer-grade MEMS IMU, noisier than the ADIS16448 of the default in every term:
    /// white noise `3e-3 m/s²/√Hz` and `3e-4 rad/s/√Hz` (the magnitudes of the datasheets of
    /// phone- and drone-class parts, Bosch BMI055/BMI088, InvenSense MPU-6000), bias random
    /// walks `6e-3 m/s³/√Hz` and `4e-5 rad/s²/√Hz`, initial biases of `0.05 m/s²` and
    /// `0.01 rad/s` (0.6°/s) per axis; 200 Hz.
    pub fn consumer_mems() -> Self {
        Self {
            rate_hz: 200.0,
            accel_noise_density: 3.0e-3,
            gyro_noise_density: 3.0e-4,
            accel_bias_random_walk: 6.0e-3,
            gyro_bias_random_walk: 4.0e-5,
            accel_bias_initial_sigma_m_s2: 0.05,
            gyro_bias_initial_sigma_rad_s: 0.01,
            gravity_m_s2: 9.81,
        }
    }

    /// The same rate with every noise, random walk and initial bias set to zero.
    pub fn noise_free(self) -> Self {
        Self {
            accel_noise_density: 0.0,
            gyro_noise_density: 0.0,
            accel_bias_random_walk: 0.0,
            gyro_bias_random_walk: 0.0,
            accel_bias_initial_sigma_m_s2: 0.0,
            gyro_bias_initial_sigma_rad_s: 0.0,
            ..self
        }
    }
}

/// Wheel odometry of a differential-drive base.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OdometryConfig {
    /// Readings per second.
    pub rate_hz: f64,
    /// Relative scale error of the forward speed (a wrong wheel radius): reading = (1 + e)·v.
    pub speed_scale_error: f64,
    /// Relative scale error of the yaw rate (a wrong wheel base): reading = (1 + e)·ω.
    pub yaw_rate_scale_error: f64,
    /// Standard deviation of the white noise on each speed reading (m/s).
    pub speed_sigma_m_s: f64,
    /// Standard deviation of the white noise on each yaw-rate reading (rad/s).
    pub yaw_rate_sigma_rad_s: f64,
    /// Mean number of slip events per second (a Poisson process).
    pub slip_rate_hz: f64,
    /// How long a slip event lasts (s).
    pub slip_duration_s: f64,
    /// During a slip the wheels over-report the speed by this fraction.
    pub slip_fraction: f64,
}

impl Default for OdometryConfig {
    fn default() -> Self {
        Self {
            rate_hz: 120.0,
            speed_scale_error: 0.02,
            yaw_rate_scale_error: -0.015,
            speed_sigma_m_s: 0.01,
            yaw_rate_sigma_rad_s: 0.005,
            slip_rate_hz: 0.02,
            slip_duration_s: 0.5,
            slip_fraction: 0.3,
        }
    }
}

/// The pole/tree detector (range and bearing to the trunk centre and a diameter).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DetectorConfig {
    /// Detection scans per second.
    pub rate_hz: f64,
    /// Landmarks farther than this are not detected.
    pub max_range_m: f64,
    /// Probability of detecting a visible landmark (p_D).
    pub detection_probability: f64,
    /// Range standard deviation (m).
    pub range_sigma_m: f64,
    /// Bearing standard deviation (rad).
    pub bearing_sigma_rad: f64,
    /// Diameter standard deviation (m).
    pub diameter_sigma_m: f64,
    /// Mean number of clutter detections per scan (Poisson, uniform in range and bearing).
    pub clutter_rate: f64,
}

impl Default for DetectorConfig {
    fn default() -> Self {
        Self {
            rate_hz: 5.0,
            max_range_m: 30.0,
            detection_probability: 0.9,
            range_sigma_m: 0.05,
            bearing_sigma_rad: 0.5_f64.to_radians(),
            diameter_sigma_m: 0.02,
            clutter_rate: 1.0,
        }
    }
}

/// Everything a simulation run depends on; with the seed it determines every output byte.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SimConfig {
    /// World and route.
    pub scenario: Scenario,
    /// Seed of every random draw.
    pub seed: u64,
    /// Simulated time (s).
    pub duration_s: f64,
    /// LiDAR model.
    pub lidar: LidarConfig,
    /// IMU model.
    pub imu: ImuConfig,
    /// Wheel-odometry model.
    pub odometry: OdometryConfig,
    /// Landmark-detector model.
    pub detector: DetectorConfig,
}

impl SimConfig {
    /// The defaults: 600 s (10 minutes) and the sensors' default models, except for
    /// [`Scenario::Fast`]: sweeps at 10 Hz and [`ImuConfig::consumer_mems`].
    pub fn new(scenario: Scenario, seed: u64) -> Self {
        let (lidar, imu) = match scenario {
            Scenario::Fast => (
                LidarConfig { rate_hz: 10.0, ..LidarConfig::default() },
                ImuConfig::consumer_mems(),
            ),
            _ => (LidarConfig::default(), ImuConfig::default()),
        };
        Self {
            scenario,
            seed,
            duration_s: 600.0,
            lidar,
            imu,
            odometry: OdometryConfig::default(),
            detector: DetectorConfig::default(),
        }
    }

    /// Checks every value; the first bad one is the error.
    pub fn validate(&self) -> Result<(), SimError> {
        if !(self.duration_s.is_finite() && self.duration_s > 0.0 && self.duration_s <= 1e6) {
            return Err(SimError::BadDuration { value: self.duration_s });
        }
        for (what, value) in [
            ("lidar rate", self.lidar.rate_hz),
            ("imu rate", self.imu.rate_hz),
            ("odometry rate", self.odometry.rate_hz),
            ("detector rate", self.detector.rate_hz),
        ] {
            if !(value.is_finite() && value > 0.0 && value <= 1e5) {
                return Err(SimError::BadRate { what, value });
            }
        }
        let non_negative = "finite and >= 0";
        let probability = "a probability in [0, 1]";
        let checks: [(&'static str, f64, bool, &'static str); 22] = [
            (
                "lidar.n_beams",
                self.lidar.n_beams as f64,
                (1..=100_000).contains(&self.lidar.n_beams),
                "between 1 and 100000",
            ),
            (
                "lidar.max_range_m",
                self.lidar.max_range_m,
                pos(self.lidar.max_range_m),
                "finite and > 0",
            ),
            (
                "lidar.range_sigma_m",
                self.lidar.range_sigma_m,
                nonneg(self.lidar.range_sigma_m),
                non_negative,
            ),
            (
                "lidar.range_resolution_m",
                self.lidar.range_resolution_m,
                nonneg(self.lidar.range_resolution_m),
                non_negative,
            ),
            (
                "lidar.dropout_probability",
                self.lidar.dropout_probability,
                prob(self.lidar.dropout_probability),
                probability,
            ),
            (
                "imu.accel_noise_density",
                self.imu.accel_noise_density,
                nonneg(self.imu.accel_noise_density),
                non_negative,
            ),
            (
                "imu.gyro_noise_density",
                self.imu.gyro_noise_density,
                nonneg(self.imu.gyro_noise_density),
                non_negative,
            ),
            (
                "imu.accel_bias_random_walk",
                self.imu.accel_bias_random_walk,
                nonneg(self.imu.accel_bias_random_walk),
                non_negative,
            ),
            (
                "imu.gyro_bias_random_walk",
                self.imu.gyro_bias_random_walk,
                nonneg(self.imu.gyro_bias_random_walk),
                non_negative,
            ),
            (
                "imu.accel_bias_initial_sigma_m_s2",
                self.imu.accel_bias_initial_sigma_m_s2,
                nonneg(self.imu.accel_bias_initial_sigma_m_s2),
                non_negative,
            ),
            (
                "imu.gyro_bias_initial_sigma_rad_s",
                self.imu.gyro_bias_initial_sigma_rad_s,
                nonneg(self.imu.gyro_bias_initial_sigma_rad_s),
                non_negative,
            ),
            (
                "imu.gravity_m_s2",
                self.imu.gravity_m_s2,
                nonneg(self.imu.gravity_m_s2),
                non_negative,
            ),
            (
                "odometry.speed_scale_error",
                self.odometry.speed_scale_error,
                self.odometry.speed_scale_error.abs() < 0.5,
                "in (-0.5, 0.5)",
            ),
            (
                "odometry.yaw_rate_scale_error",
                self.odometry.yaw_rate_scale_error,
                self.odometry.yaw_rate_scale_error.abs() < 0.5,
                "in (-0.5, 0.5)",
            ),
            (
                "odometry.speed_sigma_m_s",
                self.odometry.speed_sigma_m_s,
                nonneg(self.odometry.speed_sigma_m_s),
                non_negative,
            ),
            (
                "odometry.yaw_rate_sigma_rad_s",
                self.odometry.yaw_rate_sigma_rad_s,
                nonneg(self.odometry.yaw_rate_sigma_rad_s),
                non_negative,
            ),
            (
                "odometry.slip_rate_hz",
                self.odometry.slip_rate_hz,
                nonneg(self.odometry.slip_rate_hz),
                non_negative,
            ),
            (
                "odometry.slip_duration_s",
                self.odometry.slip_duration_s,
                nonneg(self.odometry.slip_duration_s),
                non_negative,
            ),
            (
                "detector.detection_probability",
                self.detector.detection_probability,
                prob(self.detector.detection_probability),
                probability,
            ),
            (
                "detector.range_sigma_m",
                self.detector.range_sigma_m,
                nonneg(self.detector.range_sigma_m),
                non_negative,
            ),
            (
                "detector.bearing_sigma_rad",
                self.detector.bearing_sigma_rad,
                pos(self.detector.bearing_sigma_rad),
                "finite and > 0 (it is a covariance)",
            ),
            (
                "detector.clutter_rate",
                self.detector.clutter_rate,
                nonneg(self.detector.clutter_rate) && self.detector.clutter_rate <= 1000.0,
                "finite, >= 0 and <= 1000",
            ),
        ];
        for (what, value, ok, expected) in checks {
            if !ok {
                return Err(SimError::BadParameter { what, value, expected });
            }
        }
        let more = [
            (
                "odometry.slip_fraction",
                self.odometry.slip_fraction,
                self.odometry.slip_fraction.is_finite() && self.odometry.slip_fraction.abs() < 1.0,
                "in (-1, 1)",
            ),
            (
                "detector.max_range_m",
                self.detector.max_range_m,
                pos(self.detector.max_range_m),
                "finite and > 0",
            ),
            (
                "detector.range_sigma_m",
                self.detector.range_sigma_m,
                pos(self.detector.range_sigma_m),
                "finite and > 0 (it is a covariance)",
            ),
            (
                "detector.diameter_sigma_m",
                self.detector.diameter_sigma_m,
                nonneg(self.detector.diameter_sigma_m),
                non_negative,
            ),
        ];
        for (what, value, ok, expected) in more {
            if !ok {
                return Err(SimError::BadParameter { what, value, expected });
            }
        }
        Ok(())
    }
}

fn pos(v: f64) -> bool {
    v.is_finite() && v > 0.0
}
fn nonneg(v: f64) -> bool {
    v.is_finite() && v >= 0.0
}
fn prob(v: f64) -> bool {
    (0.0..=1.0).contains(&v)
}
