//! The error type of the dataset readers: every variant names the file and, where there is one,
//! the 1-based line.

use slam_core::{TimeDelta, Timestamp};

/// Errors from reading or writing a dataset file.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DatasetError {
    /// The file could not be read or written.
    #[error("{file}: {message}")]
    Io {
        /// The path.
        file: String,
        /// The operating system's message.
        message: String,
    },
    /// A line that does not have the format's shape.
    #[error("{file}: line {line}: {reason}: `{text}`")]
    Malformed {
        /// The file (or the name the caller gave the text).
        file: String,
        /// 1-based line number.
        line: usize,
        /// What is wrong, and what the format expects.
        reason: String,
        /// The offending line (cut to 120 characters).
        text: String,
    },
    /// A field that is NaN or infinite.
    #[error("{file}: line {line}: field {field} ({name}) = {value} is not finite")]
    NonFinite {
        /// The file.
        file: String,
        /// 1-based line number.
        line: usize,
        /// 1-based field number.
        field: usize,
        /// The field's name in the format.
        name: &'static str,
        /// The value read.
        value: f64,
    },
    /// A timestamp that does not increase over the previous line's.
    #[error(
        "{file}: line {line}: timestamp {got} does not increase over the previous line's ({prev}); \
         sort the file by time (and, where times must increase, drop duplicate stamps)"
    )]
    NonMonotonicTime {
        /// The file.
        file: String,
        /// 1-based line number.
        line: usize,
        /// Previous timestamp.
        prev: Timestamp,
        /// Offending timestamp.
        got: Timestamp,
    },
    /// An event that comes after a later one was already released by a time-ordering stream
    /// (more than the reordering window late).
    #[error(
        "{file}: line {line}: time {got} is earlier than an event already released ({released}): \
         the record is more than the reordering window ({window}) out of time order; widen the \
         window or load the file in memory"
    )]
    OutOfOrder {
        /// The file.
        file: String,
        /// 1-based line number.
        line: usize,
        /// The record's time.
        got: Timestamp,
        /// The latest time already released.
        released: Timestamp,
        /// The window in force.
        window: TimeDelta,
    },
    /// A path whose content is of no dataset kind this crate reads.
    #[error("{file}: not a dataset this toolkit reads: {reason}")]
    UnknownKind {
        /// The path.
        file: String,
        /// What was found.
        reason: String,
    },
    /// A quaternion of zero norm.
    #[error("{file}: line {line}: quaternion (qx qy qz qw) has zero norm")]
    ZeroQuaternion {
        /// The file.
        file: String,
        /// 1-based line number.
        line: usize,
    },
    /// A 3×3 block that is not a rotation.
    #[error(
        "{file}: line {line}: the 3×3 block is not a rotation (max |RᵀR − I| = \
         {orthogonality_error:e}, det = {determinant}); KITTI pose files hold row-major 3×4 \
         [R | t]"
    )]
    NotARotation {
        /// The file.
        file: String,
        /// 1-based line number.
        line: usize,
        /// `max |RᵀR − I|`.
        orthogonality_error: f64,
        /// `det R`.
        determinant: f64,
    },
    /// A file with no data lines.
    #[error("{file}: no {what} in the file")]
    Empty {
        /// The file.
        file: String,
        /// What was expected.
        what: &'static str,
    },
    /// Two inputs that must have the same length do not.
    #[error("{file}: {got} {what}, expected {expected} (one per pose)")]
    LengthMismatch {
        /// The file.
        file: String,
        /// What is counted.
        what: &'static str,
        /// Count expected.
        expected: usize,
        /// Count found.
        got: usize,
    },
}

impl DatasetError {
    /// An I/O error on `path`.
    pub fn io(path: &std::path::Path, e: &std::io::Error) -> Self {
        Self::Io { file: path.display().to_string(), message: e.to_string() }
    }
}

/// A [`DatasetError::Malformed`] with the line cut to a readable length.
pub(crate) fn malformed(
    file: &str,
    line: usize,
    reason: impl Into<String>,
    text: &str,
) -> DatasetError {
    let text: String = text.chars().take(120).collect();
    DatasetError::Malformed { file: file.to_owned(), line, reason: reason.into(), text }
}
