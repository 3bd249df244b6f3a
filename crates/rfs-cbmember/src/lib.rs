#![doc = include_str!("../README.md")]
#![warn(missing_docs)]

pub use nalgebra;

pub mod cardinality;
pub mod error;
pub mod gaussian;
pub mod gm;
mod labels;
pub mod model;
pub mod scenarios;
pub mod smc;
pub mod unscented;

pub use cardinality::{Extraction, cardinality_distribution, extract, map_cardinality};
pub use error::CbmemberError;
pub use gaussian::{Gaussian, MixtureReduction, chi2_quantile, reduce};
pub use gm::{GaussianUpdate, GmBernoulli, GmCbmember, GmConfig};
pub use model::{
    AssociatedMeasurement, BirthBernoulli, BirthModel, ClutterIntensity, Constant, CoordinatedTurn,
    DetectionProbability, FieldOfView, FixedBirth, LinearMeasurement, LinearMotion,
    MeasurementDrivenBirth, MeasurementModel, ModelSet, Models, MotionModel, RangeBearing,
    SurvivalProbability, UniformClutter, wrap_angle,
};
pub use scenarios::{LinearExample, LinearModels, NonlinearExample, NonlinearModels};
pub use smc::{SmcBernoulli, SmcCbmember, SmcConfig};
pub use unscented::UnscentedParams;
