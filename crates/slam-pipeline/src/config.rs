//! The typed configuration of the pipeline (a TOML file for `slam run --config`), with the
//! documented defaults that `slam run` uses when no file is given.
//!
//! Every table and key is optional; unknown keys are an error (`deny_unknown_fields`), so a
//! typo cannot silently fall back to a default. The defaults are the ones that run every shared
//! log (CARMEN Intel, ACES, the simulator's scenarios) without per-dataset tuning.
//!
//! ```toml
//! variant = "lloa-pgo"
//!
//! [motion]
//! use_wheel_odometry = true
//! max_odometry_gap_s = 1.0
//! max_odometry_wait_s = 0.5
//!
//! [deskew]
//! motion = "auto"
//! velocity_baseline_s = 0.1
//!
//! [imu]
//! tie_sigmas = [0.005, 0.005, 0.001, 0.001, 0.001, 0.01]
//! initial_velocity_sigma_m_s = 1.0
//! initial_accel_bias_sigma_m_s2 = 0.1
//! initial_gyro_bias_sigma_rad_s = 0.02
//! nonholonomic_sigmas_m_s = [0.05, 0.05]
//! local_map_edges = 20
//! max_imu_wait_s = 0.5
//!
//! [graph]
//! odometry_sigmas = [0.02, 0.02, 0.01]
//! odometry_information_scale = 1.0
//! odometry_sigma_floor = [0.01, 0.01, 0.005]
//! loop_sigma_floor = [0.05, 0.05, 0.02]
//! loop_kernel = "huber"
//! loop_kernel_width = 1.0
//! prior_sigma = 0.001
//! final_iterations = 10
//!
//! [occupancy]
//! resolution_m = 0.05
//! ```

use serde::{Deserialize, Serialize};

use crate::error::PipelineError;
use crate::occupancy::OccupancyConfig;

/// The model variants of architecture.md §5 (the paper's ablation), plus `lloa-pgo`, the
/// laser-only SLAM configuration of issue #10. A closed set: the variant is chosen here, not
/// looked up by name at run time.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Variant {
    /// Laser odometry only: constant-velocity motion, no loop closures (odometry edges are
    /// still recorded, so the graph can be written).
    Lloa,
    /// Laser odometry with loop closures and pose-graph optimisation.
    #[default]
    LloaPgo,
    /// IMU deskew and IMU factors between keyframes, PGO with loop closures.
    LloaImupiPgo,
    /// CBMeMBer map features and moving objects, PGO with loop closures.
    LloaPgoCbmember,
    /// Everything: IMU, CBMeMBer, PGO.
    LloaImupiPgoCbmember,
}

/// What a variant switches on.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Switches {
    /// IMU pre-integration: IMU deskew and IMU factors between keyframes.
    pub imu_preintegration: bool,
    /// The CBMeMBer filter on detections.
    pub cbmember: bool,
    /// Loop closures and pose-graph optimisation.
    pub pgo: bool,
}

impl Variant {
    /// Every variant, in the order of architecture.md §5 (with `lloa-pgo` after `lloa`).
    pub const ALL: [Variant; 5] = [
        Variant::Lloa,
        Variant::LloaPgo,
        Variant::LloaImupiPgo,
        Variant::LloaPgoCbmember,
        Variant::LloaImupiPgoCbmember,
    ];
    /// The name as written in configuration and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Variant::Lloa => "lloa",
            Variant::LloaPgo => "lloa-pgo",
            Variant::LloaImupiPgo => "lloa-imupi-pgo",
            Variant::LloaPgoCbmember => "lloa-pgo-cbmember",
            Variant::LloaImupiPgoCbmember => "lloa-imupi-pgo-cbmember",
        }
    }
    /// The stages the variant uses.
    pub fn switches(self) -> Switches {
        let (imu_preintegration, cbmember, pgo) = match self {
            Variant::Lloa => (false, false, false),
            Variant::LloaPgo => (false, false, true),
            Variant::LloaImupiPgo => (true, false, true),
            Variant::LloaPgoCbmember => (false, true, true),
            Variant::LloaImupiPgoCbmember => (true, true, true),
        };
        Switches { imu_preintegration, cbmember, pgo }
    }
}

