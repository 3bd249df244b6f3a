//! The error type of the metrics.

use slam_core::TimeDelta;

/// Errors from evaluating trajectories.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EvalError {
    /// No pose of the estimate has a reference pose within the time tolerance.
    #[error(
        "no common timestamps: none of the {n_short} poses of the shorter trajectory has a pose \
         of the other ({n_long} poses) within {max_diff} (time offset {offset}); check the clocks \
         of the two files or raise the tolerance"
    )]
    NoCommonStamps {
        /// Poses of the trajectory with fewer poses.
        n_short: usize,
        /// Poses of the other.
        n_long: usize,
        /// The association tolerance.
        max_diff: TimeDelta,
        /// The time offset added to the estimate.
        offset: TimeDelta,
    },
    /// Fewer associated poses (or pairs) than the computation needs.
    #[error("{what} needs at least {required} associated poses, found {found}")]
    TooFewPoses {
        /// What needed them.
        what: &'static str,
        /// How many it needs.
        required: usize,
        /// How many there are.
        found: usize,
    },
    /// The points to align do not determine the alignment (all equal, or collinear).
    #[error(
        "degenerate alignment: the {n_points} associated positions span fewer than {needed} \
         dimensions (singular values of the cross-covariance {singular_values:?}), e.g. all \
         collinear; {kind} alignment is not determined: align on more poses or use --align none"
    )]
    DegenerateAlignment {
        /// The alignment asked for.
        kind: &'static str,
        /// Number of point pairs.
        n_points: usize,
        /// Rank needed (dimension − 1).
        needed: usize,
        /// Singular values, descending.
        singular_values: Vec<f64>,
    },
    /// An option outside its domain.
    #[error("{what} = {value} is invalid: {expected}")]
    InvalidOption {
        /// The option.
        what: &'static str,
        /// Its value.
        value: String,
        /// What it must be.
        expected: &'static str,
    },
    /// A NaN or infinite input or error value.
    #[error("{what}: non-finite value at index {index}")]
    NonFinite {
        /// Which input.
        what: &'static str,
        /// Index of the offending element.
        index: usize,
    },
    /// Two inputs that must have the same length do not.
    #[error("{what}: {left} against {right}; they must have the same length")]
    LengthMismatch {
        /// What is compared.
        what: &'static str,
        /// The first length.
        left: usize,
        /// The second length.
        right: usize,
    },
    /// The RPE delta selects no pose pair.
    #[error("RPE delta {delta} selects no pair among {n_poses} poses; use a smaller delta")]
    NoPairs {
        /// The delta as given.
        delta: String,
        /// Number of associated poses.
        n_poses: usize,
    },
    /// The reference path is shorter than the shortest KITTI segment.
    #[error(
        "the reference path is {path_length_m:.1} m long, shorter than the shortest KITTI \
         segment ({shortest_m} m): no segment to evaluate"
    )]
    TooShortForKitti {
        /// Length of the reference path.
        path_length_m: f64,
        /// The shortest segment length.
        shortest_m: f64,
    },
    /// No relation could be matched to the estimate.
    #[error(
        "none of the {n_relations} relations has both its stamps in the estimate ({matching}); \
         check that the estimate uses the log's timestamps, or match by interpolation"
    )]
    NoRelationsMatched {
        /// Number of relations.
        n_relations: usize,
        /// How stamps were matched.
        matching: String,
    },
    /// Drawing or encoding a picture failed.
    #[error("plot: {0}")]
    Plot(String),
}
