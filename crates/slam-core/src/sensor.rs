//! Sensor data: IMU samples and biases, timed point clouds, wheel odometry, detections.
//!
//! These types only hold and validate data; reading files is `slam-datasets`' job.

use nalgebra::{Matrix2, Matrix3, Point3, Vector2, Vector3, Vector6};

use crate::error::DataError;
use crate::lie::Se2;
use crate::time::Timestamp;

/// One IMU reading: specific force and angular rate in the IMU frame.
///
/// `accel_m_s2` is **specific force** (theory.md §A.1): a level IMU at rest in a Z-up world
/// reads about `(0, 0, +9.81)`.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct ImuSample {
    /// Sample time.
    pub t: Timestamp,
    /// Specific force (m/s²).
    pub accel_m_s2: Vector3<f64>,
    /// Angular rate (rad/s).
    pub gyro_rad_s: Vector3<f64>,
}

impl ImuSample {
    /// Checks that every component is finite.
    pub fn validate(&self, index: usize) -> Result<(), DataError> {
        if self.accel_m_s2.iter().chain(self.gyro_rad_s.iter()).all(|v| v.is_finite()) {
            Ok(())
        } else {
            Err(DataError::NonFinite { what: "IMU sample", index })
        }
    }
}

/// Checks a sequence of IMU samples: finite values and strictly increasing times.
pub fn validate_imu_samples(samples: &[ImuSample]) -> Result<(), DataError> {
    for (i, s) in samples.iter().enumerate() {
        s.validate(i)?;
        if i > 0 && s.t <= samples[i - 1].t {
            return Err(DataError::NonMonotonicTime {
                what: "IMU samples",
                index: i,
                prev: samples[i - 1].t,
                got: s.t,
            });
        }
    }
    Ok(())
}

/// Accelerometer and gyroscope biases (the estimate subtracted from raw readings).
///
/// As a 6-vector the order is `[acc; gyro]` (GTSAM's `imuBias::ConstantBias::vector()`).
#[derive(Clone, Copy, Debug, PartialEq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct ImuBias {
    /// Accelerometer bias (m/s²).
    pub accel_m_s2: Vector3<f64>,
    /// Gyroscope bias (rad/s).
    pub gyro_rad_s: Vector3<f64>,
}

impl ImuBias {
    /// From its parts.
    pub fn new(accel_m_s2: Vector3<f64>, gyro_rad_s: Vector3<f64>) -> Self {
        Self { accel_m_s2, gyro_rad_s }
    }
    /// Zero bias.
    pub fn zero() -> Self {
        Self::default()
    }
    /// `[acc; gyro]`.
    pub fn to_vector(&self) -> Vector6<f64> {
        let (a, g) = (self.accel_m_s2, self.gyro_rad_s);
        Vector6::new(a.x, a.y, a.z, g.x, g.y, g.z)
    }
    /// From `[acc; gyro]`.
    pub fn from_vector(v: &Vector6<f64>) -> Self {
        Self {
            accel_m_s2: v.fixed_rows::<3>(0).into_owned(),
            gyro_rad_s: v.fixed_rows::<3>(3).into_owned(),
        }
    }
    /// Bias-corrected readings `(ã − b_a, ω̃ − b_g)`.
    pub fn correct(&self, sample: &ImuSample) -> (Vector3<f64>, Vector3<f64>) {
        (sample.accel_m_s2 - self.accel_m_s2, sample.gyro_rad_s - self.gyro_rad_s)
    }
}

/// A point measured at its own time, in the sensor frame at that time.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct TimedPoint {
    /// Time the point was measured.
    pub t: Timestamp,
    /// Position in the sensor frame at `t` (m); planar scanners use `z = 0`.
    pub p_in_sensor: Point3<f64>,
}

/// One sweep of a scanning range sensor: points with per-point times, not yet deskewed.
#[derive(Clone, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct TimedScan {
    /// The time that names the scan (the driver's stamp; often the start or end of the sweep).
    pub stamp: Timestamp,
    /// The points, in acquisition order.
    pub points: Vec<TimedPoint>,
}

