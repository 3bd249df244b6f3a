#![doc = include_str!("../README.md")]
#![warn(missing_docs)]

pub mod carmen;
pub mod error;
pub mod kitti;
pub mod relations;
pub mod source;
pub mod stream;
mod text;
pub mod tum;

pub use carmen::{
    CarmenLaser, CarmenLog, CarmenMessage, CarmenOdom, CarmenOptions, CarmenParam, CarmenReader,
    CarmenRecord, LaserKind, carmen_events,
};
pub use error::DatasetError;
pub use kitti::{
    format_kitti, kitti_trajectory, parse_kitti, parse_kitti_times, read_kitti, write_kitti,
};
pub use relations::{RelationRecord, format_relations, parse_relations, read_relations};
pub use source::{Compression, open_text, read_text};
pub use stream::Reordered;
pub use tum::{format_tum, parse_tum, read_tum, write_tum};
