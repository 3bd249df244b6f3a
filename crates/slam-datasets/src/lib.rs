#![doc = include_str!("../README.md")]
#![warn(missing_docs)]

pub mod carmen;
pub mod error;
pub mod frames;
pub mod imu_csv;
pub mod info;
pub mod kitti;
pub mod mrclam;
pub mod relations;
mod rows;
pub mod sim_folder;
pub mod source;
pub mod stream;
mod text;
pub mod tum;
pub mod victoria_park;

pub use carmen::{
    CarmenLaser, CarmenLog, CarmenMessage, CarmenOdom, CarmenOptions, CarmenParam, CarmenReader,
    CarmenRecord, LaserKind, carmen_events,
};
pub use error::DatasetError;
pub use imu_csv::{ImuCsvReader, ImuRecord, imu_csv_events, parse_imu_csv, read_imu_csv};
pub use info::{DatasetInfo, DatasetKind, dataset_info, detect};
pub use kitti::{
    format_kitti, kitti_trajectory, parse_kitti, parse_kitti_times, read_kitti, write_kitti,
};
pub use mrclam::{MrClam, MrClamOptions, MrClamRobot, mrclam_events};
pub use relations::{RelationRecord, format_relations, parse_relations, read_relations};
pub use sim_folder::{SimFolder, SimMeta, sim_events};
pub use source::{Compression, open_text, read_text};
pub use stream::{EventStream, Merged, Reordered};
pub use tum::{format_tum, parse_tum, read_tum, write_tum};
pub use victoria_park::{VictoriaPark, VictoriaParkOptions, victoria_park_events};
