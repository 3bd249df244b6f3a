//! The errors of imu-preint. Every variant carries the offending value.

use slam_core::{NoiseModelError, Timestamp};

/// ` (t = …)` for a known time.
fn at(t: &Option<Timestamp>) -> String {
    t.map(|t| format!(" (t = {t})")).unwrap_or_default()
}

/// Why IMU data could not be pre-integrated, a parameter was refused, or a factor or motion
/// model could not be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PreintError {
    /// A sample with a NaN or infinite reading.
    #[error(
        "IMU sample {index}{} has a non-finite reading: accel {accel_m_s2:?} m/s², gyro \
         {gyro_rad_s:?} rad/s; drop or repair the sample",
        at(.t)
    )]
    NonFiniteSample {
        /// Index of the sample (in the slice given, or the number integrated before it).
        index: usize,
        /// Its time, when it came with one.
        t: Option<Timestamp>,
        /// Its specific force.
        accel_m_s2: [f64; 3],
        /// Its angular rate.
        gyro_rad_s: [f64; 3],
    },
    /// A time step that is not positive and finite.
    #[error(
        "IMU sample {index}: the time step {dt_s} s is not positive and finite (GTSAM rejects dt <= \
         0 too); check the sample times"
    )]
    BadTimeStep {
        /// Index of the sample (the number integrated before it).
        index: usize,
        /// The time step (s).
        dt_s: f64,
    },
    /// Sample times that do not increase.
    #[error(
        "IMU sample {index} at {got} does not come after sample {prev_index} at {prev}; sort the \
         samples by time and drop duplicates"
    )]
    NonIncreasingTime {
        /// Index of the offending sample.
        index: usize,
        /// Index of the sample before it.
        prev_index: usize,
        /// Time of the sample before it.
        prev: Timestamp,
        /// Its time.
        got: Timestamp,
    },
    /// No samples where some are needed.
    #[error("no IMU samples to integrate: {what}")]
    NoSamples {
        /// What needed them.
        what: &'static str,
    },
    /// An interval whose end is not after its start.
    #[error(
        "the interval [{start}, {end}] is empty or reversed; its end must come after its start"
    )]
    EmptyInterval {
        /// Start.
        start: Timestamp,
        /// End.
        end: Timestamp,
    },
    /// An interval that the samples do not cover.
    #[error(
        "the interval [{start}, {end}] is not covered by the IMU samples, which span [{first}, \
         {last}]: the first sample must be at or before the start and the last at or after the end"
    )]
    NotCovered {
        /// Start of the interval.
        start: Timestamp,
        /// End of the interval.
        end: Timestamp,
        /// First sample time.
        first: Timestamp,
        /// Last sample time.
        last: Timestamp,
    },
    /// A time outside a motion model's interval.
    #[error("time {t} is outside the IMU motion's interval [{start}, {end}]")]
    OutsideInterval {
        /// The requested time.
        t: Timestamp,
        /// Start of the interval.
        start: Timestamp,
        /// End of the interval.
        end: Timestamp,
    },
    /// A scalar parameter outside its domain.
    #[error("{name} = {value} is invalid: it must be {requirement}")]
    BadParameter {
        /// The parameter.
        name: &'static str,
        /// Its value.
        value: f64,
        /// What it must be.
        requirement: &'static str,
    },
    /// A covariance that is not finite, symmetric and positive semi-definite.
    #[error(
        "{name} is not a finite symmetric positive semi-definite 3×3 matrix ({reason}); pass \
         σ²·I₃ for a noise density σ"
    )]
    BadCovariance {
        /// Which covariance.
        name: &'static str,
        /// What is wrong with it.
        reason: String,
    },
    /// A pose, state or bias with a non-finite component.
    #[error("{what} has a non-finite component")]
    NonFinite {
        /// What.
        what: &'static str,
    },
    /// A factor built from a pre-integration of zero duration.
    #[error(
        "nothing has been integrated (Δt = 0, covariance 0): integrate samples before building a \
         factor"
    )]
    NothingIntegrated,
    /// The residual covariance is not positive definite.
    #[error(
        "the residual covariance is not positive definite ({0}); use positive accelerometer and \
         gyroscope noise densities (and, for position, a positive integration density)"
    )]
    NoiseModel(#[from] NoiseModelError),
}
