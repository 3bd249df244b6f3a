//! Shared pieces of the landmark datasets' event streams: planar dead reckoning from velocity
//! readings, and grouping detection rows of one time into one frame.

use slam_core::nalgebra::{Matrix2, Vector3};
use slam_core::{
    Detection, DetectionSet, LieGroup, Measurement, Se2, Se3, SensorEvent, Timestamp, WheelOdometry,
};

use crate::error::{DatasetError, malformed};

/// Integrates `(t, forward speed, yaw rate)` readings into the accumulated planar pose of the
/// base: each reading is held until the next one (zero-order hold) and the pose moves along
/// the exact arc of that constant twist, `P[k] = P[k−1] · Exp([v·Δt, 0, ω·Δt])`, from
/// `P[0] = identity`. The event of reading `k` carries `P[k]` (the pose at its time, before it
/// acts) and its own speed and yaw rate.
#[derive(Clone, Debug)]
pub struct DeadReckoning {
    last: Option<(Timestamp, f64, f64)>,
    pose: Se2,
}

impl Default for DeadReckoning {
    fn default() -> Self {
        Self::new()
    }
}

impl DeadReckoning {
    /// Starts at the identity.
    pub fn new() -> Self {
        Self { last: None, pose: Se2::identity() }
    }

    /// The odometry event of a reading at `t` with forward speed `v` (m/s) and yaw rate `w`
    /// (rad/s).
    pub fn step(&mut self, t: Timestamp, v: f64, w: f64) -> WheelOdometry {
        if let Some((t0, v0, w0)) = self.last {
            let dt = t.seconds_since(t0);
            self.pose = self.pose.compose(&Se2::exp(&Vector3::new(v0 * dt, 0.0, w0 * dt)));
        }
        self.last = Some((t, v, w));
        WheelOdometry { t, odom_from_base: self.pose, forward_m_s: v, yaw_rate_rad_s: w }
    }
}

/// A range-bearing detection with covariance `diag(σ_r², σ_b²)`; an error naming the line if
/// the values are rejected (a negative range, a non-positive σ).
#[allow(clippy::too_many_arguments)]
pub(crate) fn range_bearing(
    file: &str,
    line: usize,
    t: Timestamp,
    range_m: f64,
    bearing_rad: f64,
    sigma_range_m: f64,
    sigma_bearing_rad: f64,
    extent_m: Option<f64>,
) -> Result<Detection, DatasetError> {
    let covariance = Matrix2::new(sigma_range_m.powi(2), 0.0, 0.0, sigma_bearing_rad.powi(2));
    Detection::new(t, Measurement::RangeBearing { range_m, bearing_rad, covariance }, extent_m)
        .map_err(|e| {
            malformed(
                file,
                line,
                format!(
                    "detection (range {range_m} m, bearing {bearing_rad} rad, σ {sigma_range_m} m, \
                     {sigma_bearing_rad} rad): {e}"
                ),
                "",
            )
        })
}

/// Groups consecutive detections of equal time into [`DetectionSet`] events.
pub struct Frames<I> {
    inner: I,
    base_from_sensor: Se3,
    pending: Option<Detection>,
    error: Option<DatasetError>,
}

impl<I> Frames<I>
where
    I: Iterator<Item = Result<Detection, DatasetError>>,
{
    /// Groups the detections of `inner`, all seen by a sensor at `base_from_sensor`.
    pub fn new(inner: I, base_from_sensor: Se3) -> Self {
        Self { inner, base_from_sensor, pending: None, error: None }
    }
}

impl<I> Iterator for Frames<I>
where
    I: Iterator<Item = Result<Detection, DatasetError>>,
{
    type Item = Result<SensorEvent, DatasetError>;

    fn next(&mut self) -> Option<Self::Item> {
        if let Some(e) = self.error.take() {
            return Some(Err(e));
        }
        let first = match self.pending.take() {
            Some(d) => d,
            None => match self.inner.next()? {
                Ok(d) => d,
                Err(e) => return Some(Err(e)),
            },
        };
        let t = first.t;
        let mut detections = vec![first];
        loop {
            match self.inner.next() {
                None => break,
                Some(Ok(d)) if d.t == t => detections.push(d),
                Some(Ok(d)) => {
                    self.pending = Some(d);
                    break;
                }
                Some(Err(e)) => {
                    self.error = Some(e);
                    break;
                }
            }
        }
        Some(Ok(SensorEvent::Detections(DetectionSet {
            t,
            base_from_sensor: self.base_from_sensor,
            detections,
        })))
    }
}
