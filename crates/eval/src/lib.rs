#![doc = include_str!("../README.md")]
#![warn(missing_docs)]

pub mod align;
pub mod ape;
pub mod associate;
pub mod error;
pub mod stats;

pub use align::{AlignOptions, Alignment, Similarity, alignment, umeyama};
pub use ape::{
    ApeOptions, PoseErrorResult, PoseRelation, RpeDelta, RpeOptions, ape, ape_errors, rpe,
    rpe_errors, rpe_pairs,
};
pub use associate::{AssociatedPoses, Association, AssociationOptions, associate};
pub use error::EvalError;
pub use stats::{Statistics, mean_std};