/// How the motion guess between scans is made from wheel odometry.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MotionConfig {
    /// Use wheel odometry (the scan's embedded pose, else `Odometry` events interpolated to
    /// the scan's stamp) as the motion guess; when `false`, or when no odometry covers the
    /// scan, the front end predicts by itself. Default `true`.
    pub use_wheel_odometry: bool,
    /// Two odometry readings further apart than this (s) are not interpolated between (the
    /// guess is then left to the front end). Default 1.0 s.
    pub max_odometry_gap_s: f64,
    /// How long (s, in stream time) a scan may wait for the first odometry reading at or after
    /// its stamp before it is processed without a guess. Default 0.5 s.
    pub max_odometry_wait_s: f64,
}

impl Default for MotionConfig {
    fn default() -> Self {
        Self { use_wheel_odometry: true, max_odometry_gap_s: 1.0, max_odometry_wait_s: 0.5 }
    }
}

/// Where the sensor's motion over a sweep comes from when the sweep is deskewed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum DeskewMotion {
    /// With IMU pre-integration, the IMU propagated from the latest keyframe's estimated state
    /// and bias; else (or before the IMU's first keyframe) wheel odometry when its readings
    /// cover the sweep (and `motion.use_wheel_odometry` is on); else constant velocity.
    #[default]
    Auto,
    /// Constant velocity from the front end's last two scan poses (KISS-ICP's prior), even
    /// when wheel odometry covers the sweep.
    ConstantVelocity,
    /// No deskew: every point is taken as measured at the scan's stamp.
    Off,
}

/// Deskewing sweeps that carry per-point times (a sweep whose points all share one time,
/// CARMEN's, is processed as it is). The deskewed points are expressed in the sensor frame
/// at the scan's stamp, the time the trajectory gives the scan's pose at.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DeskewSettings {
    /// The motion source. Default `auto`.
    pub motion: DeskewMotion,
    /// The constant velocity is the mean twist between the newest scan and the newest one
    /// at least this much older (s) and at least two scans back. Default 0.1 s.
    pub velocity_baseline_s: f64,
}

impl Default for DeskewSettings {
    fn default() -> Self {
        Self { motion: DeskewMotion::Auto, velocity_baseline_s: 0.1 }
    }
}

/// The IMU in the graph (variants with IMU pre-integration): per keyframe a navigation state
/// (the base's attitude, position and velocity in the map frame, gravity along `−z`) and an IMU
/// bias, linked by the IMU stage's factor between consecutive keyframes and tied to the
/// keyframe's planar pose. The IMU's noise model is the IMU stage's (slam-cli's `[imu]`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct InertialSettings {
    /// Standard deviations `[roll, pitch, yaw (rad), x, y, z (m)]` of the tie between a
    /// keyframe's state and its planar pose: yaw, `x`, `y` say they are the same frame (tight),
    /// roll, pitch and `z` how far the base may leave the plane (a floor's tilt and bumps).
    /// Default `[0.005, 0.005, 0.001, 0.001, 0.001, 0.01]`.
    pub tie_sigmas: [f64; 6],
    /// Standard deviation (m/s) of the prior on the first state's velocity, which starts at
    /// zero: a static start, or a moving one the IMU factors and the ties correct within a few
    /// keyframes. Default 1.0.
    pub initial_velocity_sigma_m_s: f64,
    /// Standard deviation (m/s²) of the zero-mean prior on the first accelerometer bias.
    /// Default 0.1.
    pub initial_accel_bias_sigma_m_s2: f64,
    /// Standard deviation (rad/s) of the zero-mean prior on the first gyroscope bias.
    /// Default 0.02.
    pub initial_gyro_bias_sigma_rad_s: f64,
    /// Standard deviations (m/s) of the base's sideways and vertical velocity about zero at
    /// every keyframe with a state: a wheeled base does not slide (the non-holonomic
    /// constraint). Without it the velocity, which only the laser edges' positions pin down,
    /// is free to bend the trajectory within their covariance. Default `[0.05, 0.05]`.
    pub nonholonomic_sigmas_m_s: [f64; 2],
    /// Each keyframe is also tied to the `local_map_edges − 1` keyframes before its previous
    /// one by the front end's relative pose (its scan was registered against the local map
    /// they make), the registration's information shared among those edges; 0 or 1: the
    /// odometry edge alone. Default 20 (lidar-odometry's local map).
    pub local_map_edges: usize,
    /// How long (s, stream time) a scan may wait for the IMU to cover its sweep before it is
    /// processed with what there is. Default 0.5 s.
    pub max_imu_wait_s: f64,
}

