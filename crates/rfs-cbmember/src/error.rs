//! The error type of `rfs-cbmember`. Every variant carries the offending value and says what
//! to do.

/// Why a filter could not be built or stepped.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CbmemberError {
    /// A configuration value is out of its range.
    #[error("{what} = {value} is invalid: it must be {expected}")]
    InvalidConfig {
        /// The parameter.
        what: &'static str,
        /// Its value, as given.
        value: String,
        /// The range it must lie in.
        expected: &'static str,
    },
    /// A measurement has a non-finite coordinate.
    #[error(
        "measurement {index} of the scan has a non-finite coordinate {value:?}; drop it or fix the source"
    )]
    NonFiniteMeasurement {
        /// Its index in the measurement set.
        index: usize,
        /// Its coordinates.
        value: Vec<f64>,
    },
    /// A prediction went backwards in time.
    #[error("predict to {to} is not after the filter's time {from}; predict forwards only")]
    TimeNotIncreasing {
        /// The filter's time.
        from: String,
        /// The requested time.
        to: String,
    },
    /// A covariance lost positive definiteness (a model produced a bad Q, R or birth covariance).
    #[error(
        "the {what} covariance is not positive definite (track label {label}); check the model's noise matrices"
    )]
    NotPositiveDefinite {
        /// Which covariance.
        what: &'static str,
        /// The track concerned.
        label: u64,
    },
    /// A probability given by a model is outside [0, 1] or not finite.
    #[error(
        "the {what} probability {value} is outside [0, 1]; the model must return a probability"
    )]
    InvalidProbability {
        /// Which probability.
        what: &'static str,
        /// Its value.
        value: f64,
    },
    /// The clutter intensity is negative or not finite.
    #[error("the clutter intensity {value} at a measurement is negative or not finite")]
    InvalidClutter {
        /// Its value.
        value: f64,
    },
}
