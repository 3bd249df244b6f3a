#![doc = include_str!("../README.md")]
#![warn(missing_docs)]

pub mod config;
pub mod error;
pub mod graph;
pub mod inertial;
pub mod merge;
pub mod motion;
pub mod occupancy;
pub mod pipeline;
mod uncertainty;

pub use config::{
    DeskewMotion, DeskewSettings, GraphConfig, InertialSettings, LoopKernel, MotionConfig,
    PipelineConfig, Switches, Variant,
};
pub use error::PipelineError;
pub use graph::{EdgeKind, GraphEdge, Keyframe, KeyframeGraph, PoseGraphFactors, keyframe_key};
pub use inertial::{InertialOutput, bias_key, nav_key};
pub use merge::{MergeError, Merged, merge_streams};
pub use motion::{OdometryTrack, sensor_motion};
pub use occupancy::{OccupancyConfig, OccupancyMap};
pub use pipeline::{
    DeskewCounts, Finished, Pipeline, PipelineOutput, RunSummary, ScanPose, Stages,
};
