//! The crate's one error type.

use slam_core::Timestamp;
use thiserror::Error;

/// Why a scan, a registration or a loop search could not be processed.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum LidarError {
    /// A point has a NaN or infinite coordinate.
    #[error(
        "{what}: point {index} is not finite ({x}, {y}); drop non-finite returns before matching"
    )]
    NonFinitePoint {
        /// Which input held it (`"source scan"`, `"target"`, ...).
        what: &'static str,
        /// Index of the point in its slice.
        index: usize,
        /// Its x coordinate.
        x: f64,
        /// Its y coordinate.
        y: f64,
    },
    /// Too few points to register (after range filtering and downsampling).
    #[error("{what}: {got} usable points, at least {need} are needed")]
    TooFewPoints {
        /// Which input.
        what: &'static str,
        /// How many usable points there were.
        got: usize,
        /// The minimum.
        need: usize,
    },
    /// Too few correspondences within the distance threshold.
    #[error(
        "{got} correspondences within {max_distance_m} m, at least {need} are needed; the guess is too far off or the scans do not overlap"
    )]
    TooFewCorrespondences {
        /// How many there were.
        got: usize,
        /// The minimum.
        need: usize,
        /// The correspondence distance used (m).
        max_distance_m: f64,
    },
    /// The normal equations could not be solved (no geometry constrains the pose at all).
    #[error("the ICP normal equations are singular (smallest scaled eigenvalue {min_eigenvalue})")]
    Singular {
        /// The smallest eigenvalue of the scaled Gauss-Newton matrix.
        min_eigenvalue: f64,
    },
    /// A scan's stamp is earlier than the previous scan's.
    #[error(
        "scan stamped {got:?} is earlier than the previous scan ({prev:?}); feed scans in time order"
    )]
    NonMonotonicStamp {
        /// The previous stamp.
        prev: Timestamp,
        /// The offending stamp.
        got: Timestamp,
    },
    /// A keyframe id was added twice, or ids did not increase.
    #[error("keyframe id {id} is not greater than the last added id {last}; ids must increase")]
    KeyframeOrder {
        /// The offending id.
        id: u64,
        /// The last id added.
        last: u64,
    },
    /// `detect` was asked about a keyframe that was never added.
    #[error("keyframe {id} is unknown; add it with add_keyframe first")]
    UnknownKeyframe {
        /// The id.
        id: u64,
    },
    /// A pose or covariance holds NaN or infinity.
    #[error("{what} is not finite")]
    NonFinite {
        /// What it was.
        what: &'static str,
    },
    /// A configuration value is out of its valid range.
    #[error("config `{field}` = {value} is invalid: {reason}")]
    Config {
        /// The field's name.
        field: &'static str,
        /// Its value.
        value: f64,
        /// What it must be.
        reason: &'static str,
    },
}

/// Checks that every point is finite.
pub(crate) fn check_finite(
    what: &'static str,
    points: &[nalgebra::Point2<f64>],
) -> Result<(), LidarError> {
    for (index, p) in points.iter().enumerate() {
        if !(p.x.is_finite() && p.y.is_finite()) {
            return Err(LidarError::NonFinitePoint { what, index, x: p.x, y: p.y });
        }
    }
    Ok(())
}
