#![doc = include_str!("../README.md")]
#![warn(missing_docs)]

pub mod bound;
pub mod constant_velocity;
pub mod deskewer;
pub mod error;
pub mod interpolation;
pub mod knots;
pub mod point;
pub mod scalar;
pub mod scan_csv;
pub mod synthesis;
pub mod table;
pub mod times;

pub use bound::{MotionBounds, table_error_bound};
pub use constant_velocity::ConstantVelocity;
pub use deskewer::{DeskewConfig, DeskewReport, DeskewedScan, Deskewer, Reference, Sampling, Span};
pub use error::{ConstantVelocityError, CsvError, DeskewError, SynthesisError};
pub use interpolation::{Interpolation, interpolate};
pub use knots::{KnotDeskewer, KnotError, PoseKnots};
pub use point::{DeskewPoint, Dim};
pub use scalar::Scalar;
pub use synthesis::{Spin, TimeSynthesis};
pub use table::PoseTable;
pub use times::PointTimes;
