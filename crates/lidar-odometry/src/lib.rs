#![doc = include_str!("../README.md")]
#![warn(missing_docs)]

pub mod config;
pub mod error;
pub mod grid;
pub mod icp;
pub mod odometry;
pub mod raycast;

pub use config::{IcpConfig, LidarConfig, LoopClosureConfig, OdometryConfig};
pub use error::LidarError;
pub use grid::voxel_downsample;
pub use icp::{IcpOutcome, LineMap, PointToLineIcp, point_to_line_residual};
pub use odometry::{AdaptiveThreshold, Keyframe, LidarOdometry};
pub use raycast::World;
