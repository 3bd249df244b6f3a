#![doc = include_str!("../README.md")]
#![warn(missing_docs)]

pub mod error;
pub mod event;
pub mod graph;
pub mod lie;
pub mod sensor;
pub mod stages;
pub mod time;
pub mod trajectory;

pub use error::{
    DataError, FactorError, LieError, NoiseModelError, RobustKernelError, TimeError, ValuesError,
};
pub use event::{DetectionSet, PositionFix, ScanEvent, SensorEvent};
pub use graph::{Factor, FactorGraph, Key, KeyId, NoiseModel, RobustKernel, Values, Variable};
pub use lie::{LieGroup, NavState, Se2, Se3, So2, So3};
pub use sensor::{
    Detection, ImuBias, ImuSample, Measurement, TimedPoint, TimedScan, WheelOdometry,
};
pub use stages::{
    GraphOptimizer, ImuFactorKeys, InertialFactors, LaserOdometry, LoopCloser, LoopClosure,
    MotionModel, MultiTargetFilter, OdometryUpdate, Preintegrator, RelativeUncertainty,
    ScanRegistration, SweepDeskewer,
};
pub use time::{TimeDelta, Timestamp};
pub use trajectory::{StampedPose, Trajectory};

/// nalgebra, re-exported so users name the same version as this crate.
pub use nalgebra;
