//! The error types of `slam-core`, one per domain. Each variant carries the offending value.

use crate::graph::KeyId;
use crate::time::Timestamp;

/// Errors from constructing Lie-group elements.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LieError {
    /// A value that must be finite was NaN or infinite.
    #[error("{what} contains a non-finite value")]
    NonFinite {
        /// What was being built.
        what: &'static str,
    },
    /// A matrix is not a rotation.
    #[error(
        "matrix is not a rotation: max |RᵀR − I| = {orthogonality_error:e}, det = {determinant}; \
         orthonormalize it first"
    )]
    NotARotation {
        /// `max |RᵀR − I|`.
        orthogonality_error: f64,
        /// `det R`.
        determinant: f64,
    },
    /// A quaternion with zero or non-finite norm.
    #[error("quaternion (w, x, y, z) = ({w}, {x}, {y}, {z}) has zero or non-finite norm")]
    BadQuaternion {
        /// w
        w: f64,
        /// x
        x: f64,
        /// y
        y: f64,
        /// z
        z: f64,
    },
}

/// Errors from time conversions and arithmetic.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TimeError {
    /// Seconds that are NaN or infinite.
    #[error("time {0} s is not finite")]
    NonFinite(f64),
    /// Seconds outside the ±292-year range of i64 nanoseconds.
    #[error("time {0} s is outside the representable range of i64 nanoseconds (±9.2e9 s)")]
    OutOfRange(f64),
    /// A decimal string that is not a number of seconds.
    #[error("'{text}' is not a decimal number of seconds: {reason}")]
    Parse {
        /// The input.
        text: String,
        /// What is wrong with it.
        reason: &'static str,
    },
    /// Arithmetic overflowed i64 nanoseconds.
    #[error("time arithmetic overflowed i64 nanoseconds")]
    Overflow,
}

/// Errors from validating sensor data and trajectories.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DataError {
    /// Timestamps that do not increase.
    #[error(
        "{what}: timestamp at index {index} ({got}) does not increase over the previous one \
         ({prev}); sort the input or drop duplicates"
    )]
    NonMonotonicTime {
        /// What sequence.
        what: &'static str,
        /// Index of the offending element.
        index: usize,
        /// Previous timestamp.
        prev: Timestamp,
        /// Offending timestamp.
        got: Timestamp,
    },
    /// A non-finite value.
    #[error("{what}: non-finite value at index {index}")]
    NonFinite {
        /// What sequence or field.
        what: &'static str,
        /// Index of the offending element.
        index: usize,
    },
    /// An empty sequence where at least one element is required.
    #[error("{what} is empty")]
    Empty {
        /// What sequence.
        what: &'static str,
    },
    /// A covariance that is not symmetric positive definite.
    #[error("{what}: covariance is not symmetric positive definite")]
    NotPositiveDefinite {
        /// What measurement.
        what: &'static str,
    },
    /// A time outside the span of the data.
    #[error("{what}: time {t} is outside the span [{start}, {end}]")]
    OutOfSpan {
        /// What sequence.
        what: &'static str,
        /// The requested time.
        t: Timestamp,
        /// First time.
        start: Timestamp,
        /// Last time.
        end: Timestamp,
    },
}

/// Errors from building a noise model.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum NoiseModelError {
    /// The matrix is not square.
    #[error("information matrix is {rows}×{cols}, not square")]
    NotSquare {
        /// Rows.
        rows: usize,
        /// Columns.
        cols: usize,
    },
    /// Zero-dimensional model.
    #[error("noise model has dimension 0")]
    Empty,
    /// A non-finite entry.
    #[error("entry ({row}, {col}) = {value} is not finite")]
    NonFinite {
        /// Row.
        row: usize,
        /// Column.
        col: usize,
        /// Value.
        value: f64,
    },
    /// Asymmetric matrix.
    #[error("matrix is not symmetric: ({row}, {col}) = {upper} but ({col}, {row}) = {lower}")]
    NotSymmetric {
        /// Row of the upper entry.
        row: usize,
        /// Column of the upper entry.
        col: usize,
        /// Upper entry.
        upper: f64,
        /// Lower entry.
        lower: f64,
    },
    /// Not positive definite (Cholesky failed).
    #[error(
        "matrix is not positive definite (smallest eigenvalue {min_eigenvalue:e}); fix the input \
         or repair it to the nearest positive-definite matrix explicitly"
    )]
    NotPositiveDefinite {
        /// Smallest eigenvalue.
        min_eigenvalue: f64,
    },
    /// A standard deviation that is not positive and finite.
    #[error("sigma[{index}] = {value} must be positive and finite")]
    BadSigma {
        /// Index.
        index: usize,
        /// Value.
        value: f64,
    },
}

/// Errors from a robust-kernel specification.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RobustKernelError {
    /// The parameter is not positive and finite.
    #[error("robust kernel parameter {0} must be positive and finite")]
    BadParameter(f64),
    /// An unknown name or malformed `name:param` string.
    #[error(
        "'{0}' is not a robust kernel; expected none, huber:K, cauchy:K, geman-mcclure:K or dcs:K"
    )]
    Parse(String),
}

/// Errors from looking up variables.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ValuesError {
    /// No variable with this key.
    #[error("no variable {key} in the values")]
    Missing {
        /// The key.
        key: KeyId,
    },
    /// The key holds a variable of another type.
    #[error("variable {key} is a {stored}, not a {requested}")]
    WrongType {
        /// The key.
        key: KeyId,
        /// Type stored.
        stored: &'static str,
        /// Type requested.
        requested: &'static str,
    },
    /// The key is already present.
    #[error("variable {key} is already present")]
    Duplicate {
        /// The key.
        key: KeyId,
    },
    /// A tangent increment of the wrong length.
    #[error("increment for {key} has length {got}, the variable has dimension {expected}")]
    DimensionMismatch {
        /// The key.
        key: KeyId,
        /// Dimension of the variable.
        expected: usize,
        /// Length given.
        got: usize,
    },
}

/// Errors from evaluating a factor.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FactorError {
    /// A variable lookup failed.
    #[error(transparent)]
    Values(#[from] ValuesError),
    /// Buffers of the wrong shape were passed.
    #[error("factor buffers have the wrong shape: {0}")]
    Shape(String),
    /// The residual is not finite at this linearisation point.
    #[error("factor on {keys:?} has a non-finite residual")]
    NonFinite {
        /// The keys of the factor.
        keys: Vec<KeyId>,
    },
}