impl Default for InertialSettings {
    fn default() -> Self {
        Self {
            tie_sigmas: [0.005, 0.005, 0.001, 0.001, 0.001, 0.01],
            initial_velocity_sigma_m_s: 1.0,
            initial_accel_bias_sigma_m_s2: 0.1,
            initial_gyro_bias_sigma_rad_s: 0.02,
            nonholonomic_sigmas_m_s: [0.05, 0.05],
            local_map_edges: 20,
            max_imu_wait_s: 0.5,
        }
    }
}

/// The robust kernel put on loop-closure edges.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LoopKernel {
    /// No kernel (a false closure pulls with its full weight; not recommended).
    None,
    /// Huber.
    Huber,
    /// Cauchy.
    Cauchy,
    /// Geman–McClure.
    GemanMcclure,
    /// Dynamic covariance scaling (Agarwal et al. 2013).
    Dcs,
}

/// The pose graph: odometry edges between consecutive keyframes, loop edges, the gauge prior.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GraphConfig {
    /// Standard deviations `[x (m), y (m), θ (rad)]` of the motion between keyframes as the
    /// motion model alone knows it: the information of an odometry edge whose registration
    /// gave none (fallback to the motion guess), and added to the registration's information
    /// otherwise, so that a direction the registration is blind to (a corridor's axis) is
    /// not free in the graph. Default `[0.02, 0.02, 0.01]`.
    pub odometry_sigmas: [f64; 3],
    /// Factor on the registration's information matrix for odometry edges. Default 1.0.
    pub odometry_information_scale: f64,
    /// Standard deviations `[x (m), y (m), θ (rad)]` added (as variances) to the covariance of
    /// every odometry edge: scan matching's own information (`JᵀJ/σ²`) ignores the map's
    /// errors and is far too confident over a keyframe step. Default `[0.01, 0.01, 0.005]`.
    pub odometry_sigma_floor: [f64; 3],
    /// The same for loop edges. Default `[0.05, 0.05, 0.02]`.
    pub loop_sigma_floor: [f64; 3],
    /// Factor on the loop closer's information matrix for loop edges. Default 1.0.
    pub loop_information_scale: f64,
    /// Robust kernel of loop edges. Default Huber: convex, so a true closure found with a
    /// large residual still pulls the graph into place (a redescending kernel such as Cauchy
    /// would leave it unweighted from the start), while a false one pulls with a bounded force.
    pub loop_kernel: LoopKernel,
    /// Its width (in units of the whitened residual, `√(rᵀΩr)`). Default 1.0.
    pub loop_kernel_width: f64,
    /// Standard deviation (m and rad) of the prior that fixes the first keyframe (the gauge).
    /// Default 0.001.
    pub prior_sigma: f64,
    /// With an incremental optimiser: at most this many further iterations (updates with no
    /// new factor, each relinearising what moved) at the end of the run, until one converges.
    /// Default 10.
    pub final_iterations: usize,
}

impl Default for GraphConfig {
    fn default() -> Self {
        Self {
            odometry_sigmas: [0.02, 0.02, 0.01],
            odometry_information_scale: 1.0,
            odometry_sigma_floor: [0.01, 0.01, 0.005],
            loop_sigma_floor: [0.05, 0.05, 0.02],
            loop_information_scale: 1.0,
            loop_kernel: LoopKernel::Huber,
            loop_kernel_width: 1.0,
            prior_sigma: 0.001,
            final_iterations: 10,
        }
    }
}

