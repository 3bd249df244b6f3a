#![doc = include_str!("../README.md")]
#![warn(missing_docs)]

pub mod chordal;
pub mod eigen;
pub mod error;
pub mod factors;
pub mod g2o;
pub mod init;
pub mod problem;
pub mod sesync;
pub mod solver;

pub use error::PgoError;
pub use factors::{
    BetweenFactor, BodyVelocityFactor, PlanarTieFactor, PointObservationFactor, PriorFactor,
    QuaternionErrorBetweenFactor, RangeBearingFactor,
};
pub use problem::{Problem, Se3EdgeError};
pub use solver::{
    IncrementalOptimizer, IncrementalOptions, IterationInfo, LambdaSchedule, Marginals,
    MarginalsTiming, Method, Optimizer, OptimizerOptions, Report, UpdateReport,
    marginal_covariances,
};
