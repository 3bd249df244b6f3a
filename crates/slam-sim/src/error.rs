//! The errors of the simulator.

use std::path::PathBuf;

/// What can go wrong when configuring or running a simulation.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// The scenario name is not one of the known scenarios.
    #[error("unknown scenario `{name}`: use one of office, park, crowd, corridor, fast")]
    UnknownScenario {
        /// The name given.
        name: String,
    },
    /// A rate is zero, negative or not finite.
    #[error("{what} must be a positive finite rate in Hz, got {value}")]
    BadRate {
        /// Which rate.
        what: &'static str,
        /// The value given.
        value: f64,
    },
    /// The duration is zero, negative, not finite or too long.
    #[error("duration must be positive, finite and at most 1e6 s, got {value} s")]
    BadDuration {
        /// The value given.
        value: f64,
    },
    /// A parameter (noise density, probability, range, count) is outside its domain.
    #[error("parameter `{what}` = {value} is out of range: {expected}")]
    BadParameter {
        /// Which parameter.
        what: &'static str,
        /// The value given.
        value: f64,
        /// What it must be.
        expected: &'static str,
    },
    /// A sweep index past the end of the simulation.
    #[error("sweep {index} does not exist: the simulation has {n_sweeps} sweeps")]
    NoSuchSweep {
        /// The index asked for.
        index: usize,
        /// How many sweeps there are.
        n_sweeps: usize,
    },
    /// Writing the output folder failed.
    #[error("cannot write `{path}`: {source}")]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// A value could not be turned into a slam-core type.
    #[error("internal data error: {0}")]
    Data(#[from] slam_core::DataError),
}