/// The whole configuration.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct PipelineConfig {
    /// The model variant. Default `lloa-pgo`.
    pub variant: Variant,
    /// The motion guess.
    pub motion: MotionConfig,
    /// Deskewing sweeps with per-point times.
    pub deskew: DeskewSettings,
    /// The IMU in the graph (IMU variants).
    pub imu: InertialSettings,
    /// The pose graph.
    pub graph: GraphConfig,
    /// The occupancy map.
    pub occupancy: OccupancyConfig,
}

fn positive(key: &'static str, value: f64) -> Result<(), PipelineError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(PipelineError::Config {
            key,
            value: value.to_string(),
            expected: "positive and finite",
        })
    }
}

impl PipelineConfig {
    /// Checks every value; the error names the key.
    pub fn validate(&self) -> Result<(), PipelineError> {
        positive("motion.max_odometry_gap_s", self.motion.max_odometry_gap_s)?;
        positive("deskew.velocity_baseline_s", self.deskew.velocity_baseline_s)?;
        for s in self.imu.tie_sigmas {
            positive("imu.tie_sigmas", s)?;
        }
        positive("imu.initial_velocity_sigma_m_s", self.imu.initial_velocity_sigma_m_s)?;
        positive("imu.initial_accel_bias_sigma_m_s2", self.imu.initial_accel_bias_sigma_m_s2)?;
        positive("imu.initial_gyro_bias_sigma_rad_s", self.imu.initial_gyro_bias_sigma_rad_s)?;
        for s in self.imu.nonholonomic_sigmas_m_s {
            positive("imu.nonholonomic_sigmas_m_s", s)?;
        }

        if !(self.imu.max_imu_wait_s.is_finite() && self.imu.max_imu_wait_s >= 0.0) {
            return Err(PipelineError::Config {
                key: "imu.max_imu_wait_s",
                value: self.imu.max_imu_wait_s.to_string(),
                expected: "non-negative and finite",
            });
        }
        if !(self.motion.max_odometry_wait_s.is_finite() && self.motion.max_odometry_wait_s >= 0.0)
        {
            return Err(PipelineError::Config {
                key: "motion.max_odometry_wait_s",
                value: self.motion.max_odometry_wait_s.to_string(),
                expected: "non-negative and finite",
            });
        }
        for s in self.graph.odometry_sigmas {
            positive("graph.odometry_sigmas", s)?;
        }
        for s in self.graph.odometry_sigma_floor.iter().chain(&self.graph.loop_sigma_floor) {
            if !(s.is_finite() && *s >= 0.0) {
                return Err(PipelineError::Config {
                    key: "graph.odometry_sigma_floor / graph.loop_sigma_floor",
                    value: s.to_string(),
                    expected: "non-negative and finite",
                });
            }
        }
        positive("graph.odometry_information_scale", self.graph.odometry_information_scale)?;
        positive("graph.loop_information_scale", self.graph.loop_information_scale)?;
        positive("graph.loop_kernel_width", self.graph.loop_kernel_width)?;
        positive("graph.prior_sigma", self.graph.prior_sigma)?;
        self.occupancy.validate()
    }

    /// The robust kernel of loop edges.
    pub fn loop_kernel(&self) -> Result<slam_core::RobustKernel, PipelineError> {
        use slam_core::RobustKernel as K;
        let w = self.graph.loop_kernel_width;
        let kernel = match self.graph.loop_kernel {
            LoopKernel::None => Ok(K::none()),
            LoopKernel::Huber => K::huber(w),
            LoopKernel::Cauchy => K::cauchy(w),
            LoopKernel::GemanMcclure => K::geman_mcclure(w),
            LoopKernel::Dcs => K::dcs(w),
        };
        kernel.map_err(|e| PipelineError::Config {
            key: "graph.loop_kernel_width",
            value: format!("{w} ({e})"),
            expected: "a valid width for the kernel",
        })
    }
}
