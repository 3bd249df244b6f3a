#![doc = include_str!("../README.md")]
#![warn(missing_docs)]

pub mod config;
pub mod correlative;
pub mod error;
pub mod grid;
pub mod icp;
pub mod loop_closure;
pub mod odometry;
pub mod raycast;

pub use config::{IcpConfig, LidarConfig, LineAnchor, LoopClosureConfig, OdometryConfig};
pub use correlative::{
    AmbiguityTest, CorrelativeMatch, LikelihoodGrid, SearchWindow, correlative_match,
    correlative_match_unambiguous, correlative_match_with_runner_up,
};
pub use error::LidarError;
pub use grid::voxel_downsample;
pub use icp::{IcpOutcome, LineMap, PointToLineIcp, point_to_line_residual};
pub use loop_closure::{CandidateReport, LoopDetector};
pub use odometry::{AdaptiveThreshold, Keyframe, LidarOdometry};
pub use raycast::World;