impl TimedScan {
    /// Builds a scan after checking that every coordinate is finite. Point times may be in any
    /// order (some drivers interleave lasers) and need not bracket `stamp`.
    pub fn new(stamp: Timestamp, points: Vec<TimedPoint>) -> Result<Self, DataError> {
        if let Some(index) =
            points.iter().position(|p| p.p_in_sensor.iter().any(|v| !v.is_finite()))
        {
            return Err(DataError::NonFinite { what: "scan point", index });
        }
        Ok(Self { stamp, points })
    }
    /// Number of points.
    pub fn len(&self) -> usize {
        self.points.len()
    }
    /// Whether the scan has no points.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }
    /// Earliest and latest point time; an error for an empty scan.
    pub fn time_span(&self) -> Result<(Timestamp, Timestamp), DataError> {
        let mut it = self.points.iter().map(|p| p.t);
        let first = it.next().ok_or(DataError::Empty { what: "scan" })?;
        Ok(it.fold((first, first), |(lo, hi), t| (lo.min(t), hi.max(t))))
    }
}

/// A wheel-odometry reading: the accumulated planar pose in the odometry frame and the
/// measured velocities.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WheelOdometry {
    /// Reading time.
    pub t: Timestamp,
    /// Accumulated pose of the base in the odometry frame (drifts; only differences matter).
    pub odom_from_base: Se2,
    /// Forward speed (m/s).
    pub forward_m_s: f64,
    /// Yaw rate (rad/s).
    pub yaw_rate_rad_s: f64,
}

/// What a detector measured of one object, in the sensor frame, with its covariance.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Measurement {
    /// Range and bearing of a point target in the sensor's plane; bearing counter-clockwise
    /// from the sensor x axis.
    RangeBearing {
        /// Range (m).
        range_m: f64,
        /// Bearing (rad).
        bearing_rad: f64,
        /// Covariance of `(range, bearing)`.
        covariance: Matrix2<f64>,
    },
    /// A planar position in the sensor frame.
    Position2 {
        /// Position (m).
        p_in_sensor: Vector2<f64>,
        /// Covariance.
        covariance: Matrix2<f64>,
    },
    /// A 3-D position in the sensor frame.
    Position3 {
        /// Position (m).
        p_in_sensor: Vector3<f64>,
        /// Covariance.
        covariance: Matrix3<f64>,
    },
}

/// One detection of an object (a tree, a pole, a cluster of points) by a sensor.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Detection {
    /// Time of the detection.
    pub t: Timestamp,
    /// The measurement and its covariance.
    pub measurement: Measurement,
    /// Size of the object when the detector gives one (e.g. a trunk diameter), in metres.
    pub extent_m: Option<f64>,
}

fn is_spd2(m: &Matrix2<f64>) -> bool {
    m.iter().all(|v| v.is_finite())
        && (m[(0, 1)] - m[(1, 0)]).abs() <= 1e-12 * m.amax().max(1.0)
        && m.cholesky().is_some()
}

impl Detection {
    /// Builds a detection after checking that the values are finite, a range is non-negative
    /// and the covariance is symmetric positive definite.
    pub fn new(
        t: Timestamp,
        measurement: Measurement,
        extent_m: Option<f64>,
    ) -> Result<Self, DataError> {
        let what = "detection";
        let ok_values = match &measurement {
            Measurement::RangeBearing { range_m, bearing_rad, .. } => {
                range_m.is_finite() && *range_m >= 0.0 && bearing_rad.is_finite()
            }
            Measurement::Position2 { p_in_sensor, .. } => p_in_sensor.iter().all(|v| v.is_finite()),
            Measurement::Position3 { p_in_sensor, .. } => p_in_sensor.iter().all(|v| v.is_finite()),
        };
        if !ok_values || extent_m.is_some_and(|e| !e.is_finite() || e < 0.0) {
            return Err(DataError::NonFinite { what, index: 0 });
        }
        let ok_cov = match &measurement {
            Measurement::RangeBearing { covariance, .. }
            | Measurement::Position2 { covariance, .. } => is_spd2(covariance),
            Measurement::Position3 { covariance, .. } => {
                covariance.iter().all(|v| v.is_finite())
                    && (covariance - covariance.transpose()).amax()
                        <= 1e-12 * covariance.amax().max(1.0)
                    && covariance.cholesky().is_some()
            }
        };
        if !ok_cov {
            return Err(DataError::NotPositiveDefinite { what });
        }
        Ok(Self { t, measurement, extent_m })
    }
}
