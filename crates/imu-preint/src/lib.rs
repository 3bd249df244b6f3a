#![doc = include_str!("../README.md")]
#![warn(missing_docs)]

pub mod combined;
pub mod error;
pub mod factor;
pub mod interval;
mod maths;
pub mod motion;
mod panel;
pub mod params;
pub mod preintegrated;
pub mod stage;
mod step;

pub use combined::PreintegratedCombinedImu;
pub use error::PreintError;
pub use factor::{CombinedImuFactor, ImuFactor};
pub use interval::validate_samples;
pub use motion::ImuMotion;
pub use params::{CombinedParams, ErrorMode, PreintegrationParams};
pub use preintegrated::{BiasJacobians, Delta, MeanPreintegration, PreintegratedImu};
pub use stage::CombinedImuStage;
pub use step::Scheme;
