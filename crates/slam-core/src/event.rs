//! The sensor-event stream: what every data source (a CARMEN log, Victoria Park, MR.CLAM, a
//! `slam-sim` folder, a live driver) produces and what `slam-pipeline` consumes.
//!
//! A source is any `Iterator<Item = Result<SensorEvent, E>>`, in non-decreasing time order
//! (wrap it in [`TimeOrdered`] to have that checked). Merging several time-ordered streams into
//! one is the pipeline's job; this module only defines the events.
//!
//! ```
//! use slam_core::event::{SensorEvent, TimeOrdered};
//! use slam_core::{Timestamp, WheelOdometry, Se2};
//!
//! let odom = |s: i64| {
//!     Ok::<_, slam_core::DataError>(SensorEvent::Odometry(WheelOdometry {
//!         t: Timestamp::from_nanos(s * 1_000_000_000),
//!         odom_from_base: Se2::new(s as f64, 0.0, 0.0),
//!         forward_m_s: 1.0,
//!         yaw_rate_rad_s: 0.0,
//!     }))
//! };
//! let events: Vec<_> = TimeOrdered::new([odom(0), odom(1), odom(1)]).collect();
//! assert!(events.iter().all(|e| e.is_ok()));
//! let bad: Vec<_> = TimeOrdered::new([odom(1), odom(0)]).collect();
//! assert!(bad[1].is_err());
//! ```

use nalgebra::{Matrix3, Vector3};

use crate::error::DataError;
use crate::lie::{Se2, Se3};
use crate::sensor::{Detection, ImuSample, TimedScan, WheelOdometry};
use crate::time::Timestamp;

/// One sweep of a range sensor, with where the sensor sits on the robot.
#[derive(Clone, Debug, PartialEq)]
pub struct ScanEvent {
    /// The points (returns only: beams with no return are not in it), each with its own time,
    /// in the sensor frame at that time. `scan.stamp` is the source's stamp for the sweep (for
    /// CARMEN, the message's `ipc_timestamp`, which relations files refer to).
    pub scan: TimedScan,
    /// The sensor's mounting pose on the robot base.
    pub base_from_sensor: Se3,
    /// Number of beams fired, returns or not (so dropouts can be counted); at least
    /// `scan.len()`.
    pub beams: usize,
    /// The sensor's maximum range (m): beams with no return were at or beyond it.
    pub max_range_m: f64,
    /// The wheel-odometry pose of the base that the source stamped onto the scan, when it has
    /// one (CARMEN `FLASER`'s `odom_x odom_y odom_theta`). Only differences between scans are
    /// meaningful. This is not counted as an odometry message.
    pub odom_from_base: Option<Se2>,
}

/// All detections of one sensor frame. An empty set is meaningful: the sensor looked and saw
/// nothing (multi-target filters need the missed detections).
#[derive(Clone, Debug, PartialEq)]
pub struct DetectionSet {
    /// Time of the frame.
    pub t: Timestamp,
    /// The sensor's mounting pose on the robot base.
    pub base_from_sensor: Se3,
    /// The detections, in the sensor frame.
    pub detections: Vec<Detection>,
}

/// A position fix of the base (GPS or another absolute-position sensor) in a local frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PositionFix {
    /// Time of the fix.
    pub t: Timestamp,
    /// Position in the source's local frame (m); `z = 0` when the source gives only `x, y`.
    pub position_m: Vector3<f64>,
    /// Covariance of the position when the source gives one.
    pub covariance: Option<Matrix3<f64>>,
}

/// One time-stamped sensor event.
#[derive(Clone, Debug, PartialEq)]
pub enum SensorEvent {
    /// A range-sensor sweep.
    Scan(ScanEvent),
    /// A wheel-odometry reading.
    Odometry(WheelOdometry),
    /// An IMU sample.
    Imu(ImuSample),
    /// A frame of object detections (trees, poles, landmarks, moving objects).
    Detections(DetectionSet),
    /// An absolute position fix.
    Position(PositionFix),
}

impl SensorEvent {
    /// The event's time (a scan's `stamp`).
    pub fn time(&self) -> Timestamp {
        match self {
            SensorEvent::Scan(s) => s.scan.stamp,
            SensorEvent::Odometry(o) => o.t,
            SensorEvent::Imu(i) => i.t,
            SensorEvent::Detections(d) => d.t,
            SensorEvent::Position(p) => p.t,
        }
    }
    /// A short name of the event's kind (`"scan"`, `"odometry"`, `"imu"`, `"detections"`,
    /// `"position"`), for counts and messages.
    pub fn kind(&self) -> &'static str {
        match self {
            SensorEvent::Scan(_) => "scan",
            SensorEvent::Odometry(_) => "odometry",
            SensorEvent::Imu(_) => "imu",
            SensorEvent::Detections(_) => "detections",
            SensorEvent::Position(_) => "position",
        }
    }
}

/// The error of a [`TimeOrdered`] stream: the source's own error, or an event earlier than
/// the one before it.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StreamError<E> {
    /// The source failed.
    #[error(transparent)]
    Source(E),
    /// An event goes back in time.
    #[error(transparent)]
    Order(DataError),
}

/// Checks that a stream's event times never decrease; an event that goes back in time is an
/// error ([`DataError::NonMonotonicTime`] with the event's index), after which the stream
/// goes on from that event's time. Equal times are allowed (a scan and an odometry reading of
/// the same instant).
#[derive(Clone, Debug)]
pub struct TimeOrdered<I> {
    inner: I,
    index: usize,
    last: Option<Timestamp>,
}

impl<I> TimeOrdered<I> {
    /// Wraps a stream.
    pub fn new<J: IntoIterator<IntoIter = I>>(inner: J) -> Self {
        Self { inner: inner.into_iter(), index: 0, last: None }
    }
}

impl<I, E> Iterator for TimeOrdered<I>
where
    I: Iterator<Item = Result<SensorEvent, E>>,
{
    type Item = Result<SensorEvent, StreamError<E>>;

    fn next(&mut self) -> Option<Self::Item> {
        let item = self.inner.next()?;
        let index = self.index;
        self.index += 1;
        Some(match item {
            Err(e) => Err(StreamError::Source(e)),
            Ok(event) => {
                let t = event.time();
                let prev = self.last.replace(t);
                match prev {
                    Some(prev) if t < prev => {
                        Err(StreamError::Order(DataError::NonMonotonicTime {
                            what: "sensor events",
                            index,
                            prev,
                            got: t,
                        }))
                    }
                    _ => Ok(event),
                }
            }
        })
    }
}
