//! The error type of the pipeline: every variant names the offending event, keyframe or value
//! and says what to do.

use slam_core::{DataError, FactorError, NoiseModelError, Timestamp, ValuesError};

/// Why the pipeline stopped.
#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    /// An event is earlier than the one before it in the merged stream.
    #[error(
        "event {index} ({kind} at {got}) is earlier than the event before it ({prev}); the \
         sources must be in non-decreasing time order (merge several streams with merge_streams)"
    )]
    BackInTime {
        /// Index of the event in the stream given to the pipeline (0-based).
        index: usize,
        /// Its kind (`"scan"`, `"odometry"`, ...).
        kind: &'static str,
        /// The previous event's time.
        prev: Timestamp,
        /// This event's time.
        got: Timestamp,
    },
    /// A scan has no points.
    #[error(
        "the scan at {stamp} (event {index}) has no points; drop empty scans at the source or \
         check the reader's range limits"
    )]
    EmptyScan {
        /// Its stamp.
        stamp: Timestamp,
        /// Index of the event.
        index: usize,
    },
    /// A value of an event is not usable (non-finite pose, beam count below the point count...).
    #[error("event {index} at {stamp}: {what}")]
    BadEvent {
        /// Index of the event.
        index: usize,
        /// Its time.
        stamp: Timestamp,
        /// What is wrong.
        what: String,
    },
    /// The source reported an error.
    #[error("the sensor stream failed at event {index}: {source}")]
    Source {
        /// Index of the event.
        index: usize,
        /// The source's error.
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    /// A stage (odometry, loop closer, optimiser, factor construction) failed.
    #[error("{stage} failed at {stamp}: {source}")]
    Stage {
        /// Which stage.
        stage: &'static str,
        /// The time of the scan being processed.
        stamp: Timestamp,
        /// The stage's own error.
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    /// A configuration value is out of range.
    #[error("configuration: {key} = {value} is invalid: {expected}")]
    Config {
        /// The key (`graph.loop_kernel_width`, ...).
        key: &'static str,
        /// The value given.
        value: String,
        /// What it must be.
        expected: &'static str,
    },
    /// The configured variant needs a stage this pipeline was not given.
    #[error(
        "variant {variant} needs {stage}, which this build does not wire yet; choose lloa or \
         lloa-pgo"
    )]
    StageNotWired {
        /// The variant's name.
        variant: &'static str,
        /// The missing stage.
        stage: &'static str,
    },
    /// An information matrix is unusable (wrong shape, not positive definite).
    #[error("{what} between keyframes {from} and {to}: {source}")]
    Information {
        /// Odometry or loop edge.
        what: &'static str,
        /// First keyframe.
        from: u64,
        /// Second keyframe.
        to: u64,
        /// The noise model's complaint.
        source: NoiseModelError,
    },
    /// Building the factor graph failed.
    #[error("building the pose graph: {0}")]
    Factor(#[from] FactorError),
    /// Reading the optimised values failed.
    #[error("reading the optimised poses: {0}")]
    Values(#[from] ValuesError),
    /// A data error from slam-core.
    #[error(transparent)]
    Data(#[from] DataError),
    /// The stream held no scan.
    #[error("the stream held no scan; nothing to map")]
    NoScans,
}
