#![doc = include_str!("../README.md")]
#![warn(missing_docs)]

pub mod error;
pub mod kitti;
pub mod relations;
mod text;
pub mod tracking;
pub mod tum;

pub use error::DatasetError;
pub use kitti::{
    format_kitti, kitti_trajectory, parse_kitti, parse_kitti_times, read_kitti, write_kitti,
};
pub use relations::{RelationRecord, format_relations, parse_relations, read_relations};
pub use tum::{format_tum, parse_tum, read_tum, write_tum};
