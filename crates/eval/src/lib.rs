#![doc = include_str!("../README.md")]
#![warn(missing_docs)]

pub mod accuracy;
pub mod align;
pub mod ape;
pub mod associate;
pub mod error;
pub mod kitti;
pub mod ospa;
pub mod plot;
pub mod relations;
pub mod report;
pub mod stats;

pub use accuracy::{ProcessingAccuracy, processing_accuracy};
pub use align::{AlignOptions, Alignment, Similarity, alignment, umeyama};
pub use ape::{
    ApeOptions, PoseErrorResult, PoseRelation, RpeDelta, RpeOptions, ape, ape_errors, rpe,
    rpe_errors, rpe_pairs,
};
pub use associate::{AssociatedPoses, Association, AssociationOptions, associate};
pub use error::EvalError;
pub use kitti::{KittiResult, KittiSegment, kitti_odometry};
pub use ospa::{Ospa, linear_assignment, ospa};
pub use relations::{Relation, RelationError, RelationMatching, RelationsResult, relations_error};
pub use stats::{Statistics, mean_std};
